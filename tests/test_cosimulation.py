"""The co-simulation against an independent in-process composition of the same math.

The composition (:mod:`auv.composition`) shares no code with the master: it restates the
coupling the master documents. Gauss-Seidel in the order reference, velocity, smc,
allocation, plant: at step k each block sees the outputs at t_{k+1} of the blocks before it
and those at t_k of the plant. Jacobi: every block sees outputs at t_k.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from conftest import ROOT, SCENARIOS, helix_text
from numpy.testing import assert_allclose

from auv import composition
from auv.components import AdaptiveSMC, Plant, ThrusterAllocation, VelocityController
from auv.parameters import KinematicGains
from auv.reference import Helix, broken_line
from auv.smc import SMCParameters
from auv_study.metrics import position_error
from cosim import run_scenario, simulate
from cosim.api import prepare

SIGNALS = list(composition.SIGNALS)


def compose(name: str, controller: str, jacobi: bool = False, stop: float | None = None):
    """Run the five blocks in-process; return the recorded SIGNALS, one row per t_k."""
    sc = prepare(SCENARIOS / f"{name}.toml", controller=controller, stop=stop)
    plant_p = sc.component("plant").parameters
    ref_p = sc.component("reference").parameters
    reference = broken_line() if ref_p["path"] == "broken_line" else Helix()
    plant = Plant()
    plant.reset([plant_p[k] for k in ("x0", "y0", "z0", "psi0")])
    velocity = VelocityController(
        KinematicGains(), sc.component("velocity").parameters["neurodynamics"]
    )
    smc = AdaptiveSMC(
        replace(
            SMCParameters.default(),
            anti_windup=sc.component("smc").parameters.get("anti_windup", True),
        )
    )  # backstepping: the literal law
    return composition.compose(
        reference,
        plant,
        velocity,
        smc,
        ThrusterAllocation(),
        sc.start_time,
        sc.step_size,
        sc.n_steps,
        jacobi,
    )


@pytest.mark.parametrize("controller", ["hybrid", "backstepping"])
@pytest.mark.parametrize("name", ["broken-line", "helix"])
def test_cosimulation_equals_in_process_composition(fmu_dir, name, controller):
    df = run_scenario(SCENARIOS / f"{name}.toml", controller=controller)
    expected = compose(name, controller)
    assert df.shape[0] == expected.shape[0]
    assert_allclose(df[SIGNALS].to_numpy(), expected, rtol=0, atol=1e-9)
    h = df["time"].iloc[1]
    assert np.array_equal(df["time"].to_numpy(), np.arange(len(df)) * h)


def test_jacobi_coupling_sees_outputs_at_t_k(fmu_dir, tmp_path):
    text = helix_text().replace('algorithm = "gauss-seidel"', 'algorithm = "jacobi"')
    path = tmp_path / "helix-jacobi.toml"
    path.write_text(text)
    df = run_scenario(path, stop=10.0)
    assert_allclose(
        df[SIGNALS].to_numpy(),
        compose("helix", "hybrid", jacobi=True, stop=10.0),
        rtol=0,
        atol=1e-9,
    )
    # and it differs from Gauss-Seidel: the coupling is really what the option says
    gs = compose("helix", "hybrid", stop=10.0)
    assert np.max(np.abs(df[SIGNALS].to_numpy() - gs)) > 1e-3


@pytest.mark.parametrize("name", ["broken-line", "helix"])
def test_hybrid_converges(fmu_dir, name):
    """Slowly, with the thrust-feasible defaults (docs/paper-claims.md, "The price"): within
    15 cm over the last 10 s, within 5 cm at the end, and still closing in."""
    df = run_scenario(name, controller="hybrid")
    err = position_error(df)
    last = (df.time >= df.time.iloc[-1] - 10.0).to_numpy()
    assert err[last].max() < 0.15 and err[-1] < 0.05
    assert err[-1] < err[last][0]


@pytest.mark.parametrize("name", ["broken-line", "helix"])
def test_halving_the_step_changes_the_metrics_little(fmu_dir, name):
    """RMS error changes < 2 mm, final error < 5 mm (it is ~|v_d| h: the GS one-step lead)."""
    metrics = []
    for step in (0.01, 0.005):
        df = run_scenario(name, controller="hybrid", step=step)
        err = position_error(df)
        metrics.append((np.sqrt(np.mean(err**2)), err[-1]))
    (rms1, final1), (rms2, final2) = metrics
    assert abs(rms1 - rms2) < 2e-3
    assert abs(final1 - final2) < 5e-3


def test_plant_swap_sets_known_parameters_and_warns_about_the_rest(fmu_dir, tmp_path):
    """A plant variant without ``thrust_saturation`` and with doubled surge drag."""
    variant = """
from dataclasses import replace

from auv import composition
from auv.components import Plant
from auv_fmu.plant import PLANT_VARIABLES, PlantSlave


class AUVPlant(PlantSlave):
    \"\"\"Variant: no thrust_saturation parameter, twice the linear surge drag.\"\"\"

    VARIABLES = tuple(replace(v, start=2 * v.start) if v.name == "d11" else v
                      for v in PLANT_VARIABLES)
    thrust_saturation = False

    def make_model(self):
        return Plant()

    def advance(self, h):
        self.model.advance(*self.commands(), h)
"""
    script = tmp_path / "variant_plant.py"
    script.write_text(variant)
    # build in a fresh process: FMUs run here put their bundled pythonfmu on sys.path
    subprocess.run(
        [
            sys.executable,
            str(ROOT / "build.py"),
            "--script",
            str(script),
            "--model-id",
            "AUVPlant",
            "--out",
            str(tmp_path),
        ],
        check=True,
        capture_output=True,
    )
    fmu = tmp_path / "AUVPlant.fmu"
    # the controller sets the plant's thrust_saturation, which the variant lacks
    result, warnings = simulate(
        "helix-robust", controller="hybrid-saturated", replace={"plant": fmu}, stop=2.0
    )
    assert len(warnings) == 1 and "thrust_saturation" in warnings[0]
    swapped = result.to_dataframe()
    nominal = run_scenario("helix-robust", controller="hybrid-saturated", stop=2.0)
    assert swapped.x.iloc[0] == nominal.x.iloc[0] == -0.5  # x0 was set on the variant
    assert np.max(np.abs(swapped.u - nominal.u)) > 1e-3  # and it is another plant


def test_a_prepared_scenario_keeps_its_controller_when_run(fmu_dir):
    """``simulate(prepare(..., controller=C))`` runs C, not the default controller again."""
    from cosim.api import prepare, simulate

    sc = prepare(SCENARIOS / "helix.toml", controller="backstepping", stop=1.0)
    result, _ = simulate(sc)
    assert result.metadata["controller"] == "backstepping"
    assert result.metadata["fmus"]["velocity"]["parameters"]["neurodynamics"] is False
