"""Runs and sweeps to an MLflow tracking server (``kickctl export mlflow``, ``train|sweep --mlflow``).

Layout on the server, in one experiment (default ``kickctl``):

* a **parent** MLflow run per kickctl run (a sweep: per cell), tagged ``kickctl.run_id``;
* a **child** MLflow run per episode, nested under it (``mlflow.parentRunId``), tagged
  ``kickctl.run_id`` and ``kickctl.episode``.

Both carry the flattened resolved regimen as params (:func:`kickctl.flatten.flatten`, so MLflow's
comparison shows the fields that differ) and the tags ``seed``, ``backend``, ``commit`` (and
``dirty``, ``task``, ``host``, ``sweep``). A child's metrics are ``error`` per trial (step = the
trial's index; an infeasible trial has none) and ``stage`` per trial, the episode's figures
(``trials_total``, ``converged``, ``eval_mean_error`` ...) and its learning curve
(``curve_mean_error``, step = trials) if ``curve.json`` exists; its artifacts are the trial log and
the episode's evaluation, summary and curve files. A parent's metrics are the figures across
episodes (mean and IQM); its artifacts the run's figures, ``regimen.yaml``, ``run.json`` and
``summary.json``.

Idempotent: runs are found by their tags, never made twice; a metric point is logged only if its
(key, step) is not on the server, a param only if absent, an artifact only if absent or of another
size. Exporting twice changes nothing; exporting a run that has grown adds what is new, which is
how ``--mlflow`` logs as training goes (:class:`LiveExport`).

Trial logs are read with :meth:`kickctl.runs.Run.trials`.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any, Callable, Iterable

from kickctl.runs import Run, RunError

__all__ = ["ExportError", "MlflowUnavailable", "MlflowMissing", "Exporter", "export", "LiveExport", "run_key"]

#: tags that key the MLflow runs
RUN_TAG, EPISODE_TAG, KIND_TAG = "kickctl.run_id", "kickctl.episode", "kickctl.kind"
#: the most entities of one log_batch request (MLflow's limits: 1000 metrics, 100 params, 100 tags)
_METRICS_PER_BATCH, _PARAMS_PER_BATCH = 1000, 100
#: the episode figures logged as metrics (step 0), from summary.json and evaluation.json
EPISODE_FIGURES = {"trials_total": ("summary", "trials_total"), "demonstrations": ("summary", "demonstrations"),
                   "converged": ("summary", "converged"), "eval_mean_error": ("evaluation", "mean_error"),
                   "eval_median_error": ("evaluation", "median_error"),
                   "eval_worst_error": ("evaluation", "worst_error"),
                   "eval_success_rate": ("evaluation", "success_rate"),
                   "eval_n_infeasible": ("evaluation", "n_infeasible")}


class ExportError(RunError):
    """The target is not a run or a sweep (bad input: exit 2)."""


class MlflowUnavailable(RuntimeError):
    """MLflow cannot be used: the tracking server cannot be reached (exit 1), or MLflow is missing (:class:`MlflowMissing`, exit 2)."""


class MlflowMissing(MlflowUnavailable):
    """MLflow itself is not installed (the ``mlflow`` extra): bad set-up, not a failed export."""


def run_key(run: Run) -> str:
    """The key of a kickctl run on the server: its name and start time (the same after --resume,
    and for a copy of the run directory)."""
    info = run.info()
    return f"{info.get('name') or run.path.name}@{info.get('start')}"


def _number(v) -> float | None:
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, (int, float)) and math.isfinite(float(v)):
        return float(v)
    return None


def _client(tracking_uri: str):
    # fail in seconds, not minutes, when the server is not there (MLflow retries 7 times by default)
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "2")
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR", "1")
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_TIMEOUT", "30")
    try:
        from mlflow.tracking import MlflowClient
    except ImportError:
        raise MlflowMissing("MLflow is not installed, the 'mlflow' extra of kickctl: pip install -e '.[mlflow]'") from None
    return MlflowClient(tracking_uri=tracking_uri)


class Exporter:
    """A connection to a tracking server and an experiment; :meth:`run` exports one kickctl run."""

    def __init__(self, tracking_uri: str, experiment: str = "kickctl"):
        self.client = _client(tracking_uri)
        self.tracking_uri = tracking_uri
        try:
            exp = self.client.get_experiment_by_name(experiment)
            self.experiment_id = exp.experiment_id if exp is not None else self.client.create_experiment(experiment)
        except Exception as e:  # noqa: BLE001 - whatever MLflow raises for a server it cannot use
            raise MlflowUnavailable(f"MLflow tracking server {tracking_uri}: {_short(e)}") from None
        self.experiment = experiment

    # -- finding runs -------------------------------------------------------------------
    def _find(self, key: str) -> dict[str, Any]:
        """{"parent": Run | None, "episodes": {i: Run}} of the kickctl run keyed ``key``."""
        found = {"parent": None, "episodes": {}}
        token = None
        while True:
            page = self.client.search_runs([self.experiment_id], filter_string=f"tags.`{RUN_TAG}` = '{key}'",
                                           max_results=1000, page_token=token)
            for r in page:
                if r.data.tags.get(KIND_TAG) == "episode":
                    found["episodes"][int(r.data.tags[EPISODE_TAG])] = r
                elif r.data.tags.get(KIND_TAG) == "run":
                    found["parent"] = r
            token = page.token
            if not token:
                return found

    # -- logging ------------------------------------------------------------------------
    def _log(self, mlrun, params: dict[str, str], metrics: Iterable[tuple[str, float, int]], t0_ms: int) -> int:
        """Log the params absent from ``mlrun`` and the (key, value, step) points whose (key, step) it
        lacks; the number of metric points logged."""
        from mlflow.entities import Metric, Param

        run_id = mlrun.info.run_id
        have_params = mlrun.data.params
        new_params = [Param(k, v) for k, v in params.items() if k not in have_params]
        points = list(metrics)
        have: dict[str, set[int]] = {}
        stepped = {k for k, _, step in points if step != 0}
        for key in {k for k, _, _ in points}:
            if key not in mlrun.data.metrics:
                have[key] = set()
            elif key in stepped:  # a series: which of its steps the server has
                have[key] = {m.step for m in self.client.get_metric_history(run_id, key)}
            else:  # a figure, only ever logged at step 0
                have[key] = {0}
        new = [Metric(k, v, t0_ms + step, step) for k, v, step in points if step not in have[k]]
        # as few requests as MLflow's limits allow: up to 100 params and 1000 entities in all per batch
        ps, ms = list(new_params), list(new)
        while ps or ms:
            p_part = ps[:_PARAMS_PER_BATCH]
            m_part = ms[:_METRICS_PER_BATCH - len(p_part)]
            self.client.log_batch(run_id, params=p_part, metrics=m_part)
            ps, ms = ps[len(p_part):], ms[len(m_part):]
        return len(new)

    def _artifacts(self, run_id: str, files: Iterable[tuple[Path, str | None]], *, fresh: bool = False) -> int:
        """Upload each (file, folder) absent from the run or of another size (``fresh``: a run just
        made, which has none); how many were uploaded."""
        listed: dict[str | None, dict[str, int | None]] = {}
        n = 0
        for path, folder in files:
            if not path.is_file():
                continue
            if fresh:
                listed.setdefault(folder, {})
            if folder not in listed:
                listed[folder] = {Path(a.path).name: a.file_size for a in self.client.list_artifacts(run_id, folder)}
            if listed[folder].get(path.name) == path.stat().st_size:
                continue
            self.client.log_artifact(run_id, str(path), folder)
            n += 1
        return n

    def _terminate(self, mlrun, status: str) -> None:
        if mlrun.info.status != status:  # once: ending it again would move its end time
            self.client.set_terminated(mlrun.info.run_id, status)

    def _create(self, tags: dict[str, str]):
        return self.client.create_run(self.experiment_id, tags=tags,
                                      run_name=tags.get("mlflow.runName"))

    # -- one kickctl run ----------------------------------------------------------------
    def run(self, run: Run, *, episodes: Iterable[int] | None = None, whole: bool = True) -> dict[str, int]:
        """Export ``run`` (the given ``episodes``, default all; with ``whole`` also the parent's figures
        and artifacts). Returns counts of what was created or logged."""
        from kickctl.comparison import episode_metrics
        from kickctl.flatten import flatten
        from kickctl.regimen import resolve_regimen
        from kickctl.stats import iqm

        info = run.info()
        key = run_key(run)
        try:
            params = flatten(resolve_regimen(run.regimen_yaml).data())
        except Exception:  # noqa: BLE001 - a regimen this version no longer reads: its text stands in
            params = {"regimen": run.regimen_yaml.read_text()[:6000]}
        params = {k[:250]: v[:6000] for k, v in params.items()}
        git = info.get("git") or {}
        tags = {RUN_TAG: key, "seed": str(info.get("seed_entropy")), "backend": str(info.get("backend")),
                "commit": str(git.get("commit")), "dirty": str(git.get("dirty")), "task": str(info.get("task")),
                "host": str(info.get("host")), "kickctl.path": str(run.path.resolve())}
        if info.get("sweep"):
            tags["sweep"] = Path(info["sweep"]).name
        t0_ms = _start_ms(info)
        counts = {"runs_created": 0, "metric_points": 0, "artifacts": 0}
        found = self._find(key)
        parent = found["parent"]
        parent_fresh = parent is None
        if parent_fresh:
            parent = self._create({**tags, KIND_TAG: "run", "mlflow.runName": run.path.name})
            counts["runs_created"] += 1
        parent_id = parent.info.run_id
        rows = {r["episode"]: r for r in episode_metrics(run)}

        def episode(i: int) -> dict[str, int]:
            n = {"runs_created": 0, "metric_points": 0, "artifacts": 0}
            child = found["episodes"].get(i)
            fresh = child is None
            if fresh:
                child = self._create({**tags, KIND_TAG: "episode", EPISODE_TAG: str(i), "mlflow.parentRunId": parent_id,
                                      "mlflow.runName": f"{run.path.name}/episode-{i:03d}", "episode": str(i)})
                n["runs_created"] += 1
            n["metric_points"] += self._log(child, params, self._episode_points(run, i), t0_ms)
            d = run.episode_dir(i)
            n["artifacts"] += self._artifacts(child.info.run_id, [
                (run.trials_path(i), None), (d / "summary.json", None), (d / "evaluation.json", None),
                (d / "curve.json", None)], fresh=fresh)
            if rows[i]["status"] in ("completed", "not_converged", "failed"):
                self._terminate(child, "FAILED" if rows[i]["status"] == "failed" else "FINISHED")
            return n

        eps = list(range(run.episodes()) if episodes is None else episodes)
        # the requests of different episodes are independent and mostly waiting on the server: a few at once
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=min(4, max(1, len(eps)))) as pool:
            for n in pool.map(episode, eps):
                for k, v in n.items():
                    counts[k] += v
        if whole:
            points = []
            done = list(rows.values())
            for name, metric in (("trials_total", "trials_total"), ("eval_mean_error", "mean_error"),
                                 ("eval_worst_error", "worst_error"), ("eval_success_rate", "success_rate")):
                vals = [v for v in (_number(r[metric]) for r in done) if v is not None]
                if vals:
                    points += [(f"{name}_mean", sum(vals) / len(vals), 0), (f"{name}_iqm", iqm(vals), 0)]
            if done:
                points.append(("converged_fraction", sum(r["converged"] for r in done) / len(done), 0))
            counts["metric_points"] += self._log(parent, params, points, t0_ms)
            figs = sorted(run.figures.glob("*.png")) if run.figures.is_dir() else []
            counts["artifacts"] += self._artifacts(parent_id, [(run.regimen_yaml, None), (run.run_json, None),
                                                               (run.summary_json, None)]
                                                   + [(f, "figures") for f in figs], fresh=parent_fresh)
            status = run.status()
            if status in ("completed", "failed", "interrupted"):
                self._terminate(parent, {"completed": "FINISHED", "failed": "FAILED"}.get(status, "KILLED"))
        return counts

    @staticmethod
    def _episode_points(run: Run, i: int) -> list[tuple[str, float, int]]:
        points = []
        for r in run.trials(i):
            step = r.trial
            points.append(("stage", float(r.stage), step))
            e = _number(r.error)
            if e is not None:
                points.append(("error", e, step))
        sources = {"summary": run.episode_summary(i) or {}, "evaluation": run.evaluation(i) or {}}
        for name, (src, field) in EPISODE_FIGURES.items():
            v = _number(sources[src].get(field))
            if v is not None:
                points.append((name, v, 0))
        for p in (run.curve(i) or {}).get("points", []):
            v = _number(p.get("mean_error"))
            if v is not None:
                points.append(("curve_mean_error", v, int(p["trials"])))
        return points


def _quiet():
    """MLflow prints a "View run ... at: URL" line on stdout as it ends a run: stdout is for results."""
    import contextlib
    import sys

    return contextlib.redirect_stdout(sys.stderr)


def _start_ms(info: dict) -> int:
    import datetime as dt

    try:
        return int(dt.datetime.fromisoformat(info["start"]).timestamp() * 1000)
    except (KeyError, TypeError, ValueError):
        return 0


def _short(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return f"{type(e).__name__}: {text[0][:300] if text else ''}"


def targets(path: Path | str) -> list[Run]:
    """The runs of ``path``: a run, or a sweep's cells; :class:`ExportError` if neither."""
    from kickctl.sweeps import SWEEP_JSON, open_sweep

    path = Path(path)
    if not path.is_dir():
        raise ExportError(f"no run or sweep at {path}" if not path.exists() else f"{path} is not a run or sweep directory")
    if (path / SWEEP_JSON).is_file():
        sw = open_sweep(path)
        return [Run.open(sw.path / c["run"]) for c in sw.record["cells"] if (sw.path / c["run"] / "run.json").is_file()]
    if not (path / "run.json").is_file():
        raise ExportError(f"{path} is neither a run (no run.json) nor a sweep (no {SWEEP_JSON})")
    return [Run.open(path)]


