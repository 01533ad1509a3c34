"""Closed-loop metrics: pure functions of a :class:`~hrsg_core.trace.Trace` and its scenario.

Only samples with ``t_s >= scenario.warmup_s`` count; tracking metrics use the TRUE outlet
temperature ``x1_c``, error ``e = x1_c - x1_ref_c`` in degC (positive = too hot); integrals are
rectangle sums ``sum(f_k) * dt_s``. Undefined values are ``None`` in the metrics dict and
``null`` in metrics.json (never NaN), each with a reason string beside it (:data:`REASON_KEYS`).

Metric list (:func:`compute_metrics` keys): ``iae_c_s``, ``ise_c2_s``, ``max_abs_err_c``,
``frac_within_1c``, ``overshoot_c``, ``spray_kg``, ``valve_travel_kg_s``, ``phi_rmse``,
``phi_converge_s`` (+ ``phi_converge_status``, ``phi_converge_jumps``), ``phi_drift_closed``,
``x2_rmse_c``, ``wall_s``, ``rtf``; valve duty (:class:`hrsg_core.duty.CommandDuty`, needs
the valve's range and stroke rate: ``valve=``): ``valve_reversals``, ``valve_reversals_per_h``,
``valve_strokes_per_h``, ``frac_at_rate_limit``, ``valve_reversal_resolution_kg_s``;
oscillation of x1 (:class:`hrsg_core.duty.OscillationDetector`): ``x1_osc_index``,
``x1_oscillating``, ``x1_load_disturbances_per_h``. :class:`MetricsAccumulator` computes them
from chunks of rows (long runs, memory independent of duration); :func:`compute_metrics` is one
chunk. The conventions in full: docs/method-notes.md, "Run outputs, valid runs and long runs",
``hrsg_core/metrics.py``.
"""
from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from hrsg_core.duty import CommandDuty, OscillationDetector, ValveLike
from hrsg_core.trace import Trace

#: A step of phi larger than this is a "jump" (abrupt fault).
JUMP_THRESHOLD = 0.05
#: |phi_hat - phi| below this counts as converged.
CONVERGE_TOL = 0.05
#: Band of ``frac_within_1c``, degC.
BAND_C = 1.0
#: A command at or below this is "valve closed" for ``phi_drift_closed``, kg/s.
CLOSED_KG_S = 1e-9

DATA_LABEL = "synthetic (hrsg_plant_sim)"

@dataclass(frozen=True)
class Jump:
    """A step of the true fault at ``t_s`` from ``phi_before`` to ``phi_after``."""

    t_s: float
    phi_before: float
    phi_after: float

    @property
    def size(self) -> float:
        return abs(self.phi_after - self.phi_before)


class ScenarioLike(Protocol):
    """What the metrics read from a scenario (hrsg_plant_sim.scenario.Scenario satisfies it)."""

    @property
    def dt_s(self) -> float: ...

    @property
    def warmup_s(self) -> float: ...

    @property
    def converge_window_s(self) -> float: ...


def scenario_jumps(scenario: Any) -> list[Jump]:
    """The scenario's phi jumps larger than :data:`JUMP_THRESHOLD`, sorted by time.

    Reads ``scenario.phi_jumps()`` (hrsg_plant_sim.scenario: jumps of the PWL fault profile,
    objects with ``t_s``, ``before``, ``after``). A scenario-like object may instead carry a
    plain ``jumps`` sequence of :class:`Jump` or ``(t_s, before, after)`` tuples (tests).
    """
    lister = getattr(scenario, "phi_jumps", None)
    if callable(lister):
        raw: Any = lister(JUMP_THRESHOLD)
    else:
        raw = getattr(scenario, "jumps", None)
        if raw is None:
            raise TypeError(f"{type(scenario).__name__} lists no phi jumps (phi_jumps() or jumps)")
    out: list[Jump] = []
    for j in raw:
        if isinstance(j, Jump):
            jump = j
        elif isinstance(j, (tuple, list)):
            jump = Jump(float(j[0]), float(j[1]), float(j[2]))
        else:
            jump = Jump(float(j.t_s), float(j.before), float(j.after))
        if jump.size > JUMP_THRESHOLD:
            out.append(jump)
    out.sort(key=lambda jp: jp.t_s)
    return out


