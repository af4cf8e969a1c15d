"""Checks both ``--init-from`` test files make of an initialised run (a plain helper, not fixtures)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from kickctl.runs import Run
from tests.support.clirun import cli


def check_evaluation_records_what_was_carried(src: Path, moved: Path, episode: int = 2) -> dict:
    """``kickctl evaluate`` of the initialised run ``moved``: its episode's evaluation names the trials it
    carried from ``src`` (its episode 0: ``episode`` must be one past ``src``'s) and is accurate; returns it."""
    res = cli("evaluate", moved, "--json")
    assert res.exit_code == 0, res.stderr
    ev = json.loads((moved / "episodes" / f"{episode:03d}" / "evaluation.json").read_text())
    assert ev["carried_trials"] == Run.open(moved).info()["init_from"]["episodes"][episode]["trials"]
    assert ev["carried_from"] == f"{src.name} episode 000" and ev["mean_error"] < 0.1
    return ev


def check_a_cut_episode_resumes_to_the_same_log(moved: Path, copy: Path, episode: int = 1, keep: int = 3) -> None:
    """A copy of ``moved`` whose episode is cut to half its trials (at least ``keep``) and marked interrupted
    resumes to the same log, byte for byte."""
    shutil.copytree(moved, copy)
    run = Run(copy)
    log = run.trials_path(episode)
    whole = log.read_bytes()
    log.write_bytes(b"".join(whole.splitlines(keepends=True)[: max(keep, whole.count(b"\n") // 2)]))
    (run.episode_dir(episode) / "summary.json").unlink()
    run.update_info(status="interrupted")
    res = cli("train", "--resume", copy, "--no-figures")
    assert res.exit_code == 0, res.stderr
    assert log.read_bytes() == whole
