"""The x2 (attemperator-outlet) transmitter on the DCS paths: the optional OPC UA tag (tag map,
the gateway's quality core, the virtual DCS serving it only where its plant has one, the
connect-time check) and the historian CSV column. Real asyncua server and client, certificates
made in tmp_path, no mocks. All data synthetic."""
from __future__ import annotations

import copy
import math
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from _dcs_server import ServerThread, free_port

from hrsg_core.config import ConfigError
from hrsg_core.paths import config_path
from hrsg_dcs_gateway.bridge import BridgeConfig, BridgeError, OpcUaBridge
from hrsg_dcs_gateway.quality import (
    ABSENT,
    OptionalReading,
    TagValue,
    build_measurement,
)
from hrsg_dcs_gateway.security import Pki, read_credentials
from hrsg_dcs_gateway.tagmap import load_opcua_tag_map, parse_opcua_tag_map
from hrsg_historian.dcs_csv import read_dcs_csv_text
from hrsg_historian.dcs_tags import DcsTagMap, TagSpec
from hrsg_virtual_dcs.pki import init_pki

U_MAX = 8.0
X2_ON = ("sensor.x2_measured=true",)


def _doc() -> dict[str, Any]:
    return copy.deepcopy(yaml.safe_load(config_path("dcs_opcua.yaml").read_text()))


def _write_map(tmp: Path, doc: dict[str, Any], name: str = "map.yaml") -> Path:
    p = tmp / name
    p.write_text(yaml.safe_dump(doc))
    return p


# --- tag map --------------------------------------------------------------------------------
def test_the_shipped_map_lists_x2_if_present_and_a_map_without_it_has_none() -> None:
    tags = load_opcua_tag_map()
    x2 = tags.optional["x2_c"]
    assert (x2.tag, x2.node, x2.unit, x2.if_present) == ("TT-502", "TT-502.PV", "degC", True)
    assert x2 not in tags.measurements.values() and x2 in tags.read_tags()
    doc = _doc()
    del doc["measurements"]["TT-502"]
    plain = parse_opcua_tag_map(doc, "site.yaml", U_MAX)
    assert plain.optional == {} and plain.measurements == tags.measurements


@pytest.mark.parametrize("change, key, words", [
    (lambda m: m["TI-501"].update(if_present=True), "measurements.TI-501", "unknown keys"),
    (lambda m: m["TT-502"].update(if_present="yes"), "TT-502.if_present", "must be true"),
    (lambda m: m["TT-502"].update(unit="kg/s"), "TT-502.unit", "temperature"),
    (lambda m: m.update({"TT-503": dict(m["TT-502"], node="TT-503.PV")}), "TT-503.signal",
     "already mapped by tag TT-502"),
    (lambda m: m["TT-502"].update(node="TI-401.PV"), "node", "used twice"),
])
def test_a_bad_x2_tag_is_refused_naming_the_key(change, key, words) -> None:  # noqa: ANN001
    doc = _doc()
    change(doc["measurements"])
    with pytest.raises(ConfigError) as exc:
        parse_opcua_tag_map(doc, "site.yaml", U_MAX)
    assert key in str(exc.value) and words in str(exc.value), str(exc.value)


