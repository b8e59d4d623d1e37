"""Metrics on synthetic result tables whose values are known by hand."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from auv_study.metrics import KEYS, metrics, settling_time, tracking_summary


def table(n: int = 2001, h: float = 0.01) -> pd.DataFrame:
    t = np.arange(n) * h
    zero = np.zeros(n)
    df = pd.DataFrame({"time": t})
    for c in (
        "x",
        "y",
        "z",
        "psi",
        "x_d",
        "y_d",
        "z_d",
        "psi_d",
        "u_c",
        "w_c",
        "r_c",
        "T1",
        "T2",
        "T3",
        "T4",
    ):
        df[c] = zero
    return df


def test_position_error_settling_and_rms():
    df = table()
    df["x"] = np.where(df.time < 5.0, 1.0, 0.05)  # 1 m, then 5 cm from t = 5 s
    df["z"] = 0.0
    m = metrics(df, after=10.0)
    assert m["settling_time"] == pytest.approx(5.0)
    assert m["rms_position_error_after"] == pytest.approx(0.05)
    assert m["max_position_error_after"] == pytest.approx(0.05)
    assert m["final_position_error"] == pytest.approx(0.05)
    assert tracking_summary(df)["final_position_error"] == pytest.approx(0.05)


def test_settling_time_never_and_always():
    t = np.arange(5.0)
    assert math.isnan(settling_time(t, np.array([0, 0, 0, 0, 1.0])))
    assert settling_time(t, np.zeros(5)) == 0.0


def test_heading_error_is_wrapped():
    df = table()
    df["psi"] = 4 * math.pi + 0.1
    assert metrics(df)["final_heading_error"] == pytest.approx(0.1)


def test_command_and_thrust_peaks_with_their_times_and_windows():
    df = table()
    df.loc[df.time.between(0.495, 0.505), "u_c"] = -5.0  # t = 0.5 s
    df.loc[df.time.between(10.195, 10.205), "T1"] = 12.0  # t = 10.2 s
    df.loc[df.time.between(15.995, 16.005), "T3"] = -3.0  # t = 16 s
    m = metrics(df)
    assert m["peak_u_c"] == 5.0 and m["t_peak_u_c"] == pytest.approx(0.5)
    assert m["peak_u_c_start"] == 5.0
    assert m["peak_T1_window"] == 12.0 and m["peak_T1_start"] == 0.0
    assert m["peak_T3"] == 3.0 and m["peak_T3_window"] == 0.0
    assert m["fraction_over_limit"] == pytest.approx(2 / 2001)


def test_chattering_index_and_effort():
    df = table()
    sign = np.where(np.arange(len(df)) % 2 == 0, 0.5, -0.5)  # bang-bang on T2
    df["T2"] = sign
    m = metrics(df)
    # 2000 jumps of 1 over 20 s
    assert m["chattering_index"] == pytest.approx(100.0)
    assert m["control_effort"] == pytest.approx(0.5 * 20.0)


def test_keys_name_every_metric_in_order():
    assert list(metrics(table())) == list(KEYS)
