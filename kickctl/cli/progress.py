"""Progress on stderr: a Rich progress bar per episode (:class:`Reporter`) or per sweep cell
(:class:`SweepReporter`) on a terminal, plain lines otherwise; both take the run engine's
:data:`kickctl.training.Progress` events."""

from __future__ import annotations

from typing import Any

from kickctl.cli.common import _say, _stderr_console

__all__ = ["Reporter", "SweepReporter", "stage_units", "trials_text"]


def trials_text(n, what: str = "trial") -> str:
    """``1 trial``, ``2 trials``, ``? trials`` (a count not known); ``what`` another noun."""
    return f"{n} {what}" if n == 1 else f"{n} {what}s"


def stage_units(regimens) -> dict[str, str]:
    """Stage name -> the unit of its error (:meth:`kickctl.tasks.Task.error_unit`), over ``regimens``."""
    from kickctl.tasks import task_of

    units: dict[str, str] = {}
    for reg in regimens:
        task = task_of(reg)
        for st in reg.stages:
            unit = task.error_unit(st.xf)
            units[st.name] = unit if units.get(st.name, unit) == unit else "mixed units"
    return units


def _error_text(error: float | None, unit: str) -> str:
    """A trial's error with its unit; a trial not scored (infeasible, or a demonstration before its
    stage has a target) says so instead of an unexplained ``-``."""
    return "not scored" if error is None else f"{error:.3g} {unit}".rstrip()


class Reporter:
    """Progress of episodes: a Rich progress bar per episode on a terminal, plain lines otherwise.

    ``labels`` is a list of episode numbers (shown as ``episode NNN``) or a mapping
    from any key to the label shown; :meth:`event` takes
    :data:`kickctl.training.Progress` events whose key is one of them. ``units``:
    stage name -> the unit of its error (:func:`stage_units`), shown beside it.
    """

    def __init__(self, labels, budget: int, *, tty: bool | None = None, every: int = 50,
                 units: dict[str, str] | None = None):
        if not isinstance(labels, dict):
            labels = {ep: f"episode {ep:03d}" for ep in labels}
        self.console = _stderr_console()
        self.tty = self.console.is_terminal if tty is None else tty
        self.every = every
        self.units = dict(units or {})
        self.labels = labels
        self.state: dict[tuple[str, int], dict] = {}
        self.progress = None
        self.tasks: dict[tuple[str, int], Any] = {}
        width = max((len(v) for v in labels.values()), default=3)
        if self.tty:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self.progress = Progress(
                TextColumn("{task.fields[ep]:>" + str(width) + "}"), TextColumn("{task.fields[stage]:<12}"),
                BarColumn(), MofNCompleteColumn(), TextColumn("trials, last error {task.fields[err]}"),
                TimeElapsedColumn(), console=self.console, transient=False)
            self.progress.start()
        for key, label in labels.items():
            self.state[key] = {"stage": "", "trials": 0, "error": None}
            if self.progress is not None:
                self.tasks[key] = self.progress.add_task("", total=budget, ep=label, stage="", err="none yet")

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
            _say(f"{self.labels[key]}: resuming after {trials_text(trials)} logged")

    def update(self, key, stage: str, trials: int, error: float | None) -> None:
        st = self.state[key]
        changed = stage != st["stage"]
        crossed = trials // self.every != st["trials"] // self.every
        st.update(stage=stage, trials=trials, error=error)
        err = _error_text(error, self.units.get(stage, ""))
        if self.progress is not None:
            self.progress.update(self.tasks[key], completed=trials, stage=stage, err=err)
        elif changed or crossed:
            _say(f"{self.labels[key]}: stage {stage}, {trials_text(trials)}, last error {err}")

    def finished(self, key, summary: dict) -> None:
        if self.progress is not None:
            n = summary.get("trials_total") or self.state[key]["trials"]
            self.progress.update(self.tasks[key], stage=summary.get("status", ""), total=max(n, 1), completed=n)
        line = (f"{self.labels[key]}: {summary.get('status')}, {trials_text(summary.get('trials_total', '?'))}"
                + (f" ({trials_text(summary['demonstrations'], 'demonstration')})" if "demonstrations" in summary else "")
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
    """Progress of a sweep: a bar per cell (episodes finished, trials, the stage and last error of its
    latest trial) on a terminal; otherwise, within each episode, the lines :class:`Reporter` prints
    (at each stage change and every ``every`` trials), and a line per finished episode."""

    def __init__(self, cells: dict[str, str], episodes: int, *, tty: bool | None = None, every: int = 50,
                 units: dict[str, str] | None = None):
        self.console = _stderr_console()
        self.tty = self.console.is_terminal if tty is None else tty
        self.units = dict(units or {})
        self.lines = None if self.tty else Reporter(
            {(p, ep): f"{c} episode {ep:03d}" for p, c in cells.items() for ep in range(episodes)}, 0, tty=False,
            every=every, units=units)
        self.cells = cells  # run path -> cell name
        self.done: dict[str, int] = {p: 0 for p in cells}
        self.trials: dict[tuple[str, int], int] = {}
        self.progress = None
        self.tasks: dict[str, Any] = {}
        if self.tty:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            width = max((len(c) for c in cells.values()), default=4)
            self.progress = Progress(TextColumn("{task.fields[cell]:<" + str(width) + "}"), BarColumn(),
                                     MofNCompleteColumn(), TextColumn("episodes, {task.fields[trials]}"),
                                     TextColumn("{task.fields[now]}"), TimeElapsedColumn(), console=self.console,
                                     transient=False)
            self.progress.start()
            for path, cell in cells.items():
                self.tasks[path] = self.progress.add_task("", total=episodes, cell=cell, trials=trials_text(0),
                                                          now="")

    def event(self, kind: str, key, payload) -> None:
        path, ep = key
        if path not in self.cells:
            return
        now = None
        if kind in ("resumed", "trial"):
            self.trials[key] = payload if kind == "resumed" else payload["trials"]
            if kind == "trial":
                now = (f"episode {ep:03d} stage {payload['stage']}, last error "
                       f"{_error_text(payload['error'], self.units.get(payload['stage'], ''))}")
        elif kind == "finished":
            self.done[path] += 1
            self.trials[key] = payload.get("trials_total") or self.trials.get(key, 0)
            now = ""
        if self.lines is not None:
            self.lines.event(kind, key, payload)
        if self.progress is not None:
            total = sum(t for (p, _), t in self.trials.items() if p == path)
            self.progress.update(self.tasks[path], completed=self.done[path], trials=trials_text(total),
                                 **({} if now is None else {"now": now}))

    def close(self) -> None:
        if self.progress is not None:
            self.progress.stop()
            self.progress = None
