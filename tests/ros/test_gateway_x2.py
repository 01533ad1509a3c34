"""The x2 transmitter through ``hrsg gateway`` (the real node graph, active mode) against the
virtual DCS (real asyncua server in this process, real PKI in tmp_path, its plant with
``sensor.x2_measured=true``): TT-502.PV reaches PlantMeasurement.x2_c; BadSensorFailure on it
gives NaN and a WARN, logged once, and does not shed the handover. Synthetic data."""
from __future__ import annotations

import asyncio
import math
import os
import re
import signal
import socket
import subprocess
import threading
import time

import pytest

from hrsg_bags.reader import read_bag_mcap
from hrsg_core import names
from hrsg_dcs_gateway.security import Pki
from hrsg_dcs_gateway.tagmap import load_opcua_tag_map
from hrsg_plant_sim.scenario import load_scenario, resolve_scenario
from hrsg_virtual_dcs.dcs import VirtualDcs
from hrsg_virtual_dcs.pki import init_pki
from hrsg_virtual_dcs.server import DcsServer
from test_gateway_graph import HRSG

pytestmark = pytest.mark.slow
RATE = 10.0


def test_x2_reaches_the_measurement_and_a_bad_x2_warns_without_shedding(tmp_path):
    pki = init_pki(tmp_path / "pki")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        url = f"opc.tcp://127.0.0.1:{s.getsockname()[1]}/hrsg/"
    tags = load_opcua_tag_map()
    x2 = tags.optional["x2_c"]
    sc = load_scenario(resolve_scenario("short_test"),
                       ["duration_s=900", "warmup_s=10", "sensor.x2_measured=true"])
    # a long heartbeat time-out: a stall of the loaded machine must not shed either
    dcs = VirtualDcs(sc, permissive=True, shed_timeout_s=50.0)
    server = DcsServer(dcs, tags, url, pki=Pki(pki, "server"), rate=RATE)
    loop = asyncio.new_event_loop()
    threading.Thread(target=loop.run_forever, daemon=True).start()
    stop = asyncio.Event()
    asyncio.run_coroutine_threadsafe(server.start(), loop).result(30)
    ran = asyncio.run_coroutine_threadsafe(server.run(stop), loop)
    bag = tmp_path / "bag"
    gw = subprocess.Popen([*HRSG, "gateway", "--endpoint", url, "--pki",
                           str(pki), "--mode", "active", "--scenario", "short_test", "--rate",
                           str(RATE), "--duration", "80", "--record", str(bag)],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          env=dict(os.environ, PYTHONUNBUFFERED="1"))
    lines: list[str] = []

    def read() -> None:
        assert gw.stdout is not None
        for line in gw.stdout:
            lines.append(line.rstrip())

    def wait_line(pattern: str, timeout: float = 60.0) -> None:
        end = time.monotonic() + timeout
        while not any(re.search(pattern, ln) for ln in lines):
            assert time.monotonic() < end and gw.poll() is None, "\n".join(lines[-40:])
            time.sleep(0.1)

    threading.Thread(target=read, daemon=True).start()
    try:
        wait_line(r"handover: following")
        time.sleep(2.0)
        t_bad = dcs.t_s
        server.inject(x2.node, status="BadSensorFailure")
        wait_line(r"x2_c TT-502 \(TT-502.PV\) bad_status")
        time.sleep(2.0)
        server.inject(x2.node, status="Good")
        t_good = dcs.t_s
        wait_line(r"x2_c TT-502 \(TT-502.PV\) valid again")
        time.sleep(0.5)
        gw.send_signal(signal.SIGINT)
        assert gw.wait(60) == 0, "\n".join(lines[-40:])
    finally:
        if gw.poll() is None:
            gw.kill()
        loop.call_soon_threadsafe(stop.set)
        ran.result(30)
        asyncio.run_coroutine_threadsafe(server.stop(), loop).result(30)
        loop.call_soon_threadsafe(loop.stop)
    log = "\n".join(lines)
    assert sum("bad_status: x2_c = NaN" in ln for ln in lines) == 1, log      # once per episode
    # x2 is optional: over the fault the handover stayed following and the block REMOTE
    i_bad = next(i for i, ln in enumerate(lines) if "bad_status: x2_c = NaN" in ln)
    i_good = next(i for i, ln in enumerate(lines) if "TT-502.PV) valid again" in ln)
    assert not [ln for ln in lines[i_bad:i_good] if "handover:" in ln], log
    assert "TT-502" not in "".join(ln for ln in lines if "handover:" in ln), log
    assert dcs.block.entries and dcs.block.entries[0] < t_bad
    assert not [sh for sh in dcs.block.sheds if t_bad <= sh.t_s <= t_good + 1.0], dcs.block.sheds
    r = dcs.record
    assert all(rem for t, rem in zip(r.t_s, r.remote) if t_bad <= t <= t_good)
    got = read_bag_mcap(bag, [names.TOPIC_MEASUREMENT, names.TOPIC_DIAGNOSTICS,
                              names.TOPIC_STATE])
    served = set(dcs.record.x2_meas_c)
    meas = [m.fields for m in got[names.TOPIC_MEASUREMENT]]
    finite = [m["x2_c"] for m in meas if math.isfinite(m["x2_c"])]
    nan = [int(m["sample_index"]) for m in meas if math.isnan(m["x2_c"])]
    assert len(finite) >= 10 and set(finite) <= served       # the DCS's values, unchanged
    # one NaN stretch, as long as the fault (the gateway counts its own samples: no offset)
    assert nan == list(range(nan[0], nan[0] + len(nan))), nan
    assert abs(len(nan) - (t_good - t_bad)) <= 5.0, (len(nan), t_bad, t_good)
    assert all(math.isfinite(m["x1_c"]) for m in meas)
    # the observer takes it (e2 injected on the x2 line where x2 is measured)
    x2_hat = {int(e.fields["sample_index"]): e.fields["x2_hat_c"]
              for e in got[names.TOPIC_STATE]}
    gap = [abs(x2_hat[int(m["sample_index"])] - m["x2_c"]) for m in meas
           if math.isfinite(m["x2_c"]) and int(m["sample_index"]) in x2_hat
           and int(m["sample_index"]) < nan[0]][5:]     # before the fault, after 5 samples
    print(f"x2: {len(finite)} samples measured, {len(nan)} NaN; max |x2_hat - x2| "
          f"{max(gap):.3f} degC before the fault")
    assert gap and max(gap) < 1.0
    levels = {}
    for d in got[names.TOPIC_DIAGNOSTICS]:
        for st in d.fields["status"]:
            if st["name"] == names.DIAG_DCS:
                x2_key = {kv["key"]: kv["value"] for kv in st["values"]}["x2"]
                levels.setdefault(x2_key, set()).add(int(st["level"]))
    assert levels.get("bad_status") == {1}, levels           # WARN while bad
    assert 0 in levels.get("valid", set()), levels             # OK once valid
