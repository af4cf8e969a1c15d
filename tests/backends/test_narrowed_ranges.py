"""Narrowed x0 ranges work (issue 37, item 1): the documented ``ranges`` example trains, validates and
decomposes, the backends' demonstrations lie inside the narrowed ranges (the analytic backend derives
them there, PyBullet keeps those of its table that lie inside), and a demonstration a regimen lists
outside its ranges is refused by validate and train, naming it and why."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from kickctl.backends import make_backend
from kickctl.tasks import get_task
from tests.support.clirun import cli, err_lines
from tests.support.paths import ROOT

R = ROOT / "regimens"
#: docs/regimens.md's example
EXAMPLE = [R / "one-stage-gp.yaml", "--set", "ranges={speed: [1.5, 3.0]}"]


def _trials(run: Path) -> list[dict]:
    return [json.loads(x) for x in (run / "episodes" / "000" / "trials.jsonl").read_text().splitlines()]


#: (task, narrowed ranges)
NARROWINGS = [("rolling", {"speed": (1.5, 3.0)}), ("rolling", {"speed": (3.4, 3.9), "angle": (0.2, 0.6)}),
              ("rolling", {"angle": (-0.7, -0.3)}), ("rolling-5d", {"speed": (1.2, 2.0), "distance": (7.0, 8.0)})]


@pytest.mark.parametrize("task_name, ranges", NARROWINGS)
def test_the_analytic_backends_demonstrations_lie_inside_narrowed_ranges_and_work(task_name, ranges):
    task = get_task(task_name).with_ranges(ranges)
    be = make_backend("analytic", task)
    demos = be.demonstrations()
    assert len(demos) >= 5
    for d in demos:
        for v, c in zip(d.x0, task.x0):
            assert c.low <= v <= c.high, (d.note, c.name, v)
        out = be.trial(d.x0, d.h)
        assert out.feasible and task.goal.contains(*out.crossing), d.note  # working kicks: into the goal
    # spread over the narrowed speed range, its ends included
    speeds = sorted({d.x0[0] for d in demos})
    assert speeds[0] == task.component("speed").low and speeds[-1] == task.component("speed").high


def test_the_full_tasks_demonstrations_are_what_they_were():
    # the rolling speeds of the analytic backend (1, 1.75, 2.5, 3.25, 4 m/s at angle 0), and the PyBullet table
    from kickctl.backends.pybullet.demonstrations import DEMONSTRATIONS

    assert [d.x0 for d in make_backend("analytic", "rolling").demonstrations()] == \
        [(s, 0.0) for s in (1.0, 1.75, 2.5, 3.25, 4.0)]
    with make_backend("pybullet", "rolling") as be:
        assert [(d.x0, d.h) for d in be.demonstrations()] == [(x0, h) for x0, h, _ in DEMONSTRATIONS["rolling"]]


@pytest.mark.parametrize("task_name, ranges", NARROWINGS)
def test_pybullets_demonstrations_are_those_of_its_table_inside_narrowed_ranges(task_name, ranges):
    from kickctl.backends.pybullet.demonstrations import DEMONSTRATIONS

    task = get_task(task_name).with_ranges(ranges)
    with make_backend("pybullet", task) as be:
        got = [(d.x0, d.h) for d in be.demonstrations()]
    inside = [(x0, h) for x0, h, _ in DEMONSTRATIONS[task_name]
              if all(c.low <= v <= c.high for v, c in zip(x0, task.x0))]
    assert got == inside


def test_the_documented_example_validates_and_trains_on_the_analytic_backend(tmp_path):
    v = cli("validate", *EXAMPLE, "--set", "backend=analytic")
    assert v.exit_code == 0 and v.stdout.startswith("ok "), v.output
    res = cli("train", *EXAMPLE, "--backend", "analytic", "--set", "budget=20", "--out", tmp_path,
              "--name", "r", "--no-figures")
    assert res.exit_code == 0, res.output
    trials = _trials(tmp_path / "r")
    assert len(trials) == 20 and sum(t["kind"] == "demo" for t in trials) == 5
    assert all(1.5 <= t["x0"][0] <= 3.0 for t in trials)
    assert all(t["outcome"]["feasible"] for t in trials if t["kind"] == "demo")


def test_the_documented_example_trains_on_pybullet_past_its_demonstrations(tmp_path):
    res = cli("train", *EXAMPLE, "--backend", "pybullet", "--set", "budget=6", "--out", tmp_path,
              "--name", "r", "--no-figures")
    assert res.exit_code == 0, res.output
    trials = _trials(tmp_path / "r")
    kinds = [t["kind"] for t in trials]
    assert kinds[:2] == ["demo", "demo"] and "demo" not in kinds[2:] and len(trials) == 6   # 2.5 and 1.75 m/s
    assert all(1.5 <= t["x0"][0] <= 3.0 for t in trials)


def test_the_documented_example_decomposes(tmp_path):
    out = tmp_path / "auto.yaml"
    res = cli("decompose", *EXAMPLE, "--backend", "analytic", "--probes", "6", "-o", out)
    assert res.exit_code == 0, res.output
    assert cli("validate", out).exit_code == 0


def test_a_listed_demonstration_outside_the_ranges_is_refused_naming_it_and_why(tmp_path):
    f = tmp_path / "r.yaml"
    f.write_text("extends: " + str(R / "one-stage-improved.yaml") + "\n"
                 "backend: analytic\n"
                 "ranges: {speed: [1.5, 3.0]}\n"
                 "demonstrations:\n"
                 "  - {x0: [2.0, 0.0], h: [0.0, 0.5, 11.0, 0.0]}\n"
                 "  - {x0: [1.0, 0.0], h: [0.0, 0.5, 11.0, 0.0]}\n"
                 "stages:\n  0: {demonstrations: null}\n")
    for cmd in (["validate", f], ["train", f, "--out", tmp_path / "runs"]):
        res = cli(*cmd)
        assert res.exit_code == 2, res.output
        (line,) = err_lines(res)
        assert line.startswith(f"{f}:6:") and "demonstrations[1].x0[0]" in line, line
        assert "speed" in line and "[1.5, 3]" in line and "ranges.speed" in line and "got 1" in line, line
    assert not (tmp_path / "runs").exists()


def test_backend_demonstrations_none_of_which_lies_inside_the_ranges_are_refused(tmp_path):
    # PyBullet's table has its rolling kicks at angle 0 only: narrowing the angle away from 0 leaves none
    for cmd in (["validate"], ["train"]):
        res = cli(*cmd, R / "one-stage-improved.yaml", "--set", "ranges={angle: [0.2, 0.6]}",
                  *(["--out", tmp_path / "runs"] if cmd == ["train"] else []))
        assert res.exit_code == 2, res.output
        (line,) = err_lines(res)
        assert "ranges" in line and "pybullet backend" in line and "no demonstration" in line, line
        assert "perturb" in line, line
    assert not (tmp_path / "runs").exists()
