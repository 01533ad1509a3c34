"""hrsg_historian.dcs_csv: historian CSV -> Measurements, with a counted report, never a crash."""
from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hrsg_core.config import ConfigError
from hrsg_core.signals import SOURCE_DCS_LOG
from hrsg_historian.dcs_csv import read_dcs_csv, read_dcs_csv_text, split_header
from hrsg_historian.dcs_tags import DcsTagMap, TagSpec, load_tag_map

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "bags" / "dcs_sample" / "pareh_sar_export_synthetic.csv"

HEADER = "Timestamp,TI [degC],F1 [kg/s],F2 [kg/s],T4 [degC],T5 [degC],F7 [kg/s],U [%]"
NOMINAL = "540,10,60,505,170,62,25"


def _map(**overrides: object) -> DcsTagMap:
    tags = {
        "TI": TagSpec("TI", "x1_c", None), "F1": TagSpec("F1", "d1", None),
        "F2": TagSpec("F2", "d2", None), "T4": TagSpec("T4", "d4", None),
        "T5": TagSpec("T5", "d5", None), "F7": TagSpec("F7", "d7", None),
        "U": TagSpec("U", "u_cmd_kg_s", None),
    }
    kw: dict[str, object] = dict(tags=tags, constants={"d3": 0.0}, u_max_kg_s=8.0, dt_s=1.0,
                                 max_gap_s=10.0, d6_window_s=2.0)
    kw.update(overrides)
    return DcsTagMap(**kw)  # type: ignore[arg-type]


def _rows(times: list[float], row: str = NOMINAL) -> str:
    return "\n".join(f"{t},{row}" for t in times)


def _csv(body: str, header: str = HEADER) -> str:
    return header + "\n" + body + "\n"


def _finite_valid(result) -> None:  # noqa: ANN001
    for m, ok in zip(result.measurements, result.valid):
        if ok:
            values = [m.x1_c, m.u_cmd_kg_s, m.t_s, m.dt_s, *m.d.as_tuple()]
            assert all(math.isfinite(v) for v in values), m
            assert math.isfinite(m.valve_pos_kg_s) == m.valve_pos_valid, m


def test_split_header_units() -> None:
    assert split_header("TI-501 [degF]") == ("TI-501", "degF")
    assert split_header(" FI-101 (t/h) ") == ("FI-101", "t/h")
    assert split_header("FC-601.OUT") == ("FC-601.OUT", None)


def test_unit_conversion_scale_offset_and_percent_of_valve_range() -> None:
    tags = {
        "TI": TagSpec("TI", "x1_c", "degF"), "F1": TagSpec("F1", "d1", "t/h"),
        "F2": TagSpec("F2", "d2", "kg/h"), "T4": TagSpec("T4", "d4", "K"),
        "T5": TagSpec("T5", "d5", None, scale=0.1, offset=2.0),
        "F7": TagSpec("F7", "d7", "klb/h"), "U": TagSpec("U", "u_cmd_kg_s", "%"),
        "V": TagSpec("V", "valve_pos_kg_s", "%"), "P": TagSpec("P", "aux:p_bar", "kPa"),
    }
    header = "Timestamp,TI,F1,F2 [kg/h],T4 [K],T5 [degC],F7,U,V [%],P"
    text = _csv(_rows([0, 1, 2], "1004,36,216000,778.15,1680,10,25,12.5,10500"), header)
    res = read_dcs_csv_text(text, _map(tags=tags))
    assert res.report.ok, res.report.text()
    m = res.measurements[2]
    assert m.x1_c == pytest.approx(540.0)
    assert m.d.d1 == pytest.approx(10.0)
    assert m.d.d2 == pytest.approx(60.0)
    assert m.d.d4 == pytest.approx(505.0)
    assert m.d.d5 == pytest.approx(170.0)                     # 1680 * 0.1 + 2
    assert m.d.d7 == pytest.approx(10 * 453.59237 / 3600)
    assert m.u_cmd_kg_s == pytest.approx(2.0)                 # 25 % of 8 kg/s
    assert m.valve_pos_kg_s == pytest.approx(1.0) and m.valve_pos_valid
    assert res.aux["p_bar"][0] == pytest.approx(105.0)
    assert m.source == SOURCE_DCS_LOG and m.d.d3 == 0.0


