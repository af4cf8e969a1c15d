"""kickctl report: one self-contained HTML file per run or sweep, opened in headless Chromium."""

from __future__ import annotations

import base64
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest

from tests.support.clirun import cli

from tests.support import browser
from tests.support.paths import ROOT

STAND = ROOT / "regimens" / "stand-kick.yaml"
NO_CHROMIUM = "headless Chromium is not installed (apt-get install chromium; .ci/run installs it)"


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("report-sweep")
    res = cli("sweep", STAND, "--backend", "analytic", "--grid", "stages.0.tolerance=0.05,0.1",
              "--grid", "learner.max_neighbors=20,40", "--episodes", 3, "--set", "evaluation.conditions=8",
              "--out", out, "--name", "grid")
    assert res.exit_code == 0, res.stderr
    cell = sorted((out / "grid").glob("00-*"))[0]
    assert cli("evaluate", cell, "--at", "5,10,20").exit_code == 0  # one cell with learning curves
    return out / "grid"


@pytest.fixture(scope="module")
def pybullet_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("report-pybullet")
    res = cli("train", STAND, "--episodes", 2, "--set", "evaluation.conditions=6", "--set", "budget=60",
              "--out", out, "--name", "pb", "--no-figures")
    assert res.exit_code in (0, 1), res.stderr
    assert cli("evaluate", out / "pb").exit_code == 0
    return out / "pb"


@pytest.fixture(scope="module")
def sweep_report(sweep_dir, tmp_path_factory):
    path = tmp_path_factory.mktemp("html") / "sweep.html"
    res = cli("report", sweep_dir, "-o", path)
    assert res.exit_code == 0, res.stderr
    assert res.stdout.startswith(f"report {path}")
    return path


@pytest.fixture(scope="module")
def run_report(pybullet_run):
    res = cli("report", pybullet_run)  # default: report.html inside the run
    assert res.exit_code == 0, res.stderr
    return pybullet_run / "report.html"


def _images(page: str) -> list[tuple[str, bytes]]:
    return [(m.group(1), base64.b64decode(m.group(2)))
            for m in re.finditer(r'<img src="data:image/(png|gif);base64,([A-Za-z0-9+/=]+)"', page)]


def _kicks(run: Path) -> list[dict]:
    out = []
    for ev in sorted(run.glob("episodes/*/evaluation.json")):
        out += [k for k in json.loads(ev.read_text())["conditions"] if k["feasible"] and k["error"] is not None]
    return out


def test_the_page_is_self_contained(sweep_report, run_report):
    for path in (sweep_report, run_report):
        page = path.read_text()
        # nothing fetched from anywhere: every src and href is a data: URI or an anchor in the page
        for ref in re.findall(r'(?:src|href)="([^"]*)"', page):
            assert ref.startswith(("data:", "#")), ref
        assert "<script" not in page
        for kind, data in _images(page):
            from PIL import Image

            img = Image.open(io.BytesIO(data))
            img.verify()
            assert img.format.lower() == kind


def test_a_sweep_report_has_the_grid_the_differences_and_the_table(sweep_dir, sweep_report):
    page = sweep_report.read_text()
    record = json.loads((sweep_dir / "sweep.json").read_text())
    cells = [sweep_dir / c["run"] for c in record["cells"]]
    # the fields that differ between the cells are exactly the two grid keys, with each cell's value
    diff = page.split("What differs between the cells")[1].split("<h2>")[0]
    assert re.findall(r"<code>([^<]+)</code>", diff) == ["learner.max_neighbors", "stages.0.tolerance"]
    # the comparison table: each cell's mean trials to learn, recomputed from its episodes' summaries
    for cell in cells:
        trials = [json.loads(p.read_text())["trials_total"] for p in sorted(cell.glob("episodes/*/summary.json"))]
        mean = sum(trials) / len(trials)
        assert f"{mean:.4g} ± " in page
        info = json.loads((cell / "run.json").read_text())
        assert info["git"]["commit"] in page and info["host"] in page
        assert f'id="run-{cell.name}"' in page
    assert "heat maps of the sweep" in page and "fraction learned against trials, every cell" in page
    assert "learning curves of every cell" in page  # one cell has curve.json
    assert "renders no kicks: its logged crossing is shown" in page  # analytic: crossings, no GIF
    assert not [k for k, _ in _images(page) if k == "gif"]
    # provenance: the episodes' seeds
    assert "SeedSequence(0).spawn(3)" in page