def export(path: Path | str, tracking_uri: str, experiment: str = "kickctl") -> dict[str, Any]:
    """Export the run or sweep at ``path``; counts and the wall time."""
    runs = targets(path)
    t0 = time.perf_counter()
    total = {"runs_created": 0, "metric_points": 0, "artifacts": 0}
    with _quiet():
        ex = Exporter(tracking_uri, experiment)
        try:
            for run in runs:
                for k, v in ex.run(run).items():
                    total[k] += v
        except RunError:
            raise
        except Exception as e:  # noqa: BLE001
            raise MlflowUnavailable(f"MLflow tracking server {tracking_uri}: {_short(e)}") from None
    return {**total, "runs": len(runs), "experiment": experiment, "experiment_id": ex.experiment_id,
            "seconds": time.perf_counter() - t0}


class LiveExport:
    """``--mlflow``: log runs as they train. Wrap the engine's progress callback with :meth:`progress`;
    every ``every`` trials of an episode and when it ends, what is new in its log is sent; call
    :meth:`finish` with each run at the end (evaluation, figures, the parent). A failure to log is
    warned about once (through ``warn``) and never stops training: ``kickctl export mlflow`` sends
    the rest later, as the export is idempotent."""

    def __init__(self, tracking_uri: str, experiment: str | None = None, *, warn: Callable[[str], None] = print,
                 every: int = 25):
        # the experiment: as given, else MLflow's own MLFLOW_EXPERIMENT_NAME, else kickctl
        experiment = experiment or os.environ.get("MLFLOW_EXPERIMENT_NAME") or "kickctl"
        with _quiet():
            self.exporter = Exporter(tracking_uri, experiment)  # MlflowUnavailable now, before any trial
        self.warn, self.every = warn, every
        self.failed = False
        self.runs: dict[str, Run] = {}

    def _send(self, path: str, episodes=None, whole=False) -> None:
        if self.failed:
            return
        try:
            run = self.runs.setdefault(path, Run(Path(path)))
            with _quiet():
                self.exporter.run(run, episodes=episodes, whole=whole)
        except Exception as e:  # noqa: BLE001 - never worth losing a run over
            self.failed = True
            self.warn(f"warning: MLflow logging stopped ({_short(e)}); the run goes on. Later: kickctl export "
                      f"mlflow {path} --tracking-uri {self.exporter.tracking_uri}")

    def progress(self, inner=None):
        def on_event(kind: str, key, payload) -> None:
            if inner is not None:
                inner(kind, key, payload)
            if kind not in ("trial", "finished") or not (isinstance(key, tuple) and len(key) == 2):
                return
            path, ep = key
            if kind == "finished" or (isinstance(payload, dict) and (payload.get("trials") or 0) % self.every == 0):
                self._send(str(path), [int(ep)])
        return on_event

    def finish(self, run: Run) -> None:
        self._send(str(run.path), None, True)
