"""Fault isolation: one class with a confidence and an alarm level per sample.

Input per sample: the parameter estimate (:class:`hrsg_diagnosis.estimate.ParamEstimate`: phi,
leak and their confidences), the fit residuals, the x2 check
(:class:`hrsg_diagnosis.residual.X1FromX2`), the position test (:class:`PositionTest`) and the
stiction fit (:mod:`hrsg_diagnosis.stiction`).
Output: a class out of healthy, stiction, loss_of_effectiveness, passing_valve, stuck,
sensor_fault_x1, unknown, model_mismatch, with a confidence in [0, 1], an alarm level
(OK/WARN/ERROR) and ``judged`` (false before ``warmup_s`` of valid data or with no estimate:
the class is held). The candidate is the first rule of an ordered table that holds; it is
published once it has held for ``confirm_s`` (stuck: ``stuck_confirm_s``), with hysteresis
(``clear_fraction``) on the thresholds.

The rule table, when a published fault stays, and the levels in full: docs/method-notes.md,
"Valve and sensor diagnosis", ``hrsg_diagnosis/isolation.py``.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from hrsg_core.health import Level
from hrsg_diagnosis.config import DiagnosisConfig
from hrsg_diagnosis.estimate import ParamEstimate
from hrsg_diagnosis.residual import X1Check

HEALTHY = "healthy"
LOSS_OF_EFFECTIVENESS = "loss_of_effectiveness"
PASSING_VALVE = "passing_valve"
STUCK = "stuck"
SENSOR_FAULT_X1 = "sensor_fault_x1"
UNKNOWN = "unknown"
MODEL_MISMATCH = "model_mismatch"
STICTION = "stiction"
#: Every class, in the order of the confusion table.
CLASSES: tuple[str, ...] = (HEALTHY, LOSS_OF_EFFECTIVENESS, PASSING_VALVE, STUCK,
                            SENSOR_FAULT_X1, UNKNOWN, MODEL_MISMATCH, STICTION)
#: The classes the model-based [phi, leak] estimate raises (the ones model_mismatch replaces).
ESTIMATE_CLASSES: frozenset[str] = frozenset({LOSS_OF_EFFECTIVENESS, PASSING_VALVE, UNKNOWN})
#: The candidates a seen stiction replaces: what stick-slip looks like to the other tests (the
#: response test's "spray does not follow", a position that follows the command on average)
#: and healthy. A valve fault of the estimate stands, the S/J estimate goes with it.
STICTION_REPLACES: frozenset[str] = frozenset({HEALTHY, STUCK, MODEL_MISMATCH, STICTION})


class PositionTest:
    """Does the valve position feedback follow the command? Over ``window_s`` of samples with
    a valid position: ``|mean(pos - u)| <= max(phi_tol mean(u), leak_tol_kg_s)``. :meth:`ok` is
    None (no judgement) while fewer than ``min_fraction`` of the window's samples had a valid
    position. A mean needs no contiguous samples, so a gap does not restart the window (its
    samples leave it by time)."""

    def __init__(self, window_s: float, min_fraction: float, phi_tol: float,
                 leak_tol_kg_s: float) -> None:
        self.window_s = float(window_s)
        self.min_fraction = float(min_fraction)
        self.phi_tol = float(phi_tol)
        self.leak_tol_kg_s = float(leak_tol_kg_s)
        self._win: deque[tuple[float, float, float]] = deque()    # t, u, pos
        self._dt_s = math.nan

    def push(self, t_s: float, dt_s: float, u_kg_s: float, pos_kg_s: float | None) -> None:
        """One valid sample; ``pos_kg_s`` None when its position is not valid."""
        self._dt_s = dt_s
        if pos_kg_s is not None:
            self._win.append((t_s, u_kg_s, pos_kg_s))
        while self._win and self._win[0][0] <= t_s - self.window_s:
            self._win.popleft()

    def deviation(self) -> tuple[float, float] | None:
        """(mean(pos - u), tolerance) in kg/s over the window, or None (too few positions)."""
        if not self._win or not self._dt_s > 0.0:
            return None
        need = self.min_fraction * self.window_s / self._dt_s
        if len(self._win) < max(2.0, need):
            return None
        arr = np.asarray(self._win)
        u_mean = float(arr[:, 1].mean())
        return (float((arr[:, 2] - arr[:, 1]).mean()),
                max(self.phi_tol * u_mean, self.leak_tol_kg_s))

    def ok(self) -> bool | None:
        """True: the position follows the command; False: it does not; None: not judged."""
        d = self.deviation()
        return None if d is None else abs(d[0]) <= d[1]


@dataclass(frozen=True)
class Verdict:
    """The published class of one sample: class, confidence (0..1), level, judged, and the
    facts the operator message needs (outlet cold with the spray closed)."""

    fault_class: str
    confidence: float
    level: Level
    judged: bool
    cold_closed: bool = False


class SensorTests:
    """Frozen test and tracking / command-travel windows (module docstring)."""

    def __init__(self, cfg: DiagnosisConfig) -> None:
        self.cfg = cfg.sensor
        self.noise_c: float | None = None     # learned healthy residual RMS, degC
        self._track: deque[tuple[float, float, float]] = deque()   # t, x1 - ref, u
        self._resp: deque[tuple[float, float, float]] = deque()    # t, u, u_eff
        self._resp_window_s = cfg.isolation.stuck_window_s
        self.frozen_score = 0.0

    def reset_track(self) -> None:
        """Forget the tracking and response windows (after a gap)."""
        self._track.clear()
        self._resp.clear()

    def push_response(self, t_s: float, u_kg_s: float, u_eff_kg_s: float) -> None:
        """One inverted point (command, effective spray) for the response test."""
        self._resp.append((t_s, u_kg_s, u_eff_kg_s))
        while self._resp and self._resp[0][0] <= t_s - self._resp_window_s:
            self._resp.popleft()

    def response(self) -> tuple[float, float]:
        """(command travel, slope of the effective spray on the command) over the window
        (slope NaN when the command did not move)."""
        if len(self._resp) < 3:
            return 0.0, math.nan
        arr = np.asarray(self._resp)
        u, ue = arr[:, 1], arr[:, 2]
        travel = float(u.max() - u.min())
        du = u - u.mean()
        sxx = float(du @ du)
        return travel, (float(du @ (ue - ue.mean())) / sxx if sxx > 0.0 else math.nan)

    def push(self, t_s: float, dt_s: float, rms_c: float | None, x1_err_c: float,
             u_kg_s: float) -> bool:
        """One valid sample; True if the transmitter looks frozen now."""
        c = self.cfg
        self._track.append((t_s, x1_err_c, u_kg_s))
        while self._track and self._track[0][0] <= t_s - c.track_window_s:
            self._track.popleft()
        if rms_c is None:
            return False
        noise = self.noise_c
        armed = noise is not None and noise >= c.min_noise_c and noise > 0.0
        frozen = armed and noise is not None and rms_c < c.frozen_ratio * noise
        self.frozen_score = (1.0 - rms_c / (c.frozen_ratio * noise)
                             if frozen and noise is not None else 0.0)
        if not frozen:
            a = min(1.0, dt_s / c.noise_tau_s)
            self.noise_c = rms_c if noise is None else math.sqrt(
                noise * noise + a * (rms_c * rms_c - noise * noise))
        return frozen

    def loop_tracks_while_valve_moves(self) -> bool:
        """Measured outlet tracked the setpoint while the command travelled (a full window)."""
        c = self.cfg
        if len(self._track) < 2 or self._track[-1][0] - self._track[0][0] < 0.9 * c.track_window_s:
            return False
        errs = [e for _, e, _ in self._track]
        us = [u for _, _, u in self._track]
        rms = math.sqrt(sum(e * e for e in errs) / len(errs))
        return rms <= c.track_tol_c and max(us) - min(us) >= c.u_travel_min_kg_s

    def outlet_off_now(self) -> bool:
        """The measured outlet is off the setpoint now: mean |x1 - ref| over the newest quarter
        of the tracking window above track_tol_c."""
        if not self._track:
            return False
        t_end = self._track[-1][0]
        recent = [abs(e) for t, e, _ in self._track
                  if t >= t_end - 0.25 * self.cfg.track_window_s]
        return sum(recent) / len(recent) > self.cfg.track_tol_c


class Isolator:
    """Candidate rules, debouncing and levels (module docstring)."""

    def __init__(self, cfg: DiagnosisConfig, u_max_kg_s: float) -> None:
        self.cfg = cfg
        self.u_max_kg_s = float(u_max_kg_s)
        self.sensor = SensorTests(cfg)
        self.published = HEALTHY
        self._candidate = HEALTHY
        self._since_s = -math.inf
        self._valid_s = 0.0

    def candidate(self, est: ParamEstimate, frozen: bool,
                  position_ok: bool | None = None,
                  stiction_confidence: float = 0.0,
                  x1_check: X1Check | None = None) -> tuple[str, float]:
        """The rule-based candidate class and its confidence for this sample (``position_ok``:
        :meth:`PositionTest.ok`, None where there is no position feedback;
        ``stiction_confidence``: :class:`hrsg_diagnosis.stiction.StictionFinding`'s;
        ``x1_check``: the x1 transmitter against the measured x2, None without x2)."""
        cand, conf = self._valve_candidate(est, frozen, x1_check)
        if cand in ESTIMATE_CLASSES and (position_ok is True or (
                position_ok is None and self.published == MODEL_MISMATCH)):
            cand = MODEL_MISMATCH           # (None: no position verdict now, the last stands)
        if cand in STICTION_REPLACES:
            if stiction_confidence >= self.cfg.isolation.min_confidence:
                return STICTION, stiction_confidence
            if cand == STICTION:            # held, but the fit no longer sees it
                return HEALTHY, 0.5
        return cand, conf

    def _held(self, cls: str) -> bool:
        """The published class is ``cls``, or model_mismatch standing for it (hysteresis)."""
        return self.published == cls or self.published == MODEL_MISMATCH

    def _valve_candidate(self, est: ParamEstimate, frozen: bool,
                         x1_check: X1Check | None = None) -> tuple[str, float]:
        iso, um = self.cfg.isolation, self.u_max_kg_s
        c_min = iso.min_confidence
        if frozen:
            return SENSOR_FAULT_X1, max(0.5, self.sensor.frozen_score)
        if x1_check is not None and x1_check.disagrees:
            return SENSOR_FAULT_X1, min(1.0, abs(x1_check.deviation_c) / (2.0 * x1_check.tol_c))
        phi_seen = est.phi_confidence >= c_min
        leak_seen = est.leak_confidence >= c_min
        travel, slope = self.sensor.response()
        judged_response = travel >= iso.stuck_travel_kg_s
        if judged_response and slope <= iso.stuck_slope_max:
            conf = min(1.0, travel / (2.0 * iso.stuck_travel_kg_s))
            if self.sensor.loop_tracks_while_valve_moves():
                return SENSOR_FAULT_X1, conf
            if self.sensor.outlet_off_now():
                return STUCK, conf
        if self._stale(est, judged_response, x1_check is not None):
            return self.published, 0.5
        keep = iso.clear_fraction
        if leak_seen and est.leak_kg_s >= iso.leak_warn_frac * um * (
                keep if self._held(PASSING_VALVE) else 1.0):
            return PASSING_VALVE, est.leak_confidence
        if phi_seen and est.phi >= iso.phi_warn * (
                keep if self._held(LOSS_OF_EFFECTIVENESS) else 1.0):
            return LOSS_OF_EFFECTIVENESS, est.phi_confidence
        if phi_seen and est.phi <= -iso.phi_excess:
            return PASSING_VALVE, est.phi_confidence
        if ((phi_seen and est.phi >= 1.0 + iso.phi_impossible)
                or (leak_seen and est.leak_kg_s <= -iso.leak_impossible_frac * um)):
            return UNKNOWN, max(est.phi_confidence, est.leak_confidence)
        if not (phi_seen or leak_seen):
            return self.published, 0.5     # nothing seen well enough: no new evidence
        return HEALTHY, max(est.phi_confidence, est.leak_confidence)

    def _stale(self, est: ParamEstimate, judged_response: bool,
               x1_judged: bool = False) -> bool:
        """True if the evidence for the published fault cannot be re-judged now (the response
        test without command travel, for sensor_fault_x1 unless the x2 check judged
        (``x1_judged``); the leak unseen; phi unseen): the class stays."""
        c_min = self.cfg.isolation.min_confidence
        pub = self.published
        if pub == SENSOR_FAULT_X1 and x1_judged:
            return False
        if pub in (STUCK, SENSOR_FAULT_X1):
            return not judged_response
        if pub == PASSING_VALVE:
            return est.leak_confidence < c_min and est.phi_confidence < c_min
        if pub == LOSS_OF_EFFECTIVENESS:
            return est.phi_confidence < c_min
        if pub == MODEL_MISMATCH:
            return est.leak_confidence < c_min and est.phi_confidence < c_min
        return False

    def step(self, t_s: float, dt_s: float, est: ParamEstimate | None, frozen: bool,
             x1_c: float, x1_ref_c: float, u_kg_s: float,
             position_ok: bool | None = None, stiction_confidence: float = 0.0,
             x1_check: X1Check | None = None) -> Verdict:
        """The published verdict of one sample (``est`` None: not judged)."""
        iso = self.cfg.isolation
        if est is None:
            return self._verdict(0.0, False, est, x1_c, x1_ref_c, u_kg_s)
        self._valid_s += dt_s
        if self._valid_s < iso.warmup_s and not frozen:
            return self._verdict(0.0, False, est, x1_c, x1_ref_c, u_kg_s)
        cand, conf = self.candidate(est, frozen, position_ok, stiction_confidence, x1_check)
        if cand != self._candidate:
            self._candidate, self._since_s = cand, t_s
        hold_s = iso.stuck_confirm_s if cand == STUCK else iso.confirm_s
        if cand != self.published and t_s - self._since_s >= hold_s - 1e-9:
            self.published = cand
        if cand != self.published:
            conf = 0.5                     # in transition: the published class is in doubt
        return self._verdict(conf, True, est, x1_c, x1_ref_c, u_kg_s)

    def _verdict(self, conf: float, judged: bool, est: ParamEstimate | None, x1_c: float,
                 x1_ref_c: float, u_kg_s: float) -> Verdict:
        iso, tr, um = self.cfg.isolation, self.cfg.trend, self.u_max_kg_s
        cls = self.published
        cold_closed = (x1_c < x1_ref_c - iso.cold_margin_c and u_kg_s <= iso.closed_frac * um)
        level = Level.OK
        if cls in (STUCK, SENSOR_FAULT_X1):
            level = Level.ERROR
        elif cls == LOSS_OF_EFFECTIVENESS:
            level = (Level.ERROR if est is not None and est.phi >= tr.phi_threshold
                     else Level.WARN)
        elif cls == PASSING_VALVE:
            big = est is not None and est.leak_kg_s >= tr.leak_threshold_frac * um
            level = Level.ERROR if big or cold_closed else Level.WARN
        elif cls in (UNKNOWN, MODEL_MISMATCH, STICTION):
            level = Level.WARN
        return Verdict(cls, float(min(1.0, max(0.0, conf))), level, judged,
                       cold_closed and cls == PASSING_VALVE)
