"""GuardedEstimator: divergence detection + restore, checkpoint/resume, atomic writes."""
from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import pytest
import torch

from hrsg_core.config import ConfigError
from hrsg_core.signals import STATUS_OK, STATUS_RESTORED, FaultEstimate, Measurement, StateEstimate
from hrsg_pinn.estimator import PinnFaultEstimator, load_pinn_config
from hrsg_pinn.guard import (
    CheckpointError,
    GuardConfig,
    GuardedEstimator,
    atomic_torch_save,
    load_guard_config,
    weight_norm,
)
from hrsg_plant_sim.model import load_model_config
from hrsg_plant_sim.plant import Plant
from hrsg_plant_sim.scenario import load_scenario

torch.set_num_threads(1)

N_SAMPLES = 160


def _stream(n: int = N_SAMPLES) -> list[tuple[Measurement, StateEstimate]]:
    """Plant samples with a varying, excited spray command (u well above the PINN's gate) and
    the true x2 as the state estimate (the guard does not care where x2_hat comes from)."""
    mc = load_model_config()
    plant = Plant(load_scenario("short_test", ["duration_s=400"]), mc)
    out = []
    for k in range(n):
        meas, truth = plant.measure()
        est = StateEstimate(sample_index=k, x1_hat_c=truth.x1_c, x2_hat_c=truth.x2_c,
                            e1_c=meas.x1_c - truth.x1_c, phi_hat_used=0.0)
        out.append((meas, est))
        plant.apply(3.0 + 1.0 * math.sin(2 * math.pi * k / 40.0))
    return out


@pytest.fixture(scope="module")
def stream() -> list[tuple[Measurement, StateEstimate]]:
    return _stream()


@pytest.fixture
def gcfg() -> GuardConfig:
    return load_guard_config()


def make_estimator() -> PinnFaultEstimator:
    mc = load_model_config()
    return PinnFaultEstimator(load_pinn_config(), mc.params, mc.valve.u_max_kg_s, mc)


def test_config_from_safety_yaml(gcfg: GuardConfig) -> None:
    assert 0.0 < gcfg.phi_max <= 1.0 and gcfg.checkpoint_path == ""
    with pytest.raises(ConfigError, match="phi_max"):
        GuardConfig.from_params({"safety": {**dataclasses.asdict(gcfg), "phi_max": 2.0}})
    with pytest.raises(ConfigError, match="unknown"):
        GuardConfig.from_params({"safety": {**dataclasses.asdict(gcfg), "phi_mx": 0.5}})


def test_good_run_passes_through_unchanged(stream, gcfg: GuardConfig) -> None:
    plain, guarded = make_estimator(), GuardedEstimator(make_estimator(), gcfg)
    learned = 0
    for meas, est in stream:
        a, b = plain.step(meas, est), guarded.step(meas, est)
        assert a == b or (math.isnan(a.loss) and math.isnan(b.loss)
                          and dataclasses.replace(a, loss=0.0) == dataclasses.replace(b, loss=0.0))
        learned += a.learning_active
    assert learned > 10, "the stream must actually train the PINN"
    assert guarded.counters["restores"] == 0 and guarded.counters["good"] == len(stream)


class Sabotage:
    """Wraps a real estimator; at chosen samples corrupts its weights or output."""

    def __init__(self, inner: PinnFaultEstimator, at: dict[int, str]) -> None:
        self.inner = inner
        self.at = at

    @property
    def theta(self) -> torch.Tensor:
        return self.inner.theta

    @property
    def phi_hat(self) -> float:
        return self.inner.phi_hat

    def state_dict(self):
        return self.inner.state_dict()

    def load_state_dict(self, d) -> None:
        self.inner.load_state_dict(d)

    def step(self, meas, est) -> FaultEstimate:
        fe = self.inner.step(meas, est)
        what = self.at.get(meas.sample_index)
        if what == "raise":
            raise RuntimeError("simulated torch failure")
        if what == "nan-loss":
            return dataclasses.replace(fe, loss=math.nan, learning_active=True)
        if what == "nan-phi":
            return dataclasses.replace(fe, phi_hat=math.nan)
        if what == "explode":
            self.inner.theta = self.inner.theta * 1e6
        if what == "grow":
            self.inner.theta = self.inner.theta * 50.0
        if what == "band":
            return dataclasses.replace(fe, phi_hat=0.999)
        if what == "jump":
            return dataclasses.replace(fe, phi_hat=min(0.9, fe.phi_hat + 0.5))
        return fe


@pytest.mark.parametrize("what,reason", [
    ("raise", "exception"), ("nan-loss", "loss-non-finite"), ("nan-phi", "phi-non-finite"),
    ("explode", "weights-exploding"), ("grow", "weights-growth"), ("band", "phi-out-of-band"),
    ("jump", "phi-rate"),
])
def test_divergence_is_detected_and_last_good_weights_restored(stream, gcfg, what, reason) -> None:
    k_bad = 120
    guarded = GuardedEstimator(Sabotage(make_estimator(), {k_bad: what}), gcfg)
    outs = []
    for meas, est in stream[:k_bad]:
        outs.append(guarded.step(meas, est))
    good_state = guarded.estimator.state_dict()
    last_good = outs[-1]
    bad = guarded.step(*stream[k_bad])
    assert bad.status == STATUS_RESTORED and not bad.learning_active
    assert bad.sample_index == k_bad
    assert bad.phi_hat == last_good.phi_hat and bad.confidence == last_good.confidence
    assert guarded.counters[reason] == 1 and guarded.counters["restores"] == 1
    assert guarded.last_bad_reason == reason
    assert torch.equal(guarded.estimator.state_dict()["theta"], good_state["theta"])
    assert weight_norm(guarded.estimator) < gcfg.weight_norm_max
    # and it carries on normally afterwards
    after = [guarded.step(meas, est) for meas, est in stream[k_bad + 1:]]
    assert all(f.status != STATUS_RESTORED for f in after)
    assert guarded.consecutive_restores == 0


