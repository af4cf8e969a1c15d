"""What a new user still hit (issue 37, items 3-5 and 7-12): an evaluation that replaced another, a
sweep that ignored Ctrl-C, a traceback for a missing extra, private result files, help text cut at 80
columns, clipped figures, a sweep table that mixed unfinished episodes in, progress lines without
units, and outputs that disagreed with each other.

Everything runs on the analytic backend at a few trials, in seconds."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.support.clirun import cli, err_lines
from tests.support.paths import ROOT

REGIMENS = ROOT / "regimens"
STAND = REGIMENS / "stand-kick.yaml"
ROLLING = REGIMENS / "paper-4stage.yaml"


def train(out: Path, name: str, regimen: Path = STAND, *extra) -> Path:
    """A one-episode analytic run (no training figures: the tests that read figures draw their own)."""
    res = cli("train", regimen, "--backend", "analytic", "--episodes", "1", "--out", out, "--name", name,
              "--no-figures", *extra)
    assert res.exit_code == 0, res.output
    return out / name


@pytest.fixture(scope="module")
def stand_run(tmp_path_factory) -> Path:
    """A one-episode stand-kick run, evaluated as its regimen asks (30 random conditions)."""
    run = train(tmp_path_factory.mktemp("stand"), "s", STAND, "--set", "evaluation.conditions=12")
    assert cli("evaluate", run).exit_code == 0
    return run


# -- 3: an evaluation that is not the regimen's own is kept beside it --------------------------------

def test_a_grid_evaluation_is_kept_beside_the_regimens_own_and_names_its_file(stand_run, tmp_path):
    own = stand_run / "episodes" / "000" / "evaluation.json"
    before = own.read_bytes()
    seed = json.loads(before)["seed"]
    res = cli("evaluate", stand_run, "--grid", "--conditions", "16")
    assert res.exit_code == 0, res.output
    assert own.read_bytes() == before                               # the regimen's own, untouched
    other = stand_run / "episodes" / "000" / f"evaluation-grid-n16-seed{seed}.json"
    ev = json.loads(other.read_text())
    assert (ev["mode"], ev["n"], ev["seed"]) == ("grid", 16, seed) and len(ev["conditions"]) == 16
    assert f"grid, n=16, seed {seed}" in res.stdout and other.name in res.stdout
    assert (stand_run / "figures" / f"{other.stem}-000.png").is_file()
    # what compare-runs and the summary read is still the regimen's evaluation, and says how it was made
    text = cli("compare-runs", stand_run).stdout
    assert f"random, n=12, seed {seed}" in text and "grid" not in text
    js = json.loads(cli("compare-runs", stand_run, "--json").stdout)
    assert js["runs"][0]["evaluations"] == [f"random, n=12, seed {seed}"]


def test_compare_runs_refuses_runs_evaluated_differently_naming_the_difference(stand_run, tmp_path):
    other = train(tmp_path, "o", STAND, "--set", "evaluation.conditions=8")
    assert cli("evaluate", other).exit_code == 0
    res = cli("compare-runs", stand_run, other)
    assert res.exit_code == 2, res.output
    lines = err_lines(res)
    assert len(lines) == 1 and "evaluated differently" in lines[0], res.stderr
    assert "n=12" in lines[0] and "n=8" in lines[0]
    assert res.stdout == ""
    md = cli("compare-runs", stand_run, other, "--format", "markdown")
    assert md.exit_code == 2


def test_compare_runs_refuses_a_rolling_run_against_a_stand_run(stand_run, tmp_path):
    rolling = train(tmp_path, "r", ROLLING, "--set", "budget=6")
    res = cli("compare-runs", stand_run, rolling)
    assert res.exit_code == 2, res.output
    lines = err_lines(res)
    assert len(lines) == 1 and "different tasks" in lines[0] and "rolling" in lines[0] and "stand" in lines[0]


def test_the_report_and_the_markdown_table_name_the_evaluation(stand_run, tmp_path):
    seed = json.loads((stand_run / "episodes" / "000" / "evaluation.json").read_text())["seed"]
    md = cli("compare-runs", stand_run, "--format", "markdown")
    assert md.exit_code == 0 and f"random, n=12, seed {seed}" in md.stdout
    from kickctl.report import _Job
    from kickctl.runs import Run

    page = _Job(Run.open(stand_run), "run", tmp_path).context({})
    assert ("evaluation", f"random, n=12, seed {seed}") in page["provenance"]


# -- 4: Ctrl-C or SIGTERM during a sweep's evaluation stops it ---------------------------------------

def _kickctl(*args, **kw) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NO_COLOR": "1"}
    return subprocess.Popen([sys.executable, "-m", "kickctl.cli", *map(str, args)], cwd=ROOT, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)


def _wait_for_line(proc: subprocess.Popen, needle: str, timeout: float = 120) -> list[str]:
    """stderr lines up to the first containing ``needle`` (bounded: the test fails, never hangs)."""
    import threading

    seen: list[str] = []
    ended = threading.Event()

    def read():
        for line in proc.stderr:
            seen.append(line)
            if needle in line:
                break
        ended.set()
    threading.Thread(target=read, daemon=True).start()
    ended.wait(timeout)
    assert seen and needle in seen[-1], f"no {needle!r} on stderr within {timeout} s: {''.join(seen)}"
    return seen


def _evaluations(sweep: Path) -> dict[str, bytes]:
    return {str(p.relative_to(sweep)): p.read_bytes() for p in sorted(sweep.glob("*/episodes/*/evaluation.json"))}


#: the conditions of an evaluation long enough to be interrupted: 600 take about 0.7 s of one core (the
#: stand, analytic), so the evaluations left after the first one's line take seconds, while the signal
#: follows that line within milliseconds; a signal ignored still lets them all end (the tests fail)
CONDITIONS = "evaluation.conditions=600"
SWEEP_ARGS = ("--backend", "analytic", "--episodes", "2", "--grid", "stages.0.tolerance=0.1,0.2")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_a_sweeps_evaluation_stops_it_and_resume_does_only_what_is_left(tmp_path, sig):
    proc = _kickctl("sweep", STAND, *SWEEP_ARGS, "--set", CONDITIONS, "--out", tmp_path, "--name", "sw")
    try:
        _wait_for_line(proc, "mean error")               # the first evaluation ended; three are left
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    sweep = tmp_path / "sw"
    assert proc.returncode == 130, err
    record = json.loads((sweep / "sweep.json").read_text())
    assert record["status"] == "interrupted"
    done = _evaluations(sweep)
    assert 1 <= len(done) < 4                            # stopped at a condition boundary, not after all four
    assert f"{len(done)} episode(s) evaluated" in out and "resume" in out
    res = subprocess.run([sys.executable, "-m", "kickctl.cli", "sweep", "--resume", sweep], cwd=ROOT, text=True,
                         capture_output=True, timeout=300, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert res.returncode == 0, res.stderr
    after = _evaluations(sweep)
    assert len(after) == 4 and all(after[k] == v for k, v in done.items())   # only what was left
    assert res.stderr.count("mean error") == 4 - len(done)
    assert json.loads((sweep / "sweep.json").read_text())["status"] == "completed"


def test_a_second_ctrl_c_still_records_the_sweep_as_interrupted(tmp_path):
    # (1500 conditions, as before the others went to 600: the second signal is meant to land while the first
    # one's stop winds the evaluation down, and one run at 600 on a loaded machine saw it land after, where
    # sweep.json stayed 'running')
    proc = _kickctl("sweep", STAND, *SWEEP_ARGS, "--set", "evaluation.conditions=1500", "--out", tmp_path,
                    "--name", "sw")
    try:
        _wait_for_line(proc, "mean error")
        proc.send_signal(signal.SIGINT)
        time.sleep(0.05)
        proc.send_signal(signal.SIGINT)                  # stop now: while the evaluation still winds down
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert json.loads((tmp_path / "sw" / "sweep.json").read_text())["status"] == "interrupted"


def test_ctrl_c_stops_kickctl_evaluate_with_130_saying_what_it_did(tmp_path):
    run = train(tmp_path, "r", STAND, "--episodes", "3", "--set", CONDITIONS)
    proc = _kickctl("evaluate", run)
    try:
        _wait_for_line(proc, "mean error")
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    n = len(list(run.glob("episodes/*/evaluation.json")))
    assert 1 <= n < 3
    assert f"{n} of 3 episode(s) evaluated" in err and f"{n} episode(s) evaluated" in out


# -- 5: --executor ray without Ray -------------------------------------------------------------------

@pytest.mark.parametrize("cmd", ["sweep", "train"])
def test_executor_ray_without_ray_is_one_line_naming_the_extra_and_makes_nothing(tmp_path, cmd):
    extra = ["--grid", "stages.0.tolerance=0.1,0.2"] if cmd == "sweep" else []
    code = ("import sys; sys.modules['ray'] = None; sys.argv = ['kickctl'] + sys.argv[1:]; "   # as if not installed
            "from kickctl.cli import main; main()")
    r = subprocess.run([sys.executable, "-c", code, cmd, STAND, "--backend", "analytic", "--episodes", "1", *extra,
                        "--executor", "ray", "--out", tmp_path / "out"], capture_output=True, text=True, cwd=ROOT,
                       timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT), "RAY_ADDRESS": ""})
    assert r.returncode == 2, r.stderr
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and 'pip install -e ".[ray]"' in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()                # no run, no sweep folder


def test_train_mlflow_without_mlflow_is_one_line_naming_the_extra_exit_2_and_makes_nothing(tmp_path):
    # the same rule for every missing extra: one line naming it, exit 2 (bad set-up), no run made
    code = ("import sys; sys.modules['mlflow'] = None; sys.modules['mlflow.tracking'] = None; "
            "sys.argv = ['kickctl'] + sys.argv[1:]; from kickctl.cli import main; main()")
    r = subprocess.run([sys.executable, "-c", code, "train", STAND, "--backend", "analytic", "--mlflow",
                        "http://127.0.0.1:9", "--out", tmp_path / "out"], capture_output=True, text=True, cwd=ROOT,
                       timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 2, r.stderr
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "'mlflow' extra" in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()


# -- 7: result files get the umask's mode ------------------------------------------------------------

#: the kickctl commands of one process, run one after another as a shell runs them (one interpreter
#: started, not four: each start imports kickctl, a second of the suite); argv lists in sys.argv[1], as JSON
_COMMANDS = ("import json, sys\n"
             "from kickctl.cli import main\n"
             "for argv in json.loads(sys.argv[1]):\n"
             "    sys.argv = ['kickctl', *argv]\n"
             "    try:\n"
             "        main()\n"
             "    except SystemExit as e:\n"
             "        if e.code:\n"
             "            sys.exit(f'kickctl {\" \".join(argv)}: exit {e.code}')\n")


@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_result_files_keep_the_umasks_mode(tmp_path, umask):
    commands = [
        ["train", STAND, "--backend", "analytic", "--episodes", "1", "--out", tmp_path, "--name", "r",
         "--set", "evaluation.conditions=6"],
        ["evaluate", tmp_path / "r"],
        ["report", tmp_path / "r", "-o", tmp_path / "report.html"],
        ["sweep", STAND, "--backend", "analytic", "--episodes", "1", "--grid", "stages.0.tolerance=0.1,0.2",
         "--set", "evaluation.conditions=6", "--out", tmp_path, "--name", "sw"],
    ]
    # a fresh process under the umask, from its start (as a user's shell), running the four commands
    r = subprocess.run([sys.executable, "-c", _COMMANDS, json.dumps([[str(a) for a in c] for c in commands])],
                       cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, text=True, capture_output=True,
                       timeout=300, umask=umask)
    assert r.returncode == 0, r.stderr
    files = [p for p in tmp_path.rglob("*") if p.is_file()]
    names = {p.name for p in files}
    assert {"run.json", "summary.json", "regimen.yaml", "evaluation.json", "sweep.json", "trials.jsonl",
            "goals.png", "report.html"} <= names
    wanted = 0o666 & ~umask
    modes = {str(p.relative_to(tmp_path)): oct(p.stat().st_mode & 0o777) for p in files}
    assert set(modes.values()) == {oct(wanted)}, modes


# -- 10: the sweep table after an interrupt ----------------------------------------------------------

def test_the_sweep_table_after_an_interrupt_counts_finished_episodes_only(tmp_path):
    from kickctl import sweeps as sw
    from kickctl.comparison import format_sweep, sweep_table
    from kickctl.executors import InProcess

    grid = sw.parse_grid(["stages.0.tolerance=0.1,0.2,0.3"])
    cells = sw.plan_cells([str(ROLLING)], grid)
    resolved = sw.resolve_cells(cells, ["budget=200"], None, "analytic")
    built = sw.backends_for(resolved)
    try:
        sweep, runs = sw.create_sweep(tmp_path, "sw", cells, resolved, sets=["budget=200"],
                                      seed=resolved[0].regimen.seed, episodes=2, backend="analytic", grid=grid,
                                      executor="local", jobs=1, backends=built)
        first = str(runs[0][0].path)
        seen = {"finished": 0, "second": 0}

        def progress(kind, key, payload):
            if key[0] == first and kind == "finished":
                seen["finished"] += 1
            if key == (first, 1) and kind == "trial":
                seen["second"] += 1

        def stop():  # the first cell's second episode is under way: three trials into it
            return seen["finished"] >= 1 and seen["second"] >= 3

        result = sw.run_sweep(sweep, runs, executor=InProcess(built), progress=progress, should_stop=stop)
    finally:
        for b in built.values():
            b.close()
    assert result.status == "interrupted"
    done = json.loads((runs[0][0].path / "episodes" / "000" / "summary.json").read_text())
    assert done["status"] in ("completed", "not_converged")
    table = sweep_table(sweep.path)
    row0, row1, row2 = table["cells"]
    assert row0["metrics"]["trials_total"]["n"] == 1 and row0["metrics"]["trials_total"]["mean"] == done["trials_total"]
    assert row0["unfinished"] == 1 and not row1["started"] and not row2["started"]
    lines = format_sweep(table).splitlines()
    assert f"{done['trials_total']} (1 unfinished)" in lines[2]
    assert "not started" in lines[3] and "not started" in lines[4] and "0 ± 0" not in "\n".join(lines)


def test_a_ctrl_c_while_the_sweeps_end_is_written_still_leaves_it_interrupted(tmp_path, monkeypatch):
    """The race a second Ctrl-C can hit: it lands while sweep.json is being written at the end. The end is
    written again, so the file never stays ``running`` (a KeyboardInterrupt raised by the first write)."""
    from kickctl import sweeps as sw
    from kickctl.executors import InProcess
    from kickctl.runs import Sweep

    cells = sw.plan_cells([str(STAND)], [])
    resolved = sw.resolve_cells(cells, ["budget=12"], None, "analytic")
    built = sw.backends_for(resolved)
    real_save = Sweep.save

    try:
        sweep, runs = sw.create_sweep(tmp_path, "sw", cells, resolved, sets=["budget=12"],
                                      seed=resolved[0].regimen.seed, episodes=1, backend="analytic", grid=[],
                                      executor="local", jobs=1, backends=built)
        done = {"first": False}

        def first_write_only(self):  # the cells' updates during training pass untouched
            if not self.record.get("end") or done["first"]:
                return real_save(self)
            done["first"] = True
            raise KeyboardInterrupt

        monkeypatch.setattr(Sweep, "save", first_write_only)
        result = sw.run_sweep(sweep, runs, executor=InProcess(built), evaluate=False)
    finally:
        for b in built.values():
            b.close()
    assert done["first"]
    assert result.status == "interrupted"
    assert json.loads((sweep.path / "sweep.json").read_text())["status"] == "interrupted"


# -- 11: progress lines ---------------------------------------------------------------------------------

def test_progress_lines_count_trials_in_words_and_give_each_stages_unit(capsys):
    from kickctl.cli.progress import Reporter, stage_units
    from kickctl.regimen import load_regimen
    from kickctl.tasks import ROLLING as TASK

    units = stage_units([load_regimen(ROLLING)])
    stages = load_regimen(ROLLING).stages
    # each stage's unit is its xf components' unit, as the task declares them
    assert units == {st.name: TASK.component(st.xf[0]).unit for st in stages}
    assert {units["speed"], units["height"]} == {"m/s", "m"}
    rep = Reporter([0], budget=100, tty=False, every=10, units=units)
    rep.update(0, "speed", 1, None)              # a trial not scored
    rep.update(0, "speed", 10, 0.05)
    rep.update(0, "height", 11, 0.2)
    rep.finished(0, {"status": "completed", "trials_total": 1, "demonstrations": 1})
    assert capsys.readouterr().err.splitlines() == [
        "episode 000: stage speed, 1 trial, last error not scored",
        f"episode 000: stage speed, 10 trials, last error 0.05 {units['speed']}",
        f"episode 000: stage height, 11 trials, last error 0.2 {units['height']}",
        "episode 000: completed, 1 trial (1 demonstration)",
    ]


def test_a_sweep_shows_progress_within_an_episode(capsys):
    from kickctl.cli.progress import SweepReporter

    rep = SweepReporter({"/s/a": "a", "/s/b": "b"}, 2, tty=False, every=10, units={"goal": "m"})
    for t in range(1, 21):
        rep.event("trial", ("/s/b", 1), {"stage": "goal", "trials": t, "error": 1.0 / t})
    rep.event("finished", ("/s/b", 1), {"status": "completed", "trials_total": 20})
    rep.close()
    assert capsys.readouterr().err.splitlines() == [
        "b episode 001: stage goal, 1 trial, last error 1 m",
        "b episode 001: stage goal, 10 trials, last error 0.1 m",
        "b episode 001: stage goal, 20 trials, last error 0.05 m",
        "b episode 001: completed, 20 trials",
    ]


def test_the_bridges_start_up_line_names_its_faults_as_flags():
    from kickctl.backends.hardware.faults import Faults

    assert Faults.parse([]).describe() == "no faults"
    pytest.importorskip("pybullet")
    proc = _kickctl("bridge", "--emulate", "--port", "0", "--fault", "drop-after=2,5", "--fault", "delay=0.2")
    try:
        line = _wait_for_line(proc, "listening", timeout=60)[-1]
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert "faults drop-after=2,5, delay=0.2)" in line and "{" not in line, line


# -- 12: docs and outputs that disagree -----------------------------------------------------------------

def test_docs_name_one_main_job_the_readmes():
    import re

    readme = (ROOT / "README.md").read_text()
    (main,) = set(re.findall(r"pip install -e \. && kickctl train regimens/(\S+\.yaml)", readme))
    for line in (ROOT / "docs" / "regimens.md").read_text().splitlines():
        if line.startswith("| `") and "main job" in line:
            file = line.split("`")[1]
            assert file == main or f"the main job is `{main}`" in line, line


def test_the_reports_provenance_shows_every_resume(tmp_path):
    from kickctl.report import _Job
    from kickctl.runs import Run

    run_dir = train(tmp_path, "r", STAND)
    for _ in range(2):
        Run.open(run_dir).update_info(status="interrupted")  # as after a Ctrl-C
        assert cli("train", "--resume", run_dir).exit_code == 0
    info = json.loads((run_dir / "run.json").read_text())
    assert len(info["resumed"]) == 2
    page = _Job(Run.open(run_dir), "run", tmp_path / "tmp").context({})
    rows = [(k, v) for k, v in page["provenance"] if k.startswith("resumed")]
    assert [k for k, _ in rows] == ["resumed (1)", "resumed (2)"]
    for (_, v), r in zip(rows, info["resumed"]):
        assert r["at"] in v and " ".join(r["argv"]) in v and "was interrupted" in v


def test_compare_runs_text_prints_a_sweeps_rank_tests_as_markdown_does(tmp_path):
    res = cli("sweep", STAND, "--backend", "analytic", "--episodes", "2", "--grid", "stages.0.tolerance=0.1,0.2",
              "--set", "evaluation.conditions=6", "--out", tmp_path, "--name", "sw")
    assert res.exit_code == 0, res.output
    text = cli("compare-runs", tmp_path / "sw").stdout
    md = cli("compare-runs", tmp_path / "sw", "--format", "markdown").stdout
    assert "Mann-Whitney U" in md and "Mann-Whitney U" in text
    assert "00-stand-kick-tolerance=0.1 vs 01-stand-kick-tolerance=0.2: trials to learn p=" in text


# -- 9: figures ---------------------------------------------------------------------------------------

def _title_inside(fig) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)                        # the figure as it was saved (closed since)
    canvas.draw()
    renderer = canvas.get_renderer()
    box, frame = fig.axes[0].title.get_window_extent(renderer), fig.bbox
    assert box.x0 >= frame.x0 and box.x1 <= frame.x1 and box.y1 <= frame.y1, (box, frame)


def test_the_titles_of_the_goals_and_evaluation_figures_are_inside_them(tmp_path, drawn):
    res = cli("train", STAND, "--backend", "analytic", "--episodes", "1", "--out", tmp_path,
              "--set", "evaluation.conditions=6")                # the run's default name: a time stamp
    assert res.exit_code == 0, res.output
    (run,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    assert cli("evaluate", run).exit_code == 0
    for name in ("goals.png", "evaluation-000.png"):
        _title_inside(drawn[run / "figures" / name])


def test_a_learning_curve_ends_at_the_runs_last_trial(tmp_path, drawn):
    run = train(tmp_path, "r", STAND, "--set", "evaluation.conditions=6")
    last = len((run / "episodes" / "000" / "trials.jsonl").read_text().splitlines())
    at = [2, 5, last + 3, last + 40]                   # the last two asked for past the run's end
    res = cli("evaluate", run, "--at", ",".join(map(str, at)))
    assert res.exit_code == 0, res.output
    rows = [line.split() for line in res.stdout.splitlines()[2:]]
    assert [r[1] for r in rows] == ["2", "5", f"{last}*"]
    from kickctl.comparison import run_curves
    from kickctl.runs import Run

    assert [r["trials"] for r in run_curves(Run.open(run))] == [2, 5, last]
    res = cli("compare-runs", run, "--curves", tmp_path / "curves.png")
    assert res.exit_code == 0, res.output
    (line,) = drawn[tmp_path / "curves.png"].axes[0].lines
    assert list(line.get_xdata()) == [2, 5, last]


# -- 8: help text at 80 columns ---------------------------------------------------------------------------

COMMANDS = ["train", "sweep", "evaluate", "compare-runs", "report", "export mlflow", "validate", "schema",
            "decompose", "replay", "bridge"]


_HELP_END = "--- end of help, exit "


@pytest.fixture(scope="module")
def helps() -> dict[str, tuple[int, str]]:
    """Each command's ``--help`` at 80 columns: its exit code and stdout, by command. One process renders
    them all (each with a new console, as a process of its own does), not eleven: each start imports kickctl."""
    code = ("import sys\n"
            "from kickctl.cli import main\n"
            "for command in sys.argv[1:]:\n"
            "    sys.argv = ['kickctl', *command.split(), '--help']\n"
            "    try:\n"
            "        main()\n"
            "        status = 0\n"
            "    except SystemExit as e:\n"
            "        status = e.code or 0\n"
            f"    print({_HELP_END!r} + str(status), flush=True)\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "COLUMNS": "80", "NO_COLOR": "1", "TERM": "dumb"}
    r = subprocess.run([sys.executable, "-c", code, *COMMANDS], cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    parts = r.stdout.split(_HELP_END)
    assert len(parts) == len(COMMANDS) + 1, r.stdout
    out, text = {}, parts[0]
    for command, rest in zip(COMMANDS, parts[1:]):
        status, _, following = rest.partition("\n")
        out[command] = (int(status), text)
        text = following
    return out


@pytest.mark.parametrize("command", COMMANDS)
def test_help_at_80_columns_cuts_nothing_shows_no_markup_and_wraps_its_paragraphs(command, helps):
    status, text = helps[command]
    assert status == 0, text
    assert "…" not in text, text                         # no word cut short (backend_options.token_file)
    assert "``" not in text, text                        # no reST markup
    # the description's paragraphs (outside the option boxes) break only where the next word did not fit
    lines = [ln.rstrip() for ln in text.splitlines()]
    prose = [ln for ln in lines if not ln.lstrip().startswith(("│", "╭", "╰", "Usage:"))]
    for a, b in zip(prose, prose[1:]):
        if a.strip() and b.strip():
            assert len(a) + 1 + len(b.split()[0]) > 79, f"a hard line break after {a!r}"
    if command == "train":
        assert "backend_options.token_file=FILE" in text


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of the way of
#: the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(37)
