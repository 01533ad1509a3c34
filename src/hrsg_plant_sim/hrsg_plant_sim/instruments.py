"""Non-ideal instruments of the simulator: the spray valve's own mechanics and the outlet
thermowell (scenario keys ``actuator`` and ``sensor``; docs/method-notes.md, "Plant fidelity").

Valve, per sample, in % of the valve range, from the command (clamped and rate-limited by the
plant) to the valve's position: positioner lag -> deadband (backlash) -> stiction -> resolution.

* Positioner: first-order lag ``lag_s``; with the command held over the interval, the position
  passed on is the lag's mean over the interval (the spray the steam sees), its state the
  lag's end value.
* Deadband: backlash of width ``deadband_pct``: the output moves only once the input is more
  than half the width away from it, and then follows at that distance.
* Stiction: the two-parameter data-driven model of Choudhury, Thornhill & Shah, "Modelling
  valve stiction", Control Engineering Practice 13 (2005) 641-658. ``S`` = deadband plus
  stickband, ``J`` = slip jump, both in % of range. The valve sticks when its input stops or
  reverses; it stays stuck until the input has moved more than ``S`` from the point where it
  stuck (after a reversal) or more than ``J`` (same direction as before), then jumps and moves
  with ``x = u - d (S - J) / 2`` (``d`` the direction of motion). J = 0 is a pure deadband,
  J < S undershoot, J = S no offset, J > S overshoot (the paper's four cases).
* Resolution: the position is quantised to multiples of ``resolution_pct``.

Thermowell: first-order lag ``x1_lag_s`` of the true outlet temperature (exact for x1 linear
over the interval), then quantisation to ``x1_resolution_c``; the plant adds the transmitter
noise after both.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hrsg_core.shaping import play


def quantise(x: float, step: float) -> float:
    """``x`` rounded to the nearest multiple of ``step`` (``step`` 0: ``x`` unchanged)."""
    return x if step <= 0.0 else step * round(x / step)


class PositionerLag:
    """First-order lag ``tau_s``; :meth:`step` returns the mean over one interval ``dt_s``."""

    def __init__(self, tau_s: float, dt_s: float, y0: float) -> None:
        self.tau_s = float(tau_s)
        self._a = math.exp(-dt_s / tau_s) if tau_s > 0.0 else 0.0
        self._mean = tau_s / dt_s * (1.0 - self._a) if tau_s > 0.0 else 0.0
        self.y = float(y0)

    def step(self, u: float) -> float:
        """Advance one interval with ``u`` held; the lag's mean over it."""
        y0 = self.y
        self.y = u + (y0 - u) * self._a
        return u + (y0 - u) * self._mean


class Backlash:
    """Deadband (backlash, play) of total width ``width``."""

    def __init__(self, width: float, y0: float) -> None:
        self.half = 0.5 * float(width)
        self.y = float(y0)

    def step(self, u: float) -> float:
        self.y = play(u, self.y, self.half)
        return self.y


