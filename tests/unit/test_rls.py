"""Recursive least squares (generic core) and the rls phi estimator on the PINN's residual."""
from __future__ import annotations

import math

import numpy as np
import pytest
from _algo_sim import MiniPlant, excitation

from hrsg_core.signals import STATUS_HOLD, STATUS_INVALID_INPUT, STATUS_OK, StateEstimate
from hrsg_pinn.estimator import load_pinn_config, make_estimator
from hrsg_pinn.estimators import load_peer_config
from hrsg_pinn.residual import MeasuredResidual
from hrsg_pinn.rls import RecursiveLeastSquares, RlsFaultEstimator
from hrsg_plant_sim.model import load_model_config

MC = load_model_config()
CFG = load_pinn_config()
PEERS = load_peer_config()


def est_of(m, truth) -> StateEstimate:
    return StateEstimate(sample_index=m.sample_index, x1_hat_c=m.x1_c, x2_hat_c=truth.x2_c,
                         e1_c=0.0, phi_hat_used=0.0)


def run(estimator, plant: MiniPlant, n: int, u_fn):
    out = []
    for _ in range(n):
        m, truth = plant.measure()
        out.append(estimator.step(m, est_of(m, truth)))
        plant.apply(u_fn(plant.t_s))
    return out


# -- the generic core --------------------------------------------------------------------------
def test_rls_recovers_two_parameters_of_a_linear_model() -> None:
    rng = np.random.default_rng(1)
    truth = np.array([0.3, -1.2])
    rls = RecursiveLeastSquares(2, 0.999, 1e3)
    for _ in range(400):
        h = rng.normal(size=2)
        res = rls.update(h, float(h @ truth) + 0.01 * rng.normal())
    assert res.estimate == pytest.approx(truth, abs=0.01)
    assert np.allclose(res.covariance, res.covariance.T)
    assert np.all(np.linalg.eigvalsh(res.covariance) > 0.0)


def test_rls_forgetting_tracks_a_change_and_no_forgetting_does_not() -> None:
    rng = np.random.default_rng(2)
    fast, slow = RecursiveLeastSquares(1, 0.95, 10.0), RecursiveLeastSquares(1, 1.0, 10.0)
    for k in range(600):
        theta = 0.2 if k < 300 else 0.6
        h = [1.0 + 0.5 * rng.normal()]
        fast.update(h, h[0] * theta)
        slow.update(h, h[0] * theta)
    assert fast.estimate[0] == pytest.approx(0.6, abs=1e-3)
    assert abs(slow.estimate[0] - 0.6) > 0.1


def test_rls_bounds_trace_cap_and_reset() -> None:
    rls = RecursiveLeastSquares(2, 0.5, 1.0, theta0=[0.0, 0.0], p_max=4.0,
                                lower=[0.0, -1.0], upper=[1.0, 1.0])
    for _ in range(50):      # unexcited direction: P would grow by 1/lam each step
        rls.update([1.0, 0.0], 5.0)
    assert rls.estimate[0] == 1.0                       # projected onto the upper bound
    assert np.trace(rls.covariance) <= 2 * 4.0 * (1 + 1e-12)
    rls.reset([0.5, 0.5])
    assert np.array_equal(rls.covariance, np.eye(2))
    assert rls.estimate.tolist() == [0.5, 0.5]


@pytest.mark.parametrize("h, y", [([math.nan, 1.0], 1.0), ([1.0, 1.0], math.inf), ([1.0], 1.0)])
def test_rls_refuses_bad_input_and_keeps_its_state(h, y) -> None:
    rls = RecursiveLeastSquares(2, 0.99, 1.0)
    rls.update([1.0, 2.0], 1.0)
    before = rls.state_dict()
    with pytest.raises(ValueError):
        rls.update(h, y)
    after = rls.state_dict()
    assert np.array_equal(before["theta"], after["theta"])
    assert np.array_equal(before["P"], after["P"])


@pytest.mark.parametrize("kwargs", [dict(n=0), dict(forgetting=0.0), dict(forgetting=1.5),
                                    dict(p0=0.0), dict(p0=-1.0), dict(p_max=0.5)])
def test_rls_refuses_bad_settings(kwargs) -> None:
    args = dict(n=1, forgetting=0.99, p0=1.0) | kwargs
    with pytest.raises(ValueError):
        RecursiveLeastSquares(**args)


# -- the phi estimator -------------------------------------------------------------------------
def test_residual_rows_are_the_pinns_rows() -> None:
    """Same SG window, same evaluation sample, same (a, b) as the default PINN trains on."""
    plant = MiniPlant(phi_fn=lambda t: 0.3, noise_c=0.05, seed=3, u0_kg_s=4.0)
    pinn = make_estimator(MC)
    res = MeasuredResidual(CFG, MC.params, MC)
    rows = []
    for _ in range(120):
        m, truth = plant.measure()
        se = est_of(m, truth)
        pinn.step(m, se)
        r = res.push(m, se)
        if r is not None and r.excited:
            rows.append((r.a, r.b, r.t_s))
        plant.apply(excitation(plant.t_s))
    pre = pinn._pre.view()
    n = len(pre)
    assert n > 20
    assert np.array_equal(np.array(rows[-n:]), pre[:, 3:6])


def test_rls_estimator_converges_to_a_known_phi() -> None:
    plant = MiniPlant(phi_fn=lambda t: 0.0 if t < 200 else 0.45, noise_c=0.1, seed=4,
                      u0_kg_s=4.0)
    out = run(RlsFaultEstimator(CFG, PEERS.rls, MC.params, MC), plant, 700, excitation)
    phi = np.array([f.phi_hat for f in out])
    assert abs(np.mean(phi[150:200]) - 0.0) < 0.04
    assert abs(np.mean(phi[-200:]) - 0.45) < 0.03
    assert out[-1].status == STATUS_OK and out[-1].confidence > 0.9


