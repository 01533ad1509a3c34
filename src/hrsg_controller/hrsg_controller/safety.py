"""Safety wrapper around any valve controller (SMC, PID): the output is always a valid command.

ROS-free and deterministic. :class:`SafeController` sits between the inputs (measurement, state
estimate, fault estimate) and the inner controller and guarantees, whatever the inputs are:

* the command ``u_kg_s`` is finite, in ``[0, u_max_kg_s]`` and moves at most
  ``rate_limit_kg_s2 * dt_s`` per sample (the valve's own stroke limit, config/plant.yaml);
* ``step`` never raises (an exception of the inner controller is caught and handled as a fault).

Each :meth:`SafeController.step` checks the measurement
(:class:`~hrsg_core.validation.MeasurementValidator`), the state estimate and the fault estimate
(compensation only: dropped to ``phi_hat = 0`` when unusable, capped at ``phi_max``) and the inner
controller's output; a failed check runs the safe action ``safety.safe_action``
(``fallback-pi``, ``hold`` or ``fixed``) until ``recovery_samples`` good samples, then the inner
controller resumes bumplessly. ``ValveCommand.mode`` names what produced the command: the inner
mode (``smc``, ``smc:phi0-fault-stale``) or ``<action>:<reason>`` (``hold:measurement-non-finite``).

Input order, safe actions, hysteresis and the first command in full: docs/method-notes.md,
"Safety layer", ``hrsg_controller/safety.py``.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol

from hrsg_core.config import ConfigError
from hrsg_core.params import load_ros_parameters
from hrsg_core.paths import config_path
from hrsg_core.schema import ParamSpec, ParamTable, param, specs
from hrsg_core.signals import (
    STATUS_INVALID_INPUT,
    FaultEstimate,
    Measurement,
    StateEstimate,
    ValveCommand,
)
from hrsg_core.validation import (
    SAFETY_FILE,
    SAFETY_PREFIX,
    MeasurementValidator,
    Reason,
    ValidationConfig,
    Verdict,
)
from hrsg_plant_sim.model import load_model_config

NODE_NAME = "hrsg_controller"

SAFE_ACTIONS: tuple[str, ...] = ("fallback-pi", "hold", "fixed")


def is_safe_action_mode(mode: str) -> bool:
    """True for a command mode of the safe action (``<action>:<reason>``, e.g.
    ``hold:measurement-stale``), False for the inner controller's (``smc``, ``smc:phi0-...``)."""
    return mode.split(":", 1)[0] in SAFE_ACTIONS


@dataclass(frozen=True)
class SafetyConfig(ParamTable, node=NODE_NAME, prefix=SAFETY_PREFIX, checked=True):
    """The controller's ``safety`` sub-mapping (config/safety.yaml)."""

    safe_action: str = param("what to command when inputs are invalid or stale: fallback-pi "
                             "(plant PI, bumpless), hold (last command) or fixed "
                             "(fixed_opening_kg_s)", choices=SAFE_ACTIONS)
    fixed_opening_kg_s: float = param("valve opening of the fixed safe action and after "
                                      "hold_timeout_s without usable measurements, spray-flow "
                                      "equivalent, kg/s (must be <= the valve's u_max_kg_s)",
                                      0.0, 1.0e3)
    hold_timeout_s: float = param("longest time to hold the last command without a usable "
                                  "measurement before ramping to fixed_opening_kg_s, s (0: hold "
                                  "indefinitely)", 0.0, 86400.0)
    recovery_samples: int = param("consecutive good samples needed to leave the safe action "
                                  "(hysteresis), samples", 1, 100000)
    fault_max_age_samples: int = param("oldest usable fault estimate, in samples behind the "
                                       "measurement (older: phi_hat = 0, no compensation), "
                                       "samples", 0, 100000)
    phi_max: float = param("largest phi_hat used for compensation (bounds the gain "
                           "1/(1 - phi_hat)), dimensionless", 0.0, 0.999)
    max_abs_e1_c: float = param("largest plausible observer output error |e1|; above it the "
                                "state estimate is treated as diverged, degC", 0.01, 1000.0)


#: Declared ROS parameters of the controller's ``safety`` sub-mapping (config/safety.yaml).
PARAMETER_SPECS: tuple[ParamSpec, ...] = specs(SafetyConfig, SAFETY_PREFIX)


@dataclass(frozen=True)
class ControllerSafetyConfig:
    """Everything :class:`SafeController` is configured with from config/safety.yaml."""

    validation: ValidationConfig
    safety: SafetyConfig