def test_linear_and_hold_resampling_of_irregular_samples() -> None:
    tags = dict(_map().tags)
    tags["V"] = TagSpec("V", "valve_pos_kg_s", "kg/s")
    header = HEADER + ",V"
    body = "\n".join(f"{t},{NOMINAL},{v}" for t, v in [(0, 0.0), (2.5, 5.0), (4.0, 8.0)])
    lin = read_dcs_csv_text(_csv(body, header), _map(tags=tags))
    assert [m.valve_pos_kg_s for m in lin.measurements] == pytest.approx([0, 2, 4, 6, 8])
    assert [m.t_s for m in lin.measurements] == [0, 1, 2, 3, 4]
    hold = read_dcs_csv_text(_csv(body, header), _map(tags=tags), method="hold")
    assert [m.valve_pos_kg_s for m in hold.measurements] == pytest.approx([0, 0, 0, 5, 8])
    half = read_dcs_csv_text(_csv(body, header), _map(tags=tags), dt_s=0.5)
    assert len(half.measurements) == 9 and half.measurements[3].valve_pos_kg_s == pytest.approx(3.0)


def test_gap_longer_than_limit_gives_invalid_samples_not_zeros() -> None:
    times = [0, 1, 2, 3, 18, 19, 20]                     # 15 s hole > max_gap 10 s
    text = "# comment line 1\n" + _csv(_rows(times))
    res = read_dcs_csv_text(text, _map())
    assert len(res.measurements) == 21
    x1_invalid = [k for k, ok in enumerate(res.signal_valid["x1_c"]) if not ok]
    assert x1_invalid == list(range(4, 18))
    # d6 (derived from d4 over a 3-sample window) needs 2 samples of history after the gap
    d6_invalid = [k for k, ok in enumerate(res.signal_valid["d6"]) if not ok]
    assert d6_invalid == [0] + list(range(4, 20))
    assert [k for k, ok in enumerate(res.valid) if not ok] == d6_invalid
    for k in range(4, 18):
        m = res.measurements[k]
        assert math.isnan(m.x1_c) and math.isnan(m.d.d1) and not res.valid[k]
    assert res.valid[3] and res.valid[20] and not res.valid[18]
    # every tag reports the gap with the bracketing lines (line 1 comment, 2 header, 3.. data)
    gaps = [g for g in res.report.gaps if g.tag == "TI"]
    assert len(gaps) == 1
    g = gaps[0]
    got = (g.start_t_s, g.end_t_s, g.line_before, g.line_after, g.invalid_samples)
    assert got == (3, 18, 6, 7, 14)
    assert res.report.invalid_by_signal["x1_c"] == 14
    assert res.report.samples_valid == 21 - 17
    _finite_valid(res)


def test_short_gap_is_bridged_by_interpolation() -> None:
    text = _csv(_rows([0, 1, 2]) + "\n3,Bad,10,60,505,170,62,25\n" + _rows([4, 5]))
    res = read_dcs_csv_text(text, _map())
    assert res.valid[3] and res.measurements[3].x1_c == pytest.approx(540.0)
    assert not res.report.gaps
    assert [i.line for i in res.report.bad_quality["TI"]] == [5]


def test_bad_rows_and_cells_are_counted_with_line_numbers() -> None:
    body = "\n".join([
        "0,540,10,60,505,170,62,25",            # line 2
        "1,540,I/O Timeout,60,505,170,62,25",   # 3: bad quality
        "not-a-time,540,10,60,505,170,62,25",   # 4: bad row
        "2,540,10,#N/A,505,170,62,25",          # 5: bad quality
        "",                                     # 6: blank, ignored
        "3,540,10,60,,170,62,25",               # 7: empty cell
        "4,54O.1,10,60,505,170,62,25",          # 8: not a number (letter O)
        "5,540,10,60,505,170,62,inf",           # 9: non-finite
        "6,540,10,60,505,170,62,\"25",          # 10: unterminated quote -> still one cell
        "7,9999,10,60,505,170,62,25",           # 11: fine (no range configured)
    ])
    res = read_dcs_csv_text(_csv(body), _map())
    r = res.report
    assert [(i.line, i.reason) for i in r.bad_rows] == [(4, "unreadable or out-of-range timestamp")]
    assert [i.line for i in r.bad_quality["F1"]] == [3]
    assert [i.text for i in r.bad_quality["F1"]] == ["I/O Timeout"]
    assert [i.line for i in r.bad_quality["F2"]] == [5]
    assert [i.line for i in r.bad_quality["T4"]] == [7]
    assert [i.line for i in r.bad_values["TI"]] == [8]
    assert [i.line for i in r.bad_values["U"]] == [9]
    assert r.data_rows == 9 and r.rows_used == 8          # blank line 6 is not a data row
    assert r.bad_cell_count() == 5 and r.bad_cell_count("F1") == 1
    assert r.ok                                  # bad data is counted, not an error
    assert "lines 4" in r.text() and "I/O Timeout" in r.text()
    _finite_valid(res)