class StictionSJBatch:
    """Choudhury-Thornhill-Shah two-parameter stiction model (module docstring), in % of range,
    for an array of (S, J) pairs driven by the same input: the one implementation of the model
    (:class:`StictionSJ` is a batch of one; the diagnosis fits S and J with a grid of them).

    Starts at rest at ``u0`` (stuck there, last motion opening: a first move up needs J, down S).
    """

    def __init__(self, s_pct: np.ndarray | float, j_pct: np.ndarray | float, u0: float) -> None:
        self.s, self.j = np.broadcast_arrays(np.asarray(s_pct, dtype=float),
                                             np.asarray(j_pct, dtype=float))
        self.s = self.s.copy()
        self.j = self.j.copy()
        shape = self.s.shape
        self.x = np.full(shape, float(u0))
        self._u_prev = float(u0)
        self._du_prev = 0.0
        self._u_stuck = np.full(shape, float(u0))
        self.stuck = np.ones(shape, dtype=bool)
        self.direction = np.ones(shape)
        self._offset = 0.5 * (self.s - self.j)
        #: True where the last :meth:`step` slipped after a reversal (the input moved more
        #: than S back from where the valve stuck).
        self.reversal_slip = np.zeros(shape, dtype=bool)

    def step(self, u: float) -> np.ndarray:
        """Valve positions for input ``u`` at this sample, % of range, in [0, 100]."""
        du = u - self._u_prev
        if du * self._du_prev <= 0.0:           # input stopped or reversed: moving ones stick
            self._u_stuck = np.where(self.stuck, self._u_stuck, self._u_prev)
            self.stuck = np.ones_like(self.stuck)
        rev = self.stuck & (-self.direction * (u - self._u_stuck) > self.s)
        self.direction = np.where(rev, -self.direction, self.direction)
        fwd = self.stuck & ~rev & (self.direction * (u - self._u_stuck) > self.j)
        move = ~self.stuck | rev | fwd
        self.x = np.clip(np.where(move, u - self.direction * self._offset, self.x), 0.0, 100.0)
        self.stuck = self.stuck & ~(rev | fwd)
        self.reversal_slip = rev
        self._u_prev = u
        self._du_prev = du
        return self.x


class StictionSJ:
    """:class:`StictionSJBatch` of one (S, J) pair, in % of range, with scalar arithmetic (the
    plant steps it every sample; the same operations in the same order as the batch, so both
    give the same positions bit for bit)."""

    def __init__(self, s_pct: float, j_pct: float, u0: float) -> None:
        self.s = float(s_pct)
        self.j = float(j_pct)
        self.x = float(u0)
        self._u_prev = float(u0)
        self._du_prev = 0.0
        self._u_stuck = float(u0)
        self.stuck = True
        self.direction = 1.0
        self._offset = 0.5 * (self.s - self.j)

    def step(self, u: float) -> float:
        """Valve position for input ``u`` at this sample, % of range, in [0, 100]."""
        du = u - self._u_prev
        if du * self._du_prev <= 0.0:           # input stopped or reversed: a moving valve sticks
            if not self.stuck:
                self._u_stuck = self._u_prev
            self.stuck = True
        if self.stuck:
            if -self.direction * (u - self._u_stuck) > self.s:     # reversal beyond S: slip
                self.direction = -self.direction
                self.stuck = False
            elif self.direction * (u - self._u_stuck) > self.j:    # same way beyond J: slip
                self.stuck = False
            else:
                self._u_prev, self._du_prev = u, du
                return self.x
        self.x = min(max(u - self.direction * self._offset, 0.0), 100.0)
        self._u_prev, self._du_prev = u, du
        return self.x


@dataclass(frozen=True)
class ActuatorSpec:
    """Scenario ``actuator`` section, % of valve range and s (0 everywhere: an ideal valve)."""

    stiction_s_pct: float = 0.0
    stiction_j_pct: float = 0.0
    deadband_pct: float = 0.0
    lag_s: float = 0.0
    resolution_pct: float = 0.0

    @property
    def ideal(self) -> bool:
        return (self.stiction_s_pct == 0.0 and self.stiction_j_pct == 0.0
                and self.deadband_pct == 0.0 and self.lag_s == 0.0 and self.resolution_pct == 0.0)


@dataclass(frozen=True)
class SensorSpec:
    """Scenario ``sensor`` section: the x1 thermowell's lag, s, and quantisation, degC (0:
    ideal); a fault of the x1 transmitter (a drift or a frozen reading, applied after its
    noise); whether the plant has an attemperator-outlet (x2) transmitter, and its lag and
    quantisation (a plant without one gives x2 = NaN)."""

    x1_lag_s: float = 0.0
    x1_resolution_c: float = 0.0
    #: a failing x1 transmitter: its reading drifts by this rate from ``x1_drift_from_s``
    #: (degC/s), or holds from ``x1_frozen_from_s`` (None: never)
    x1_drift_c_per_s: float = 0.0
    x1_drift_from_s: float = 0.0
    x1_frozen_from_s: float | None = None
    x2_measured: bool = False
    x2_lag_s: float = 0.0
    x2_resolution_c: float = 0.0

    @property
    def ideal(self) -> bool:
        """The x1 thermowell is ideal (no lag, no quantisation)."""
        return self.x1_lag_s == 0.0 and self.x1_resolution_c == 0.0


