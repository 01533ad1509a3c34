"""hrsg_diagnosis where the plant measures x2 (attemperator outlet): the x2 spray inversion and
the x1-against-x2 check on open-loop model data, and the verdicts in short closed-loop runs
with and without the x2 transmitter (synthetic, seeded)."""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from test_diagnosis_checkpoint import _same

from hrsg_core.config import ConfigError
from hrsg_core.signals import Measurement
from hrsg_dev.diagnosis_study import CASES, Case, run_case
from hrsg_diagnosis import checkpoint
from hrsg_diagnosis.config import DiagnosisConfig, load_diagnosis_config
from hrsg_diagnosis.diagnoser import make_diagnoser
from hrsg_diagnosis.isolation import (
    HEALTHY,
    MODEL_MISMATCH,
    PASSING_VALVE,
    SENSOR_FAULT_X1,
)
from hrsg_diagnosis.residual import X1FromX2, X2SprayInversion
from hrsg_plant_sim.model import load_model_config, steady_x1_c, steady_x2_c
from hrsg_plant_sim.plant import integrate_interval

X2_ON = "sensor.x2_measured=true"


def open_loop_x2(u_of_t, leak_kg_s: float, n: int, noise_c: float = 0.05, seed: int = 0,
                 x1_drift_c_s: float = 0.0, drift_from_s: float = math.inf
                 ) -> list[Measurement]:
    """Measured x1 and x2 of the model integrated with a given command (x1 drifting from
    ``drift_from_s`` on at ``x1_drift_c_s``)."""
    mc = load_model_config()
    p, d = mc.params, mc.nominal
    x2 = steady_x2_c(p, u_of_t(0.0) + leak_kg_s, d)
    x1 = steady_x1_c(p, x2, d)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        t = float(k)
        u = u_of_t(t)
        drift = x1_drift_c_s * max(0.0, t - drift_from_s)
        out.append(Measurement(k, t, 1.0, x1 + drift + noise_c * float(rng.standard_normal()),
                               d, u, x2_c=x2 + noise_c * float(rng.standard_normal())))
        x1, x2 = integrate_interval(p, x1, x2, u + leak_kg_s, d, d, 1.0, 20)
    return out


def _x1_check() -> X1FromX2:
    cfg = load_diagnosis_config()
    return X1FromX2(load_model_config().params, cfg.x2.x1_window_s, cfg.x2.bias_tau_s,
                    cfg.x2.x1_tol_c, cfg.isolation.clear_fraction)


def test_x2_inversion_recovers_the_effective_spray_and_needs_x2():
    inv = X2SprayInversion(load_model_config().params, 30.0, 3)
    ms = open_loop_x2(lambda t: 2.0 + 0.5 * math.sin(t / 100), 0.4, 400, noise_c=0.0)
    pts = [p for p in (inv.push(m) for m in ms) if p is not None]
    assert len(pts) == 400 - 30
    assert max(abs(p.u_eff_kg_s - (p.u_kg_s + 0.4)) for p in pts) < 0.02
    assert inv.push(replace(ms[0], t_s=400.0, sample_index=400, x2_c=math.nan)) is None


def test_x1_check_agrees_on_a_healthy_transmitter_and_sees_a_drift():
    u = lambda t: 2.0 + 0.5 * math.sin(t / 150)   # noqa: E731
    chk = _x1_check()
    ok = [chk.push(m) for m in open_loop_x2(u, 0.0, 1500, seed=1)]
    assert all(c is None or not c.disagrees for c in ok)
    assert max(abs(c.deviation_c) for c in ok if c is not None) < 0.1   # noise 0.05 degC
    chk = _x1_check()
    drift = [chk.push(m) for m in open_loop_x2(u, 0.0, 1500, seed=1, x1_drift_c_s=-1 / 600,
                                               drift_from_s=600.0)]
    first = next(k for k, c in enumerate(drift) if c is not None and c.disagrees)
    # 0.5 degC at 1/600 degC/s is 300 s; the window mean lags by half its 30 s
    assert 600 + 300 <= first <= 600 + 345
    assert all(c is not None and c.disagrees for c in drift[first:])