def test_range_violations_are_bad_values() -> None:
    tags = dict(_map().tags)
    tags["TI"] = TagSpec("TI", "x1_c", None, range=(300.0, 650.0))
    res = read_dcs_csv_text(_csv(_rows([0, 1]) + "\n2,9999,10,60,505,170,62,25"), _map(tags=tags))
    assert [i.line for i in res.report.bad_values["TI"]] == [4]
    assert "outside range" in res.report.bad_values["TI"][0].reason


def test_unknown_columns_warn_and_missing_tags_are_errors() -> None:
    header = "Timestamp,TI [degC],F1 [kg/s],F2 [kg/s],T4 [degC],T5 [degC],XX-1 [ppm],U [%]"
    res = read_dcs_csv_text(_csv(_rows([0, 1, 2])), _map(), source="x.csv")
    assert res.report.ok
    res = read_dcs_csv_text(_csv(_rows([0, 1, 2]), header), _map())
    r = res.report
    assert r.unknown_columns == ["XX-1"] and any("XX-1" in w for w in r.warnings)
    assert r.missing_tags == ["F7"] and not r.ok
    assert any("F7" in e and "missing" in e for e in r.errors)
    assert len(res.measurements) == 3 and not any(res.valid)
    assert all(math.isnan(m.d.d7) for m in res.measurements)


def test_header_unit_contradicting_the_map_is_an_error() -> None:
    tags = dict(_map().tags)
    tags["TI"] = TagSpec("TI", "x1_c", "degF")
    res = read_dcs_csv_text(_csv(_rows([0, 1])), _map(tags=tags))   # header says degC
    assert not res.report.ok and any("contradicts" in e for e in res.report.errors)
    assert not any(res.valid)
    tags["TI"] = TagSpec("TI", "x1_c", None)
    res = read_dcs_csv_text(_csv(_rows([0, 1]), HEADER.replace("TI [degC]", "TI [t/h]")),
                            _map(tags=tags))
    assert any("does not fit signal x1_c" in e for e in res.report.errors)


def test_non_monotonic_timestamps_are_dropped_and_reported() -> None:
    body = "\n".join([_rows([0, 1, 2, 3]), "2,999,10,60,505,170,62,25", "3,999,10,60,505,170,62,25",
                      _rows([4, 5])])
    res = read_dcs_csv_text(_csv(body), _map())
    assert [i.line for i in res.report.non_monotonic] == [6, 7]
    assert res.report.rows_used == 6
    assert all(m.x1_c == 540.0 for m in res.measurements), "dropped rows never leak in"


def test_d6_is_derived_from_d4_causally_and_used_when_a_tag() -> None:
    body = "\n".join(f"{t},540,10,60,{505 + 0.5 * t},170,62,25" for t in range(10))
    res = read_dcs_csv_text(_csv(body), _map())
    d6 = [m.d.d6 for m in res.measurements]
    assert math.isnan(d6[0]) and not res.valid[0]
    assert d6[1:] == pytest.approx([0.5] * 9)
    assert any("d6 derived" in w for w in res.report.warnings)
    tags = dict(_map().tags)
    tags["D6"] = TagSpec("D6", "d6", "degC/min")
    body6 = "\n".join(f"{t},540,10,60,{505 + 0.5 * t},170,62,25,6" for t in range(3))
    res6 = read_dcs_csv_text(_csv(body6, HEADER + ",D6"), _map(tags=tags))
    assert [m.d.d6 for m in res6.measurements] == pytest.approx([0.1] * 3) and all(res6.valid)