class TransmitterFault:
    """A failing x1 transmitter (:class:`SensorSpec`): its output drifts by
    ``x1_drift_c_per_s`` from ``x1_drift_from_s``, or holds the reading of the first sample at
    or after ``x1_frozen_from_s``; a healthy one passes the reading on."""

    def __init__(self, spec: SensorSpec) -> None:
        self.spec = spec
        self.held_c: float | None = None

    def output_c(self, t_s: float, reading_c: float) -> float:
        """The output at ``t_s`` for ``reading_c`` (element plus noise), degC."""
        sn = self.spec
        if sn.x1_frozen_from_s is not None and t_s >= sn.x1_frozen_from_s:
            if self.held_c is None:
                self.held_c = reading_c
            return self.held_c
        if sn.x1_drift_c_per_s and t_s >= sn.x1_drift_from_s:
            return reading_c + sn.x1_drift_c_per_s * (t_s - sn.x1_drift_from_s)
        return reading_c


class ValveMechanics:
    """The valve elements of ``spec`` in series (module docstring), in kg/s at both ends.

    ``u0_kg_s``: the position (= command) the valve rests at before sample 0.
    """

    def __init__(self, spec: ActuatorSpec, u_max_kg_s: float, dt_s: float,
                 u0_kg_s: float) -> None:
        self.spec = spec
        self._to_pct = 100.0 / u_max_kg_s
        self._to_kg_s = u_max_kg_s / 100.0
        u0 = u0_kg_s * self._to_pct
        self._lag = PositionerLag(spec.lag_s, dt_s, u0) if spec.lag_s > 0.0 else None
        self._backlash = Backlash(spec.deadband_pct, u0) if spec.deadband_pct > 0.0 else None
        self._stiction = (StictionSJ(spec.stiction_s_pct, spec.stiction_j_pct, u0)
                          if spec.stiction_s_pct > 0.0 or spec.stiction_j_pct > 0.0 else None)
        self.position_kg_s = quantise(u0, spec.resolution_pct) * self._to_kg_s

    def step(self, u_kg_s: float) -> float:
        """Valve position over the coming interval for command ``u_kg_s``, kg/s."""
        x = u_kg_s * self._to_pct
        if self._lag is not None:
            x = self._lag.step(x)
        if self._backlash is not None:
            x = self._backlash.step(x)
        if self._stiction is not None:
            x = self._stiction.step(x)
        x = min(max(quantise(x, self.spec.resolution_pct), 0.0), 100.0)
        self.position_kg_s = x * self._to_kg_s
        return self.position_kg_s


class Thermowell:
    """First-order lag ``lag_s`` of a temperature plus quantisation ``resolution_c`` (the x1
    and x2 elements of :class:`SensorSpec`); ``y0_c``: the element's temperature at the start."""

    def __init__(self, lag_s: float, resolution_c: float, dt_s: float, y0_c: float) -> None:
        self.resolution_c = resolution_c
        tau = lag_s
        self._a = math.exp(-dt_s / tau) if tau > 0.0 else 0.0
        self._b = (1.0 - (tau / dt_s) * (1.0 - self._a)) if tau > 0.0 else 1.0
        self.y = float(y0_c)

    def step(self, start_c: float, end_c: float) -> None:
        """Advance one interval with the true temperature linear from start to end (exact
        solution)."""
        self.y = (self._a * self.y + (1.0 - self._a) * start_c
                  + self._b * (end_c - start_c))

    @property
    def reading_c(self) -> float:
        """The element's temperature, quantised, degC (before transmitter noise)."""
        return quantise(self.y, self.resolution_c)