#: Reason key written beside each metric when its value is undefined (None / null).
REASON_KEYS: dict[str, str] = {
    "iae_c_s": "iae_reason", "ise_c2_s": "ise_reason", "max_abs_err_c": "max_abs_err_reason",
    "frac_within_1c": "frac_within_1c_reason", "overshoot_c": "overshoot_reason",
    "spray_kg": "spray_reason", "valve_travel_kg_s": "valve_travel_reason",
    "phi_rmse": "phi_rmse_reason", "phi_drift_closed": "phi_drift_closed_reason",
    "x2_rmse_c": "x2_rmse_reason", "rtf": "rtf_reason",
    "valve_reversals_per_h": "valve_reversals_reason",
    "valve_strokes_per_h": "valve_strokes_reason",
    "frac_at_rate_limit": "frac_at_rate_limit_reason",
    "x1_osc_index": "x1_osc_reason",
}

#: Trace columns each metric reads after warm-up (a NaN in one makes the metric undefined).
METRIC_INPUTS: dict[str, tuple[str, ...]] = {
    "iae_c_s": ("x1_c", "x1_ref_c"), "ise_c2_s": ("x1_c", "x1_ref_c"),
    "max_abs_err_c": ("x1_c", "x1_ref_c"), "frac_within_1c": ("x1_c", "x1_ref_c"),
    "overshoot_c": ("x1_c", "x1_ref_c"), "spray_kg": ("u_eff_kg_s",),
    "valve_travel_kg_s": ("u_cmd_kg_s",), "phi_rmse": ("phi_hat", "phi"),
    "phi_drift_closed": ("u_cmd_kg_s", "phi_hat"), "x2_rmse_c": ("x2_hat_c", "x2_c"),
    "valve_reversals_per_h": ("u_cmd_kg_s",), "valve_strokes_per_h": ("u_cmd_kg_s",),
    "frac_at_rate_limit": ("u_cmd_kg_s",), "x1_osc_index": ("x1_c", "x1_ref_c"),
}
_COUNTED = tuple(sorted({c for cols in METRIC_INPUTS.values() for c in cols}))


def _none_if_nan(value: float) -> float | None:
    return None if not math.isfinite(value) else float(value)


def _jump_excluded(t: np.ndarray, jumps: Sequence[Jump], window_s: float) -> np.ndarray:
    excl = np.zeros(t.shape, dtype=bool)
    for j in jumps:
        excl |= (t >= j.t_s) & (t < j.t_s + window_s)
    return excl


class _JumpTimer:
    """Convergence of one jump's segment [t_j, t_end), fed in time order (phi_converge_times)."""

    def __init__(self, jump: Jump, t_end: float) -> None:
        self.jump, self.t_end = jump, t_end
        self.first_t: float | None = None
        self.after_bad_t: float | None = None
        self.any_bad = False

    def update(self, t: np.ndarray, ok: np.ndarray) -> None:
        idx = np.flatnonzero((t >= self.jump.t_s) & (t < self.t_end))
        if idx.size == 0:
            return
        if self.first_t is None:
            self.first_t = float(t[idx[0]])
        bad = np.flatnonzero(~ok[idx])
        if bad.size:
            self.any_bad = True
            last = bad[-1]
            self.after_bad_t = None if last == idx.size - 1 else float(t[idx[last + 1]])
        elif self.any_bad and self.after_bad_t is None:
            self.after_bad_t = float(t[idx[0]])

    def result(self) -> dict[str, float | None]:
        j = self.jump
        conv: float | None
        if self.first_t is None:
            conv = None
        elif not self.any_bad:
            conv = self.first_t - j.t_s
        else:
            conv = None if self.after_bad_t is None else self.after_bad_t - j.t_s
        return {"t_s": j.t_s, "phi_before": j.phi_before, "phi_after": j.phi_after,
                "converge_s": conv}


