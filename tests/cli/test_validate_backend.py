"""``kickctl validate`` runs every check ``kickctl train`` runs for the backend the regimen names
(issue 37, item 6): what needs the backend (its reach, its h components, the length of explicit
demonstrations' h) refuses the file in validate with train's own line, exit 2."""

from __future__ import annotations


import pytest

from tests.support.clirun import cli, err_lines
from tests.support.paths import ROOT

ROLLING = ROOT / "regimens" / "one-stage-improved.yaml"
STAND = ROOT / "regimens" / "stand-kick.yaml"


#: (regimen, --set overrides, what the refusal says): each needs the backend to see
BREAKS = [
    (ROLLING, ["goal.distance=30"], "backend's rolling scene supports goal planes"),
    (STAND, ["goal.distance=30"], "backend's stand scene supports goal planes"),
    (STAND, ["stages.0.h=[lofty]"], "has no h component 'lofty'"),
    (STAND, ["demonstrations=[{h: [0.1, 0.5]}]"], "h must have 4 component(s)"),
]


@pytest.mark.parametrize("backend", ["analytic", "pybullet"])
@pytest.mark.parametrize("regimen, sets, says", BREAKS)
def test_validate_refuses_what_train_refuses_with_the_same_line(tmp_path, backend, regimen, sets, says):
    args = [a for s in sets + [f"backend={backend}"] for a in ("--set", s)]
    v = cli("validate", regimen, *args)
    t = cli("train", regimen, *args, "--out", tmp_path / "runs")
    assert t.exit_code == 2 and not (tmp_path / "runs").exists()       # train refuses before making a run
    assert v.exit_code == 2, v.output
    assert len(err_lines(v)) == 1 and says in err_lines(v)[0] and backend in err_lines(v)[0], v.stderr
    assert err_lines(v) == err_lines(t)                                       # the one check, the one line


@pytest.mark.parametrize("backend", ["analytic", "pybullet"])
def test_validate_still_says_ok_where_the_backend_reaches(backend):
    res = cli("validate", ROLLING, "--set", "goal.distance=11", "--set", f"backend={backend}")
    assert res.exit_code == 0 and res.stdout.startswith(f"ok {ROLLING}") and f"backend {backend}" in res.stdout
