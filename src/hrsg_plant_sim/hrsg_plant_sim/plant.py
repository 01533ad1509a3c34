"""The simulated superheater/desuperheater plant (paper eq. 2) behind a faulty spray valve.

Per sample k (docs/CONTRACTS.md): :meth:`Plant.measure` gives the measurement and the truth at
t_k (also at k = n_samples, the closing sample, and idempotent within a sample);
:meth:`Plant.apply` takes the command u_k (kg/s), clamps it to [0, u_max], rate-limits it
(config/plant.yaml ``valve``; the value ``Measurement.u_cmd_kg_s`` reports), moves the valve and
integrates eq. 2 (fixed-step RK4, the MISMATCHED parameters
``params.scaled(**scenario.plant_mismatch)``) over [t_k, t_k+1). Effective spray:
``min(u_max, (1 - phi) u + leak u_max)``. Sample 0 reports the valve's pre-history command (the
steady state's) so a bumpless controller can start from it. Reproducible sample for sample from
``scenario.seed``; memory of one block of signals (:data:`BLOCK_SAMPLES`) whatever the duration;
the ranges of the signals with drift are checked over the whole run before sample 0. The
fidelity sections (``actuator``, ``sensor``, ``plant``) are ideal by default, and then such runs
are bit for bit those without the keys.

Decisions (valve, fault, disturbances, drift, integration, initial state, randomness, memory,
valve position, fidelity): docs/method-notes.md, "Plant and simulator", ``hrsg_plant_sim/plant.py``.
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, replace

import numpy as np

from hrsg_core.config import ConfigError
from hrsg_core.signals import SOURCE_SIMULATOR, Disturbances, Measurement, Truth
from hrsg_plant_sim.instruments import Thermowell, TransmitterFault, ValveMechanics
from hrsg_plant_sim.lumped import LumpedSuperheater
from hrsg_plant_sim.model import (
    ModelConfig,
    ModelParams,
    ValveParams,
    spray_for_setpoint_kg_s,
    steady_x1_c,
    steady_x2_c,
    valve_spray_kg_s,
)
from hrsg_plant_sim.scenario import SIGNAL_RANGE, Scenario


@dataclass(frozen=True)
class SteadyState:
    """Equilibrium of eq. 2 for given disturbances: states, spray, and the valve command."""

    x1_c: float
    x2_c: float
    u_eff_kg_s: float
    u_cmd_kg_s: float
    saturated: bool          # the spray that holds the setpoint was outside the valve's reach


def steady_state(p: ModelParams, d: Disturbances, x1_ref_c: float, valve: ValveParams,
                 phi: float = 0.0, leak_frac: float = 0.0) -> SteadyState:
    """Steady state of eq. 2 holding ``x1_ref_c`` if the valve can (else the nearest it can).

    Spray needed from :func:`spray_for_setpoint_kg_s`, clamped to
    [valve_spray(0), valve_spray(u_max)] under ``phi`` and ``leak_frac``.
    """
    u_max = valve.u_max_kg_s
    lo = valve_spray_kg_s(0.0, phi, leak_frac, u_max)
    hi = valve_spray_kg_s(u_max, phi, leak_frac, u_max)
    x2_star = x1_ref_c - (p.K1 * d.d1 - d.d3) / d.d7
    need = spray_for_setpoint_kg_s(p, x1_ref_c, d) if x2_star > d.d5 else math.inf
    u_eff = min(max(need, lo), hi)
    saturated = not (lo <= need <= hi)
    if phi < 1.0:
        u_cmd = min(max((u_eff - leak_frac * u_max) / (1.0 - phi), 0.0), u_max)
    else:
        u_cmd = 0.0
    x2 = steady_x2_c(p, u_eff, d)
    return SteadyState(steady_x1_c(p, x2, d), x2, u_eff, u_cmd, saturated)


def nominal_initial_guess(model_cfg: ModelConfig, x1_ref_c: float | None = None,
                          d: Disturbances | None = None) -> SteadyState:
    """Observer start: steady state with NOMINAL params, phi = 0, no leak, at the setpoint.

    ``d`` defaults to the nominal disturbances of config/plant.yaml; ``x1_ref_c`` to its setpoint.
    """
    return steady_state(model_cfg.params, d if d is not None else model_cfg.nominal,
                        model_cfg.setpoint_c if x1_ref_c is None else x1_ref_c, model_cfg.valve)


def _rk4_foh(K1: float, K2: float, K3: float, m_in: float, x1: float, x2: float, u: float,
             a1: float, a2: float, a3: float, a4: float, a5: float, a7: float,
             b1: float, b2: float, b3: float, b4: float, b5: float, b7: float,
             d6: float, dt: float, n: int) -> tuple[float, float]:
    """RK4 on eq. 2 over one interval, d linear from a* (start) to b* (end), d6 and u held.

    Eq. 2 is rewritten with s in [0, 1] as dx1 = A(s) + C(s)(x2 - x1), dx2 = F(s) - G(s) x2 with
    A = K2 (K1 d1 - d3), C = K2 d7, F = K3 (d2 d4 + u d5 + m_in d6), G = K3 (d2 + u).
    Equal (to rounding) to RK4 on model.x1_rate_c_s / x2_rate_c_s, tested on random states and
    inputs (tests/unit/test_plant.py); written out because calling them changes the float64 bits.
    """
    e1, e2, e3, e4, e5, e7 = b1 - a1, b2 - a2, b3 - a3, b4 - a4, b5 - a5, b7 - a7
    A0, A1 = K2 * (K1 * a1 - a3), K2 * (K1 * e1 - e3)
    C0, C1 = K2 * a7, K2 * e7
    F0 = K3 * (a2 * a4 + u * a5 + m_in * d6)
    F1 = K3 * (a2 * e4 + e2 * a4 + u * e5)
    F2 = K3 * e2 * e4
    G0, G1 = K3 * (a2 + u), K3 * e2
    h = dt / n
    hh = 0.5 * h
    h6 = h / 6.0
    inv_n = 1.0 / n
    As, Cs, Fs, Gs = A0, C0, F0, G0
    for i in range(n):
        sm = (i + 0.5) * inv_n
        se = (i + 1) * inv_n
        Am, Cm, Fm, Gm = A0 + A1 * sm, C0 + C1 * sm, F0 + (F1 + F2 * sm) * sm, G0 + G1 * sm
        Ae, Ce, Fe, Ge = A0 + A1 * se, C0 + C1 * se, F0 + (F1 + F2 * se) * se, G0 + G1 * se
        k1a = As + Cs * (x2 - x1)
        k1b = Fs - Gs * x2
        y1, y2 = x1 + hh * k1a, x2 + hh * k1b
        k2a = Am + Cm * (y2 - y1)
        k2b = Fm - Gm * y2
        y1, y2 = x1 + hh * k2a, x2 + hh * k2b
        k3a = Am + Cm * (y2 - y1)
        k3b = Fm - Gm * y2
        y1, y2 = x1 + h * k3a, x2 + h * k3b
        k4a = Ae + Ce * (y2 - y1)
        k4b = Fe - Ge * y2
        x1 += h6 * (k1a + 2.0 * (k2a + k3a) + k4a)
        x2 += h6 * (k1b + 2.0 * (k2b + k3b) + k4b)
        As, Cs, Fs, Gs = Ae, Ce, Fe, Ge
    return x1, x2


def integrate_interval(p: ModelParams, x1_c: float, x2_c: float, u_eff_kg_s: float,
                       d_start: Disturbances, d_end: Disturbances, dt_s: float,
                       substeps: int) -> tuple[float, float]:
    """Eq. 2 over one sample interval by RK4 (``substeps`` steps), the plant's own integrator.

    d1..d5, d7 go linearly from ``d_start`` to ``d_end``; d6 is ``d_start.d6`` held; the
    effective spray ``u_eff_kg_s`` is held. Returns (x1_c, x2_c) at the end.
    """
    a, b = d_start, d_end
    return _rk4_foh(p.K1, p.K2, p.K3, p.m_in_kg, float(x1_c), float(x2_c), float(u_eff_kg_s),
                    a.d1, a.d2, a.d3, a.d4, a.d5, a.d7, b.d1, b.d2, b.d3, b.d4, b.d5, b.d7,
                    a.d6, float(dt_s), int(substeps))


#: Samples per block of the plant's per-sample signals (the plant holds about one block).
BLOCK_SAMPLES = 4096

#: The per-sample signals, in the order of :class:`_Window`'s lists.
_CHANNELS = ("d1", "d2", "d3", "d4", "d5", "d6", "d7", "phi", "leak", "setpoint", "noise",
             "pos_noise", "x2_noise")


class _OuPath:
    """Exact-discretised Ornstein-Uhlenbeck path w_0 = 0, w_k = a w_k-1 + std sqrt(1-a^2) z_k-1.

    ``z`` are the standard normals of ``rng`` in draw order; :meth:`extend` continues the path
    (the lfilter state is carried, so any split into calls gives the same values).
    """

    def __init__(self, rng: np.random.Generator, std: float, dt_s: float, tau_s: float) -> None:
        a = math.exp(-dt_s / tau_s)
        self._b = [std * math.sqrt(1.0 - a * a)]
        self._a = [1.0, -a]
        self._zi = np.zeros(1)
        self._last = 0.0
        self._rng = rng

    def extend(self, m: int) -> np.ndarray:
        """The path at the last point returned (w_0 first) and the ``m`` points after it."""
        from scipy.signal import lfilter  # lazy: scipy

        y, self._zi = lfilter(self._b, self._a, self._rng.standard_normal(m), zi=self._zi)
        w = np.concatenate(([self._last], y))
        self._last = float(w[-1])
        return w


def _skip_normals(rng: np.random.Generator, count: int) -> None:
    """Draw and drop ``count`` standard normals of ``rng``, block by block."""
    while count > 0:
        m = min(count, BLOCK_SAMPLES)
        rng.standard_normal(m)
        count -= m


def signal_blocks(scenario: Scenario, model_cfg: ModelConfig,
                  size: int | None = None) -> Iterator[tuple[int, dict[str, np.ndarray]]]:
    """The plant's per-sample signals of points k = 0 .. n_samples, ``size`` points at a time.

    Yields ``(k0, {channel: array})`` for consecutive points k0 .. k0 + len - 1, channels
    :data:`_CHANNELS`: d1..d7 with drift (d6 the slope of d4 unless the scenario gives d6; the
    last point repeats the slope before it), phi, leak, setpoint, x1 sensor noise (degC), valve
    position noise (kg/s) and x2 sensor noise (degC, zero without an x2 transmitter). The
    random streams are drawn in one order whatever ``size`` is, and every value is elementwise,
    so the values do not depend on ``size`` (default :data:`BLOCK_SAMPLES`). Raises
    :class:`ConfigError` at the first point where d1, d2, d4, d5 or d7 with drift leaves
    :data:`SIGNAL_RANGE`.
    """
    size = BLOCK_SAMPLES if size is None else int(size)
    if size < 1:
        raise ValueError(f"block size must be >= 1, got {size}")
    n, dt = scenario.n_samples, scenario.dt_s
    # one stream each: x1 noise, position noise, drift, x2 noise (spawn keys 0..3: a stream
    # added later leaves the earlier ones as they were)
    s_noise, s_pos, s_drift, s_x2 = np.random.SeedSequence(scenario.seed).spawn(4)
    g_x2 = np.random.default_rng(s_x2)
    x2_std = scenario.noise_x2_c if scenario.sensor.x2_measured else 0.0
    g_noise, g_pos = np.random.default_rng(s_noise), np.random.default_rng(s_pos)
    g_d4 = np.random.default_rng(s_drift)
    _skip_normals(g_d4, n)           # the d4 drift takes the drift stream's normals n .. 2n-1
    dr = scenario.drift
    w1 = _OuPath(np.random.default_rng(s_drift), dr.d1_rel, dt, dr.tau_s)
    w4 = _OuPath(g_d4, dr.d4_c, dt, dr.tau_s)
    nominal = model_cfg.nominal
    pos_std = model_cfg.valve.position_noise_kg_s
    slope_last = 0.0
    for k0 in range(0, n + 1, size):
        k1 = min(k0 + size, n + 1)
        ke = min(k1 + 1, n + 1)          # one point ahead for the slope of d4
        t_ext = np.arange(k0, ke) * dt
        t = t_ext[:k1 - k0]
        sig: dict[str, np.ndarray] = {}
        for name in ("d1", "d2", "d3", "d4", "d5", "d6", "d7"):
            spec = scenario.disturbances.get(name)
            tn = t_ext if name == "d4" else t
            nom = getattr(nominal, name)
            sig[name] = spec.sample(tn, nom) if spec is not None else np.full(len(tn), nom)
        w1_ext, w4_ext = w1.extend(ke - 1 - k0), w4.extend(ke - 1 - k0)
        sig["d1"] = sig["d1"] * (1.0 + w1_ext[:k1 - k0])
        d4_ext = sig["d4"] + w4_ext
        sig["d4"] = d4_ext[:k1 - k0]
        if "d6" not in scenario.disturbances:
            slope = np.diff(d4_ext) / dt
            if ke == k1:                 # the closing point k = n repeats the last slope
                slope = np.append(slope, slope[-1] if slope.size else slope_last)
            slope_last = float(slope[-1])
            sig["d6"] = slope
        for name in ("d1", "d2", "d4", "d5", "d7"):
            lo, hi = SIGNAL_RANGE[name]
            bad = np.flatnonzero((sig[name] < lo) | (sig[name] > hi))
            if bad.size:
                k = int(bad[0])
                raise ConfigError(scenario.source, f"disturbances.{name}",
                                  f"signal with drift {sig[name][k]:.6g} at t = {t[k]:g} s is "
                                  f"outside the allowed range [{lo}, {hi}]")
        sig["phi"] = scenario.phi.sample(t)
        sig["leak"] = scenario.leak.sample(t)
        sig["setpoint"] = scenario.setpoint.sample(t)
        sig["noise"] = g_noise.standard_normal(k1 - k0) * scenario.noise_x1_c
        sig["pos_noise"] = g_pos.standard_normal(k1 - k0) * pos_std
        sig["x2_noise"] = (g_x2.standard_normal(k1 - k0) * x2_std if x2_std > 0.0
                           else np.zeros(k1 - k0))
        yield k0, sig


@dataclass(slots=True)
class _Window:
    """The signals of points k0 .. k0 + len - 1 as lists (fast scalar access per sample)."""

    k0: int
    d1: list[float]
    d2: list[float]
    d3: list[float]
    d4: list[float]
    d5: list[float]
    d6: list[float]
    d7: list[float]
    phi: list[float]
    leak: list[float]
    setpoint: list[float]
    noise: list[float]
    pos_noise: list[float]
    x2_noise: list[float]

    @classmethod
    def of(cls, k0: int, sig: dict[str, np.ndarray], keep: _Window | None = None) -> _Window:
        """Window of block ``sig`` at ``k0``, preceded by the last point of ``keep`` if given."""
        if keep is None:
            return cls(k0, *(sig[c].tolist() for c in _CHANNELS))
        return cls(k0 - 1, *(getattr(keep, c)[-1:] + sig[c].tolist() for c in _CHANNELS))


class Plant:
    """Simulator of one scenario: eq. 2 with mismatched params behind the faulty valve.

    Holds the per-sample signals of about :data:`BLOCK_SAMPLES` samples around the current
    one (:func:`signal_blocks`), so its memory does not grow with the scenario's duration.
    Raises :class:`ConfigError` for a scenario out of range (:meth:`Scenario.check_against`,
    signals with drift) before the first sample.
    """

    def __init__(self, scenario: Scenario, model_cfg: ModelConfig) -> None:
        scenario.check_against(model_cfg)
        self.scenario = scenario
        self.model_cfg = model_cfg
        self.params: ModelParams = model_cfg.params.scaled(**scenario.plant_mismatch)
        self.nominal_params: ModelParams = model_cfg.params
        self.valve: ValveParams = model_cfg.valve
        self.n_samples: int = scenario.n_samples
        self.dt_s: float = scenario.dt_s
        self.substeps: int = model_cfg.substeps
        for _ in signal_blocks(scenario, model_cfg):     # every range checked before sample 0
            pass
        self._blocks = signal_blocks(scenario, model_cfg)
        self._w = _Window.of(*next(self._blocks))

        # Steady state at t = 0 with d6 from the profile (the drift's first increment is noise).
        nominal = model_cfg.nominal
        d0 = replace(self.disturbances(0), d6=scenario.disturbances_at(0.0, nominal).d6)
        ss = steady_state(self.params, d0, self._w.setpoint[0], self.valve,
                          self._w.phi[0], self._w.leak[0])
        if scenario.initial is not None:
            ss = SteadyState(scenario.initial.x1_c, scenario.initial.x2_c, ss.u_eff_kg_s,
                             ss.u_cmd_kg_s, ss.saturated)
        self._initial = ss
        self._x1, self._x2 = ss.x1_c, ss.x2_c
        self._u_cmd = ss.u_cmd_kg_s          # valve command over the previous interval
        self._u_eff = ss.u_eff_kg_s          # effective spray over the previous interval
        self._u_requested = ss.u_cmd_kg_s    # last value passed to apply(), before limits
        self._k = 0
        self._build_fidelity(d0, ss)

    def _build_fidelity(self, d0: Disturbances, ss: SteadyState) -> None:
        """Valve mechanics, thermowell, lumped superheater and spray delay of the scenario
        (None each where the scenario keeps the ideal element)."""
        sc = self.scenario
        self._valve_mech = (None if sc.actuator.ideal else
                            ValveMechanics(sc.actuator, self.valve.u_max_kg_s, self.dt_s,
                                           ss.u_cmd_kg_s))
        self._lumped: LumpedSuperheater | None = None
        self._lumped_y: np.ndarray | None = None
        if sc.plant.model == "lumped":
            lp = self.model_cfg.lumped
            if lp is None:
                raise ConfigError(self.model_cfg.source, "lumped",
                                  f"missing: scenario {sc.name} ({sc.source}) sets plant.model: "
                                  "lumped, which needs this section (steam_mass_kg, "
                                  "wall_to_steam_dt_c, flow_exponent)")
            self._lumped = LumpedSuperheater(self.params, lp, self.model_cfg.nominal,
                                             sc.plant.lumps, self.model_cfg.source)
            self._lumped_y = (self._lumped.steady(ss.x2_c, d0) if sc.initial is None else
                              self._lumped.from_states(ss.x1_c, ss.x2_c, d0))
            self._x1 = self._lumped.x1_c(self._lumped_y)
        delay = sc.plant.transport_delay_s / self.dt_s
        self._delay_n = int(math.floor(delay + 1e-9))
        self._delay_f = max(0.0, delay - self._delay_n)
        self._spray_history: deque[float] | None = (
            deque([ss.u_eff_kg_s] * (self._delay_n + 2), maxlen=self._delay_n + 2)
            if sc.plant.transport_delay_s > 0.0 else None)
        sn = sc.sensor
        self._thermowell = (None if sn.ideal else
                            Thermowell(sn.x1_lag_s, sn.x1_resolution_c, self.dt_s, self._x1))
        self._x1_transmitter = TransmitterFault(sn)
        self._x2_element = (Thermowell(sn.x2_lag_s, sn.x2_resolution_c, self.dt_s, self._x2)
                            if sn.x2_measured else None)

    def _next_window(self) -> None:
        """Replace the window by its last point and the next block (one window in memory)."""
        w = self._w
        self._w = _Window(w.k0 + len(w.d1) - 1, *([getattr(w, c)[-1]] for c in _CHANNELS))
        del w
        self._w = _Window.of(*next(self._blocks), keep=self._w)

    def _point(self, k: int) -> tuple[_Window, int]:
        """The window holding point k and k's index in it.

        Points of the window (one block, holding at least the current sample and the one
        before) are at hand; others (0 <= k <= n_samples) are recomputed from the start of the
        scenario, O(k). Raises IndexError outside 0 .. n_samples.
        """
        w = self._w
        i = k - w.k0
        if 0 <= i < len(w.d1):
            return w, i
        if not 0 <= k <= self.n_samples:
            raise IndexError(f"sample {k} is outside 0 .. {self.n_samples} of scenario "
                             f"{self.scenario.name}")
        for k0, sig in signal_blocks(self.scenario, self.model_cfg):
            if k < k0 + len(sig["d1"]):
                return _Window.of(k0, sig), k - k0
        raise AssertionError("signal_blocks covers 0 .. n_samples")

    # --- state ---------------------------------------------------------------------------
    @property
    def k(self) -> int:
        return self._k

    @property
    def t_s(self) -> float:
        return self._k * self.dt_s

    @property
    def done(self) -> bool:
        return self._k >= self.n_samples

    @property
    def x1_c(self) -> float:
        return self._x1

    @property
    def x2_c(self) -> float:
        return self._x2

    @property
    def u_cmd_kg_s(self) -> float:
        """Valve command (clamped, rate-limited) over the previous interval."""
        return self._u_cmd

    @property
    def u_eff_kg_s(self) -> float:
        """Effective spray over the previous interval."""
        return self._u_eff

    @property
    def valve_position_kg_s(self) -> float:
        """The valve's own position over the previous interval, kg/s of range (the command
        itself with an ideal ``actuator``)."""
        return self._valve_mech.position_kg_s if self._valve_mech is not None else self._u_cmd

    @property
    def u_requested_kg_s(self) -> float:
        """Last value passed to :meth:`apply`, before clamp and rate limit."""
        return self._u_requested

    @property
    def setpoint_c(self) -> float:
        """x1 reference at the current sample."""
        w, i = self._point(min(self._k, self.n_samples))
        return w.setpoint[i]

    def initial_state(self) -> SteadyState:
        """Initial states and the valve command / effective spray the plant started with."""
        return self._initial

    def disturbances(self, k: int) -> Disturbances:
        """d1..d7 at sample k (0 <= k <= n_samples), drift included, as measured.

        At hand for the current sample and the one before (and the rest of the block),
        recomputed from the start of the scenario (O(k)) elsewhere; IndexError outside
        0 .. n_samples.
        """
        w, i = self._point(k)
        return Disturbances(w.d1[i], w.d2[i], w.d3[i], w.d4[i], w.d5[i], w.d6[i], w.d7[i])

    def phi_at(self, k: int) -> float:
        """Fault phi at sample k (access as :meth:`disturbances`)."""
        w, i = self._point(k)
        return w.phi[i]

    def leak_at(self, k: int) -> float:
        """Leak fraction of u_max at sample k (access as :meth:`disturbances`)."""
        w, i = self._point(k)
        return w.leak[i]

    def setpoint_at(self, k: int) -> float:
        """x1 reference at sample k, degC (access as :meth:`disturbances`)."""
        w, i = self._point(k)
        return w.setpoint[i]

    # --- per-sample contract -------------------------------------------------------------
    def measure(self) -> tuple[Measurement, Truth]:
        """Measurement and truth at the current sample k (idempotent within a sample).

        Also allowed once the run is done (k = n_samples): the closing sample, whose truth
        carries the effective spray of the last interval.
        """
        k = self._k
        if k > self.n_samples:
            raise RuntimeError(f"scenario {self.scenario.name} is finished "
                               f"({self.n_samples} samples)")
        t = k * self.dt_s
        w = self._w
        i = k - w.k0
        x1_sensed = self._x1 if self._thermowell is None else self._thermowell.reading_c
        x2_meas = (math.nan if self._x2_element is None
                   else self._x2_element.reading_c + w.x2_noise[i])
        x1_read = self._x1_transmitter.output_c(t, x1_sensed + w.noise[i])
        meas = Measurement(sample_index=k, t_s=t, dt_s=self.dt_s, x1_c=x1_read,
                           d=Disturbances(w.d1[i], w.d2[i], w.d3[i], w.d4[i], w.d5[i], w.d6[i],
                                          w.d7[i]),
                           u_cmd_kg_s=self._u_cmd, valve_pos_kg_s=self._u_eff + w.pos_noise[i],
                           valve_pos_valid=True, source=SOURCE_SIMULATOR,
                           setpoint_c=w.setpoint[i], x2_c=x2_meas)
        truth = Truth(sample_index=k, t_s=t, x1_c=self._x1, x2_c=self._x2, phi=w.phi[i],
                      leak_frac=w.leak[i], u_eff_kg_s=self._u_eff, x1_ref_c=w.setpoint[i])
        return meas, truth

    def apply(self, u_cmd_kg_s: float) -> None:
        """Valve (clamp, rate limit, fault, leak), then eq. 2 by RK4 from t_k to t_k+1; k += 1."""
        k = self._k
        if k >= self.n_samples:
            raise RuntimeError(f"scenario {self.scenario.name} is finished "
                               f"({self.n_samples} samples)")
        u = float(u_cmd_kg_s)
        if not math.isfinite(u):
            raise ValueError(f"valve command must be finite, got {u_cmd_kg_s!r} at sample {k}")
        v = self.valve
        step = v.rate_limit_kg_s2 * self.dt_s
        u_c = min(max(u, 0.0), v.u_max_kg_s)
        u_c = min(max(u_c, self._u_cmd - step), self._u_cmd + step)
        i = k - self._w.k0
        if i + 1 >= len(self._w.d1):         # point k + 1 is in the next block
            self._next_window()
            i = 0
        w = self._w
        pos = u_c if self._valve_mech is None else self._valve_mech.step(u_c)
        u_eff = valve_spray_kg_s(pos, w.phi[i], w.leak[i], v.u_max_kg_s)
        u_in = u_eff
        if self._spray_history is not None:
            hist = self._spray_history
            hist.append(u_eff)           # hist[-1 - m]: the spray of m intervals ago
            n, f = self._delay_n, self._delay_f
            u_in = (1.0 - f) * hist[-1 - n] + f * hist[-2 - n]
        p = self.params
        j = k + 1
        d1, d2, d3, d4, d5, d7 = w.d1, w.d2, w.d3, w.d4, w.d5, w.d7
        x1_start, x2_start = self._x1, self._x2
        if self._lumped is not None:
            assert self._lumped_y is not None
            self._lumped_y = self._lumped.step(
                self._lumped_y, u_in, self.disturbances(k), self.disturbances(j), self.dt_s,
                self.substeps)
            self._x1 = self._lumped.x1_c(self._lumped_y)
            self._x2 = float(self._lumped_y[0])
        else:
            self._x1, self._x2 = _rk4_foh(
                p.K1, p.K2, p.K3, p.m_in_kg, self._x1, self._x2, u_in,
                d1[i], d2[i], d3[i], d4[i], d5[i], d7[i],
                d1[i + 1], d2[i + 1], d3[i + 1], d4[i + 1], d5[i + 1], d7[i + 1],
                w.d6[i], self.dt_s, self.substeps)
        if self._thermowell is not None:
            self._thermowell.step(x1_start, self._x1)
        if self._x2_element is not None:
            self._x2_element.step(x2_start, self._x2)
        self._u_requested = u
        self._u_cmd = u_c
        self._u_eff = u_eff
        self._k = j

    # --- scenario design aid -------------------------------------------------------------
    def quasi_steady_demand(self) -> dict[str, np.ndarray]:
        """Per sample: spray that would hold the setpoint in steady state, and the command.

        ``u_eff_needed_kg_s`` from :func:`spray_for_setpoint_kg_s` (true, mismatched params,
        disturbances with drift); ``u_cmd_needed_kg_s`` = (u_eff_needed - leak u_max)/(1 - phi).
        """
        n = self.n_samples
        sig: dict[str, list[np.ndarray]] = {c: [] for c in _CHANNELS}
        for _, block in signal_blocks(self.scenario, self.model_cfg):
            for c in _CHANNELS:
                sig[c].append(block[c])
        cat = {c: np.concatenate(sig[c])[:n] for c in _CHANNELS}
        d = Disturbances(*(cat[f"d{i}"] for i in range(1, 8)))  # type: ignore[arg-type]
        sp, phi = cat["setpoint"], cat["phi"]
        leak_kg_s = cat["leak"] * self.valve.u_max_kg_s
        need = spray_for_setpoint_kg_s(self.params, sp, d)
        with np.errstate(divide="ignore"):
            cmd = np.where(phi < 1.0, (need - leak_kg_s) / np.maximum(1.0 - phi, 1e-300), np.inf)
        return {"t_s": np.arange(n) * self.dt_s, "u_eff_needed_kg_s": need,
                "u_cmd_needed_kg_s": cmd, "leak_kg_s": leak_kg_s}