class MetricsAccumulator:
    """Every metric of :func:`compute_metrics`, fed the trace in consecutive chunks of rows.

    :meth:`update` takes chunks in time order (a :class:`Trace` each; the first sample of a
    chunk follows the last of the one before); :meth:`result` returns the metrics dict. One
    chunk gives exactly :func:`compute_metrics`; several chunks give the same values up to the
    order of floating-point summation in the integrals and RMS values. Memory does not grow
    with the number of rows.
    """

    def __init__(self, scenario: ScenarioLike, jumps: Sequence[Jump] | None = None,
                 valve: ValveLike | None = None) -> None:
        self.scenario = scenario
        self.valve = valve
        self._duty = (CommandDuty(valve.u_max_kg_s, scenario.dt_s, valve.rate_limit_kg_s2)
                      if valve is not None else None)
        self._osc = OscillationDetector(scenario.dt_s)
        self.jumps = list(scenario_jumps(scenario) if jumps is None else jumps)
        self.n_rows = 0
        self.n_after = 0
        self._iae = self._ise = self._spray = self._travel = self._phi_sq = self._x2_sq = 0.0
        self._max_abs = self._max_e = -math.inf
        self._within = self._n_phi = self._n_u = 0
        self._u_last: float | None = None
        self._nan = dict.fromkeys(_COUNTED, 0)
        self._timers = [_JumpTimer(j, self.jumps[i + 1].t_s if i + 1 < len(self.jumps)
                                   else math.inf) for i, j in enumerate(self.jumps)]
        self._any_closed = False
        self._drift = 0.0
        self._run: tuple[float, float] | None = None     # open closed-valve run: (ph_a, worst)

    def update(self, trace: Trace) -> MetricsAccumulator:
        """Add the next chunk of rows; returns self."""
        sc = self.scenario
        t = trace["t_s"]
        w = t >= sc.warmup_s
        self.n_rows += len(t)
        for c in _COUNTED:
            self._nan[c] += int(np.count_nonzero(np.isnan(trace[c][w])))
        e = (trace["x1_c"] - trace["x1_ref_c"])[w]
        self.n_after += e.size
        self._osc.update(e)
        self._iae += np.sum(np.abs(e))
        self._ise += np.sum(e * e)
        if e.size:
            self._max_abs = np.maximum(self._max_abs, np.max(np.abs(e)))
            self._max_e = np.maximum(self._max_e, np.max(e))
            self._within += int(np.count_nonzero(np.abs(e) <= BAND_C))
        self._spray += np.nansum(trace["u_eff_kg_s"][w])
        u = trace["u_cmd_kg_s"][w]
        if self._duty is not None:
            self._duty.update(u)
        if u.size:
            ext = u if self._u_last is None else np.concatenate(([self._u_last], u))
            if ext.size > 1:
                self._travel += np.sum(np.abs(np.diff(ext)))
            self._u_last = float(u[-1])
            self._n_u += u.size
        m = w & ~_jump_excluded(t, self.jumps, sc.converge_window_s)
        d = trace["phi_hat"][m] - trace["phi"][m]
        self._phi_sq += np.sum(d * d)
        self._n_phi += int(np.count_nonzero(m))
        d2 = trace["x2_hat_c"][w] - trace["x2_c"][w]
        self._x2_sq += np.sum(d2 * d2)
        ok = np.abs(trace["phi_hat"] - trace["phi"]) < CONVERGE_TOL  # NaN -> False
        for timer in self._timers:
            timer.update(t, ok)
        self._update_drift((trace["u_cmd_kg_s"] <= CLOSED_KG_S) & w, trace["phi_hat"])
        return self

    def _close_run(self, worst_of_run: float) -> None:
        self._drift = max(self._drift, float(worst_of_run))
        self._run = None

    def _update_drift(self, closed: np.ndarray, ph: np.ndarray) -> None:
        """phi_drift_closed: runs of closed samples a..b, drift over a..b+1 (across chunks)."""
        n = len(ph)
        start = 0
        if self._run is not None:
            ph_a, worst = self._run
            opened = np.flatnonzero(~closed)
            stop = int(opened[0]) + 1 if opened.size else n
            if stop:
                worst = np.maximum(worst, np.max(np.abs(ph[:stop] - ph_a)))
            if not opened.size:
                self._run = (ph_a, worst)
                return
            self._close_run(worst)
            start = stop - 1
        sub = closed[start:]
        if not np.any(sub):
            return
        self._any_closed = True
        edges = np.diff(np.concatenate(([0], sub.astype(np.int8), [0])))
        starts, stops = np.flatnonzero(edges == 1) + start, np.flatnonzero(edges == -1) + start
        for a, b_excl in zip(starts, stops):
            seg_worst = np.max(np.abs(ph[a:min(b_excl + 1, n)] - ph[a]))
            if b_excl < n:
                self._close_run(seg_worst)
            else:
                self._run = (float(ph[a]), seg_worst)

    def converge_times(self) -> list[dict[str, float | None]]:
        """Per jump: the :func:`phi_converge_times` entries of the rows fed so far."""
        return [timer.result() for timer in self._timers]

    def result(self, wall_s: float | None = None) -> dict[str, Any]:
        """The metrics dict (None for undefined values, each with its reason key)."""
        dt = self.scenario.dt_s
        if self._run is not None:
            self._close_run(self._run[1])
        any_after = self.n_after > 0
        per = self.converge_times()
        conv: float | None
        if not per:
            conv, status = None, "no_jump"
        elif any(p["converge_s"] is None for p in per):
            conv, status = None, "not_converged"
        else:
            conv = float(max(p["converge_s"] for p in per if p["converge_s"] is not None))
            status = "converged"
        wall_ok = wall_s is not None and wall_s > 0
        out: dict[str, Any] = {
            "iae_c_s": _none_if_nan(float(self._iae * dt)),
            "ise_c2_s": _none_if_nan(float(self._ise * dt)),
            "max_abs_err_c": _none_if_nan(float(self._max_abs)) if any_after else None,
            "frac_within_1c": self._within / self.n_after if any_after else None,
            "overshoot_c": _none_if_nan(max(float(self._max_e), 0.0)) if any_after else None,
            "spray_kg": _none_if_nan(float(self._spray * dt)),
            "valve_travel_kg_s": _none_if_nan(float(self._travel)) if self._n_u > 1 else 0.0,
            "phi_rmse": (_none_if_nan(float(np.sqrt(self._phi_sq / self._n_phi)))
                         if self._n_phi else None),
            "phi_converge_s": conv,
            "phi_converge_status": status,
            "phi_converge_jumps": per,
            "phi_drift_closed": _none_if_nan(self._drift) if self._any_closed else None,
            "x2_rmse_c": (_none_if_nan(float(np.sqrt(self._x2_sq / self.n_after)))
                          if any_after else None),
            "wall_s": None if wall_s is None else float(wall_s),
            "rtf": float(self.n_rows * dt / wall_s) if wall_ok and wall_s is not None else None,
        }
        out.update(self._duty_result())
        out.update(self._osc.result() if self._nan["x1_c"] + self._nan["x1_ref_c"] == 0
                   else {"x1_osc_index": None, "x1_oscillating": None,
                         "x1_load_disturbances_per_h": None})
        for key, reason_key in REASON_KEYS.items():
            if out[key] is None:
                out[reason_key] = self._reason(key, wall_s)
        return out

    def _duty_result(self) -> dict[str, Any]:
        none: dict[str, Any] = {"valve_reversals": None, "valve_reversals_per_h": None,
                                "valve_strokes_per_h": None, "frac_at_rate_limit": None,
                                "valve_reversal_resolution_kg_s": None}
        if self._duty is None or self._nan["u_cmd_kg_s"]:
            return none
        return self._duty.result()

    def _reason(self, key: str, wall_s: float | None) -> str:
        if key in ("valve_reversals_per_h", "valve_strokes_per_h",
                   "frac_at_rate_limit") and self.valve is None:
            return "no valve range given to the metrics (valve=)"
        if key == "rtf":
            return "no wall time measured" if wall_s is None else f"wall time {wall_s} s is not > 0"
        if self.n_after == 0:
            return (f"no sample after warm-up ({self.n_rows} samples, warm-up "
                    f"{self.scenario.warmup_s:g} s)")
        for col in METRIC_INPUTS[key]:
            if self._nan[col]:
                return (f"{col} has no value at {self._nan[col]} of {self.n_after} samples "
                        "after warm-up")
        if key == "phi_drift_closed":
            return "the valve was never commanded closed after warm-up"
        if key == "phi_rmse":
            return "no sample after warm-up outside the convergence windows of the jumps"
        if key in ("valve_reversals_per_h", "valve_strokes_per_h", "frac_at_rate_limit"):
            return "fewer than two commands after warm-up"
        return "not finite"


