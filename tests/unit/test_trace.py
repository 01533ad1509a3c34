"""TraceBuilder row semantics and trace.csv round trip (hrsg_core.trace)."""
from __future__ import annotations

import csv

import numpy as np
import pytest

from hrsg_core.signals import (
    Disturbances,
    FaultEstimate,
    Measurement,
    StateEstimate,
    Truth,
    ValveCommand,
)
from hrsg_core.trace import (
    COLUMNS,
    CORE_COLUMNS,
    TraceBuilder,
    read_trace_csv,
    write_trace_csv,
)

EXPECTED_CORE = ["t_s", "x1_c", "x1_meas_c", "x1_ref_c", "x2_c", "x1_hat_c", "x2_hat_c", "phi",
                 "phi_hat", "phi_confidence", "leak", "u_cmd_kg_s", "u_eff_kg_s",
                 "d1", "d2", "d3", "d4", "d5", "d6", "d7"]


def _signals(k: int, dt: float = 1.0):
    d = Disturbances(10.0 + k, 60.0, 0.0, 505.0, 170.0, 0.001 * k, 62.0)
    meas = Measurement(k, k * dt, dt, 540.0 + 0.1 * k, d, u_cmd_kg_s=0.5 * (k - 1) if k else 0.0,
                       valve_pos_kg_s=0.25 * k, valve_pos_valid=True)
    truth = Truth(k, k * dt, 540.0 + 0.01 * k, 494.0, 0.1 * k, 0.0, u_eff_kg_s=10.0 + k,
                  x1_ref_c=540.0)
    est = StateEstimate(k, 539.0 + k, 493.0 + k / 3.0, e1_c=0.2, phi_hat_used=0.0)
    fault = FaultEstimate(k, phi_hat=1.0 / (k + 3), confidence=0.5, learning_active=k % 2 == 0,
                          loss=float("nan") if k == 0 else 1e-3 * k, excitation_kg_s=0.5 * k)
    cmd = ValveCommand(k, u_kg_s=0.5 * k, v_unclamped_kg_s=0.6 * k, phi_hat_used=0.1,
                       mode="smc" if k % 2 else "hold", saturated=k == 2)
    return meas, truth, est, fault, cmd


def test_column_order() -> None:
    assert list(CORE_COLUMNS) == EXPECTED_CORE
    assert list(COLUMNS[:20]) == EXPECTED_CORE
    assert len(set(COLUMNS)) == len(COLUMNS)


def test_row_semantics_u_eff_pairs_with_next_truth() -> None:
    b = TraceBuilder(4)
    for k in range(4):
        b.add(*_signals(k))
    tr = b.build()
    # row k's command and u_eff cover the same interval: u_eff from truth_{k+1}
    np.testing.assert_array_equal(tr["u_cmd_kg_s"], [0.0, 0.5, 1.0, 1.5])
    np.testing.assert_array_equal(tr["u_eff_kg_s"][:3], [11.0, 12.0, 13.0])
    assert np.isnan(tr["u_eff_kg_s"][3])       # no closing truth recorded
    b.record_truth(_signals(4)[1])             # closing truth (index n)
    assert b.build()["u_eff_kg_s"][3] == 14.0
    assert tr["x1_meas_c"][2] == pytest.approx(540.2) and tr["x1_c"][2] == pytest.approx(540.02)
    assert list(tr["mode"]) == ["hold", "smc", "hold", "smc"]
    with pytest.raises(IndexError):
        b.record_command(_signals(4)[4])       # commands only for 0..n-1


def test_out_of_order_recording_and_missing_values() -> None:
    b = TraceBuilder(3)
    sig = [_signals(k) for k in range(3)]
    for k in (2, 0, 1):
        b.record_command(sig[k][4])
        b.record_measurement(sig[k][0])
    for k in (1, 0):
        b.record_truth(sig[k][1])
    tr = b.build()
    np.testing.assert_array_equal(tr["t_s"], [0.0, 1.0, 2.0])
    assert np.isnan(tr["x1_c"][2])
    assert np.isnan(tr["phi_hat"]).all()


def test_csv_round_trip_exact(tmp_path) -> None:
    b = TraceBuilder(5)
    for k in range(5):
        b.add(*_signals(k, dt=0.5))
    tr = b.build()
    path = write_trace_csv(tr, tmp_path / "trace.csv")
    with path.open() as fh:
        header = next(csv.reader(fh))
    assert header == list(COLUMNS)
    back = read_trace_csv(path)
    assert back.columns == tr.columns
    for c in tr.columns:
        a, r = tr[c], back[c]
        assert a.dtype == r.dtype, c
        if a.dtype.kind == "f":
            np.testing.assert_array_equal(a, r)   # exact, NaN == NaN
        else:
            assert list(a) == list(r), c
    assert back.dt_s == 0.5


def test_read_rejects_wrong_header(tmp_path) -> None:
    p = tmp_path / "bad.csv"
    p.write_text("x1_c,t_s\n1,2\n")
    with pytest.raises(ValueError, match="bad.csv"):
        read_trace_csv(p)
