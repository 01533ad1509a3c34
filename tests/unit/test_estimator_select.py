"""Fault estimators by name: selection, bad options refused with one line, the peers' guard,
and the harness running each one."""
from __future__ import annotations

import math

import numpy as np
import pytest
from _algo_sim import MiniPlant, excitation

from hrsg_core.config import ConfigError
from hrsg_core.names import ESTIMATORS
from hrsg_core.params import load_ros_parameters
from hrsg_core.paths import config_path
from hrsg_core.signals import STATUS_RESTORED, StateEstimate
from hrsg_pinn.ekf import EkfFaultEstimator
from hrsg_pinn.estimator import PinnFaultEstimator, make_estimator
from hrsg_pinn.estimators import (
    PEER_FILE,
    check_estimator,
    guarded,
    make_fault_estimator,
    peer_config_from_params,
)
from hrsg_pinn.guard import GuardedEstimator, load_guard_config
from hrsg_pinn.peer_guard import PeerGuardedEstimator
from hrsg_pinn.rls import RlsFaultEstimator
from hrsg_plant_sim.model import load_model_config

MC = load_model_config()
RAW = load_ros_parameters("hrsg_pinn", config_path(PEER_FILE))


def est_of(m, truth) -> StateEstimate:
    return StateEstimate(sample_index=m.sample_index, x1_hat_c=m.x1_c, x2_hat_c=truth.x2_c,
                         e1_c=0.0, phi_hat_used=0.0)


@pytest.mark.parametrize("name, cls", [("pinn", PinnFaultEstimator), ("rls", RlsFaultEstimator),
                                       ("ekf", EkfFaultEstimator)])
def test_selection_by_name(name, cls) -> None:
    assert name in ESTIMATORS
    est = make_fault_estimator(name, MC)
    assert isinstance(est, cls)
    g = guarded(est, load_guard_config())
    assert isinstance(g, PeerGuardedEstimator) == (name != "pinn")
    assert isinstance(g, GuardedEstimator)


def test_pinn_by_name_is_the_pinn_bit_for_bit() -> None:
    a, b = make_fault_estimator("pinn", MC), make_estimator(MC)
    plant = MiniPlant(phi_fn=lambda t: 0.3, noise_c=0.1, seed=1, u0_kg_s=4.0)
    for _ in range(80):
        m, truth = plant.measure()
        fa, fb = a.step(m, est_of(m, truth)), b.step(m, est_of(m, truth))
        assert fa.phi_hat == fb.phi_hat
        plant.apply(excitation(plant.t_s))


def test_unknown_estimator_is_refused_with_the_option_and_the_allowed_values() -> None:
    with pytest.raises(ConfigError) as ei:
        check_estimator("ukf")
    msg = str(ei.value)
    assert "--estimator" in msg and "'ukf'" in msg and str(list(ESTIMATORS)) in msg
    assert "\n" not in msg


@pytest.mark.parametrize("key", ["ekf.q_phi_1_s", "ekf.r_x1_c2", "ekf.p0_phi", "rls.p0"])
@pytest.mark.parametrize("value", [0.0, -1.0e-3])
def test_covariances_that_are_not_positive_are_refused(key, value) -> None:
    section, name = key.split(".")
    params = {**RAW, section: {**RAW[section], name: value}}
    with pytest.raises(ConfigError) as ei:
        peer_config_from_params(params, "x.yaml")
    assert f"hrsg_pinn.{key}" in str(ei.value) and "x.yaml" in str(ei.value)


def test_rls_cap_below_its_initial_variance_is_refused() -> None:
    params = {**RAW, "rls": {**RAW["rls"], "p0": 10.0, "p_max": 1.0}}
    with pytest.raises(ConfigError, match=r"hrsg_pinn\.rls\.p_max"):
        peer_config_from_params(params, "x.yaml")


def test_unknown_peer_key_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"hrsg_pinn\.ekf\.q_typo"):
        peer_config_from_params({**RAW, "ekf": {**RAW["ekf"], "q_typo": 1.0}}, "x.yaml")


@pytest.mark.parametrize("name", ["rls", "ekf"])
def test_peer_guard_restores_on_a_non_finite_covariance(name, monkeypatch) -> None:
    est = make_fault_estimator(name, MC)
    g = guarded(est, load_guard_config())
    plant = MiniPlant(phi_fn=lambda t: 0.3, noise_c=0.1, seed=2, u0_kg_s=4.0)
    for _ in range(100):
        m, truth = plant.measure()
        good = g.step(m, est_of(m, truth))
        plant.apply(excitation(plant.t_s))
    inner = est.step

    def poisoned(meas, se):
        fe = inner(meas, se)
        est.covariance()[0, 0] = math.nan        # the covariance array itself, in place
        return fe
    monkeypatch.setattr(est, "step", poisoned)
    m, truth = plant.measure()
    bad = g.step(m, est_of(m, truth))
    assert bad.status == STATUS_RESTORED and bad.phi_hat == good.phi_hat
    assert g.counters["covariance-non-finite"] == 1
    assert np.all(np.isfinite(est.covariance()))


@pytest.mark.parametrize("name", ["rls", "ekf"])
def test_peer_guard_restores_on_a_diverged_covariance(name, monkeypatch) -> None:
    est = make_fault_estimator(name, MC)
    g = guarded(est, load_guard_config())
    plant = MiniPlant(phi_fn=lambda t: 0.3, seed=3, u0_kg_s=4.0)
    for _ in range(60):
        m, truth = plant.measure()
        g.step(m, est_of(m, truth))
        plant.apply(excitation(plant.t_s))
    monkeypatch.setattr(est, "covariance_bound", lambda: -1.0)
    m, truth = plant.measure()
    assert g.step(m, est_of(m, truth)).status == STATUS_RESTORED
    assert g.counters["covariance-diverged"] == 1


def test_harness_runs_each_estimator_and_refuses_an_unknown_one() -> None:
    from hrsg_harness.closed_loop import ClosedLoop
    from hrsg_plant_sim.scenario import load_scenario, resolve_scenario

    sc = load_scenario(resolve_scenario("short_test"))
    with pytest.raises(ConfigError, match="--estimator"):
        ClosedLoop(sc, "smc", estimator="ukf")
    for name in ("rls", "ekf"):
        r = ClosedLoop(sc, "smc", estimator=name).run()
        assert r.metrics["phi_converge_status"] == "converged", name
        assert r.metrics["phi_rmse"] < 0.05, name


@pytest.mark.parametrize("argv", [
    ["sim", "--scenario", "short_test", "--controller", "smc", "--estimator", "ukf"],
    ["run", "--scenario", "short_test", "--estimator", "ukf"],
    ["replay", "bags/abrupt_571", "--in-process", "--estimator", "ukf"],
    ["replay", "bags/abrupt_571", "--in-process", "--estimator", "ekf", "--nodes",
     "observer,controller"],
])
def test_commands_refuse_a_bad_estimator_option_in_one_line(argv, tmp_path, capsys) -> None:
    from hrsg_bringup.cli import main

    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--estimator" in err
    assert "pinn" in err
    assert not (tmp_path / "out").exists()
