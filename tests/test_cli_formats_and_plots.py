"""What users of FMI tools expect at the command line: --algorithm, list --controllers,
run --plot, --format parquet, the ±1 limit in the legend, passed runs green, table.csv in
shortest round-trip form."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib.colors as mcolors
import numpy as np
import pandas as pd
import pytest
from conftest import SCENARIOS, helix_text, run_cli


def _run(tmp_path, name, *args):
    out = f"{tmp_path}/{name}"  # as given: "c/" names a folder
    done = run_cli("run", *args, "--out", out, "--quiet")
    assert done.returncode == 0, done.stderr
    return Path(done.stdout.split()[0])  # the result it wrote


def test_algorithm_overrides_the_scenarios_coupling(fmu_dir, tmp_path):
    scenario = tmp_path / "helix-jacobi.toml"
    scenario.write_text(helix_text().replace('algorithm = "gauss-seidel"', 'algorithm = "jacobi"'))
    by_file = pd.read_csv(_run(tmp_path, "file.csv", str(scenario), "--stop", "5"))
    by_option = _run(tmp_path, "option.csv", "helix", "--stop", "5", "--algorithm", "jacobi")
    seidel = pd.read_csv(_run(tmp_path, "seidel.csv", "helix", "--stop", "5"))
    assert pd.read_csv(by_option).equals(by_file)
    assert not seidel.equals(by_file)  # the option did change the coupling
    assert json.loads(by_option.with_suffix(".json").read_text())["algorithm"] == "jacobi"
    done = run_cli("run", "helix", "--algorithm", "newton")
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1
    assert "invalid choice: 'newton'" in done.stderr


def test_list_controllers_marks_the_default(fmu_dir):
    done = run_cli("list", "--controllers")
    assert done.returncode == 0, done.stderr
    helix = next(line for line in done.stdout.splitlines() if line.split()[0] == "helix")
    assert helix.split(None, 1)[1].startswith("hybrid*, backstepping, ")
    plain = run_cli("list").stdout
    assert "Section 5.2" in plain and "hybrid*" not in plain


def test_run_plot_writes_the_four_figures_beside_the_result(fmu_dir, tmp_path):
    out = tmp_path / "helix.csv"
    done = run_cli("run", "helix", "--stop", "4", "--plot", "--out", str(out), "--quiet")
    assert done.returncode == 0, done.stderr
    figures = [tmp_path / f"helix-{n}.png" for n in ("trajectory", "errors", "velocities")]
    figures.append(tmp_path / "helix-thrusters.png")
    assert done.stdout.split() == [str(out)]  # the result's path: the one line out
    assert done.stderr.splitlines() == [f"figure: {path}" for path in figures]
    for path in figures:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000


def test_run_plot_of_a_run_without_the_contract_columns_is_one_line(probe_fmus, tmp_path):
    (tmp_path / "Clock.fmu").write_bytes((probe_fmus / "Clock.fmu").read_bytes())
    scenario = tmp_path / "clock.toml"
    scenario.write_text(
        'name = "clock"\nstop_time = 0.1\nstep_size = 0.01\nconnections = []\n'
        '[components.clock]\nfmu = "Clock.fmu"\n'
    )
    done = run_cli("run", str(scenario), "--plot", "--out", str(tmp_path / "c.csv"))
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        f"cosim: error: {tmp_path / 'c.csv'} lacks the columns x, y, z, psi, u, w ... of a run "
        "of the AUV contract (python -m cosim run writes them)"
    ]
    assert not list(tmp_path.glob("*.png"))


def test_parquet_reads_back_equal_to_the_csv_with_the_same_sidecar(fmu_dir, tmp_path):
    csv = _run(tmp_path, "a/helix.csv", "helix", "--stop", "10")
    parquet = _run(tmp_path, "b/helix.parquet", "helix", "--stop", "10")
    again = _run(tmp_path, "c/", "helix", "--stop", "10", "--format", "parquet")
    assert again == tmp_path / "c" / "helix-hybrid.parquet"
    table = pd.read_csv(csv)
    for path in (parquet, again):
        back = pd.read_parquet(path)
        assert back.equals(table)  # every float bit for bit, the same headers
        sidecar = json.loads(path.with_suffix(".json").read_text())
        assert sidecar == json.loads(csv.with_suffix(".json").read_text())
    assert parquet.stat().st_size < 0.6 * csv.stat().st_size
    done = run_cli("run", "helix", "--format", "parquet", "--out", str(tmp_path / "x.csv"))
    assert done.returncode == 2
    assert done.stderr.strip() == (
        f"cosim: error: --format parquet: the output {tmp_path / 'x.csv'} names a .csv file"
    )


def test_a_failed_parquet_run_leaves_the_incomplete_parquet(fmu_dir, tmp_path):
    out = tmp_path / "bad.parquet"
    done = run_cli("run", "helix", "--set", "plant.m11=0.0", "--out", str(out), "--quiet")
    assert done.returncode == 1
    partial = tmp_path / "bad.incomplete.parquet"
    assert f"partial result in {partial}" in done.stderr
    assert not out.exists() and len(pd.read_parquet(partial)) >= 1


@pytest.mark.slow
def test_a_parquet_campaign_table_equals_the_csv_one(fmu_dir, tmp_path):
    campaign = SCENARIOS / "campaigns" / "helix-monte-carlo.toml"
    for fmt in ("csv", "parquet"):
        out = tmp_path / fmt
        done = run_cli("sweep", str(campaign), "--out", str(out), "--runs", "3", "--format", fmt)
        assert done.returncode == 0, done.stderr
        assert done.stdout.splitlines()[-1] == str(out / f"table.{fmt}")
    csv = pd.read_csv(tmp_path / "csv" / "table.csv").drop(columns="wall_time")
    parquet = pd.read_parquet(tmp_path / "parquet" / "table.parquet").drop(columns="wall_time")
    numbers = parquet.select_dtypes("number").columns
    assert parquet[numbers].equals(csv[numbers])  # every metric bit for bit
    for column in csv.columns.difference(numbers):  # text: an empty cell reads back as NaN
        text = [[v if isinstance(v, str) else "" for v in t[column]] for t in (parquet, csv)]
        assert text[0] == text[1]


def test_table_csv_numbers_are_in_shortest_round_trip_form(fmu_dir, tmp_path):
    campaign = SCENARIOS / "campaigns" / "helix-monte-carlo.toml"
    done = run_cli("sweep", str(campaign), "--out", str(tmp_path / "o"), "--runs", "2", "--quiet")
    assert done.returncode == 0, done.stderr
    text = (tmp_path / "o" / "table.csv").read_text()
    header, *rows = text.splitlines()
    table = pd.read_csv(tmp_path / "o" / "table.csv")
    column = "final_position_error"
    cells = [row.split(",")[header.split(",").index(column)] for row in rows]
    assert cells == [repr(float(v)) for v in table[column]]


def _captured(monkeypatch, module):
    figures = []

    def keep(fig, path):
        figures.append(fig)
        return path

    monkeypatch.setattr(module, "save_figure", keep)
    return figures


def test_the_thrust_figure_has_a_legend_entry_for_the_limits(monkeypatch, tmp_path):
    from auv_study import figures

    shown = _captured(monkeypatch, figures)
    t = np.linspace(0, 1, 11)
    run = pd.DataFrame({"time": t, **{f"T{i}": np.sin(t + i) for i in range(1, 5)}})
    figures.thrusters({"hybrid": run}, tmp_path / "t.png")
    labels = [text.get_text() for text in shown[0].axes[0].get_legend().get_texts()]
    assert labels == ["hybrid", "±1 limit"]


def test_passed_runs_are_green_in_campaign_plots(monkeypatch, tmp_path):
    from cosim.campaigns import sweep
    from cosim.tools import plots

    shown = _captured(monkeypatch, plots)
    rows = [
        {"label": "run", "passed": p, "rms_position_error_after": e, "peak_thrust": c}
        for p, e, c in ((True, 0.1, 0.5), (False, 0.4, 0.9), (True, 0.2, 0.4))
    ]
    sweep.plot(pd.DataFrame(rows), tmp_path / "m.png")
    scatter = {c.get_label(): c for c in shown[0].axes[-1].collections}
    green, red = mcolors.to_rgba("tab:green"), mcolors.to_rgba("tab:red")
    assert tuple(scatter["passed"].get_facecolor()[0]) == green
    assert tuple(scatter["failed"].get_facecolor()[0]) == red
    bars = [b for b in shown[0].axes[0].patches if b.get_height() > 0]
    assert {tuple(b.get_facecolor()[:3]) for b in bars} == {green[:3], red[:3]}


def test_a_csv_and_a_parquet_of_one_name_never_share_a_sidecar(fmu_dir, tmp_path):
    csv = _run(tmp_path, "h.csv", "helix", "--stop", "1")
    done = run_cli("run", "helix", "--stop", "1", "--out", str(tmp_path / "h.parquet"))
    assert done.returncode == 2
    assert done.stderr.strip() == (
        f"cosim: error: output {tmp_path / 'h.parquet'}: h.csv beside it would share its "
        "sidecar h.json: remove it or choose another name"
    )
    assert csv.with_suffix(".json").is_file() and not (tmp_path / "h.parquet").exists()


def test_export_osp_takes_no_algorithm(fmu_dir, tmp_path):
    done = run_cli("export-osp", "helix", "--out", str(tmp_path / "o"), "--algorithm", "jacobi")
    assert done.returncode == 2 and "unrecognized arguments: --algorithm jacobi" in done.stderr
