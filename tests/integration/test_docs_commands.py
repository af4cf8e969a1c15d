"""The docs cannot drift from the CLI: every command of README.md's ```sh blocks runs, at CI size, and
every option docs/regimens.md's command synopsis names exists in that command's --help.

A README line runs as written but for these CI-size substitutions (:func:`ci_size`): ``--episodes N``
becomes 1, ``--jobs N`` 1, ``--conditions N`` 5, a new run or sweep gets ``--set budget=15``,
``decompose`` ``--probes 4``, ``[optional parts]`` are given without their brackets, placeholders
(``runs/<run>``, ``runs/<a>``, ...) name runs made by earlier lines, and the emulated bridge's port is
a free one. Lines that cannot run here are skipped for the reason :data:`SKIPS` gives; each entry must
still match a line (a stale entry fails), so new commands are run by default.

Every ```python block of README.md runs too, as a script in a fresh interpreter, with its training budget at
CI size (``total_timesteps=N`` becomes :data:`CI_TIMESTEPS`) and one thread for torch (``OMP_NUM_THREADS=1``:
the suite's two workers share two cores, and torch's thread pool oversubscribed them took 13 times longer).
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from kickctl.cli import app
from tests.support.paths import ROOT


#: an agent's training budget in a README Python block, at CI size: SAC's first 100 steps are random, so a
#: few dozen gradient steps
CI_TIMESTEPS = 150

#: the install line whose last command (after the last ``&&``), the main job, is run on its own
INSTALL_THEN_RUN = r"python3 -m venv .* pip install -e \. && kickctl train"

#: lines not run here: pattern (searched in the line) -> why
SKIPS = {
    INSTALL_THEN_RUN:
        "a fresh install (what .ci/run does); its kickctl command is run on its own below",
    r"pip install -e \"\.\[test\]\" && python -m pytest": "the test suite itself",
    r"--executor ray --address HEAD:6379": "needs a Ray cluster at HEAD:6379",
    r"^pip install 'torch==\S+' --extra-index-url \S+ && pip install -e \"\.\[bo\]\"$":
        "an install (the bo extra; .ci/run installs the test extra, which holds it)",
    r"^kickctl bridge --emulate &$": "a long-lived server: the test serves the emulated cell in-process on a free port",
    r"--tracking-uri http://127\.0\.0\.1:5000|--mlflow http://127\.0\.0\.1:5000":
        "needs an MLflow tracking server; tests/test_export_mlflow.py starts one and runs these commands against it",
}

def sh_lines(path: Path) -> list[str]:
    """The commands of a Markdown file's ```sh blocks: continuations joined, comments dropped."""
    text = path.read_text()
    lines = []
    for block in re.findall(r"```sh\n(.*?)```", text, re.S):
        block = re.sub(r"\\\n\s*", " ", block)
        for line in block.splitlines():
            line = re.sub(r"\s+#\s.*$", "", line).strip()
            if line and not line.startswith("#"):
                lines.append(line)
    return lines


def ci_size(line: str, names: dict[str, str]) -> list[str]:
    """The line as argv for kickctl (without 'kickctl'), CI-sized; see the module docstring."""
    line = re.sub(r"\[([^\[\]]*)\]", r"\1", line)                 # [--json] -> --json
    for ph, value in names.items():
        line = line.replace(ph, value)
    assert "<" not in line, f"an unknown placeholder in {line!r}: add it to the test's names"
    argv = shlex.split(line)
    assert argv[0] == "kickctl", line
    argv = argv[1:]
    out = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a in ("--episodes", "--jobs") and i + 1 < len(argv):
            out += [a, "1"]
            i += 2
            continue
        if a == "--conditions" and i + 1 < len(argv):
            out += [a, "5"]
            i += 2
            continue
        out.append(a)
        i += 1
    cmd = out[0]
    if cmd in ("train", "sweep") and "--resume" not in out:
        out += ["--set", "budget=15"]
    if cmd == "train" and "--resume" not in out:
        out.append("--no-figures")
    if cmd == "decompose" and "--probes" not in out:
        out += ["--probes", "4"]
    return out


def _run(argv):
    res = CliRunner().invoke(app, argv)
    assert "Traceback" not in res.output, res.output
    return res


def _new_run(out_dir: Path, before: set) -> str | None:
    made = sorted(p for p in out_dir.iterdir() if p.is_dir() and p.name not in before) if out_dir.exists() else []
    return f"runs/{made[-1].name}" if made else None