# --- quality core ---------------------------------------------------------------------------
def test_an_invalid_x2_is_nan_for_that_sample_logged_once_per_episode_and_never_blocks() -> None:
    tags = load_opcua_tag_map()
    doc = _doc()
    doc["measurements"]["TT-502"]["unit"] = "degF"
    spec = parse_opcua_tag_map(doc, "f.yaml", U_MAX).optional["x2_c"]
    r, now = OptionalReading(spec), 1000.0
    assert math.isclose(r.update(TagValue(932.0, "Good", now), now, 3.0), 500.0)   # degF
    assert r.reason == "" and r.episode == "" and not r.invalid_now
    lines = []
    for tv in (TagValue(932.0, "BadSensorFailure", now), TagValue(932.0, "Good", now - 10.0),
               TagValue(math.nan, "Good", now), None):
        assert math.isnan(r.update(tv, now, 3.0)) and r.invalid_now
        lines.append(r.episode)
    assert lines[0].startswith("x2_c TT-502 (TT-502.PV) bad_status: x2_c = NaN")
    assert lines[1:] == ["", "", ""]                      # one line per episode
    assert r.invalid == {"TT-502:bad_status": 1, "TT-502:stale": 1, "TT-502:nan": 1,
                         "TT-502:missing": 1}
    assert math.isclose(r.update(TagValue(950.0, "Good", now), now, 3.0), 510.0)
    assert r.episode == "x2_c TT-502 (TT-502.PV) valid again: 510"
    assert math.isnan(r.update(TagValue(5000.0, "Good", now), now, 3.0))
    assert r.reason == "out_of_range" and "out_of_range" in r.episode
    # the sample: x2 NaN, no invalid tag (the handover's inputs stay valid)
    meas, bad = build_measurement(tags, {}, 7, 1.0, now, x2_c=math.nan)
    assert math.isnan(meas.x2_c) and "TT-502" not in bad
    meas, _ = build_measurement(tags, {}, 7, 1.0, now, x2_c=512.5)
    assert meas.x2_c == 512.5
    # not mapped, or not on the server: NaN, never invalid
    for reading, why in ((OptionalReading(None), "not mapped"), (OptionalReading(spec), ABSENT)):
        if why == ABSENT:
            reading.set_absent(True)
        assert math.isnan(reading.update(TagValue(932.0, "Good", now), now, 3.0))
        assert reading.reason == why and not reading.invalid_now and reading.episode == ""


# --- the virtual DCS and the connect-time check ---------------------------------------------
@pytest.fixture(scope="module")
def pki(tmp_path_factory) -> Path:  # noqa: ANN001
    return init_pki(tmp_path_factory.mktemp("pki"))


def _bridge(srv: ServerThread, pki: Path, tags: Any = None) -> OpcUaBridge:
    client = Pki(pki, "client")
    return OpcUaBridge(BridgeConfig(srv.url, tags if tags is not None else srv.tags, client,
                                    read_credentials(client), period_s=0.05))


@pytest.fixture()
def x2_server(pki) -> Iterator[ServerThread]:  # noqa: ANN001
    srv = ServerThread(pki, free_port(), overrides=X2_ON)
    yield srv
    srv.stop()


def test_a_plant_with_an_x2_transmitter_serves_it_and_its_value_reaches_the_sample(
        x2_server, pki, tmp_path) -> None:  # noqa: ANN001
    """AnalogItemType with 0:EngineeringUnits degC and 0:EURange (checked at connect); the
    served value is the plant's measured x2; BadSensorFailure: NaN, the sample stays valid."""
    srv = x2_server
    tags = srv.tags
    spec = tags.optional["x2_c"]
    assert srv.server.serves_x2
    b = _bridge(srv, pki)
    b.start()
    r = OptionalReading(spec)

    def sample() -> tuple[float, dict[str, str]]:
        srv.tick()
        end = time.monotonic() + 10.0
        x1 = tags.measurements["x1_c"].node
        while time.monotonic() < end:
            snap = b.snapshot()
            if (x1 in snap and snap[x1].value == srv.dcs.meas.x1_c and spec.node in snap
                    and snap[spec.node].source_ts_s >= snap[x1].source_ts_s):
                break
            time.sleep(0.05)
        snap, now = b.snapshot(), time.time()
        x2 = r.update(snap.get(spec.node), now, tags.staleness_s)
        meas, bad = build_measurement(tags, snap, 1, 1.0, now, x2_c=x2)
        return meas.x2_c, bad

    try:
        assert b.absent == () and b.data_types[spec.node] == "Double"
        x2, bad = sample()
        assert x2 == srv.dcs.meas.x2_c and 100.0 < x2 < 650.0 and bad == {}
        srv.server.inject(spec.node, status="BadSensorFailure")
        x2, bad = sample()
        assert math.isnan(x2) and bad == {} and r.reason == "bad_status" and r.episode
        srv.server.inject(spec.node, status="Good")
        x2, bad = sample()
        assert x2 == srv.dcs.meas.x2_c and r.episode.endswith("valid again: " + f"{x2:g}")
    finally:
        b.stop()
    # the connect-time check covers the x2 tag: a map saying degF is refused, naming it
    doc = _doc()
    doc["measurements"]["TT-502"]["unit"] = "degF"
    wrong = load_opcua_tag_map(_write_map(tmp_path, doc), U_MAX)
    with pytest.raises(BridgeError, match=r"tag TT-502 \(TT-502.PV\): EngineeringUnits "
                                          r"expected degF"):
        _bridge(srv, pki, wrong).start()


