"""Where the measurements come from: simulator, recorded bag, or DCS historian CSV (ROS-free).

One interface, :class:`MeasurementSource`, serves both uses of a measurement stream:

* **closed loop** (the plant node, the harness): per sample k (docs/CONTRACTS.md steps 1 and 5)
  ``meas_k, truth_k = source.measure()`` then ``source.apply(u_k)``. The simulator integrates
  eq. 2 with the command; a replay source ignores it (the recording's valve commands stay what
  they were: OPEN loop) and only advances to the next sample.
* **open-loop replay** (``hrsg replay``, :mod:`hrsg_replay.player`): :meth:`samples` iterates
  :class:`ReplaySample` objects, each with the measurement and, where the recording has them,
  the recorded truth, state estimate, fault estimate and valve command of the same sample.

Implementations: :class:`SimulatorSource` (a :class:`~hrsg_plant_sim.plant.Plant`),
:class:`CsvSource` (a historian export read by :mod:`hrsg_replay.dcs_csv`; :func:`open_csv_source`)
and, in hrsg_bringup (it reads bags with :mod:`hrsg_bags.bagio`, and this package never
depends on hrsg_bringup), :class:`hrsg_replay.bag_source.BagSource` (a rosbag2 MCAP directory
as written by ``hrsg run --record`` or ``python -m hrsg_bringup.tools.make_bags``).
:func:`hrsg_replay.bag_source.open_source` picks one from a ``kind:path`` spec.

Invalid samples are skipped, never passed on
---------------------------------------------
A replay source keeps only the samples that pass
:class:`~hrsg_core.validation.MeasurementValidator` (config/safety.yaml, section
``hrsg_observer``: finite, plausible ranges, not frozen) and whose time is after the previous kept
sample's; for a CSV also only those :mod:`~hrsg_replay.dcs_csv` marks valid (every required
signal present on the resampled grid). Every skipped sample is listed in
:attr:`MeasurementSource.skipped` with its source index, time and reason, so no estimator ever
sees a NaN. The kept samples are RENUMBERED 0, 1, 2, ... (``sample_index`` of the measurement and
of every recorded signal = the replay index) because the lockstep nodes process sample k only
after k-1; ``t_s`` keeps the source's time, so a skipped stretch is a jump in ``t_s``
(:meth:`MeasurementSource.gaps`). ``ReplaySample.source_index`` maps back to the source.

What the estimators do across such a gap (their own documented behaviour, nothing added here):
the SMO propagates eq. 3 over the whole interval ``t_k - t_{k-1}`` (more RK4 substeps as
needed) with the command of the first sample after the gap held and disturbances and output
linearly interpolated between the samples on both sides (a bridge, not a reset); the default
PINN sees a time step different from ``dt_s``, clears its Savitzky-Golay window, and holds
phi_hat (status HOLD) until the window has refilled (``sg_window_samples`` samples) so that no
derivative spans the hole; the paper PINN takes its finite difference over the longer interval.

Measurements from a replay source carry ``source = SOURCE_BAG`` (bag) or ``SOURCE_DCS_LOG``
(CSV); the cores do not read that field.
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from hrsg_core.signals import (
    SOURCE_DCS_LOG,
    SOURCE_SIMULATOR,
    Disturbances,
    FaultEstimate,
    Measurement,
    StateEstimate,
    Truth,
    ValveCommand,
)

#: Topic names of the graph (docs/CONTRACTS.md), as stored in bags.
TOPIC_MEASUREMENT = "/hrsg/measurement"
TOPIC_TRUTH = "/hrsg/truth"
TOPIC_STATE = "/hrsg/state_estimate"
TOPIC_FAULT = "/hrsg/fault_estimate"
TOPIC_COMMAND = "/hrsg/valve_command"
TOPIC_RECOMMENDATION = "/hrsg/valve_recommendation"

#: Section of config/safety.yaml whose ``validation`` limits decide which samples are kept.
VALIDATION_NODE = "hrsg_observer"

_NS = 1_000_000_000


# --------------------------------------------------------------------------------------------
# Message fields (plain dicts, as hrsg_bags.bagio's readers return them) -> signals
# --------------------------------------------------------------------------------------------
def stamp_seconds(fields: Mapping[str, Any]) -> float:
    """``header.stamp`` of a decoded message, in seconds."""
    st = fields["header"]["stamp"]
    return int(st["sec"]) + int(st["nanosec"]) / _NS


def measurement_from_fields(f: Mapping[str, Any]) -> Measurement:
    """A decoded ``hrsg_msgs/PlantMeasurement`` -> :class:`Measurement` (field for field, as
    :func:`hrsg_ros.convert.measurement_from_msg`; a test keeps the two equal)."""
    return Measurement(
        sample_index=int(f["sample_index"]), t_s=float(f["t_s"]), dt_s=float(f["dt_s"]),
        x1_c=float(f["x1_c"]),
        d=Disturbances(d1=float(f["d1_kg_s"]), d2=float(f["d2_kg_s"]), d3=float(f["d3_k_kg_s"]),
                       d4=float(f["d4_c"]), d5=float(f["d5_c"]), d6=float(f["d6_c_s"]),
                       d7=float(f["d7_kg_s"])),
        u_cmd_kg_s=float(f["u_cmd_kg_s"]), valve_pos_kg_s=float(f["valve_pos_kg_s"]),
        valve_pos_valid=bool(f["valve_pos_valid"]), source=int(f["source"]))


def truth_from_fields(f: Mapping[str, Any]) -> Truth:
    """A decoded ``hrsg_msgs/PlantTruth`` -> :class:`Truth` (``t_s`` from the stamp)."""
    return Truth(sample_index=int(f["sample_index"]), t_s=stamp_seconds(f), x1_c=float(f["x1_c"]),
                 x2_c=float(f["x2_c"]), phi=float(f["phi"]), leak_frac=float(f["leak_frac"]),
                 u_eff_kg_s=float(f["u_eff_kg_s"]), x1_ref_c=float(f["x1_ref_c"]))


def state_from_fields(f: Mapping[str, Any]) -> StateEstimate:
    """A decoded ``hrsg_msgs/StateEstimate`` -> :class:`StateEstimate`."""
    return StateEstimate(sample_index=int(f["sample_index"]), x1_hat_c=float(f["x1_hat_c"]),
                         x2_hat_c=float(f["x2_hat_c"]), e1_c=float(f["e1_c"]),
                         phi_hat_used=float(f["phi_hat_used"]), valid=bool(f["valid"]))


def fault_from_fields(f: Mapping[str, Any]) -> FaultEstimate:
    """A decoded ``hrsg_msgs/FaultEstimate`` -> :class:`FaultEstimate`."""
    return FaultEstimate(sample_index=int(f["sample_index"]), phi_hat=float(f["phi_hat"]),
                         confidence=float(f["confidence"]),
                         learning_active=bool(f["learning_active"]), loss=float(f["loss"]),
                         excitation_kg_s=float(f["excitation_kg_s"]), status=int(f["status"]))


def command_from_fields(f: Mapping[str, Any]) -> ValveCommand:
    """A decoded ``hrsg_msgs/ValveCommand`` -> :class:`ValveCommand`."""
    return ValveCommand(sample_index=int(f["sample_index"]), u_kg_s=float(f["u_kg_s"]),
                        v_unclamped_kg_s=float(f["v_unclamped_kg_s"]),
                        phi_hat_used=float(f["phi_hat_used"]), mode=str(f["mode"]),
                        saturated=bool(f["saturated"]), shadow=bool(f["shadow"]))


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
        """The command for [t_k, t_k+1); the simulator integrates it, a replay ignores it. k += 1."""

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
        from hrsg_core.validation import MeasurementValidator, load_validation_config

        self.validator = MeasurementValidator(load_validation_config(VALIDATION_NODE, validation_file))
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

    def offer(self, meas: Measurement, truth: Truth | None = None, state: StateEstimate | None = None,
              fault: FaultEstimate | None = None, command: ValveCommand | None = None) -> bool:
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


class CsvSource(RecordedSource):
    """A DCS historian CSV export, read and resampled by :func:`hrsg_replay.dcs_csv.read_dcs_csv`.

    ``report`` is the reader's :class:`~hrsg_replay.dcs_csv.DcsLogReport` (bad rows with line
    numbers, unknown tags, non-monotonic timestamps, gaps). Samples the reader marks invalid are
    skipped with the signals that were missing. ``synthetic`` is True when the file's leading
    ``#`` comment says SYNTHETIC (as bags/dcs_sample/ does); otherwise the data is assumed to be
    a real export.
    """

    kind = "csv"
    source_code = SOURCE_DCS_LOG

    def __init__(self, path: str | Path, tag_map: Any = None, *, dt_s: float | None = None,
                 method: str | None = None, max_samples: int | None = None,
                 validation_file: str | Path | None = None) -> None:
        from hrsg_replay.dcs_csv import REQUIRED_SIGNALS, load_tag_map, read_dcs_csv

        self.path = Path(path)
        tmap = tag_map if tag_map is not None else load_tag_map()
        self.tag_map = tmap
        self.result = read_dcs_csv(self.path, tmap, dt_s=dt_s, method=method)
        self.report = self.result.report
        keeper = SampleKeeper(self.source_code, max_samples, validation_file)
        for k, meas in enumerate(self.result.measurements):
            if keeper.full:
                break
            if not self.result.valid[k]:
                missing = [s for s in REQUIRED_SIGNALS if not self.result.signal_valid[s][k]]
                keeper.skip(k, meas.t_s, "missing signals", ", ".join(missing))
                continue
            keeper.offer(meas)
        self.synthetic = _says_synthetic(self.path)
        self.description = (f"DCS export {self.path.name}"
                            + (" — SYNTHETIC data" if self.synthetic else " (plant data)"))
        dt = self.result.measurements[0].dt_s if self.result.measurements else tmap.dt_s
        super().__init__(keeper.kept, keeper.skipped, dt, None)

    @property
    def t0_epoch_s(self) -> float | None:
        """Epoch time of t_s = 0 (the export's first kept timestamp)."""
        return self.report.t0_epoch_s


def _says_synthetic(path: Path, max_lines: int = 20) -> bool:
    try:
        with path.open(encoding="utf-8-sig", errors="replace") as fh:
            for _ in range(max_lines):
                line = fh.readline()
                if not line:
                    break
                if not line.lstrip().startswith("#"):
                    break
                if "synthetic" in line.lower():
                    return True
    except OSError:
        return False
    return False


def open_csv_source(path: str | Path, *, tags: str | Path | None = None,
                    max_samples: int | None = None,
                    validation_file: str | Path | None = None) -> CsvSource:
    """A :class:`CsvSource` over ``path``. ``tags``: the tag map file (default
    config/dcs_tags.yaml). Bags (``bag:DIR``) are opened by
    :func:`hrsg_replay.bag_source.open_source`, which handles both kinds of spec."""
    from hrsg_replay.dcs_csv import load_tag_map

    return CsvSource(Path(path), load_tag_map(tags) if tags is not None else None,
                     max_samples=max_samples, validation_file=validation_file)


__all__ = ["MeasurementSource", "SimulatorSource", "RecordedSource", "CsvSource",
           "ReplaySample", "SkippedSample", "ReplayGap", "SampleKeeper", "open_csv_source",
           "measurement_from_fields", "truth_from_fields", "state_from_fields",
           "fault_from_fields", "command_from_fields"]
