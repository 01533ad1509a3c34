"""In-process closed loop (hrsg_harness.closed_loop) on config/scenarios/short_test.yaml."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hrsg_core.trace import COLUMNS
from hrsg_harness.closed_loop import run_closed_loop
from hrsg_plant_sim.model import load_model_config, valve_spray_kg_s
from hrsg_plant_sim.scenario import load_scenario


@pytest.fixture(scope="module")
def short():
    return load_scenario("short_test")


@pytest.fixture(scope="module")
def smc_default(short):
    return run_closed_loop(short, "smc", "default")


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    if a.dtype.kind == "f":
        return bool(np.array_equal(a, b, equal_nan=True))
    return list(a) == list(b)


def test_seeded_runs_are_reproducible(short, smc_default) -> None:
    again = run_closed_loop(short, "smc", "default")
    for c in COLUMNS:
        assert _same(smc_default.trace[c], again.trace[c]), c
    other = run_closed_loop(load_scenario("short_test", ["seed=2"]), "smc", "default")
    assert not _same(smc_default.trace["x1_meas_c"], other.trace["x1_meas_c"])


def test_trace_rows_pair_command_and_effective_spray(short, smc_default) -> None:
    tr = smc_default.trace
    assert len(tr) == short.n_samples
    np.testing.assert_array_equal(tr["sample_index"], np.arange(short.n_samples))
    np.testing.assert_array_equal(tr["t_s"], np.arange(short.n_samples) * short.dt_s)
    u_max = load_model_config().valve.u_max_kg_s
    # the valve's reported command over [t_k, t_k+1) is the next measurement's u_cmd
    np.testing.assert_allclose(tr["u_meas_cmd_kg_s"][1:], tr["u_cmd_kg_s"][:-1], atol=1e-12)
    expected = [valve_spray_kg_s(u, p, lk, u_max)
                for u, p, lk in zip(tr["u_cmd_kg_s"], tr["phi"], tr["leak"])]
    np.testing.assert_allclose(tr["u_eff_kg_s"], expected, rtol=0, atol=1e-12)
    assert math.isfinite(tr["u_eff_kg_s"][-1])   # closing value recorded


def test_observer_does_not_start_from_truth() -> None:
    sc = load_scenario("short_test", ["initial={x1_c: 540.0, x2_c: 489.0}"])
    res = run_closed_loop(sc, "smc", "default")
    tr = res.trace
    assert tr["x2_c"][0] == 489.0
    assert abs(tr["x2_hat_c"][0] - tr["x2_c"][0]) > 2.0


def test_metrics_are_computed_after_warmup(short, smc_default) -> None:
    m = smc_default.metrics
    assert m["rtf"] > 0 and m["wall_s"] > 0
    assert m["phi_converge_status"] in ("converged", "not_converged")
    assert len(m["phi_converge_jumps"]) == 1 and m["phi_converge_jumps"][0]["t_s"] == 100.0


def test_paper_smc_never_sprays_when_not_too_hot() -> None:
    # setpoint raised by 6 degC at 200 s: x1 is then below the reference for a while
    sc = load_scenario("short_test", ["setpoint_c=[[0, 540.0], [200, 540.0], [200, 546.0]]"])
    res = run_closed_loop(sc, "smc", "paper")
    tr = res.trace
    s = tr["x1_meas_c"] - tr["x1_ref_c"]
    cold = s <= 0.0
    assert cold.sum() > 10 and (~cold).sum() > 10      # both branches exercised
    # eq. 7: v = 0 when s <= 0, so the controller's own output is zero there ...
    assert np.all(tr["v_unclamped_kg_s"][cold] == 0.0)
    # ... and the command never opens the valve further on such a sample.
    u = tr["u_cmd_kg_s"]
    prev = np.concatenate(([tr["u_meas_cmd_kg_s"][0]], u[:-1]))
    assert np.all(u[cold] <= prev[cold] + 1e-12)


def test_oracle_gets_true_phi_and_nofault_none(short) -> None:
    orc = run_closed_loop(short, "smc-oracle", "default").trace
    np.testing.assert_allclose(orc["phi_hat_used"], orc["phi"], atol=1e-12)
    nof = run_closed_loop(short, "smc-nofault", "default").trace
    assert np.all(nof["phi_hat_used"] == 0.0)
