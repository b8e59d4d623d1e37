"""The master on FMUs nobody here wrote: the Modelica Reference FMUs (tests/reference_fmus,
C code built with their CMake), FMI 2.0 and 3.0, each as a one-component scenario.

Each co-simulation model must give its shipped ``<model>_out.csv`` at the reference's own
step, value for value (these FMUs are deterministic C: equal, not close); Stair ends the
run itself; Feedthrough, driven by an input table, must equal what FMPy's ``simulate_fmu``
gives with the same input; Clocks, StateSpace and Roberts are refused in one line.
"""

from __future__ import annotations

import csv
import json
import shutil
import socket
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from conftest import run_cli
from fmpy import read_model_description, simulate_fmu

from cosim import api
from cosim.config.inputs import read_table
from cosim.run.input_feed import signals
from cosim.run.master import Master

HERE = Path(__file__).parent / "reference_fmus"
RESULTS = HERE / "expected"  # (not "results/": .gitignore keeps run outputs out)
#: model -> (stop time, step) of its reference result
MODELS = {
    "BouncingBall": (3.0, 0.01),
    "Dahlquist": (10.0, 0.1),
    "VanDerPol": (20.0, 0.01),
    "Stair": (10.0, 0.2),
    "Resource": (1.0, 1.0),
    "Feedthrough": (2.0, 0.1),
}
VERSIONS = ("2.0", "3.0")


def scenario(folder: Path, version: str, model: str, extra: str = "", top: str = "") -> Path:
    """A one-component scenario of the reference FMU, beside a copy of it (no
    connections): ``top`` goes before its tables, ``extra`` after them."""
    shutil.copy(HERE / version / f"{model}.fmu", folder / f"{model}.fmu")
    stop, step = MODELS.get(model, (1.0, 0.1))
    path = folder / f"{model}.toml"
    path.write_text(
        f"stop_time = {stop!r}\nstep_size = {step!r}\n{top}"
        f'[components.m]\nfmu = "{model}.fmu"\n{extra}'
    )
    return path


def read_rows(path: Path) -> tuple[list[str], list[list[str]]]:
    with open(path, newline="") as handle:
        lines = list(csv.reader(handle))
    return lines[0], lines[1:]


def value(cell: str) -> float:
    """A reference CSV cell as a number (fmusim writes Booleans as true/false)."""
    booleans = {"true": 1.0, "false": 0.0}
    return booleans[cell] if cell in booleans else float(cell)


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("model", sorted(MODELS))
def test_a_reference_fmu_gives_its_reference_result(version, model, tmp_path):
    out, warnings = api.run_to_csv(scenario(tmp_path, version, model), tmp_path / "o.csv")
    header, rows = read_rows(out)
    ref_header, ref_rows = read_rows(RESULTS / f"{model}_out.csv")
    assert len(rows) == len(ref_rows)
    compared = [c for c in ref_header if c in header]
    outputs = {
        v.name: v.type
        for v in read_model_description(str(tmp_path / f"{model}.fmu")).modelVariables
        if v.causality == "output"
    }
    unrecorded = {n for n, t in outputs.items() if t in ("String", "Binary")}
    # every output is recorded but String and Binary; FMI 2.0's Feedthrough lacks some
    assert set(ref_header) - set(compared) == unrecorded | (set(ref_header) - {"time", *outputs})
    assert set(header) == {"time", *outputs} - unrecorded
    for name in compared:
        ours = [value(r[header.index(name)]) for r in rows]
        theirs = [value(r[ref_header.index(name)]) for r in ref_rows]
        assert ours == theirs, name
    if unrecorded:
        assert any("String and Binary outputs are not recorded" in w for w in warnings)


@pytest.mark.parametrize("version", VERSIONS)
def test_stair_ends_the_run_itself_and_its_integer_counter_is_recorded(version, tmp_path):
    sc = scenario(tmp_path, version, "Stair")
    done = run_cli("run", str(sc), "--out", str(tmp_path / "s.csv"), "--quiet")
    assert done.returncode == 0
    assert done.stderr.count("\n") == 1 and "m asked to end the run in its step to t = 9.0" in (
        done.stderr
    )
    header, rows = read_rows(tmp_path / "s.csv")
    assert header == ["time", "counter"]
    assert rows[-1] == ["9.0", "10"] and len(rows) == 46  # t = 0 .. 9, not to the stop time 10
    sidecar = json.loads((tmp_path / "s.json").read_text())
    assert sidecar["types"] == {
        "time": "Real",
        "counter": "Integer" if version == "2.0" else "Int32",
    }
    assert sidecar["ended_early"]["time"] == 9.0 and sidecar["complete"] is True


