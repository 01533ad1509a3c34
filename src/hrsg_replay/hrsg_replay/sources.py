"""The measurement-source interface, the simulator behind it, and recorded samples (ROS-free).

:class:`MeasurementSource` serves the closed loop (:meth:`~MeasurementSource.measure`, then
:meth:`~MeasurementSource.apply`) and open-loop replay (:meth:`~MeasurementSource.samples`).
A :class:`RecordedSource` (bag: :mod:`hrsg_replay.bag_source`, historian CSV:
:mod:`hrsg_replay.csv_source`) holds only the samples :class:`SampleKeeper` kept: valid per
:class:`~hrsg_core.validation.MeasurementValidator` (config/safety.yaml, section
``hrsg_observer``) and later than the previous kept one, renumbered 0, 1, 2, ...; every other
sample is listed in ``skipped`` with its source index, time and reason. ``t_s`` keeps the
source's time, so a skipped stretch is a gap (:meth:`MeasurementSource.gaps`).
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from hrsg_core.signals import (
    SOURCE_SIMULATOR,
    FaultEstimate,
    Measurement,
    StateEstimate,
    Truth,
    ValveCommand,
)
from hrsg_core.validation import MeasurementValidator, load_validation_config
from hrsg_plant_sim.model import load_model_config

#: Section of config/safety.yaml whose ``validation`` limits decide which samples are kept.
VALIDATION_NODE = "hrsg_observer"

# --------------------------------------------------------------------------------------------
# Samples
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ReplaySample:
    """One kept sample of a replay: the measurement and what the recording has of that sample.

    ``index``: replay index (= ``meas.sample_index`` and every recorded signal's), 0, 1, 2, ...
    ``source_index``: the sample's index in the source (bag sample_index, CSV grid index).
    """

    index: int
    source_index: int
    meas: Measurement
    truth: Truth | None = None
    state: StateEstimate | None = None
    fault: FaultEstimate | None = None
    command: ValveCommand | None = None


@dataclass(frozen=True)
class SkippedSample:
    """A source sample that was not replayed: its source index, time and why."""

    source_index: int
    t_s: float
    reason: str
    detail: str = ""


@dataclass(frozen=True)
class ReplayGap:
    """A jump in time between two consecutive kept samples (skipped or missing samples)."""

    after_index: int          # replay index of the last sample before the gap
    t_before_s: float
    t_after_s: float
    missing_samples: int      # grid samples not replayed between them (round((dt_gap)/dt) - 1)

    @property
    def duration_s(self) -> float:
        return self.t_after_s - self.t_before_s


class MeasurementSource(ABC):
    """A stream of measurements, closed-loop (:meth:`measure` / :meth:`apply`) or open-loop
    (:meth:`samples`). See the module docstring.

    Attributes: ``kind`` (``simulator`` | ``bag`` | ``csv``), ``source_code`` (the
    ``Measurement.source`` value it emits), ``synthetic`` (True unless the data is known to be
    plant data), ``description`` (one line for reports), ``skipped`` (samples not replayed).
    """

    kind: str = ""
    source_code: int = SOURCE_SIMULATOR
    synthetic: bool = True
    description: str = ""

    def __init__(self) -> None:
        self._k = 0
        self.skipped: list[SkippedSample] = []

    @property
    @abstractmethod
    def n_samples(self) -> int:
        """Number of samples the stream gives (k = 0 .. n_samples-1)."""

    @property
    @abstractmethod
    def dt_s(self) -> float:
        """Nominal sample period, s."""

    @property
    def k(self) -> int:
        """Index of the current sample (the one :meth:`measure` returns)."""
        return self._k

    @property
    def done(self) -> bool:
        return self._k >= self.n_samples

    @abstractmethod
    def measure(self) -> tuple[Measurement, Truth | None]:
        """Measurement and (if known) truth of the current sample; idempotent within a sample."""

    @abstractmethod
    def apply(self, u_cmd_kg_s: float) -> None:
        """The command for [t_k, t_k+1): the simulator integrates it, a replay ignores it;
        k += 1."""

    @abstractmethod
    def closing_truth(self) -> Truth | None:
        """Truth at sample ``n_samples`` (the spray over the last interval), if known."""

    @abstractmethod
    def samples(self) -> Iterator[ReplaySample]:
        """Open loop: every sample from the current one to the end (advances the stream)."""

    def gaps(self) -> list[ReplayGap]:
        """Jumps in ``t_s`` larger than 1.5 ``dt_s`` between consecutive samples (none for the
        simulator)."""
        return []


class SimulatorSource(MeasurementSource):
    """The simulated plant (:class:`~hrsg_plant_sim.plant.Plant`) behind the interface.

    :meth:`samples` runs it open loop with the valve command held at ``hold_command_kg_s``
    (default: the plant's initial steady-state command), e.g. to feed estimators without a
    controller; closed loop, :meth:`apply` passes the command to :meth:`Plant.apply`.
    """

    kind = "simulator"
    source_code = SOURCE_SIMULATOR
    synthetic = True

    def __init__(self, plant: Any, hold_command_kg_s: float | None = None) -> None:
        super().__init__()
        self.plant = plant
        self.description = f"simulator, scenario {plant.scenario.name} (synthetic)"
        self._hold = (plant.initial_state().u_cmd_kg_s if hold_command_kg_s is None
                      else float(hold_command_kg_s))

    @property
    def n_samples(self) -> int:
        return int(self.plant.n_samples)

    @property
    def dt_s(self) -> float:
        return float(self.plant.dt_s)

    @property
    def k(self) -> int:
        return int(self.plant.k)

    @property
    def done(self) -> bool:
        return bool(self.plant.done)

    def measure(self) -> tuple[Measurement, Truth | None]:
        return self.plant.measure()

    def apply(self, u_cmd_kg_s: float) -> None:
        self.plant.apply(u_cmd_kg_s)

    def closing_truth(self) -> Truth | None:
        p = self.plant
        if not p.done:
            return None
        n = p.n_samples
        return Truth(sample_index=n, t_s=n * p.dt_s, x1_c=p.x1_c, x2_c=p.x2_c, phi=p.phi_at(n),
                     leak_frac=p.leak_at(n), u_eff_kg_s=p.u_eff_kg_s, x1_ref_c=p.setpoint_c)

    def samples(self) -> Iterator[ReplaySample]:
        while not self.plant.done:
            meas, truth = self.plant.measure()
            k = meas.sample_index
            yield ReplaySample(index=k, source_index=k, meas=meas, truth=truth)
            self.plant.apply(self._hold)


class RecordedSource(MeasurementSource):
    """A replay source over a finished list of kept samples (bag or CSV). Open loop."""

    def __init__(self, kept: Sequence[ReplaySample], skipped: Sequence[SkippedSample],
                 dt_s: float, closing: Truth | None) -> None:
        super().__init__()
        self._samples = list(kept)
        self.skipped = list(skipped)
        self._dt_s = float(dt_s)
        self._closing = closing
        #: Commands passed to :meth:`apply` (closed-loop use), per replay index; never acted on.
        self.applied_commands: list[float] = []

    @property
    def n_samples(self) -> int:
        return len(self._samples)

    @property
    def dt_s(self) -> float:
        return self._dt_s

    def sample(self, k: int) -> ReplaySample:
        """The kept sample with replay index ``k``."""
        return self._samples[k]

    def all_samples(self) -> list[ReplaySample]:
        """Every kept sample (does not move the stream)."""
        return list(self._samples)

    def measure(self) -> tuple[Measurement, Truth | None]:
        if self.done:
            raise RuntimeError(f"{self.description}: finished ({self.n_samples} samples)")
        s = self._samples[self._k]
        return s.meas, s.truth

    def apply(self, u_cmd_kg_s: float) -> None:
        if self.done:
            raise RuntimeError(f"{self.description}: finished ({self.n_samples} samples)")
        self.applied_commands.append(float(u_cmd_kg_s))
        self._k += 1

    def closing_truth(self) -> Truth | None:
        return self._closing

    def samples(self) -> Iterator[ReplaySample]:
        while self._k < len(self._samples):
            s = self._samples[self._k]
            self._k += 1
            yield s

    def gaps(self) -> list[ReplayGap]:
        out: list[ReplayGap] = []
        dt = self._dt_s
        for a, b in zip(self._samples, self._samples[1:]):
            step = b.meas.t_s - a.meas.t_s
            if step > 1.5 * dt:
                out.append(ReplayGap(after_index=a.index, t_before_s=a.meas.t_s,
                                     t_after_s=b.meas.t_s,
                                     missing_samples=max(0, int(round(step / dt)) - 1)))
        return out


class SampleKeeper:
    """Validation + time order + renumbering shared by the bag and CSV sources."""

    def __init__(self, source_code: int, max_samples: int | None,
                 validation_file: str | Path | None) -> None:

        self.validator = MeasurementValidator(load_validation_config(
            VALIDATION_NODE, validation_file, u_max_kg_s=load_model_config().valve.u_max_kg_s))
        self.source_code = source_code
        self.max_samples = max_samples
        self.kept: list[ReplaySample] = []
        self.skipped: list[SkippedSample] = []
        self._last_t = -math.inf

    @property
    def full(self) -> bool:
        return self.max_samples is not None and len(self.kept) >= self.max_samples

    def skip(self, source_index: int, t_s: float, reason: str, detail: str = "") -> None:
        self.skipped.append(SkippedSample(source_index, t_s, reason, detail))

    def offer(self, meas: Measurement, truth: Truth | None = None,
              state: StateEstimate | None = None, fault: FaultEstimate | None = None,
              command: ValveCommand | None = None) -> bool:
        """Keep the sample (renumbered) if it is valid; returns whether it was kept."""
        src = int(meas.sample_index)
        verdict = self.validator.check(meas, now_s=meas.t_s)
        if not verdict.ok:
            self.skip(src, meas.t_s, f"invalid measurement ({verdict.code})",
                      verdict.detail)
            return False
        if not meas.t_s > self._last_t:
            self.skip(src, meas.t_s, "time not after the previous kept sample",
                      f"t_s = {meas.t_s} <= {self._last_t}")
            return False
        self._last_t = meas.t_s
        i = len(self.kept)
        self.kept.append(ReplaySample(
            index=i, source_index=src,
            meas=replace(meas, sample_index=i, source=self.source_code),
            truth=None if truth is None else replace(truth, sample_index=i),
            state=None if state is None else replace(state, sample_index=i),
            fault=None if fault is None else replace(fault, sample_index=i),
            command=None if command is None else replace(command, sample_index=i)))
        return True


__all__ = ["MeasurementSource", "SimulatorSource", "RecordedSource", "ReplaySample",
           "SkippedSample", "ReplayGap", "SampleKeeper"]
