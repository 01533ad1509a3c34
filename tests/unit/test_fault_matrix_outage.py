"""The fault matrix's outage figures from a command log (hrsg_dev.fault_matrix)."""
from __future__ import annotations

from hrsg_controller.safety import is_safe_action_mode
from hrsg_dev.fault_matrix import FaultRun, _outage


def _log(modes: list[str], t0: float = 100.0) -> list[tuple[float, int, float, str]]:
    """One command per 0.1 s of wall time from ``t0``, sample k = index."""
    return [(t0 + 0.1 * k, k, 2.0, m) for k, m in enumerate(modes)]


def test_safe_action_modes_are_told_from_the_inner_controllers() -> None:
    assert is_safe_action_mode("hold:measurement-stale")
    assert is_safe_action_mode("fallback-pi:recovering")
    assert is_safe_action_mode("fixed:measurement-x1-diagnosed")
    assert not is_safe_action_mode("smc")
    assert not is_safe_action_mode("smc:phi0-stale")


def test_a_kill_during_the_previous_recovery_is_restored_against_normal_operation() -> None:
    """Killed while the loop still recovers (``fallback-pi:recovering``): restored is the first
    command of normal operation (smc) after the respawned node's output, not a recovery one."""
    modes = (["smc"] * 10 + ["hold:measurement-stale"] * 5 + ["fallback-pi:recovering"] * 3
             + ["hold:measurement-stale"] * 10 + ["fallback-pi:recovering"] * 9 + ["smc"] * 10)
    run = FaultRun("kill", command_log=_log(modes))
    kill = {"wall": 100.0 + 0.1 * 17.5, "node_output_s": 1.0}   # killed between samples 17, 18
    _outage(run, kill)
    assert kill["mode_before"] == "smc"
    first_smc = 100.0 + 0.1 * modes.index("smc", 18)
    assert abs(kill["restored_s"] - (first_smc - kill["wall"])) < 1e-9
    assert kill["modes_during"] == ["hold:measurement-stale"]


def test_no_normal_command_after_the_kill_leaves_restored_unset() -> None:
    run = FaultRun("kill", command_log=_log(["smc"] * 5 + ["hold:measurement-stale"] * 20))
    kill = {"wall": 100.45, "node_output_s": 0.5}
    _outage(run, kill)
    assert kill["mode_before"] == "smc" and kill["restored_s"] is None
