"""hrsg replay-csv says why it refuses an export or a tag map, in one line, before anything
starts; and what its phi status means (issue #15 items 10 and 12). All data synthetic."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from hrsg_bringup.commands import replay_csv
from hrsg_bringup.commands.replay import summary_lines

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "bags" / "dcs_sample" / "pareh_sar_export_synthetic.csv"
TAGS = ROOT / "config" / "dcs_tags.yaml"


def _parts() -> tuple[list[str], str, list[str]]:
    lines = SAMPLE.read_text(encoding="utf-8").splitlines()
    i = next(k for k, ln in enumerate(lines) if not ln.startswith("#"))
    return lines[:i], lines[i], lines[i + 1:]


def _write(tmp_path: Path, name: str, lines: list[str], encoding: str = "utf-8") -> Path:
    p = tmp_path / name
    p.write_bytes(("\n".join(lines) + "\n").encode(encoding))
    return p


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    code = replay_csv.run([*argv, "--in-process", "--nodes", "observer,pinn"])
    return code, capsys.readouterr().err


def _error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def test_rows_in_reverse_time_order_say_so(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    comments, header, rows = _parts()
    csv = _write(tmp_path, "reversed.csv", comments + [header] + rows[::-1])
    code, err = _run(capsys, str(csv))
    line = _error_line(err)
    assert code == 2
    assert "not increasing in time" in line and "need at least 2" in line, line
    assert f"line {len(comments) + 3}" in line, line     # the second data row is the first dropped
    assert "0 error" not in line


def test_one_row_needs_at_least_two(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    comments, header, rows = _parts()
    code, err = _run(capsys, str(_write(tmp_path, "one.csv", [header, rows[0]])))
    line = _error_line(err)
    assert code == 2 and "1 data row" in line and "need at least 2" in line, line


def test_latin1_header_is_named_with_the_fix(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    comments, header, rows = _parts()
    csv = _write(tmp_path, "latin1.csv", [header.replace("[degF]", "[°F]")] + rows,
                 encoding="latin-1")
    code, err = _run(capsys, str(csv))
    line = _error_line(err)
    assert code == 2 and "not UTF-8" in line and "Latin-1" in line and "iconv" in line, line
    assert "line 1" in line, line


def test_missing_time_column_is_an_error_naming_the_tag_map(tmp_path: Path,
                                                             capsys) -> None:  # noqa: ANN001
    comments, header, rows = _parts()
    csv = _write(tmp_path, "time.csv", [header.replace("Timestamp", "Time")] + rows)
    code, err = _run(capsys, str(csv), "--tags", str(TAGS))
    line = _error_line(err)
    assert code == 2
    assert str(TAGS) in line and "timestamp.column" in line and "'Timestamp'" in line, line
    assert "columns found" in line and "'Time'" in line, line


@pytest.mark.parametrize("kind", ["directory", "binary"])
def test_tags_that_are_not_a_yaml_file_give_one_line(tmp_path: Path, capsys,  # noqa: ANN001
                                                     kind: str) -> None:
    if kind == "directory":
        tags = tmp_path / "tags"
        tags.mkdir()
    else:
        tags = tmp_path / "tags.yaml"
        tags.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe")
    code, err = _run(capsys, str(SAMPLE), "--tags", str(tags))
    line = _error_line(err)
    assert code == 2 and str(tags) in line, line


def test_help_speaks_of_the_export_not_a_bag() -> None:
    p = argparse.ArgumentParser(prog="hrsg replay-csv")
    replay_csv.add_arguments(p)
    text = " ".join(p.format_help().split())
    assert "bag's scenario" not in text and "fed from the recording" not in text, text
    assert "setpoint_c of config/plant.yaml" in text and "--dt-s" in text


@pytest.mark.parametrize("dt", ["0.1", "20"])
def test_dt_outside_the_estimators_range_is_refused_first(tmp_path: Path, capsys,  # noqa: ANN001
                                                          dt: str) -> None:
    from hrsg_core.config import SAMPLE_PERIOD_RANGE_S

    out = tmp_path / "out"
    code = replay_csv.run([str(SAMPLE), "--dt-s", dt, "--in-process", "--out", str(out)])
    cap = capsys.readouterr()
    line = _error_line(cap.err)
    assert code == 2 and "--dt-s" in line and str(SAMPLE_PERIOD_RANGE_S[1]) in line, line
    assert cap.out == "" and not out.exists()          # nothing started, nothing written


def test_historian_resample_reaches_the_estimators_with_its_dt(tmp_path: Path,
                                                                capsys) -> None:  # noqa: ANN001
    out = tmp_path / "out"
    code = replay_csv.run([str(SAMPLE), "--dt-s", "5", "--in-process", "--nodes",
                           "observer,pinn", "--out", str(out), "--no-plots"])
    assert code == 0, capsys.readouterr().err
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["dt_s"] == 5.0 and doc["n_samples"] <= 900 // 5 + 1
    from hrsg_core.trace import read_trace_csv

    steps = (lambda t: t[1:] - t[:-1])(read_trace_csv(out / "trace.csv")["t_s"])
    assert steps.min() == 5.0 and all(s % 5.0 == 0.0 for s in steps)   # gaps: whole samples


def test_player_gets_the_resample_period() -> None:
    from hrsg_replay.graph_replay import player_argv

    argv = player_argv("csv:x.csv", tags=None, max_samples=None, dt_s=5.0, publish_state=False,
                       publish_fault=False, pace=["/hrsg/fault_estimate"], window=4,
                       params_files=[])
    i = argv.index("--dt-s")
    assert float(argv[i + 1]) == 5.0 and i < argv.index("--ros-args")


def _phi_doc(end_err: float) -> dict:
    import numpy as np

    from hrsg_core.trace import Trace
    from hrsg_replay.analysis import phi_metrics

    t = np.arange(1200.0)
    ref = np.where(t < 200, 0.0, 0.4)
    est = np.where(t < 600, ref, ref + end_err * np.clip((t - 900) / 200, 0.0, 1.0))
    m = phi_metrics(Trace({"t_s": t, "phi_hat": est, "phi_true": ref}, ("t_s",)), "phi_true", 1.0)
    return {"replay": {"runner": "in-process", "nodes": ["observer", "pinn"],
                       "fed_from_recording": []},
            "data": "synthetic", "n_samples": 1200, "dt_s": 1.0, "skipped_samples": 0,
            "gaps": [], "wall_s": 1.0, "rtf": 1200.0, "phi_hat_vs_phi_true": m,
            "phi_true": {"frac_usable": 1.0, "u_min_kg_s": 0.8, "smoothing": "median"}}


def test_phi_status_says_what_it_means_and_how_it_ends() -> None:
    off = _phi_doc(0.2)
    m = off["phi_hat_vs_phi_true"]
    assert m["status"] == "within" and m["within_at_end"] is False
    assert m["end_mean_err"] == pytest.approx(0.2) and m["end_window_s"] == 60.0
    text = "\n".join(summary_lines(off))
    assert "first held within 0.05 for 60 s" in text and "once" in text, text
    assert "+0.200 mean" in text and "NOT within 0.05" in text, text
    good = "\n".join(summary_lines(_phi_doc(0.0)))
    assert "+0.000 mean" in good and "NOT within" not in good, good
