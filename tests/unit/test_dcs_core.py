"""The ROS-free DCS cores: tag map, quality/staleness, handover, valve block, virtual DCS."""
from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from hrsg_core.config import ConfigError
from hrsg_core.paths import config_path
from hrsg_dcs_gateway.handover import (
    ENTERING,
    FOLLOWING,
    OFF,
    REFUSED,
    REQUESTED,
    Handover,
    HandoverInputs,
)
from hrsg_dcs_gateway.quality import TagValue, build_measurement, check, fresh_value
from hrsg_dcs_gateway.tagmap import MEASURED_SIGNALS, load_opcua_tag_map, parse_opcua_tag_map
from hrsg_plant_sim.scenario import load_scenario, resolve_scenario
from hrsg_virtual_dcs.dcs import OperatorAction, VirtualDcs, load_operator_script
from hrsg_virtual_dcs.valve_block import LOCAL, REMOTE, ValveBlock

U_MAX = 8.0


def _doc() -> dict:
    return yaml.safe_load(config_path("dcs_opcua.yaml").read_text())


def test_tag_map_loads_with_the_units_of_the_csv_tag_map():
    tags = load_opcua_tag_map(u_max_kg_s=U_MAX)
    assert set(tags.measurements) == set(MEASURED_SIGNALS)
    csv_map = yaml.safe_load(config_path("dcs_tags.yaml").read_text())["tags"]
    for name, spec in csv_map.items():      # same tag names and units as the historian map
        if spec["signal"] in tags.measurements:
            ours = tags.measurements[spec["signal"]]
            assert ours.tag == name
            assert ours.unit == spec.get("unit", ours.unit)
    fuel = tags.measurements["d1"]
    assert fuel.to_ours(36.0) == pytest.approx(10.0)             # t/h -> kg/s
    valve = tags.measurements["u_cmd_kg_s"]
    assert valve.to_ours(25.0) == pytest.approx(2.0)             # % of 8 kg/s
    assert valve.from_ours(valve.to_ours(37.5)) == pytest.approx(37.5)


@pytest.mark.parametrize("edit, key", [
    (lambda d: d["measurements"].pop("TI-501"), "measurements"),
    (lambda d: d["measurements"]["FI-101"].update(unit="bar"), "measurements.FI-101.unit"),
    (lambda d: d["measurements"]["FI-101"].update(unit="degC"), "measurements.FI-101.unit"),
    (lambda d: d["measurements"]["FI-101"].update(colour="red"), "measurements.FI-101"),
    (lambda d: d["block"].pop("heartbeat"), "block"),
    (lambda d: d["advisory"]["phi_hat"].update(node="TI-501.PV"), "node"),
    (lambda d: d["advisory"].update(valve_colour={"node": "Advisory.Colour"}), "advisory"),
    (lambda d: d["advisory"]["valve_leak"].update(unit="degC"), "advisory.valve_leak.unit"),
    (lambda d: d.update(staleness_s=0), "staleness_s"),
    (lambda d: d["measurements"]["TI-501"].update(range=[700, 300]), "measurements.TI-501.range"),
    (lambda d: d["measurements"]["TI-501"].update(type="Real"), "measurements.TI-501.type"),
    (lambda d: d["block"]["heartbeat"].update(type=["Double"]), "block.heartbeat.type"),
    (lambda d: d["block"]["mode"].update(type="Int32"), "block.mode.type"),
    (lambda d: d["advisory"]["valve_class"].update(type="UInt16"), "advisory.valve_class.type"),
    (lambda d: d["measurements"]["TI-501"].update(eu_range=[1, 1]),
     "measurements.TI-501.eu_range"),
    (lambda d: d["block"]["mode"].update(remote_value=2), "block.mode.remote_value"),
    (lambda d: d["block"]["heartbeat"].update(remote_value="R"), "block.heartbeat"),
    (lambda d: d.update(eu_range="sometimes"), "eu_range"),
])
def test_tag_map_errors_name_the_key(edit, key):
    doc = _doc()
    edit(doc)
    with pytest.raises(ConfigError) as err:
        parse_opcua_tag_map(doc, "x.yaml", U_MAX)
    assert err.value.key == key and err.value.file == "x.yaml"


