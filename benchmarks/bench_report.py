"""How long ``kickctl report`` takes, and how large the page is, for a 20-episode 4-cell PyBullet sweep
(issue 23's target: at most 10 s and 5 MB).

Run by hand: ``python benchmarks/bench_report.py [--sweep DIR] [--repeat 3]``. Without ``--sweep`` it
first trains the sweep (stand-kick on PyBullet, ``--grid stages.0.tolerance=0.05,0.1 --grid
learner.max_neighbors=20,40 --episodes 20 --jobs 2``, about a minute on 2 cores), in a temporary folder.
Each measurement is a fresh ``kickctl report`` process (imports included, as a user waits for it):
wall time, the CPU time of it and its children (the GIF worker), and the page's size. The machine is
shared: the load average is printed beside the numbers; read the CPU time when it is high.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KICKCTL = [sys.executable, "-c", "from kickctl.cli import main; main()"]


def make_sweep(out: Path) -> Path:
    cmd = KICKCTL + ["sweep", str(ROOT / "regimens" / "stand-kick.yaml"), "--grid", "stages.0.tolerance=0.05,0.1",
                     "--grid", "learner.max_neighbors=20,40", "--episodes", "20", "--jobs", "2", "--out", str(out),
                     "--name", "bench"]
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    print(f"trained the sweep in {time.perf_counter() - t:.0f} s: {' '.join(cmd[3:])}")
    return out / "bench"


def measure(sweep: Path, out: Path) -> dict:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run(KICKCTL + ["report", str(sweep), "-o", str(out)], check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall": wall, "cpu": cpu, "mb": out.stat().st_size / 1e6}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sweep", type=Path, help="an existing sweep folder (default: train one)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as td:
        sweep = args.sweep or make_sweep(Path(td))
        rows = [measure(sweep, Path(td) / f"report-{i}.html") for i in range(args.repeat)]
    load = os.getloadavg()
    print(f"kickctl report {sweep}: {args.repeat} fresh processes, load average {load[0]:.1f} on "
          f"{os.cpu_count()} cores")
    print(f"{'':<10} {'median':>8} {'min':>8} {'max':>8}")
    for key, unit in (("wall", "s"), ("cpu", "s"), ("mb", "MB")):
        v = [r[key] for r in rows]
        print(f"{key + ' (' + unit + ')':<10} {statistics.median(v):>8.2f} {min(v):>8.2f} {max(v):>8.2f}")
    print("targets: wall <= 10 s, size <= 5 MB")


if __name__ == "__main__":
    main()
