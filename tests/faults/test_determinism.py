"""Determinism: the same scenario gives byte-identical CSV, in one process or in two."""

from __future__ import annotations

from cosim.api import run_to_csv
from faults.helpers import cosim


def test_the_same_run_twice_gives_identical_bytes(fmu_dir, tmp_path):
    for name in ("a.csv", "b.csv"):
        proc = cosim("run", "broken-line", "--stop", "10", "--out", str(tmp_path / name), "--quiet")
        assert proc.returncode == 0, proc.stderr
    for name in ("c.csv", "d.csv"):  # in this process, one after the other
        run_to_csv("broken-line", tmp_path / name, stop=10.0)
    texts = {name: (tmp_path / name).read_bytes() for name in ("a.csv", "b.csv", "c.csv", "d.csv")}
    assert len(set(texts.values())) == 1
    assert texts["a.csv"].count(b"\n") == 1001 + 1
