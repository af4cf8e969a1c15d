"""``kickctl report``: one self-contained HTML file for a run or a sweep.

Everything is inlined (figures as PNG and kicks as GIF ``data:`` URIs, the style sheet in the
page, no script), so the file opens from disk with no server and can be mailed or filed as it is.
The page is rendered with Jinja2 from ``kickctl/templates/report.html.j2`` (autoescaped).

What it holds (issue 23):

* per run: provenance (commit and dirty flag, versions, host, command line, the root seed and the
  episodes' seeds), the resolved regimen, trials to learn and evaluation errors (mean ± s.e.,
  median, IQM with its bootstrap interval, per episode), error against trial, the evaluation
  kicks on the goal mouth, the learning curves if ``curve.json`` exists, and the best and worst
  evaluation kicks: rendered as GIFs for a PyBullet run (re-simulated from the logged x0 and h,
  :meth:`~kickctl.backends.pybullet.backend.PyBulletBackend.render`), as their logged crossings
  for any other backend (a hardware run's are the motion capture's);
* for a sweep: the grid, the regimen fields that differ between cells, the comparison table, the
  heat map (two grid keys) or box plots, every cell's curves on one figure, then each cell as a run.

The GIFs are rendered in a forked worker process while this one draws the figures (both are
CPU-bound; a report of a 20-episode 4-cell PyBullet sweep takes a few seconds:
``benchmarks/bench_report.py``).
"""

from __future__ import annotations

import base64
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

from kickctl.format import DASH, fmt_iqm, fmt_mean, fmt_value
from kickctl.runs import Run, RunError

__all__ = ["build_report", "write_report", "ReportError", "GIF_SIZE"]

#: GIF width, height and frame rate: a single run's, a sweep cell's (smaller: there are many)
GIF_SIZE = {"run": (320, 240, 20.0), "cell": (240, 180, 12.0)}


class ReportError(RunError):
    """The target is neither a run nor a sweep (reported as one line, exit 2)."""


def _data_uri(path: Path | None, mime: str) -> str | None:
    if path is None or not Path(path).is_file():
        return None
    return f"data:{mime};base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


def _png(path) -> str | None:
    return _data_uri(path, "image/png")


# -- the evidence of one run -------------------------------------------------------------

def _kicks(run: Run) -> list[dict[str, Any]]:
    """Every evaluation kick of every episode, with its episode."""
    out = []
    for i in range(run.episodes()):
        ev = run.evaluation(i)
        for k in (ev or {}).get("conditions", []):
            out.append({**k, "episode": i})
    return out


def _best_worst(kicks: list[dict]) -> list[tuple[str, dict]]:
    scored = [k for k in kicks if k.get("feasible") and k.get("error") is not None]
    if not scored:
        return []
    best = min(scored, key=lambda k: k["error"])
    worst = max(scored, key=lambda k: k["error"])
    return [("best", best)] + ([("worst", worst)] if worst is not best else [])


def _seeds(info: dict, n: int) -> list[dict[str, Any]]:
    from kickctl.training import seeds_for

    try:
        seqs = seeds_for(int(info["seed_entropy"]), n)
    except (KeyError, TypeError, ValueError):
        return []
    return [{"episode": i, "entropy": s.entropy, "spawn_key": list(s.spawn_key)} for i, s in enumerate(seqs)]


def _summary_rows(stats: dict) -> list[dict[str, str]]:
    labels = {"trials_total": "trials to learn", "mean_error": "evaluation mean error (m)",
              "median_error": "evaluation median error (m)", "worst_error": "evaluation worst error (m)",
              "success_rate": "evaluation success rate", "demonstrations": "demonstrations"}
    rows = []
    for m, label in labels.items():
        d = stats["metrics"].get(m) or {}
        r = stats.get("robust", {}).get(m) or {}
        rows.append({"metric": label, "n": d.get("n", 0),
                     "mean": fmt_mean(d, se_digits=2), "median": fmt_value(d.get("median")),
                     "iqr": DASH if not d.get("n") else f"{fmt_value(d['q25'])} – {fmt_value(d['q75'])}",
                     "iqm": "" if not r else fmt_iqm(r)})
    return rows


