"""Divergence guard and checkpointing around the online PINN (:class:`PinnFaultEstimator`).

ROS-free. :class:`GuardedEstimator` has the estimator's interface (``step(meas, est) ->
FaultEstimate``) and adds a second line of defence on top of the estimator's own per-step guard.
After every ``estimator.step`` it judges the result; a *bad* one (exception, non-finite phi_hat,
loss or weights, weights above ``weight_norm_max`` or growing faster than ``weight_growth_max``,
phi_hat outside ``[0, phi_max]`` or faster than ``max_phi_rate_per_s``) restores the
estimator's complete state to the last good sample and returns the last good estimate with
``status = STATUS_RESTORED``; after ``max_consecutive_restores`` in a row, ``confidence = 0``.
A good result is passed through unchanged and becomes the new restore point.

Checkpointing: every ``checkpoint_interval_samples`` good samples and on :meth:`checkpoint`,
written atomically (``torch.save``, fsync, ``os.replace``); :meth:`resume_from` loads it with
``torch.load(weights_only=True)``.

The checks with their reasons and why the state is restored whole: docs/method-notes.md,
"Safety layer", ``hrsg_pinn/guard.py``.
"""
from __future__ import annotations

import copy
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol

import torch

from hrsg_core.params import load_ros_parameters
from hrsg_core.paths import config_path
from hrsg_core.schema import ParamSpec, ParamTable, param, specs
from hrsg_core.signals import STATUS_RESTORED, FaultEstimate, Measurement, StateEstimate
from hrsg_core.validation import SAFETY_FILE, SAFETY_PREFIX

NODE_NAME = "hrsg_pinn"
CHECKPOINT_KIND = "hrsg_pinn_guard_checkpoint"
#: 2: the estimator's raw rows carry the measured x2 (hrsg_pinn.residual.RAW_WIDTH columns)
CHECKPOINT_VERSION = 2

@dataclass(frozen=True)
class GuardConfig(ParamTable, node=NODE_NAME, prefix=SAFETY_PREFIX, checked=True):
    """The PINN's ``safety`` sub-mapping (config/safety.yaml)."""

    phi_max: float = param("upper end of the plausible band [0, phi_max] of phi_hat; outside it "
                           "the last good weights are restored, dimensionless", 0.0, 1.0)
    max_phi_rate_per_s: float = param("largest plausible |d phi_hat / dt|, 1/s", 1.0e-6, 1.0e3)
    weight_norm_max: float = param("largest plausible L2 norm of all network weights and biases, "
                                   "dimensionless", 1.0e-3, 1.0e9)
    weight_growth_max: float = param("largest plausible growth factor of the weight norm from one "
                                     "good sample to the next, judged against max(last good "
                                     "norm, weight_norm_floor), dimensionless", 1.0, 1.0e6)
    weight_norm_floor: float = param("norm below which growth is not judged relatively (a "
                                     "near-zero norm doubles on any ordinary step), "
                                     "dimensionless", 0.0, 1.0e6)
    max_consecutive_restores: int = param("restores in a row after which the estimate is "
                                          "published with confidence 0 and the health is ERROR",
                                          1, 100000)
    checkpoint_interval_samples: int = param("write a checkpoint every this many good samples, "
                                             "samples (0: never)", 0, 10_000_000)
    checkpoint_path: str = param("checkpoint file (torch.save); empty: no checkpoints")


#: Declared ROS parameters of the PINN's ``safety`` sub-mapping (config/safety.yaml).
PARAMETER_SPECS: tuple[ParamSpec, ...] = specs(GuardConfig, SAFETY_PREFIX)


def load_guard_config(path: str | Path | None = None) -> GuardConfig:
    """The ``hrsg_pinn`` safety section of config/safety.yaml (or ``path``)."""
    file = Path(path) if path is not None else config_path(SAFETY_FILE)
    return GuardConfig.from_params(load_ros_parameters(NODE_NAME, file), file)


class CheckpointError(RuntimeError):
    """A checkpoint file is missing, unreadable, of another kind/version, or does not fit the
    estimator (other formulation or network size)."""


class Estimator(Protocol):
    """What :class:`hrsg_pinn.estimator.PinnFaultEstimator` provides."""

    def step(self, meas: Measurement, est: StateEstimate) -> FaultEstimate: ...

    def state_dict(self) -> dict[str, Any]:
        """A snapshot made of fresh copies (later steps must not change it)."""
        ...

    def load_state_dict(self, d: Mapping[str, Any]) -> None: ...


def weight_norm(estimator: Any) -> float:
    """L2 norm of the PINN's network weights and biases.

    Taken from the estimator's flat weight tensor ``theta`` (hrsg_pinn.estimator keeps all of
    eq. 4's W in one tensor), else from the parameters of an ``nn.Module`` attribute ``net``,
    else from the ``theta``/``net`` entries of its ``state_dict()``. inf if not finite.
    """
    tensors: list[torch.Tensor] = []
    theta = getattr(estimator, "theta", None)
    net = getattr(estimator, "net", None)
    if isinstance(theta, torch.Tensor):
        tensors = [theta.detach()]
    elif net is not None and hasattr(net, "parameters"):
        tensors = [p.detach() for p in net.parameters()]
    else:
        state = estimator.state_dict()
        if isinstance(state.get("theta"), torch.Tensor):
            tensors = [state["theta"]]
        elif isinstance(state.get("net"), Mapping):
            tensors = [t for t in state["net"].values() if isinstance(t, torch.Tensor)]
    total = 0.0
    for t in tensors:
        total += float((t.double() ** 2).sum())
    return math.sqrt(total) if math.isfinite(total) else math.inf


