"""``hrsg dcs-sim`` + ``hrsg gateway`` over loopback OPC UA (real asyncua server, real PKI in
tmp_path, the real node graph): shadow, active vs the lockstep graph, permissive, SIGKILL."""
from __future__ import annotations

import csv
import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from hrsg_harness.closed_loop import run_closed_loop
from hrsg_plant_sim.scenario import load_scenario, resolve_scenario
from hrsg_virtual_dcs.pki import init_pki

pytestmark = pytest.mark.slow

#: The ``hrsg`` command as a user runs it (a named command loads only its own module).
HRSG = (sys.executable, "-m", "hrsg_bringup.cli")
RATE = 10.0
U_MAX = 8.0
ABRUPT = ["duration_s=250", "warmup_s=50", "fault.phi=[[0, 0.0], [100, 0.0], [100, 0.571]]"]
DEGRADATION = ["duration_s=250", "warmup_s=50", "fault.phi=[[0, 0.0], [50, 0.0], [250, 0.3]]"]


def hrsg(*argv: str) -> list[str]:
    return [*HRSG, *argv]


@dataclass
class Pair:
    """One dcs-sim process and one gateway process; the gateway's output lines are kept."""

    dcs: subprocess.Popen
    gw: subprocess.Popen
    out: Path
    dcs_log: Path
    lines: list[str] = field(default_factory=list)

    def read(self) -> None:
        assert self.gw.stdout is not None
        for line in self.gw.stdout:
            self.lines.append(line.rstrip())

    def wait_line(self, pattern: str, count: int = 1, timeout: float = 90.0) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if sum(bool(re.search(pattern, ln)) for ln in self.lines) >= count:
                return
            time.sleep(0.1)
        raise AssertionError(f"no {pattern!r} x{count} in gateway output:\n"
                             + "\n".join(self.lines[-40:]))

    def finish(self, timeout: float = 120.0) -> tuple[dict, dict[str, np.ndarray]]:
        """Wait for the DCS's scenario to end, then stop the gateway with Ctrl-C (its
        ``--duration`` is only the upper bound: with the DCS gone there is nothing left to
        gateway); the DCS's summary and trace."""
        assert self.dcs.wait(timeout) == 0, self.dcs_log.read_text()[-3000:]
        if self.gw.poll() is None:
            self.gw.send_signal(signal.SIGINT)
        rc = self.gw.wait(timeout)
        assert rc == 0, "\n".join(self.lines[-40:])
        summary = json.loads((self.out / "dcs_summary.json").read_text())
        rows = list(csv.DictReader((self.out / "dcs_trace.csv").read_text().splitlines()[1:]))
        trace = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
        return summary, trace


@pytest.fixture(scope="module")
def pki(tmp_path_factory) -> Path:
    return init_pki(tmp_path_factory.mktemp("pki"))


@pytest.fixture(autouse=True)
def _stop_leftovers():
    """A failed test leaves no dcs-sim or gateway process behind."""
    yield
    for pair in list(STARTED):
        for proc, sig in ((pair.gw, signal.SIGINT), (pair.dcs, signal.SIGTERM)):
            if proc.poll() is None:
                proc.send_signal(sig)
        for proc in (pair.gw, pair.dcs):
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                proc.kill()
        STARTED.remove(pair)


STARTED: list[Pair] = []


def start_pair(tmp: Path, pki: Path, mode: str, scenario: str, overrides: list[str],
               wall_s: float, *dcs_args: str, gateway_args: tuple[str, ...] = ()) -> Pair:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    url = f"opc.tcp://127.0.0.1:{port}/hrsg/"
    sets = [a for o in overrides for a in ("--set", o)]
    out, dcs_log = tmp / "dcs", tmp / "dcs.log"
    with open(dcs_log, "w") as log:
        dcs = subprocess.Popen(hrsg("dcs-sim", "--scenario", scenario, *sets, "--endpoint", url,
                                    "--pki", str(pki), "--rate", str(RATE), "--out", str(out),
                                    *dcs_args), stdout=log, stderr=subprocess.STDOUT)
    gw = subprocess.Popen(hrsg("gateway", "--endpoint", url, "--pki", str(pki), "--mode", mode,
                               "--scenario", scenario, "--rate", str(RATE),
                               "--duration", str(wall_s), *gateway_args),
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          env=dict(os.environ, PYTHONUNBUFFERED="1"))
    pair = Pair(dcs, gw, out, dcs_log)
    STARTED.append(pair)
    threading.Thread(target=pair.read, daemon=True).start()
    return pair


def lockstep_x1(scenario: str, overrides: list[str]) -> tuple[np.ndarray, float]:
    """True x1 of the in-process harness (= the lockstep graph, bit for bit) and its IAE."""
    res = run_closed_loop(load_scenario(resolve_scenario(scenario), overrides), "smc")
    return np.asarray(res.trace["x1_c"]), float(res.metrics["iae_c_s"])


