"""Input tables ([[inputs]], run --input): FMPy's Input semantics, the checks before a run
(one line, exit 2, nothing written), and a table's travel (fingerprint, Dask parcel, SSP).

The FMUs driven are the Modelica Reference FMUs' Feedthrough (tests/reference_fmus): no
build needed."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest
from conftest import run_cli

from cosim import api
from cosim.base.errors import InputError
from cosim.campaigns.jobs import Job
from cosim.campaigns.remote import Packer, unpack
from cosim.config import inputs
from cosim.fmi import fingerprint
from cosim.run.master import Master

FEEDTHROUGH = Path(__file__).parent / "reference_fmus" / "3.0" / "Feedthrough.fmu"


def feedthrough(folder: Path, table: str | None, extra: str = "", name: str = "in.csv") -> Path:
    """A Feedthrough scenario (component ``m``, 2 s at 0.1 s) driven by ``table``."""
    shutil.copy(FEEDTHROUGH, folder / "Feedthrough.fmu")
    if table is not None:
        (folder / name).write_text(table)
    path = folder / "ft.toml"
    feed = f'[[inputs]]\nfile = "{name}"\nto = "m"\n' if table is not None else ""
    path.write_text(
        f'stop_time = 2.0\nstep_size = 0.1\n{extra}[components.m]\nfmu = "Feedthrough.fmu"\n' + feed
    )
    return path


def column(path: Path, name: str) -> list[str]:
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    return [r[rows[0].index(name)] for r in rows[1:]]


def test_a_table_follows_fmpys_input_semantics(tmp_path):
    """Continuous Reals linear between rows; discrete values the row at or before t_k, the
    row after a jump (a repeated time); the first row held before it, the last after."""
    table = (
        "time,Float64_continuous_input,Float64_discrete_input,Int32_input\n"
        "0.2,1.0,1.0,1\n"
        "0.6,3.0,1.0,1\n"
        "1.0,3.0,2.0,2\n"
        "1.0,10.0,5.0,5\n"
        "1.5,0.0,5.0,7\n"
    )
    out, _ = api.run_to_csv(feedthrough(tmp_path, table), tmp_path / "o.csv")
    cont = [float(v) for v in column(out, "Float64_continuous_output")]
    disc = [float(v) for v in column(out, "Float64_discrete_output")]
    ints = [int(v) for v in column(out, "Int32_output")]
    # Feedthrough's outputs show at t_{k+1} the inputs set before the step from t_k
    assert cont[0] == 1.0 and cont[1] == 1.0 and cont[2] == 1.0  # held before 0.2
    assert cont[5] == pytest.approx(2.0)  # t_k = 0.4: halfway from 1 to 3
    assert cont[11] == 10.0  # t_k = 1.0: after the jump
    assert cont[14] == pytest.approx(4.0)  # t_k = 1.3: 10 -> 0 over 0.5 s
    assert cont[-1] == 0.0  # the last row held
    assert disc[10] == 1.0 and disc[11] == 5.0 and disc[12] == 5.0
    assert ints[10] == 1 and ints[11] == 5 and ints[15] == 5 and ints[16] == 7


@pytest.mark.parametrize(
    "table, message",
    [
        ("time,nope\n0,1\n", "column 'nope' is no variable of m"),
        (
            "time,Float64_tunable_parameter\n0,1\n",
            "m.Float64_tunable_parameter is a parameter, not an input",
        ),
        ("time,String_input\n0,a\n", "m.String_input is a String input"),
        ("time,Binary_input\n0,00\n", "m.Binary_input is a Binary input"),
        ("time,Int8_input\n0,1\n1,128\n", "128 is outside Int8's range -128 to 127"),
        ("time,Int8_input\n0,1.5\n", "'1.5' is not a whole number (Int8)"),
        ("time,Boolean_input\n0,maybe\n", "'maybe' is not a Boolean"),
        ("time,Float64_continuous_input\n0,x\n", "'x' is not a number (Float64)"),
        ("time,Int8_input\n1,1\n0.5,1\n", "time 0.5 is before the row above (1.0)"),
        ("time,Int8_input\n0,1\nNaN,1\n", "line 3: time is NaN"),
        ("time,Float64_continuous_input\n0,nan\n", "Float64_continuous_input is nan"),
        ("time,Int8_input\n0,1,2\n", "line 2: 3 cells, the header has 2"),
        ("Int8_input,time\n1,0\n", "the first column must be 'time'"),
        ("time\n0\n", "has no column besides time"),
        ("time,Int8_input\n", "has no rows"),
        ("", "is empty"),
        ("time,a,a\n0,1,1\n", "column 'a' is empty or twice"),
        ("time,Int8_input\nx,1\n", "time 'x' is not a number"),
        ("time,Int8_input\n1e999,1\n", "time 1e999 is infinite"),
        ("time,Float64_continuous_input\n0,1e999\n", "1e999 is outside Float64's range"),
        ("time,Float32_continuous_input\n0,1e39\n", "1e39 is outside Float32's range"),
        ("time,Enumeration_input\n0,3\n", "3 is no item of the enumeration ([1, 2])"),
        ("time,Int8_input\n-1e308,0\n1e308,1\n", "too far apart to interpolate"),
        ("time,Int64_input\n0,1e18\n", "write the integer's digits"),
    ],
)
def test_a_bad_table_is_one_line_and_nothing_is_written(table, message, tmp_path):
    sc = feedthrough(tmp_path, table)
    done = run_cli("run", str(sc), "--quiet", "--out", str(tmp_path / "o.csv"))
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and message in done.stderr, done.stderr
    assert not list(tmp_path.glob("o*"))


def test_a_table_feeds_no_connected_input_and_no_event_target(tmp_path):
    wired = (
        '[components.src]\nfmu = "Feedthrough.fmu"\n'
        '[[connections]]\nfrom = "src"\nto = "m"\n'
        'variables = ["Float64_continuous_output"]\nto_variables = ["Float64_continuous_input"]\n'
    )
    sc = feedthrough(tmp_path, "time,Float64_continuous_input\n0,1\n", wired)
    done = run_cli("run", str(sc), "--quiet")
    assert done.returncode == 2 and "is fed by a connection" in done.stderr
    sc = feedthrough(tmp_path, "time,Int8_input\n0,1\n")
    done = run_cli("run", str(sc), "--quiet", "--event", "at=0.5,target=m.Int8_input,set=3")
    assert done.returncode == 2 and "m.Int8_input is the target of an event" in done.stderr
    done = run_cli("run", str(sc), "--quiet", "--input", f"m={tmp_path / 'in.csv'}")
    assert done.returncode == 2 and "is driven by input table" in done.stderr


@pytest.mark.parametrize(
    "spec, message",
    [
        ('file = "../x.csv"\nto = "m"', "is outside the scenario's folder"),
        ('file = "missing.csv"\nto = "m"', "file 'missing.csv' not found"),
        ('file = "in.csv"\nto = "nobody"', "no component 'nobody'"),
        ('file = "in.csv"\nto = []', "give a component's name or a list"),
        ('file = "in.csv"', "missing key 'to'"),
        ('to = "m"', "missing key 'file'"),
        ('file = "in.csv"\nto = "m"\nscale = 2', "unknown key 'scale'"),
        ('file = "link.csv"\nto = "m"', "is outside the scenario's folder"),
        ('file = "loop.csv"\nto = "m"', "cannot be resolved"),
    ],
)
def test_a_bad_inputs_entry_is_one_line(spec, message, tmp_path):
    (tmp_path / "in.csv").write_text("time,Int8_input\n0,1\n")
    (tmp_path.parent / "x.csv").write_text("time,Int8_input\n0,1\n")
    (tmp_path / "link.csv").symlink_to(tmp_path.parent / "x.csv")
    (tmp_path / "loop.csv").symlink_to(tmp_path / "loop2.csv")
    (tmp_path / "loop2.csv").symlink_to(tmp_path / "loop.csv")
    sc = feedthrough(tmp_path, None)
    sc.write_text(sc.read_text() + f"[[inputs]]\n{spec}\n")
    done = run_cli("run", str(sc), "--quiet", "--out", str(tmp_path / "o.csv"))
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert message in done.stderr
    assert not list(tmp_path.glob("o*"))


@pytest.mark.parametrize(
    "option, message",
    [
        ("m", "give COMPONENT=FILE"),
        ("m=", "give COMPONENT=FILE"),
        ("m=/dev/null", "/dev/null is not a regular file or a pipe"),  # /dev/zero: RLIMIT_AS
        ("m=nothing.csv", "nothing.csv not found"),
        ("m,m=in.csv", "give a component's name or a list of distinct names"),
        ("q=in.csv", "no component 'q'"),
    ],
)
def test_a_bad_input_option_is_one_line(option, message, tmp_path):
    sc = feedthrough(tmp_path, None)
    (tmp_path / "in.csv").write_text("time,Int8_input\n0,1\n")
    done = run_cli("run", str(sc), "--quiet", "--input", option, cwd=tmp_path)
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert message in done.stderr


def test_a_table_of_many_columns_is_checked_in_linear_time(tmp_path):
    """200,000 columns: refused at once (the bound is 100,000), not after a quadratic scan."""
    names = ",".join(f"c{i}" for i in range(200_000))
    (tmp_path / "wide.csv").write_text(f"time,{names}\n")
    with pytest.raises(InputError, match="more than 100000"):
        inputs.from_option(f"m={tmp_path / 'wide.csv'}")
    names = ",".join(f"c{i}" for i in range(99_998)) + ",c0"
    (tmp_path / "wide.csv").write_text(f"time,{names}\n")
    with pytest.raises(InputError, match="column 'c0' is empty or twice"):
        inputs.from_option(f"m={tmp_path / 'wide.csv'}")


def test_a_table_larger_than_the_bound_is_refused_before_it_is_read_whole(tmp_path, monkeypatch):
    monkeypatch.setenv("COSIM_MAX_TEXT_MIB", str(64 / 2**20))
    (tmp_path / "big.csv").write_text("time,Int8_input\n" + "0,1\n" * 100)
    with pytest.raises(InputError, match="larger than"):
        inputs.from_option(f"m={tmp_path / 'big.csv'}")


def test_no_output_replaces_the_table_the_run_reads(tmp_path):
    sc = feedthrough(tmp_path, "time,Int8_input\n0,1\n")
    before = (tmp_path / "in.csv").read_bytes()
    done = run_cli("run", str(sc), "--quiet", "--out", str(tmp_path / "in.csv"))
    assert done.returncode == 2 and "would replace the input table in.csv" in done.stderr
    (tmp_path / "t.json").write_bytes(before)  # a table that the result's sidecar would be
    table = f"m={tmp_path / 't.json'}"
    out = str(tmp_path / "t.csv")
    done = run_cli("run", str(feedthrough(tmp_path, None)), "--input", table, "--out", out)
    assert (
        done.returncode == 2 and "t.json: writing it would replace the input table" in done.stderr
    )
    assert (tmp_path / "in.csv").read_bytes() == before == (tmp_path / "t.json").read_bytes()
    assert not (tmp_path / "t.csv").exists()


def test_a_table_is_in_the_fingerprint_and_the_sidecar(tmp_path):
    sc = feedthrough(tmp_path, "time,Int8_input\n0,1\n")
    parts = fingerprint.parts([api.prepare(sc)])
    (tmp_path / "in.csv").write_text("time,Int8_input\n0,2\n")  # changed between runs
    changed = fingerprint.changes(parts, fingerprint.parts([api.prepare(sc)]))
    assert changed == ["input table in.csv (m) changed"]
    out, _ = api.run_to_csv(sc, tmp_path / "o.csv")
    listed = json.loads(out.with_suffix(".json").read_text())["inputs"]
    assert listed[0]["file"] == "in.csv" and listed[0]["to"] == ["m"]
    assert listed[0]["columns"] == ["Int8_input"] and listed[0]["rows"] == 1


def test_a_table_travels_inside_a_dask_parcel(tmp_path):
    """The parcel carries the table's content: the worker reads no file of the client."""
    sc = feedthrough(tmp_path, "time,Int32_input\n0,3\n1,9\n")
    blobs: dict[str, bytes] = {}
    parcel = Packer(blobs.__setitem__).pack(Job("r", sc))
    (tmp_path / "in.csv").unlink()
    shipped = unpack(parcel, blobs, tmp_path / "worker")  # type: ignore[arg-type]
    result = Master(shipped).run().to_dataframe()
    assert list(result["Int32_output"].iloc[[0, 10, 11, -1]]) == [3, 3, 9, 9]


