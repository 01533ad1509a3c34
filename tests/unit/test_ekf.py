"""Augmented-state EKF [x1, x2, phi]: convergence, HOLD when unexcited, covariance, guards."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from _algo_sim import MiniPlant, excitation

from hrsg_core.signals import STATUS_HOLD, STATUS_INVALID_INPUT, STATUS_OK, StateEstimate
from hrsg_pinn.ekf import EkfFaultEstimator
from hrsg_pinn.estimator import load_pinn_config
from hrsg_pinn.estimators import load_peer_config
from hrsg_plant_sim.model import load_model_config

MC = load_model_config()
CFG = load_pinn_config()
PEERS = load_peer_config()
NO_EST = StateEstimate(sample_index=0, x1_hat_c=math.nan, x2_hat_c=math.nan, e1_c=0.0,
                       phi_hat_used=0.0)


def run(ekf: EkfFaultEstimator, plant: MiniPlant, n: int, u_fn):
    out, x2 = [], []
    for _ in range(n):
        m, truth = plant.measure()
        out.append(ekf.step(m, NO_EST))         # the EKF estimates x2 itself
        x2.append((float(ekf.x[1]), truth.x2_c))
        plant.apply(u_fn(plant.t_s))
    return out, np.array(x2)


def test_ekf_converges_to_a_known_phi_and_tracks_x2() -> None:
    plant = MiniPlant(phi_fn=lambda t: 0.0 if t < 200 else 0.5, noise_c=0.1, seed=7,
                      u0_kg_s=4.0)
    ekf = EkfFaultEstimator(CFG, PEERS.ekf, MC.params)
    out, x2 = run(ekf, plant, 800, excitation)
    phi = np.array([f.phi_hat for f in out])
    assert abs(np.mean(phi[100:200])) < 0.03
    assert abs(np.mean(phi[-200:]) - 0.5) < 0.03
    assert np.sqrt(np.mean((x2[-200:, 0] - x2[-200:, 1]) ** 2)) < 0.5
    assert out[-1].status == STATUS_OK and out[-1].confidence > 0.8


def test_ekf_holds_phi_when_unexcited_and_confidence_falls() -> None:
    plant = MiniPlant(phi_fn=lambda t: 0.3, noise_c=0.1, seed=8, u0_kg_s=4.0)
    ekf = EkfFaultEstimator(CFG, PEERS.ekf, MC.params)
    run(ekf, plant, 400, excitation)
    out, _ = run(ekf, plant, 600, lambda t: 0.0)
    out = out[1:]                  # the first sample still carries the last spray command
    held = out[0].phi_hat
    assert abs(held - 0.3) < 0.05
    assert all(f.status == STATUS_HOLD and not f.learning_active for f in out)
    assert all(f.phi_hat == held for f in out)
    assert out[-1].confidence < out[0].confidence
    assert ekf.P[2, 2] <= PEERS.ekf.p0_phi * (1 + 1e-12)


def test_ekf_covariance_stays_symmetric_positive_definite() -> None:
    plant = MiniPlant(phi_fn=lambda t: 0.2, noise_c=0.1, seed=9, u0_kg_s=4.0)
    ekf = EkfFaultEstimator(CFG, PEERS.ekf, MC.params)
    run(ekf, plant, 300, excitation)
    assert np.allclose(ekf.P, ekf.P.T)
    assert np.all(np.linalg.eigvalsh(ekf.P) > 0.0)


def test_ekf_rejects_non_finite_input_without_touching_its_state() -> None:
    plant = MiniPlant(phi_fn=lambda t: 0.2, u0_kg_s=4.0)
    ekf = EkfFaultEstimator(CFG, PEERS.ekf, MC.params)
    run(ekf, plant, 50, excitation)
    before = ekf.state_dict()
    m, _ = plant.measure()
    f = ekf.step(dataclasses.replace(m, u_cmd_kg_s=math.inf), NO_EST)
    assert f.status == STATUS_INVALID_INPUT and f.phi_hat == before["phi_hat"]
    assert ekf.state_dict()["x"] == before["x"] and ekf.state_dict()["P"] == before["P"]


def test_ekf_state_round_trip_continues_identically() -> None:
    plant = MiniPlant(phi_fn=lambda t: 0.3, noise_c=0.1, seed=10, u0_kg_s=4.0)
    a = EkfFaultEstimator(CFG, PEERS.ekf, MC.params)
    run(a, plant, 100, excitation)
    b = EkfFaultEstimator(CFG, PEERS.ekf, MC.params)
    b.load_state_dict(a.state_dict())
    for _ in range(30):
        m, _ = plant.measure()
        fa, fb = a.step(m, NO_EST), b.step(m, NO_EST)
        assert fa.phi_hat == fb.phi_hat and fa.confidence == fb.confidence
        plant.apply(excitation(plant.t_s))


@pytest.mark.parametrize("bad", [dict(x=[1.0, 2.0]), dict(P=[[1.0]])])
def test_ekf_refuses_a_state_of_the_wrong_shape(bad) -> None:
    ekf = EkfFaultEstimator(CFG, PEERS.ekf, MC.params)
    with pytest.raises(ValueError):
        ekf.load_state_dict(ekf.state_dict() | bad)
