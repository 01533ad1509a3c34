"""Node health from counters: a pure, rclpy-free builder of diagnostic reports.

A node shell collects its counters (validator rejections by reason, input age, learning state,
fallback, restores, respawns) into :class:`HealthInputs` and calls :func:`build_health_report`
at its diagnostics rate; :func:`hrsg_ros.diagnostics.to_diagnostic_status` turns the
:class:`HealthReport` into a ``diagnostic_msgs/DiagnosticStatus`` for ``/diagnostics``.

Levels (same numbers as ``diagnostic_msgs/DiagnosticStatus``): OK = 0, WARN = 1, ERROR = 2.
Rules, each contributing a message part; the report's level is the worst:

* ERROR: input stale (``input_age_s > stale_after_s``); no input ever received within the
  startup grace (``input_age_s`` infinite and ``running_s > startup_grace_s``);
  ``consecutive_restores >= max_consecutive_restores`` (the estimator keeps diverging);
  a respawn count at or above ``max_respawns``.
* WARN: samples rejected since the last report; the fallback controller engaged; a restore since
  the last report; any respawn; learning inactive for longer than ``learning_idle_warn_s``
  (only when the node learns, i.e. ``learning_active`` is not None).

Counter deltas ("since the last report") come from :func:`counter_delta` on two snapshots, so
the builder itself stays a pure function of its inputs.
"""
from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


class Level(enum.IntEnum):
    """Diagnostic level, numerically equal to diagnostic_msgs/DiagnosticStatus.{OK,WARN,ERROR}."""

    OK = 0
    WARN = 1
    ERROR = 2


@dataclass(frozen=True)
class HealthReport:
    """One node's health: level, one-line message, key/value details (all strings)."""

    level: Level
    message: str
    values: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class HealthThresholds:
    """When counters turn into WARN / ERROR (see the module docstring)."""

    max_consecutive_restores: int = 5
    max_respawns: int = 3
    learning_idle_warn_s: float = math.inf


@dataclass(frozen=True)
class HealthInputs:
    """What a node knows about itself at report time.

    ``rejected_by_reason``: cumulative validator rejections per reason code;
    ``rejected_since_last``: rejections since the previous report (see :func:`counter_delta`);
    ``input_age_s``: seconds since the last accepted input (inf: never); ``stale_after_s``: the
    staleness limit (None: unknown yet, e.g. before the first sample; then only the startup grace
    applies with ``startup_grace_s``); ``running_s``: seconds since the node's clock began
    running (its first report; on sim time, the first ``/clock``: a node that waited for the
    graph to start is not late for its input);
    ``learning_active``: the PINN's gate state (None for nodes that do not learn) and
    ``learning_idle_s`` how long it has been closed; ``fallback_engaged`` / ``degraded_reason``:
    the SafeController's state (None for other nodes); ``restores`` (cumulative),
    ``restores_since_last``, ``consecutive_restores``: the PINN guard's counters;
    ``respawn_count``: how often the orchestrator restarted this node; ``extra``: further
    key/values to publish verbatim.
    """

    rejected_by_reason: Mapping[str, int] = field(default_factory=dict)
    rejected_since_last: int = 0
    input_age_s: float = math.inf
    stale_after_s: float | None = None
    running_s: float = 0.0
    startup_grace_s: float = 10.0
    learning_active: bool | None = None
    learning_idle_s: float = 0.0
    fallback_engaged: bool | None = None
    degraded_reason: str = ""
    restores: int = 0
    restores_since_last: int = 0
    consecutive_restores: int = 0
    respawn_count: int = 0
    extra: Mapping[str, str] = field(default_factory=dict)


def counter_delta(previous: Mapping[str, int] | None, current: Mapping[str, int]) -> dict[str, int]:
    """Per-key increase from ``previous`` to ``current`` (a counter reset counts as its new
    value)."""
    prev = previous or {}
    out: dict[str, int] = {}
    for key, value in current.items():
        before = prev.get(key, 0)
        out[key] = value - before if value >= before else value
    return out


def _fmt(value: float) -> str:
    if math.isinf(value):
        return "inf"
    if math.isnan(value):
        return "nan"
    return f"{value:.3f}"


