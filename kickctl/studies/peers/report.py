"""The peers study's report: ``templates/peers.md.j2`` filled in with its sections (:mod:`.tables`),
the compute per trial (:mod:`.measures`) and the wall times."""

from __future__ import annotations

import platform
from pathlib import Path

from kickctl.studies import TEMPLATES
from kickctl.studies.peers.cells import CHECKPOINTS, METHODS, TASKS, TUNE, TUNED, TUNING_SEED, creps_at
from kickctl.studies.peers.tables import (PEERS_21, PICK_AT, peer_targets_lines, pick_lines, targets_lines,
                                          task_section, why_lines, wins_lines)
from kickctl.study.common import flow as _flow, render

__all__ = ["write_report"]


def _cost_range(row: dict | None) -> str:
    """A compute row's range over memory sizes, in seconds ("unmeasured" if the method did not run)."""
    return f"{min(row.values()) / 1e3:.2g}-{max(row.values()) / 1e3:.2g} s" if row else "unmeasured"


def write_report(args, tasks, cells: dict, compute: dict, walls: dict, report: Path, img: Path,
                 heldout: dict | None = None) -> str:
    """docs/peers.md's text: templates/peers.md.j2 filled in."""
    sections, all_targets, all_wins, all_picks, all_why, all_peer_targets = [], [], [], [], [], []
    for task in tasks:
        info = task_section(task, cells, img, report, sections)
        ours, picked = pick_lines(task, cells, info)
        all_picks += picked
        all_targets += targets_lines(task, cells, info, ours)
        all_peer_targets += peer_targets_lines(task, cells, info, ours)
        all_why += why_lines(task, cells, info, ours)
        all_wins += [(task.label, w) for w in wins_lines(task, cells, info)]
    spent = {k: v for k, v in walls.items() if v >= 30}
    stream = compute.pop("_task")
    rows = ["| learner | " + " | ".join(f"N = {s}" for s in compute["lwr"]) + " |",
            "|---|" + "---|" * len(compute["lwr"])]
    for key, row in compute.items():
        rows.append(f"| {key} | " + " | ".join(f"{v:.3g} ms ({v / compute['lwr'][s]:.2g}x)" if key != "lwr"
                                               else f"{v:.3g} ms" for s, v in row.items()) + " |")
    text = render(
        TEMPLATES / "peers.md.j2", cmd=args.cmd, stamp=args.stamp,
        node=platform.node(), out=args.out,
        tuned="; ".join(f"{t.label}: " + ", ".join(f"{k} `{_flow(v)}`" for k, v in TUNED[t.key].items())
                        for t in tasks if t.key in TUNED),
        backend=args.backend or "each regimen’s own, pybullet", episodes=args.episodes, seed=args.seed,
        tuning_seed=TUNING_SEED, creps_episodes=args.creps_episodes, botorch_episodes=args.botorch_episodes,
        gpreps_episodes=args.gpreps_episodes,
        left_out=" and ".join(f"the {t.label}," for t in TASKS if t not in tasks).capitalize(), creps_budget=args.creps_budget,
        budget=args.budget, checkpoints=", ".join(map(str, CHECKPOINTS)),
        creps_checkpoints=", ".join(map(str, creps_at(args.creps_budget)[len(CHECKPOINTS):])),
        walls="; ".join(f"{k} {v / 60:.1f} min" for k, v in spent.items()),
        sections="\n".join(sections), wins=all_wins, pick_at=", ".join(map(str, PICK_AT)), picks=all_picks,
        targets=all_targets, why=all_why, peer_targets=all_peer_targets,
        new_peers=" and ".join(m.label for m in METHODS if m.key in PEERS_21),
        bo_cost=_cost_range(compute.get("botorch")), gpreps_cost=_cost_range(compute.get("gpreps")), heldout=heldout, compute={"task": stream, "rows": rows},
        candidates="; ".join(f"{k}: " + ", ".join(f"`{_flow(v)}`" for v in vs) for k, vs in TUNE.items()))
    return text
