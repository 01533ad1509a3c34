"""Two-sided CUSUM change test on standardised values (shared by the PINN and the diagnosis).

``step(z)``: ``g+ = max(0, g+ + z - drift)``, ``g- = max(0, g- - z - drift)``; when either passes
``threshold`` both restart at 0, :attr:`n_changes` counts it and True is returned. ``z``, drift
and threshold in standard deviations of what the caller standardised.
"""
from __future__ import annotations


class Cusum:
    """The test of the module docstring; the caller owns the standardisation."""

    def __init__(self, threshold: float, drift: float) -> None:
        self.threshold, self.drift = float(threshold), float(drift)
        self.g_pos = self.g_neg = 0.0
        self.n_changes = 0

    def step(self, z: float) -> bool:
        """Feed one standardised value; True when a change is declared."""
        self.g_pos = max(0.0, self.g_pos + z - self.drift)
        self.g_neg = max(0.0, self.g_neg - z - self.drift)
        if self.g_pos > self.threshold or self.g_neg > self.threshold:
            self.g_pos = self.g_neg = 0.0
            self.n_changes += 1
            return True
        return False