def test_every_readme_command_runs_at_ci_size(tmp_path, monkeypatch):
    pytest.importorskip("pybullet")
    pytest.importorskip("sklearn")
    from kickctl.backends.hardware.emulator import QUIET_TRACKER, EmulatedCell, PyBulletWorld

    (tmp_path / "regimens").symlink_to(ROOT / "regimens")
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    lines = sh_lines(ROOT / "README.md")
    skipped = {pat: [line for line in lines if re.search(pat, line)] for pat in SKIPS}
    stale = [p for p, v in skipped.items() if not v]
    assert not stale, f"stale SKIPS entries (no README line matches): {stale}"
    main_job = [line.rsplit("&&", 1)[1].strip() for line in skipped[INSTALL_THEN_RUN]]
    assert main_job and all(m.startswith("kickctl train regimens/") for m in main_job), main_job
    todo = main_job + [line for line in lines if not any(re.search(p, line) for p in SKIPS)]
    names: dict[str, str] = {}
    runs_dir = tmp_path / "runs"
    ran = []
    with EmulatedCell(PyBulletWorld, tracker=QUIET_TRACKER) as cell:
        names["tcp://127.0.0.1:47300"] = cell.address
        for line in todo:
            argv = ci_size(line, names)
            before = {p.name for p in runs_dir.iterdir()} if runs_dir.exists() else set()
            res = _run(argv)
            # a run that does not converge in a CI-sized budget is still a completed run (0); a replay
            # of a trial is identical (0); nothing here is bad input (2) or a failure (1)
            assert res.exit_code == 0, f"{line!r} -> kickctl {shlex.join(argv)}: exit {res.exit_code}\n{res.output}"
            ran.append(line)
            made = _new_run(runs_dir, before)
            if made and argv[0] == "train":
                if "hardware" in argv:
                    names.setdefault("runs/<hardware run>", made)
                elif "stand-kick" in line:                # the stand task on PyBullet (the main job)
                    names.setdefault("runs/<PyBullet run>", made)
                elif "paper-4stage" in line:             # the rolling task, its goal at 9 m
                    names.setdefault("runs/<run>", made)
                    names.setdefault("runs/<run at 9 m>", made)
                    # compare-runs refuses runs of two tasks (issue 37): <a> and <b> are the README's one
                    # rolling run made before its compare-runs lines, compared with itself
                    names.setdefault("runs/<a>", made)
                    names.setdefault("runs/<b>", made)
    assert len(ran) == len(todo) and len(ran) >= 20


#: commands that are groups of subcommands (``kickctl export mlflow``): their options are the subcommand's
GROUPS = ("export", "study")


def _help_options(*cmd: str) -> set[str]:
    res = CliRunner().invoke(app, [*cmd, "--help"],
                             env={"COLUMNS": "250", "NO_COLOR": "1", "TERM": "dumb"})
    assert res.exit_code == 0, res.output
    return set(re.findall(r"--[a-z][a-z-]*", res.output)) | set(re.findall(r"(?<![-\w])-[a-z]\b", res.output))


def test_regimens_md_synopsis_names_only_options_that_exist():
    text = (ROOT / "docs" / "regimens.md").read_text()
    block = text.split("## Commands", 1)[1].split("```", 2)[1]
    entries = re.split(r"\n(?=kickctl )", block.strip())
    commands = set()
    for entry in entries:
        entry = re.sub(r"#.*", "", entry)
        cmd = entry.split()[1]
        commands.add(cmd)
        opts = _help_options(*entry.split()[1:3]) if cmd in GROUPS else _help_options(cmd)
        for opt in re.findall(r"(?<![\w-])(--[a-z][a-z-]*(?:/--[a-z-]+)?|-o)\b", entry):
            for o in opt.split("/"):
                assert o in opts, f"docs/regimens.md names {o} for kickctl {cmd}, which --help does not have"
    listed = {c.name or c.callback.__name__.replace("_", "-") for c in app.registered_commands}
    assert listed <= commands, f"commands missing from docs/regimens.md's list: {sorted(listed - commands)}"


def test_regimens_md_example_regimen_validates(tmp_path):
    text = (ROOT / "docs" / "regimens.md").read_text()
    example = re.search(r"```yaml\n(task: .*?)```", text, re.S).group(1)
    (tmp_path / "example.yaml").write_text(example)
    res = _run(["validate", str(tmp_path / "example.yaml")])
    assert res.exit_code == 0, res.output
    for snippet in re.findall(r"^(learner: \{kind: .*?\})\s*(?:#.*)?$", text.replace(",\n          ", ", "), re.M):
        (tmp_path / "l.yaml").write_text(f"extends: {ROOT / 'regimens' / 'stand-kick.yaml'}\n{snippet}\n")
        res = _run(["validate", str(tmp_path / "l.yaml")])
        assert res.exit_code == 0, f"{snippet}: {res.output}"


def python_blocks(path: Path) -> list[str]:
    """The ```python blocks of a Markdown file."""
    return re.findall(r"```python\n(.*?)```", path.read_text(), re.S)


def test_every_readme_python_block_runs_at_ci_size(tmp_path):
    blocks = python_blocks(ROOT / "README.md")
    assert blocks, "README.md has no Python block (the Gymnasium section has one)"
    for block in blocks:
        code = re.sub(r"total_timesteps=[\d_]+", f"total_timesteps={CI_TIMESTEPS}", block)
        res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300,
                             env={**os.environ, "OMP_NUM_THREADS": "1"})
        assert res.returncode == 0, f"{block}\n-> exit {res.returncode}\n{res.stderr[-3000:]}"
        assert "Traceback" not in res.stderr, res.stderr


def test_python_api_page_runs(tmp_path, monkeypatch, capsys):
    """docs/python-api.md's example runs as written (it is already CI-sized: the analytic backend,
    2 episodes of at most 40 trials), and does what it says: two runs trained, evaluated and compared."""
    (tmp_path / "regimens").symlink_to(ROOT / "regimens")
    monkeypatch.chdir(tmp_path)
    blocks = python_blocks(ROOT / "docs" / "python-api.md")
    assert len(blocks) == 1
    exec(compile(blocks[0], "docs/python-api.md", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    assert out[0].split()[0] in ("completed", "failed"), out
    for name in ("exact", "noisy"):
        run = tmp_path / "runs" / name
        assert sorted(p.name for p in (run / "episodes").iterdir()) == ["000", "001"]
        assert all((run / "episodes" / e / "evaluation.json").is_file() for e in ("000", "001"))
    assert [line.split()[0] for line in out[1:]] == ["exact", "noisy", "exact", "noisy"]


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of the way of
#: the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(21)
