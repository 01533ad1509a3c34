"""The per-sample diagnosis pipeline (ROS-free): measurement in, :class:`ValveHealth` out.

At sample k: check the measurement (:func:`hrsg_diagnosis.residual.measurement_ok`; a bad
sample or a gap in time restarts the windows and is not judged); the x1 fit residual and the
frozen test; the inverted effective spray and the [phi, leak] update (held while the
transmitter looks frozen); the position test (valve position feedback against the command,
where it is valid: :class:`hrsg_diagnosis.isolation.PositionTest`); isolation and level; the
trend of phi and of the leak (trend points only from confident estimates, none while the class
is model_mismatch) and the forecast, the earlier of the two times to threshold. Inputs: the
measurement (x1, command, d1..d7, the valve position where valid, x2 where measured) and the
outlet setpoint; no observer, no truth.

Where x2 is measured (``Measurement.x2_c`` finite) the effective spray comes from the x2 line
(:class:`hrsg_diagnosis.residual.X2SprayInversion`, the x1 inversion's point while its window
fills) and the x1 transmitter is checked against the x1 that x2 predicts
(:class:`hrsg_diagnosis.residual.X1FromX2`): an x1 transmitter fault then enters neither the
[phi, leak] estimate nor the response test. Without x2 neither runs.
"""
from __future__ import annotations

import math

from hrsg_core.health import Level
from hrsg_core.signals import Measurement, ValveHealth
from hrsg_diagnosis import wording
from hrsg_diagnosis.config import DiagnosisConfig, load_diagnosis_config
from hrsg_diagnosis.estimate import ParamEstimate, TwoParamEstimator, shrunk
from hrsg_diagnosis.isolation import MODEL_MISMATCH, Isolator, PositionTest, Verdict
from hrsg_diagnosis.residual import (
    FitResidual,
    SprayInversion,
    X1FromX2,
    X2SprayInversion,
    measurement_ok,
)
from hrsg_diagnosis.stiction import StictionEstimator, StictionFinding
from hrsg_diagnosis.trend import Forecast, TrendTracker
from hrsg_plant_sim.model import ModelConfig, ModelParams, load_model_config