def load_controller_safety_config(path: str | Path | None = None,
                                  u_max_kg_s: float | None = None) -> ControllerSafetyConfig:
    """The ``hrsg_controller`` section of config/safety.yaml (or ``path``).

    ``u_max_kg_s`` (valve range, for the validator) defaults to config/plant.yaml's.
    """
    file = Path(path) if path is not None else config_path(SAFETY_FILE)
    params = load_ros_parameters(NODE_NAME, file)
    unknown = sorted(k for k in params if k not in ("validation", "safety"))
    if unknown:
        raise ConfigError(file, f"{NODE_NAME}.{unknown[0]}",
                          "unknown key (allowed: ['safety', 'validation'])")
    if u_max_kg_s is None:
        u_max_kg_s = load_model_config().valve.u_max_kg_s
    return ControllerSafetyConfig(
        validation=ValidationConfig.from_params(params, u_max_kg_s, file, NODE_NAME),
        safety=SafetyConfig.from_params(params, file, NODE_NAME),
    )


class Controller(Protocol):
    """What B's controllers provide (hrsg_controller.base.Controller)."""

    def step(self, meas: Measurement, est: StateEstimate, phi_hat: float,
             x1_ref_c: float) -> ValveCommand: ...

    def reset(self, u_init_kg_s: float | None = None) -> None: ...


def bumpless_init(controller: Any, u_kg_s: float) -> None:
    """Reset ``controller`` so that its next output continues from ``u_kg_s``.

    hrsg_controller's controllers take ``reset(u_init_kg_s)``: the integrator (PI) or the
    equivalent-control term (default SMC) is set so that the output equals ``u_kg_s`` at zero
    error. A controller whose ``reset`` takes no argument is reset plainly (then the rate
    limiter alone smooths the switch).
    """
    try:
        controller.reset(u_kg_s)
    except TypeError:
        controller.reset()


def _finite(value: Any) -> bool:
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError, OverflowError):
        return False


