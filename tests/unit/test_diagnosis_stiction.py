"""Valve stiction in the diagnosis: the S/J fit on synthetic valve records, no verdict on a
healthy, noisy, slowly degrading or stuck valve, the class in the closed loop (SYNTHETIC)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hrsg_core.signals import ValveHealth
from hrsg_dcs_gateway.advisory import valve_class_code
from hrsg_diagnosis.config import load_diagnosis_config
from hrsg_diagnosis.isolation import STICTION
from hrsg_diagnosis.stiction import StictionEstimator, StictionFinding
from hrsg_plant_sim.instruments import PositionerLag, StictionSJ, StictionSJBatch

U_MAX = 8.0
DT = 1.0


def _estimator() -> StictionEstimator:
    st = load_diagnosis_config().stiction
    return StictionEstimator(U_MAX, st.window_s, st.period_s, st.s_max_pct, st.step_pct,
                             st.s_min_pct, st.min_gain, st.min_slips, st.min_fraction)


def _command(n: int, seed: int) -> np.ndarray:
    """A closed-loop-like command, % of range: slow cycle plus controller jitter."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    return np.clip(45.0 + 6.0 * np.sin(2 * np.pi * t / 150.0) + 3.0 * np.sin(2 * np.pi * t / 47.0)
                   + 0.2 * rng.standard_normal(n), 0.0, 100.0)


def _run(op_pct: np.ndarray, pos_pct: np.ndarray) -> StictionFinding:
    est = _estimator()
    f = StictionFinding.none()
    for k in range(op_pct.size):
        f = est.push(k * DT, DT, op_pct[k] * U_MAX / 100.0, pos_pct[k] * U_MAX / 100.0)
    return f


def _sticky(op: np.ndarray, s: float, j: float, lag_s: float, noise: float,
            seed: int) -> np.ndarray:
    lag = PositionerLag(lag_s, DT, float(op[0]))
    valve = StictionSJ(s, j, float(op[0]))
    x = np.array([valve.step(lag.step(float(v))) for v in op])
    return x + noise * np.random.default_rng(seed + 1).standard_normal(op.size)


def test_the_sj_model_sticks_until_the_input_moves_past_s_after_a_reversal() -> None:
    v = StictionSJ(2.0, 1.0, 50.0)
    assert v.step(51.5) == pytest.approx(51.5 - 0.5)        # up beyond J: slips, offset (S-J)/2
    assert v.step(51.0) == pytest.approx(51.0)              # reversal: stuck at the last position
    assert v.step(49.6) == pytest.approx(51.0)              # 1.4 < S back: still stuck
    assert v.step(49.4) == pytest.approx(49.4 + 0.5)        # 1.6 ... 2.1 > S: slips down
    batch = StictionSJBatch(np.array([0.0, 2.0]), np.array([0.0, 1.0]), 50.0)
    out = [batch.step(u).copy() for u in (51.5, 51.0, 49.6, 49.4)]
    assert [o[0] for o in out] == pytest.approx([51.5, 51.0, 49.6, 49.4])   # S = 0: follows
    assert [o[1] for o in out] == pytest.approx([51.0, 51.0, 51.0, 49.9])


@pytest.mark.parametrize(("s", "j", "lag_s"), [(1.0, 0.5, 2.0), (2.0, 1.0, 2.0), (4.0, 2.0, 3.0),
                                               (3.0, 0.0, 0.0)])
def test_s_and_j_are_recovered_within_30_percent(s: float, j: float, lag_s: float) -> None:
    op = _command(1500, seed=int(10 * s))
    f = _run(op, _sticky(op, s, j, lag_s, noise=0.5, seed=int(10 * s)))
    assert f.seen and f.source == "position"
    assert f.s_pct == pytest.approx(s, rel=0.3)
    assert f.j_pct == pytest.approx(j, abs=0.3 * s)
    assert 0.5 <= f.confidence <= 1.0 and f.s_std_pct > 0.0


@pytest.mark.parametrize("case", ["healthy", "noisy", "slowly degrading", "stuck"])
def test_no_stiction_verdict_without_stick_slip(case: str) -> None:
    n = 3600
    op = _command(n, seed=3)
    rng = np.random.default_rng(4)
    if case == "healthy":
        pos = op + 0.5 * rng.standard_normal(n)
    elif case == "noisy":
        pos = op + 3.0 * rng.standard_normal(n)
    elif case == "slowly degrading":                         # phi 0 -> 0.5 over the record
        pos = (1.0 - 0.5 * np.arange(n) / n) * op + 0.5 * rng.standard_normal(n)
    else:
        pos = np.full(n, 30.0) + 0.5 * rng.standard_normal(n)
    est = _estimator()
    seen = 0
    for k in range(n):
        seen += est.push(k * DT, DT, op[k] * U_MAX / 100.0, pos[k] * U_MAX / 100.0).seen
    assert seen == 0


def test_old_recordings_read_with_no_stiction_and_the_advisory_has_a_code() -> None:
    from hrsg_ros import convert

    h = ValveHealth(sample_index=3, t_s=3.0, fault_class=STICTION, class_confidence=0.8,
                    level=1, judged=True, phi_hat=0.0, phi_std=0.1, phi_confidence=0.9,
                    leak_hat_kg_s=0.0, leak_std_kg_s=0.1, leak_confidence=0.0,
                    observer_leak_kg_s=0.0, x1_residual_c=0.0, degradation_rate_per_h=math.nan,
                    degradation_rate_std_per_h=math.nan, time_to_threshold_h=math.nan,
                    time_to_threshold_low_h=math.nan, time_to_threshold_high_h=math.nan,
                    message="m", stiction_s_pct=2.0, stiction_s_std_pct=0.1,
                    stiction_j_pct=1.0, stiction_confidence=0.8)
    back = convert.valve_health_from_msg(convert.valve_health_to_msg(h))
    assert back.stiction_s_pct == 2.0 and back.stiction_confidence == 0.8
    msg = convert.valve_health_to_msg(h)
    old_fields = {k: getattr(msg, k) for k in msg.get_fields_and_field_types()
                  if not k.startswith("stiction") and k != "header"}
    old_fields["header"] = {"stamp": {"sec": 3, "nanosec": 0}}
    old = convert.valve_health_from_msg(convert.message_view(old_fields))
    assert math.isnan(old.stiction_s_pct) and old.stiction_confidence == 0.0
    assert old.fault_class == STICTION
    assert valve_class_code(h) == 7


@pytest.mark.slow
def test_closed_loop_names_stiction_with_s_within_30_percent_and_not_on_healthy() -> None:
    from hrsg_dev.diagnosis_study import CASES, run_case

    by_name = {c.scenario: c for c in CASES if not c.no_position}
    r = run_case(by_name["realistic_healthy_s4_tw30_n8"])
    st = r.timeline.stiction_summary()
    assert r.predicted() == STICTION
    assert st["s_pct"] == pytest.approx(4.0, rel=0.3)
    assert any("stiction S =" in h.message for h in r.timeline.records)
    healthy = run_case(by_name["healthy"])
    assert healthy.timeline.stiction_summary()["samples_seen"] == 0
    assert all(h.fault_class != STICTION for h in healthy.timeline.records)
