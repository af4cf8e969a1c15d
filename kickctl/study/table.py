"""One results table of a study: a row per episode of every cell, configs and metrics side by side.

In the spirit of Ray Tune's ``ResultGrid.get_dataframe()``: every report asks this one table, not
the run folders. A row holds

* ``cell``, ``episode``, ``run`` (the run directory), ``regimen`` (the file), ``task``, ``backend``;
* ``config.<key>`` for each override of the cell (``config.stages.0.tolerance``), values as parsed YAML;
* the episode's metrics (:func:`kickctl.comparison.episode_metrics`): ``status``, ``converged``,
  ``trials_total``, ``demonstrations``, ``trials_by_stage``, ``mean_error``, ``median_error``,
  ``worst_error``, ``success_rate``, ``evaluated``;
* ``curve``: ``{t: {"mean_error", "median_error", "worst_error", "success_rate", "final"}}`` from
  the episode's ``curve.json`` (empty without one).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from kickctl.comparison import describe, episode_metrics
from kickctl.runs import Run

__all__ = ["ResultTable"]


def _curve(run: Run, i: int) -> dict[int, dict]:
    out = {}
    for p in (run.curve(i) or {}).get("points", []):
        out[int(p["trials"])] = {k: v for k, v in p.items() if k != "trials"}
    return out


def _rows_of_run(run: Run, cell: str, overrides: dict) -> list[dict[str, Any]]:
    info = run.info()
    rows = []
    for m in episode_metrics(run):
        row = {"cell": cell, "run": str(run.path), "regimen": info.get("regimen"), "task": info.get("task"),
               "backend": info.get("backend")}
        row.update({f"config.{k}": v for k, v in overrides.items()})
        row.update(m)
        row["curve"] = _curve(run, m["episode"])
        rows.append(row)
    return rows


class ResultTable:
    """Rows (dicts), one per episode, in cell order then episode order; queries return new tables."""

    def __init__(self, rows: Iterable[dict[str, Any]], cells: Sequence[str] | None = None):
        self._rows = list(rows)
        self._cells = list(cells) if cells is not None else list(dict.fromkeys(r["cell"] for r in self._rows))

    # -- building ----------------------------------------------------------------------------
    @classmethod
    def from_sweep(cls, path: Path | str) -> "ResultTable":
        """Every cell of the sweep at ``path`` (cells not yet made have no rows)."""
        from kickctl.sweeps import open_sweep

        sweep = open_sweep(path)
        rows, cells = [], []
        for c in sweep.record["cells"]:
            cells.append(c["name"])
            if (sweep.path / c["run"] / "run.json").is_file():
                rows += _rows_of_run(Run.open(sweep.path / c["run"]), c["name"], dict(c.get("overrides") or {}))
        return cls(rows, cells)

    @classmethod
    def from_runs(cls, paths: Sequence[Path | str]) -> "ResultTable":
        """Run directories (each a cell named by its folder, with its parent's name where two share one)
        or sweep folders (their cells), in order."""
        from kickctl.sweeps import SWEEP_JSON

        paths = [Path(p) for p in paths]
        names = [p.name for p in paths]
        rows, cells = [], []
        for p in paths:
            name = p.name if names.count(p.name) == 1 else f"{p.parent.name}/{p.name}"   # two runs of one name
            part = cls.from_sweep(p) if (p / SWEEP_JSON).is_file() else cls(_rows_of_run(Run.open(p), name, {}), [name])
            rows += part._rows
            cells += part._cells
        return cls(rows, cells)

    # -- reading -----------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._rows)

    def __iter__(self):
        return iter(self.rows())

    @property
    def cells(self) -> list[str]:
        """The cell names, in study order (also those with no rows)."""
        return list(self._cells)

    @property
    def columns(self) -> list[str]:
        return list(dict.fromkeys(k for r in self._rows for k in r))

    def rows(self) -> list[dict[str, Any]]:
        """The rows as plain dicts (copies)."""
        return [dict(r) for r in self._rows]

    def column(self, name: str) -> list:
        return [r.get(name) for r in self._rows]

    def filter(self, predicate: Callable[[dict], bool] | None = None, **equal) -> "ResultTable":
        """The rows where ``predicate(row)`` holds and every ``column=value`` of ``equal`` is equal
        (``config.x`` as ``config__x``; ``cell`` may be a list of names)."""
        want = {k.replace("__", "."): v for k, v in equal.items()}

        def keep(r):
            for k, v in want.items():
                if k == "cell" and isinstance(v, (list, tuple, set)):
                    if r.get("cell") not in v:
                        return False
                elif r.get(k) != v:
                    return False
            return predicate is None or predicate(r)

        rows = [r for r in self._rows if keep(r)]
        cells = [c for c in self._cells if any(r["cell"] == c for r in rows)] if (want or predicate) else self._cells
        if "cell" in want:
            names = want["cell"] if isinstance(want["cell"], (list, tuple, set)) else [want["cell"]]
            cells = [c for c in self._cells if c in names]
        return ResultTable(rows, cells)

    def cell(self, name: str) -> "ResultTable":
        if name not in self._cells:
            raise KeyError(f"no cell {name!r} (cells: {', '.join(self._cells)})")
        return self.filter(cell=name)

    def by_cell(self) -> dict[str, "ResultTable"]:
        """``{cell: its rows}``, in study order."""
        return {c: ResultTable([r for r in self._rows if r["cell"] == c], [c]) for c in self._cells}

    def values(self, metric: str) -> list:
        """``metric`` per episode (None where it is missing)."""
        return self.column(metric)

    def describe(self, metric: str) -> dict[str, Any]:
        """:func:`kickctl.comparison.describe` of ``metric`` over the rows: mean, se, n, median, quartiles."""
        return describe(self.values(metric))

    def at(self, t: int, metric: str = "mean_error") -> list:
        """Each episode's curve value of ``metric`` after ``t`` trials (None where the curve lacks it)."""
        return [(r["curve"].get(int(t)) or {}).get(metric) for r in self._rows]

    def checkpoints(self) -> list[int]:
        return sorted({t for r in self._rows for t in r["curve"]})

    def curve(self, metric: str = "mean_error") -> list[dict[str, Any]]:
        """``[{"trials": t, **describe(metric at t)}]`` over the checkpoints any row has."""
        return [{"trials": t, **describe([v for v in self.at(t, metric) if v is not None])}
                for t in self.checkpoints()]

    def summary(self, metrics: Sequence[str] = ("trials_total", "mean_error", "worst_error", "success_rate")
                ) -> list[dict[str, Any]]:
        """One dict per cell: ``cell``, ``episodes``, ``converged``, ``evaluated`` and the
        :meth:`describe` of each metric."""
        out = []
        for name, t in self.by_cell().items():
            out.append({"cell": name, "episodes": len(t), "converged": sum(bool(v) for v in t.column("converged")),
                        "evaluated": sum(bool(v) for v in t.column("evaluated")),
                        **{m: t.describe(m) for m in metrics}})
        return out

    def to_pandas(self):
        """The rows as a pandas DataFrame (pandas is not a kickctl dependency: ImportError without it)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("ResultTable.to_pandas needs pandas (pip install pandas); rows() gives plain "
                              "dicts") from None
        return pd.DataFrame(self.rows())
