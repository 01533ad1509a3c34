"""Paper eq. 2 as implemented in hrsg_plant_sim.model (the one home of the physics)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrsg_core.config import ConfigError
from hrsg_core.signals import Disturbances
from hrsg_plant_sim.model import (
    effective_spray_kg_s,
    load_model_config,
    spray_for_setpoint_kg_s,
    steady_x1_c,
    steady_x2_c,
    valve_spray_kg_s,
    x1_rate_c_s,
    x2_from_x1_rate,
    x2_rate_c_s,
)

CFG = load_model_config()
P = CFG.params

temps = st.floats(100.0, 650.0)
flows = st.floats(1.0, 200.0)
fracs = st.floats(0.0, 1.0)


def dist(d1=10.0, d2=60.0, d3=0.0, d4=505.0, d5=170.0, d6=0.0, d7=62.0) -> Disturbances:
    return Disturbances(d1, d2, d3, d4, d5, d6, d7)


@settings(max_examples=200, deadline=None)
@given(x2=temps, u=st.floats(0.0, 20.0), phi=fracs, d2=flows, d4=temps, d5=st.floats(20.0, 300.0),
       d6=st.floats(-1.0, 1.0))
def test_x2_rate_equals_paper_printed_form(x2, u, phi, d2, d4, d5, d6):
    """Eq. 2 as printed: K3[(d2 + (1-phi)u)(d4 - x2) - (1-phi)u(d4 - d5) + m_in d6]."""
    d = dist(d2=d2, d4=d4, d5=d5, d6=d6)
    printed = P.K3 * ((d2 + (1 - phi) * u) * (d4 - x2) - (1 - phi) * u * (d4 - d5) + P.m_in_kg * d6)
    ours = x2_rate_c_s(P, x2, effective_spray_kg_s(u, phi), d)
    assert ours == pytest.approx(printed, rel=1e-9, abs=1e-12)


def test_x1_rate_is_paper_form():
    d = dist(d1=11.0, d3=5.0, d7=60.0)
    assert x1_rate_c_s(P, 541.0, 495.0, d) == pytest.approx(
        P.K2 * (P.K1 * 11.0 + 60.0 * (495.0 - 541.0) - 5.0), rel=1e-14)


@settings(max_examples=100, deadline=None)
@given(d1=st.floats(5.0, 15.0), d4=st.floats(480.0, 530.0), x1_ref=st.floats(520.0, 560.0))
def test_steady_state_functions_zero_the_rates(d1, d4, x1_ref):
    d = dist(d1=d1, d4=d4)
    u = spray_for_setpoint_kg_s(P, x1_ref, d)
    x2 = steady_x2_c(P, u, d)
    x1 = steady_x1_c(P, x2, d)
    assert x1 == pytest.approx(x1_ref, abs=1e-9)
    assert abs(x1_rate_c_s(P, x1, x2, d)) < 1e-12
    assert abs(x2_rate_c_s(P, x2, u, d)) < 1e-12


def test_x2_from_x1_rate_inverts_first_line():
    d = dist(d1=10.5, d3=-3.0, d7=63.0)
    for x1, x2 in [(540.0, 494.0), (530.0, 500.0), (550.0, 480.0)]:
        rate = x1_rate_c_s(P, x1, x2, d)
        assert x2_from_x1_rate(P, x1, rate, d) == pytest.approx(x2, abs=1e-9)


def test_nominal_operating_point_documented_in_plant_yaml():
    u = spray_for_setpoint_kg_s(P, CFG.setpoint_c, CFG.nominal)
    assert u == pytest.approx(2.0, abs=1e-9)
    assert steady_x2_c(P, u, CFG.nominal) == pytest.approx(494.19, abs=0.01)
    # heat input alone drives x1 above the setpoint: spray needed
    x1_no_spray = steady_x1_c(P, steady_x2_c(P, 0.0, CFG.nominal), CFG.nominal)
    assert x1_no_spray > CFG.setpoint_c + 5.0


def test_functions_accept_numpy_arrays():
    x2 = np.array([490.0, 495.0])
    r = x2_rate_c_s(P, x2, np.array([1.0, 2.0]), CFG.nominal)
    assert r.shape == (2,)
    assert r[0] == pytest.approx(x2_rate_c_s(P, 490.0, 1.0, CFG.nominal))


def test_valve_spray_multiplicative_fault_leak_and_cap():
    assert valve_spray_kg_s(4.0, 0.25, 0.0, 8.0) == pytest.approx(3.0)
    assert valve_spray_kg_s(0.0, 0.0, 0.15, 8.0) == pytest.approx(1.2)      # leak flows at u = 0
    assert valve_spray_kg_s(0.0, 0.9, 0.15, 8.0) == pytest.approx(1.2)      # leak ignores phi
    assert valve_spray_kg_s(8.0, 0.0, 0.15, 8.0) == pytest.approx(8.0)      # capped at u_max


def test_scaled_is_a_copy():
    q = P.scaled(K1=1.02, K3=0.9)
    assert q.K1 == pytest.approx(1.02 * P.K1) and q.K3 == pytest.approx(0.9 * P.K3)
    assert q.K2 == P.K2 and q.m_in_kg == P.m_in_kg
    assert load_model_config().params == P      # the nominal set is untouched
    with pytest.raises(dataclasses.FrozenInstanceError):
        P.K1 = 1.0  # type: ignore[misc]


def test_model_config_errors_name_file_and_key(tmp_path):
    bad = tmp_path / "plant.yaml"
    text = CFG_TEXT.replace("K2: 2.0e-4", "K2: 5.0")
    bad.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_model_config(bad)
    assert str(bad) in str(exc.value) and "model.K2" in str(exc.value)


CFG_TEXT = open(CFG.source).read()


def test_config_error_pickles_with_its_fields() -> None:
    import pickle

    from hrsg_core.config import ConfigError

    err = pickle.loads(pickle.dumps(ConfigError("a.yaml", "model.K1", "out of range")))
    assert (err.file, err.key, err.problem) == ("a.yaml", "model.K1", "out of range")
    assert str(err) == "a.yaml: model.K1: out of range"
