"""Progress on stderr: a Rich progress bar per episode (:class:`Reporter`) or per sweep cell
(:class:`SweepReporter`) on a terminal, plain lines otherwise; both take the run engine's
:data:`kickctl.training.Progress` events."""

from __future__ import annotations

from typing import Any

from kickctl.cli.common import _say, _stderr_console

__all__ = ["Reporter", "SweepReporter"]


class Reporter:
    """Progress of episodes: a Rich progress bar per episode on a terminal, plain lines otherwise.

    ``labels`` is a list of episode numbers (shown as ``episode NNN``) or a mapping
    from any key to the label shown; :meth:`event` takes
    :data:`kickctl.training.Progress` events whose key is one of them.
    """

    def __init__(self, labels, budget: int, *, tty: bool | None = None, every: int = 50):
        if not isinstance(labels, dict):
            labels = {ep: f"episode {ep:03d}" for ep in labels}
        self.console = _stderr_console()
        self.tty = self.console.is_terminal if tty is None else tty
        self.every = every
        self.labels = labels
        self.state: dict[tuple[str, int], dict] = {}
        self.progress = None
        self.tasks: dict[tuple[str, int], Any] = {}
        width = max((len(v) for v in labels.values()), default=3)
        if self.tty:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self.progress = Progress(
                TextColumn("{task.fields[ep]:>" + str(width) + "}"), TextColumn("{task.fields[stage]:<12}"),
                BarColumn(), MofNCompleteColumn(), TextColumn("error {task.fields[err]}"),
                TimeElapsedColumn(), console=self.console, transient=False)
            self.progress.start()
        for key, label in labels.items():
            self.state[key] = {"stage": "", "trials": 0, "error": None}
            if self.progress is not None:
                self.tasks[key] = self.progress.add_task("", total=budget, ep=label, stage="", err="-")

    def event(self, kind: str, key, payload) -> None:
        if key not in self.state:
            return
        if kind == "resumed":
            self.resumed(key, payload)
        elif kind == "trial":
            self.update(key, payload["stage"], payload["trials"], payload["error"])
        elif kind == "finished":
            self.finished(key, payload)

    def resumed(self, key, trials: int) -> None:
        self.state[key]["trials"] = trials
        if self.progress is not None:
            self.progress.update(self.tasks[key], completed=trials)
        elif trials:
            _say(f"{self.labels[key]}: resuming after {trials} logged trials")

    def update(self, key, stage: str, trials: int, error: float | None) -> None:
        st = self.state[key]
        changed = stage != st["stage"]
        crossed = trials // self.every != st["trials"] // self.every
        st.update(stage=stage, trials=trials, error=error)
        err = "-" if error is None else f"{error:.3g}"
        if self.progress is not None:
            self.progress.update(self.tasks[key], completed=trials, stage=stage, err=err)
        elif changed or crossed:
            _say(f"{self.labels[key]}: stage {stage}, {trials} trials, error {err}")

    def finished(self, key, summary: dict) -> None:
        if self.progress is not None:
            n = summary.get("trials_total") or self.state[key]["trials"]
            self.progress.update(self.tasks[key], stage=summary.get("status", ""), total=max(n, 1), completed=n)
        line = (f"{self.labels[key]}: {summary.get('status')}, {summary.get('trials_total', '?')} trials"
                + (f" ({summary.get('demonstrations')} demonstrations)" if "demonstrations" in summary else "")
                + (f": {summary['error']}" if summary.get("error") else ""))
        if self.progress is not None:
            self.progress.console.print(line, markup=False, highlight=False)
        else:
            _say(line)

    def close(self) -> None:
        if self.progress is not None:
            self.progress.stop()
            self.progress = None


class SweepReporter:
    """Progress of a sweep: a bar per cell (episodes finished) on a terminal, a line per finished
    episode otherwise."""

    def __init__(self, cells: dict[str, str], episodes: int, *, tty: bool | None = None):
        self.console = _stderr_console()
        self.tty = self.console.is_terminal if tty is None else tty
        self.cells = cells  # run path -> cell name
        self.done: dict[str, int] = {p: 0 for p in cells}
        self.trials: dict[tuple[str, int], int] = {}
        self.progress = None
        self.tasks: dict[str, Any] = {}
        if self.tty:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            width = max((len(c) for c in cells.values()), default=4)
            self.progress = Progress(TextColumn("{task.fields[cell]:<" + str(width) + "}"), BarColumn(),
                                     MofNCompleteColumn(), TextColumn("episodes, {task.fields[trials]} trials"),
                                     TimeElapsedColumn(), console=self.console, transient=False)
            self.progress.start()
            for path, cell in cells.items():
                self.tasks[path] = self.progress.add_task("", total=episodes, cell=cell, trials=0)

    def event(self, kind: str, key, payload) -> None:
        path, ep = key
        if path not in self.cells:
            return
        if kind in ("resumed", "trial"):
            self.trials[key] = payload if kind == "resumed" else payload["trials"]
        elif kind == "finished":
            self.done[path] += 1
            self.trials[key] = payload.get("trials_total") or self.trials.get(key, 0)
            if self.progress is None:
                _say(f"{self.cells[path]} episode {ep:03d}: {payload.get('status')}, "
                     f"{payload.get('trials_total', '?')} trials" + (f": {payload['error']}" if payload.get("error") else ""))
        if self.progress is not None:
            total = sum(t for (p, _), t in self.trials.items() if p == path)
            self.progress.update(self.tasks[path], completed=self.done[path], trials=total)

    def close(self) -> None:
        if self.progress is not None:
            self.progress.stop()
            self.progress = None