def test_a_plant_without_x2_has_no_node_if_present_goes_on_and_a_required_tag_refuses(
        pki, tmp_path) -> None:  # noqa: ANN001
    srv = ServerThread(pki, free_port())              # short_test: no x2 transmitter
    try:
        assert not srv.server.serves_x2
        b = _bridge(srv, pki)
        b.start()                                     # shipped map: if_present
        try:
            assert b.absent == ("TT-502.PV",) and "TT-502.PV" not in b.data_types
            srv.tick()
            time.sleep(0.5)
            assert "TT-502.PV" not in b.snapshot() and "TI-501.PV" in b.snapshot()
        finally:
            b.stop()
        doc = _doc()
        del doc["measurements"]["TT-502"]["if_present"]   # a site that says it has one
        site = load_opcua_tag_map(_write_map(tmp_path, doc), U_MAX)
        with pytest.raises(BridgeError, match=r"tag TT-502 \(node ns=\d+;s=TT-502.PV\) does "
                                              r"not exist on .*fix the tag map"):
            _bridge(srv, pki, site).start()
    finally:
        srv.stop()


# --- historian CSV ------------------------------------------------------------------------------
HEADER = "Timestamp,TI [degC],F1 [kg/s],F2 [kg/s],T4 [degC],T5 [degC],F7 [kg/s],U [%]"
NOMINAL = "540,10,60,505,170,62,25"


def _csv_map(x2: bool) -> DcsTagMap:
    tags = {
        "TI": TagSpec("TI", "x1_c", None), "F1": TagSpec("F1", "d1", None),
        "F2": TagSpec("F2", "d2", None), "T4": TagSpec("T4", "d4", None),
        "T5": TagSpec("T5", "d5", None), "F7": TagSpec("F7", "d7", None),
        "U": TagSpec("U", "u_cmd_kg_s", None),
    }
    if x2:
        tags["TT"] = TagSpec("TT", "x2_c", None, range=(100.0, 650.0))
    return DcsTagMap(tags=tags, constants={"d3": 0.0}, u_max_kg_s=8.0, dt_s=1.0,
                     max_gap_s=10.0, d6_window_s=2.0)


@pytest.mark.parametrize("method, want", [("linear", [500.0, 502.0, 504.0, 504.0]),
                                          ("hold", [500.0, 500.0, 504.0, 504.0])])
def test_an_x2_column_is_resampled_like_the_process_values(method, want) -> None:  # noqa: ANN001
    rows = [f"{t},{NOMINAL},{x2}" for t, x2 in ((0, 932), (2, 939.2), (3, 939.2))]
    res = read_dcs_csv_text(HEADER + ",TT [degF]\n" + "\n".join(rows) + "\n", _csv_map(True),
                            method=method)
    assert [round(m.x2_c, 9) for m in res.measurements] == want       # degF -> degC
    assert not any("x2 transmitter" in w for w in res.report.warnings)


def test_a_bad_x2_cell_is_nan_and_never_invalidates_the_sample() -> None:
    rows = [f"{t},{NOMINAL},{x2}" for t, x2 in ((0, 500), (1, "Bad"), (2, 5000), (3, 503))]
    res = read_dcs_csv_text(HEADER + ",TT [degC]\n" + "\n".join(rows) + "\n", _csv_map(True),
                            method="hold")
    x2 = [m.x2_c for m in res.measurements]
    assert x2 == [500.0, 500.0, 500.0, 503.0] and "TT" in res.report.bad_values   # held
    assert sum(res.valid) >= 3 and all(res.signal_valid["x2_c"])
    plain = HEADER + "\n" + "\n".join(r.rsplit(",", 1)[0] for r in rows) + "\n"
    assert res.valid == read_dcs_csv_text(plain, _csv_map(False), method="hold").valid
    wrong = read_dcs_csv_text(HEADER + ",TT [kg/s]\n" + "\n".join(rows) + "\n",
                              _csv_map(True))                  # not a temperature: refused
    assert not wrong.report.ok and any("'TT': unit 'kg/s'" in e and "x2_c (temperature)" in e
                                       for e in wrong.report.errors), wrong.report.errors


