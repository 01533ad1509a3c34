"""Savitzky-Golay smoothing and differentiation weights (least-squares polynomial fit)."""
from __future__ import annotations

import math

import numpy as np


def savgol_coefficients(window: int, order: int, deriv: int, dt_s: float,
                        offset: int = 0) -> np.ndarray:
    """Savitzky-Golay weights giving the ``deriv``-th derivative at the window centre (or
    ``offset`` samples after it: positive = toward the newest sample).

    Least-squares polynomial of degree ``order`` through ``window`` equally spaced samples
    ``dt_s`` apart; ``coef @ samples`` (oldest first) is the derivative at that sample, in units
    per s^deriv.
    """
    h = (window - 1) // 2
    j = np.arange(-h, h + 1, dtype=float)
    vander = np.vander(j, order + 1, increasing=True)
    pinv = np.linalg.pinv(vander)
    if offset == 0:
        return pinv[deriv] * math.factorial(deriv) / dt_s ** deriv
    coef = sum(pinv[k] * (math.factorial(k) // math.factorial(k - deriv))
               * float(offset) ** (k - deriv) for k in range(deriv, order + 1))
    return coef / dt_s ** deriv
