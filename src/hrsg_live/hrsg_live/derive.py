"""The live view's derived channels: a plain core (no rclpy, no foxglove).

:class:`LiveDeriver` is fed the signals the graph carries (:mod:`hrsg_core.signals`) and the
/diagnostics statuses as :class:`Status` tuples, and returns one JSON-ready record per derived
channel update (``(channel, record)`` pairs, channel names in :mod:`hrsg_core.names`):

* ``LIVE_CONTROL_ERROR`` per measurement: ``error_c = x1_c - x1_ref_c`` (measured outlet
  temperature minus setpoint, degC), ``band_c`` (:data:`hrsg_core.metrics.BAND_C`), the band's
  edges ``band_low_c``/``band_high_c`` (setpoint -/+ band, degC, for a plot) and
  ``within_band`` (``|error_c| <= band_c``). The setpoint is the scenario's schedule sampled at
  sample k (as the controller samples it), else ``x1_ref_c`` of /hrsg/truth of the same sample;
  a sample with neither is not reported.
* ``LIVE_MODE`` per valve command (or shadow recommendation): the controller's ``mode``,
  ``shadow``, ``saturated``.
* ``LIVE_HANDOVER`` when the gateway's status (``hrsg_dcs_gateway: dcs``) changes: its
  ``handover_state``, ``mode`` and ``connected``; ``"none"`` until a gateway reports.
* ``LIVE_HEALTH`` when the worst level of the graph's statuses changes: level (0 OK, 1 WARN,
  2 ERROR, as diagnostic_msgs), its name, which status is worst and its message. Link reports
  (``...: links``) and the live view's own status do not count.
* ``LIVE_VALVE_VERDICT`` per ValveHealth (``--diagnosis``): ``fault_class``, confidence,
  level, ``judged``, ``message``.

Non-finite floats become ``None`` (JSON null); each field's schema names one JSON type (why:
docs/method-notes.md, "Live view", ``hrsg_live/derive.py``).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from hrsg_core import names
from hrsg_core.health import Level
from hrsg_core.metrics import BAND_C
from hrsg_core.signals import Measurement, Truth, ValveCommand, ValveHealth

Record = dict[str, Any]
Update = tuple[str, Record]


@dataclass(frozen=True)
class Status:
    """One ``diagnostic_msgs/DiagnosticStatus``: name, level (0..3), message, key/values."""

    name: str
    level: int
    message: str
    values: Mapping[str, str]


def _num(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


#: Description of every number field of a derived channel.
NULL_WHEN_NOT_FINITE = "null when the value is not finite"


def _obj(props: Mapping[str, str], title: str) -> dict[str, Any]:
    types: dict[str, dict[str, Any]] = {
        "number": {"type": "number", "description": NULL_WHEN_NOT_FINITE},
        "integer": {"type": "integer"},
        "string": {"type": "string"}, "boolean": {"type": "boolean"}}
    return {"title": title, "type": "object",
            "properties": {k: dict(types[t]) for k, t in props.items()}}


#: JSON Schema of every derived channel (the channel's schema on the WebSocket).
SCHEMAS: dict[str, dict[str, Any]] = {
    names.LIVE_CONTROL_ERROR: _obj({
        "sample_index": "integer", "t_s": "number", "x1_c": "number", "x1_ref_c": "number",
        "error_c": "number", "band_c": "number", "band_low_c": "number",
        "band_high_c": "number", "within_band": "boolean"},
        "hrsg_live/ControlError: measured x1 minus setpoint, degC"),
    names.LIVE_MODE: _obj({"sample_index": "integer", "mode": "string", "shadow": "boolean",
                           "saturated": "boolean"}, "hrsg_live/ControllerMode"),
    names.LIVE_HANDOVER: _obj({"state": "string", "mode": "string", "connected": "string",
                               "message": "string"}, "hrsg_live/Handover"),
    names.LIVE_HEALTH: _obj({"level": "integer", "level_name": "string", "worst": "string",
                             "message": "string", "statuses": "integer"}, "hrsg_live/Health"),
    names.LIVE_VALVE_VERDICT: _obj({
        "sample_index": "integer", "fault_class": "string", "class_confidence": "number",
        "level": "integer", "level_name": "string", "judged": "boolean", "message": "string"},
        "hrsg_live/ValveVerdict"),
}


def _level_name(level: int) -> str:
    try:
        return Level(level).name
    except ValueError:
        return "STALE" if level == 3 else str(level)


class LiveDeriver:
    """Derived channel records from the graph's signals (module docstring).

    ``x1_ref``: the setpoint at sample k (degC), or None to take it from /hrsg/truth.
    """

    def __init__(self, x1_ref: Callable[[int], float] | None = None) -> None:
        self._x1_ref = x1_ref
        self._ref_by_k: dict[int, float] = {}
        self._pending: dict[int, Measurement] = {}
        self._levels: dict[str, Status] = {}
        self._health: tuple[int, str] | None = None
        self._handover: tuple[str, str, str] | None = None
        self._latest: dict[str, Record] = {}

    def _error(self, m: Measurement, ref: float) -> Update:
        err = m.x1_c - ref
        return names.LIVE_CONTROL_ERROR, {
            "sample_index": int(m.sample_index), "t_s": _num(m.t_s), "x1_c": _num(m.x1_c),
            "x1_ref_c": _num(ref), "error_c": _num(err), "band_c": BAND_C,
            "band_low_c": _num(ref - BAND_C), "band_high_c": _num(ref + BAND_C),
            "within_band": bool(math.isfinite(err) and abs(err) <= BAND_C)}

    def on_measurement(self, m: Measurement) -> list[Update]:
        """The control error of sample k (now, or once its truth brings the setpoint)."""
        k = int(m.sample_index)
        if self._x1_ref is not None:
            return [self._error(m, self._x1_ref(k))]
        ref = self._ref_by_k.pop(k, None)
        if ref is None:
            self._pending[k] = m
            for old in [j for j in self._pending if j < k - 100]:
                del self._pending[old]
            return []
        return [self._error(m, ref)]

    def on_truth(self, t: Truth) -> list[Update]:
        """Setpoint from the simulator's truth (used when there is no schedule)."""
        if self._x1_ref is not None:
            return []
        k = int(t.sample_index)
        m = self._pending.pop(k, None)
        if m is not None:
            return [self._error(m, t.x1_ref_c)]
        self._ref_by_k[k] = t.x1_ref_c
        for old in [j for j in self._ref_by_k if j < k - 100]:
            del self._ref_by_k[old]
        return []

    def on_command(self, c: ValveCommand) -> list[Update]:
        """The controller mode of one command."""
        return [(names.LIVE_MODE, {"sample_index": int(c.sample_index), "mode": str(c.mode),
                                   "shadow": bool(c.shadow), "saturated": bool(c.saturated)})]

    def on_valve_health(self, h: ValveHealth) -> list[Update]:
        """The valve verdict of one sample."""
        return [(names.LIVE_VALVE_VERDICT, {
            "sample_index": int(h.sample_index), "fault_class": str(h.fault_class),
            "class_confidence": _num(h.class_confidence), "level": int(h.level),
            "level_name": _level_name(int(h.level)), "judged": bool(h.judged),
            "message": str(h.message)})]

    def on_statuses(self, statuses: list[Status]) -> list[Update]:
        """Handover and health updates from one DiagnosticArray (only when they change)."""
        out: list[Update] = []
        for st in statuses:
            if st.name.endswith(names.DIAG_LINKS_SUFFIX) or st.name == names.DIAG_LIVE:
                continue
            self._levels[st.name] = st
            if st.name == names.DIAG_DCS:
                key = (st.values.get("handover_state", "unknown"), st.values.get("mode", ""),
                       st.values.get("connected", ""))
                if key != self._handover:
                    self._handover = key
                    out.append((names.LIVE_HANDOVER, {"state": key[0], "mode": key[1],
                                                      "connected": key[2],
                                                      "message": st.message}))
        if self._levels:
            worst = max(self._levels.values(), key=lambda s: s.level)
            key2 = (worst.level, worst.name if worst.level > 0 else "")
            if key2 != self._health:
                self._health = key2
                out.append((names.LIVE_HEALTH, {
                    "level": int(worst.level), "level_name": _level_name(int(worst.level)),
                    "worst": worst.name if worst.level > 0 else "",
                    "message": worst.message if worst.level > 0 else "every node OK",
                    "statuses": len(self._levels)}))
        return self._keep(out)

    def current(self) -> list[Update]:
        """The latest handover and health records (re-sent periodically for late clients);
        before any gateway status: handover ``"none"``."""
        self._latest.setdefault(names.LIVE_HANDOVER, {
            "state": "none", "mode": "", "connected": "",
            "message": "no DCS gateway in this graph (yet)"})
        return list(self._latest.items())

    def _keep(self, updates: list[Update]) -> list[Update]:
        for channel, record in updates:
            self._latest[channel] = record
        return updates