def test_a_pybullet_run_report_renders_its_best_and_worst_kick(pybullet_run, run_report):
    from PIL import Image

    page = run_report.read_text()
    kicks = _kicks(pybullet_run)
    best, worst = min(kicks, key=lambda k: k["error"]), max(kicks, key=lambda k: k["error"])
    gifs = [data for kind, data in _images(page) if kind == "gif"]
    assert len(gifs) == 2
    # each GIF is its kick, re-simulated: one frame per 1/fps from lead before the strike to tail after
    # the crossing (render_kick's defaults), as the kick's own recorded times give them
    from kickctl.regimen import load_regimen
    from kickctl.report import GIF_SIZE
    from kickctl.training import BackendSpec, build_backend

    backend = build_backend(BackendSpec.of(load_regimen(pybullet_run / "regimen.yaml")))
    try:
        for data, kick in zip(gifs, (best, worst)):
            out = backend.trial(kick["x0"], kick["h"], record=True)
            t_hit = out.info["t_contact"] if out.info.get("t_contact") is not None else \
                backend.plan(backend.check_x0(kick["x0"]), np.asarray(kick["h"], float)).t_impact
            t_end = out.info["t_cross"] if out.info.get("t_cross") is not None else out.info["ball_t"][-1]
            fps = GIF_SIZE["run"][2]
            frames = len(np.arange(max(0.0, t_hit - 0.6), t_end + 0.3 + 1e-9, 1.0 / fps))
            img = Image.open(io.BytesIO(data))
            shown = 0   # Pillow merges identical consecutive frames (the arm at rest), adding their durations
            for i in range(img.n_frames):
                img.seek(i)
                shown += img.info["duration"]
            assert shown == frames * round(1000.0 / fps) and img.size == (320, 240)
            assert img.n_frames > 1
    finally:
        backend.close()
    assert f"error {best['error']:.3g} m" in page.split("best kick")[1].split("</figcaption>")[0]
    assert f"error {worst['error']:.3g} m" in page.split("worst kick")[1].split("</figcaption>")[0]
    assert "Re-simulated on PyBullet" in page
    assert (pybullet_run / "regimen.yaml").read_text().splitlines()[0] in page


@pytest.mark.skipif(browser.chromium() is None, reason=NO_CHROMIUM)
def test_the_browser_check_catches_errors_and_broken_images(tmp_path):
    # the check itself can fail: a page with a console error, an exception and two broken images
    bad = tmp_path / "bad.html"
    bad.write_text('<!DOCTYPE html><html><head><link rel="icon" href="data:,"></head><body>'
                   '<img src="data:image/png;base64,AAAA"><img src="missing.png">'
                   '<script>console.error("boom"); nosuchfunction();</script></body></html>')
    seen = browser.open_page(bad, height=400)
    assert any("boom" in e for e in seen["errors"]) and any("nosuchfunction" in e for e in seen["errors"])
    assert any("boom" in c for c in seen["console"])
    assert [i["width"] for i in seen["images"]] == [0, 0]
    assert browser.blankness(seen["screenshot"])["ink"] < 0.001  # nothing drawn


@pytest.mark.skipif(browser.chromium() is None, reason=NO_CHROMIUM)
@pytest.mark.parametrize("which", ["sweep_report", "run_report"])
def test_chromium_opens_the_report_without_errors_and_every_image_loads(which, request):
    path = request.getfixturevalue(which)
    seen = browser.open_page(path)
    assert seen["errors"] == [] and seen["console"] == []
    n = len(_images(path.read_text()))
    assert len(seen["images"]) == n and n >= 4
    for img in seen["images"]:
        assert img["complete"] and img["width"] > 0 and img["height"] > 0, img
    ink = browser.blankness(seen["screenshot"])
    assert ink["ink"] > 0.03 and ink["colours"] > 200, ink


@pytest.mark.parametrize("target, message", [
    ("missing", "no run or sweep at"),
    ("file", "is not a run or sweep directory"),
    ("empty", "is neither a run (no run.json) nor a sweep"),
    ("damaged", "run.json"),
    ("badsweep", "sweep.json"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, target, message):
    (tmp_path / "file").write_text("x")
    (tmp_path / "empty").mkdir()
    (tmp_path / "damaged").mkdir()
    (tmp_path / "damaged" / "run.json").write_text("{not json")
    (tmp_path / "badsweep").mkdir()
    (tmp_path / "badsweep" / "sweep.json").write_text('{"cells": 3}')
    res = cli("report", tmp_path / target)
    assert res.exit_code == 2 and message in res.stderr and res.stderr.count("\n") == 1, res.stderr


def test_output_into_a_missing_folder_is_refused(sweep_dir, tmp_path):
    res = cli("report", sweep_dir, "-o", tmp_path / "no" / "r.html")
    assert res.exit_code == 2 and "no folder" in res.stderr
    assert "rendered" not in res.stderr  # refused before the page was built, not after


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of the way of
#: the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(10)