class _Job:
    """One run's part of the report: its context, the figures to draw and the GIFs to render."""

    def __init__(self, run: Run, role: str, tmp: Path):
        from kickctl.comparison import run_curves, run_stats
        from kickctl.regimen import resolve_regimen

        self.run, self.role, self.tmp = run, role, tmp / run.path.name
        self.tmp.mkdir(parents=True, exist_ok=True)
        info = run.info()
        self.info = info
        self.stats = run_stats(run)
        try:
            self.resolved = resolve_regimen(run.regimen_yaml)
            self.regimen_data = self.resolved.data()
        except Exception:  # a regimen this version no longer reads is still shown as written
            self.resolved, self.regimen_data = None, None
        self.kicks = _kicks(run)
        self.curves = run_curves(run)
        self.backend = info.get("backend")
        self.gifs: list[dict[str, Any]] = []
        for which, k in _best_worst(self.kicks):
            self.gifs.append({"which": which, "kick": k, "path": self.tmp / f"{which}.gif", "uri": None,
                              "error": None})

    def gif_requests(self) -> list[tuple]:
        if self.backend != "pybullet" or self.resolved is None:
            return []
        from kickctl.training import BackendSpec

        spec = BackendSpec.of(self.resolved.regimen)
        w, h, fps = GIF_SIZE[self.role]
        return [(spec, g["kick"]["x0"], g["kick"]["h"], str(g["path"]), w, h, fps) for g in self.gifs]

    def draw(self) -> dict[str, str | None]:
        from kickctl.plots import errors_figure, kicks_figure

        figs: dict[str, str | None] = {}
        dpi = 80 if self.role == "cell" else 90
        figs["kicks"] = _png(_safe(kicks_figure, self.run, self.tmp / "kicks.png", dpi=dpi))
        # a cell: its first three episodes (the figure costs a second for ten); a run: up to ten
        eps = range(min(self.run.episodes(), 3 if self.role == "cell" else 10))
        figs["errors"] = _png(_safe(errors_figure, self.run, self.tmp / "errors.png", eps))
        if any(r["n"] for r in self.curves):
            from kickctl.plots import curves_figure

            figs["curves"] = _png(_safe(curves_figure, [self.run], self.tmp / "curves.png"))
        return figs

    def context(self, figs: dict) -> dict[str, Any]:
        info, run = self.info, self.run
        git = info.get("git") or {}
        ev_rows = []
        for r in self.stats["per_episode"]:
            ev_rows.append({k: fmt_value(r.get(k)) for k in ("episode", "status", "trials_total", "demonstrations",
                                                        "mean_error", "median_error", "worst_error")}
                           | {"converged": "yes" if r["converged"] else "no",
                              "success_rate": "-" if r["success_rate"] is None else f"{r['success_rate']:.0%}"})
        kick_rows = []
        for g in self.gifs:
            k = g["kick"]
            kick_rows.append({"which": g["which"], "episode": k["episode"], "condition": k.get("condition"),
                              "target": k.get("target"), "crossing": k.get("crossing"), "error": k.get("error"),
                              "x0": k.get("x0"), "uri": g["uri"], "render_error": g["error"]})
        curves = [r for r in self.curves if r["n"]]
        return {
            "name": run.path.name, "path": str(run.path), "role": self.role,
            "status": run.status(), "task": info.get("task"), "backend": self.backend,
            "episodes": self.stats["episodes"], "converged": self.stats["converged"],
            "evaluated": self.stats["evaluated"],
            "provenance": [
                ("commit", git.get("commit") or "unknown"),
                ("working tree", "dirty (uncommitted changes)" if git.get("dirty") else
                 "clean" if git.get("dirty") is False else "unknown"),
                ("versions", ", ".join(f"{k} {v}" for k, v in (info.get("versions") or {}).items())),
                ("host", info.get("host")), ("started", info.get("start")), ("ended", info.get("end")),
                ("command", " ".join(info.get("argv") or []) or None),
                *[(f"resumed ({k + 1})", f"{r.get('at', '?')}, was {r.get('was', '?')}: "
                   + (" ".join(r.get("argv") or []) or "-"))
                  for k, r in enumerate(info.get("resumed") or [])],
                ("regimen file", info.get("regimen")),
                ("overrides", ", ".join(info.get("overrides") or []) or "none"),
                ("root seed", info.get("seed_entropy")),
                ("evaluation", " + ".join(self.stats["evaluations"]) or "none"),
            ],
            "seeds": _seeds(info, self.stats["episodes"]),
            "regimen_yaml": run.regimen_yaml.read_text() if run.regimen_yaml.is_file() else "",
            "summary": _summary_rows(self.stats), "per_episode": ev_rows,
            "figures": figs, "kicks": kick_rows, "n_kicks": len(self.kicks),
            "renders": self.backend == "pybullet",
            "curves": [{"trials": r["trials"], "n": r["n"], "median": fmt_value(r["median"]), "q25": fmt_value(r["q25"]),
                        "q75": fmt_value(r["q75"])} for r in curves],
        }