def _single(trace: Trace, scenario: ScenarioLike,
            jumps: Sequence[Jump] | None = None) -> dict[str, Any]:
    return MetricsAccumulator(scenario, jumps).update(trace).result()


def iae_c_s(trace: Trace, scenario: ScenarioLike) -> float | None:
    """Integral of |x1 - x1_ref| after warm-up, degC*s."""
    return _single(trace, scenario)["iae_c_s"]


def ise_c2_s(trace: Trace, scenario: ScenarioLike) -> float | None:
    """Integral of (x1 - x1_ref)^2 after warm-up, degC^2*s."""
    return _single(trace, scenario)["ise_c2_s"]


def max_abs_err_c(trace: Trace, scenario: ScenarioLike) -> float | None:
    """max |x1 - x1_ref| after warm-up, degC (None if no sample after warm-up)."""
    return _single(trace, scenario)["max_abs_err_c"]


def frac_within_1c(trace: Trace, scenario: ScenarioLike) -> float | None:
    """Fraction of samples after warm-up with |x1 - x1_ref| <= 1 degC (band edge included)."""
    return _single(trace, scenario)["frac_within_1c"]


def overshoot_c(trace: Trace, scenario: ScenarioLike) -> float | None:
    """Overshoot above the setpoint: max(x1 - x1_ref) over t >= warm-up, floored at 0, degC.

    Spray can only cool, so "overshoot" is the worst excursion ABOVE the reference; a run that
    stays at or below the setpoint has overshoot 0 (undershoot shows in ``max_abs_err_c``).
    """
    return _single(trace, scenario)["overshoot_c"]


