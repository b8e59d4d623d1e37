"""Goldens: the paper scenarios' CSVs, byte for byte.

Refactors must not change a number. ``tests/goldens/NAME.sha256`` holds the SHA-256 of the
CSV that ``python -m cosim run SCENARIO --controller C`` writes; ``NAME.csv`` keeps every
100th row of it, to show where a changed run first departs. A change that is meant to change
the numbers re-blesses them: ``python -m pytest tests/test_goldens.py --bless``, and says why
in its commit.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import pandas as pd
import pytest

from cosim import api

GOLDENS = Path(__file__).parent / "goldens"
RUNS = [(s, c) for s in ("broken-line", "helix") for c in ("backstepping", "hybrid")]
EVERY = 100  # rows kept in the decimated copy


def _departure(written: pd.DataFrame, golden: pd.DataFrame) -> str:
    """The first kept row and the columns where the new run departs from the golden one."""
    if list(written.columns) != list(golden.columns):
        return f"columns differ: {list(written.columns)} against {list(golden.columns)}"
    for i in range(min(len(written), len(golden))):
        new, old = written.iloc[i], golden.iloc[i]
        changed = [c for c in golden.columns if new[c] != old[c]]
        if changed:
            return (
                f"first departs at t = {float(old['time'])!r} in "
                f"{', '.join(changed[:5])}: "
                + ", ".join(f"{c} {float(old[c])!r} -> {float(new[c])!r}" for c in changed[:3])
            )
    return f"{len(written)} kept rows against {len(golden)}: the decimated copies agree"


@pytest.mark.parametrize(("scenario", "controller"), RUNS)
def test_the_paper_runs_are_their_goldens(fmu_dir, tmp_path, request, scenario, controller):
    name = f"{scenario}-{controller}"
    path, _ = api.run_to_csv(scenario, tmp_path / f"{name}.csv", controller=controller)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    kept = pd.read_csv(path).iloc[::EVERY]
    if request.config.getoption("--bless"):
        GOLDENS.mkdir(exist_ok=True)
        (GOLDENS / f"{name}.sha256").write_text(digest + "\n")
        kept.to_csv(GOLDENS / f"{name}.csv", index=False, float_format="%.17g")
        return
    golden = (GOLDENS / f"{name}.sha256").read_text().strip()
    assert digest == golden, (
        f"{name}.csv changed: "
        f"{_departure(kept.reset_index(drop=True), pd.read_csv(GOLDENS / f'{name}.csv'))}; "
        "if meant, python -m pytest tests/test_goldens.py --bless"
    )


def test_a_departure_is_named_by_its_first_time_and_columns():
    golden = pd.read_csv(GOLDENS / "helix-hybrid.csv")
    written = golden.copy()
    assert "agree" in _departure(written, golden)
    written.loc[7:, "u_c"] += 1e-9
    found = _departure(written, golden)
    assert f"t = {float(golden.time[7])!r} in u_c:" in found and "x " not in found
    assert "columns differ" in _departure(written.drop(columns="T4"), golden)


def test_the_flat_helix_of_the_tests_is_the_helix(tmp_path):
    """conftest.helix_text (a self-contained copy the tests edit) loads to the scenario
    helix.toml (which extends _paper.toml) gives."""
    from conftest import helix_text

    flat = tmp_path / "helix.toml"
    flat.write_text(helix_text())
    a, b = api.load(flat), api.load("helix")
    for field in (
        "name",
        "description",
        "start_time",
        "stop_time",
        "step_size",
        "algorithm",
        "connections",
        "record",
        "controllers",
        "default_controller",
        "metric_options",
    ):
        assert getattr(a, field) == getattr(b, field), field
    assert [(c.name, c.fmu, c.parameters, c.role) for c in a.components] == [
        (c.name, c.fmu, c.parameters, c.role) for c in b.components
    ]
