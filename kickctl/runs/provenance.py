"""What made a run: the library versions, the git state, the machine and the time.

:func:`machine_fingerprint` names what decides the last bits of floating-point results; it is
recorded in ``run.json`` and each episode's summary, and compared by the golden tests.
"""

from __future__ import annotations

import datetime as _dt
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

__all__ = ["versions", "machine_fingerprint", "git_state", "now_iso"]


def versions() -> dict[str, str | None]:
    """Versions of kickctl and of the libraries that decide its numbers."""
    from importlib import metadata

    out: dict[str, str | None] = {"python": sys.version.split()[0]}
    for pkg in ("kickctl", "numpy", "scipy", "scikit-learn", "pybullet"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    return out


def _numpy_simd() -> tuple[list[str], list[str]]:
    """The SIMD extensions numpy dispatches to on this CPU (sorted) and its build's baseline.

    Read from ``numpy.show_config(mode="dicts")``, numpy's public account of them (its "found"
    are the dispatch targets this CPU supports, less any ``NPY_DISABLE_CPU_FEATURES`` names); it
    leaves out an empty list, so an absent key is none.
    """
    import numpy as np

    simd = np.show_config(mode="dicts").get("SIMD Extensions", {})
    return sorted(simd.get("found", ())), list(simd.get("baseline", ()))


def machine_fingerprint() -> dict[str, Any]:
    """What decides the last bits of this process's floating-point results: the CPU, the SIMD code
    numpy dispatches to, the BLAS kernels, libm (glibc) and the numeric libraries' versions.

    Two processes with the same fingerprint compute the same bits (a free-running episode repeats
    byte for byte); with different ones, only the same decisions (see :mod:`kickctl.record`).
    """
    import platform

    cpu = "unknown"
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    blas: list[dict] = []
    try:
        import scipy.linalg  # noqa: F401  (loads scipy's own BLAS, so that the list does not depend on what ran)
        from threadpoolctl import threadpool_info

        blas = sorted(({k: d.get(k) for k in ("internal_api", "version", "architecture")}
                       for d in threadpool_info() if d.get("user_api") == "blas"), key=lambda d: json.dumps(d))
    except ImportError:  # without threadpoolctl the BLAS kernel is unknown: never the same machine
        blas = [{"internal_api": "unknown"}]
    simd, baseline = _numpy_simd()
    return {
        "machine": platform.machine(), "cpu": cpu, "numpy_simd": simd, "numpy_baseline": baseline,
        "blas": blas, "libc": "-".join(platform.libc_ver()), "versions": versions(),
    }


def git_state(cwd: Path | None = None) -> dict[str, Any]:
    """The git commit of the kickctl source tree and whether it has uncommitted changes."""
    where = cwd or Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True,
                                timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=where,
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip() != ""
        return {"commit": commit, "dirty": dirty}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def now_iso() -> str:
    """The time now, UTC, ISO 8601 to the second (``run.json``'s ``start`` and ``end``)."""
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
