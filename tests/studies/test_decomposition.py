"""kickctl.studies.decomposition on kickctl.study: its rows are studies (reused only by fingerprint), its
method section a template that renders with the settings the code uses. The report itself (PyBullet,
half an hour) is run by hand."""

from __future__ import annotations


from kickctl.studies import decomposition
from tests.support.markdown_check import check_markdown


def test_the_method_section_renders_the_codes_settings():
    from kickctl import decompose
    from kickctl.learning.design import INFORMATIVE_CANDIDATES

    text = decomposition._method()
    check_markdown(text)
    assert text.startswith("## How `kickctl decompose` finds the stages\n") and text.endswith("this run).\n")
    assert f"(default {decompose.PROBES_PER_DIMENSION} per dimension" in text
    assert f"Of {INFORMATIVE_CANDIDATES} goals drawn uniformly" in text


def test_the_cells_are_named_and_their_regimens_found_from_any_folder(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    short = decomposition.cells_for(False, tmp_path)
    assert [c.name for c in decomposition.cells_for(True, tmp_path)] == \
        ["rolling-hand", "rolling-auto", "rolling-gp-auto"]
    # per task and learner: one stage and automatic stages under three goal samplings; rolling LWR's hand-made
    assert len({c.name for c in short}) == len(short) == (3 + 1 + 3) + (3 + 3) + (3 + 3) + (3 + 3)
    gp = {c.name: c for c in short if "-gp-" in c.name}
    assert sorted(gp) == sorted(f"{t}-gp-{k}-{s}" for t in ("rolling", "stand") for k in ("one", "auto")
                                for s in decomposition.SAMPLING)
    assert all(str(c.regimen).endswith("-gp.yaml") for c in gp.values())
    # the automatic stages are the regimens the study writes under its folder, the rest shipped ones
    assert {c.regimen for c in short if "-auto-" in c.name} == {
        str(decomposition.auto_path(tmp_path, t)) for t in decomposition.TASKS}
    from kickctl.study import Study

    hand = [c for c in short if c.name == "rolling-hand"]
    assert len(Study(tuple(hand), seed=1, episodes=1).fingerprint()["hash"]) == 64   # resolves outside a checkout


def test_the_decompose_timings_are_kept_while_it_writes_and_finds_the_same(monkeypatch, tmp_path):
    """The report times ``kickctl decompose``; a report of reused runs must be the same bytes, so the timings
    are kept while the regimen written and the analysis found are the same, and measured again otherwise."""
    from kickctl.studies import decomposition as dm

    task, runs, found = dm.TASKS[0], [], {"stages": [1, 2]}

    def once(t, seed, out):   # a stand-in for the subprocess: writes the regimen, finds ``found``
        runs.append(seed)
        dm.auto_path(out, t).write_text(f"found: {found['stages']}\n")
        return {"summary": {**found, "seconds": {"probes": 0.1 * len(runs)}}, "wall": float(len(runs)), "load": 0.5}

    monkeypatch.setattr(dm, "decompose_once", once)
    first = dm.run_decompose(task, 7, 3, tmp_path)
    assert first["walls"] == [1.0, 2.0, 3.0] and first["summary"]["seconds"] == {"probes": 0.30000000000000004}
    assert dm.run_decompose(task, 7, 3, tmp_path) == first and len(runs) == 4   # one run, to see what it writes
    found["stages"] = [1]   # the analysis finds other stages: timed again
    assert dm.run_decompose(task, 7, 3, tmp_path)["walls"] == [5.0, 6.0, 7.0]
    assert dm.run_decompose(task, 8, 3, tmp_path)["walls"] == [8.0, 9.0, 10.0]   # another seed too