def spray_kg(trace: Trace, scenario: ScenarioLike) -> float | None:
    """Spray water that entered the steam after warm-up: sum of u_eff * dt, kg.

    Row k's ``u_eff_kg_s`` covers [t_k, t_{k+1}); a NaN (last row without closing truth) is
    skipped, so the sum then covers warm-up .. t_last.
    """
    return _single(trace, scenario)["spray_kg"]


def valve_travel_kg_s(trace: Trace, scenario: ScenarioLike) -> float | None:
    """Total variation of the command after warm-up: sum |u_cmd_k - u_cmd_{k-1}|, kg/s.

    Both samples of a difference lie after warm-up (the step into the window is not counted).
    """
    return _single(trace, scenario)["valve_travel_kg_s"]


def phi_rmse(trace: Trace, scenario: ScenarioLike,
             jumps: Sequence[Jump] | None = None) -> float | None:
    """RMS of phi_hat - phi after warm-up, leaving out [t_j, t_j + converge_window_s) of each jump.

    Only jumps (> 0.05) are left out; ramps and oscillations always count. NaN phi_hat
    propagates (a NaN estimate makes the RMSE undefined -> None). None if no sample is left.
    """
    return _single(trace, scenario, jumps)["phi_rmse"]


def phi_converge_times(trace: Trace, scenario: ScenarioLike,
                       jumps: Sequence[Jump] | None = None) -> list[dict[str, float | None]]:
    """Per jump: time from the jump until |phi_hat - phi| < 0.05 holds until the next jump.

    The segment of jump j is the samples with t_j <= t < t_{j+1} (or the end of the run). The
    convergence instant is the first sample after which every sample of the segment is within
    tolerance; ``converge_s`` = that sample's time - t_j, or None when the segment's last
    sample is still out of tolerance (never converged) or the segment is empty. NaN estimates
    count as out of tolerance. Warm-up does not apply (a jump during warm-up is still timed).
    """
    return MetricsAccumulator(scenario, jumps).update(trace).converge_times()


def phi_converge_s(trace: Trace, scenario: ScenarioLike,
                   jumps: Sequence[Jump] | None = None) -> tuple[float | None, str]:
    """Worst-case convergence time over the jumps and a status.

    Returns ``(max converge_s, "converged")``, ``(None, "not_converged")`` if any jump never
    converged, or ``(None, "no_jump")`` if the scenario has no jump larger than 0.05.
    """
    m = _single(trace, scenario, jumps)
    return m["phi_converge_s"], m["phi_converge_status"]


def phi_drift_closed(trace: Trace, scenario: ScenarioLike) -> float | None:
    """Largest drift of phi_hat while the valve is commanded closed, after warm-up.

    For each maximal run of samples a..b (t >= warm-up) with u_cmd <= 1e-9 kg/s, the drift is
    max |phi_hat_k - phi_hat_a| for k = a .. b+1 (sample b+1 is the first estimate that has
    seen the whole closed interval). Returns the maximum over runs (a run with a NaN estimate
    is left out), None if the valve never closed after warm-up.
    """
    return _single(trace, scenario)["phi_drift_closed"]


def x2_rmse_c(trace: Trace, scenario: ScenarioLike) -> float | None:
    """RMS of x2_hat - x2 after warm-up, degC (the unmeasured state's estimation error)."""
    return _single(trace, scenario)["x2_rmse_c"]