class Diagnoser:
    """Residuals, estimate, isolation, trend (module docstring)."""

    def __init__(self, cfg: DiagnosisConfig, model: ModelParams, u_max_kg_s: float,
                 setpoint_c: float) -> None:
        self.cfg = cfg
        self.u_max_kg_s = float(u_max_kg_s)
        self.setpoint_c = float(setpoint_c)
        e, t = cfg.estimate, cfg.trend
        self.inversion = SprayInversion(model, e.sg_window_s, e.sg_order)
        self.fit = FitResidual(cfg.sensor.window_s)
        self.x2_inversion = X2SprayInversion(model, e.sg_window_s, e.sg_order)
        x2 = cfg.x2
        self.x1_from_x2 = X1FromX2(model, x2.x1_window_s, x2.bias_tau_s, x2.x1_tol_c,
                                   cfg.isolation.clear_fraction)
        self.estimator = TwoParamEstimator(e, u_max_kg_s)
        self.isolator = Isolator(cfg, u_max_kg_s)
        m = cfg.mismatch
        self.position = PositionTest(m.window_s, m.min_fraction, m.phi_tol, m.leak_tol_kg_s)
        st = cfg.stiction
        self.stiction = StictionEstimator(u_max_kg_s, st.window_s, st.period_s, st.s_max_pct,
                                          st.step_pct, st.s_min_pct, st.min_gain,
                                          st.min_slips, st.min_fraction)
        c_min = cfg.isolation.min_confidence
        self.phi_trend = TrendTracker(t.bucket_s, t.min_bucket_fraction, t.window_h,
                                      t.min_points, t.band_sigmas, t.phi_threshold, c_min)
        self.leak_trend = TrendTracker(t.bucket_s, t.min_bucket_fraction, t.window_h,
                                       t.min_points, t.band_sigmas,
                                       t.leak_threshold_frac * u_max_kg_s, c_min)
        self._est: ParamEstimate | None = None
        self._last_t: float | None = None
        self._leak_for_observer = 0.0
        self._leak_base = 0.0

    @property
    def observer_leak_kg_s(self) -> float:
        """The additive spray the observer should use, kg/s (>= 0): while the valve is closed
        or low, the leak estimate (held while it sprays); while it sprays and phi_hat < 0 (more
        spray than commanded: a leak seen while open), plus the additive excess. Each term is
        :func:`hrsg_diagnosis.estimate.shrunk` by its standard deviation, so an estimate far
        from zero counts at once and a noisy one near zero hardly at all."""
        return self._leak_for_observer

    def _observer_leak(self, est: ParamEstimate, u_kg_s: float) -> None:
        excess = 0.0
        if u_kg_s <= self.cfg.estimate.u_low_kg_s:
            self._leak_base = shrunk(max(0.0, est.leak_kg_s), est.leak_std_kg_s)
        elif est.phi < 0.0:
            excess = shrunk(max(0.0, est.excess_kg_s), est.excess_std_kg_s)
        self._leak_for_observer = self._leak_base + excess

    def forecast(self) -> Forecast:
        """The trend whose threshold comes first (phi or leak; phi's if neither has one)."""
        fp, fl = self.phi_trend.forecast, self.leak_trend.forecast
        if math.isfinite(fl.hours_to_threshold) and not (
                fl.hours_to_threshold >= fp.hours_to_threshold):
            return fl
        return fp

    def step(self, meas: Measurement, x1_ref_c: float | None = None) -> ValveHealth:
        """Diagnose sample ``meas``; ``x1_ref_c`` the setpoint (default the configured one)."""
        ref = self.setpoint_c if x1_ref_c is None or not math.isfinite(x1_ref_c) else x1_ref_c
        ok = measurement_ok(meas)
        if ok and self._last_t is not None and not math.isclose(
                meas.t_s - self._last_t, meas.dt_s, rel_tol=1e-6, abs_tol=1e-9):
            self.isolator.sensor.reset_track()
        if not ok:
            self.inversion.reset()
            self.stiction.reset()
            self.fit.reset()
            self.x2_inversion.reset()
            self.x1_from_x2.reset()
            self.isolator.sensor.reset_track()
            verdict = self.isolator.step(meas.t_s, 0.0, None, False, math.nan, ref, math.nan)
            return self._health(meas, verdict, self._est, math.nan)
        self._last_t = meas.t_s
        pos_ok = meas.valve_pos_valid is True and math.isfinite(meas.valve_pos_kg_s)
        pos = float(meas.valve_pos_kg_s) if pos_ok else None
        self.position.push(meas.t_s, meas.dt_s, meas.u_cmd_kg_s, pos)
        fit = self.fit.push(meas)
        rms, r_last = (fit if fit is not None else (None, math.nan))
        frozen = self.isolator.sensor.push(meas.t_s, meas.dt_s, rms, meas.x1_c - ref,
                                           meas.u_cmd_kg_s)
        point = self.inversion.push(meas)
        x2_point = self.x2_inversion.push(meas)
        if x2_point is not None:
            point = x2_point
        x1_check = self.x1_from_x2.push(meas)
        if point is not None and not frozen:
            self.stiction.push_effective(point.t_s, point.u_kg_s, point.u_eff_kg_s)
        stiction = self.stiction.push(meas.t_s, meas.dt_s, meas.u_cmd_kg_s, pos)
        if point is not None and not frozen:
            self.isolator.sensor.push_response(point.t_s, point.u_kg_s, point.u_eff_kg_s)
            self._est = self.estimator.update(point, meas.dt_s)
            self._observer_leak(self._est, point.u_kg_s)
        elif self._est is not None:
            self._est = self.estimator.current(False)
        est = self._est if point is not None or frozen else None
        verdict = self.isolator.step(meas.t_s, meas.dt_s, est, frozen, meas.x1_c, ref,
                                     meas.u_cmd_kg_s, self.position.ok(), stiction.confidence,
                                     x1_check)
        if (est is not None and verdict.judged and not frozen
                and verdict.fault_class != MODEL_MISMATCH):
            self.phi_trend.push(meas.t_s, meas.dt_s, est.phi, est.phi_confidence)
            self.leak_trend.push(meas.t_s, meas.dt_s, est.leak_kg_s, est.leak_confidence)
        return self._health(meas, verdict, est, r_last, ref, stiction,
                            x1_check.deviation_c if x1_check is not None and x1_check.disagrees
                            else math.nan)

    def _health(self, meas: Measurement, verdict: Verdict, est: ParamEstimate | None,
                residual_c: float, ref: float = math.nan,
                stiction: StictionFinding | None = None,
                x1_vs_x2_c: float = math.nan) -> ValveHealth:
        nan = math.nan
        fc = self.forecast()
        st = stiction if stiction is not None and stiction.seen else None
        msg = wording.verdict_message(
            verdict.fault_class, verdict.judged, phi=est.phi if est else nan,
            leak_kg_s=est.leak_kg_s if est else nan, x1_c=meas.x1_c, x1_ref_c=ref,
            cold_closed=verdict.cold_closed, hours_to_threshold=fc.hours_to_threshold,
            phi_threshold=self.cfg.trend.phi_threshold,
            stiction_s_pct=st.s_pct if st else nan, stiction_j_pct=st.j_pct if st else nan,
            x1_vs_x2_c=x1_vs_x2_c)
        return ValveHealth(
            sample_index=int(meas.sample_index), t_s=float(meas.t_s),
            fault_class=verdict.fault_class, class_confidence=verdict.confidence,
            level=int(verdict.level if verdict.judged else Level.OK), judged=verdict.judged,
            phi_hat=est.phi if est else nan, phi_std=est.phi_std if est else nan,
            phi_confidence=est.phi_confidence if est else 0.0,
            leak_hat_kg_s=est.leak_kg_s if est else nan,
            leak_std_kg_s=est.leak_std_kg_s if est else nan,
            leak_confidence=est.leak_confidence if est else 0.0,
            observer_leak_kg_s=self._leak_for_observer,
            x1_residual_c=residual_c, degradation_rate_per_h=fc.rate_per_h,
            degradation_rate_std_per_h=fc.rate_std_per_h,
            time_to_threshold_h=fc.hours_to_threshold, time_to_threshold_low_h=fc.hours_low,
            time_to_threshold_high_h=fc.hours_high, message=msg,
            stiction_s_pct=st.s_pct if st else nan,
            stiction_s_std_pct=st.s_std_pct if st else nan,
            stiction_j_pct=st.j_pct if st else nan,
            stiction_confidence=st.confidence if st else 0.0)


def make_diagnoser(cfg: DiagnosisConfig | None = None,
                   model_cfg: ModelConfig | None = None) -> Diagnoser:
    """Diagnoser from config/diagnosis.yaml and config/plant.yaml (or the given configs).
    Raises ConfigError."""
    c = cfg if cfg is not None else load_diagnosis_config()
    mc = model_cfg if model_cfg is not None else load_model_config()
    sp = c.setpoint_c if c.setpoint_c >= 0.0 else mc.setpoint_c
    return Diagnoser(c, mc.params, mc.valve.u_max_kg_s, sp)