def test_rls_estimator_holds_while_unexcited_and_confidence_decays() -> None:
    plant = MiniPlant(phi_fn=lambda t: 0.3, noise_c=0.1, seed=5, u0_kg_s=4.0)
    rls = RlsFaultEstimator(CFG, PEERS.rls, MC.params, MC)
    run(rls, plant, 300, excitation)
    out = run(rls, plant, 600, lambda t: 0.0)           # valve closed: phi unobservable
    tail = out[40:]                                     # the SG window has left the spray
    assert all(f.status == STATUS_HOLD and not f.learning_active for f in tail)
    assert all(f.phi_hat == tail[0].phi_hat for f in tail)
    assert abs(tail[0].phi_hat - 0.3) < 0.05
    assert tail[-1].confidence < tail[0].confidence


def test_rls_estimator_rejects_non_finite_input() -> None:
    plant = MiniPlant(phi_fn=lambda t: 0.3, u0_kg_s=4.0)
    rls = RlsFaultEstimator(CFG, PEERS.rls, MC.params, MC)
    run(rls, plant, 60, excitation)
    m, truth = plant.measure()
    f = rls.step(m.__class__(**{**m.__dict__, "x1_c": math.nan}), est_of(m, truth))
    assert f.status == STATUS_INVALID_INPUT and math.isfinite(f.phi_hat)
    assert rls.n_rejected == 1


def test_rls_estimator_state_round_trip_continues_identically() -> None:
    plant = MiniPlant(phi_fn=lambda t: 0.3, noise_c=0.1, seed=6, u0_kg_s=4.0)
    a = RlsFaultEstimator(CFG, PEERS.rls, MC.params, MC)
    run(a, plant, 100, excitation)
    b = RlsFaultEstimator(CFG, PEERS.rls, MC.params, MC)
    b.load_state_dict(a.state_dict())
    for _ in range(50):
        m, truth = plant.measure()
        fa, fb = a.step(m, est_of(m, truth)), b.step(m, est_of(m, truth))
        assert fa == fb or (math.isnan(fa.loss) and math.isnan(fb.loss)
                            and fa.phi_hat == fb.phi_hat)
        plant.apply(excitation(plant.t_s))


# -- change detection on the residual ----------------------------------------------------------
def test_change_detector_quiet_on_noise_fires_on_a_step_and_is_off_at_zero() -> None:
    from hrsg_pinn.residual import ChangeDetector

    rng = np.random.default_rng(7)
    det, off = ChangeDetector(40.0, 1.0, 100.0), ChangeDetector(0.0, 1.0, 100.0)
    assert not any(det.update(float(r), 1.0) for r in rng.normal(size=5000))
    fired = [k for k in range(200) if det.update(3.0 + float(rng.normal()), 1.0)]
    assert fired and fired[0] < 50                  # 2 std per row above the drift
    assert not any(off.update(10.0, 1.0) for _ in range(100)) and off.var is None


def test_change_detector_evidence_accumulates_per_second_at_every_period() -> None:
    from hrsg_pinn.residual import ChangeDetector

    fired_s = {}
    for dt in (0.5, 1.0, 2.0, 5.0, 10.0):
        rng = np.random.default_rng(11)
        det = ChangeDetector(40.0, 1.0, 100.0)
        n_quiet = round(20000 / dt)
        assert not any(det.update(float(r), dt) for r in rng.normal(size=n_quiet)), dt
        hits = [k for k in range(round(200 / dt)) if det.update(6.0 + float(rng.normal()), dt)]
        assert hits, dt
        fired_s[dt] = (hits[0] + 1) * dt
    # the same time to detection at every period up to 2 s (the running variance takes in the
    # step while it accumulates), and within two samples of it at 5 and 10 s (one row every
    # 5-10 s); counted per row, 0.5 s would fire in half the time of 1 s
    fine = [fired_s[dt] for dt in (0.5, 1.0, 2.0)]
    assert max(fine) - min(fine) <= 1.0, fired_s
    assert all(abs(fired_s[dt] - fine[1]) <= 2 * dt for dt in (5.0, 10.0)), fired_s


def _pinn_run(change_threshold: float, phi_fn, n: int, seed: int):
    import dataclasses as dc

    cfg = dc.replace(CFG, default=dc.replace(CFG.default, change_threshold=change_threshold))
    from hrsg_pinn.estimator import PinnFaultEstimator

    est = PinnFaultEstimator(cfg, MC.params, MC.valve.u_max_kg_s, MC)
    plant = MiniPlant(phi_fn=phi_fn, noise_c=0.1, seed=seed, u0_kg_s=4.0)
    out = run(est, plant, n, excitation)
    return np.array([f.phi_hat for f in out]), est


def test_pinn_change_detection_shortens_the_response_to_an_abrupt_fault() -> None:
    phi_fn = lambda t: 0.0 if t < 300 else 0.5  # noqa: E731
    plain, _ = _pinn_run(0.0, phi_fn, 420, 8)
    fast, est = _pinn_run(40.0, phi_fn, 420, 8)
    assert est._change.n_changes >= 1
    err = lambda p: float(np.abs(p[300:360] - 0.5).sum())  # noqa: E731
    assert err(fast) < 0.9 * err(plain)


def test_pinn_change_detection_changes_nothing_on_a_healthy_run() -> None:
    plain, _ = _pinn_run(0.0, lambda t: 0.0, 1500, 9)
    watched, est = _pinn_run(40.0, lambda t: 0.0, 1500, 9)
    assert est._change.n_changes == 0
    assert np.array_equal(plain, watched)
