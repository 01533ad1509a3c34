"""The virtual DCS's process side (no I/O): plant simulator, the DCS PID, the valve block, operator.

One :meth:`VirtualDcs.step` is one DCS cycle of ``dt_s`` (sim seconds):

1. the valve block decides its mode and output from the operator's permissive, the gateway's
   heartbeat and ``RemoteOut`` (:class:`~hrsg_virtual_dcs.valve_block.ValveBlock`) and the PID
   output of the previous cycle;
2. the plant integrates over the interval with that output (:meth:`Plant.apply`, the same core
   as the plant node) and measures the next sample;
3. the DCS PID (``pid`` of hrsg_controller.factory: the plant's regulatory PID, config/nodes.yaml)
   steps on the measurement and the operator setpoint; while the block is REMOTE its integrator
   is back-calculated so its output equals the block output (bumpless shed).

Operator actions (:class:`OperatorAction`: permissive on/off, setpoint) are applied at their
DCS time; tests and ``hrsg dcs-sim --script`` schedule them. The operator setpoint in force is
the measurement's ``setpoint_c`` (served as ``TIC-501.SP``) and the truth's ``x1_ref_c`` (what
the summary's errors are taken against). Every value is synthetic data.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hrsg_controller.factory import make_controller
from hrsg_controller.pid import PidController
from hrsg_core.config import ConfigError, finite_float
from hrsg_core.params import load_ros_parameters, read_yaml_file
from hrsg_core.paths import config_path
from hrsg_core.signals import Measurement, StateEstimate, Truth
from hrsg_dcs_gateway.advisory import NO_VALVE_CLASS
from hrsg_plant_sim.model import ModelConfig, load_model_config
from hrsg_plant_sim.plant import Plant
from hrsg_plant_sim.scenario import Scenario
from hrsg_virtual_dcs.valve_block import REMOTE, ValveBlock

#: Setpoints an operator script may set (degC); also the EURange of the setpoint tag.
SETPOINT_RANGE_C: tuple[float, float] = (300.0, 650.0)


@dataclass(frozen=True)
class OperatorAction:
    """At DCS time ``t_s``: ``permissive`` (bool) or ``setpoint_c`` (degC)."""

    t_s: float
    action: str
    value: float | bool


def load_operator_script(path: str | Path,
                         duration_s: float | None = None) -> list[OperatorAction]:
    """A YAML list of ``{t_s: .., permissive: true|false}`` / ``{t_s: .., setpoint_c: ..}``;
    ``t_s`` in [0, ``duration_s``) (the scenario's end; None: no upper bound)."""
    file = Path(path)
    doc = read_yaml_file(file)
    if not isinstance(doc, list):
        raise ConfigError(file, "(file)", "must be a YAML list of {t_s, permissive|setpoint_c}")
    out: list[OperatorAction] = []
    for i, item in enumerate(doc):
        key = f"[{i}]"
        if not isinstance(item, Mapping) or "t_s" not in item or len(item) != 2:
            raise ConfigError(file, key, f"must be {{t_s: .., permissive|setpoint_c: ..}}, "
                                         f"got {item!r}")
        t = finite_float(item["t_s"], file, f"{key}.t_s", "a time >= 0 in s")
        if t < 0.0 or (duration_s is not None and t >= duration_s):
            end = f", before the scenario's end ({duration_s:g} s)" if duration_s else ""
            raise ConfigError(file, f"{key}.t_s", f"must be >= 0 s{end}, got {t:g}")
        (name, value), = ((k, v) for k, v in item.items() if k != "t_s")
        if name == "permissive" and isinstance(value, bool):
            out.append(OperatorAction(t, name, value))
        elif name == "setpoint_c":
            sp = finite_float(value, file, f"{key}.setpoint_c", "a temperature in degC")
            lo, hi = SETPOINT_RANGE_C
            if not lo <= sp <= hi:
                raise ConfigError(file, f"{key}.setpoint_c",
                                  f"must be in [{lo:g}, {hi:g}] degC, got {sp}")
            out.append(OperatorAction(t, name, sp))
        else:
            raise ConfigError(file, f"{key}.{name}", f"unknown action or bad value {value!r} "
                                                    "(allowed: permissive: bool, setpoint_c: "
                                                    "degC)")
    return sorted(out, key=lambda a: a.t_s)


@dataclass
class DcsRecord:
    """Per DCS cycle, for the summary: sim time, truth, the x2 transmitter's reading, setpoints,
    block output, mode."""

    t_s: list[float] = field(default_factory=list)
    x1_c: list[float] = field(default_factory=list)
    x1_ref_c: list[float] = field(default_factory=list)
    out_kg_s: list[float] = field(default_factory=list)
    remote: list[bool] = field(default_factory=list)
    phi: list[float] = field(default_factory=list)
    pid_out_kg_s: list[float] = field(default_factory=list)
    remote_out_kg_s: list[float] = field(default_factory=list)
    heartbeat: list[int] = field(default_factory=list)
    phi_hat_advisory: list[float] = field(default_factory=list)
    health_advisory: list[int] = field(default_factory=list)
    valve_class_advisory: list[int] = field(default_factory=list)
    valve_leak_advisory_kg_s: list[float] = field(default_factory=list)
    x2_meas_c: list[float] = field(default_factory=list)   # x2 transmitter (NaN: none)

    def write_csv(self, path: Path) -> None:
        """One row per DCS cycle (SYNTHETIC data), columns as the fields."""
        cols = list(self.__dataclass_fields__)
        rows = zip(*(getattr(self, c) for c in cols))
        lines = ["# SYNTHETIC data (hrsg virtual DCS)", ",".join(cols)]
        lines += [",".join(repr(float(v)) if not isinstance(v, bool) else str(int(v)) for v in r)
                  for r in rows]
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")


class VirtualDcs:
    """Plant + DCS PID + valve block of one scenario; :meth:`step` advances one cycle."""

    def __init__(self, scenario: Scenario, *, shed_timeout_s: float = 3.0,
                 model_cfg: ModelConfig | None = None,
                 controller_params: Mapping[str, Any] | None = None,
                 script: Sequence[OperatorAction] = (), permissive: bool = False) -> None:
        if not 0.0 < shed_timeout_s <= 600.0:
            raise ConfigError("--shed-timeout", str(shed_timeout_s), "must be in (0, 600] s")
        self.model_cfg = model_cfg if model_cfg is not None else load_model_config()
        self.scenario = scenario
        self.plant = Plant(scenario, self.model_cfg)
        params = (dict(controller_params) if controller_params is not None else
                  load_ros_parameters("hrsg_controller", config_path("nodes.yaml")))
        pid = make_controller("pid", "default", params, self.model_cfg)
        assert isinstance(pid, PidController)
        self.pid = pid
        valve = self.model_cfg.valve
        self.block = ValveBlock(shed_timeout_s, valve.u_max_kg_s, out_kg_s=self.plant.u_cmd_kg_s)
        self.permissive = permissive
        self.setpoint_override_c: float | None = None
        self.heartbeat = 0
        self.remote_out_kg_s = math.nan
        self.phi_hat_advisory = math.nan     # what the gateway last wrote to Advisory.PhiHat
        self.health_advisory = 0             # ... and to Advisory.Health (0 OK, 1 WARN, 2 ERROR)
        self.valve_class_advisory = NO_VALVE_CLASS   # ... Advisory.ValveClass (if mapped)
        self.valve_leak_advisory_kg_s = math.nan   # ... Advisory.ValveLeak, kg/s (if mapped)
        self._script = list(script)
        self.record = DcsRecord()
        self._measure()
        self.pid_out_kg_s = self._pid_step()
        self._record()

    @property
    def t_s(self) -> float:
        return self.meas.t_s

    @property
    def done(self) -> bool:
        return self.plant.done

    def setpoint_c(self) -> float:
        """The operator setpoint now: the scenario's profile unless the operator changed it."""
        if self.setpoint_override_c is not None:
            return self.setpoint_override_c
        return self.plant.setpoint_c

    def _measure(self) -> None:
        """The plant's sample, then the operator's actions due; the measurement and the truth
        carry the operator setpoint in force (:meth:`setpoint_c`)."""
        self.meas, self.truth = self.plant.measure()
        self._apply_script()          # at the new sample's time
        sp = self.setpoint_c()
        self.meas = replace(self.meas, setpoint_c=sp)
        self.truth = replace(self.truth, x1_ref_c=sp)

    def _apply_script(self) -> None:
        while self._script and self._script[0].t_s <= self.t_s + 1e-9:
            a = self._script.pop(0)
            if a.action == "permissive":
                self.permissive = bool(a.value)
            else:
                self.setpoint_override_c = float(a.value)

    def _pid_step(self) -> float:
        m = self.meas
        no_estimate = StateEstimate(m.sample_index, m.x1_c, math.nan, 0.0, 0.0, valid=False)
        cmd = self.pid.step(m, no_estimate, 0.0, self.setpoint_c())
        if self.block.mode == REMOTE and math.isfinite(cmd.v_unclamped_kg_s):
            # back-calculation: the PID's output follows the block output while REMOTE
            u = self.block.out_kg_s
            pid = self.pid
            pid.integral_kg_s = min(pid.output.u_max_kg_s,
                                    max(0.0, pid.integral_kg_s + u - cmd.v_unclamped_kg_s))
            pid.output.last_u_kg_s = u
            return u
        return cmd.u_kg_s

    def _record(self) -> None:
        r, tr = self.record, self.truth
        r.t_s.append(tr.t_s)
        r.x1_c.append(tr.x1_c)
        r.x2_meas_c.append(self.meas.x2_c)
        r.x1_ref_c.append(tr.x1_ref_c)
        r.out_kg_s.append(self.block.out_kg_s)
        r.remote.append(self.block.mode == REMOTE)
        r.phi.append(tr.phi)
        r.pid_out_kg_s.append(self.pid_out_kg_s)
        r.remote_out_kg_s.append(self.remote_out_kg_s)
        r.heartbeat.append(self.heartbeat)
        r.phi_hat_advisory.append(self.phi_hat_advisory)
        r.health_advisory.append(self.health_advisory)
        r.valve_class_advisory.append(self.valve_class_advisory)
        r.valve_leak_advisory_kg_s.append(self.valve_leak_advisory_kg_s)

    def step(self) -> tuple[Measurement, Truth]:
        """One DCS cycle (module docstring); returns the new sample's measurement and truth."""
        u = self.block.update(self.t_s + self.plant.dt_s, self.permissive, self.heartbeat,
                              self.remote_out_kg_s, self.pid_out_kg_s)
        self.plant.apply(u)
        self._measure()
        self.pid_out_kg_s = self._pid_step()
        self._record()
        return self.meas, self.truth

    def summary(self, warmup_s: float | None = None) -> dict[str, Any]:
        """IAE/max error/within +-1 degC of the TRUE x1 after warm-up, sheds, REMOTE share;
        ``within_1c_pct`` is None when no sample is past the warm-up."""
        r = self.record
        t = np.asarray(r.t_s)
        warm = self.scenario.warmup_s if warmup_s is None else warmup_s
        sel = t >= warm
        err = np.abs(np.asarray(r.x1_c) - np.asarray(r.x1_ref_c))[sel]
        dt = self.plant.dt_s
        b = self.block
        return {"synthetic": True, "scenario": self.scenario.name, "samples": int(t.size),
                "iae_c_s": float(err.sum() * dt), "max_error_c": float(err.max(initial=0.0)),
                "within_1c_pct": float(100.0 * np.mean(err <= 1.0)) if err.size else None,
                "remote_pct": float(100.0 * np.mean(r.remote)) if r.remote else 0.0,
                "entries_t_s": list(b.entries),
                "sheds": [{"t_s": s.t_s, "reason": s.reason, "out_before_kg_s": s.out_before_kg_s,
                           "out_after_kg_s": s.out_after_kg_s} for s in b.sheds]}
