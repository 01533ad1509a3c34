"""TEST HOOKS of the plant node: fault injection into the published measurements (ROS-free).

Parameters ``test_hooks.*`` of ``hrsg_plant_sim``
(:data:`hrsg_ros.parameters.PLANT_TEST_HOOK_SPECS`), all off in config/graph.yaml. They change
only what the plant PUBLISHES on /hrsg/measurement: the simulated plant, /hrsg/truth and /clock
are untouched, so the evaluation sees the true outlet temperature. Used by
tests/ros/test_fault_injection.py and ``python -m hrsg_dev.fault_matrix``.
"""
from __future__ import annotations

import dataclasses
import math
import random
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from hrsg_core.config import ConfigError
from hrsg_core.signals import Measurement


def parse_sample_list(text: str, name: str = "test_hooks") -> frozenset[int]:
    """``"3, 10,11"`` -> {3, 10, 11} ("" = empty); ConfigError for anything else."""
    out = set()
    for item in filter(None, (part.strip() for part in text.split(","))):
        try:
            k = int(item)
        except ValueError:
            raise ConfigError(name, item, "expected comma-separated sample indices") from None
        if k < 0:
            raise ConfigError(name, item, "sample indices must be >= 0")
        out.add(k)
    return frozenset(out)


@dataclass(frozen=True)
class MeasurementHookConfig:
    drop_fraction: float = 0.0
    seed: int = 0
    delay_s: float = 0.0
    nan_x1_samples: frozenset[int] = frozenset()
    spike_x1_samples: frozenset[int] = frozenset()
    spike_x1_c: float = 0.0
    freeze_x1_from: int = -1

    @classmethod
    def from_params(cls, p: Mapping[str, Any]) -> MeasurementHookConfig:
        """From the flat ``test_hooks.*`` values the node declared."""
        g = lambda name: p[f"test_hooks.{name}"]  # noqa: E731
        return cls(drop_fraction=float(g("drop_fraction")), seed=int(g("seed")),
                   delay_s=float(g("delay_s")),
                   nan_x1_samples=parse_sample_list(g("nan_x1_samples"),
                                                    "test_hooks.nan_x1_samples"),
                   spike_x1_samples=parse_sample_list(g("spike_x1_samples"),
                                                      "test_hooks.spike_x1_samples"),
                   spike_x1_c=float(g("spike_x1_c")), freeze_x1_from=int(g("freeze_x1_from")))

    @property
    def active(self) -> bool:
        return (self.drop_fraction > 0.0 or self.delay_s > 0.0 or bool(self.nan_x1_samples)
                or bool(self.spike_x1_samples) or self.freeze_x1_from >= 0)

    def describe(self) -> str:
        parts = []
        if self.drop_fraction > 0.0:
            parts.append(f"drop {self.drop_fraction:g} (seed {self.seed})")
        if self.delay_s > 0.0:
            parts.append(f"delay {self.delay_s:g} s")
        if self.nan_x1_samples:
            parts.append(f"NaN x1 at {sorted(self.nan_x1_samples)}")
        if self.spike_x1_samples:
            parts.append(f"x1 {self.spike_x1_c:+g} C at {sorted(self.spike_x1_samples)}")
        if self.freeze_x1_from >= 0:
            parts.append(f"x1 frozen from sample {self.freeze_x1_from}")
        return ", ".join(parts) or "off"


class MeasurementHooks:
    """Applies :class:`MeasurementHookConfig` to each measurement, in sample order.

    :meth:`apply` returns the measurement to publish, or None to drop it. The drop draw is one
    ``random.Random(seed)`` number per sample, so the dropped samples depend only on the seed.
    """

    def __init__(self, cfg: MeasurementHookConfig) -> None:
        self.cfg = cfg
        self._rng = random.Random(cfg.seed)
        self._last_x1: float | None = None
        self._frozen_x1: float | None = None
        self.counts = {"dropped": 0, "nan": 0, "spike": 0, "frozen": 0}

    def apply(self, meas: Measurement) -> Measurement | None:
        c = self.cfg
        k = meas.sample_index
        x1 = meas.x1_c
        if c.freeze_x1_from >= 0 and k >= c.freeze_x1_from:
            if self._frozen_x1 is None:
                self._frozen_x1 = self._last_x1 if self._last_x1 is not None else x1
            x1 = self._frozen_x1
            self.counts["frozen"] += 1
        self._last_x1 = meas.x1_c
        if k in c.spike_x1_samples:
            x1 = x1 + c.spike_x1_c
            self.counts["spike"] += 1
        if k in c.nan_x1_samples:
            x1 = math.nan
            self.counts["nan"] += 1
        drop = c.drop_fraction > 0.0 and self._rng.random() < c.drop_fraction
        if drop:
            self.counts["dropped"] += 1
            return None
        return meas if x1 == meas.x1_c else dataclasses.replace(meas, x1_c=x1)
