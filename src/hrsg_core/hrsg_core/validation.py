"""Input validation for every core that consumes a :class:`~hrsg_core.signals.Measurement`.

ROS-free. A node shell (or the harness) calls :meth:`MeasurementValidator.check` on every
incoming sample *before* handing it to the SMO, the PINN or the controller, and
:meth:`MeasurementValidator.input_age_s` / :meth:`MeasurementValidator.check_age` from its timer
to notice that samples stopped arriving. The validator never modifies the measurement; it only
keeps its own book-keeping (last index seen, last arrival time, frozen-value run, counters).

Rejection reasons (:class:`Reason`), checked in this order so one sample gets exactly one:
``duplicate`` / ``out-of-order``, ``non-finite``, ``out-of-range``, ``frozen`` (disabled by
``frozen_samples = 0``), ``stale-sample`` (optional). :meth:`MeasurementValidator.check_age`
reports ``stale`` (no accepted sample for more than ``stale_multiple * dt_s``) or ``no-data``.

The ``validation`` mapping of config/safety.yaml builds a :class:`ValidationConfig`
(:meth:`ValidationConfig.from_params`, :meth:`ValidationConfig.from_mapping`,
:func:`load_validation_config`); every key is described in :data:`PARAMETER_SPECS`.
Each reason in full: docs/method-notes.md, "Safety layer", ``hrsg_core/validation.py``.
"""
from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass
from dataclasses import field as dc_field
from pathlib import Path
from typing import Any

from hrsg_core.config import ConfigError
from hrsg_core.params import load_ros_parameters
from hrsg_core.paths import config_path
from hrsg_core.schema import ParamSpec, ParamTable, check_fields, from_params, param, specs
from hrsg_core.signals import Measurement, ValveCommand

#: The file (under config/) that holds every node's ``validation`` and safety sub-mappings.
SAFETY_FILE = "safety.yaml"


class Reason(str, enum.Enum):  # noqa: UP042  (str() of a member stays "Reason.X")
    """Why a sample (or the stream) was judged unusable. The value is the code used in modes,
    diagnostics and counters."""

    OK = "ok"
    DUPLICATE = "duplicate"
    OUT_OF_ORDER = "out-of-order"
    NON_FINITE = "non-finite"
    OUT_OF_RANGE = "out-of-range"
    FROZEN = "frozen"
    STALE_SAMPLE = "stale-sample"
    STALE = "stale"
    NO_DATA = "no-data"


REJECT_REASONS: tuple[Reason, ...] = (
    Reason.DUPLICATE, Reason.OUT_OF_ORDER, Reason.NON_FINITE, Reason.OUT_OF_RANGE,
    Reason.FROZEN, Reason.STALE_SAMPLE,
)


#: Prefix of the validation sub-mapping in every node's ros__parameters.
VALIDATION_PREFIX = "validation."


