"""Closed-loop metrics: pure functions of a :class:`~hrsg_core.trace.Trace` and its scenario.

Conventions (all metrics):

* Only samples with ``t_s >= scenario.warmup_s`` count ("after warm-up").
* Tracking metrics use the TRUE outlet temperature ``x1_c`` (not the noisy ``x1_meas_c``):
  the error is ``e = x1_c - x1_ref_c`` in degC (positive = too hot).
* Integrals are rectangle sums over samples, ``sum(f_k) * dt_s``: row k stands for the
  interval [t_k, t_{k+1}) (this is exact for ``spray_kg``, whose row-k value is the spray over
  that interval, see :mod:`hrsg_core.trace`).
* A *jump* is a step of the true fault ``phi`` larger than :data:`JUMP_THRESHOLD` (0.05) as
  listed by the scenario's fault profile (ramps and oscillations are not jumps, however steep).
  ``phi_rmse`` leaves out the ``scenario.converge_window_s`` after each jump and nothing else.
* Undefined values are ``None`` in the metrics dict and ``null`` in metrics.json (never NaN):
  e.g. ``phi_converge_s`` is ``null`` with ``phi_converge_status = "no_jump"`` when the
  scenario has no jump, and ``null`` with ``"not_converged"`` when some jump's estimate never
  settled within :data:`CONVERGE_TOL` (0.05) before the next jump / the end of the run.

Metric list (:func:`compute_metrics` keys): ``iae_c_s``, ``ise_c2_s``, ``max_abs_err_c``,
``frac_within_1c``, ``overshoot_c``, ``spray_kg``, ``valve_travel_kg_s``, ``phi_rmse``,
``phi_converge_s`` (+ ``phi_converge_status``, ``phi_converge_jumps``), ``phi_drift_closed``,
``x2_rmse_c``, ``wall_s``, ``rtf``.
"""
from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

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

    dt_s: float
    warmup_s: float
    converge_window_s: float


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


def _after_warmup(trace: Trace, scenario: ScenarioLike) -> np.ndarray:
    return trace["t_s"] >= scenario.warmup_s


def _err(trace: Trace, scenario: ScenarioLike) -> np.ndarray:
    m = _after_warmup(trace, scenario)
    return (trace["x1_c"] - trace["x1_ref_c"])[m]


def _none_if_nan(value: float) -> float | None:
    return None if not math.isfinite(value) else float(value)


def iae_c_s(trace: Trace, scenario: ScenarioLike) -> float:
    """Integral of |x1 - x1_ref| after warm-up, degC*s."""
    return float(np.sum(np.abs(_err(trace, scenario))) * scenario.dt_s)


def ise_c2_s(trace: Trace, scenario: ScenarioLike) -> float:
    """Integral of (x1 - x1_ref)^2 after warm-up, degC^2*s."""
    e = _err(trace, scenario)
    return float(np.sum(e * e) * scenario.dt_s)


def max_abs_err_c(trace: Trace, scenario: ScenarioLike) -> float | None:
    """max |x1 - x1_ref| after warm-up, degC (None if no sample after warm-up)."""
    e = _err(trace, scenario)
    return float(np.max(np.abs(e))) if e.size else None


def frac_within_1c(trace: Trace, scenario: ScenarioLike) -> float | None:
    """Fraction of samples after warm-up with |x1 - x1_ref| <= 1 degC (band edge included)."""
    e = _err(trace, scenario)
    return float(np.mean(np.abs(e) <= BAND_C)) if e.size else None


def overshoot_c(trace: Trace, scenario: ScenarioLike) -> float | None:
    """Overshoot above the setpoint: max(x1 - x1_ref) over t >= warm-up, floored at 0, degC.

    Spray can only cool, so "overshoot" is the worst excursion ABOVE the reference; a run that
    stays at or below the setpoint has overshoot 0 (undershoot shows in ``max_abs_err_c``).
    """
    e = _err(trace, scenario)
    return max(float(np.max(e)), 0.0) if e.size else None


def spray_kg(trace: Trace, scenario: ScenarioLike) -> float:
    """Spray water that entered the steam after warm-up: sum of u_eff * dt, kg.

    Row k's ``u_eff_kg_s`` covers [t_k, t_{k+1}); a NaN (last row without closing truth) is
    skipped, so the sum then covers warm-up .. t_last.
    """
    m = _after_warmup(trace, scenario)
    return float(np.nansum(trace["u_eff_kg_s"][m]) * scenario.dt_s)


