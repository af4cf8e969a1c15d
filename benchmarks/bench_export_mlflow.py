"""How long ``kickctl export mlflow`` takes for a 20-episode run, to a local tracking server
(issue 23's target: at most 10 s), and that exporting it again changes nothing.

Run by hand: ``python benchmarks/bench_export_mlflow.py [--run DIR] [--repeat 3]`` (needs the
``mlflow`` extra). It starts ``mlflow server`` on a SQLite store on loopback (stopped at the end) and,
without ``--run``, trains a 20-episode stand-kick run on PyBullet first (``--jobs 2``). Each repeat
exports the run, in a fresh ``kickctl export mlflow`` process, into a new experiment (wall time,
imports included, and the export's own time as it reports it), then exports it again into the same
experiment and counts the MLflow runs and metric points before and after. The machine is shared: the
load average is printed beside the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KICKCTL = [sys.executable, "-c", "from kickctl.cli import main; main()"]


def start_server(root: Path) -> tuple[subprocess.Popen, str]:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    exe = Path(sys.executable).with_name("mlflow")
    proc = subprocess.Popen([str(exe), "server", "--backend-store-uri", f"sqlite:///{root / 'db.sqlite'}",
                             "--artifacts-destination", str(root / "artifacts"), "--host", "127.0.0.1",
                             "--port", str(port)], cwd=root, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    uri = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(f"{uri}/health", timeout=2):
                return proc, uri
        except OSError:
            time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGKILL)
    raise SystemExit("mlflow server did not start")


def counts(uri: str, experiment: str) -> tuple[int, int]:
    from mlflow.tracking import MlflowClient

    c = MlflowClient(tracking_uri=uri)
    exp = c.get_experiment_by_name(experiment)
    runs = c.search_runs([exp.experiment_id], max_results=1000)
    points = sum(len(c.get_metric_history(r.info.run_id, k)) for r in runs for k in r.data.metrics)
    return len(runs), points


def export(run: Path, uri: str, experiment: str) -> dict:
    t = time.perf_counter()
    out = subprocess.run(KICKCTL + ["export", "mlflow", str(run), "--tracking-uri", uri, "--experiment", experiment,
                                    "--json"], check=True, capture_output=True, text=True).stdout
    return {**json.loads(out), "wall": time.perf_counter() - t}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run", type=Path, help="an existing run (default: train a 20-episode one)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as td:
        root = Path(td)
        run = args.run
        if run is None:
            subprocess.run(KICKCTL + ["train", str(ROOT / "regimens" / "stand-kick.yaml"), "--episodes", "20",
                                      "--jobs", "2", "--out", str(root), "--name", "run20"], check=True,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            subprocess.run(KICKCTL + ["evaluate", str(root / "run20")], check=True, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
            run = root / "run20"
        (root / "mlflow").mkdir()
        proc, uri = start_server(root / "mlflow")
        try:
            rows = []
            for i in range(args.repeat):
                first = export(run, uri, f"bench-{i}")
                before = counts(uri, f"bench-{i}")
                again = export(run, uri, f"bench-{i}")
                after = counts(uri, f"bench-{i}")
                rows.append({"first": first, "again": again, "before": before, "after": after})
        finally:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=30)
    load = os.getloadavg()
    eps = json.loads((run / "run.json").read_text())["episodes"] if (run / "run.json").is_file() else "?"
    print(f"kickctl export mlflow {run} ({eps} episodes): {args.repeat} repeats, load average {load[0]:.1f} on "
          f"{os.cpu_count()} cores")
    for label, key in (("first export, wall (s)", ("first", "wall")), ("first export, export (s)", ("first", "seconds")),
                       ("second export, wall (s)", ("again", "wall")), ("second export, export (s)", ("again", "seconds"))):
        v = [r[key[0]][key[1]] for r in rows]
        print(f"{label:<28} median {statistics.median(v):6.2f}  min {min(v):6.2f}  max {max(v):6.2f}")
    r = rows[0]
    print(f"MLflow runs / metric points after the first export {r['before']}, after the second {r['after']}; "
          f"the second created {r['again']['runs_created']} runs, logged {r['again']['metric_points']} points, "
          f"{r['again']['artifacts']} artifacts")
    print("target: a 20-episode run exports in <= 10 s; the second export changes nothing")


if __name__ == "__main__":
    main()
