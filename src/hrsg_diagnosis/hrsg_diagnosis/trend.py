"""Valve-health trend and maintenance forecast from the history of one estimate.

Points: the samples of each ``bucket_s`` bucket whose estimate is confident (confidence >=
``min_confidence``) give one trend point, their median at the bucket's mid time, if they are at
least ``min_bucket_fraction`` of the bucket's samples; buckets where the estimate was held or
unconfident give none, so held stretches and operating-point changes do not bend the line.
Trend: ordinary least squares over the points of the last ``window_h`` hours, slope ``r`` (per
hour) with standard error ``s_r``. Forecast of the time until the value reaches ``threshold``
from the fitted value now ``v``::

    T = (threshold - v) / r
    band [(threshold - v) / (r + k s_r), (threshold - v) / (r - k s_r)]

with ``k = band_sigmas``; a rate (or band end) <= 0 gives ``inf`` (not approaching), a value at
or past the threshold gives 0.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Forecast:
    """Trend of one estimate now: fitted value, rate and its standard error (units per hour),
    number of trend points, and hours to ``threshold`` with its band (NaN: no trend yet)."""

    value: float
    rate_per_h: float
    rate_std_per_h: float
    n_points: int
    threshold: float
    hours_to_threshold: float
    hours_low: float
    hours_high: float

    @staticmethod
    def none(threshold: float, n_points: int = 0) -> Forecast:
        """No trend yet."""
        nan = math.nan
        return Forecast(nan, nan, nan, n_points, threshold, nan, nan, nan)


def hours_to(threshold: float, value: float, rate_per_h: float) -> float:
    """Hours until ``value`` reaches ``threshold`` at ``rate_per_h`` (0 if there, inf if not
    approaching)."""
    gap = threshold - value
    if gap <= 0.0:
        return 0.0
    return gap / rate_per_h if rate_per_h > 0.0 else math.inf


class TrendTracker:
    """Bucketed history and linear trend of one estimate (module docstring)."""

    def __init__(self, bucket_s: float, min_bucket_fraction: float, window_h: float,
                 min_points: int, band_sigmas: float, threshold: float,
                 min_confidence: float) -> None:
        self.bucket_s = float(bucket_s)
        self.min_fraction = float(min_bucket_fraction)
        self.window_s = float(window_h) * 3600.0
        self.min_points = int(min_points)
        self.k = float(band_sigmas)
        self.threshold = float(threshold)
        self.min_confidence = float(min_confidence)
        self.points: deque[tuple[float, float]] = deque()   # (t_s, median value)
        self._bucket: int | None = None
        self._vals: list[float] = []
        self._n = 0
        self._dt = math.nan
        self._forecast = Forecast.none(self.threshold)

    def push(self, t_s: float, dt_s: float, value: float, confidence: float) -> bool:
        """One sample (value with its confidence); True when a bucket closed (trend updated)."""
        b = int(math.floor(t_s / self.bucket_s))
        closed = False
        if self._bucket is not None and b != self._bucket:
            closed = self._close()
        if self._bucket != b:
            self._bucket, self._vals, self._n = b, [], 0
        self._dt = dt_s
        self._n += 1
        if math.isfinite(value) and confidence >= self.min_confidence:
            self._vals.append(value)
        return closed

    def _close(self) -> bool:
        assert self._bucket is not None
        expected = max(1.0, self.bucket_s / self._dt) if self._dt > 0 else float(self._n)
        if not self._vals or len(self._vals) < self.min_fraction * expected:
            return False
        t_mid = (self._bucket + 0.5) * self.bucket_s
        self.points.append((t_mid, float(np.median(self._vals))))
        while self.points and self.points[0][0] < t_mid - self.window_s:
            self.points.popleft()
        self._forecast = self._fit(t_mid)
        return True

    def _fit(self, t_now_s: float) -> Forecast:
        n = len(self.points)
        if n < self.min_points:
            return Forecast.none(self.threshold, n)
        arr = np.asarray(self.points)
        th = (arr[:, 0] - t_now_s) / 3600.0
        v = arr[:, 1]
        tm = th.mean()
        sxx = float(((th - tm) ** 2).sum())
        if sxx <= 0.0:
            return Forecast.none(self.threshold, n)
        rate = float(((th - tm) * (v - v.mean())).sum() / sxx)
        icpt = float(v.mean() - rate * tm)                  # fitted value at t_now
        resid = v - (icpt + rate * th)
        s2 = float((resid ** 2).sum() / max(n - 2, 1))
        rate_std = math.sqrt(s2 / sxx)
        lo_rate, hi_rate = rate + self.k * rate_std, rate - self.k * rate_std
        return Forecast(icpt, rate, rate_std, n, self.threshold,
                        hours_to(self.threshold, icpt, rate),
                        hours_to(self.threshold, icpt, lo_rate),
                        hours_to(self.threshold, icpt, hi_rate))

    @property
    def forecast(self) -> Forecast:
        """The trend as of the last closed bucket."""
        return self._forecast
