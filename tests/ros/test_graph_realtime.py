"""Realtime mode: the plant is paced by the wall clock and the loop keeps up, at 1x and 10x."""
from __future__ import annotations

import pytest

from graph_helpers import lease
from hrsg_bringup.orchestrator import GraphRunConfig, run_graph


@pytest.mark.parametrize("rate, samples", [(1.0, 6), (10.0, 50)], ids=["1x", "10x"])
def test_realtime_loop_keeps_up(rate: float, samples: int) -> None:
    period_s = 1.0 / rate  # dt_s = 1 s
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
    assert int(stats["late_ticks"]) == 0
    assert int(stats["latency_count"]) == samples
    assert float(stats["latency_p99_s"]) < period_s
    assert float(stats["latency_p50_s"]) > 0.0
    assert float(stats["tick_lag_max_s"]) < period_s
    # The trace is complete and the loop really ran the controller.
    assert res.received["/hrsg/valve_command"] == samples
    assert res.received["/hrsg/measurement"] == samples
    assert res.metrics["rtf"] == pytest.approx(rate, rel=0.1)