def test_command_of_sample_k_is_the_command_at_t_k_minus_1() -> None:
    body = "\n".join(f"{t},540,10,60,505,170,62,{10 * t}" for t in range(4))
    res = read_dcs_csv_text(_csv(body), _map())
    assert [m.u_cmd_kg_s for m in res.measurements] == pytest.approx([0.0, 0.0, 0.8, 1.6])
    res0 = read_dcs_csv_text(_csv(body), _map(u_cmd_shift_samples=0))
    assert [m.u_cmd_kg_s for m in res0.measurements] == pytest.approx([0.0, 0.8, 1.6, 2.4])


def test_semicolon_decimal_comma_iso_and_epoch_times() -> None:
    header = HEADER.replace(",", ";")
    body = ("2024-03-01T10:00:00;540,5;10;60;505;170;62;25\n"
            "2024-03-01T10:00:01;541,5;10;60;505;170;62;25")
    res = read_dcs_csv_text(_csv(body, header), _map(utc_offset_h=3.5))
    assert [m.x1_c for m in res.measurements] == [540.5, 541.5]
    assert res.report.t0_epoch_s == pytest.approx(1709274600.0)   # 06:30 UTC
    epoch = read_dcs_csv_text(_csv(_rows([1709274600.0, 1709274601.5])), _map())
    assert epoch.report.t0_epoch_s == 1709274600.0 and len(epoch.measurements) == 2
    zulu = read_dcs_csv_text(_csv("2024-03-01T06:30:00Z," + NOMINAL), _map(utc_offset_h=3.5))
    assert zulu.report.t0_epoch_s == pytest.approx(1709274600.0)


def test_empty_and_absurd_inputs_are_reported_not_raised() -> None:
    for text in ("", "# only a comment\n", "\n\n", "a,b,c\n1,2,3\n"):
        res = read_dcs_csv_text(text, _map())
        assert not res.report.ok and res.measurements == []
    huge = read_dcs_csv_text(_csv(_rows([0, 4_000_000_000])), _map())
    assert not huge.report.ok and "max_samples" in huge.report.errors[0]
    bad_dt = read_dcs_csv_text(_csv(_rows([0, 1])), _map(), dt_s=0.0)
    assert not bad_dt.report.ok
    missing = read_dcs_csv("/nonexistent/export.csv", _map())
    assert not missing.report.ok and "cannot read" in missing.report.errors[0]


def test_shipped_synthetic_sample_with_shipped_tag_map() -> None:
    assert "synthetic" in SAMPLE.name
    assert SAMPLE.read_text().splitlines()[0].startswith("# SYNTHETIC")
    tmap = load_tag_map()
    res = read_dcs_csv(SAMPLE, tmap)
    r = res.report
    assert r.ok, r.text()
    assert r.unknown_columns == ["AI-999"]
    assert [i.line for i in r.bad_rows] == [107]
    assert [i.line for i in r.non_monotonic] == [258]
    assert [i.line for i in r.bad_values["TI-501"]] == [47]
    gaps = {(g.tag, g.signal) for g in r.gaps}
    assert gaps == {("FI-101", "d1"), ("TI-402", "d5")}
    d5_gap = next(g for g in r.gaps if g.tag == "TI-402")
    assert 45.0 <= d5_gap.duration_s <= 50.0
    assert len(res.measurements) == 900 and 800 < r.samples_valid < 900
    ok = [m for m, v in zip(res.measurements, res.valid) if v]
    assert all(535 < m.x1_c < 545 for m in ok)                      # 1004 degF -> ~540 degC
    assert all(9.5 < m.d.d1 < 10.5 and 59 < m.d.d2 < 61 for m in ok)  # t/h -> kg/s
    assert all(503 < m.d.d4 < 507 and 169 < m.d.d5 < 171 for m in ok)  # K, degF -> degC
    assert all(1.9 < m.u_cmd_kg_s < 3.7 for m in ok)               # % of 8 kg/s
    assert all(m.valve_pos_valid for m in ok)
    late = [m for m in ok if m.t_s > 800]
    assert all(m.valve_pos_kg_s < m.u_cmd_kg_s for m in late), "degraded valve lags its command"
    assert "p_hp_bar" in res.aux
    _finite_valid(res)


