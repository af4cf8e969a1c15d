"""How far another CPU moves a replayed episode: the measurement behind the replay tolerance.

Every golden case (tests/support/golden.py) is replayed, teacher-forced, in a fresh process
under each setting below, which stands in for another x86-64 CPU on this one: other
OpenBLAS kernels (``OPENBLAS_CORETYPE``) and numpy dispatching to older SIMD code
(``NPY_DISABLE_CPU_FEATURES``), both set before numpy is imported. The comparator records,
per field, the largest deviation from the recording as a fraction of the field's declared
range (outcomes and evaluations: relative to max(1, |value|)); nothing is refused, so the
table shows what the tolerance (kickctl.record.REPLAY_TOLERANCE) has to allow.

    python benchmarks/bench_replay.py [--cases NAME,...] [--settings NAME,...]

Prints one table: a row per field, a column per setting (the largest deviation over all
cases), and the replay's wall time per setting.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: name -> environment: the other CPUs this machine can stand in for
SETTINGS = {
    "this machine": {},
    "Haswell BLAS": {"OPENBLAS_CORETYPE": "Haswell"},
    "Sandybridge BLAS, no AVX2/AVX-512 numpy": {"OPENBLAS_CORETYPE": "Sandybridge",
                                                "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"},
    "Zen BLAS, no AVX-512 numpy": {"OPENBLAS_CORETYPE": "Zen",
                                   "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"},
}

_CHILD = """
import json, sys
sys.path.insert(0, {root!r})
from tests.support.golden import CASES, replay_case
worst = {{}}
names = {names!r} or list(CASES)
for n in names:
    replay_case(n, exact=False, worst=worst)
print(json.dumps(worst))
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", default="", help="comma-separated case names (default: all)")
    ap.add_argument("--settings", default="", help="comma-separated setting names (default: all)")
    args = ap.parse_args(argv)
    names = [n for n in args.cases.split(",") if n]
    settings = {k: v for k, v in SETTINGS.items() if not args.settings or k in args.settings.split(",")}
    cols, times = {}, {}
    for label, env in settings.items():
        t0 = time.perf_counter()
        e = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES")}
        e.update(env)
        out = subprocess.run([sys.executable, "-c", _CHILD.format(root=str(ROOT), names=names)], env=e,
                             capture_output=True, text=True, cwd=ROOT)
        times[label] = time.perf_counter() - t0
        if out.returncode != 0:
            print(f"{label}: the replay failed:\n{out.stderr[-3000:]}", file=sys.stderr)
            return 1
        cols[label] = json.loads(out.stdout.strip().splitlines()[-1])
    fields = sorted({f for c in cols.values() for f in c})
    head = ["field"] + list(cols)
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for f in fields:
        print(f"| {f} | " + " | ".join(f"{cols[c].get(f, 0.0):.2g}" for c in cols) + " |")
    print("| wall time (s) | " + " | ".join(f"{times[c]:.0f}" for c in cols) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
