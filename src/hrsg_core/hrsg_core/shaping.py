"""Signal shaping shared by the controllers and the valve model: first-order filter, play
operator (backlash) and gap action (dead zone). Plain floats, one sample per call.
"""
from __future__ import annotations

import math


def lowpass(prev: float | None, x: float, dt_s: float, tau_s: float) -> float:
    """One step of the first-order filter ``y += (1 - exp(-dt/tau)) (x - y)``; ``x`` itself when
    ``tau_s <= 0``, at the first sample (``prev`` None) or when ``prev`` is not finite."""
    if tau_s <= 0.0 or prev is None or not math.isfinite(prev):
        return x
    return prev + (1.0 - math.exp(-dt_s / tau_s)) * (x - prev)


def play(x: float, held: float | None, band: float) -> float:
    """Play operator (backlash) of half-width ``band`` on a signal: the output ``held`` stays
    while |x - held| <= band, then follows x at the distance band. ``x`` itself when
    ``band <= 0``, at the first sample (``held`` None) or for non-finite values."""
    if band <= 0.0 or held is None or not (math.isfinite(held) and math.isfinite(x)):
        return x
    if x > held + band:
        return x - band
    if x < held - band:
        return x + band
    return held


def gap(e: float, gap_c: float) -> float:
    """Gap action (a dead zone) on a control error: 0 within +-gap_c, else e minus the gap
    (continuous, slope 1 outside); ``gap_c <= 0``: e."""
    if gap_c <= 0.0:
        return e
    if e > gap_c:
        return e - gap_c
    if e < -gap_c:
        return e + gap_c
    return 0.0