def test_tag_map_types_and_ranges_for_the_connect_check():
    doc = _doc()
    doc["block"]["heartbeat"]["type"] = "Int32"
    doc["measurements"]["TI-501"].update(unit="degF", range=[300.0, 650.0])
    doc["eu_range"] = "optional"
    tags = parse_opcua_tag_map(doc, "x.yaml", U_MAX)
    assert tags.block["heartbeat"].types == ("Int32",) and tags.eu_range_policy == "optional"
    assert tags.block["mode"].types == ("String",) and tags.block["mode"].remote_value == "REMOTE"
    assert tags.measurements["d1"].types == ("Float", "Double")
    lo, hi = tags.measurements["x1_c"].range_in_unit()        # the valid range in degF
    assert (lo, hi) == pytest.approx((572.0, 1202.0))
    default = load_opcua_tag_map(u_max_kg_s=U_MAX)
    assert default.block["heartbeat"].types == ("UInt32", "UInt16", "Int32", "Int16")
    assert default.eu_range_policy == "required"


def test_quality_reasons():
    spec = load_opcua_tag_map(u_max_kg_s=U_MAX).measurements["x1_c"]
    now = 1000.0
    assert check(spec, TagValue(540.0, "Good", now - 1.0), now, 3.0) == (540.0, "")
    cases = {"missing": None, "bad_status": TagValue(540.0, "BadSensorFailure", now),
             "uncertain_status": TagValue(540.0, "UncertainLastUsableValue", now),
             "stale": TagValue(540.0, "Good", now - 3.5),
             "nan": TagValue(math.nan, "Good", now),
             "out_of_range": TagValue(900.0, "Good", now)}
    for reason, tv in cases.items():
        x, why = check(spec, tv, now, 3.0)
        assert why == reason and math.isnan(x)
    assert check(spec, TagValue(540.0, "Good", now + 10.0), now, 3.0)[1] == "stale"  # future
    assert check(spec, TagValue(540.0, "Good", math.nan), now, 3.0)[1] == "stale"   # no stamp
    assert fresh_value(TagValue(True, "Good", now), now, 3.0) is True
    assert fresh_value(TagValue(True, "Good", now - 5), now, 3.0) is None


def test_measurement_from_tags_marks_invalid_as_nan():
    tags = load_opcua_tag_map(u_max_kg_s=U_MAX)
    now = 50.0
    raw = {"x1_c": 540.0, "d1": 36.0, "d2": 60.0, "d3": 0.0, "d4": 460.0, "d5": 150.0,
           "d6": 0.0, "d7": 62.0, "u_cmd_kg_s": 25.0, "valve_pos_kg_s": 25.0}
    latest = {tags.measurements[s].node: TagValue(v, "Good", now) for s, v in raw.items()}
    pos = tags.measurements["valve_pos_kg_s"].node
    latest[pos] = TagValue(25.0, "BadCommunicationFailure", now)
    meas, bad = build_measurement(tags, latest, 7, 1.0, now)
    assert (meas.sample_index, meas.t_s) == (7, 7.0)
    assert meas.d.d1 == pytest.approx(10.0) and meas.u_cmd_kg_s == pytest.approx(2.0)
    assert not meas.valve_pos_valid and math.isnan(meas.valve_pos_kg_s)
    assert bad == {"ZI-601": "bad_status"}


def _ok(**kw) -> HandoverInputs:
    base = dict(permissive=True, readback_kg_s=2.0, command_kg_s=4.0, command_age_s=0.1,
                inputs_valid=True, error=False, dcs_remote=True)
    base.update(kw)
    return HandoverInputs(**base)


def test_handover_enters_from_the_readback_at_the_rate_limit():
    h = Handover(rate_limit_kg_s2=0.4, dt_s=1.0, u_max_kg_s=U_MAX, command_timeout_s=3.0)
    outs = [h.cycle(_ok()) for _ in range(7)]
    values = [d.remote_out_kg_s for d in outs]
    assert values[:5] == pytest.approx([2.4, 2.8, 3.2, 3.6, 4.0])   # bumpless from 2.0
    assert outs[0].state == ENTERING and outs[4].state == FOLLOWING
    assert values[6] == pytest.approx(4.0)
    fresh = Handover(0.4, 1.0, U_MAX, 3.0)          # entry needs the block output read back
    assert fresh.cycle(_ok(readback_kg_s=math.nan)).reason == "no_readback"


