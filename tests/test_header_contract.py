"""The header contract: every shipped scenario with the AUV roles writes a CSV that starts
with ``auv_study.columns.HEADER_PREFIX``, and docs/usage.md says exactly that prefix."""

from __future__ import annotations

import csv

import pytest
from conftest import ROOT, run_cli

from auv_study.columns import AUV_ROLES, CONTROL_ROLES, HEADER_PREFIX
from cosim import api
from cosim.config import scenario as scenarios

SHIPPED = [
    name
    for name in scenarios.available(api.catalog())
    if any(
        {c.role for c in api.load(name).components} >= roles for roles in (AUV_ROLES, CONTROL_ROLES)
    )
]


def test_the_docs_state_the_declared_prefix():
    usage = (ROOT / "docs" / "usage.md").read_text()
    assert f"`{','.join(HEADER_PREFIX)}`" in usage.replace("\n", "")


def test_every_paper_scenario_is_shipped_with_the_contract():
    assert {"helix", "broken-line", "survey", "helix-realistic"} <= set(SHIPPED)
    assert {"helix-controller", "broken-line-controller"} <= set(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_a_shipped_scenario_with_the_auv_roles_keeps_the_prefix(name, fmu_dir, tmp_path):
    out = tmp_path / "o.csv"
    events = api.load(name).events  # each needs a step after it
    stop = max([0.0, *(e.at for e in events), *(e.until or 0.0 for e in events)]) + 0.02
    done = run_cli("run", name, "--stop", repr(stop), "--out", str(out), "--quiet")
    assert done.returncode == 0, done.stderr
    with open(out, newline="") as handle:
        header = next(csv.reader(handle))
    assert tuple(header[: len(HEADER_PREFIX)]) == HEADER_PREFIX