def test_shadow_abrupt_phi_hat_converges_and_only_advisory_is_written(tmp_path, pki):
    """Also with ``--diagnosis``: the advisory health tag carries the valve's level (OK before
    the jump, at least WARN at the end: loss of effectiveness 0.571), the valve class tag its
    verdict (no verdict or healthy before the jump, loss of effectiveness at the end)."""
    from hrsg_dcs_gateway.advisory import NO_VALVE_CLASS, VALVE_CLASS_CODES

    pair = start_pair(tmp_path, pki, "shadow", "abrupt_571", ABRUPT, 30.0, "--permissive",
                      gateway_args=("--diagnosis",))
    summary, tr = pair.finish()
    health_log = "\n".join(ln for ln in pair.lines if "advisory health" in ln)
    before = (tr["t_s"] >= 20.0) & (tr["t_s"] < 100.0)
    assert (tr["health_advisory"][before] == 0).all(), health_log
    assert tr["health_advisory"][-1] >= 1
    assert "advisory health ERROR: valve loss_of_effectiveness (ERROR)" in health_log, health_log
    assert set(tr["valve_class_advisory"][before]) <= {NO_VALVE_CLASS,
                                                       VALVE_CLASS_CODES["healthy"]}
    assert tr["valve_class_advisory"][-1] == VALVE_CLASS_CODES["loss_of_effectiveness"]
    assert summary["client_writes"].get("Advisory.ValveClass", 0) > 200
    assert summary["client_writes_outside_advisory"] == 0
    assert summary["client_writes"].get("Advisory.PhiHat", 0) > 200
    assert summary["remote_pct"] == 0.0 and summary["sheds"] == []
    after = (tr["t_s"] >= 200.0) & (tr["t_s"] <= 245.0)       # 100 s after the jump at 100 s
    err = np.abs(tr["phi_hat_advisory"][after] - tr["phi"][after])
    assert np.isfinite(err).all() and err.max() <= 0.05, err.max()


@pytest.mark.parametrize("scenario, overrides", [("abrupt_571", ABRUPT),
                                                 ("pareh_sar_valve_degradation_1h", DEGRADATION)])
def test_active_closed_loop_over_opcua_matches_the_lockstep_graph(tmp_path, pki, scenario,
                                                                  overrides):
    pair = start_pair(tmp_path, pki, "active", scenario, overrides, 30.0, "--permissive")
    summary, tr = pair.finish()
    x1_lockstep, iae_lockstep = lockstep_x1(scenario, overrides)
    n = min(x1_lockstep.size, tr["x1_c"].size)
    diff = np.abs(tr["x1_c"][:n] - x1_lockstep[:n])
    print(f"{scenario}: max |x1 OPC UA - x1 lockstep| = {diff.max():.3f} degC; IAE "
          f"{summary['iae_c_s']:.1f} vs {iae_lockstep:.1f} degC*s; REMOTE "
          f"{summary['remote_pct']:.0f} %")
    assert summary["entries_t_s"] and summary["entries_t_s"][0] <= 60.0
    assert diff.max() <= 1.0


