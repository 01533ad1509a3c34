"""Valve-friendly shaping of the default SMC and pi-ff (gap, feedforward play, PV filter) and
the study's stiction cases (hrsg_controller.base, smc, pi_ff; hrsg_dev.valve_study)."""
from __future__ import annotations

import math

import pytest

from hrsg_controller.factory import load_controller_params, make_controller
from hrsg_core import shaping
from hrsg_core.config import ConfigError
from hrsg_core.schema import flatten
from hrsg_core.signals import Disturbances, Measurement, StateEstimate
from hrsg_dev import valve_study
from hrsg_plant_sim.model import load_model_config
from hrsg_plant_sim.scenario import load_scenario

CFG = load_model_config()
NOM = CFG.nominal


def test_gap_play_and_lowpass_by_hand() -> None:
    assert shaping.gap(0.04, 0.05) == 0.0 and shaping.gap(-0.05, 0.05) == 0.0
    assert shaping.gap(0.25, 0.05) == pytest.approx(0.2) and shaping.gap(-0.25, 0.05) == -0.2
    assert shaping.gap(0.3, 0.0) == 0.3
    assert shaping.play(2.0, None, 0.5) == 2.0            # first sample passes
    assert shaping.play(2.25, 2.0, 0.5) == 2.0            # inside the band: held
    assert shaping.play(3.0, 2.0, 0.5) == 2.5             # leaves it: follows at the band
    assert shaping.play(1.0, 2.5, 0.5) == 1.5
    assert shaping.play(7.0, 2.0, 0.0) == 7.0
    a = 1.0 - math.exp(-1.0 / 10.0)
    assert shaping.lowpass(None, 5.0, 1.0, 10.0) == 5.0
    assert shaping.lowpass(0.0, 1.0, 1.0, 10.0) == pytest.approx(a)
    assert shaping.lowpass(0.0, 1.0, 1.0, 0.0) == 1.0


def test_study_stiction_cases_use_the_plant_actuator_keys() -> None:
    """The study's sticky valve is the simulator's own (scenario keys), nothing patched in."""
    cases = [c for c in valve_study.CASES if "stiction" in c.name]
    assert cases
    for case in cases:
        sc = load_scenario(case.scenario, list(case.sets))
        assert (sc.actuator.stiction_s_pct, sc.actuator.stiction_j_pct) == (1.0, 0.5), case.name
    ideal = next(c for c in valve_study.CASES if c.name == "healthy")
    assert load_scenario(ideal.scenario, list(ideal.sets)).actuator.ideal
    assert valve_study.stiction_sets(2.0, 1.0) == ("actuator.stiction_s_pct=2.0",
                                                   "actuator.stiction_j_pct=1.0")
    assert not hasattr(valve_study, "install_stiction")


def _params(**over: float) -> dict:
    flat = flatten(load_controller_params())
    flat.update(over)
    return flat


def _meas(k: int, x1: float, u: float, d4: float = NOM.d4) -> Measurement:
    d = Disturbances(NOM.d1, NOM.d2, NOM.d3, d4, NOM.d5, 0.0, NOM.d7)
    return Measurement(sample_index=k, t_s=float(k), dt_s=1.0, x1_c=x1, d=d, u_cmd_kg_s=u,
                       valve_pos_kg_s=u, valve_pos_valid=True)


def _est(k: int, x1: float) -> StateEstimate:
    return StateEstimate(sample_index=k, x1_hat_c=x1, x2_hat_c=494.19, e1_c=0.0,
                         phi_hat_used=0.0, valid=True)


@pytest.mark.parametrize("name", ["smc", "pi-ff"])
def test_small_feedforward_wiggle_within_the_band_does_not_move_the_valve(name: str) -> None:
    key = "smc.default" if name == "smc" else "pi_ff"
    ctrl = make_controller(name, "default", _params(**{
        f"{key}.feedforward_band_kg_s": 0.05, f"{key}.feedforward_tau_s": 0.0,
        **({"smc.default.x1_filter_tau_s": 0.0} if name == "smc" else {"pi.filter_tau_s": 0.0})}),
        CFG)
    ctrl.reset()
    ref = CFG.setpoint_c
    u = 2.0
    cmds = []
    for k in range(40):                       # d4 wiggles +-0.1 degC: feedforward +-0.02 kg/s
        d4 = NOM.d4 + (0.1 if k % 2 else -0.1)
        cmd = ctrl.step(_meas(k, ref, u, d4), _est(k, ref), 0.0, ref)
        cmds.append(cmd.u_kg_s)
        u = cmd.u_kg_s
    assert max(cmds[1:]) - min(cmds[1:]) < 1e-12
    # a real move of the inlet temperature (+3 degC) moves the spray
    cmd = ctrl.step(_meas(40, ref, u, NOM.d4 + 3.0), _est(40, ref), 0.0, ref)
    assert cmd.u_kg_s > u + 0.3


def test_smc_switching_and_pi_ff_stay_quiet_inside_the_gap() -> None:
    ref = CFG.setpoint_c
    for name, over in (("smc", {"smc.default.gap_c": 0.05, "smc.default.integral_gap_c": 0.05,
                                "smc.default.x1_filter_tau_s": 0.0}),
                       ("pi-ff", {"pi_ff.gap_c": 0.05, "pi.filter_tau_s": 0.0})):
        ctrl = make_controller(name, "default", _params(**over), CFG)
        ctrl.reset()
        u, cmds = 2.0, []
        for k in range(30):                   # the error stays within +-0.04 degC
            x1 = ref + (0.04 if k % 2 else -0.04)
            cmd = ctrl.step(_meas(k, x1, u), _est(k, x1), 0.0, ref)
            cmds.append(cmd.u_kg_s)
            u = cmd.u_kg_s
        assert max(cmds) - min(cmds) < 1e-12, name
        x1 = ref + 0.5                        # outside the gap: sprays more
        cmd = ctrl.step(_meas(30, x1, u), _est(30, x1), 0.0, ref)
        assert cmd.u_kg_s > u, name


def test_new_keys_are_range_checked() -> None:
    for key, bad in (("smc.default.gap_c", -0.1), ("smc.default.x1_filter_tau_s", -1.0),
                     ("smc.default.feedforward_band_kg_s", 2.0), ("pi_ff.gap_c", 11.0),
                     ("pi_ff.feedforward_tau_s", -1.0), ("smc.default.cold_ratio", 1.5),
                     ("smc.default.cold_ratio", -0.1)):
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            make_controller("smc", "default", _params(**{key: bad}), CFG)


def test_the_factory_builds_the_oracle_without_the_phi_play_operator() -> None:
    """``smc-oracle`` divides by the true phi: no play operator holds it back."""
    params = _params(**{"smc.default.phi_band": 0.05})
    smc = make_controller("smc", "default", params, CFG)
    oracle = make_controller("smc-oracle", "default", params, CFG)
    assert smc.default.phi_band == 0.05 and oracle.default.phi_band == 0.0
    ref = CFG.setpoint_c
    for ctrl in (smc, oracle):
        ctrl.reset()
        ctrl.step(_meas(0, ref, 2.0), _est(0, ref), 0.0, ref)
        ctrl.step(_meas(1, ref, 2.0), _est(1, ref), 0.04, ref)
    assert smc.step(_meas(2, ref, 2.0), _est(2, ref), 0.04, ref).phi_hat_used == 0.0
    assert oracle.step(_meas(2, ref, 2.0), _est(2, ref), 0.04, ref).phi_hat_used == 0.04
