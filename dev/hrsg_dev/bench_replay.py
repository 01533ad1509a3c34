"""``hrsg bench --replay``: the 1-hour bag through observer + PINN, in-process and in lockstep, as
a real-time factor next to the harness's closed loop on the same scenario (synthetic data)."""
from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from hrsg_bringup.tools.make_bags import bags_dir
from hrsg_harness.closed_loop import ClosedLoop, percentiles_us
from hrsg_plant_sim.scenario import load_scenario
from hrsg_replay.bag_source import BagSource
from hrsg_replay.inprocess import replay_inprocess
from hrsg_replay.plan import OBSERVER, PINN, ReplayConfig
from hrsg_replay.regression import compare_with_recording

#: The bag under bags/ the section replays.
BENCH_BAG = "pareh_sar_valve_degradation_1h"


def bench_replay(opt: Any = None) -> dict[str, Any]:
    """The ``replay`` section; ``opt`` (hrsg_bringup.commands.bench.BenchOptions) gives the
    formulation (default ``default``), the bag and scenario are fixed (:data:`BENCH_BAG`)."""
    formulation = getattr(opt, "formulation", "default") if opt is not None else "default"
    bag = bags_dir() / BENCH_BAG
    t0 = time.perf_counter()
    source = BagSource(bag)
    read_s = time.perf_counter() - t0
    cfg = ReplayConfig(nodes=(OBSERVER, PINN), formulation=formulation)
    res = replay_inprocess(source, cfg, timed=True)
    cmp_ = compare_with_recording(res)
    scenario = load_scenario(source.custom_data.get("hrsg_scenario", BENCH_BAG))
    harness = ClosedLoop(scenario, source.custom_data.get("hrsg_controller", "smc"),
                         formulation).run()
    timings = res.timings_ns if res.timings_ns is not None else {}
    return {
        "data": "synthetic (bags/, hrsg_plant_sim)",
        "bag": str(bag), "n_samples": res.n_samples, "recording_s": res.simulated_s,
        "bag_read_s": read_s,
        "replay_observer_pinn": {"runner": "in-process, lockstep", "wall_s": res.wall_s,
                                 "rtf": res.rtf, "smo_us": percentiles_us(timings["smo"]),
                                 "pinn_us": percentiles_us(timings["pinn"]),
                                 "formulation": formulation,
                                 "reproduces_recording": cmp_.agrees},
        "harness_closed_loop": {"scenario": scenario.name, "wall_s": harness.wall_s,
                                "rtf": harness.metrics["rtf"]},
    }


#: For hrsg_bringup.commands.bench.SECTION_MODULES.
SECTIONS: dict[str, Callable[[Any], dict[str, Any]]] = {"replay": bench_replay}