def build_health_report(inputs: HealthInputs,
                        thresholds: HealthThresholds = HealthThresholds()) -> HealthReport:
    """The :class:`HealthReport` for ``inputs`` (rules in the module docstring). Pure."""
    level = Level.OK
    parts: list[str] = []

    def raise_to(new: Level, text: str) -> None:
        nonlocal level
        level = max(level, new)
        parts.append(text)

    age = inputs.input_age_s
    if inputs.stale_after_s is not None and not (age <= inputs.stale_after_s):
        if math.isinf(age):
            raise_to(Level.ERROR, "no input received")
        else:
            raise_to(Level.ERROR, f"input stale ({_fmt(age)} s > {_fmt(inputs.stale_after_s)} s)")
    elif (inputs.stale_after_s is None and math.isinf(age)
          and inputs.running_s > inputs.startup_grace_s):
        raise_to(Level.ERROR, f"no input received in {_fmt(inputs.running_s)} s")
    if inputs.consecutive_restores >= thresholds.max_consecutive_restores:
        raise_to(Level.ERROR,
                 f"estimator diverging ({inputs.consecutive_restores} restores in a row)")
    elif inputs.restores_since_last > 0:
        raise_to(Level.WARN, f"{inputs.restores_since_last} estimator restore(s)")
    if inputs.respawn_count >= thresholds.max_respawns:
        raise_to(Level.ERROR, f"respawned {inputs.respawn_count} times")
    elif inputs.respawn_count > 0:
        raise_to(Level.WARN, f"respawned {inputs.respawn_count} time(s)")
    if inputs.rejected_since_last > 0:
        raise_to(Level.WARN, f"{inputs.rejected_since_last} input sample(s) rejected")
    if inputs.fallback_engaged:
        raise_to(Level.WARN, f"fallback engaged ({inputs.degraded_reason or 'unknown reason'})")
    if inputs.learning_active is False and inputs.learning_idle_s > thresholds.learning_idle_warn_s:
        raise_to(Level.WARN, f"learning idle for {_fmt(inputs.learning_idle_s)} s")

    values: dict[str, str] = {
        "input_age_s": _fmt(age),
        "stale_after_s": "unknown" if inputs.stale_after_s is None else _fmt(inputs.stale_after_s),
        "rejected_total": str(sum(inputs.rejected_by_reason.values())),
        "rejected_since_last": str(inputs.rejected_since_last),
        "respawn_count": str(inputs.respawn_count),
    }
    for reason, count in sorted(inputs.rejected_by_reason.items()):
        values[f"rejected.{reason}"] = str(count)
    if inputs.learning_active is not None:
        values["learning_active"] = str(inputs.learning_active).lower()
        values["learning_idle_s"] = _fmt(inputs.learning_idle_s)
    if inputs.fallback_engaged is not None:
        values["fallback_engaged"] = str(inputs.fallback_engaged).lower()
        values["degraded_reason"] = inputs.degraded_reason
    if inputs.restores or inputs.consecutive_restores or inputs.restores_since_last:
        values["restores"] = str(inputs.restores)
        values["consecutive_restores"] = str(inputs.consecutive_restores)
    for key, value in inputs.extra.items():
        values[str(key)] = str(value)
    message = "; ".join(parts) if parts else "ok"
    return HealthReport(level=level, message=message, values=values)


def health_inputs(now_s: float, running_s: float, validator: Any = None,
                  previous_counters: Mapping[str, int] | None = None,
                  safe_controller: Any = None, guard: Any = None, learning: Any = None,
                  learning_idle_s: float = 0.0, respawn_count: int = 0,
                  startup_grace_s: float = 10.0,
                  extra: Mapping[str, str] | None = None) -> HealthInputs:
    """:class:`HealthInputs` from the safety cores a node shell holds (duck-typed, so this module
    imports none of them).

    ``validator``: a :class:`hrsg_core.validation.MeasurementValidator` (rejections by
    reason, input age, staleness limit); ``previous_counters``: its ``counters`` at the previous
    report (for ``rejected_since_last``; also the guard's ``restores`` if present);
    ``safe_controller``: a :class:`hrsg_controller.safety.SafeController` (fallback state; its
    own validator is used when ``validator`` is None); ``guard``: a
    :class:`hrsg_pinn.guard.GuardedEstimator` (restores); ``learning``: the last
    FaultEstimate's ``learning_active`` (PINN only).
    """
    if validator is None and safe_controller is not None:
        validator = getattr(safe_controller, "validator", None)
    rejected: dict[str, int] = {}
    since = 0
    age = math.inf
    stale_after = None
    prev = previous_counters or {}
    if validator is not None:
        counters = validator.counters
        rejected = {k: int(v) for k, v in counters.items()
                    if k not in ("accepted", "rejected", "gaps", "missed_samples")}
        since = counter_delta({"rejected": prev.get("rejected", 0)},
                              {"rejected": counters.get("rejected", 0)})["rejected"]
        age = validator.input_age_s(now_s)
        stale_after = validator.stale_after_s
    fallback = None
    reason = ""
    if safe_controller is not None:
        fallback = bool(safe_controller.degraded)
        reason = str(safe_controller.degraded_reason) if fallback else ""
    restores = consecutive = restores_since = 0
    if guard is not None:
        restores = int(guard.counters.get("restores", 0))
        consecutive = int(guard.consecutive_restores)
        restores_since = counter_delta({"restores": prev.get("restores", 0)},
                                       {"restores": restores})["restores"]
    return HealthInputs(
        rejected_by_reason=rejected, rejected_since_last=since, input_age_s=age,
        stale_after_s=stale_after, running_s=running_s, startup_grace_s=startup_grace_s,
        learning_active=learning, learning_idle_s=learning_idle_s, fallback_engaged=fallback,
        degraded_reason=reason, restores=restores, restores_since_last=restores_since,
        consecutive_restores=consecutive, respawn_count=respawn_count, extra=dict(extra or {}))


def counters_snapshot(validator: Any = None, safe_controller: Any = None,
                      guard: Any = None) -> dict[str, int]:
    """What :func:`health_inputs` needs as ``previous_counters`` at the next report."""
    if validator is None and safe_controller is not None:
        validator = getattr(safe_controller, "validator", None)
    out: dict[str, int] = {}
    if validator is not None:
        out["rejected"] = int(validator.counters.get("rejected", 0))
    if guard is not None:
        out["restores"] = int(guard.counters.get("restores", 0))
    return out
