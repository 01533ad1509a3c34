"""The operator setpoint as a measured signal at the gateway: TIC-501.SP read over OPC UA from
the virtual DCS (real asyncua server and client, certificates made in tmp_path, no mocks) into
PlantMeasurement.setpoint_c; an invalid value holds the last valid one."""
from __future__ import annotations

import math
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from _dcs_server import ServerThread, free_port

from hrsg_dcs_gateway.bridge import BridgeConfig, OpcUaBridge
from hrsg_dcs_gateway.quality import SetpointHold, TagValue, build_measurement
from hrsg_dcs_gateway.security import Pki, read_credentials
from hrsg_dcs_gateway.tagmap import load_opcua_tag_map
from hrsg_virtual_dcs.dcs import OperatorAction
from hrsg_virtual_dcs.pki import init_pki


def test_setpoint_hold_takes_valid_values_and_keeps_the_last_one() -> None:
    tags = load_opcua_tag_map()
    spec = tags.block["setpoint"]
    hold, now = SetpointHold(), 1000.0
    assert math.isnan(hold.update(spec, None, now, 3.0)) and hold.reason == "missing"
    assert hold.update(spec, TagValue(540.0, "Good", now), now, 3.0) == 540.0
    assert hold.reason == ""
    assert hold.update(spec, TagValue(537.0, "Good", now), now + 1, 3.0) == 537.0
    for tv, why in ((TagValue(530.0, "BadSensorFailure", now), "bad_status"),
                    (TagValue(530.0, "UncertainLastUsableValue", now), "uncertain_status"),
                    (TagValue(530.0, "Good", now - 10.0), "stale"),
                    (TagValue(math.nan, "Good", now), "nan")):
        assert hold.update(spec, tv, now, 3.0) == 537.0 and hold.reason == why
    assert hold.update(spec, TagValue(541.5, "Good", now), now, 3.0) == 541.5
    meas, bad = build_measurement(tags, {}, 3, 1.0, now, hold.value_c)
    assert meas.setpoint_c == 541.5 and "TIC-501.SP" not in bad   # never blocks the sample


@pytest.fixture(scope="module")
def pki(tmp_path_factory) -> Path:
    return init_pki(tmp_path_factory.mktemp("pki"))


@pytest.fixture()
def server(pki) -> Iterator[ServerThread]:
    srv = ServerThread(pki, free_port())
    yield srv
    srv.stop()


def test_an_operator_setpoint_change_reaches_the_measurement(server, pki) -> None:
    """The operator moves the setpoint on the DCS (a script action at 3 s): the next sample's
    setpoint_c is it; TIC-501.SP BadSensorFailure: the last valid one is kept."""
    tags = server.tags
    spec = tags.block["setpoint"]
    server.dcs._script.append(OperatorAction(3.0, "setpoint_c", 543.0))
    client = Pki(pki, "client")
    b = OpcUaBridge(BridgeConfig(server.url, tags, client, read_credentials(client),
                                 period_s=0.05))
    b.start()
    hold = SetpointHold()

    def setpoint_after_tick() -> float:
        server.tick()
        want = server.dcs.meas.sample_index
        end = time.monotonic() + 10.0
        x1 = tags.measurements["x1_c"].node
        while time.monotonic() < end:
            snap = b.snapshot()
            if (x1 in snap and snap[x1].value == server.dcs.meas.x1_c and spec.node in snap
                    and snap[spec.node].source_ts_s >= snap[x1].source_ts_s):
                break
            time.sleep(0.05)
        snap = b.snapshot()
        meas, _ = build_measurement(tags, snap, want, 1.0, time.time(),
                                    hold.update(spec, snap.get(spec.node), time.time(),
                                                tags.staleness_s))
        return meas.setpoint_c

    try:
        assert setpoint_after_tick() == 540.0          # the scenario's, served as TIC-501.SP
        assert server.dcs.t_s == 1.0
        setpoint_after_tick()
        assert setpoint_after_tick() == 543.0          # t = 3 s: the operator's
        assert server.dcs.truth.x1_ref_c == 543.0 and server.dcs.meas.setpoint_c == 543.0
        server.server.inject(spec.node, status="BadSensorFailure")
        server.dcs.setpoint_override_c = 530.0
        assert setpoint_after_tick() == 543.0 and hold.reason == "bad_status"
        server.server.inject(spec.node, status="Good")
        assert setpoint_after_tick() == 530.0 and hold.reason == ""
    finally:
        b.stop()