def rtf(trace: Trace, scenario: ScenarioLike, wall_s: float | None) -> float | None:
    """Real-time factor: simulated seconds (n_samples * dt_s) per wall-clock second."""
    return MetricsAccumulator(scenario, []).update(trace).result(wall_s)["rtf"]


def compute_metrics(trace: Trace, scenario: ScenarioLike, wall_s: float | None = None,
                    valve: ValveLike | None = None) -> dict[str, Any]:
    """All metrics of one run as a JSON-ready dict: None for an undefined value, with the
    reason beside it under :data:`REASON_KEYS` (:class:`MetricsAccumulator`, one chunk).
    ``valve``: range and stroke rate for the duty metrics (None: they are null, with reason)."""
    return MetricsAccumulator(scenario, valve=valve).update(trace).result(wall_s)


def run_validity(n_samples: int, late_ticks: int, commands: int, *, max_late_tick_share: float,
                 max_missed_command_share: float) -> tuple[bool, str | None]:
    """``(valid, invalid_reason)`` of a graph run from the plant's counters.

    Invalid when late ticks exceed ``max_late_tick_share`` of the samples, or samples without a
    command at the plant (``n_samples - commands``) exceed ``max_missed_command_share``.
    """
    n = max(int(n_samples), 1)
    missed = max(int(n_samples) - int(commands), 0)
    problems = []
    if late_ticks / n > max_late_tick_share:
        problems.append(f"{late_ticks} of {n_samples} ticks late ({100 * late_ticks / n:.1f} %, "
                        f"allowed {100 * max_late_tick_share:g} %)")
    if missed / n > max_missed_command_share:
        problems.append(f"the plant got {commands} commands for {n_samples} samples ("
                        f"{100 * missed / n:.1f} % missed, allowed "
                        f"{100 * max_missed_command_share:g} %)")
    return (not problems, "; ".join(problems) or None)


def json_safe(value: Any) -> Any:
    """Recursively replace NaN/inf floats by None and numpy scalars by Python numbers."""
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else None
    return value


def write_metrics_json(doc: Mapping[str, Any], path: str | Path) -> Path:
    """Write a metrics document; NaN/inf become null (strict JSON, ``allow_nan=False``)."""
    path = Path(path)
    path.write_text(json.dumps(json_safe(doc), indent=2, allow_nan=False) + "\n")
    return path


def scenario_name(scenario: Any) -> str:
    """The scenario's name (``scenario.name``, else the stem of ``scenario.source``)."""
    name = getattr(scenario, "name", None)
    if name:
        return str(name)
    source = getattr(scenario, "source", None)
    return Path(str(source)).stem if source else "unnamed"


def metrics_document(metrics: Mapping[str, Any], scenario: Any, controller: str,
                     formulation: str, *, valid: bool = True,
                     invalid_reason: str | None = None) -> dict[str, Any]:
    """The metrics.json document: run identification, then the metrics, in ONE flat mapping.

    Keys: ``data`` (always "synthetic (hrsg_plant_sim)"), ``scenario``, ``scenario_source``,
    ``overrides`` (the ``--set`` strings applied), ``controller``, ``formulation``, ``seed``,
    ``dt_s``, ``duration_s``, ``n_samples``,
    ``warmup_s``, ``converge_window_s``, ``valid`` (False: the run does not measure what it
    should, see :func:`run_validity`) and ``invalid_reason`` (None when valid), then every key
    of :func:`compute_metrics` (flat, so ``hrsg_bringup.compare`` and the report read
    ``doc["iae_c_s"]`` directly).
    """
    doc: dict[str, Any] = {
        "data": DATA_LABEL,
        "scenario": scenario_name(scenario),
        "scenario_source": str(getattr(scenario, "source", "")),
        "overrides": list(getattr(scenario, "overrides", ()) or ()),
        "controller": controller,
        "formulation": formulation,
        "seed": getattr(scenario, "seed", None),
        "dt_s": float(scenario.dt_s),
        "duration_s": float(getattr(scenario, "duration_s", math.nan)),
        "n_samples": int(getattr(scenario, "n_samples", 0)),
        "warmup_s": float(scenario.warmup_s),
        "converge_window_s": float(scenario.converge_window_s),
        "valid": bool(valid),
        "invalid_reason": invalid_reason,
    }
    clash = set(doc) & set(metrics)
    if clash:
        raise ValueError(f"metric names clash with run identification keys: {sorted(clash)}")
    doc.update(metrics)
    return doc
