"""Valid-or-failed runs, undefined metrics with reasons, and the wording people read."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from hrsg_bringup.commands.sim import format_table
from hrsg_bringup.compare import format_metric
from hrsg_core import metrics as M
from hrsg_core.config import ConfigError
from hrsg_core.trace import trace_from_columns
from hrsg_harness.preflight import (
    check_domain_id,
    check_graph_options,
    check_timeout,
    load_validity_limits,
)

SC = SimpleNamespace(dt_s=1.0, warmup_s=0.0, converge_window_s=10.0, jumps=[])


def _trace(n: int = 40, **over: np.ndarray):
    cols = {"t_s": np.arange(n, dtype=float), "x1_c": np.full(n, 500.0),
            "x1_ref_c": np.full(n, 500.5), "x2_c": np.full(n, 400.0),
            "x2_hat_c": np.full(n, 400.1), "phi": np.zeros(n), "phi_hat": np.full(n, 0.01),
            "u_cmd_kg_s": np.linspace(0.0, 1.0, n), "u_eff_kg_s": np.full(n, 0.5)}
    cols.update(over)
    return trace_from_columns(cols)


def test_missing_commands_give_null_travel_with_a_reason() -> None:
    u = np.linspace(0.0, 1.0, 40)
    u[5:30] = math.nan                      # commands never recorded
    m = M.compute_metrics(_trace(u_cmd_kg_s=u), SC)
    assert m["valve_travel_kg_s"] is None
    assert m["valve_travel_reason"] == "u_cmd_kg_s has no value at 25 of 40 samples after warm-up"
    assert m["iae_c_s"] == pytest.approx(20.0) and "iae_reason" not in m


def test_every_null_metric_has_its_reason_and_no_value_is_nan() -> None:
    nan = np.full(40, math.nan)
    m = M.compute_metrics(_trace(x1_c=nan, phi_hat=nan, x2_hat_c=nan, u_cmd_kg_s=nan), SC)
    for key, reason in M.REASON_KEYS.items():
        assert (m[key] is None) == (reason in m), key
        assert not (isinstance(m[key], float) and math.isnan(m[key])), key
    assert m["rtf_reason"] == "no wall time measured"
    assert "x1_c has no value at 40 of 40" in m["iae_reason"]


def test_no_sample_after_warmup_is_the_reason() -> None:
    m = M.compute_metrics(_trace(), SimpleNamespace(dt_s=1.0, warmup_s=1e6,
                                                    converge_window_s=10.0, jumps=[]))
    assert m["max_abs_err_c"] is None and m["max_abs_err_reason"].startswith("no sample after")


def test_run_validity_from_late_ticks_and_missed_commands() -> None:
    limits = {"max_late_tick_share": 0.05, "max_missed_command_share": 0.05}
    assert M.run_validity(400, 0, 400, **limits) == (True, None)
    assert M.run_validity(400, 20, 380, **limits) == (True, None)
    valid, why = M.run_validity(400, 390, 97, **limits)
    assert not valid and why is not None
    assert "390 of 400 ticks late" in why and "the plant got 97 commands for 400 samples" in why


def test_metrics_document_carries_validity() -> None:
    doc = M.metrics_document({}, SimpleNamespace(dt_s=1.0, warmup_s=0.0, converge_window_s=1.0),
                             "smc", "default", valid=False, invalid_reason="late")
    assert doc["valid"] is False and doc["invalid_reason"] == "late"


def test_validity_limits_are_configured_in_graph_yaml() -> None:
    limits = load_validity_limits()
    assert 0.0 <= limits.max_late_tick_share <= 1.0
    assert 0.0 <= limits.max_missed_command_share <= 1.0


def test_validity_limits_reject_bad_values(tmp_path) -> None:
    f = tmp_path / "graph.yaml"
    f.write_text("hrsg_orchestrator:\n  ros__parameters:\n    validity:\n"
                 "      max_late_tick_share: 2.0\n      max_missed_command_share: 0.0\n")
    with pytest.raises(ConfigError, match="max_late_tick_share"):
        load_validity_limits(f)


@pytest.mark.parametrize("value", ["abc", "300", "-1", "1 2", "233"])
def test_bad_ros_domain_id_is_a_config_error(value: str) -> None:
    with pytest.raises(ConfigError, match=r"\$ROS_DOMAIN_ID: .*0\.\.232"):
        check_domain_id(None, {"ROS_DOMAIN_ID": value})


def test_domain_id_sources() -> None:
    assert check_domain_id(None, {}) is None
    assert check_domain_id(None, {"ROS_DOMAIN_ID": ""}) is None
    assert check_domain_id(None, {"ROS_DOMAIN_ID": "232"}) == 232
    assert check_domain_id(7, {"ROS_DOMAIN_ID": "abc"}) == 7
    with pytest.raises(ConfigError, match="--domain-id"):
        check_domain_id(300, {})


@pytest.mark.parametrize("timeout, connect", [(0.0, 60.0), (-5.0, 60.0), (None, 0.0),
                                              (math.nan, 60.0), (10.0, math.inf)])
def test_bad_timeouts_are_config_errors(timeout, connect) -> None:
    with pytest.raises(ConfigError, match="must be a number of seconds > 0"):
        check_graph_options(None, timeout, connect)


def test_timeout_none_is_allowed() -> None:
    assert check_timeout("--timeout", None) is None


def test_fractions_are_printed_as_percent() -> None:
    assert format_metric("frac_within_1c", 0.9429) == "94.3"
    assert format_metric("frac_within_1c", None) == "-"
    assert format_metric("iae_c_s", 77.61) == "77.61"
    table = format_table({"smc": {"frac_within_1c": 0.9429, "valid": False,
                                  "invalid_reason": "390 of 400 ticks late"}})
    assert "within +-1 degC, %" in table and "94.3" in table and "0.9429" not in table
    assert "INVALID run: 390 of 400 ticks late" in table
