"""Two-sided CUSUM change test on standardised values (shared by the PINN and the diagnosis).

``step(z, weight)``: ``g+ = max(0, g+ + weight (z - drift))``, ``g- = max(0, g- + weight (-z -
drift))``; when either passes ``threshold`` both restart at 0, :attr:`n_changes` counts it and
True is returned. ``z`` and drift in standard deviations of what the caller standardised,
threshold in standard deviations times the unit of ``weight`` (1 by default: per value).
"""
from __future__ import annotations


class Cusum:
    """The test of the module docstring; the caller owns the standardisation."""

    def __init__(self, threshold: float, drift: float) -> None:
        self.threshold, self.drift = float(threshold), float(drift)
        self.g_pos = self.g_neg = 0.0
        self.n_changes = 0

    def step(self, z: float, weight: float = 1.0) -> bool:
        """Feed one standardised value with ``weight`` (>= 0); True when a change is declared."""
        # g + w z - w drift: with weight 1 the arithmetic of the unweighted test, bit for bit
        self.g_pos = max(0.0, self.g_pos + weight * z - weight * self.drift)
        self.g_neg = max(0.0, self.g_neg - weight * z - weight * self.drift)
        if self.g_pos > self.threshold or self.g_neg > self.threshold:
            self.g_pos = self.g_neg = 0.0
            self.n_changes += 1
            return True
        return False
