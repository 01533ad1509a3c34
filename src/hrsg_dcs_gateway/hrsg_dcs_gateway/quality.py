"""Quality and staleness of DCS values (no I/O): OPC UA samples -> a Measurement, invalid -> NaN.

A value is invalid when its tag has no value yet (``missing``), its StatusCode is not Good
(``bad_status``, ``uncertain_status``), its SOURCE timestamp is missing or older than
``staleness_s`` (``stale``; a timestamp in the future by more than ``staleness_s`` too), it is
not a finite number (``nan``) or it is outside the tag's range (``out_of_range``). An invalid
signal is published as NaN (valve position: ``valve_pos_valid = false``), so the validators
and safe actions of the observer, PINN and controller apply (config/safety.yaml).

The operator setpoint (block tag ``setpoint``) is not a measurement the sample needs: an
invalid value is replaced by the last valid one (:class:`SetpointHold`; NaN before the first,
and the controller follows its schedule).

An optional measurement (the x2 transmitter, tag map ``optional``) is not needed either: an
invalid value is NaN for that sample only (:class:`OptionalReading`, which also says when an
invalid episode starts and ends), never one of the sample's invalid tags.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from hrsg_core.signals import SOURCE_LIVE, Disturbances, Measurement
from hrsg_dcs_gateway.tagmap import OpcUaTagMap, TagSpec

#: Reasons of an invalid value, in the order they are checked.
REASONS: tuple[str, ...] = ("missing", "bad_status", "uncertain_status", "stale", "nan",
                            "out_of_range")


@dataclass(frozen=True)
class TagValue:
    """One received OPC UA value: raw value, StatusCode name, source timestamp (epoch s)."""

    value: object
    status: str = "Good"
    source_ts_s: float = math.nan


def check(spec: TagSpec, tv: TagValue | None, now_s: float,
          staleness_s: float) -> tuple[float, str]:
    """(value in our unit, '') for a valid value, else (NaN, reason of :data:`REASONS`)."""
    if tv is None:
        return math.nan, "missing"
    if not tv.status.startswith("Good"):
        return math.nan, "uncertain_status" if tv.status.startswith("Uncertain") else "bad_status"
    age = now_s - tv.source_ts_s
    if not math.isfinite(age) or abs(age) > staleness_s:
        return math.nan, "stale"
    v = tv.value
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        return math.nan, "nan"
    x = spec.to_ours(float(v))
    if not spec.in_range(x):
        return math.nan, "out_of_range"
    return x, ""


class SetpointHold:
    """The setpoint in force: the tag's value when valid (:func:`check`), else the last valid
    one (NaN before any); ``reason`` is '' or why the newest value was not taken."""

    def __init__(self) -> None:
        self.value_c = math.nan
        self.reason = ""

    def update(self, spec: TagSpec, tv: TagValue | None, now_s: float,
               staleness_s: float) -> float:
        """Take the newest value of the setpoint tag; returns the setpoint in force, degC."""
        x, why = check(spec, tv, now_s, staleness_s)
        if not why:
            self.value_c = x
        self.reason = why
        return self.value_c


#: :attr:`OptionalReading.reason` of a tag the server does not have (a plant without it).
ABSENT = "absent"


class OptionalReading:
    """An optional measurement tag (x2) per sample: the value when valid (:func:`check`), else
    NaN; ``spec`` None (not mapped) or ``absent`` (not on the server): always NaN, never
    invalid. ``reason``: '' or why the newest value was not taken (:data:`REASONS`,
    :data:`ABSENT`, 'not mapped'); ``episode``: the one log line of the latest update that
    started or ended an invalid episode ('' otherwise)."""

    def __init__(self, spec: TagSpec | None) -> None:
        self.spec = spec
        self.absent = False
        self.reason = "not mapped" if spec is None else ""
        self.episode = ""
        self.invalid: dict[str, int] = {}     # "<tag>:<reason>" -> invalid samples

    @property
    def invalid_now(self) -> bool:
        """The newest value of a mapped tag the server has was invalid."""
        return self.reason in REASONS

    def set_absent(self, absent: bool) -> None:
        """The server has the tag's node (False) or not (True), as found at connect."""
        self.absent = absent

    def update(self, tv: TagValue | None, now_s: float, staleness_s: float) -> float:
        """The sample's value in our unit (degC), NaN when invalid, unmapped or absent."""
        spec, was_invalid = self.spec, self.invalid_now
        self.episode = ""
        if spec is None:
            return math.nan
        if self.absent:
            self.reason = ABSENT
            return math.nan
        x, self.reason = check(spec, tv, now_s, staleness_s)
        if self.reason:
            key = f"{spec.tag}:{self.reason}"
            self.invalid[key] = self.invalid.get(key, 0) + 1
            if not was_invalid:
                self.episode = (f"{spec.signal} {spec.tag} ({spec.node}) {self.reason}: "
                                f"{spec.signal} = NaN until a valid value (the observer "
                                f"estimates it; the handover goes on)")
        elif was_invalid:
            self.episode = f"{spec.signal} {spec.tag} ({spec.node}) valid again: {x:g}"
        return x


def build_measurement(tags: OpcUaTagMap, latest: Mapping[str, TagValue], k: int, dt_s: float,
                      now_s: float, setpoint_c: float = math.nan, x2_c: float = math.nan
                      ) -> tuple[Measurement, dict[str, str]]:
    """Sample k (t = k dt_s) from the newest values by node id, with the setpoint in force
    ``setpoint_c`` (degC, :class:`SetpointHold`) and the x2 reading ``x2_c`` (degC,
    :class:`OptionalReading`); {tag: reason} of invalid (required) measurements."""
    vals: dict[str, float] = {}
    bad: dict[str, str] = {}
    for signal, spec in tags.measurements.items():
        x, why = check(spec, latest.get(spec.node), now_s, tags.staleness_s)
        vals[signal] = x
        if why:
            bad[spec.tag] = why
    d = Disturbances(*(vals[f"d{i}"] for i in range(1, 8)))
    pos = vals["valve_pos_kg_s"]
    meas = Measurement(sample_index=k, t_s=k * dt_s, dt_s=dt_s, x1_c=vals["x1_c"], d=d,
                       u_cmd_kg_s=vals["u_cmd_kg_s"], valve_pos_kg_s=pos,
                       valve_pos_valid=math.isfinite(pos), source=SOURCE_LIVE,
                       setpoint_c=float(setpoint_c), x2_c=float(x2_c))
    return meas, bad


def fresh_value(tv: TagValue | None, now_s: float, staleness_s: float) -> object | None:
    """The raw value of a Good, fresh sample (any type: Boolean, String, ...), else None."""
    if tv is None or not tv.status.startswith("Good"):
        return None
    age = now_s - tv.source_ts_s
    if not math.isfinite(age) or abs(age) > staleness_s:
        return None
    return tv.value
