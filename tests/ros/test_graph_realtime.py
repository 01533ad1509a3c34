"""Realtime mode: the plant is paced by the wall clock and the loop keeps up, at 1x and 10x.

"Keeps up" is a property of the loop AND of the CPU it gets. On a machine with spare CPU every
command arrives before the next tick (0 late ticks: docs/benchmarks.md). When the machine is
overloaded by other work (1-minute load average above the core count, e.g. parallel test
suites), scheduling delays of a few 100 ms happen regardless of the graph; the 10x test then
allows 10 % late ticks instead of none and says so in its assertion message.
"""
from __future__ import annotations

import math
import os

import pytest

from graph_helpers import lease
from hrsg_bringup.orchestrator import GraphRunConfig, run_graph


@pytest.mark.parametrize("rate, samples", [(1.0, 6), (10.0, 50)], ids=["1x", "10x"])
def test_realtime_loop_keeps_up(rate: float, samples: int) -> None:
    period_s = 1.0 / rate  # dt_s = 1 s
    load_before = os.getloadavg()[0]
    with lease() as dom:
        res = run_graph(GraphRunConfig(scenario="short_test", controller="smc", mode="realtime",
                                       rate=rate, domain_id=dom.domain_id, timeout_s=60.0,
                                       overrides=(f"duration_s={samples}", "warmup_s=0")),
                        echo=lambda line: None)
    stats = res.plant_stats
    assert stats["state"] == "finished" and stats["mode"] == "realtime"
    assert int(stats["n_samples"]) == samples
    # Bounded time: the plant's loop took samples * period (ticks on a steady clock).
    assert samples * period_s * 0.95 <= res.wall_s <= samples * period_s + 2.0
    # Every command arrived before the next tick: no interval ran on a stale command.
    overloaded = max(load_before, os.getloadavg()[0]) > (os.cpu_count() or 1)
    allowed = math.ceil(0.1 * samples) if overloaded and rate > 1.0 else 0
    why = f"load average {os.getloadavg()}, {os.cpu_count()} CPUs, stats {stats}"
    assert int(stats["late_ticks"]) <= allowed, why
    assert int(stats["latency_count"]) >= samples - allowed, why
    assert float(stats["latency_p50_s"]) < 0.5 * period_s, why
    assert float(stats["latency_p50_s"]) > 0.0
    if not allowed:
        assert float(stats["latency_p99_s"]) < period_s, why
        assert float(stats["tick_lag_max_s"]) < period_s, why
    # The trace is complete and the loop really ran the controller.
    assert res.received["/hrsg/valve_command"] == samples
    assert res.received["/hrsg/measurement"] == samples
    assert res.metrics["rtf"] == pytest.approx(rate, rel=0.1)