def test_x1_check_learns_a_steady_model_bias_and_has_no_state_without_x2():
    # an x1 reading 0.9 degC high from the start (a 2 % K1 error at nominal) is learned as bias
    chk = _x1_check()
    ms = [replace(m, x1_c=m.x1_c + 0.9) for m in open_loop_x2(lambda t: 2.0, 0.0, 900)]
    out = [chk.push(m) for m in ms]
    assert not any(c is not None and c.disagrees for c in out)
    assert chk.bias_c == pytest.approx(0.9, abs=0.05)
    none = _x1_check()
    assert all(none.push(replace(m, x2_c=math.nan)) is None for m in ms)
    assert none.bias_c is None and none._pred is None


def test_resumed_diagnoser_with_x2_goes_on_bit_for_bit(tmp_path: Path) -> None:
    ms = open_loop_x2(lambda t: 2.0 + 0.5 * math.sin(t / 150), 0.0, 1200, seed=3,
                      x1_drift_c_s=-1 / 300, drift_from_s=500.0)
    ref = make_diagnoser()
    first = [ref.step(m) for m in ms]
    run = make_diagnoser()
    for m in ms[:700]:
        run.step(m)
    path = tmp_path / "d.ckpt"
    checkpoint.save(path, run, 699)
    resumed, _ = checkpoint.load(path, make_diagnoser())
    rest = [resumed.step(m) for m in ms[700:]]
    assert all(_same(a, b) for a, b in zip(first[700:], rest, strict=True))
    assert rest[-1].fault_class == SENSOR_FAULT_X1


def test_x2_parameters_are_checked():
    from test_diagnosis_core import _flat

    with pytest.raises(ConfigError, match="x2.x1_tol_c"):
        DiagnosisConfig.from_params({**_flat(), "x2.x1_tol_c": 0.0}, "x.yaml")
    with pytest.raises(ConfigError, match="x2.bias_tau_s"):
        DiagnosisConfig.from_params({**_flat(), "x2.bias_tau_s": -1.0}, "x.yaml")


def _case(name: str) -> Case:
    return next(c for c in CASES if c.name == name)


def _with_x2(case: Case) -> Case:
    return replace(case, overrides=(*case.overrides, X2_ON))


def _published_after(r, t0_s: float) -> set[str]:
    return {h.fault_class for h in r.timeline.records if h.judged and h.t_s >= t0_s}


@pytest.mark.slow
def test_drifting_x1_with_x2_is_the_transmitter_without_x2_as_before():
    case = _case("drifting x1 (-1 degC / 10 min)")
    r = run_case(_with_x2(case))
    last = r.timeline.records[-1]
    assert last.fault_class == SENSOR_FAULT_X1 and last.level == 2
    assert "attemperator-outlet transmitter (x2)" in last.message
    assert r.predicted() == SENSOR_FAULT_X1
    assert _published_after(r, 0.0) == {HEALTHY, SENSOR_FAULT_X1}   # never a valve class
    assert 300.0 <= r.detection_s <= 420.0                           # 0.5 degC at 1 degC/10 min
    plain = run_case(case)                                          # no x2: the valve is blamed
    assert plain.predicted() == MODEL_MISMATCH
    assert SENSOR_FAULT_X1 not in _published_after(plain, 0.0)


@pytest.mark.slow
def test_passing_valve_with_x2_is_the_valve_and_healthy_stays_healthy():
    pv = run_case(_with_x2(_case("passing valve 10 %, low load")))
    assert pv.timeline.records[-1].fault_class == PASSING_VALVE
    assert pv.predicted() == PASSING_VALVE and pv.detection_s < 60.0
    assert SENSOR_FAULT_X1 not in _published_after(pv, 0.0)
    ok = run_case(_with_x2(_case("healthy")))
    assert _published_after(ok, 0.0) == {HEALTHY}
    # a 2 % heat-input model error with x2 measured: learned as bias, no transmitter verdict
    mis = run_case(_with_x2(replace(_case("healthy"), overrides=("plant_mismatch.K1=1.02",))))
    assert SENSOR_FAULT_X1 not in _published_after(mis, 0.0)
