"""The modules split into packages (issue 22) still serve every name they served, and each name is
the one its part defines (no copy)."""

from __future__ import annotations

import importlib

import pytest

#: what each module served before it was split, and where each name lives now
SERVED = {
    "kickctl.training": {
        "kickctl.training.lifecycle": ["InitFrom", "Resumption", "TrainResult", "create_run", "prepare_init",
                                       "prepare_resume", "take_over", "finish_episode", "run_status"],
        "kickctl.training.jobs": ["BackendSpec", "BackendError", "EpisodeJob", "EvaluationJob", "build_backend",
                                  "episode_jobs", "run_episode", "stream_episode", "evaluation_jobs", "evaluate_job",
                                  "stdout_to_stderr", "seeds_for"],
        "kickctl.training.engine": ["Progress", "StopFlag", "run_jobs", "train_run", "train_runs", "evaluate_jobs",
                                    "dry_run"],
    },
    "kickctl.backends.hardware.emulator": {
        "kickctl.backends.hardware.faults": ["Faults"],
        "kickctl.backends.hardware.world": ["World", "PyBulletWorld"],
        "kickctl.backends.hardware.server": ["EmulatedCell"],
        "kickctl.backends.hardware.serve": ["serve_cli"],
        "kickctl.backends.hardware.cell": ["TRACKER_FRAME", "NOISY_TRACKER", "QUIET_TRACKER"],
    },
    "kickctl.cli": {
        "kickctl.cli.common": ["app", "CliError"],
        "kickctl.cli.progress": ["Reporter", "SweepReporter"],
    },
}


@pytest.mark.parametrize("old", sorted(SERVED))
def test_the_split_module_serves_its_old_names_from_its_parts(old):
    facade = importlib.import_module(old)
    for part, names in SERVED[old].items():
        module = importlib.import_module(part)
        for name in names:
            assert getattr(facade, name) is getattr(module, name), f"{old}.{name}"
    assert {n for names in SERVED[old].values() for n in names} <= set(facade.__all__)


def test_the_kickctl_script_is_still_the_clis_main():
    from kickctl.cli import main

    assert callable(main) and main.__module__ == "kickctl.cli"