def test_tag_map_validation(tmp_path: Path) -> None:
    good = load_tag_map()
    assert good.tags["TI-501"].signal == "x1_c" and good.constants == {"d3": 0.0}
    assert good.u_max_kg_s == 8.0 and good.utc_offset_h == 3.5
    cases = {
        "signal": "tags:\n  T: {signal: x9, unit: degC}\n",
        "does not fit": "tags:\n  T: {signal: x1_c, unit: t/h}\n",
        "unknown unit": "tags:\n  T: {signal: x1_c, unit: furlongs}\n",
        "already mapped": "tags:\n  T: {signal: x1_c}\n  S: {signal: x1_c}\n",
        "range": "tags:\n  T: {signal: x1_c, range: [5, 1]}\n",
        "method": "resample: {method: cubic}\ntags:\n  T: {signal: x1_c}\n",
        "unknown key": "tags:\n  T: {signal: x1_c, units: degC}\n",
    }
    for needle, text in cases.items():
        p = tmp_path / f"{needle.replace(' ', '_')}.yaml"
        p.write_text(text)
        with pytest.raises(ConfigError, match=needle):
            load_tag_map(p)
    section = tmp_path / "section.yaml"
    section.write_text("timestamp: {colum: Time}\ntags:\n  T: {signal: x1_c}\n")
    with pytest.raises(ConfigError, match=r"timestamp\.colum: unknown key"):
        load_tag_map(section)
    fast = tmp_path / "fast.yaml"
    fast.write_text("resample: {dt_s: 0.01}\ntags:\n  T: {signal: x1_c}\n")
    with pytest.raises(ConfigError, match=r"resample\.dt_s: 0\.01 is outside the allowed range"):
        load_tag_map(fast)


# ------------------------------------------------------------------------------------------
# property tests: arbitrary input never crashes and never yields a non-finite valid sample
# ------------------------------------------------------------------------------------------
_CELLS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10**20, 10**20).map(str),
    st.sampled_from(["", "Bad", "I/O Timeout", "#N/A", "nan", "inf", "-", "1e400", "540,5",
                     "\"", "\"a,b\"", "?", "  ", "1.0.0", "0x10"]),
    st.text(max_size=8),
)
_TIMES = st.one_of(
    st.floats(min_value=-1e12, max_value=1e12).map(repr),
    st.integers(0, 4_200_000_000).map(str),
    st.datetimes().map(lambda d: d.isoformat(sep=" ")),
    st.sampled_from(["", "2024-13-01 00:00:00", "2024-03-01T10:00:00+25:00", "x"]),
    st.text(max_size=12),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.text(max_size=400))
def test_arbitrary_text_never_crashes(text: str) -> None:
    res = read_dcs_csv_text(text, _map())
    assert len(res.valid) == len(res.measurements)
    _finite_valid(res)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(_TIMES, st.lists(_CELLS, min_size=0, max_size=9)), max_size=25),
       st.sampled_from(["linear", "hold"]))
def test_arbitrary_rows_never_crash_or_give_non_finite_valid_samples(rows: list,
                                                                     method: str) -> None:
    lines = [HEADER] + [",".join([t, *cells]) for t, cells in rows]
    res = read_dcs_csv_text("\n".join(lines), _map(max_samples=50_000), method=method)
    assert len(res.valid) == len(res.measurements) == res.report.samples_total
    assert res.report.samples_valid == sum(res.valid)
    _finite_valid(res)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 60), st.floats(-1e6, 1e6), st.booleans()), min_size=1,
                max_size=30))
def test_valid_rows_give_finite_interpolation(points: list) -> None:
    """Finite data with random gaps/bad cells: valid samples stay inside the data's range."""
    points = sorted(points)
    lines = [HEADER] + [f"{t!r},{(repr(v) if good else 'Bad')},10,60,505,170,62,25"
                        for t, v, good in points]
    res = read_dcs_csv_text("\n".join(lines), _map(max_gap_s=5.0))
    good_vals = [v for _, v, good in points if good]
    for m, ok in zip(res.measurements, res.valid):
        if ok:
            assert min(good_vals) - 1e-6 <= m.x1_c <= max(good_vals) + 1e-6
    _finite_valid(res)