def valve_travel_kg_s(trace: Trace, scenario: ScenarioLike) -> float:
    """Total variation of the command after warm-up: sum |u_cmd_k - u_cmd_{k-1}|, kg/s.

    Both samples of a difference lie after warm-up (the step into the window is not counted).
    """
    u = trace["u_cmd_kg_s"][_after_warmup(trace, scenario)]
    return float(np.sum(np.abs(np.diff(u)))) if u.size > 1 else 0.0


def _jump_excluded(t: np.ndarray, jumps: Sequence[Jump], window_s: float) -> np.ndarray:
    excl = np.zeros(t.shape, dtype=bool)
    for j in jumps:
        excl |= (t >= j.t_s) & (t < j.t_s + window_s)
    return excl


def phi_rmse(trace: Trace, scenario: ScenarioLike, jumps: Sequence[Jump] | None = None) -> float | None:
    """RMS of phi_hat - phi after warm-up, leaving out [t_j, t_j + converge_window_s) of each jump.

    Only jumps (> 0.05) are left out; ramps and oscillations always count. NaN phi_hat
    propagates (a NaN estimate makes the RMSE undefined -> None). None if no sample is left.
    """
    jumps = scenario_jumps(scenario) if jumps is None else jumps
    t = trace["t_s"]
    m = (t >= scenario.warmup_s) & ~_jump_excluded(t, jumps, scenario.converge_window_s)
    if not np.any(m):
        return None
    d = trace["phi_hat"][m] - trace["phi"][m]
    return _none_if_nan(float(np.sqrt(np.mean(d * d))))


def phi_converge_times(trace: Trace, scenario: ScenarioLike,
                       jumps: Sequence[Jump] | None = None) -> list[dict[str, float | None]]:
    """Per jump: time from the jump until |phi_hat - phi| < 0.05 holds until the next jump.

    The segment of jump j is the samples with t_j <= t < t_{j+1} (or the end of the run). The
    convergence instant is the first sample after which every sample of the segment is within
    tolerance; ``converge_s`` = that sample's time - t_j, or None when the segment's last
    sample is still out of tolerance (never converged) or the segment is empty. NaN estimates
    count as out of tolerance. Warm-up does not apply (a jump during warm-up is still timed).
    """
    jumps = scenario_jumps(scenario) if jumps is None else jumps
    t = trace["t_s"]
    ok = np.abs(trace["phi_hat"] - trace["phi"]) < CONVERGE_TOL  # NaN -> False
    out: list[dict[str, float | None]] = []
    for i, j in enumerate(jumps):
        end = jumps[i + 1].t_s if i + 1 < len(jumps) else math.inf
        idx = np.flatnonzero((t >= j.t_s) & (t < end))
        conv: float | None
        if idx.size == 0:
            conv = None
        else:
            bad = np.flatnonzero(~ok[idx])
            if bad.size == 0:
                conv = float(t[idx[0]] - j.t_s)
            elif bad[-1] == idx.size - 1:
                conv = None
            else:
                conv = float(t[idx[bad[-1] + 1]] - j.t_s)
        out.append({"t_s": j.t_s, "phi_before": j.phi_before, "phi_after": j.phi_after,
                    "converge_s": conv})
    return out


def phi_converge_s(trace: Trace, scenario: ScenarioLike,
                   jumps: Sequence[Jump] | None = None) -> tuple[float | None, str]:
    """Worst-case convergence time over the jumps and a status.

    Returns ``(max converge_s, "converged")``, ``(None, "not_converged")`` if any jump never
    converged, or ``(None, "no_jump")`` if the scenario has no jump larger than 0.05.
    """
    per = phi_converge_times(trace, scenario, jumps)
    if not per:
        return None, "no_jump"
    times = [p["converge_s"] for p in per]
    if any(v is None for v in times):
        return None, "not_converged"
    return float(max(v for v in times if v is not None)), "converged"