def _safe(fn, *args, **kw):
    """A figure, or None if it cannot be drawn (the report says so rather than failing)."""
    try:
        return fn(*args, **kw)
    except Exception:  # noqa: BLE001 - a figure is never worth losing the report over
        return None


# -- GIFs: rendered in another process while this one draws -------------------------------

def render_gifs(requests: Sequence[tuple]) -> list[str | None]:
    """Render each ``(spec, x0, h, path, width, height, fps)``; per request None or the error."""
    import numpy as np

    from kickctl.training import build_backend, stdout_to_stderr

    backends: dict = {}
    errors: list[str | None] = []
    try:
        for spec, x0, h, path, w, hh, fps in requests:
            try:
                if spec not in backends:
                    backends[spec] = build_backend(spec)
                x = np.array([np.nan if v is None else v for v in x0], float)
                with stdout_to_stderr():
                    backends[spec].render(x, np.asarray(h, float), path, width=w, height=hh, fps=fps)
                errors.append(None)
            except Exception as e:  # noqa: BLE001 - one kick that cannot be rendered is said so in the page
                errors.append(f"{type(e).__name__}: {e}")
    finally:
        for b in backends.values():
            b.close()
    return errors


def _start_gifs(requests: list[tuple]):
    """A future of :func:`render_gifs` in a forked process (None if there is nothing to render)."""
    if not requests:
        return None, None
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context(method))
    return pool, pool.submit(render_gifs, requests)


# -- the page ------------------------------------------------------------------------------

def _environment():
    from jinja2 import Environment, PackageLoader, select_autoescape

    env = Environment(loader=PackageLoader("kickctl", "templates"), autoescape=select_autoescape(["html", "j2"]),
                      trim_blocks=True, lstrip_blocks=True)
    env.filters["num"] = fmt_value
    env.filters["vec"] = lambda v: DASH if v is None else "(" + ", ".join(fmt_value(x) for x in v) + ")"
    return env


def _sweep_context(sweep_path: Path, jobs: list[_Job], tmp: Path) -> dict[str, Any]:
    from kickctl.comparison import cell_label, sweep_table, sweep_trials
    from kickctl.flatten import differing, flatten
    from kickctl.plots import comparison_figure, curves_figure, learned_figure, sweep_heatmap
    from kickctl.runs import open_sweep

    sw = open_sweep(sweep_path)
    rec = sw.record
    table = sweep_table(sweep_path)
    keys = table["keys"] or ["regimen"]
    flats = [flatten(j.regimen_data) if j.regimen_data is not None else {} for j in jobs]
    diff_keys = differing(flats)
    rows = []
    for row in table["cells"]:
        m, r = row["metrics"], row.get("robust") or {}

        def iq(d):
            return DASH if not d else fmt_iqm(d)

        rows.append({"name": row["name"], "labels": [cell_label(row, k) for k in keys], "status": row["status"],
                     "converged": f"{row['converged']}/{row['episodes']}", "trials": sweep_trials(row),
                     "trials_iqm": iq(r.get("trials_total")), "mean_error": fmt_mean(m["mean_error"], se_digits=2),
                     "error_iqm": iq(r.get("mean_error")), "worst_error": fmt_mean(m["worst_error"], se_digits=2),
                     "success": "-" if not m["success_rate"]["n"] else f"{m['success_rate']['mean']:.0%}"})
    runs = [j.run for j in jobs]
    names = [j.run.path.name for j in jobs]
    figs = {}
    if len(table["keys"]) == 2:
        figs["heatmap"] = _png(_safe(sweep_heatmap, table, tmp / "heatmap.png"))
    else:
        figs["comparison"] = _png(_safe(comparison_figure, runs, tmp / "comparison.png"))
    figs["learned"] = _png(_safe(learned_figure, runs, tmp / "learned.png", names=names))
    if any(any(r["n"] for r in j.curves) for j in jobs):
        figs["curves"] = _png(_safe(curves_figure, runs, tmp / "curves.png", labels=names))
    return {
        "path": str(sw.path), "name": sw.path.name, "status": table["status"], "seed": rec.get("seed"),
        "episodes": rec.get("episodes"),
        "grid": [{"key": g.get("key"), "choices": ", ".join(str(v) for v in g.get("values", []))}
                 for g in rec.get("grid", [])],
        "sets": rec.get("sets") or [], "regimens": rec.get("regimens") or [],
        "grid_keys": keys, "rows": rows, "figures": figs,
        "differences": [{"key": k, "values": [f.get(k, "(absent)") for f in flats]} for k in diff_keys],
        "cell_names": names,
        "evaluations": " + ".join(sorted({w for row in table["cells"] for w in row.get("evaluations", [])})) or "none",
    }