def test_an_ssp_export_refuses_input_tables_in_one_line(tmp_path):
    sc = feedthrough(tmp_path, "time,Int8_input\n0,1\n")
    done = run_cli("export-ssp", str(sc), "--out", str(tmp_path / "a.ssp"))
    assert done.returncode == 2 and "archives carry no input tables" in done.stderr
    assert not (tmp_path / "a.ssp").exists()


def test_a_one_component_scenario_needs_no_connections(tmp_path):
    out, _ = api.run_to_csv(feedthrough(tmp_path, None), tmp_path / "o.csv")
    assert len(column(out, "time")) == 21


def test_no_result_file_of_a_run_replaces_what_it_reads(tmp_path):
    """Not the partial result's sidecar, not the scenario, not the FMU."""
    sc = feedthrough(tmp_path, "time,Int8_input\n0,1\n", name="r.incomplete.json")
    keep = {p: p.read_bytes() for p in tmp_path.iterdir()}
    for out, why in (
        ("r.csv", "which this run reads"),
        ("ft.toml", "a .toml file is not a run's result"),
        ("Feedthrough.fmu", "a .fmu file is not a run's result"),
    ):
        done = run_cli("run", str(sc), "--quiet", "--out", str(tmp_path / out))
        assert done.returncode == 2 and why in done.stderr, done.stderr
    assert {p: p.read_bytes() for p in keep} == keep


def test_timing_and_converge_write_over_nothing_their_runs_read(tmp_path):
    sc = feedthrough(tmp_path, "time,Float64_continuous_input\n0,1\n", name="converge.json")
    keep = {p: p.read_bytes() for p in tmp_path.iterdir()}
    for out in ("converge.json", "ft.toml"):
        done = run_cli("timing", str(sc), "--runs", "1", "--out", str(tmp_path / out))
        assert done.returncode == 2 and "which this run reads" in done.stderr, done.stderr
    done = run_cli("converge", str(sc), "--quiet", "--out", str(tmp_path))
    assert done.returncode == 2 and "the input table converge.json" in done.stderr, done.stderr
    assert {p: p.read_bytes() for p in keep} == keep