def test_a_record_without_an_x2_column_says_it_has_no_x2_transmitter() -> None:
    text = HEADER + "\n" + "\n".join(f"{t},{NOMINAL}" for t in range(5)) + "\n"
    res = read_dcs_csv_text(text, _csv_map(False))
    assert all(math.isnan(m.x2_c) for m in res.measurements) and res.report.ok
    assert any(w.startswith("no x2 transmitter (no column with signal x2_c")
               for w in res.report.warnings), res.report.warnings


def test_replay_csv_carries_the_x2_column_to_the_trace_and_the_observer(tmp_path) -> None:  # noqa: ANN001
    """``hrsg replay-csv`` end to end (in-process) on the shipped synthetic export's first 150
    rows with a TT-502 column added: trace.csv's x2_meas_c is the column, resampled; the
    observer's x2_hat follows it (it injects e2 where x2 is measured)."""
    import csv

    import numpy as np

    from hrsg_bringup.commands import replay_csv
    from hrsg_historian.dcs_csv import read_dcs_csv
    from hrsg_historian.dcs_tags import load_tag_map

    root = Path(__file__).resolve().parents[2]
    lines = (root / "bags" / "dcs_sample" / "pareh_sar_export_synthetic.csv").read_text(
        encoding="utf-8").splitlines()
    out_lines, data = [], 0
    for ln in lines:
        if ln.startswith("#"):
            out_lines.append(ln)
        elif ln.startswith("Timestamp"):
            out_lines.append(ln + ",TT-502 [degC]")
        elif data < 150:
            data += 1
            try:         # a plausible attemperator outlet: the inlet (TI-401, K) less 6.5 degC
                x2 = f"{float(ln.split(',')[4]) - 273.15 - 6.5:.2f}"
            except ValueError:
                x2 = "Bad"
            out_lines.append(f"{ln},{x2}")
    export = tmp_path / "export_x2.csv"
    export.write_text("\n".join(out_lines) + "\n", encoding="utf-8")
    tag_text = config_path("dcs_tags.yaml").read_text(encoding="utf-8").replace(
        "tags:\n  TI-501:", "tags:\n  TT-502:\n    signal: x2_c\n    unit: degC\n"
        "    range: [100.0, 650.0]\n  TI-501:", 1)
    tag_file = tmp_path / "tags_x2.yaml"
    tag_file.write_text(tag_text, encoding="utf-8")
    out = tmp_path / "out"
    code = replay_csv.run([str(export), "--tags", str(tag_file), "--in-process", "--nodes",
                           "observer,pinn", "--out", str(out), "--no-plots"])
    assert code == 0
    assert "no x2 transmitter" not in (out / "dcs_report.txt").read_text()
    rows = list(csv.DictReader((out / "trace.csv").open()))
    x2 = np.array([float(r["x2_meas_c"]) for r in rows])
    x2_hat = np.array([float(r["x2_hat_c"]) for r in rows])
    src = read_dcs_csv(export, load_tag_map(tag_file))
    dt = src.measurements[1].t_s - src.measurements[0].t_s
    want = np.array([src.measurements[round(float(r["t_s"]) / dt)].x2_c for r in rows])
    assert len(rows) >= 100 and np.isfinite(x2).all() and np.array_equal(x2, want)
    assert np.abs(x2_hat - x2).max() < 1.0, np.abs(x2_hat - x2).max()


def test_the_historian_map_names_x2_once(tmp_path: Path) -> None:
    """``aux:x2_c`` (or aux: of any signal) is refused with the one name to use."""
    from hrsg_core.config import ConfigError
    from hrsg_core.paths import config_path
    from hrsg_historian.dcs_tags import load_tag_map

    doc = yaml.safe_load(config_path("dcs_tags.yaml").read_text())
    doc["tags"]["TI-403"] = {"signal": "aux:x2_c", "range": [200, 650]}
    path = tmp_path / "tags.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match=r"tags\.TI-403\.signal.*map it as signal: x2_c"):
        load_tag_map(path)
