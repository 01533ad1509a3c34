"""Memory of a long simulation does not grow with its duration (tracemalloc, not timing).

The plant holds one block of its per-sample signals (hrsg_plant_sim.plant.BLOCK_SAMPLES), so a
24 h scenario and a 30-day one take the memory of a 1 h one; peak RSS of ``hrsg sim`` over
durations is a benchmark (``hrsg bench --long-run``).
"""
from __future__ import annotations

import gc
import tracemalloc

import pytest

from hrsg_plant_sim.model import load_model_config
from hrsg_plant_sim.plant import BLOCK_SAMPLES, Plant
from hrsg_plant_sim.scenario import load_scenario

CFG = load_model_config()
HOUR_S = 3600


def plant_peak_bytes(duration_s: int, steps: int) -> int:
    """Peak traced memory of building the healthy_24h plant for ``duration_s`` and stepping it."""
    s = load_scenario("healthy_24h", [f"duration_s={duration_s}"])
    gc.collect()
    tracemalloc.start()
    try:
        plant = Plant(s, CFG)
        for _ in range(min(steps, s.n_samples)):
            plant.measure()
            plant.apply(2.0)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("days", [1, 30])
def test_plant_memory_of_long_scenario_is_that_of_one_hour(days):
    one_hour = plant_peak_bytes(HOUR_S, 10)
    long_run = plant_peak_bytes(days * 86400, BLOCK_SAMPLES + 10)   # through a block change
    assert long_run < 1.25 * one_hour, (
        f"plant peak {long_run / 1e6:.2f} MB for {days} d vs {one_hour / 1e6:.2f} MB for 1 h")