class SafeController:
    """Wraps ``inner`` with validation, fallback, hysteresis, clamp and rate limit (module doc).

    ``cfg``: :class:`ControllerSafetyConfig`. ``u_max_kg_s``, ``rate_limit_kg_s2``: the valve's
    range and stroke rate (config/plant.yaml). ``fallback_factory``: returns a fresh PI
    controller (same step interface) for ``fallback-pi``; may be None for ``hold``/``fixed``.
    """

    def __init__(self, inner: Controller, cfg: ControllerSafetyConfig, u_max_kg_s: float,
                 rate_limit_kg_s2: float,
                 fallback_factory: Callable[[], Controller] | None = None) -> None:
        if not (_finite(u_max_kg_s) and u_max_kg_s > 0.0):
            raise ConfigError("SafeController", "u_max_kg_s", f"must be > 0, got {u_max_kg_s}")
        if not (_finite(rate_limit_kg_s2) and rate_limit_kg_s2 > 0.0):
            raise ConfigError("SafeController", "rate_limit_kg_s2",
                              f"must be > 0, got {rate_limit_kg_s2}")
        s = cfg.safety
        if s.fixed_opening_kg_s > u_max_kg_s:
            raise ConfigError("SafeController", "safety.fixed_opening_kg_s",
                              f"{s.fixed_opening_kg_s} is outside the valve range "
                              f"[0, {u_max_kg_s}]")
        if s.safe_action == "fallback-pi" and fallback_factory is None:
            raise ConfigError("SafeController", "safety.safe_action",
                              "fallback-pi needs a fallback_factory (hrsg_controller.factory)")
        self.inner = inner
        self.cfg = cfg
        self.u_max_kg_s = float(u_max_kg_s)
        self.rate_limit_kg_s2 = float(rate_limit_kg_s2)
        self.fallback_factory = fallback_factory
        if cfg.validation.u_max_kg_s != self.u_max_kg_s:
            cfg = replace(cfg, validation=replace(cfg.validation, u_max_kg_s=self.u_max_kg_s))
            self.cfg = cfg
        self.validator = MeasurementValidator(cfg.validation)
        # Built once, here, so a bad fallback configuration fails at start-up, not mid-run.
        self._fallback_ctrl: Controller | None = (
            fallback_factory() if s.safe_action == "fallback-pi" and fallback_factory is not None
            else None)
        self.reset()

    # -- state -----------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget everything: validator, last command, degraded state, counters; reset inner."""
        self.validator.reset()
        self._safe_reset(self.inner)
        self._u_last: float | None = None
        self._last_index = 0
        self._last_dt_s: float | None = None
        self._last_now_s: float | None = None
        self._degraded = False
        self._degraded_reason = ""
        self._good_run = 0
        self._unusable_since_s: float | None = None
        self._fallback: Controller | None = None
        self.counters: dict[str, int] = {
            "samples": 0, "normal": 0, "degraded": 0, "phi_dropped": 0, "fallback_engaged": 0,
            "recoveries": 0, "inner_failures": 0, "fallback_failures": 0, "rate_limited": 0,
            "clamped": 0, "hold_timeout_samples": 0,
        }

    @property
    def degraded(self) -> bool:
        """True while the safe action is in control."""
        return self._degraded

    @property
    def degraded_reason(self) -> str:
        """Why the controller is (or last was) degraded, e.g. ``measurement-non-finite``."""
        return self._degraded_reason

    @property
    def fallback_engaged(self) -> bool:
        """True while the fallback PI is running."""
        return self._degraded and self._fallback is not None

    @property
    def last_command_kg_s(self) -> float | None:
        """The last command output (None before the first)."""
        return self._u_last

    @staticmethod
    def _safe_reset(controller: Any) -> None:
        """``controller.reset()`` (bumpless from the valve's command at its next sample)."""
        try:
            controller.reset()
        except Exception:  # noqa: BLE001 - a broken reset must not break the safety layer
            pass

    # -- helpers ---------------------------------------------------------------------------
    def _dt_s(self, meas: Measurement | None, verdict_ok: bool, now_s: float) -> float:
        if verdict_ok and meas is not None and _finite(meas.dt_s) and meas.dt_s > 0.0:
            return float(meas.dt_s)
        if self._last_dt_s is not None:
            return self._last_dt_s
        if self._last_now_s is not None and _finite(now_s) and now_s > self._last_now_s:
            return float(now_s - self._last_now_s)
        return self.cfg.validation.dt_min_s

    def _limit(self, target: float, dt_s: float) -> tuple[float, bool]:
        """Clamp to [0, u_max] and rate-limit against the last command."""
        saturated = False
        if not _finite(target):
            target = (self._u_last if self._u_last is not None
                      else self.cfg.safety.fixed_opening_kg_s)
            saturated = True
        u = float(target)
        if u < 0.0 or u > self.u_max_kg_s:
            u = min(self.u_max_kg_s, max(0.0, u))
            saturated = True
            self.counters["clamped"] += 1
        if self._u_last is not None:
            step = self.rate_limit_kg_s2 * dt_s
            if u > self._u_last + step:
                u, saturated = self._u_last + step, True
                self.counters["rate_limited"] += 1
            elif u < self._u_last - step:
                u, saturated = self._u_last - step, True
                self.counters["rate_limited"] += 1
        u = min(self.u_max_kg_s, max(0.0, u))
        return u, saturated

    def _emit(self, index: int, target: float, v_unclamped: float, phi_used: float, mode: str,
              inner_saturated: bool, dt_s: float) -> ValveCommand:
        u, saturated = self._limit(target, dt_s)
        self._u_last = u
        v = float(v_unclamped) if _finite(v_unclamped) else u
        return ValveCommand(sample_index=index, u_kg_s=u, v_unclamped_kg_s=v,
                            phi_hat_used=phi_used if _finite(phi_used) else 0.0, mode=mode,
                            saturated=bool(saturated or inner_saturated))

    def _enter_degraded(self, reason: str) -> None:
        if not self._degraded:
            self.counters["degraded"] += 1
        self._degraded = True
        self._degraded_reason = reason
        self._good_run = 0

    def _phi_for(self, meas: Measurement, fault: FaultEstimate | None) -> tuple[float, str]:
        """phi_hat to compensate with and, if dropped, why ('' when used)."""
        if fault is None:
            return 0.0, "fault-missing"
        phi = getattr(fault, "phi_hat", math.nan)
        if not _finite(phi):
            return 0.0, "fault-non-finite"
        if getattr(fault, "status", None) == STATUS_INVALID_INPUT:
            return 0.0, "fault-invalid"
        index = getattr(fault, "sample_index", None)
        if not isinstance(index, int) or isinstance(index, bool):
            return 0.0, "fault-invalid"
        age = meas.sample_index - index
        if age < 0:
            return 0.0, "fault-future"
        if age > self.cfg.safety.fault_max_age_samples:
            return 0.0, "fault-stale"
        return min(self.cfg.safety.phi_max, max(0.0, float(phi))), ""

    def _estimate_problem(self, meas: Measurement, est: StateEstimate | None) -> str:
        if est is None:
            return "estimate-missing"
        if getattr(est, "sample_index", None) != meas.sample_index:
            return "estimate-stale"
        if getattr(est, "valid", False) is not True:
            return "estimate-invalid"
        if not (_finite(est.x1_hat_c) and _finite(est.x2_hat_c)):
            return "estimate-non-finite"
        e1 = est.e1_c
        if _finite(e1) and abs(float(e1)) > self.cfg.safety.max_abs_e1_c:
            return "estimate-diverged"
        return ""

    def _call(self, controller: Any, meas: Measurement, est: StateEstimate | None, phi: float,
              x1_ref_c: float) -> ValveCommand | None:
        """The controller's command, or None if it raised or returned a non-finite command."""
        try:
            cmd = controller.step(meas, est, phi, x1_ref_c)
        except Exception:  # noqa: BLE001 - any failure of a controller is a fault to handle
            return None
        if not isinstance(cmd, ValveCommand) or not _finite(cmd.u_kg_s):
            return None
        return cmd

    # -- safe actions ----------------------------------------------------------------------
    def _safe_action(self, meas: Measurement | None, est: StateEstimate | None,
                     x1_ref_c: float, measurement_usable: bool, now_s: float, dt_s: float,
                     index: int, reason: str) -> ValveCommand:
        s = self.cfg.safety
        action = s.safe_action
        u_prev = self._u_last if self._u_last is not None else s.fixed_opening_kg_s
        if measurement_usable:
            self._unusable_since_s = None
        elif self._unusable_since_s is None:
            self._unusable_since_s = now_s
        timed_out = (not measurement_usable and s.hold_timeout_s > 0.0
                     and _finite(now_s) and self._unusable_since_s is not None
                     and now_s - self._unusable_since_s > s.hold_timeout_s)
        if timed_out:
            self.counters["hold_timeout_samples"] += 1
            return self._emit(index, s.fixed_opening_kg_s, s.fixed_opening_kg_s, 0.0,
                              f"fixed:{reason}", False, dt_s)
        if action == "fixed":
            return self._emit(index, s.fixed_opening_kg_s, s.fixed_opening_kg_s, 0.0,
                              f"fixed:{reason}", False, dt_s)
        if action == "fallback-pi" and measurement_usable and meas is not None:
            if self._fallback is None:
                self._start_fallback(u_prev, meas, x1_ref_c)
            if self._fallback is not None:
                cmd = self._call(self._fallback, meas, est, 0.0, x1_ref_c)
                if cmd is not None:
                    return self._emit(index, cmd.u_kg_s, cmd.v_unclamped_kg_s, 0.0,
                                      f"fallback-pi:{reason}", cmd.saturated, dt_s)
                self.counters["fallback_failures"] += 1
                self._fallback = None          # re-engaged (reset bumplessly) next sample
        # hold, or fallback-pi without a usable measurement (its integrator stays frozen)
        return self._emit(index, u_prev, u_prev, 0.0, f"hold:{reason}", False, dt_s)

    def _start_fallback(self, u_prev: float, meas: Measurement, x1_ref_c: float) -> None:
        """Engage the fallback PI, initialised bumplessly from the last command."""
        pi = self._fallback_ctrl
        if pi is None:
            return
        try:
            bumpless_init(pi, u_prev)
        except Exception:  # noqa: BLE001
            self.counters["fallback_failures"] += 1
            return
        self._fallback = pi
        self.counters["fallback_engaged"] += 1

    # -- the per-sample step ---------------------------------------------------------------
    def step(self, meas: Measurement, est: StateEstimate | None, fault: FaultEstimate | None,
             x1_ref_c: float, now_s: float | None = None,
             x1_diagnosed_faulty: bool = False) -> ValveCommand:
        """Command for sample ``meas.sample_index`` (module docstring). Never raises.

        ``now_s``: caller's clock in s (default ``meas.t_s``), used for staleness and
        ``hold_timeout_s``. ``fault`` None means no fault estimate is available.
        ``x1_diagnosed_faulty``: the valve diagnosis judged the outlet transmitter faulty
        (:func:`hrsg_controller.authority.x1_diagnosed_faulty`): the measurement is treated as
        unusable, as one the validator rejects (reason ``measurement-x1-diagnosed``).
        """
        self.counters["samples"] += 1
        if now_s is None:
            now_s = meas.t_s if _finite(getattr(meas, "t_s", math.nan)) else (
                self._last_now_s if self._last_now_s is not None else 0.0)
        verdict: Verdict = self.validator.check(meas, now_s)
        raw_index = getattr(meas, "sample_index", None)
        index = raw_index if isinstance(raw_index, int) and not isinstance(raw_index, bool) \
            and raw_index >= 0 else self._last_index
        dt_s = self._dt_s(meas, verdict.ok, now_s)
        if verdict.ok:
            self._last_dt_s = dt_s
        if _finite(now_s):
            self._last_now_s = float(now_s)
        self._last_index = index
        if verdict.ok and self._u_last is None and _finite(meas.u_cmd_kg_s):
            self._u_last = min(self.u_max_kg_s, max(0.0, float(meas.u_cmd_kg_s)))
        ref_ok = _finite(x1_ref_c)
        if not verdict.ok or x1_diagnosed_faulty:
            self._enter_degraded(f"measurement-{verdict.code}" if not verdict.ok
                                 else "measurement-x1-diagnosed")
            return self._safe_action(meas, est, x1_ref_c, False, now_s, dt_s, index,
                                     self._degraded_reason)
        if not ref_ok:
            self._enter_degraded("setpoint-non-finite")
            return self._safe_action(meas, est, x1_ref_c, False, now_s, dt_s, index,
                                     self._degraded_reason)
        self._unusable_since_s = None
        problem = self._estimate_problem(meas, est)
        phi, phi_reason = self._phi_for(meas, fault)
        if problem:
            self._enter_degraded(problem)
            return self._safe_action(meas, est, x1_ref_c, True, now_s, dt_s, index, problem)
        if self._degraded:
            self._good_run += 1
            if self._good_run < self.cfg.safety.recovery_samples:
                return self._safe_action(meas, est, x1_ref_c, True, now_s, dt_s, index,
                                         "recovering")
            self._leave_degraded(meas, x1_ref_c)
        inner_cmd = self._call(self.inner, meas, est, phi, x1_ref_c)
        if inner_cmd is None:
            self.counters["inner_failures"] += 1
            self._enter_degraded("inner-failure")
            return self._safe_action(meas, est, x1_ref_c, True, now_s, dt_s, index,
                                     "inner-failure")
        self.counters["normal"] += 1
        mode = inner_cmd.mode or "inner"
        if phi_reason:
            self.counters["phi_dropped"] += 1
            mode = f"{mode}:phi0-{phi_reason}"
        # phi_hat_used: what the inner controller used (smc-nofault ignores phi: 0)
        used = inner_cmd.phi_hat_used if _finite(inner_cmd.phi_hat_used) else phi
        return self._emit(index, inner_cmd.u_kg_s, inner_cmd.v_unclamped_kg_s, used, mode,
                          inner_cmd.saturated, dt_s)

    def _leave_degraded(self, meas: Measurement, x1_ref_c: float) -> None:
        """Hand back to the inner controller, reset bumplessly from the last command."""
        self._degraded = False
        self._good_run = 0
        self._fallback = None
        self.counters["recoveries"] += 1
        try:
            if self._u_last is not None:
                bumpless_init(self.inner, self._u_last)
            else:
                self.inner.reset()
        except Exception:  # noqa: BLE001 - a broken reset shows up as an inner failure next
            pass

    def tick(self, now_s: float) -> ValveCommand | None:
        """Timer check between samples: if the measurement stream is stale (no accepted sample
        for ``validation.stale_multiple * dt_s``) return the safe command for it (mode
        ``<action>:measurement-stale``, sample_index of the last sample), else None.

        Before the first accepted sample returns None: there is nothing to take over from.
        """
        verdict = self.validator.check_age(now_s)
        if verdict.ok or verdict.reason == Reason.NO_DATA:
            return None
        self._enter_degraded("measurement-stale")
        dt_s = self._dt_s(None, False, now_s)
        if self._last_now_s is not None and _finite(now_s) and now_s > self._last_now_s:
            dt_s = float(now_s - self._last_now_s)
        if _finite(now_s):
            self._last_now_s = float(now_s)
        return self._safe_action(None, None, math.nan, False, now_s, dt_s, self._last_index,
                                 "measurement-stale")