@dataclass(frozen=True)
class ValidationConfig:
    """Limits of :class:`MeasurementValidator` (the ``validation`` mapping of config/safety.yaml).

    Temperatures degC, flows kg/s, times s. ``u_max_kg_s`` is not a key of the mapping: it comes
    from config/plant.yaml (valve range) and bounds ``u_cmd_kg_s`` and ``valve_pos_kg_s``.
    """

    u_max_kg_s: float
    enabled: bool = param("Validate incoming measurements (false: every sample passes).")
    x1_min_c: float = param("Lowest plausible outlet steam temperature x1, degC.", -50.0, 1000.0)
    x1_max_c: float = param("Highest plausible outlet steam temperature x1, degC.", -50.0, 1000.0)
    temperature_min_c: float = param("Lowest plausible d4 (inlet steam) and d5 (spray water) "
                                     "temperature, degC.", -50.0, 1000.0)
    temperature_max_c: float = param("Highest plausible d4 and d5 temperature, degC.",
                                     -50.0, 1000.0)
    fuel_flow_max_kg_s: float = param("Highest plausible fuel flow d1, kg/s (the lowest is 0).",
                                      0.0, 1.0e4)
    steam_flow_min_kg_s: float = param("Lowest plausible steam flows d2, d7, kg/s (> 0: the model "
                                       "divides by d7).", 1.0e-6, 1.0e4)
    steam_flow_max_kg_s: float = param("Highest plausible steam flows d2, d7, kg/s.", 1.0e-6, 1.0e4)
    d3_abs_max_k_kg_s: float = param("Largest plausible |d3| (metal heat-storage term), K*kg/s.",
                                     0.0, 1.0e7)
    d6_abs_max_c_s: float = param("Largest plausible |d6| (rate of change of d4), degC/s.",
                                  0.0, 1.0e3)
    dt_min_s: float = param("Shortest accepted sample period dt_s, s.", 1.0e-6, 3600.0)
    dt_max_s: float = param("Longest accepted sample period dt_s, s.", 1.0e-6, 3600.0)
    command_tolerance_kg_s: float = param("Tolerance on u_cmd_kg_s outside [0, u_max], kg/s.",
                                          0.0, 10.0)
    valve_pos_tolerance_kg_s: float = param("Tolerance on a valid valve_pos_kg_s outside "
                                            "[0, u_max] (transmitter noise), kg/s.", 0.0, 10.0)
    frozen_samples: int = param("Reject x1 once it has been bit-identical for this many "
                                "consecutive samples (0: check off).", 0, 1_000_000)
    stale_multiple: float = param("The stream is stale when no sample was accepted for this many "
                                  "dt_s on the node clock.", 1.0, 1.0e4)
    sample_lag_multiple: float = param("Reject a sample whose stamp lags the node clock by more "
                                       "than this many dt_s (0: check off).", 0.0, 1.0e4)

    def __post_init__(self) -> None:
        check_fields(self, "ValidationConfig", VALIDATION_PREFIX)
        pairs = (("x1_min_c", "x1_max_c"), ("temperature_min_c", "temperature_max_c"),
                 ("steam_flow_min_kg_s", "steam_flow_max_kg_s"), ("dt_min_s", "dt_max_s"))
        for lo, hi in pairs:
            if getattr(self, lo) >= getattr(self, hi):
                raise ConfigError("ValidationConfig", f"validation.{lo}",
                                  f"must be below validation.{hi} ({getattr(self, hi)})")
        if not (math.isfinite(self.u_max_kg_s) and 0.0 < self.u_max_kg_s <= 1.0e3):
            raise ConfigError("ValidationConfig", "u_max_kg_s",
                              f"must be in (0, 1000] kg/s, got {self.u_max_kg_s}")

    @classmethod
    def from_params(cls, params: Mapping[str, Any], u_max_kg_s: float,
                    file: str | Path = "(parameters)", node: str = "") -> ValidationConfig:
        """Build from a node's ``ros__parameters`` (nested as in the YAML, or flat ROS names);
        only the ``validation.*`` keys are read, every one of :data:`PARAMETER_SPECS` is
        required, unknown ``validation.*`` keys and bad values raise :class:`ConfigError`."""
        try:
            return from_params(cls, params, file, node, VALIDATION_PREFIX,
                               u_max_kg_s=float(u_max_kg_s))
        except ConfigError as exc:
            if exc.file != "ValidationConfig":
                raise
            raise ConfigError(file, f"{node}.{exc.key}" if node else exc.key, exc.problem) from None

    @classmethod
    def from_mapping(cls, validation: Mapping[str, Any], u_max_kg_s: float,
                     file: str | Path = "(parameters)", node: str = "") -> ValidationConfig:
        """Build from the ``validation`` sub-mapping itself (keys without the prefix)."""
        if not isinstance(validation, Mapping):
            raise ConfigError(file, f"{node}.validation" if node else "validation",
                              "must be a mapping")
        return cls.from_params({"validation": dict(validation)}, u_max_kg_s, file, node)


def load_validation_config(node: str, path: str | Path | None = None, *,
                           u_max_kg_s: float) -> ValidationConfig:
    """The ``validation`` section of ``node`` in config/safety.yaml (or ``path``).

    ``u_max_kg_s``: the valve range, kg/s (the caller's ``valve.u_max_kg_s`` of its plant
    model). Raises ConfigError naming the file and key of a bad value.
    """
    file = Path(path) if path is not None else config_path(SAFETY_FILE)
    return ValidationConfig.from_params(load_ros_parameters(node, file), u_max_kg_s, file, node)


#: Declared ROS parameters of the ``validation`` sub-mapping (the same in every node that
#: consumes measurements). Names are relative to the node's ``ros__parameters``.
PARAMETER_SPECS: tuple[ParamSpec, ...] = specs(ValidationConfig, VALIDATION_PREFIX)