def _fmpy_input(table_path: Path, fmu: Path, version: str) -> np.ndarray:
    """The table as FMPy's structured input, each column of its input's exact type."""
    variables = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    table = read_table(table_path, ("m",), "test", "test", table_path.name)
    return signals(table, [variables[c] for c in table.columns], version)


def _feedthrough_table(version: str, folder: Path) -> Path:
    """FMI 3.0: the shipped Feedthrough_in.csv (Int8 ... UInt64 at both ends of their
    ranges). FMI 2.0 has none: a table of its own inputs (a ramp, a jump, integers at the
    ends of Int32, a Boolean, an enumeration)."""
    if version == "3.0":
        return shutil.copy(RESULTS / "Feedthrough_in.csv", folder / "in.csv")
    path = folder / "in.csv"
    path.write_text(
        "time,Float64_continuous_input,Float64_discrete_input,Int32_input,Boolean_input,"
        "Enumeration_input\n"
        "0.0,0.0,1.5,-2147483648,false,1\n"
        "0.5,2.0,1.5,7,true,2\n"
        "1.0,1.0,-3.25,2147483647,false,1\n"
        "1.0,5.0,4.0,-1,true,2\n"
        "1.6,-1.0,4.0,0,true,1\n"
    )
    return path


@pytest.mark.parametrize("version", VERSIONS)
def test_feedthrough_with_an_input_table_equals_fmpy(version, tmp_path):
    table = _feedthrough_table(version, tmp_path)
    sc = scenario(tmp_path, version, "Feedthrough", '\n[[inputs]]\nfile = "in.csv"\nto = "m"\n')
    out, _ = api.run_to_csv(sc, tmp_path / "o.parquet")
    ours = pq.read_table(out).to_pandas()
    fmu = tmp_path / "Feedthrough.fmu"
    theirs = simulate_fmu(
        str(fmu),
        stop_time=2.0,
        output_interval=0.1,
        fmi_type="CoSimulation",
        input=_fmpy_input(table, fmu, version),
    )
    assert len(ours) == len(theirs) == 21
    assert np.array_equal(ours["time"].to_numpy(), theirs["time"])
    for name in ours.columns[1:]:
        np.testing.assert_array_equal(ours[name].to_numpy(), theirs[name], err_msg=name)
        assert ours[name].dtype == theirs[name].dtype, name  # typed, not float64
    if version == "3.0":  # 64-bit integers exact at both ends of their ranges
        assert ours["Int64_output"].iloc[-1] == 2**63 - 1
        assert ours["UInt64_output"].iloc[-1] == 2**64 - 1
        assert ours["Int64_output"].iloc[0] == -(2**63)


def test_typed_columns_are_exact_in_the_csv_and_typed_in_the_sidecar(tmp_path):
    _feedthrough_table("3.0", tmp_path)
    sc = scenario(tmp_path, "3.0", "Feedthrough", '\n[[inputs]]\nfile = "in.csv"\nto = "m"\n')
    out, _ = api.run_to_csv(sc, tmp_path / "o.csv")
    header, rows = read_rows(out)
    last = dict(zip(header, rows[-1]))
    assert last["UInt64_output"] == "18446744073709551615"
    assert last["Int64_output"] == "9223372036854775807"
    assert last["Int8_output"] == "127" and last["Boolean_output"] == "0"
    first = dict(zip(header, rows[0]))
    assert first["Int64_output"] == "-9223372036854775808"
    types = json.loads((tmp_path / "o.json").read_text())["types"]
    assert types["UInt64_output"] == "UInt64" and types["Float32_continuous_output"] == "Float32"
    assert types["Boolean_output"] == "Boolean" and types["Enumeration_output"] == "Enumeration"
    # the Real columns first, then the others, in the FMU's order
    assert header[:3] == ["time", "Float64_continuous_output", "Float64_discrete_output"]


def test_record_picks_typed_outputs_and_refuses_a_string_one(tmp_path):
    sc = scenario(tmp_path, "3.0", "Feedthrough", top='record = ["m.UInt8_output"]\n')
    out, _ = api.run_to_csv(sc, tmp_path / "o.csv")
    header, _ = read_rows(out)
    assert header.index("UInt8_output") == 3  # after time and the two Float64 outputs
    sc = scenario(tmp_path, "3.0", "Feedthrough", top='record = ["m.String_output"]\n')
    done = run_cli("run", str(sc), "--out", str(tmp_path / "p.csv"), "--quiet")
    assert done.returncode == 2 and "String and Binary outputs are not recorded" in done.stderr
    assert not (tmp_path / "p.csv").exists()


