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