@dataclass(frozen=True)
class Verdict:
    """Result of one check. ``ok`` is True only for ``reason == Reason.OK``.

    ``field`` names the offending measurement field ('' if none), ``detail`` says what was
    wrong, ``counters`` is a snapshot of the validator's counters after this check.
    """

    ok: bool
    reason: Reason
    field: str = ""
    detail: str = ""
    counters: Mapping[str, int] = dc_field(default_factory=dict)

    @property
    def code(self) -> str:
        """The reason code, e.g. ``"non-finite"``."""
        return self.reason.value


def _as_float(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        return math.nan


class MeasurementValidator:
    """Stateful per-stream validator (see the module docstring for the rules).

    ``check(meas, now_s)`` judges one sample; ``now_s`` is the caller's clock (ROS time of the
    node, sim time in lockstep) in seconds and is only used for staleness.
    """

    def __init__(self, cfg: ValidationConfig) -> None:
        self.cfg = cfg
        self._counters: dict[str, int] = {}
        self.reset()

    def reset(self) -> None:
        """Forget the stream (index, arrival time, frozen run) and zero the counters."""
        self._last_index: int | None = None
        self._last_accept_now_s: float | None = None
        self._last_dt_s: float | None = None
        self._last_x1_bits: float | None = None
        self._same_x1_run = 0
        self._counters = {"accepted": 0, "rejected": 0, "gaps": 0, "missed_samples": 0}
        for reason in REJECT_REASONS:
            self._counters[reason.value] = 0

    @property
    def counters(self) -> dict[str, int]:
        """Copy of the counters: accepted, rejected, one per rejection reason, gaps,
        missed_samples."""
        return dict(self._counters)

    @property
    def stale_after_s(self) -> float | None:
        """Age beyond which the stream is stale, s (None before the first accepted sample)."""
        if self._last_dt_s is None:
            return None
        return self.cfg.stale_multiple * self._last_dt_s

    def input_age_s(self, now_s: float) -> float:
        """Seconds since the last accepted sample on the caller's clock (inf before the first)."""
        if self._last_accept_now_s is None:
            return math.inf
        return max(0.0, _as_float(now_s) - self._last_accept_now_s)

    def check_age(self, now_s: float) -> Verdict:
        """Stream staleness: ``no-data`` before the first accepted sample, ``stale`` when the last
        one is older than ``stale_multiple * dt_s``, else ``ok``. Does not touch the counters."""
        if self._last_accept_now_s is None or self._last_dt_s is None:
            return Verdict(False, Reason.NO_DATA, "", "no sample accepted yet", self.counters)
        age = self.input_age_s(now_s)
        limit = self.cfg.stale_multiple * self._last_dt_s
        if not (age <= limit):
            return Verdict(False, Reason.STALE, "",
                           f"last accepted sample {age:.3g} s ago > {limit:.3g} s",
                           self.counters)
        return Verdict(True, Reason.OK, counters=self.counters)

    def _reject(self, reason: Reason, name: str, detail: str) -> Verdict:
        self._counters["rejected"] += 1
        self._counters[reason.value] += 1
        return Verdict(False, reason, name, detail, self.counters)

    def _field_values(self, meas: Measurement) -> list[tuple[str, float]]:
        d = meas.d
        values = [("t_s", meas.t_s), ("dt_s", meas.dt_s), ("x1_c", meas.x1_c),
                  ("d1", d.d1), ("d2", d.d2), ("d3", d.d3), ("d4", d.d4), ("d5", d.d5),
                  ("d6", d.d6), ("d7", d.d7), ("u_cmd_kg_s", meas.u_cmd_kg_s)]
        if meas.valve_pos_valid is True:
            values.append(("valve_pos_kg_s", meas.valve_pos_kg_s))
        return [(name, _as_float(v)) for name, v in values]

    def _ranges(self) -> dict[str, tuple[float, float]]:
        c = self.cfg
        return {
            "t_s": (-math.inf, math.inf),
            "dt_s": (c.dt_min_s, c.dt_max_s),
            "x1_c": (c.x1_min_c, c.x1_max_c),
            "d1": (0.0, c.fuel_flow_max_kg_s),
            "d2": (c.steam_flow_min_kg_s, c.steam_flow_max_kg_s),
            "d3": (-c.d3_abs_max_k_kg_s, c.d3_abs_max_k_kg_s),
            "d4": (c.temperature_min_c, c.temperature_max_c),
            "d5": (c.temperature_min_c, c.temperature_max_c),
            "d6": (-c.d6_abs_max_c_s, c.d6_abs_max_c_s),
            "d7": (c.steam_flow_min_kg_s, c.steam_flow_max_kg_s),
            "u_cmd_kg_s": (-c.command_tolerance_kg_s, c.u_max_kg_s + c.command_tolerance_kg_s),
            "valve_pos_kg_s": (-c.valve_pos_tolerance_kg_s,
                               c.u_max_kg_s + c.valve_pos_tolerance_kg_s),
        }

    def check(self, meas: Measurement, now_s: float, stamp_s: float | None = None) -> Verdict:
        """Judge one sample; on ``ok`` it becomes the stream's last accepted sample.

        ``now_s``: caller's clock at reception, s. ``stamp_s``: the sample's stamp in the same
        time base (optional, for ``sample_lag_multiple``). Never raises for any field values.
        """
        index_raw = getattr(meas, "sample_index", None)
        if isinstance(index_raw, bool) or not isinstance(index_raw, int) or index_raw < 0:
            return self._reject(Reason.OUT_OF_RANGE, "sample_index",
                                f"sample_index must be a non-negative integer, got {index_raw!r}")
        index = int(index_raw)
        if self._last_index is not None:
            if index == self._last_index:
                return self._reject(Reason.DUPLICATE, "sample_index", f"sample {index} seen before")
            if index < self._last_index:
                return self._reject(Reason.OUT_OF_ORDER, "sample_index",
                                    f"sample {index} after {self._last_index}")
            if index > self._last_index + 1:
                self._counters["gaps"] += 1
                self._counters["missed_samples"] += index - self._last_index - 1
        self._last_index = index
        if not self.cfg.enabled:
            return self._accept(meas, now_s)
        values = self._field_values(meas)
        for name, value in values:
            if not math.isfinite(value):
                self._same_x1_run = 0
                self._last_x1_bits = None
                return self._reject(Reason.NON_FINITE, name, f"{name} = {value}")
        ranges = self._ranges()
        for name, value in values:
            lo, hi = ranges[name]
            if not (lo <= value <= hi):
                return self._reject(Reason.OUT_OF_RANGE, name,
                                    f"{name} = {value:.6g} outside [{lo:.6g}, {hi:.6g}]")
        x1 = _as_float(meas.x1_c)
        if self._last_x1_bits is not None and x1 == self._last_x1_bits:
            self._same_x1_run += 1
        else:
            self._same_x1_run = 1
            self._last_x1_bits = x1
        if self.cfg.frozen_samples > 0 and self._same_x1_run >= self.cfg.frozen_samples:
            return self._reject(Reason.FROZEN, "x1_c",
                                f"x1_c = {x1} identical for {self._same_x1_run} samples")
        if stamp_s is not None and self.cfg.sample_lag_multiple > 0.0:
            lag = _as_float(now_s) - _as_float(stamp_s)
            limit = self.cfg.sample_lag_multiple * _as_float(meas.dt_s)
            if not (lag <= limit):
                return self._reject(Reason.STALE_SAMPLE, "stamp",
                                    f"sample stamp lags the clock by {lag:.3g} s > {limit:.3g} s")
        return self._accept(meas, now_s)

    def _accept(self, meas: Measurement, now_s: float) -> Verdict:
        self._counters["accepted"] += 1
        now = _as_float(now_s)
        if math.isfinite(now):
            self._last_accept_now_s = now
        dt = _as_float(meas.dt_s)
        if math.isfinite(dt) and dt > 0.0:
            self._last_dt_s = dt
        return Verdict(True, Reason.OK, counters=self.counters)


class CommandValidator:
    """Validator for :class:`ValveCommand` streams (used by the plant/valve side).

    A command is rejected when ``u_kg_s`` is not finite or outside
    ``[-tolerance, u_max + tolerance]``, or when its ``sample_index`` is a duplicate or goes
    backwards. :meth:`check_age` says when commands stopped (``stale_multiple * dt_s``).
    """

    def __init__(self, u_max_kg_s: float, stale_multiple: float = 3.0,
                 tolerance_kg_s: float = 1.0e-6) -> None:
        self.u_max_kg_s = float(u_max_kg_s)
        self.stale_multiple = float(stale_multiple)
        self.tolerance_kg_s = float(tolerance_kg_s)
        self._last_index: int | None = None
        self._last_accept_now_s: float | None = None
        self._counters: dict[str, int] = {"accepted": 0, "rejected": 0, Reason.NON_FINITE.value: 0,
                                          Reason.OUT_OF_RANGE.value: 0, Reason.DUPLICATE.value: 0,
                                          Reason.OUT_OF_ORDER.value: 0}

    @property
    def counters(self) -> dict[str, int]:
        """Copy of the counters."""
        return dict(self._counters)

    def _reject(self, reason: Reason, detail: str) -> Verdict:
        self._counters["rejected"] += 1
        self._counters[reason.value] += 1
        return Verdict(False, reason, "u_kg_s" if reason in (Reason.NON_FINITE, Reason.OUT_OF_RANGE)
                       else "sample_index", detail, self.counters)

    def check(self, cmd: ValveCommand, now_s: float) -> Verdict:
        """Judge one command received at ``now_s`` (caller's clock, s)."""
        index = getattr(cmd, "sample_index", None)
        if isinstance(index, bool) or not isinstance(index, int) or index < 0:
            return self._reject(Reason.OUT_OF_RANGE, f"sample_index {index!r}")
        if self._last_index is not None and index == self._last_index:
            return self._reject(Reason.DUPLICATE, f"command for sample {index} seen before")
        if self._last_index is not None and index < self._last_index:
            return self._reject(Reason.OUT_OF_ORDER,
                                f"command for sample {index} after {self._last_index}")
        self._last_index = index
        u = _as_float(cmd.u_kg_s)
        if not math.isfinite(u):
            return self._reject(Reason.NON_FINITE, f"u_kg_s = {u}")
        if not (-self.tolerance_kg_s <= u <= self.u_max_kg_s + self.tolerance_kg_s):
            return self._reject(Reason.OUT_OF_RANGE,
                                f"u_kg_s = {u:.6g} outside [0, {self.u_max_kg_s}]")
        self._counters["accepted"] += 1
        now = _as_float(now_s)
        if math.isfinite(now):
            self._last_accept_now_s = now
        return Verdict(True, Reason.OK, counters=self.counters)

    def check_age(self, now_s: float, dt_s: float) -> Verdict:
        """``no-data`` before the first command, ``stale`` when the last accepted one is older
        than ``stale_multiple * dt_s`` on the caller's clock, else ``ok``."""
        if self._last_accept_now_s is None:
            return Verdict(False, Reason.NO_DATA, "", "no command accepted yet", self.counters)
        age = _as_float(now_s) - self._last_accept_now_s
        limit = self.stale_multiple * _as_float(dt_s)
        if not (age <= limit):
            return Verdict(False, Reason.STALE, "",
                           f"last command {age:.3g} s ago > {limit:.3g} s", self.counters)
        return Verdict(True, Reason.OK, counters=self.counters)


# ----------------------------------------------------------------------------------------------
# Observer side: plausibility of the state estimate (hrsg_observer's ``safety`` sub-mapping)
# ----------------------------------------------------------------------------------------------

#: Prefix of the safety sub-mapping in a node's ros__parameters.
SAFETY_PREFIX = "safety."


@dataclass(frozen=True)
class ObserverSafetyConfig(ParamTable, node="hrsg_observer", prefix=SAFETY_PREFIX):
    """hrsg_observer's ``safety`` sub-mapping (see :data:`OBSERVER_SAFETY_SPECS`)."""

    max_abs_e1_c: float = param("largest plausible observer output error |e1| = |y - x1_hat|; "
                                "above it the estimate counts as diverged, degC", 0.01, 1000.0)
    reinit_after_samples: int = param("re-initialise the observer from the measurement (x1_hat = "
                                      "y, x2_hat = steady x2 for y) after this many consecutive "
                                      "diverged or non-finite estimates, samples (0: never)",
                                      0, 100000)


#: Declared ROS parameters of hrsg_observer's ``safety`` sub-mapping.
OBSERVER_SAFETY_SPECS: tuple[ParamSpec, ...] = specs(ObserverSafetyConfig, SAFETY_PREFIX)


class StateEstimateMonitor:
    """Judges each :class:`~hrsg_core.signals.StateEstimate` of the observer.

    ``check(est)`` returns ``ok`` or ``non-finite`` (x1_hat / x2_hat not finite) or
    ``out-of-range`` (``|e1| > max_abs_e1_c``, the observer diverged). ``should_reinit`` becomes
    True once ``reinit_after_samples`` consecutive estimates failed; the observer shell then
    re-initialises the SMO from the measurement and calls :meth:`acknowledge_reinit`.
    An estimate the observer itself flagged ``valid=False`` (invalid input) is not a divergence:
    it is passed with reason ``ok`` only if finite, and does not extend the failure run.
    """

    def __init__(self, cfg: ObserverSafetyConfig) -> None:
        self.cfg = cfg
        self._run = 0
        self.counters: dict[str, int] = {"checked": 0, "diverged": 0, Reason.NON_FINITE.value: 0,
                                         "reinits": 0}

    def check(self, est: Any) -> Verdict:
        self.counters["checked"] += 1
        x1h, x2h, e1 = (_as_float(getattr(est, n, math.nan))
                        for n in ("x1_hat_c", "x2_hat_c", "e1_c"))
        if not (math.isfinite(x1h) and math.isfinite(x2h)):
            self._run += 1
            self.counters[Reason.NON_FINITE.value] += 1
            return Verdict(False, Reason.NON_FINITE, "x_hat", f"x1_hat={x1h}, x2_hat={x2h}",
                           dict(self.counters))
        if getattr(est, "valid",
                   True) is True and math.isfinite(e1) and abs(e1) > self.cfg.max_abs_e1_c:
            self._run += 1
            self.counters["diverged"] += 1
            return Verdict(False, Reason.OUT_OF_RANGE, "e1_c",
                           f"|e1| = {abs(e1):.3g} degC > {self.cfg.max_abs_e1_c}",
                           dict(self.counters))
        if getattr(est, "valid", True) is True:
            self._run = 0
        return Verdict(True, Reason.OK, counters=dict(self.counters))

    @property
    def should_reinit(self) -> bool:
        return self.cfg.reinit_after_samples > 0 and self._run >= self.cfg.reinit_after_samples

    def acknowledge_reinit(self) -> None:
        """The observer was re-initialised: clear the failure run and count it."""
        self._run = 0
        self.counters["reinits"] += 1


# ----------------------------------------------------------------------------------------------
# Valve side: what the simulated valve does when commands stop (hrsg_plant_sim's ``safety``)
# ----------------------------------------------------------------------------------------------

COMMAND_LOSS_ACTIONS: tuple[str, ...] = ("hold", "fixed")

@dataclass(frozen=True)
class ValveSafetyConfig(ParamTable, node="hrsg_plant_sim", prefix=SAFETY_PREFIX):
    """hrsg_plant_sim's ``safety`` sub-mapping (see :data:`VALVE_SAFETY_SPECS`)."""

    command_stale_multiple: float = param(
        "commands count as lost when none was accepted for this many dt_s on the node clock "
        "(free-running mode; lockstep waits instead)", 1.0, 1.0e4)
    command_loss_action: str = param(
        "the valve's own fallback on lost or invalid commands: hold (keep the last applied "
        "command, what a DCS output block does) or fixed (go to command_fixed_kg_s)",
        choices=COMMAND_LOSS_ACTIONS)
    command_fixed_kg_s: float = param("valve command for command_loss_action = fixed, kg/s "
                                      "(<= u_max_kg_s)", 0.0, 1.0e3)


#: Declared ROS parameters of hrsg_plant_sim's ``safety`` sub-mapping.
VALVE_SAFETY_SPECS: tuple[ParamSpec, ...] = specs(ValveSafetyConfig, SAFETY_PREFIX)


def valve_fallback_kg_s(cfg: ValveSafetyConfig, last_applied_kg_s: float,
                        u_max_kg_s: float) -> float:
    """The command the valve applies when commands are lost or invalid, kg/s, in [0, u_max]."""
    if cfg.command_loss_action == "fixed" or not math.isfinite(_as_float(last_applied_kg_s)):
        target = cfg.command_fixed_kg_s
    else:
        target = float(last_applied_kg_s)
    return min(float(u_max_kg_s), max(0.0, target))