@pytest.mark.parametrize(
    "model, feature",
    [
        ("Clocks", "offers only Scheduled Execution"),
        ("StateSpace", "declares arrays (A, B, C and 6 more)"),
        ("Roberts", "implements the DAE layered standard (extra/org.fmi-standard.fmi-ls-dae)"),
    ],
)
def test_what_the_master_cannot_run_is_refused_in_one_line(model, feature, tmp_path):
    sc = scenario(tmp_path, "3.0", model)
    done = run_cli("run", str(sc), "--out", str(tmp_path / "o.csv"), "--quiet")
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and feature in done.stderr
    assert "Traceback" not in done.stderr and not list(tmp_path.glob("o*"))


def test_set_and_events_act_on_the_new_types_exactly(tmp_path):
    sc = scenario(tmp_path, "3.0", "Feedthrough")
    done = run_cli(
        "run",
        str(sc),
        "--quiet",
        "--out",
        str(tmp_path / "e.csv"),
        "--set",
        "m.Int64_input=9223372036854775807",  # beyond 2**53: stays an exact int
        "--set",
        "m.Boolean_input=true",
        "--set",
        "m.Float32_continuous_input=0.1",
        "--event",
        "name=a,at=0.5,target=m.UInt8_input,add=7",
        "--event",
        "name=b,at=1.0,until=1.5,target=m.Boolean_input,set=false",
        "--event",
        "name=c,at=1.0,target=m.Float32_continuous_input,scale=3",
    )
    assert done.returncode == 0, done.stderr
    header, rows = read_rows(tmp_path / "e.csv")
    at = [dict(zip(header, r)) for r in rows]  # at[k]: t = k h, h = 0.1
    assert {r["Int64_output"] for r in at} == {"9223372036854775807"}
    assert at[5]["UInt8_output"] == "0" and at[6]["UInt8_output"] == "7"
    assert [at[k]["Boolean_output"] for k in (10, 11, 15, 16)] == ["1", "0", "0", "1"]
    assert at[10]["Float32_continuous_output"] == "0.1"  # shortest float32 form
    assert at[11]["Float32_continuous_output"] == "0.3"


@pytest.mark.parametrize(
    "event, message",
    [
        ("target=m.UInt8_input,set=700", "m.UInt8_input is an UInt8: give 0 to 255, not 700.0"),
        ("target=m.Int8_input,scale=2", "m.Int8_input is an Int8: give set or add"),
        ("target=m.Int8_input,add=0.5", "give set or add with a whole number"),
        ("target=m.Boolean_input,add=1", "m.Boolean_input is a Boolean: give set = true or false"),
        ("target=m.String_input,set=1", "m.String_input is a String; events change numbers"),
    ],
)
def test_an_event_that_does_not_fit_its_type_is_one_line(event, message, tmp_path):
    sc = scenario(tmp_path, "3.0", "Feedthrough")
    done = run_cli("run", str(sc), "--quiet", "--event", f"name=a,at=0.5,{event}")
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert message in done.stderr


def test_an_event_that_takes_an_integer_out_of_its_range_stops_the_run(tmp_path):
    sc = scenario(tmp_path, "3.0", "Feedthrough")
    out = tmp_path / "o.csv"
    done = run_cli(
        "run",
        str(sc),
        "--quiet",
        "--out",
        str(out),
        "--event",
        "name=a,at=0.5,target=m.UInt8_input,add=700",
    )
    assert done.returncode == 1 and "give 0 to 255, not 700" in done.stderr
    assert not out.exists() and len(read_rows(tmp_path / "o.incomplete.csv")[1]) == 6


def test_the_udp_stream_carries_the_typed_columns(tmp_path):
    sc = scenario(tmp_path, "2.0", "Stair")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as listener:
        listener.bind(("127.0.0.1", 0))
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 2**20)
        port = listener.getsockname()[1]
        done = run_cli(
            "run", str(sc), "--quiet", "--out", str(tmp_path / "s.csv"),
            "--stream", f"udp://127.0.0.1:{port}",
        )  # fmt: skip
        assert done.returncode == 0, done.stderr
        listener.settimeout(2.0)
        got = [json.loads(listener.recv(65536)) for _ in range(46)]
    assert got[0] == {"timestamp": 0.0, "counter": 1}
    assert got[-1] == {"timestamp": 9.0, "counter": 10}