@pytest.mark.parametrize("inputs, reason", [
    (_ok(permissive=False), "no_permissive"), (_ok(inputs_valid=False), "invalid_inputs"),
    (_ok(error=True), "error"), (_ok(command_age_s=5.0), "no_fresh_command"),
    (_ok(command_kg_s=math.nan), "no_fresh_command"),
])
def test_handover_blocks_and_restarts_from_readback(inputs, reason):
    h = Handover(0.4, 1.0, U_MAX, 3.0)
    h.cycle(_ok())
    d = h.cycle(inputs)
    assert d.remote_out_kg_s is None and d.state == OFF and d.reason == reason
    again = h.cycle(_ok(readback_kg_s=1.0, command_kg_s=1.0))
    assert again.remote_out_kg_s == pytest.approx(1.0)   # from the new read-back, not 2.4


def test_handover_is_following_only_once_the_dcs_reports_remote():
    h = Handover(0.4, 1.0, U_MAX, 3.0, confirm_timeout_s=5.0)
    first = [h.cycle(_ok(dcs_remote=False, readback_kg_s=2.0 + 0.1 * i)) for i in range(3)]
    # not confirmed yet: requested, each write one step from the CURRENT read-back
    assert [d.state for d in first] == [REQUESTED] * 3
    assert [d.remote_out_kg_s for d in first] == pytest.approx([2.4, 2.5, 2.6])
    assert first[0].reason == "awaiting_remote"
    d = h.cycle(_ok(readback_kg_s=2.6))           # the DCS took 2.6 and reports REMOTE
    assert d.state == ENTERING and d.remote_out_kg_s == pytest.approx(3.0)
    states = [h.cycle(_ok()).state for _ in range(4)]
    assert states[-1] == FOLLOWING
    shed = h.cycle(_ok(dcs_remote=False, readback_kg_s=3.5))   # the DCS shed on its own
    assert shed.state == REQUESTED and shed.reason == "dcs_shed"
    assert shed.remote_out_kg_s == pytest.approx(3.9)          # re-entry from the read-back


def test_handover_not_confirmed_in_time_stops_for_good():
    h = Handover(0.4, 1.0, U_MAX, 3.0, confirm_timeout_s=3.0)
    states = [h.cycle(_ok(dcs_remote=False)) for _ in range(5)]
    assert [d.state for d in states] == [REQUESTED] * 3 + [REFUSED] * 2
    assert states[3].reason == "not_confirmed" and states[3].remote_out_kg_s is None
    assert h.cycle(_ok()).state == REFUSED        # REMOTE afterwards changes nothing
    assert h.blocked["not_confirmed"] == 1


def test_handover_names_a_lost_session_as_the_reason():
    h = Handover(0.4, 1.0, U_MAX, 3.0)
    h.cycle(_ok())
    d = h.cycle(_ok(connected=False, permissive=False, inputs_valid=False))
    assert d.state == OFF and d.reason == "disconnected"


def test_valve_block_remote_only_with_permissive_and_live_heartbeat():
    b = ValveBlock(shed_timeout_s=3.0, u_max_kg_s=U_MAX, out_kg_s=2.0)
    assert b.update(1.0, True, 0, 3.0, 2.0) == 2.0 and b.mode == LOCAL   # no beat yet
    assert b.update(2.0, True, 1, 3.0, 2.0) == 3.0 and b.mode == REMOTE
    for t in (3.0, 4.0, 5.0):                       # heartbeat stops after t = 2
        b.update(t, True, 1, 3.1, 2.5)
    assert b.mode == REMOTE                          # 3 s since the last change: still alive
    assert b.update(6.0, True, 1, 3.1, 2.5) == 2.5 and b.mode == LOCAL
    assert b.sheds[-1].reason == "heartbeat_timeout" and b.sheds[-1].t_s == 6.0
    b.update(7.0, True, 2, 3.0, 2.5)                # a new beat re-enters
    assert b.mode == REMOTE
    b.update(8.0, False, 3, 3.0, 2.6)               # permissive off: shed at once
    assert b.mode == LOCAL and b.sheds[-1].reason == "permissive_off"
    b.update(9.0, True, 3, 3.0, 2.6)                # permissive back, but no beat since
    assert b.mode == LOCAL
    b.update(10.0, True, 4, math.nan, 2.6)          # NaN remote output: stays LOCAL
    assert b.mode == LOCAL


def _dcs(**kw) -> VirtualDcs:
    sc = load_scenario(resolve_scenario("short_test"), ["duration_s=200", "warmup_s=20"])
    return VirtualDcs(sc, **kw)


