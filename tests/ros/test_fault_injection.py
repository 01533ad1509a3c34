"""Fault injection on the realtime graph (docs/reliability.md): SIGKILLed nodes are respawned
and the loop resumes; dropped, NaN, spiked and frozen measurements do not break the run.

Realtime at rate 10 (one 1-s sample per 100 ms) on short_test (valve fault phi 0 -> 0.5 at
100 s), cut short. Every run records a bag; the commands are checked in the bag (no NaN, none
negative, none above u_max) and the true outlet temperature in the trace (max |x1 - x1_ref|
after warm-up). Bounds, stated: a respawned node publishes again within RECOVERY_S of its
SIGKILL; the excursion stays within EXCURSION_C (the fault-free run reaches about 3.5 C on
this scenario, docs/reliability.md).
"""
from __future__ import annotations

import json

import pytest

from graph_helpers import lease
from hrsg_dev.fault_matrix import (
    KILL_ORDER,
    excursion_c,
    invalid_commands,
    run_faults,
    u_max_kg_s,
)

pytestmark = pytest.mark.slow

RATE = 10.0
RECOVERY_S = 20.0     # kill -> the respawned node's next output (2 shared CPUs, torch import)
EXCURSION_C = 10.0    # max |x1 - x1_ref| after warm-up, degC


def _check_run(run, n: int) -> float:
    assert run.result is not None, run.error + "\n" + "\n".join(run.lines[-40:])
    res = run.result
    assert res.plant_stats["state"] == "finished"
    assert int(res.plant_stats["n_samples"]) == n
    assert run.commands, "no command in the bag; recorder and respawn lines:\n" + "\n".join(
        line for line in run.lines if "recorder" in line or "respawn" in line or "back:" in line)
    bad = invalid_commands(run.commands, u_max_kg_s())
    assert not bad, f"invalid commands published: {bad[:10]}"
    ex = excursion_c(res)
    assert ex <= EXCURSION_C, f"outlet temperature excursion {ex:.2f} C > {EXCURSION_C} C"
    return ex


def _modes_after(run, t0: float) -> str:
    """The command modes from wall time ``t0`` on, as runs: ``mode xN`` (from the bag)."""
    runs: list[list] = []
    for c in sorted(run.command_log):
        if c[0] >= t0:
            if runs and runs[-1][0] == c[3]:
                runs[-1][1] += 1
            else:
                runs.append([c[3], 1])
    return ", ".join(f"{m} x{n}" for m, n in runs)


def test_kill_pinn_observer_controller_respawn() -> None:
    # Each kill waits for the previous outage to end (victim back, loop restored: run_faults),
    # so no outage is counted into another's restored_s; 45 s of run hold the three outages at
    # about 2.5 times their unloaded length (restored 4 to 6 s after the kill,
    # docs/reliability.md).
    n = 450
    kills = [(KILL_ORDER[0], 40), (KILL_ORDER[1], 100), (KILL_ORDER[2], 160)]
    with lease() as dom:
        run = run_faults("kill", rate=RATE, duration_s=n, domain_id=dom.domain_id, kills=kills,
                         respawn=KILL_ORDER)
    ex = _check_run(run, n)
    res = run.result
    assert [k["node"] for k in run.kills] == list(KILL_ORDER), run.kills
    assert [r["node"] for r in res.respawns] == list(KILL_ORDER), (res.respawns, "\n".join(
        [line for line in run.lines if "respawn" in line or "exit" in line][-30:]))
    for kill, rec in zip(run.kills, res.respawns):
        # the whole record (and the modes after the kill) as text: pytest shortens a dict
        why = json.dumps({k: v for k, v in kill.items() if k not in ("t", "wall")}) + (
            "\nmodes after the kill: " + _modes_after(run, kill["wall"]))
        assert rec["exit_status"] == -9 and rec["count"] == 1, why
        assert kill["node_output_s"] is not None and kill["node_output_s"] < RECOVERY_S, why
        assert kill["restored_s"] is not None and kill["restored_s"] < RECOVERY_S + 5.0, why
    text = "\n".join(run.lines)
    for node in KILL_ORDER:
        assert f"respawning {node} (1/3) after exit -9" in text
    assert run.respawn_diags == 3, "respawn records missing from the bag's /diagnostics"
    assert "resumed from checkpoint" in text  # the PINN came back from its checkpoint
    print(f"excursion {ex:.2f} C; recovery " + ", ".join(
        f"{k['node']} {k['node_output_s']:.2f} s" for k in run.kills))


@pytest.mark.parametrize("hooks", [
    {"drop_fraction": 0.1, "seed": 7},
    {"nan_x1_samples": "60,61,120", "spike_x1_samples": "70,110,130", "spike_x1_c": 30.0},
    {"freeze_x1_from": 25},
], ids=["drop10", "nan-spikes", "frozen"])
def test_measurement_faults(hooks: dict) -> None:
    n = 150
    with lease() as dom:
        run = run_faults("hooks", rate=RATE, duration_s=n, domain_id=dom.domain_id, hooks=hooks)
    ex = _check_run(run, n)
    text = "\n".join(run.lines)
    assert "TEST HOOKS active" in text
    res = run.result
    if "drop_fraction" in hooks:
        got = res.received["/hrsg/measurement"]
        assert 0.8 * n <= got <= 0.97 * n, f"{got} of {n} measurements arrived with 10 % dropped"
    print(f"{hooks}: excursion {ex:.2f} C, {res.received}")


def test_respawn_refused_in_lockstep() -> None:
    from hrsg_bringup.commands.run import run

    assert run(["--scenario", "short_test", "--respawn", "hrsg_pinn"]) == 2
    assert run(["--scenario", "short_test", "--mode", "realtime",
                "--respawn", "hrsg_plant_sim"]) == 2