def test_repeated_restores_drop_confidence_to_zero(stream, gcfg) -> None:
    cfg = dataclasses.replace(gcfg, max_consecutive_restores=3)
    bad = {k: "nan-phi" for k in range(100, 106)}
    guarded = GuardedEstimator(Sabotage(make_estimator(), bad), cfg)
    outs = [guarded.step(m, e) for m, e in stream[:106]]
    assert outs[99].confidence > 0.0
    assert [o.confidence > 0 for o in outs[100:106]] == [True, True, False, False, False, False]
    assert guarded.consecutive_restores == 6


def test_checkpoint_resume_continues_identically(stream, gcfg, tmp_path: Path) -> None:
    n_first = 100
    path = tmp_path / "ckpt" / "pinn.pt"
    reference = GuardedEstimator(make_estimator(), gcfg)
    ref_out = [reference.step(m, e) for m, e in stream]

    first = GuardedEstimator(make_estimator(), gcfg)
    for m, e in stream[:n_first]:
        first.step(m, e)
    assert first.checkpoint(path) and path.is_file()
    assert not any(p.name.endswith(".tmp") for p in path.parent.iterdir())

    restarted = GuardedEstimator(make_estimator(), gcfg)
    assert restarted.resume_from(path) == n_first - 1
    resumed_out = [restarted.step(m, e) for m, e in stream[n_first:]]
    assert len(resumed_out) == len(ref_out[n_first:])
    for a, b in zip(ref_out[n_first:], resumed_out):
        assert a.sample_index == b.sample_index and a.status == b.status
        assert a.phi_hat == b.phi_hat and a.confidence == b.confidence
        assert (a.loss == b.loss) or (math.isnan(a.loss) and math.isnan(b.loss))
    assert torch.equal(reference.estimator.theta, restarted.estimator.theta)
    assert any(o.learning_active for o in resumed_out), "learning must continue after resume"


def test_periodic_checkpoints(stream, gcfg, tmp_path: Path) -> None:
    path = tmp_path / "auto.pt"
    cfg = dataclasses.replace(gcfg, checkpoint_interval_samples=25, checkpoint_path=str(path))
    guarded = GuardedEstimator(make_estimator(), cfg)
    for m, e in stream[:60]:
        guarded.step(m, e)
    assert guarded.counters["checkpoints"] == 2 and path.is_file()
    payload = torch.load(path, weights_only=True)
    assert payload["guard"]["last_good"]["sample_index"] == 49


def test_resume_errors(gcfg, tmp_path: Path, stream) -> None:
    guarded = GuardedEstimator(make_estimator(), gcfg)
    with pytest.raises(CheckpointError, match="not found"):
        guarded.resume_from(tmp_path / "missing.pt")
    torn = tmp_path / "torn.pt"
    torn.write_bytes(b"PK\x03\x04 definitely not a checkpoint")
    with pytest.raises(CheckpointError, match="unreadable"):
        guarded.resume_from(torn)
    other = tmp_path / "other.pt"
    torch.save({"kind": "something else"}, other)
    with pytest.raises(CheckpointError, match="not a"):
        guarded.resume_from(other)
    # a checkpoint of a differently sized network does not fit; the estimator is untouched
    mc = load_model_config()
    pcfg = load_pinn_config()
    big = PinnFaultEstimator(dataclasses.replace(pcfg, hidden=pcfg.hidden + 3), mc.params,
                             mc.valve.u_max_kg_s, mc)
    g_big = GuardedEstimator(big, gcfg)
    for m, e in stream[:5]:
        g_big.step(m, e)
    g_big.checkpoint(tmp_path / "big.pt")
    before = guarded.estimator.theta.clone()
    with pytest.raises(CheckpointError, match="does not fit"):
        guarded.resume_from(tmp_path / "big.pt")
    assert torch.equal(guarded.estimator.theta, before)


def test_checkpoint_failure_is_reported_not_raised(gcfg, tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    guarded = GuardedEstimator(make_estimator(), gcfg)
    assert guarded.checkpoint(blocker / "sub" / "ckpt.pt") is False
    assert guarded.counters["checkpoint_failures"] == 1 and guarded.last_checkpoint_error


def test_atomic_save_never_leaves_a_torn_file(tmp_path: Path, monkeypatch) -> None:
    target = tmp_path / "x.pt"
    atomic_torch_save({"a": torch.ones(3)}, target)

    def failing_save(obj, fh):
        fh.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", failing_save)
    with pytest.raises(OSError):
        atomic_torch_save({"a": torch.zeros(3)}, target)
    monkeypatch.undo()
    assert torch.equal(torch.load(target, weights_only=True)["a"], torch.ones(3))
    assert sorted(os.listdir(tmp_path)) == ["x.pt"]


def test_invalid_input_passes_through_without_restore(stream, gcfg) -> None:
    guarded = GuardedEstimator(make_estimator(), gcfg)
    for m, e in stream[:30]:
        guarded.step(m, e)
    m, e = stream[30]
    out = guarded.step(dataclasses.replace(m, x1_c=math.nan), e)
    assert out.status != STATUS_RESTORED and math.isfinite(out.phi_hat)
    assert guarded.counters["restores"] == 0
    assert out.status != STATUS_OK
