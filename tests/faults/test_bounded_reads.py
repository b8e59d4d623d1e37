"""Every file a user names is read safely (issue 25, item 1): a regular file or a pipe,
never past its kind's bound (:mod:`cosim.base.files`). The commands fed ``/dev/zero`` run under
``RLIMIT_AS``, so that a regression is a MemoryError in the test, never the machine's
out-of-memory killer."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import SCENARIOS

from cosim.base import files
from cosim.base.errors import InputError
from faults.helpers import limited_address_space


def cosim_limited(*args: str, cwd: Path, env: dict[str, str] | None = None):
    """``python -m cosim ARGS`` in a process of bounded address space."""
    return subprocess.run(
        [sys.executable, "-m", "cosim", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env={**os.environ, "TMPDIR": str(cwd), **(env or {})},
        preexec_fn=limited_address_space,
        timeout=300,
    )


def one_line_2(done) -> str:
    assert done.returncode == 2, (done.returncode, done.stdout, done.stderr[-2000:])
    assert "Traceback" not in done.stderr and "MemoryError" not in done.stderr
    (line,) = done.stderr.strip().splitlines()
    return line


# --- the helper itself (unit tier) ----------------------------------------------------------


def test_a_regular_file_is_read_whole(tmp_path):
    (tmp_path / "a.toml").write_bytes(b"x = 1\n")
    assert files.read_bounded(tmp_path / "a.toml", "text", "scenario") == b"x = 1\n"


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/null"])
def test_a_device_is_refused_before_a_byte_is_read(device, tmp_path):
    if not os.path.exists(device):
        pytest.skip(f"{device} is not on this machine")
    (tmp_path / "link.csv").symlink_to(device)
    for path in (Path(device), tmp_path / "link.csv"):
        with pytest.raises(InputError, match="is not a regular file or a pipe"):
            files.read_bounded(path, "text", "scenario")
        with pytest.raises(InputError, match="is not a regular file or a pipe"):
            files.open_bounded(path, "result", "run")


def test_a_folder_and_a_missing_file_are_named(tmp_path):
    with pytest.raises(InputError, match="is not a regular file or a pipe"):
        files.read_bounded(tmp_path, "text", "scenario")
    with pytest.raises(InputError, match="not found"):
        files.read_bounded(tmp_path / "none.toml", "text", "scenario")


def test_a_file_beyond_the_bound_is_refused_and_the_variable_named(tmp_path, monkeypatch):
    monkeypatch.setenv("COSIM_MAX_TEXT_MIB", str(100 / 2**20))  # 100 bytes
    (tmp_path / "big.toml").write_bytes(b"#" * 101)
    with pytest.raises(InputError, match=r"larger than .* COSIM_MAX_TEXT_MIB"):
        files.read_bounded(tmp_path / "big.toml", "text", "scenario")
    (tmp_path / "big.toml").write_bytes(b"#" * 100)
    assert len(files.read_bounded(tmp_path / "big.toml", "text", "scenario")) == 100


def test_a_pipe_is_read_up_to_the_bound_and_no_further(tmp_path, monkeypatch):
    monkeypatch.setenv("COSIM_MAX_TEXT_MIB", str(1000 / 2**20))
    for size, fits in ((1000, True), (1001, False), (10**7, False)):
        read, write = os.pipe()
        writer = subprocess.Popen(
            [sys.executable, "-c", f"import os; os.write({write}, b'x' * {size})"],
            pass_fds=(write,),
        )
        os.close(write)
        try:
            path = Path(f"/dev/fd/{read}")
            if fits:
                assert files.read_bounded(path, "text", "parameter set") == b"x" * size
            else:
                with pytest.raises(InputError, match="larger than"):
                    files.read_bounded(path, "text", "parameter set")
        finally:
            os.close(read)
            writer.kill()
            writer.wait()


def test_a_streamed_reader_stops_at_the_bound(tmp_path, monkeypatch):
    monkeypatch.setenv("COSIM_MAX_RESULT_MIB", str(64 / 2**20))
    (tmp_path / "r.csv").write_bytes(b"a\n" * 32)
    with files.open_bounded(tmp_path / "r.csv", "result", "run") as handle:
        assert handle.read() == b"a\n" * 32 and files.ends_a_line(handle)
    # a file that grows after its size was checked is still cut at the bound
    (tmp_path / "g.csv").write_bytes(b"a\n" * 32)
    handle = files.open_bounded(tmp_path / "g.csv", "result", "run")
    (tmp_path / "g.csv").write_bytes(b"a\n" * 64)
    with handle, pytest.raises(InputError, match="larger than"):
        handle.read()


@pytest.mark.parametrize("value", ["0", "-1", "abc", "nan", "inf"])
def test_a_bad_override_is_one_line(value, monkeypatch):
    monkeypatch.setenv("COSIM_MAX_TEXT_MIB", value)
    with pytest.raises(InputError, match="COSIM_MAX_TEXT_MIB"):
        files.limit("text")


# --- the commands (under RLIMIT_AS) ---------------------------------------------------------


def test_check_with_a_contract_that_is_a_device(fmu_dir, tmp_path):
    line = one_line_2(
        cosim_limited(
            "check", str(fmu_dir / "AUVPlant.fmu"), "--role", "plant", "--contract", "/dev/zero",
            cwd=tmp_path,
        )
    )  # fmt: skip
    assert "contract file /dev/zero is not a regular file or a pipe" in line


@pytest.mark.parametrize("name", ["/dev/zero", "link.csv"])
def test_animate_of_a_device(name, tmp_path):
    (tmp_path / "link.csv").symlink_to("/dev/zero")
    line = one_line_2(cosim_limited("animate", name, "--out", "a.gif", cwd=tmp_path))
    assert "is not a regular file or a pipe" in line
    assert not (tmp_path / "a.gif").exists()


@pytest.mark.parametrize(
    "args",
    [
        ("run", "sc.toml"),
        ("run", "helix", "--parameters", "p.ssv"),
        ("sweep", "campaign.toml"),
        ("tune", "spec.toml"),
        ("run", "helix", "--input", "plant=in.csv"),
    ],
)
def test_run_sweep_and_tune_of_a_device(args, fmu_dir, tmp_path):
    for name in ("sc.toml", "p.ssv", "campaign.toml", "spec.toml", "in.csv"):
        (tmp_path / name).symlink_to("/dev/zero")
    line = one_line_2(cosim_limited(*args, "--out", "out", cwd=tmp_path))
    assert "is not a regular file or a pipe" in line
    assert not (tmp_path / "out").exists()


def test_a_parameter_set_from_a_pipe_still_works(fmu_dir, tmp_path):
    ssv = (SCENARIOS / "parameters" / "rule-based.ssv").read_text()
    (tmp_path / "p.ssv").write_text(ssv)
    done = subprocess.run(
        [
            "bash", "-c",
            f"{sys.executable} -m cosim run helix --stop 0.05 --quiet --out r.csv "
            "--parameters <(cat p.ssv)",
        ],
        capture_output=True, text=True, cwd=tmp_path, timeout=300,
        env={**os.environ, "TMPDIR": str(tmp_path)},
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "r.csv").is_file()


def test_animate_refuses_a_csv_cut_mid_row_and_a_single_row(tmp_path):
    from auv_study.figures import COLUMNS

    header = ",".join(COLUMNS)
    row = ",".join("0.5" for _ in COLUMNS)
    (tmp_path / "cut.csv").write_text(f"{header}\n{row}\n{row}\n{row[: len(row) // 2]}")
    line = one_line_2(cosim_limited("animate", "cut.csv", "--out", "a.gif", cwd=tmp_path))
    assert "cut.csv is cut mid-row" in line
    (tmp_path / "empty.csv").write_text(f"{header}\n{row}\n{row[: len(row) // 2]}\n")
    line = one_line_2(cosim_limited("animate", "empty.csv", "--out", "a.gif", cwd=tmp_path))
    assert "has empty or non-numeric cells" in line
    (tmp_path / "one.csv").write_text(f"{header}\n{row}\n")
    line = one_line_2(cosim_limited("animate", "one.csv", "--out", "a.gif", cwd=tmp_path))
    assert "one.csv has 1 row: a run has two or more" in line
    assert not (tmp_path / "a.gif").exists()
