"""The cross-machine tolerance (hrsg_core.tolerance, docs/CONTRACTS.md) proved both ways.

* Last-bit noise passes: the PINN's gradient nudged by one ulp in a deterministic pattern (what
  another BLAS kernel does to a sum) changes the replay's bits but not the verdict.
* A real change fails: one parameter (the PINN's learning rate, +1 %) or one sample (x1 of one
  measurement, +0.01 degC) is found, and the message names the first differing sample.

No kernel switch is set: the nudge is made in the estimator's arithmetic itself.
"""
from __future__ import annotations

import copy
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import hrsg_pinn.estimator as pinn_estimator
from hrsg_bringup.tools.make_bags import SampleSignals, bags_dir, write_signals_bag
from hrsg_core.names import TOPIC_STATE
from hrsg_core.tolerance import CROSS_MACHINE, EXACT, Spread, Tolerance, unit_of
from hrsg_dev.kernel_spread import nudged
from hrsg_replay.bag_source import BagSource
from hrsg_replay.inprocess import load_replay_params, replay_inprocess
from hrsg_replay.plan import ReplayConfig
from hrsg_replay.regression import compare_results, compare_with_recording

BAGS = bags_dir()


def _nudge(mp: pytest.MonkeyPatch) -> None:
    """Every gradient the PINN computes, each element moved by -1, 0 or +1 ulp (a fixed
    pseudo-random pattern per call, seeded by the call number)."""
    mp.setattr(pinn_estimator, "loss_and_grad", nudged(pinn_estimator.loss_and_grad, 7))


def test_unit_of_reads_the_field_name() -> None:
    assert [unit_of(n) for n in ("x1_hat_c", "u_kg_s", "d3_k_kg_s", "phi_hat_used",
                                 "class_confidence", "leak_frac", "loss", "t_s", "dt_s",
                                 "header.stamp.sec", "d6_c_s")] == [
        "degC", "kg/s", "other", "1", "1", "1", "loss", "exact", "exact", "exact", "other"]
    tol = Tolerance("t", atol={"degC": 1e-4}, rtol_other=1e-6)
    assert tol.close("x1_c", 500.0, 500.00009) and not tol.close("x1_c", 500.0, 500.00011)
    assert tol.close("d6_c_s", 2.0, 2.0 + 1.9e-6) and not tol.close("d6_c_s", 2.0, 2.0 + 2.1e-6)
    assert not tol.close("t_s", 1.0, float(np.nextafter(1.0, 2.0)))
    nan = float("nan")
    assert tol.close("x1_c", nan, nan) and not tol.close("x1_c", 1.0, nan)
    assert not EXACT.close("x1_c", 1.0, float(np.nextafter(1.0, 2.0)))
    sp = Spread()
    sp.add("x1_c", 1.0, 1.00005, tol)
    assert sp.worst() == ("x1_c", pytest.approx(5e-5), pytest.approx(0.5))


@pytest.mark.parametrize("name", ["abrupt_571", "pareh_sar_valve_degradation_1h"])
def test_last_bit_noise_in_the_estimator_passes(name: str) -> None:
    src = BagSource(BAGS / name)
    with pytest.MonkeyPatch.context() as mp:
        _nudge(mp)
        nudged = replay_inprocess(src, ReplayConfig())
    cmp_ = compare_with_recording(nudged)
    assert cmp_.agrees, cmp_.message
    print(f"{name} nudged: {cmp_.largest_text()}")


def test_the_nudge_changes_the_bits() -> None:
    """The nudged run is not float64 identical to the plain one (the test above is not vacuous)."""
    src = BagSource(BAGS / "abrupt_571")
    cfg = ReplayConfig(nodes=("observer", "pinn"))
    plain = replay_inprocess(src, cfg)
    with pytest.MonkeyPatch.context() as mp:
        _nudge(mp)
        nudged = replay_inprocess(src, cfg)
    assert not compare_results(plain, nudged, tolerance=EXACT).agrees, \
        "the one-ulp nudge left every value identical"
    assert compare_results(plain, nudged, tolerance=CROSS_MACHINE).agrees


def test_one_parameter_changed_fails_and_names_the_first_sample() -> None:
    cfg = ReplayConfig(nodes=("observer", "pinn"))
    params = copy.deepcopy(load_replay_params(cfg))
    params["hrsg_pinn"]["default"]["lr"] *= 1.01
    src = BagSource(BAGS / "abrupt_571")
    cmp_ = compare_with_recording(replay_inprocess(src, cfg, node_params=params))
    assert not cmp_.agrees
    first = min(d.index for d in cmp_.differences)
    assert f"first at sample {first} " in cmp_.message
    assert first > 0


def test_one_sample_changed_fails_at_that_sample(tmp_path: Path) -> None:
    src = BagSource(BAGS / "abrupt_571", max_samples=600)
    k = 450
    samples = []
    for s in src.all_samples():
        meas = replace(s.meas, x1_c=s.meas.x1_c + 0.01) if s.index == k else s.meas
        samples.append(SampleSignals(meas, s.truth, s.state, s.fault, s.command))
    bag = tmp_path / "abrupt_571_moved"
    write_signals_bag(bag, samples, src.closing_truth(), dict(src.custom_data))
    cmp_ = compare_with_recording(replay_inprocess(BagSource(bag), ReplayConfig()))
    assert not cmp_.agrees
    assert min(d.index for d in cmp_.differences) == k
    assert min(d.index for d in cmp_.differences if d.topic == TOPIC_STATE) == k
    assert f"sample {k} (t = {k} s)" in cmp_.message
