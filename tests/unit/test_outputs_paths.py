"""Output paths checked before a run, one run per directory, results never lost (rundir)."""
from __future__ import annotations

from pathlib import Path

import pytest

from hrsg_core.config import ConfigError
from hrsg_core.rundir import (
    check_new_dir,
    check_out_dir,
    check_outputs,
    clear_run_outputs,
    save_run,
)


def test_out_below_a_file_is_refused(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("x")
    for out in (tmp_path / "afile" / "sub", tmp_path / "afile" / "a" / "b"):
        with pytest.raises(ConfigError, match="afile is a file, not a directory") as e:
            check_out_dir(out)
        assert e.value.file == "--out"


def test_record_below_a_file_or_in_an_unwritable_dir_is_refused(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("x")
    with pytest.raises(ConfigError, match="--record: .*afile is a file"):
        check_new_dir(tmp_path / "afile" / "bag")
    with pytest.raises(ConfigError, match="--record: /sys/hrsg_bag: .*not writable"):
        check_new_dir(Path("/sys/hrsg_bag"))
    (tmp_path / "bag").mkdir()
    with pytest.raises(ConfigError, match="exists already"):
        check_new_dir(tmp_path / "bag")


def test_empty_out_or_current_directory_is_refused() -> None:
    for text in ("", ".", "  "):
        with pytest.raises(ConfigError, match="not empty, not the current directory"):
            check_out_dir(text)


def test_non_empty_out_needs_force(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    check_out_dir(out)                      # empty: fine
    (out / "metrics.json").write_text("{}")
    with pytest.raises(ConfigError, match="run: is not empty.*--force"):
        check_out_dir(out)
    check_out_dir(out, force=True)


def test_free_space_is_checked(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="MB free on"):
        check_out_dir(tmp_path / "run", need_bytes=10 ** 18)
    check_out_dir(tmp_path / "run", need_bytes=1000)


def test_check_outputs_checks_both_and_refuses_the_same_path(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("x")
    with pytest.raises(ConfigError, match="--record"):
        check_outputs(out=tmp_path / "o", record=tmp_path / "afile" / "bag")
    with pytest.raises(ConfigError, match="must differ from --out"):
        check_outputs(out=tmp_path / "o", record=tmp_path / "o")
    check_outputs(out=tmp_path / "o", record=tmp_path / "bag")


def test_force_clears_the_earlier_run_only(tmp_path: Path) -> None:
    out = tmp_path / "run"
    (out / "comparison_pid").mkdir(parents=True)
    for name in ("metrics.json", "trace.csv", "phi_hat.png", "comparison_pid/metrics.json",
                 "notes.txt"):
        (out / name).write_text("old")
    where, _ = save_run(out, lambda d: (d / "metrics.json").write_text("new"), force=True)
    assert where == out
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "notes.txt"]
    assert (out / "metrics.json").read_text() == "new"
    assert clear_run_outputs(tmp_path / "missing") == []


def test_results_go_to_a_named_temp_dir_when_out_cannot_be_written(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("x")   # the parent became a file after the pre-check
    lines: list[str] = []
    where, value = save_run(tmp_path / "afile" / "run",
                            lambda d: (d / "metrics.json").write_text("result") and d.name,
                            warn=lines.append)
    try:
        assert where.name.startswith("hrsg-run-") and where.parent != tmp_path
        assert (where / "metrics.json").read_text() == "result"
        assert value == where.name
        assert len(lines) == 1 and str(where) in lines[0] and "afile/run" in lines[0]
    finally:
        import shutil

        shutil.rmtree(where, ignore_errors=True)