def _finite(value: Any) -> bool:
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError, OverflowError):
        return False


def atomic_torch_save(obj: Any, path: str | Path) -> None:
    """``torch.save(obj)`` to ``path`` atomically: temp file in the same directory, flush,
    fsync, ``os.replace``, fsync of the directory (best effort)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            torch.save(obj, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    try:
        dir_fd = os.open(target.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    except OSError:
        pass


class GuardedEstimator:
    """``estimator`` plus divergence detection, restore and checkpoints (module docstring)."""

    def __init__(self, estimator: Estimator, cfg: GuardConfig) -> None:
        self.estimator = estimator
        self.cfg = cfg
        self._good_state: dict[str, Any] = copy.deepcopy(estimator.state_dict())
        self._good_norm = weight_norm(estimator)
        phi0 = float(getattr(estimator, "phi_hat", 0.0))
        self._last_good: FaultEstimate | None = None
        self._last_good_phi = phi0 if _finite(phi0) else 0.0
        self._last_good_t_s: float | None = None
        self._good_since_checkpoint = 0
        self.consecutive_restores = 0
        self.last_bad_reason = ""
        self.last_checkpoint_error = ""
        self.counters: dict[str, int] = {
            "samples": 0, "good": 0, "restores": 0, "exception": 0, "phi-non-finite": 0,
            "loss-non-finite": 0, "weights-exploding": 0, "weights-growth": 0,
            "phi-out-of-band": 0, "phi-rate": 0, "checkpoints": 0, "checkpoint_failures": 0,
            "inner_restores": 0,
        }

    # -- judging ---------------------------------------------------------------------------
    def _judge(self, fe: FaultEstimate, meas: Measurement) -> tuple[str, float]:
        """('' or the bad reason, current weight norm)."""
        norm = weight_norm(self.estimator)
        if not _finite(fe.phi_hat):
            return "phi-non-finite", norm
        if fe.learning_active and not _finite(fe.loss):
            return "loss-non-finite", norm
        if not math.isfinite(norm) or norm > self.cfg.weight_norm_max:
            return "weights-exploding", norm
        reference = max(self._good_norm, self.cfg.weight_norm_floor)
        if reference > 0.0 and norm > self.cfg.weight_growth_max * reference:
            return "weights-growth", norm
        phi = float(fe.phi_hat)
        if not (0.0 <= phi <= self.cfg.phi_max):
            return "phi-out-of-band", norm
        dt = float(meas.dt_s) if _finite(meas.dt_s) and meas.dt_s > 0.0 else math.nan
        if self._last_good_t_s is not None and _finite(meas.t_s):
            elapsed = float(meas.t_s) - self._last_good_t_s
            dt = max(dt, elapsed) if math.isfinite(dt) else elapsed
        if math.isfinite(dt) and dt > 0.0:
            if abs(phi - self._last_good_phi) > self.cfg.max_phi_rate_per_s * dt:
                return "phi-rate", norm
        return "", norm

    def step(self, meas: Measurement, est: StateEstimate) -> FaultEstimate:
        """The estimator's step, guarded (module docstring). Never raises."""
        self.counters["samples"] += 1
        try:
            fe = self.estimator.step(meas, est)
        except Exception:  # noqa: BLE001 - any failure of the learner is handled as divergence
            return self._restore(meas, "exception", math.nan, 0.0)
        if fe.status == STATUS_RESTORED:
            self.counters["inner_restores"] += 1
        reason, norm = self._judge(fe, meas)
        if reason:
            return self._restore(meas, reason, fe.loss, fe.excitation_kg_s)
        self._accept(fe, meas, norm)
        return fe

    def _accept(self, fe: FaultEstimate, meas: Measurement, norm: float) -> None:
        self.counters["good"] += 1
        self.consecutive_restores = 0
        # state_dict() is a snapshot of fresh copies (Estimator protocol): no deepcopy on the
        # per-sample path.
        self._good_state = self.estimator.state_dict()
        self._good_norm = norm
        self._last_good = fe
        self._last_good_phi = float(fe.phi_hat)
        if _finite(meas.t_s):
            self._last_good_t_s = float(meas.t_s)
        self._good_since_checkpoint += 1
        c = self.cfg
        if c.checkpoint_path and c.checkpoint_interval_samples > 0 \
                and self._good_since_checkpoint >= c.checkpoint_interval_samples:
            self.checkpoint(c.checkpoint_path)

    def _restore(self, meas: Measurement, reason: str, loss: float,
                 excitation: float) -> FaultEstimate:
        self.counters["restores"] += 1
        self.counters[reason] += 1
        self.consecutive_restores += 1
        self.last_bad_reason = reason
        try:
            self.estimator.load_state_dict(copy.deepcopy(self._good_state))
        except Exception:  # noqa: BLE001 - the snapshot came from this estimator; count it
            self.counters["exception"] += 1
        last = self._last_good
        confidence = last.confidence if last is not None else 0.0
        if self.consecutive_restores >= self.cfg.max_consecutive_restores:
            confidence = 0.0
        index = meas.sample_index if isinstance(meas.sample_index, int) else (
            last.sample_index if last is not None else 0)
        return FaultEstimate(sample_index=index, phi_hat=self._last_good_phi,
                             confidence=float(confidence), learning_active=False,
                             loss=float(loss) if _finite(loss) or loss != loss else math.nan,
                             excitation_kg_s=float(excitation) if _finite(excitation) else 0.0,
                             status=STATUS_RESTORED)

    # -- checkpoints -----------------------------------------------------------------------
    def _guard_state(self) -> dict[str, Any]:
        last = None if self._last_good is None else asdict(self._last_good)
        return {"last_good": last, "last_good_phi": self._last_good_phi,
                "last_good_t_s": self._last_good_t_s, "good_norm": self._good_norm,
                "consecutive_restores": self.consecutive_restores,
                "counters": dict(self.counters)}

    def checkpoint(self, path: str | Path | None = None) -> bool:
        """Write the last good state to ``path`` (default ``cfg.checkpoint_path``) atomically.

        Returns True on success; a failure (disk full, permissions) is counted and kept in
        :attr:`last_checkpoint_error`, never raised: losing a checkpoint must not stop the PINN.
        """
        target = path if path is not None else self.cfg.checkpoint_path
        if not target:
            return False
        payload = {"kind": CHECKPOINT_KIND, "version": CHECKPOINT_VERSION,
                   "estimator": self._good_state, "guard": self._guard_state()}
        try:
            atomic_torch_save(payload, target)
        except Exception as exc:  # noqa: BLE001
            self.counters["checkpoint_failures"] += 1
            self.last_checkpoint_error = f"{type(exc).__name__}: {exc}"
            return False
        self.counters["checkpoints"] += 1
        self._good_since_checkpoint = 0
        return True

    def resume_from(self, path: str | Path) -> int | None:
        """Load a checkpoint written by :meth:`checkpoint` into the estimator and the guard.

        Returns the sample_index of the last good estimate in it (None if none yet). Raises
        :class:`CheckpointError` (the estimator is left untouched) if the file is missing,
        unreadable, of another kind/version, or does not fit the estimator.
        """
        file = Path(path)
        try:
            payload = torch.load(file, map_location="cpu", weights_only=True)
        except FileNotFoundError:
            raise CheckpointError(f"{file}: checkpoint not found") from None
        except Exception as exc:  # noqa: BLE001 - torn/corrupt/unsafe file
            raise CheckpointError(f"{file}: unreadable checkpoint "
                                  f"({type(exc).__name__}: {exc})") from None
        if not isinstance(payload, dict) or payload.get("kind") != CHECKPOINT_KIND:
            raise CheckpointError(f"{file}: not a {CHECKPOINT_KIND}")
        if payload.get("version") != CHECKPOINT_VERSION:
            raise CheckpointError(f"{file}: checkpoint version {payload.get('version')!r}, "
                                  f"expected {CHECKPOINT_VERSION}")
        before = copy.deepcopy(self.estimator.state_dict())
        try:
            self.estimator.load_state_dict(payload["estimator"])
            guard = payload["guard"]
            last = guard["last_good"]
            self._last_good = FaultEstimate(**last) if last is not None else None
            self._last_good_phi = float(guard["last_good_phi"])
            t_good = guard["last_good_t_s"]
            self._last_good_t_s = None if t_good is None else float(t_good)
            self._good_norm = float(guard["good_norm"])
            self.consecutive_restores = int(guard["consecutive_restores"])
            counters = dict(guard["counters"])
        except Exception as exc:  # noqa: BLE001 - shape/formulation mismatch, missing keys
            self.estimator.load_state_dict(before)
            raise CheckpointError(f"{file}: does not fit this estimator "
                                  f"({type(exc).__name__}: {exc})") from None
        self.counters.update({k: int(v) for k, v in counters.items() if k in self.counters})
        self._good_state = copy.deepcopy(self.estimator.state_dict())
        self._good_since_checkpoint = 0
        return None if self._last_good is None else self._last_good.sample_index

    # -- passthroughs ----------------------------------------------------------------------
    @property
    def phi_hat(self) -> float:
        """The last good phi_hat."""
        return self._last_good_phi

    def state_dict(self) -> dict[str, Any]:
        """The estimator's state (for callers that treat the guard as the estimator)."""
        return self.estimator.state_dict()

    def load_state_dict(self, d: Mapping[str, Any]) -> None:
        self.estimator.load_state_dict(d)
        self._good_state = copy.deepcopy(self.estimator.state_dict())
        self._good_norm = weight_norm(self.estimator)