def phi_drift_closed(trace: Trace, scenario: ScenarioLike) -> float | None:
    """Largest drift of phi_hat while the valve is commanded closed, after warm-up.

    For each maximal run of samples a..b (t >= warm-up) with u_cmd <= 1e-9 kg/s, the drift is
    max |phi_hat_k - phi_hat_a| for k = a .. b+1 (sample b+1 is the first estimate that has
    seen the whole closed interval). Returns the maximum over runs, None if the valve never
    closed after warm-up. phi is unobservable then, so the estimate should hold.
    """
    t = trace["t_s"]
    closed = (trace["u_cmd_kg_s"] <= CLOSED_KG_S) & (t >= scenario.warmup_s)
    if not np.any(closed):
        return None
    ph = trace["phi_hat"]
    n = len(ph)
    edges = np.diff(np.concatenate(([0], closed.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)  # exclusive
    worst = 0.0
    for a, b_excl in zip(starts, stops):
        seg = ph[a:min(b_excl + 1, n)]
        worst = max(worst, float(np.max(np.abs(seg - ph[a]))))
    return _none_if_nan(worst)


def x2_rmse_c(trace: Trace, scenario: ScenarioLike) -> float | None:
    """RMS of x2_hat - x2 after warm-up, degC (the unmeasured state's estimation error)."""
    m = _after_warmup(trace, scenario)
    if not np.any(m):
        return None
    d = trace["x2_hat_c"][m] - trace["x2_c"][m]
    return _none_if_nan(float(np.sqrt(np.mean(d * d))))


def rtf(trace: Trace, scenario: ScenarioLike, wall_s: float | None) -> float | None:
    """Real-time factor: simulated seconds (n_samples * dt_s) per wall-clock second."""
    if wall_s is None or not wall_s > 0:
        return None
    return float(len(trace) * scenario.dt_s / wall_s)


def compute_metrics(trace: Trace, scenario: ScenarioLike, wall_s: float | None = None) -> dict[str, Any]:
    """All metrics of one run as a JSON-ready dict (None for undefined values)."""
    jumps = scenario_jumps(scenario)
    conv, status = phi_converge_s(trace, scenario, jumps)
    return {
        "iae_c_s": iae_c_s(trace, scenario),
        "ise_c2_s": ise_c2_s(trace, scenario),
        "max_abs_err_c": max_abs_err_c(trace, scenario),
        "frac_within_1c": frac_within_1c(trace, scenario),
        "overshoot_c": overshoot_c(trace, scenario),
        "spray_kg": spray_kg(trace, scenario),
        "valve_travel_kg_s": valve_travel_kg_s(trace, scenario),
        "phi_rmse": phi_rmse(trace, scenario, jumps),
        "phi_converge_s": conv,
        "phi_converge_status": status,
        "phi_converge_jumps": phi_converge_times(trace, scenario, jumps),
        "phi_drift_closed": phi_drift_closed(trace, scenario),
        "x2_rmse_c": x2_rmse_c(trace, scenario),
        "wall_s": None if wall_s is None else float(wall_s),
        "rtf": rtf(trace, scenario, wall_s),
    }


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


def read_metrics_json(path: str | Path) -> dict[str, Any]:
    return json.loads(Path(path).read_text())


def scenario_name(scenario: Any) -> str:
    """The scenario's name (``scenario.name``, else the stem of ``scenario.source``)."""
    name = getattr(scenario, "name", None)
    if name:
        return str(name)
    source = getattr(scenario, "source", None)
    return Path(str(source)).stem if source else "unnamed"


def metrics_document(metrics: Mapping[str, Any], scenario: Any, controller: str,
                     formulation: str) -> dict[str, Any]:
    """The metrics.json document: run identification, then the metrics, in ONE flat mapping.

    Keys: ``data`` (always "synthetic (hrsg_plant_sim)"), ``scenario``, ``scenario_source``,
    ``overrides`` (the ``--set`` strings applied), ``controller``, ``formulation``, ``seed``, ``dt_s``, ``duration_s``, ``n_samples``,
    ``warmup_s``, ``converge_window_s``, then every key of :func:`compute_metrics`
    (flat, so ``hrsg_bringup.compare`` and the report read ``doc["iae_c_s"]`` directly).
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
    }
    clash = set(doc) & set(metrics)
    if clash:
        raise ValueError(f"metric names clash with run identification keys: {sorted(clash)}")
    doc.update(metrics)
    return doc
