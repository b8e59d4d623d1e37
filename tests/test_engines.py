"""The built FMUs, unchanged, in libcosim (libcosimpy) and ecos (ecospy), against our master.

Both engines couple Jacobi, so the reference is our master with ``algorithm = "jacobi"``.
These tests never skip: an engine that cannot be loaded is a failure.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import helix_text

from cosim import simulate
from cosim.interop.engines import recorded, run_ecos, run_libcosim

STOP = 60.0


@pytest.fixture(scope="module")
def jacobi(fmu_dir, tmp_path_factory):
    text = helix_text().replace('algorithm = "gauss-seidel"', 'algorithm = "jacobi"')
    path = tmp_path_factory.mktemp("engines") / "helix-jacobi.toml"
    path.write_text(text)
    result, _ = simulate(path, stop=STOP)
    return path, recorded(result)


@pytest.mark.slow
def test_libcosim_reproduces_the_master_to_1e_9(jacobi):
    path, ours = jacobi
    theirs = run_libcosim(path, stop=STOP)
    assert theirs.shape == ours.shape
    assert np.isnan(theirs.iloc[0, 1:]).all()  # no observation before its first step
    cols = [c for c in ours.columns if c != "time"]
    deviation = np.abs(theirs[cols].to_numpy()[1:] - ours[cols].to_numpy()[1:]).max()
    assert deviation < 1e-9


@pytest.mark.slow
def test_ecos_reproduces_the_trajectory_to_1e_9(jacobi):
    path, ours = jacobi
    theirs = run_ecos(path, stop=STOP)
    assert theirs.shape == ours.shape
    unfed = [c for c in ours.columns if c.startswith(("plant.", "reference."))]
    assert np.abs(theirs[unfed].to_numpy() - ours[unfed].to_numpy()).max() < 1e-9
    # feedthrough outputs are read after ecos propagated the connections: they differ
    fed = [c for c in ours.columns if c.startswith("smc.tau")]
    assert np.abs(theirs[fed].to_numpy()[1:] - ours[fed].to_numpy()[1:]).max() > 1e-3
    assert theirs.time.iloc[-1] == pytest.approx(STOP)