def lifecycle(domain_id: int, node: str, transitions: list[str], timeout: float = 30.0) -> None:
    """Drive ``node`` through ``transitions`` over lifecycle_msgs (as the session does)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from hrsg_ros.manager import Bringup, LifecycleClient

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        me = rclpy.create_node("test_gateway_lifecycle", context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(me)
        try:
            bringup = Bringup(LifecycleClient(me, node), transitions)
            end = time.monotonic() + timeout
            while not bringup.step():
                executor.spin_once(timeout_sec=0.05)
                assert time.monotonic() < end, bringup.waiting_for()
        finally:   # a node left alive keeps its participant on the domain after the test
            executor.shutdown()
            me.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_permissive_controller_deactivation_and_gateway_kill_shed_bumplessly(tmp_path, pki):
    script = tmp_path / "ops.yaml"
    script.write_text("- {t_s: 0, permissive: true}\n- {t_s: 100, permissive: false}\n"
                      "- {t_s: 120, permissive: true}\n")
    pair = start_pair(tmp_path, pki, "active", "abrupt_571",
                      ["duration_s=500", "warmup_s=50"], 60.0, "--script", str(script),
                      "--shed-timeout", "5")
    pair.wait_line(r"handover: following", count=2)              # re-entered after t = 120
    domain = int(next(re.search(r"ROS_DOMAIN_ID=(\d+)", ln).group(1)
                      for ln in pair.lines if "ROS_DOMAIN_ID=" in ln))
    lifecycle(domain, "hrsg_controller", ["deactivate"])          # no commands: no heartbeat
    pair.wait_line(r"handover: off \(no_fresh_command")
    time.sleep(1.0)
    lifecycle(domain, "hrsg_controller", ["activate"])
    pair.wait_line(r"handover: following", count=3)
    pid = int(next(re.search(r"started hrsg_dcs_gateway \(pid (\d+)\)", ln).group(1)
                   for ln in pair.lines if "started hrsg_dcs_gateway" in ln))
    time.sleep(2.0)
    os.kill(pid, signal.SIGKILL)
    pair.wait_line(r"respawned hrsg_dcs_gateway")
    summary, tr = pair.finish()
    t, remote, out, beat = tr["t_s"], tr["remote"] > 0.5, tr["out_kg_s"], tr["heartbeat"]
    sheds = summary["sheds"]
    # permissive withdrawn at 100 s: LOCAL from the next cycle on, no RemoteOut used until 120 s
    off = sheds[0]
    assert off["reason"] == "permissive_off" and 100.0 <= off["t_s"] <= 101.0
    assert not remote[(t >= 101.0) & (t <= 120.0)].any()
    # controller deactivated, then the gateway SIGKILLed: each a shed within shed_timeout + one
    # cycle of the last heartbeat change
    # (on 2 loaded cores a stall of the pipeline longer than shed_timeout / rate = 0.5 s wall
    # also sheds, and must be as bumpless: so at least two)
    timeouts = [s for s in sheds if s["reason"] == "heartbeat_timeout"]
    assert len(timeouts) >= 2, sheds
    for s in timeouts:
        k = int(np.searchsorted(t, s["t_s"]))
        last_beat_t = t[max(i for i in range(k) if beat[i] != beat[i - 1])]
        assert s["t_s"] - last_beat_t <= 5.0 + 1.0
    for s in sheds:
        assert abs(s["out_after_kg_s"] - s["out_before_kg_s"]) <= 0.01 * U_MAX
    # every re-entry (after the permissive, the re-activation, the respawn) is bumpless
    for entry in summary["entries_t_s"][1:]:
        i = int(np.searchsorted(t, entry))
        assert abs(out[i] - out[i - 1]) <= 0.4 * 1.0 + 1e-9    # valve rate limit x dt
    later = [e for e in summary["entries_t_s"] if e > timeouts[-1]["t_s"]]
    assert later, summary                                     # the respawned gateway re-entered
    print(f"sheds {[(s['reason'], s['t_s']) for s in sheds]}; entries "
          f"{summary['entries_t_s']}")


def test_operator_setpoint_step_on_the_dcs_is_followed_by_the_smc_in_active_mode(tmp_path, pki):
    """TIC-501.SP moved 540 -> 537 degC by the operator at 100 s and back to 540 at 400 s
    (``--script``): the gateway carries it in PlantMeasurement.setpoint_c and the SMC (the block
    REMOTE throughout, so not the DCS PID) brings the TRUE x1 within 1 degC of it within 5 min
    of each step (inside for the last 50 s of the 5 min); the valve output moves at most one
    rate limit per cycle (bumpless). The controller's --scenario schedule stays 540 degC
    throughout: only the measured setpoint can move it."""
    script = tmp_path / "ops.yaml"
    script.write_text("- {t_s: 0, permissive: true}\n- {t_s: 100, setpoint_c: 537.0}\n"
                      "- {t_s: 400, setpoint_c: 540.0}\n")
    pair = start_pair(tmp_path, pki, "active", "healthy",
                      ["duration_s=720", "warmup_s=50"], 80.0, "--script", str(script),
                      "--shed-timeout", "50")
    summary, tr = pair.finish(timeout=300.0)
    t, x1, ref, remote, out = (tr["t_s"], tr["x1_c"], tr["x1_ref_c"], tr["remote"] > 0.5,
                               tr["out_kg_s"])
    for was, now in ((540, 537), (537, 540)):
        assert any(f"setpoint TIC-501.SP in force: {now} degC (was {was})" in ln
                   for ln in pair.lines), "\n".join(pair.lines[-40:])
    assert (ref[(t >= 100.0) & (t < 400.0)] == 537.0).all()
    assert (ref[t < 100.0] == 540.0).all() and (ref[t >= 400.0] == 540.0).all()
    entry = summary["entries_t_s"][0]
    window = (t >= entry + 1.0) & (t <= 700.0)
    assert entry <= 60.0 and all(s["t_s"] > 700.0 for s in summary["sheds"]), summary
    assert remote[window].all()
    assert np.abs(x1[(t >= 80.0) & (t < 100.0)] - 540.0).max() < 1.0
    for step, sp in ((100.0, 537.0), (400.0, 540.0)):
        err = np.abs(x1 - sp)
        outside = t[(t >= step) & (t < step + 300.0) & (err >= 1.0)]
        settle = outside.max() - step + 1.0 if outside.size else 0.0
        tail = (t >= step + 250.0) & (t < step + 300.0)
        print(f"setpoint step to {sp:g} degC at {step:g} s: |x1 - SP| < 1 degC from "
              f"{settle:.0f} s after it; max {err[tail].max():.2f} degC over 250..300 s after")
        assert tail.sum() >= 45 and err[tail].max() < 1.0 and settle <= 250.0
    assert np.abs(np.diff(out[window])).max() <= 0.4 * 1.0 + 1e-9   # rate limit x dt
