"""``python -m cosim report``: rendered in a real browser with no network request leaving the
file; failures marked, never half-written."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest
from browser import chromium, rendered
from conftest import run_cli
from matplotlib.image import imread

from auv_study import report

#: A whole report (every paper and robustness run) and a browser: seconds to a minute.
pytestmark = pytest.mark.slow


def test_the_request_recorder_sees_a_page_that_leaves_its_file(tmp_path):
    page = tmp_path / "leak.html"
    page.write_text(
        '<html><body><img src="http://example.invalid/x.png">'
        '<script src="https://cdn.invalid/plotly.min.js"></script></body></html>'
    )
    _, requests = rendered(page.as_uri(), tmp_path)
    assert requests == ["http://example.invalid/x.png", "https://cdn.invalid/plotly.min.js"]


@pytest.fixture(scope="module")
def built(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "report"
    done = run_cli("report", "--out", str(out))
    return done, out


def test_report_runs_everything_and_prints_its_path(built):
    done, out = built
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == str(out / "index.html")
    total = sum(len(c) for _, c in report.SETS)
    assert f"[{total}/{total}]" in done.stderr  # progress, one line per run
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".report")]
    page = (out / "index.html").read_text()
    assert "<h2>Real thrusters</h2>" in page and "not measured" not in page
    assert page.count('<td class="text">AUVPlantRealistic</td>') == 6  # 3 scenarios x 2
    # the campaign section: the shipped Monte Carlo, one marked row per run, sortable
    table = pd.read_csv(out / "campaign" / "table.csv")
    assert "<h2>Validation campaign: helix-monte-carlo</h2>" in page
    section = page[page.index("Validation campaign") :]
    body = section[section.index("<tbody>") : section.index("</tbody>")]
    marks = re.findall(r'<tr class="(passed|failed)">', body)
    assert marks == ["passed" if p else "failed" for p in table.passed] and len(marks) == 20
    assert page.rstrip().endswith("</script></body></html>")  # the sorter, last


def test_report_renders_offline_in_chromium_with_the_claims_table(built, tmp_path):
    _, out = built
    url = (out / "index.html").as_uri()
    dom, requests = rendered(url, tmp_path)
    assert requests == []  # nothing leaves the file: plotly.js is in it
    assert '<table id="claims">' in dom
    for claim in ("C1", "C2", "C3", "C4", "C5a", "C5b"):
        assert f"<td>{claim}</td>" in dom
    figures = 4 * len(report.SETS)
    assert dom.count('class="plotly-graph-div') == figures + 2  # + the campaign's two
    assert dom.count('class="main-svg"') >= figures  # plotly drew them: its SVG is there
    assert dom.count("gl-container") >= len(report.SETS)  # the 3-D scenes (WebGL)
    size = (out / "index.html").stat().st_size
    assert size < 10.5e6, f"the page is {size / 1e6:.1f} MB"  # the budget: about 10 MB
    pngs = sorted(p for p in out.rglob("*.png") if p.parent.name != "campaign")
    assert len(pngs) == figures  # the matplotlib figures stay, linked from the page
    assert all(f'href="{p.relative_to(out).as_posix()}"' in dom for p in pngs)
    shot = tmp_path / "shot.png"
    done = chromium("--window-size=1280,1600", f"--screenshot={shot}", url, profile=tmp_path / "p2")
    assert done.returncode == 0 and shot.is_file(), done.stderr
    pixels = imread(shot)[..., :3]
    colours = np.unique((pixels * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 100  # text, tables with marks, plots: not a blank page
    assert (pixels < 0.5).mean() > 0.005  # some dark ink on the page


def test_a_failed_run_is_marked_and_the_report_goes_on(fmu_dir, tmp_path):
    page = report.build(tmp_path / "r", sets=(("helix", ("nosuch", "switching")),), campaign=None)
    text = page.read_text()
    assert "nosuch failed" in text and "claims not evaluated" in text
    assert text.count('class="plotly-graph-div') == 4  # the run that worked is plotted


def test_an_interrupted_report_leaves_nothing(fmu_dir, tmp_path, monkeypatch):
    def boom(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(report.figures, "all_figures", boom)
    with pytest.raises(KeyboardInterrupt):
        report.build(tmp_path / "r", sets=(("helix", ("switching",)),), campaign=None)
    assert list(tmp_path.iterdir()) == []


SMALL_CURRENT = """
scenario = "helix-current"
controller = ["hybrid", "hybrid-current"]

[vary]
"events.current.set" = { values = [0.0, 0.15] }
"plant.current_direction" = { values = [0.0, 2.356194490192345] }

[criteria]
max_position_error_last = { max = 0.1 }
peak_thrust = { max = 1.0 }
recovery_time = { max = 20.0, event = "current", within = 0.1 }
"""


def test_a_campaign_run_before_is_shown_with_the_current_envelope(fmu_dir, tmp_path):
    from auv_study import current_campaign

    spec = tmp_path / "current.toml"
    spec.write_text(SMALL_CURRENT)
    done = run_cli("sweep", str(spec), "--out", str(tmp_path / "c"), "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    before = {p: p.read_bytes() for p in (tmp_path / "c").iterdir() if p.is_file()}
    page = report.build(
        tmp_path / "r", sets=(("helix", ("switching",)),), campaign=None, finished=[tmp_path / "c"]
    ).read_text()
    assert "<h2>Campaign run before: c</h2>" in page
    runs = current_campaign.load(tmp_path / "c")
    assert len(runs) == 8 and current_campaign.applies(runs)
    assert current_campaign.html_table(runs) in page  # the envelope's table, as computed
    for cells in current_campaign.markdown(runs).splitlines()[2:4]:  # one row per speed
        assert cells.split(" | ")[1] in page
    section = page[page.index("Campaign run before") :]
    marks = re.findall(r'<tr class="(passed|failed)">', section)
    assert len(marks) == 8
    png = tmp_path / "r" / "finished-0" / "current-envelope.png"
    assert imread(png).shape[0] > 100 and 'src="finished-0/current-envelope.png"' in page
    assert {p: p.read_bytes() for p in (tmp_path / "c").iterdir() if p.is_file()} == before


def test_a_folder_without_a_campaign_fails_before_any_run(fmu_dir, tmp_path):
    (tmp_path / "empty").mkdir()
    done = run_cli(
        "report", "--out", str(tmp_path / "r"), "--campaign", str(tmp_path / "empty"), cwd=tmp_path
    )
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "no finished campaign there" in done.stderr
    assert not (tmp_path / "r").exists()


def test_a_campaign_run_before_that_varies_no_current_shows_its_table_only(fmu_dir, tmp_path):
    folder = tmp_path / "mc"
    folder.mkdir()
    rows = [
        {
            "label": "run",
            "controller": "hybrid",
            "velocity.k_v": k,
            "passed": k > 1,
            "final_position_error": 1 / k,
        }
        for k in (0.5, 1.5, 2.5)
    ]
    pd.DataFrame(rows).to_csv(folder / "table.csv", index=False)
    page = report.build(
        tmp_path / "r", sets=(("helix", ("switching",)),), campaign=None, finished=[folder]
    ).read_text()
    section = page[page.index("<h2>Campaign run before: mc</h2>") :]
    assert "2 of 3 runs passed" in section
    assert "current-envelope.png" not in page and not (tmp_path / "r" / "finished-0").exists()