def test_an_fmu_that_ended_a_run_is_not_reused_from_the_pool(tmp_path):
    """Stair keeps its request to end across fmi2Reset/fmi3Reset: a pooled instance of it
    would end every later run after one step."""
    from cosim.fmi.pool import InstancePool

    for version in VERSIONS:
        sc = api.prepare(scenario(tmp_path, version, "Stair"))
        pool = InstancePool()
        try:
            ends = [Master(sc, pool).run().metadata["ended_early"]["time"] for _ in range(3)]
        finally:
            pool.close()
        assert ends == [9.0, 9.0, 9.0]


def test_an_fmu_asking_to_end_at_the_stop_time_ends_nothing_early(tmp_path):
    sc = scenario(tmp_path, "2.0", "Stair")
    sc.write_text(sc.read_text().replace("stop_time = 10.0", "stop_time = 9.0"))
    done = run_cli("run", str(sc), "--quiet", "--out", str(tmp_path / "s.csv"))
    assert done.returncode == 0 and done.stderr == ""
    assert "ended_early" not in json.loads((tmp_path / "s.json").read_text())
    assert read_rows(tmp_path / "s.csv")[1][-1] == ["9.0", "10"]


def test_events_keep_64_bit_integers_exact(tmp_path):
    sc = scenario(tmp_path, "3.0", "Feedthrough")
    text = sc.read_text() + (
        '[[events]]\nname = "a"\nat = 0.5\ntarget = "m.Int64_input"\nset = 9007199254740993\n'
        '[[events]]\nname = "b"\nat = 0.5\ntarget = "m.UInt64_input"\n'
        "set = 18446744073709551615\n"
    )
    sc.write_text(text)
    out, _ = api.run_to_csv(sc, tmp_path / "o.csv")
    header, rows = read_rows(out)
    last = dict(zip(header, rows[-1]))
    assert last["Int64_output"] == "9007199254740993"  # 2**53 + 1: no float could hold it
    assert last["UInt64_output"] == "18446744073709551615"


@pytest.mark.parametrize(
    "args, message",
    [
        (["--set", "m.Enumeration_input=7"], "give one of 1, 2 (1 = Option 1, 2 = Option 2)"),
        (["--event", "at=0.5,target=m.Enumeration_input,set=7"], "give one of 1, 2"),
        (["--event", "at=0.5,target=m.Int8_input,set=true"], "m.Int8_input is an Int8: give a"),
        (
            ["--set", "m.Float32_continuous_input=1e39"],
            "is a Float32: 1e+39 is beyond ±3.40282e+38",
        ),
        (["--event", "at=0.5,target=m.Float32_continuous_input,set=1e39"], "is beyond ±3.4"),
        (
            ["--event", "at=0.5,target=m.Float64_continuous_input,set=true"],
            "is a Float64: give a number, not true/false",
        ),
    ],
)
def test_enumerations_take_their_items_and_numbers_no_booleans(args, message, tmp_path):
    sc = scenario(tmp_path, "3.0", "Feedthrough")
    done = run_cli("run", str(sc), "--quiet", "--out", str(tmp_path / "o.csv"), *args)
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert message in done.stderr and not list(tmp_path.glob("o*"))


def test_a_failed_step_is_a_failure_whatever_its_terminate_flag_says():
    import ctypes

    from cosim.fmi.versions import FMI2, FMI3

    asked = ctypes.c_bool(True)
    assert FMI3.asked_to_end(None, 0, asked) and FMI3.asked_to_end(None, 2, asked)
    assert not FMI3.asked_to_end(None, 3, asked)  # fmi3Error
    assert not FMI3.asked_to_end(None, 4, asked)  # fmi3Fatal
    assert not FMI2.asked_to_end(None, 3, None) and not FMI2.asked_to_end(None, 0, None)


def test_a_campaign_over_a_foreign_fmu_marks_the_runs_it_ended(tmp_path):
    """No tracking columns, so no tracking metrics (and no error); each run of the pooled
    worker ends at 9 as the first did."""
    scenario(tmp_path, "2.0", "Stair")
    (tmp_path / "c.toml").write_text('scenario = "Stair.toml"\nruns = 3\n')
    done = run_cli("sweep", str(tmp_path / "c.toml"), "--out", str(tmp_path / "o"), "--quiet")
    assert done.returncode == 0, done.stderr
    with open(tmp_path / "o" / "table.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [r["ended_early"] for r in rows] == ["m at t = 9.0"] * 3
    assert all(r["error"] == "" and r["passed"] == "True" for r in rows)


def test_converge_on_a_scenario_without_real_signals_is_one_line(tmp_path):
    sc = scenario(tmp_path, "2.0", "Stair")
    done = run_cli("converge", str(sc), "--quiet", "--out", str(tmp_path / "c"))
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert "records no Real signal to judge" in done.stderr and not (tmp_path / "c").exists()
