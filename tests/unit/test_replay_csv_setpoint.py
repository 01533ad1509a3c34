"""The operator setpoint from a historian export: a column mapped to signal ``setpoint_c``
(hrsg_historian.dcs_csv) gives each sample's PlantMeasurement setpoint; the replay's controller
follows it (hrsg_replay.plan); a record without one says so and uses the fallback."""
from __future__ import annotations

import math
from pathlib import Path

from hrsg_historian.dcs_csv import read_dcs_csv_text
from hrsg_historian.dcs_tags import DcsTagMap, TagSpec, load_tag_map
from hrsg_plant_sim.model import load_model_config
from hrsg_replay.csv_source import CsvSource
from hrsg_replay.plan import ReplayConfig, plan_setpoint

HEADER = "Timestamp,TI [degC],F1 [kg/s],F2 [kg/s],T4 [degC],T5 [degC],F7 [kg/s],U [%]"
NOMINAL = "540,10,60,505,170,62,25"


def _map(setpoint: bool) -> DcsTagMap:
    tags = {
        "TI": TagSpec("TI", "x1_c", None), "F1": TagSpec("F1", "d1", None),
        "F2": TagSpec("F2", "d2", None), "T4": TagSpec("T4", "d4", None),
        "T5": TagSpec("T5", "d5", None), "F7": TagSpec("F7", "d7", None),
        "U": TagSpec("U", "u_cmd_kg_s", None),
    }
    if setpoint:
        tags["SP"] = TagSpec("SP", "setpoint_c", None, range=(300.0, 650.0))
    return DcsTagMap(tags=tags, constants={"d3": 0.0}, u_max_kg_s=8.0, dt_s=1.0,
                     max_gap_s=10.0, d6_window_s=2.0)


def test_a_setpoint_column_gives_each_sample_its_setpoint() -> None:
    rows = [f"{t},{NOMINAL},{sp}" for t, sp in
            ((0, 1004), (1, 1004), (2, 998.6), (3, "Bad"), (4, 998.6), (5, 2000))]
    text = HEADER + ",SP [degF]\n" + "\n".join(rows) + "\n"
    res = read_dcs_csv_text(text, _map(True), method="hold")
    sp = [m.setpoint_c for m in res.measurements]
    assert math.isclose(sp[0], 540.0) and math.isclose(sp[2], 537.0)   # degF -> degC
    assert math.isclose(sp[3], 537.0)                          # "Bad": held (method hold)
    assert math.isclose(sp[5], 537.0) and "SP" in res.report.bad_values   # out of range: held
    plain = HEADER + "\n" + "\n".join(r.rsplit(",", 1)[0] for r in rows) + "\n"
    assert res.valid == read_dcs_csv_text(plain, _map(False), method="hold").valid   # never
    assert sum(res.valid) >= 4                                     # invalidates a sample
    assert not any("no setpoint column" in w for w in res.report.warnings)


def test_a_setpoint_step_stays_a_step_when_the_export_is_resampled_linearly() -> None:
    rows = [f"{t},{NOMINAL},{sp}" for t, sp in ((0, 1004), (2, 1004), (4, 998.6), (6, 998.6))]
    text = HEADER + ",SP [degF]\n" + "\n".join(rows) + "\n"
    res = read_dcs_csv_text(text, _map(True), method="linear")
    sp = [round(m.setpoint_c, 9) for m in res.measurements]
    assert sp[:5] == [540.0, 540.0, 540.0, 540.0, 537.0]     # held until the new value's time

def test_a_record_without_a_setpoint_column_says_so() -> None:
    text = HEADER + "\n" + "\n".join(f"{t},{NOMINAL}" for t in range(5)) + "\n"
    res = read_dcs_csv_text(text, _map(False))
    assert all(math.isnan(m.setpoint_c) for m in res.measurements)
    assert any("no setpoint column (signal setpoint_c" in w for w in res.report.warnings)


def test_the_replay_follows_the_measured_setpoint(tmp_path: Path) -> None:
    """CsvSource over an export with a setpoint column: plan_setpoint names it, in_force takes
    it per sample; without the column every sample takes the fallback (--setpoint-c)."""
    rows = [f"2024-01-01T00:00:{t:02d},{NOMINAL},{sp}" for t, sp in
            ((0, 540.0), (1, 540.0), (2, 537.0), (3, "Bad"), (4, 537.0), (5, 537.0))]
    path = tmp_path / "export.csv"
    path.write_text(HEADER + ",SP [degC]\n" + "\n".join(rows) + "\n")
    src = CsvSource(path, _map(True), method="linear")
    cfg = ReplayConfig(setpoint_c=545.0)
    plan = plan_setpoint(src, cfg, load_model_config())
    assert plan.measured == src.n_samples > 0
    assert plan.origin.startswith("the recording's measured setpoint")
    ref = plan.in_force(src.all_samples())
    assert ref[0] == 540.0 and ref[-1] == 537.0
    path2 = tmp_path / "export2.csv"
    path2.write_text(HEADER + "\n" + "\n".join(r.rsplit(",", 1)[0] for r in rows) + "\n")
    src2 = CsvSource(path2, _map(False))
    plan2 = plan_setpoint(src2, cfg, load_model_config())
    assert plan2.measured == 0 and "no measured setpoint" in plan2.origin
    assert plan2.in_force(src2.all_samples()) == [545.0] * src2.n_samples


def test_the_shipped_tag_map_accepts_a_setpoint_signal(tmp_path: Path) -> None:
    base = Path(__file__).resolve().parents[2] / "config" / "dcs_tags.yaml"
    entry = "  TIC-501.SP:\n    signal: setpoint_c\n    range: [300.0, 650.0]\n"
    text = base.read_text().replace("\ntags:\n", "\ntags:\n" + entry, 1)
    path = tmp_path / "tags.yaml"
    path.write_text(text)
    tm = load_tag_map(path)
    assert tm.tags["TIC-501.SP"].signal == "setpoint_c"