def test_virtual_dcs_back_calculation_makes_the_shed_bumpless():
    dcs = _dcs(permissive=True, shed_timeout_s=2.0)
    for k in range(60):                  # remote output held away from the PID's wish
        dcs.heartbeat = k + 1
        dcs.remote_out_kg_s = 3.0 if k < 40 else 3.0 + 0.05 * (k - 40)
        dcs.step()
    assert dcs.block.mode == REMOTE
    last = dcs.block.out_kg_s
    for _ in range(4):                   # heartbeat stops
        dcs.step()
    assert dcs.block.mode == LOCAL
    shed = dcs.block.sheds[-1]
    assert shed.reason == "heartbeat_timeout"
    assert abs(shed.out_after_kg_s - shed.out_before_kg_s) <= 0.01 * U_MAX
    assert shed.out_before_kg_s == pytest.approx(last)
    summary = dcs.summary()
    assert summary["synthetic"] is True and summary["sheds"][0]["reason"] == "heartbeat_timeout"


def test_operator_script(tmp_path: Path):
    f = tmp_path / "ops.yaml"
    f.write_text("- {t_s: 5, permissive: true}\n- {t_s: 10, setpoint_c: 545}\n"
                 "- {t_s: 12, permissive: false}\n")
    script = load_operator_script(f)
    assert script[1] == OperatorAction(10.0, "setpoint_c", 545.0)
    dcs = _dcs(script=script)
    seen = []
    for _ in range(14):
        dcs.step()
        seen.append((dcs.t_s, dcs.permissive, dcs.setpoint_c()))
    assert (5.0, True, 540.0) in seen and (10.0, True, 545.0) in seen and seen[-1][1] is False
    f.write_text("- {t_s: 5, permissive: maybe}\n")
    with pytest.raises(ConfigError, match=r"\[0\]\.permissive"):
        load_operator_script(f)


def test_advisory_health_takes_the_valve_diagnosis_into_account():
    from hrsg_dcs_gateway.advisory import advisory_health

    assert advisory_health(False, False, None) == 0
    assert advisory_health(False, True, None) == 1
    assert advisory_health(True, True, None) == 2
    assert advisory_health(False, False, 1) == 1            # valve WARN raises an OK gateway
    assert advisory_health(False, False, 2) == 2            # passing valve, outlet cold: ERROR
    assert advisory_health(False, True, 0) == 1             # a healthy valve lowers nothing
    assert advisory_health(True, False, 1) == 2
    assert advisory_health(False, False, 7) == 2            # capped at ERROR


def test_valve_advisory_tags_are_optional_and_their_class_codes_fixed():
    from hrsg_core.signals import ValveHealth
    from hrsg_dcs_gateway.advisory import NO_VALVE_CLASS, VALVE_CLASS_CODES, valve_class_code
    from hrsg_dcs_gateway.bridge import variant_of
    from hrsg_diagnosis.isolation import CLASSES

    tags = load_opcua_tag_map(u_max_kg_s=U_MAX)          # the shipped map has both
    assert tags.advisory["valve_class"].node == "Advisory.ValveClass"
    assert tags.advisory["valve_leak"].to_ours(10.0) == pytest.approx(0.8)   # % of 8 kg/s
    doc = _doc()
    assert tags.advisory["valve_stiction"].to_ours(2.0) == pytest.approx(0.16)  # S 2 % of range
    for key in ("valve_class", "valve_leak", "valve_stiction"):
        del doc["advisory"][key]
    assert set(parse_opcua_tag_map(doc, "x.yaml", U_MAX).advisory) == {
        "valve_recommendation", "phi_hat", "x2_hat", "health"}
    # one code per class of the diagnosis, never reused; "no verdict" apart
    assert set(VALVE_CLASS_CODES) == set(CLASSES)
    assert sorted(VALVE_CLASS_CODES.values()) == list(range(len(CLASSES)))
    assert VALVE_CLASS_CODES["passing_valve"] == 2
    def health(fault_class: str, judged: bool) -> ValveHealth:
        nan = math.nan
        return ValveHealth(0, 0.0, fault_class, 1.0, 0, judged, nan, nan, 0.0, nan, nan, 0.0,
                           0.0, nan, nan, nan, nan, nan, nan, "")

    assert valve_class_code(health("passing_valve", True)) == 2
    assert valve_class_code(health("passing_valve", False)) == NO_VALVE_CLASS == -1
    assert valve_class_code(None) == NO_VALVE_CLASS
    with pytest.raises(ValueError, match="'leaking' has no advisory code"):
        valve_class_code(health("leaking", True))
    assert variant_of("valve_class").name == "Int32" and variant_of("valve_leak").name == "Double"
