"""Recorded episodes replay, trial by trial, on any machine (tests/support/golden.py says what each case is).

Each case's recording (``tests/data/golden/NAME.json.gz``: the trial logs themselves,
summaries, evaluations and the recording machine's fingerprint) is replayed through the
episode: every decision re-derived from the logged prefix, every outcome run again on its
backend, the rebuilt model evaluated. On the recording machine every value must be the
recorded one exactly (the byte-for-byte check); on another CPU, decisions must be equal and
values within the replay tolerance. A failure names the case, episode, trial, field and both
values. Re-record only for a deliberate, explained change of behaviour
(``python -m tests.support.golden --record NAME``).
"""

from __future__ import annotations

import gzip
import json

import numpy as np
import pytest

from kickctl.record import TrialRecord
from kickctl.runs import machine_fingerprint
from tests.support.golden import CASES, load, path_of, replay_case


@pytest.mark.parametrize("name", sorted(CASES))
def test_recorded_episodes_replay_trial_by_trial(name):
    if name.startswith(("pybullet", "hardware")):
        pytest.importorskip("pybullet")
    report = replay_case(name)
    assert report["trials"] == sum(len(e["lines"]) for e in load(name)["episodes"]) > 0


def test_every_case_is_recorded_with_its_machine_and_is_small():
    for name in CASES:
        rec = load(name)
        assert rec["case"] == name and set(rec["fingerprint"]) >= {"cpu", "numpy_simd", "blas", "libc", "versions"}
        assert path_of(name).stat().st_size < 400_000  # compressed logs, not a data dump


def _tampered(name, tmp_path, monkeypatch, change, at=7):
    """Replay case ``name`` with trial ``at`` of episode 0 changed by ``change(record)``."""
    import tests.support.golden as cases

    rec = load(name)
    lines = rec["episodes"][0]["lines"]
    at = at % len(lines)
    r = TrialRecord.from_json(json.loads(lines[at]))
    change(r)
    lines[at] = r.line()
    path = tmp_path / f"{name}.json.gz"
    with gzip.open(path, "wt", encoding="utf-8") as f:
        json.dump(rec, f)
    monkeypatch.setattr(cases, "path_of", lambda n: path if n == name else path_of(n))
    return lambda **kw: cases.replay_case(name, **kw)


def _recorded_here(name: str) -> bool:
    return load(name)["fingerprint"] == machine_fingerprint()


@pytest.mark.parametrize("exact", [True, False])
def test_a_changed_kick_is_named_by_case_trial_field_and_both_values(tmp_path, monkeypatch, exact):
    if exact and not _recorded_here("analytic-one-stage-improved"):
        pytest.skip("an exact replay is for the recording machine (another one fails at its first trial)")
    replay = _tampered("analytic-one-stage-improved", tmp_path, monkeypatch,
                       lambda r: r.h.__setitem__(1, r.h[1] + 1e-4))
    with pytest.raises(AssertionError, match=r"analytic-one-stage-improved, episode 0: logged trial 7: h\[1\] is "):
        replay(exact=exact)


def test_a_value_within_the_tolerance_passes_across_machines_but_not_on_the_recording_one(tmp_path, monkeypatch):
    # the last kick, moved by 1e-9 of h's range: rounding on another CPU, not a different kick
    # (the last one, because a kick moved earlier moves the model that later kicks come from)
    def nudge(r):
        r.h[0] += 1e-9 * 0.06
        r.h_stage[0] += 1e-9 * 0.06
    replay = _tampered("analytic-one-stage-improved", tmp_path, monkeypatch, nudge, at=-1)
    replay(exact=False)
    if _recorded_here("analytic-one-stage-improved"):
        with pytest.raises(AssertionError, match=r"trial \d+: h\[0\]"):
            replay(exact=True)


def test_a_changed_outcome_is_caught_when_the_trial_is_run_again(tmp_path, monkeypatch):
    def move(r):
        r.outcome["crossing"][0] += 1e-3
        r.xf[3] += 1e-3
    replay = _tampered("analytic-one-stage-improved", tmp_path, monkeypatch, move)
    with pytest.raises(AssertionError, match=r"logged trial 7: (xf\[3\]|outcome.crossing\[0\])"):
        replay(exact=False)


def test_the_fingerprint_says_which_blas_kernel_and_simd_code_run():
    fp = machine_fingerprint()
    assert fp["blas"] and all("architecture" in b for b in fp["blas"])
    assert fp["versions"]["numpy"] == np.__version__


def _case_regimen_today(name: str):
    """The regimen that case ``name``'s command line resolves to today: its file, ``--set`` overrides,
    ``--seed`` and ``--backend``."""
    from kickctl.regimen import load_regimen

    args = [str(a) for a in CASES[name]["args"]]
    sets = [args[i + 1] for i, a in enumerate(args) if a == "--set"]
    sets += [f"{opt[2:]}={args[i + 1]}" for i, opt in enumerate(args) if opt in ("--seed", "--backend")]
    return load_regimen(args[0], sets)


@pytest.mark.parametrize("name", sorted(CASES))
def test_every_case_replays_the_regimen_its_command_runs_today(name):
    # a regimen file changed after its case was recorded leaves the case replaying the old regimen
    # (analytic-one-stage-gp replayed variance_weight 1 after the rolling default took 10): re-record it
    from kickctl.regimen import regimen_from_text

    def plain(reg):
        data = reg.model_dump()
        data["backend_options"] = {k: v for k, v in data["backend_options"].items() if k != "bridge"}  # per session
        return data

    recorded = plain(regimen_from_text(load(name)["regimen"], f"{name}/regimen.yaml").regimen)
    today = plain(_case_regimen_today(name))
    changed = sorted(k for k in recorded.keys() | today.keys() if recorded.get(k) != today.get(k))
    assert not changed, f"{name}: the recording's regimen differs from today's in {changed}: re-record the case"


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of the way of
#: the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(23)
