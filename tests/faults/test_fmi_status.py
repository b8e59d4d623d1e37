"""FMI status handling: our FMUs refuse bad data without raising; the master stops cleanly.

pythonfmu 0.7 turns an exception escaping an FMU call into fmi2Fatal and a do_step that
returns False into fmi2Discard. Our FMUs log bad data as an error and refuse the next step;
the master stops on any status but OK/Warning, names instance, call, time and log message,
frees what the standard allows and writes only the ``.incomplete.csv``.
"""

from __future__ import annotations

import shutil

import pytest
from fmpy.fmi1 import FMICallException

from faults.helpers import cosim, logged_instance, scenario_with

NAN, INF = float("nan"), float("inf")


@pytest.fixture
def allocation(fmu_dir):
    """An initialized ThrusterAllocation instance and its log (through real FMI calls)."""
    log: list[str] = []
    with logged_instance(
        fmu_dir / "ThrusterAllocation.fmu", "alloc", lambda status, message: log.append(message)
    ) as (slave, md):
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        yield slave, {v.name: v.valueReference for v in md.modelVariables}, log


def _discarded(slave, t: float, h: float) -> None:
    with pytest.raises(FMICallException) as info:
        slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)
    assert info.value.status == 2  # fmi2Discard, not fmi2Fatal


@pytest.mark.parametrize("value", [NAN, INF, -INF])
def test_a_non_finite_input_is_logged_and_refuses_the_next_step(allocation, value):
    slave, vrs, log = allocation
    slave.setReal([vrs["tau_X"]], [value])  # accepted: fmi2OK
    assert any(f"input tau_X = {value!r} is not finite" in m for m in log)
    _discarded(slave, 0.0, 0.01)
    assert "step from t = 0.0 refused: input tau_X" in log[-1]


def test_a_non_finite_parameter_is_logged_and_refuses_the_next_step(allocation):
    slave, vrs, log = allocation
    slave.setReal([vrs["Tm"]], [NAN])
    _discarded(slave, 0.0, 0.01)
    assert "parameter Tm = nan is not finite" in log[-1]


@pytest.mark.parametrize("h", [0.0, -0.01, NAN, INF])
def test_a_step_size_that_is_not_positive_is_refused(allocation, h):
    slave, _, log = allocation
    _discarded(slave, 0.0, h)
    assert f"step size {h!r}" in log[-1]


def test_a_communication_point_off_the_fmu_clock_is_refused(allocation):
    slave, _, log = allocation
    slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
    _discarded(slave, 0.5, 0.01)
    assert "communication point t = 0.5 does not match this FMU's time 0.01" in log[-1]
    # within 1e-9 relative (ecos accumulates t += h): accepted
    slave.doStep(currentCommunicationPoint=0.01 * (1 + 1e-10), communicationStepSize=0.01)


def test_after_a_refused_step_the_fmu_can_go_on(allocation):
    slave, vrs, _ = allocation
    slave.setReal([vrs["tau_X"]], [NAN])
    _discarded(slave, 0.0, 0.01)
    slave.setReal([vrs["tau_X"]], [1.0])
    slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
    assert slave.getReal([vrs["T1"]]) == [pytest.approx(1.0 / 240.0)]


def _run_faulty(tmp_path, faulty_plant, fault: str, fault_time: float = 0.5):
    shutil.copy(faulty_plant, tmp_path / "FaultyPlant.fmu")  # a scenario's FMUs: its folder
    sc = scenario_with(
        tmp_path,
        {
            'fmu = "AUVPlant"': 'fmu = "FaultyPlant.fmu"',
            "psi0 = 0.0 }": f'psi0 = 0.0, fault = "{fault}", fault_time = {fault_time} }}',
        },
    )
    out = tmp_path / "out.csv"
    return cosim("run", str(sc), "--stop", "2", "--out", str(out)), out


def _incomplete_rows(out) -> list[str]:
    return out.with_name("out.incomplete.csv").read_text().splitlines()


def test_a_discarded_step_stops_the_run_with_the_fmus_reason(tmp_path, faulty_plant):
    proc, out = _run_faulty(tmp_path, faulty_plant, "discard")
    assert proc.returncode == 1
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert (
        "plant: fmi2DoStep failed with status 2 (discard) at t = 0.5: injected discard at t = 0.5"
    ) in proc.stderr
    assert not out.exists()
    rows = _incomplete_rows(out)
    assert len(rows) == 1 + 51 and rows[-1].startswith("0.5,")  # t = 0 .. 0.5 complete


