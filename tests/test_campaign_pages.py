"""Campaign pages (sweep, tune): metric distributions, the Pareto front, a sortable table of
runs with pass/fail; self-contained, rendered offline."""

from __future__ import annotations

import re

import pandas as pd
import pytest
from browser import rendered
from conftest import SCENARIOS, run_cli, tune_ended

MC = SCENARIOS / "campaigns" / "helix-monte-carlo.toml"


@pytest.fixture(scope="module")
def swept(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("page") / "mc"
    done = run_cli("sweep", str(MC), "--out", str(out), "--runs", "6", "--quiet")
    assert done.returncode == 0, done.stderr
    return out


def _rows(page: str) -> list[str]:
    body = page[page.index("<tbody>") : page.index("</tbody>")]
    return re.findall(r"<tr( class=\"(?:passed|failed)\")?>", body)


def test_the_sweep_page_has_the_figures_and_a_row_per_run(swept):
    page = (swept / "index.html").read_text()
    table = pd.read_csv(swept / "table.csv")
    assert page.count('class="plotly-graph-div') == 2  # distributions, Pareto front
    assert page.count("<script") == 4  # the library, the figures' two, the sorter
    assert not re.search(r"<script[^>]*\bsrc=|<link[^>]*\bhref=|<img[^>]*\bsrc=", page)
    rows = _rows(page)
    assert len(rows) == len(table)
    verdicts = ["passed" if p else "failed" for p in table.passed]
    assert [r.split('"')[1] for r in rows] == verdicts
    assert '<table class="sortable">' in page and 'addEventListener("click"' in page
    assert f"{int(table.passed.sum())} of {int((table.label == 'run').sum())} runs passed" in page


@pytest.mark.slow
def test_the_sweep_page_renders_offline(swept, tmp_path):
    dom, requests = rendered((swept / "index.html").as_uri(), tmp_path)
    assert requests == []
    assert dom.count('class="main-svg"') >= 2


def test_the_tune_page_marks_feasible_trials(fmu_dir, tmp_path):
    spec = tmp_path / "t.toml"
    spec.write_text(
        'scenarios = ["helix"]\ncontrollers = ["hybrid"]\nstop_time = 2.0\ntrials = 3\n'
        'seed = 1\n[search]\n"velocity.k_v" = { uniform = [0.5, 2.0] }\n'
        '[objective]\nmetric = "final_position_error"\n[constraints]\npeak_u_c = { max = 0.6 }\n'
    )
    done = run_cli("tune", str(spec), "--out", str(tmp_path / "o"), "--quiet")
    tune_ended(done, tmp_path / "o", feasible=True)
    page = (tmp_path / "o" / "index.html").read_text()
    trials = pd.read_csv(tmp_path / "o" / "trials.csv")
    assert page.count('class="plotly-graph-div') == 1  # the objective by trial
    rows = _rows(page)
    assert [r.split('"')[1] for r in rows] == ["passed" if f else "failed" for f in trials.feasible]
    assert f"{int(trials.feasible.sum())} of {len(trials)} feasible" in page


@pytest.mark.slow
def test_a_click_on_a_header_sorts_the_runs(swept, tmp_path):
    """The page's own sorter, run by Chromium: a click on a metric's header orders the rows
    by that metric, a second click reverses them."""
    table = pd.read_csv(swept / "table.csv")
    column = list(table.columns).index("final_position_error") + 1
    page = (swept / "index.html").read_text()
    click = f'document.querySelector("table.sortable th:nth-child({column})").click();'
    for clicks, order in ((1, "ascending"), (2, "descending")):
        probe = tmp_path / f"sorted-{clicks}.html"
        probe.write_text(page.replace("</body>", f"<script>{click * clicks}</script></body>"))
        dom, requests = rendered(probe.as_uri(), tmp_path / str(clicks))
        assert requests == []
        body = dom[dom.index("<tbody>") : dom.index("</tbody>")]
        cells = [
            float(re.findall(r"<td[^>]*>([^<]*)</td>", row)[column - 1])
            for row in re.findall(r"<tr[^>]*>(.*?)</tr>", body)
        ]
        expected = sorted(cells, reverse=order == "descending")
        assert cells == expected and len(cells) == len(table), order
