"""Effective spray and outlet-temperature fit residual from measured signals only (no observer).

:class:`SprayInversion` keeps the last Savitzky-Golay window of samples ``(t, dt, x1, u,
d1..d7)`` and, once it is full, evaluates at the window's centre sample the effective spray
``u_eff_m`` (kg/s) from eq. 2 inverted (x2 from the x1 line, then the x2 line, affine in the
spray), paired with the command ``u_c = (u_k + u_k+1) / 2`` held around that sample.
:class:`FitResidual` is the RMS residual of a degree-2 polynomial fit of x1 over a short
window, scaled to an estimate of the transmitter noise std (zero for a frozen transmitter).
A gap in time, a new sample period or a non-finite sample restarts both windows.

Where the plant has an attemperator-outlet transmitter (``Measurement.x2_c`` finite):
:class:`X2SprayInversion` (the effective spray from the measured x2 alone, so an x1 transmitter
fault does not enter it) and :class:`X1FromX2` (x1 predicted from the measured x2, and the x1
transmitter's windowed residual against it, less a learned bias, checked against a tolerance).
Without x2 both return None and keep no state.

The formulas: docs/method-notes.md, "Valve and sensor diagnosis", ``hrsg_diagnosis/residual.py``.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from hrsg_core.signals import Disturbances, Measurement
from hrsg_pinn.savgol import savgol_coefficients
from hrsg_plant_sim.model import (
    ModelParams,
    steady_x1_c,
    x1_rate_c_s,
    x2_from_x1_rate,
    x2_rate_c_s,
)


@dataclass(frozen=True)
class SprayPoint:
    """One inverted sample: time ``t_s`` of the evaluation sample, effective spray ``u_eff_kg_s``
    implied by the measured x1, the command ``u_kg_s`` held around it, and the command span
    (max - min) over the window, kg/s."""

    t_s: float
    u_eff_kg_s: float
    u_kg_s: float
    u_span_kg_s: float


def window_samples(window_s: float, dt_s: float) -> int:
    """Odd number of samples of a window of ``window_s`` seconds at period ``dt_s`` (>= 5)."""
    return max(5, 2 * round(window_s / (2.0 * dt_s)) + 1)


def _contiguous(prev: Measurement | None, meas: Measurement) -> bool:
    """True if ``meas`` follows ``prev`` by exactly one sample period."""
    return prev is not None and prev.dt_s == meas.dt_s and math.isclose(
        meas.t_s - prev.t_s, meas.dt_s, rel_tol=1e-6, abs_tol=1e-9)


def measurement_ok(meas: Measurement) -> bool:
    """True if time, period, x1, command and d1..d7 are all finite (and dt_s > 0)."""
    vals = (meas.t_s, meas.dt_s, meas.x1_c, meas.u_cmd_kg_s, *meas.d.as_tuple())
    return all(math.isfinite(float(v)) for v in vals) and meas.dt_s > 0.0


class _SprayWindow:
    """The Savitzky-Golay window of contiguous samples ``(t, y, u, d1..d7)`` and its weights
    (value and the first ``derivatives`` derivatives at the window's centre) per sample period;
    :meth:`_point` turns a fitted x2 and dx2/dt into the effective spray of the x2 line."""

    derivatives = 2

    def __init__(self, model: ModelParams, window_s: float, order: int) -> None:
        self.model = model
        self.window_s = float(window_s)
        self.order = int(order)
        self._rows: deque[tuple[float, ...]] = deque()
        self._last: Measurement | None = None
        self._coef: dict[float, tuple[int, int, np.ndarray]] = {}

    def reset(self) -> None:
        """Forget the window (after a gap or bad input)."""
        self._rows.clear()
        self._last = None

    def _plan(self, dt_s: float) -> tuple[int, int, np.ndarray]:
        """(window samples, delay, SG weights stacked) at ``dt_s``."""
        plan = self._coef.get(dt_s)
        if plan is None:
            n = window_samples(self.window_s, dt_s)
            w = np.stack([savgol_coefficients(n, self.order, m, dt_s)
                          for m in range(self.derivatives + 1)])
            plan = (n, (n - 1) // 2, w)
            self._coef[dt_s] = plan
        return plan

    def _window(self, meas: Measurement, y: float) -> tuple[np.ndarray, int, np.ndarray] | None:
        """Add ``meas`` with the fitted signal ``y``; (rows, delay, weights) once full."""
        if not _contiguous(self._last, meas):
            self._rows.clear()
        self._last = meas
        n, delay, w = self._plan(meas.dt_s)
        self._rows.append((meas.t_s, y, meas.u_cmd_kg_s, *meas.d.as_tuple()))
        while len(self._rows) > n:
            self._rows.popleft()
        if len(self._rows) < n:
            return None
        return np.asarray(self._rows), delay, w

    def _point(self, raw: np.ndarray, h: int, dc: Disturbances, x2m: float,
               x2dot: float) -> SprayPoint | None:
        """The effective spray that gives dx2/dt = ``x2dot`` at ``x2m`` (x2 line of eq. 2) at
        row ``h``, with the window's command span; None if not finite."""
        p = self.model
        base = x2_rate_c_s(p, x2m, 0.0, dc)
        gain = x2_rate_c_s(p, x2m, 1.0, dc) - base
        u_eff = (x2dot - base) / gain if gain != 0.0 else math.nan
        u_win = raw[1:, 2]
        point = SprayPoint(float(raw[h, 0]), float(u_eff), 0.5 * float(raw[h, 2] + raw[h + 1, 2]),
                           float(u_win.max() - u_win.min()))
        return point if math.isfinite(point.u_eff_kg_s) else None


class SprayInversion(_SprayWindow):
    """Streaming effective-spray inversion (module docstring)."""

    def push(self, meas: Measurement) -> SprayPoint | None:
        """Add sample ``meas`` (valid: :func:`measurement_ok`); the inverted point once the
        window is full and the result is finite, else None."""
        window = self._window(meas, meas.x1_c)
        if window is None:
            return None
        raw, delay, w = window
        p = self.model
        x1s, x1d, x1dd = w @ raw[:, 1]
        q = raw[:, 5] - p.K1 * raw[:, 3]                   # d3 - K1 d1
        qs, qd = w[:2] @ q
        d7s, d7d = w[:2] @ raw[:, 9]
        h = len(raw) - 1 - delay
        dc = Disturbances(*raw[h, 3:10].tolist())
        x2m = float(x2_from_x1_rate(p, float(x1s), float(x1d), dc))
        x2dot = float(x1d + (x1dd / p.K2 + qd) / d7s - (x1d / p.K2 + qs) * d7d / d7s ** 2)
        return self._point(raw, h, dc, x2m, x2dot)


#: Fewest samples of the fit-residual window (12 degrees of freedom): white noise then falls
#: below 0.2 x its std over a window with probability below 1e-8, and a frozen test at long
#: sample periods waits for as many samples instead of judging on a few.
FIT_MIN_SAMPLES = 15


class FitResidual:
    """RMS residual of a degree-2 least-squares fit of x1 over ``window_s`` (at least
    :data:`FIT_MIN_SAMPLES` samples; module docstring).

    :meth:`push` returns the residual std estimate in degC (RMS divided by
    ``sqrt(1 - 3 / n)``, so white noise of std s gives about s) once the window is full, and
    the newest sample's one-step residual ``x1_k - fit_k``."""

    def __init__(self, window_s: float) -> None:
        self.window_s = float(window_s)
        self._x1: deque[float] = deque()
        self._last: Measurement | None = None
        self._hat: dict[float, np.ndarray] = {}

    def reset(self) -> None:
        """Forget the window."""
        self._x1.clear()
        self._last = None

    def _residual_matrix(self, n: int) -> np.ndarray:
        m = self._hat.get(n)
        if m is None:
            v = np.vander(np.arange(n, dtype=float) - (n - 1) / 2.0, 3, increasing=True)
            m = np.eye(n) - v @ np.linalg.pinv(v)
            self._hat[n] = m
        return m

    def push(self, meas: Measurement) -> tuple[float, float] | None:
        """Add ``meas`` (valid); (noise std estimate, newest residual) in degC, or None."""
        if not _contiguous(self._last, meas):
            self._x1.clear()
        self._last = meas
        n = max(FIT_MIN_SAMPLES, window_samples(self.window_s, meas.dt_s))
        self._x1.append(meas.x1_c)
        while len(self._x1) > n:
            self._x1.popleft()
        if len(self._x1) < n:
            return None
        r = self._residual_matrix(n) @ np.asarray(self._x1)
        rms = float(np.sqrt(np.mean(r * r) / (1.0 - 3.0 / n)))
        return rms, float(r[-1])


def x2_ok(meas: Measurement) -> bool:
    """True if the sample carries a measured attemperator-outlet temperature (finite x2_c)."""
    return math.isfinite(float(meas.x2_c))


class X2SprayInversion(_SprayWindow):
    """Streaming effective spray from the measured x2 (module docstring); the same window,
    order and evaluation sample as :class:`SprayInversion`."""

    derivatives = 1

    def push(self, meas: Measurement) -> SprayPoint | None:
        """Add valid sample ``meas``; the inverted point once the window of samples with a
        finite x2 is full, else None (a sample without x2 restarts the window)."""
        if not x2_ok(meas):
            self.reset()
            return None
        window = self._window(meas, meas.x2_c)
        if window is None:
            return None
        raw, delay, w = window
        x2s, x2d = w @ raw[:, 1]
        h = len(raw) - 1 - delay
        dc = Disturbances(*raw[h, 3:10].tolist())
        return self._point(raw, h, dc, float(x2s), float(x2d))


#: Time constants of the x1 line the prediction from x2 runs before it is judged (its start
#: error falls to exp(-3) = 5 %).
SETTLE_TIME_CONSTANTS = 3.0


@dataclass(frozen=True)
class X1Check:
    """The x1 transmitter against x2 at one sample: ``deviation_c`` = windowed mean of
    x1_meas - x1 predicted from x2, less the learned bias (degC); ``disagrees`` its verdict
    (:class:`X1FromX2`); ``tol_c`` the tolerance it was judged against."""

    deviation_c: float
    disagrees: bool
    tol_c: float


class X1FromX2:
    """x1 predicted from the measured x2 and the x1 transmitter checked against it (module
    docstring). The prediction starts at the steady x1 of the measured x2
    (:func:`hrsg_plant_sim.model.steady_x1_c`; it never reads the x1 transmitter) and is judged
    only after :data:`SETTLE_TIME_CONSTANTS` time constants of the x1 line (``1 / (K2 d7)``) and
    a full window. ``disagrees`` once ``|deviation| > tol_c``; it agrees again below
    ``clear_fraction tol_c``. The bias starts at the first full window's mean and follows it
    with weight ``dt / bias_tau_s`` only while it agrees, so a transmitter that drifts faster
    than ``tol_c / bias_tau_s`` is seen and one that is wrong from the first sample on is
    learned as bias."""

    def __init__(self, model: ModelParams, window_s: float, bias_tau_s: float, tol_c: float,
                 clear_fraction: float) -> None:
        self.model = model
        self.window_s = float(window_s)
        self.bias_tau_s = float(bias_tau_s)
        self.tol_c = float(tol_c)
        self.clear_fraction = float(clear_fraction)
        self.bias_c: float | None = None
        self._pred: float | None = None
        self._last: Measurement | None = None
        self._settle = 0
        self._r: deque[float] = deque()
        self._disagrees = False

    def reset(self) -> None:
        """Forget the prediction and the window (the bias and verdict stay: the next full
        window re-judges)."""
        self._pred = None
        self._last = None
        self._r.clear()

    def push(self, meas: Measurement) -> X1Check | None:
        """Add valid sample ``meas``; the check once the prediction has settled and the window
        is full (None without x2, after a gap and while settling: the prediction restarts)."""
        if not x2_ok(meas):
            self.reset()
            return None
        last, self._last = self._last, meas
        p = self.model
        if self._pred is None or last is None or not _contiguous(last, meas):
            self._pred = float(steady_x1_c(p, float(meas.x2_c), meas.d))
            a = float(x1_rate_c_s(p, 0.0, meas.x2_c, meas.d)
                      - x1_rate_c_s(p, 1.0, meas.x2_c, meas.d))
            self._settle = (math.ceil(SETTLE_TIME_CONSTANTS / (a * meas.dt_s)) if a > 0.0
                            else 0)
            self._r.clear()
            return None
        d = last.d
        x2m = 0.5 * (float(last.x2_c) + float(meas.x2_c))
        x1_ss = float(steady_x1_c(p, x2m, d))
        a = float(x1_rate_c_s(p, 0.0, x2m, d) - x1_rate_c_s(p, 1.0, x2m, d))   # K2 d7, 1/s
        self._pred = x1_ss + (self._pred - x1_ss) * math.exp(-a * meas.dt_s)
        if self._settle > 0:
            self._settle -= 1
            return None
        self._r.append(float(meas.x1_c) - self._pred)
        n = max(1, round(self.window_s / meas.dt_s))
        while len(self._r) > n:
            self._r.popleft()
        if len(self._r) < n:
            return None
        mean = sum(self._r) / n
        if self.bias_c is None:
            self.bias_c = mean
        dev = mean - self.bias_c
        lim = self.tol_c * (self.clear_fraction if self._disagrees else 1.0)
        self._disagrees = abs(dev) > lim
        if not self._disagrees:
            self.bias_c += min(1.0, meas.dt_s / self.bias_tau_s) * (mean - self.bias_c)
        return X1Check(dev, self._disagrees, self.tol_c)
