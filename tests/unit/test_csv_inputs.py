"""Bad historian CSV inputs name their cause (issue 26): mixed UTC/local timestamps, quoted
decimal commas, a duplicate column, a degF header on degC data, ``--max-samples 0``."""
from __future__ import annotations

from pathlib import Path

import pytest

from hrsg_historian.dcs_csv import read_dcs_csv_text
from hrsg_historian.dcs_tags import DcsTagMap, TagSpec

HEADER = "Timestamp,TI [degC],F1 [kg/s],F2 [kg/s],T4 [degC],T5 [degC],F7 [kg/s],U [%]"
NOMINAL = "540,10,60,505,170,62,25"


def _map(utc_offset_h: float = 3.5) -> DcsTagMap:
    tags = {
        "TI": TagSpec("TI", "x1_c", None, range=(300.0, 650.0)), "F1": TagSpec("F1", "d1", None),
        "F2": TagSpec("F2", "d2", None), "T4": TagSpec("T4", "d4", None),
        "T5": TagSpec("T5", "d5", None), "F7": TagSpec("F7", "d7", None),
        "U": TagSpec("U", "u_cmd_kg_s", None),
    }
    return DcsTagMap(tags=tags, constants={"d3": 0.0}, u_max_kg_s=8.0, dt_s=1.0,
                     max_gap_s=10.0, d6_window_s=2.0, utc_offset_h=utc_offset_h)


def _iso(k: int, zone: str = "") -> str:
    return f"2026-03-01T10:{k // 60:02d}:{k % 60:02d}{zone}"


def test_mixed_utc_and_local_timestamps_are_named() -> None:
    """UTC times (``Z``), then the same clock unmarked (local, UTC+3.5, so 3.5 h earlier): the
    rows that fall out of time order are dropped, and the report says why."""
    rows = [f"{_iso(k, 'Z')},{NOMINAL}" for k in range(60)]
    rows += [f"{_iso(k)},{NOMINAL}" for k in range(60, 120)]
    res = read_dcs_csv_text(HEADER + "\n" + "\n".join(rows) + "\n", _map())
    text = " ".join(res.report.warnings)
    assert res.report.non_monotonic, "the unmarked rows are 3.5 h earlier: out of time order"
    assert "mixes UTC and local times" in text and "utc_offset_h=3.5" in text


def test_quoted_decimal_comma_in_a_comma_file_is_named() -> None:
    rows = "\n".join(f'{k},"540,5",10,60,505,170,62,25' for k in range(1_700_000_000,
                                                                          1_700_000_030))
    res = read_dcs_csv_text(HEADER + "\n" + rows + "\n", _map())
    assert not res.report.ok
    msg = " ".join(res.report.errors)
    assert "no valid value" in msg and "decimal comma" in msg, msg


def test_duplicate_column_is_refused_without_saying_ignored() -> None:
    header = HEADER + ",TI [degC]"
    rows = "\n".join(f"{k},{NOMINAL},541" for k in range(1_700_000_000, 1_700_000_030))
    res = read_dcs_csv_text(header + "\n" + rows + "\n", _map())
    dup = [e for e in res.report.errors if "appears twice" in e]
    assert dup and "ignored" not in dup[0] and "columns 2 and 9" in dup[0], res.report.errors


def test_degf_header_on_degc_data_names_the_unit() -> None:
    header = HEADER.replace("TI [degC]", "TI [degF]")
    rows = "\n".join(f"{k},{NOMINAL}" for k in range(1_700_000_000, 1_700_000_030))
    res = read_dcs_csv_text(header + "\n" + rows + "\n", _map())
    bad = res.report.bad_values["TI"]
    assert bad and "unit" in bad[0].reason and "inside it without" in bad[0].reason
    assert any("unit" in e for e in res.report.errors if "TI" in e), res.report.errors


def test_max_samples_zero_names_the_option(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    from hrsg_bringup.commands.replay_csv import run

    f = tmp_path / "x.csv"
    f.write_text(HEADER + "\n" + "\n".join(f"{k},{NOMINAL}" for k in range(10)) + "\n")
    assert run([str(f), "--max-samples", "0", "--in-process"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--max-samples" in err[0] and ">= 1" in err[0], err