def build_report(path: Path | str, *, log=None) -> str:
    """The HTML report of the run or sweep at ``path``; :class:`ReportError` if it is neither."""
    from kickctl.runs import SWEEP_JSON, open_sweep

    path = Path(path)
    if not path.exists():
        raise ReportError(f"no run or sweep at {path}")
    if not path.is_dir():
        raise ReportError(f"{path} is not a run or sweep directory (a file)")
    started = time.perf_counter()
    is_sweep = (path / SWEEP_JSON).is_file()
    if not is_sweep and not (path / "run.json").is_file():
        raise ReportError(f"{path} is neither a run (no run.json) nor a sweep (no {SWEEP_JSON})")
    with tempfile.TemporaryDirectory(prefix="kickctl-report-") as td:
        tmp = Path(td)
        if is_sweep:
            sw = open_sweep(path)
            cell_runs = [sw.path / c["run"] for c in sw.record["cells"]]
            jobs = [_Job(Run.open(p), "cell", tmp / "cells") for p in cell_runs if (p / "run.json").is_file()]
        else:
            jobs = [_Job(Run.open(path), "run", tmp)]
        requests = [r for j in jobs for r in j.gif_requests()]
        pool, future = _start_gifs(requests)
        try:
            figures = [j.draw() for j in jobs]
            sweep = _sweep_context(path, jobs, tmp) if is_sweep else None
            try:
                errors = future.result() if future is not None else []
            except Exception as e:  # noqa: BLE001 - the worker died (e.g. killed): the page says so, without GIFs
                errors = [f"the renderer stopped: {type(e).__name__}: {e}"] * len(requests)
        finally:
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)
        it = iter(errors)
        for j in jobs:
            if j.gif_requests():
                for g in j.gifs:
                    g["error"] = next(it)
                    g["uri"] = None if g["error"] else _data_uri(g["path"], "image/gif")
        runs = [j.context(f) for j, f in zip(jobs, figures)]
        from importlib import metadata

        page = _environment().get_template("report.html.j2").render(
            title=f"kickctl report: {path.name}", sweep=sweep, runs=runs,
            generated={"kickctl": metadata.version("kickctl")})
    if log is not None:
        log(f"report of {path} rendered in {time.perf_counter() - started:.1f} s")
    return page


def write_report(path: Path | str, out: Path | str | None = None, *, log=None) -> Path:
    """Write the report of ``path`` to ``out`` (default ``report.html`` inside it); its path."""
    from kickctl.runs import write_text_atomic

    def check(out: Path) -> Path:
        if out.is_dir():
            raise ReportError(f"-o {out}: is a folder; expected a file to write the report to")
        if not out.parent.is_dir():
            raise ReportError(f"-o {out}: no folder {out.parent}")
        return out

    # a given -o is refused before the page is built (seconds of figures and GIFs), not after
    out = check(Path(out)) if out is not None else None
    page = build_report(path, log=log)  # refuses a path that is no run or sweep
    out = out if out is not None else check(Path(path) / "report.html")
    write_text_atomic(out, page.encode("utf-8"))
    return out

