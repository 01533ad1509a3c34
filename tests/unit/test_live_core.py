"""The live view's plain cores: ``--live [HOST:]PORT`` and the derived channels; the CLI's check."""
from __future__ import annotations

import math
import socket
import subprocess
import sys

import pytest

from hrsg_core import names
from hrsg_core.config import ConfigError
from hrsg_core.signals import Disturbances, Measurement, Truth, ValveCommand
from hrsg_live.address import LiveAddress, check_port_free, exposure_warning, parse_live
from hrsg_live.derive import SCHEMAS, LiveDeriver, Status


@pytest.mark.parametrize("text, host, port", [
    ("8765", "127.0.0.1", 8765), ("127.0.0.1:9000", "127.0.0.1", 9000),
    ("localhost:1", "localhost", 1), ("[::1]:65535", "::1", 65535),
    ("0.0.0.0:8765", "0.0.0.0", 8765), ("plant-hmi.example:8765", "plant-hmi.example", 8765)])
def test_parse_live_accepts(text: str, host: str, port: int) -> None:
    assert parse_live(text) == LiveAddress(host, port)


@pytest.mark.parametrize("text", ["", "0", "65536", "-1", "80x", ":8765", "host:", "a b:80",
                                  "[::1]8765", "[::1", "1.2.3.4:99999", "under_score:80"])
def test_parse_live_refuses_with_one_line(text: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_live(text)
    message = str(err.value)
    assert message.startswith("--live: ") and "\n" not in message
    assert "PORT or HOST:PORT" in message


def test_only_a_non_loopback_host_warns() -> None:
    for text in ("8765", "127.0.0.2:8765", "localhost:8765", "[::1]:8765"):
        assert exposure_warning(parse_live(text)) is None
    warning = exposure_warning(parse_live("0.0.0.0:8765"))
    assert warning is not None and "\n" not in warning
    assert "plant" in warning and "127.0.0.1" in warning


def test_a_port_in_use_is_refused() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(ConfigError, match="cannot listen there"):
            check_port_free(LiveAddress("127.0.0.1", port))


def _meas(k: int, x1: float) -> Measurement:
    d = Disturbances.from_mapping({f"d{i}": 1.0 for i in range(1, 8)})
    return Measurement(sample_index=k, t_s=float(k), dt_s=1.0, x1_c=x1, d=d, u_cmd_kg_s=0.0)


def _truth(k: int, ref: float) -> Truth:
    return Truth(sample_index=k, t_s=float(k), x1_c=540.0, x2_c=500.0, phi=0.0, leak_frac=0.0,
                 u_eff_kg_s=0.0, x1_ref_c=ref)


def test_control_error_from_the_schedule_and_from_the_truth() -> None:
    with_schedule = LiveDeriver(lambda k: 540.0 + k)
    [(channel, rec)] = with_schedule.on_measurement(_meas(2, 543.5))
    assert channel == names.LIVE_CONTROL_ERROR
    assert rec["x1_ref_c"] == 542.0 and rec["error_c"] == 1.5 and rec["within_band"] is False
    assert with_schedule.on_truth(_truth(2, 0.0)) == []       # the schedule wins
    from_truth = LiveDeriver()
    assert from_truth.on_measurement(_meas(0, 540.4)) == []   # waits for its truth
    [(_, rec)] = from_truth.on_truth(_truth(0, 540.0))
    assert rec["error_c"] == pytest.approx(0.4) and rec["within_band"] is True
    assert from_truth.on_truth(_truth(1, 541.0)) == []        # truth first, then measurement
    [(_, rec)] = from_truth.on_measurement(_meas(1, 539.0))
    assert rec["error_c"] == -2.0
    [(_, rec)] = LiveDeriver(lambda k: 540.0).on_measurement(_meas(3, math.nan))
    assert rec["error_c"] is None and rec["within_band"] is False


def test_mode_health_and_handover() -> None:
    d = LiveDeriver()
    [(channel, rec)] = d.on_command(ValveCommand(4, 1.0, 1.2, 0.1, "fallback-pi", True))
    assert channel == names.LIVE_MODE and rec == {"sample_index": 4, "mode": "fallback-pi",
                                                  "shadow": False, "saturated": True}
    ok = Status("hrsg_pinn: health", 0, "ok", {})
    links = Status("hrsg_pinn: links", 2, "", {})
    [(channel, rec)] = d.on_statuses([ok, links])
    assert channel == names.LIVE_HEALTH and rec["level"] == 0 and rec["statuses"] == 1
    assert d.on_statuses([ok]) == []                            # unchanged: nothing new
    warn = Status("hrsg_controller: safety", 1, "fallback engaged", {})
    [(_, rec)] = d.on_statuses([warn])
    assert (rec["level_name"], rec["worst"], rec["message"]) == \
        ("WARN", "hrsg_controller: safety", "fallback engaged")
    dcs = Status(names.DIAG_DCS, 0, "auto, active", {"handover_state": "active",
                                                      "mode": "auto", "connected": "True"})
    updates = dict(d.on_statuses([dcs]))
    assert updates[names.LIVE_HANDOVER]["state"] == "active"
    current = dict(d.current())
    assert current[names.LIVE_HANDOVER]["state"] == "active"
    assert current[names.LIVE_HEALTH]["level"] == 1
    assert dict(LiveDeriver().current())[names.LIVE_HANDOVER]["state"] == "none"


def test_every_derived_record_matches_its_schema() -> None:
    d = LiveDeriver(lambda k: 540.0)
    records = (d.on_measurement(_meas(0, 541.0))
               + d.on_command(ValveCommand(0, 1.0, 1.0, 0.0, "smc", False))
               + d.on_statuses([Status(names.DIAG_DCS, 2, "down", {"handover_state": "local"})])
               + d.current())
    assert {c for c, _ in records} == set(SCHEMAS) - {names.LIVE_VALVE_VERDICT}
    for channel, rec in records:
        assert set(rec) == set(SCHEMAS[channel]["properties"]), channel


def test_hrsg_run_refuses_a_bad_live_option_before_anything_starts() -> None:
    for value in ("0", "[::1"):
        out = subprocess.run([sys.executable, "-m", "hrsg_bringup.cli", "run", "--scenario",
                              "short_test", "--live", value, "--no-plots"],
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 2, out.stdout + out.stderr
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("hrsg run: error: --live: "), lines
        assert "started" not in out.stdout + out.stderr


# What Foxglove's and Lichtblick's JSON Schema reader (parseJsonSchema of their mcap-support
# package) accepts for a field: exactly one of these types, not a list of types.
CLIENT_FIELD_TYPES = {"boolean", "string", "number", "integer", "object", "array"}


def _json_channel_schemas() -> dict[str, dict[str, object]]:
    from hrsg_bringup.commands.dcs_sim import DCS_BLOCK_SCHEMA
    return {**SCHEMAS, names.LIVE_DCS_BLOCK: DCS_BLOCK_SCHEMA}


@pytest.mark.parametrize("channel", sorted(_json_channel_schemas()))
def test_every_json_field_has_one_type_a_client_reads(channel: str) -> None:
    schema = _json_channel_schemas()[channel]
    assert schema["type"] == "object"
    properties = schema["properties"]
    assert isinstance(properties, dict) and properties
    for field, spec in properties.items():
        assert spec["type"] in CLIENT_FIELD_TYPES, f"{channel}.{field}: type {spec['type']!r}"
