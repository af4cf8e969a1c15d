"""Transfer with ``--init-from``: from simulation to the (emulated) cell, and from a moved goal (docs/transfer.md).

Run by hand; it writes docs/transfer.md from the runs it makes (a finished study or run is reused, a
stopped one resumed, both only when the fingerprint of the resolved regimen matches: :mod:`kickctl.study`)::

    python benchmarks/transfer.py --jobs 2 --out /work/runs-22

Two transfers, each learned with the task's default learner (the Gaussian-process forward model, whose
first stage takes the carried trials as experiences of another world) and with LWR (whose first stage
aims the carried model), and each against learning from scratch in the new world:

* **simulation -> cell** (stand task, tracker noise): the source runs on the PyBullet backend; the new
  world is the hardware backend driving an emulated cell (``kickctl bridge --emulate``: the PyBullet
  stand scene behind the bridge protocol, seen by the emulated motion tracker and its flight fit,
  within the cell's acceleration and jerk limits), started by this script on loopback;
* **9 m -> 11 m** (rolling task, one stage): the goal moved 2 m back.

Every episode ``i`` of an initialised run starts from episode ``i`` of its source run (same root seed).
Root seed 2031 chose nothing: the transfer's design (the source input, :data:`kickctl.learning.gp.SOURCE_FLAG`,
and the refit schedule) was fixed before any of these runs, and this seed is used by no other report.
The prose is ``benchmarks/reports/transfer.md.j2``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report_common import ROOT, render, stderr_log  # noqa: E402  (a script beside it, not a package)

from kickctl.compare import rank_test
from kickctl.study import Cell, FingerprintMismatch, ResultTable, Study, run_initialised, run_study
from kickctl.study.markdown import fmt_mean, fmt_p

SEED = 2031
EPISODES = 20
#: the loopback port of the emulated cell this script serves
PORT = 47391
BRIDGE = f"backend_options.bridge=tcp://127.0.0.1:{PORT}"
R = "regimens/"
#: (key, title, unit, metres -> unit, target's trials ratio, learners: (run name, label, regimen of the
#:  source and of the new world, the new world's overrides, the initialised run's regimen))
TRANSFERS = (
    ("sim-to-cell", "Simulation to the cell (stand task, tracker noise)", "cm", 100.0, 0.5, (
        ("gp", "GP forward (default)", R + "stand-kick-noisy-gp.yaml", (("backend", "hardware"),), None),
        ("gp-sure", "GP forward, `stop: predicted-error`", R + "stand-kick-noisy-gp-sure.yaml",
         (("backend", "hardware"),), None),
        ("lwr", "LWR", R + "stand-kick-noisy-improved.yaml", (("backend", "hardware"),), None))),
    ("moved-goal", "9 m to 11 m (rolling task, one stage)", "m", 1.0, 0.5, (
        ("gp", "GP forward (default)", R + "one-stage-gp.yaml", (("goal.distance", "11"),), None),
        ("gp-sure", "GP forward, `stop: predicted-error`", R + "one-stage-gp-sure.yaml", (("goal.distance", "11"),),
         None),
        ("lwr", "LWR", R + "one-stage-improved.yaml", (("goal.distance", "11"),), R + "one-stage-relearn.yaml"))),
)


def run_transfer(key: str, learners, out: Path, seed: int, episodes: int, jobs: int, log) -> dict[str, dict]:
    """The three runs of each learner: the source, the new world from scratch, the new world initialised.
    Returns, per learner label, the three run paths."""
    hardware = key == "sim-to-cell"
    sources = Study(tuple(Cell(reg, (), f"{slug}-source") for slug, _, reg, _, _ in learners), seed=seed,
                    episodes=episodes)
    src = run_study(sources, out, f"{key}-source-{seed}", jobs=jobs, log=log)
    log(f"{key} sources: {src.how} {src.path}")
    scratch = Study(tuple(Cell(reg, () if hardware else ov, f"{slug}-scratch") for slug, _, reg, ov, _ in learners),
                    seed=seed, episodes=episodes, backend="hardware" if hardware else None,
                    sets=(BRIDGE,) if hardware else ())
    new = run_study(scratch, out, f"{key}-scratch-{seed}", jobs=1 if hardware else jobs, log=log)
    log(f"{key} from scratch: {new.how} {new.path}")
    paths = {}
    for slug, lab, reg, ov, init_reg in learners:
        name = f"{slug}-init"
        extra = ((("backend_options.bridge", f"tcp://127.0.0.1:{PORT}"),) if hardware else ())
        run = run_initialised(out / f"{key}-init-{seed}", name, Cell(str(ROOT / (init_reg or reg)), ov + extra, name),
                              source=src.path / f"{slug}-source", seed=seed, episodes=episodes, jobs=jobs,
                              log=log)
        log(f"{key} {lab} initialised: {run.path}")
        paths[lab] = {"source": src.path / f"{slug}-source", "scratch": new.path / f"{slug}-scratch",
                      "init": run.path, "init_regimen": init_reg or reg}
    return paths


def section(key: str, title: str, unit: str, scale: float, target: float, paths: dict[str, dict]) -> dict:
    """One transfer's numbers for the template: a row per learner and world, paired per-seed trial ratios."""
    rows, learners = [], []
    for lab, p in paths.items():
        tabs = {w: ResultTable.from_runs([p[w]]) for w in ("source", "scratch", "init")}
        for w, what in (("source", "source world"), ("scratch", "new world, from scratch"),
                        ("init", "new world, `--init-from` the source")):
            t = tabs[w]
            rows.append(f"| {lab} | {what} | {sum(bool(v) for v in t.column('converged'))}/{len(t)} | "
                        f"{fmt_mean(t.describe('trials_total'), 3, se_digits=2, median=True)} | "
                        f"{fmt_mean(t.describe('mean_error'), 3, se_digits=2, median=True, scale=scale)} | "
                        f"{fmt_mean(t.describe('worst_error'), 3, se_digits=2, median=True, scale=scale)} |")
        a, b = tabs["scratch"], tabs["init"]
        ta, tb = a.values("trials_total"), b.values("trials_total")
        ratio = sum(tb) / sum(ta)
        per_seed = [f"{x}/{y}" for x, y in zip(tb, ta)]
        first8 = list(zip(tb[:8], ta[:8]))
        k = len(first8)
        learners.append({
            "label": lab, "init_regimen": p["init_regimen"],
            "ratio": f"{ratio:.2f}", "met": ratio <= target,
            "no_more": sum(x <= y for x, y in zip(tb, ta)), "n": len(ta),
            "no_more8": sum(x <= y for x, y in first8), "k": k, "ratio8": f"{sum(x for x, _ in first8) / sum(y for _, y in first8):.2f}",
            "per_seed": ", ".join(per_seed),
            "p_trials": fmt_p(rank_test(ta, tb)),
            "p_error": fmt_p(rank_test(a.values("mean_error"), b.values("mean_error"))),
            "p_worst": fmt_p(rank_test(a.values("worst_error"), b.values("worst_error"))),
            "error_ratio": f"{b.describe('mean_error')['mean'] / a.describe('mean_error')['mean']:.2f}",
            "paths": {w: str(p[w]) for w in ("source", "scratch", "init")},
        })
    return {"key": key, "title": title, "unit": unit, "rows": rows, "learners": learners, "target": target}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=SEED)
    ap.add_argument("--episodes", type=int, default=EPISODES)
    ap.add_argument("--out", type=Path, default=ROOT / "runs")
    ap.add_argument("--doc", type=Path, default=ROOT / "docs" / "transfer.md")
    a = ap.parse_args()
    log = stderr_log()
    from kickctl.backends.hardware.emulator import NOISY_TRACKER, EmulatedCell, PyBulletWorld

    sections = []
    with EmulatedCell(PyBulletWorld, port=PORT, tracker=NOISY_TRACKER, seed=0):
        for key, title, unit, scale, target, learners in TRANSFERS:
            try:
                paths = run_transfer(key, learners, a.out, a.seed, a.episodes, a.jobs, log)
            except FingerprintMismatch as e:
                raise SystemExit(f"{e}\ngive another --out") from None
            sections.append(section(key, title, unit, scale, target, paths))
    now = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    cmd = f"python benchmarks/transfer.py --jobs {a.jobs} --seed {a.seed} --episodes {a.episodes} --out {a.out}"
    a.doc.write_text(render("transfer.md.j2", cmd=cmd, now=now, seed=a.seed, episodes=a.episodes,
                            sections=sections))
    print(f"wrote {a.doc}")


if __name__ == "__main__":
    main()