def test_an_exception_in_an_fmu_is_fatal_and_nothing_is_called_after_it(tmp_path, faulty_plant):
    # a call into the FMU after fmi2Fatal would dereference pythonfmu's cleared slave
    proc, out = _run_faulty(tmp_path, faulty_plant, "raise")
    assert proc.returncode == 1, proc.stderr
    assert "plant: fmi2DoStep failed with status 4 (fatal) at t = 0.5" in proc.stderr
    assert "injected exception at t = 0.5" in proc.stderr
    assert not out.exists() and len(_incomplete_rows(out)) == 52


def test_non_finite_outputs_are_a_divergence(tmp_path, faulty_plant):
    proc, out = _run_faulty(tmp_path, faulty_plant, "nan")
    assert proc.returncode == 1
    assert "simulation diverged at t = 0.51: x = nan" in proc.stderr
    assert len(_incomplete_rows(out)) == 53


def test_a_bad_string_parameter_stops_initialization_naming_the_call(tmp_path):
    sc = scenario_with(tmp_path, {'path = "helix"': 'path = "nope"'})
    out = tmp_path / "out.csv"
    proc = cosim("run", str(sc), "--stop", "1", "--out", str(out))
    assert proc.returncode == 1
    assert (
        "reference: fmi2GetReal at t = 0.0 logged an error: computing the outputs at "
        "t = 0.0: ValueError: path must be one of"
    ) in proc.stderr
    assert not out.exists()


def test_a_successful_run_removes_the_partial_result_of_a_failed_one(tmp_path, faulty_plant):
    proc, out = _run_faulty(tmp_path, faulty_plant, "discard")
    assert proc.returncode == 1 and out.with_name("out.incomplete.csv").exists()
    proc, out = _run_faulty(tmp_path, faulty_plant, "discard", fault_time=100.0)
    assert proc.returncode == 0, proc.stderr
    assert out.exists() and not out.with_name("out.incomplete.csv").exists()
    assert not out.with_name("out.incomplete.json").exists()


def test_an_error_logged_with_an_ok_step_does_not_stop_the_run(tmp_path, faulty_plant):
    """While stepping, the status is what counts (FMI 2.0): the run goes on."""
    proc, out = _run_faulty(tmp_path, faulty_plant, "log_error")
    assert proc.returncode == 0, proc.stderr
    assert len(out.read_text().splitlines()) == 1 + 201


def test_a_failed_run_in_compare_is_one_line_too(tmp_path, faulty_plant):
    shutil.copy(faulty_plant, tmp_path / "FaultyPlant.fmu")
    sc = scenario_with(
        tmp_path,
        {
            'fmu = "AUVPlant"': 'fmu = "FaultyPlant.fmu"',
            "psi0 = 0.0 }": 'psi0 = 0.0, fault = "discard" }',
        },
    )
    proc = cosim("compare", str(sc), "--out", str(tmp_path / "cmp"), "--controllers", "hybrid")
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert "scenario helix, hybrid: plant: fmi2DoStep failed with status 2" in proc.stderr


def test_a_stop_token_ends_the_run_at_the_next_step_and_stays_its_own(fmu_dir, tmp_path):
    """A stop requested before the first step ends the run after it (the rows of t0 and t1
    kept as the incomplete result); the token is the run's own: the next command runs."""
    import pandas as pd

    from cosim import api, cli
    from cosim.base.stop import StopToken
    from cosim.run.results import Interrupted

    token = StopToken()
    token.request(15)
    with pytest.raises(Interrupted, match=r"interrupted at t = 0\.01"):
        api.run_to_csv("helix", tmp_path / "a.csv", stop=1.0, stop_token=token)
    partial = pd.read_csv(tmp_path / "a.incomplete.csv")
    assert list(partial.time) == [0.0, 0.01] and not (tmp_path / "a.csv").exists()
    assert (
        cli.main(["run", "helix", "--stop", "0.05", "--out", str(tmp_path / "a.csv"), "--quiet"])
        == 0
    )
    assert (tmp_path / "a.csv").exists() and not (tmp_path / "a.incomplete.csv").exists()
