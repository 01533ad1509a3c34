"""The commands refuse bad output paths, environment values and timeouts before starting."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from hrsg_bringup.commands import sim

SIM = ["--scenario", "short_test", "--controller", "smc", "--no-compare"]


@pytest.fixture
def afile(tmp_path: Path) -> Path:
    f = tmp_path / "afile"
    f.write_text("x")
    return f


def _one_error_line(err: str, *needles: str) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    for n in needles:
        assert n in lines[0], err


def test_sim_out_below_a_file_exits_2_before_running(afile: Path, capsys, monkeypatch) -> None:
    monkeypatch.setattr(sim.ClosedLoop, "run", lambda *a, **k: pytest.fail("ran"))
    assert sim.run(SIM + ["--out", str(afile / "sub")]) == 2
    _one_error_line(capsys.readouterr().err, "hrsg sim: error: --out", "is a file")


def test_sim_refuses_empty_out_and_non_empty_out(tmp_path: Path, capsys) -> None:
    assert sim.run(SIM + ["--out", ""]) == 2
    _one_error_line(capsys.readouterr().err, "not the current directory")
    out = tmp_path / "run"
    assert sim.run(SIM + ["--out", str(out)]) == 0
    assert (out / "phi_hat.png").exists()
    capsys.readouterr()
    assert sim.run(SIM + ["--out", str(out), "--no-plots"]) == 2
    _one_error_line(capsys.readouterr().err, str(out), "not empty", "--force")


def test_sim_force_leaves_only_the_new_run(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert sim.run(["--scenario", "short_test", "--controller", "smc", "--set",
                    "duration_s=120", "--out", str(out)]) == 0
    assert (out / "comparison_pid").is_dir() and (out / "x1_tracking.png").exists()
    (out / "my_notes.txt").write_text("mine")
    assert sim.run(SIM + ["--no-plots", "--force", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "my_notes.txt", "trace.csv"]


def test_sim_results_survive_an_out_that_breaks_after_the_check(afile: Path, capsys,
                                                                monkeypatch) -> None:
    monkeypatch.setattr(sim, "check_out_dir", lambda *a, **k: None)
    assert sim.run(SIM + ["--no-plots", "--out", str(afile / "sub")]) == 0
    captured = capsys.readouterr()
    warn = [ln for ln in captured.err.splitlines() if "the results of this run are in" in ln]
    assert len(warn) == 1
    spare = Path(warn[0].rsplit(" ", 1)[1])
    try:
        assert (spare / "metrics.json").is_file() and (spare / "trace.csv").is_file()
        assert f"wrote {spare}/metrics.json" in captured.out
    finally:
        shutil.rmtree(spare, ignore_errors=True)


@pytest.fixture
def no_graph(monkeypatch):
    from hrsg_bringup.commands import run as cmd_run

    monkeypatch.setattr(cmd_run, "run_graph", lambda *a, **k: pytest.fail("graph started"))
    return cmd_run


@pytest.mark.parametrize("value", ["abc", "300", "-1", "1 2"])
def test_run_bad_ros_domain_id_exits_2(no_graph, value: str, monkeypatch, capsys) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", value)
    assert no_graph.run(["--scenario", "short_test"]) == 2
    _one_error_line(capsys.readouterr().err, "hrsg run: error: $ROS_DOMAIN_ID", "0..232")


@pytest.mark.parametrize("args, option", [
    (["--timeout", "0"], "--timeout"), (["--timeout", "-5"], "--timeout"),
    (["--connect-timeout", "0"], "--connect-timeout"), (["--domain-id", "300"], "--domain-id")])
def test_run_bad_timeouts_exit_2(no_graph, args, option: str, capsys) -> None:
    assert no_graph.run(["--scenario", "short_test", *args]) == 2
    _one_error_line(capsys.readouterr().err, f"hrsg run: error: {option}")


def test_run_bad_output_paths_exit_2(no_graph, afile: Path, tmp_path: Path, capsys) -> None:
    assert no_graph.run(["--scenario", "short_test", "--record", str(afile / "bag")]) == 2
    _one_error_line(capsys.readouterr().err, "--record", "is a file")
    assert no_graph.run(["--scenario", "short_test", "--out", str(afile / "sub")]) == 2
    _one_error_line(capsys.readouterr().err, "--out", "is a file")
    assert no_graph.run(["--scenario", "short_test", "--record", "/sys/hrsg_bag"]) == 2
    _one_error_line(capsys.readouterr().err, "--record", "not writable")


def _a_bag() -> Path:
    bags = sorted(p.parent for p in (Path(__file__).resolve().parents[2] / "bags")
                  .glob("*/metadata.yaml"))
    assert bags, "the committed event bags under bags/ are missing"
    return bags[0]


def test_replay_bad_domain_and_paths_exit_2(afile: Path, monkeypatch, capsys) -> None:
    from hrsg_bringup.commands import replay

    bag = _a_bag()
    monkeypatch.setenv("ROS_DOMAIN_ID", "300")
    assert replay.run([str(bag)]) == 2
    _one_error_line(capsys.readouterr().err, "hrsg replay: error: $ROS_DOMAIN_ID")
    monkeypatch.delenv("ROS_DOMAIN_ID")
    assert replay.run([str(bag), "--in-process", "--out", str(afile / "x")]) == 2
    _one_error_line(capsys.readouterr().err, "--out", "is a file")
    assert replay.run([str(bag), "--timeout", "0"]) == 2
    _one_error_line(capsys.readouterr().err, "--timeout")


def test_report_without_the_default_scenario_says_it_wrote_no_figures(tmp_path: Path,
                                                                      capsys) -> None:
    import argparse

    from hrsg_bringup.commands import report

    p = argparse.ArgumentParser()
    report.add_arguments(p)
    out = tmp_path / "rep"
    args = p.parse_args(["--out", str(out), "--scenarios", "short_test", "--controllers", "smc",
                         "--formulations", "default", "--workers", "1"])
    assert report.main(args) == 0
    text = capsys.readouterr().out
    assert "no figures" in text and "figures/ (" not in text
    assert not (out / "figures").exists() and (out / "results.md").is_file()
    assert report.main(args) == 2                       # now non-empty: refused
    assert "not empty" in capsys.readouterr().err


def test_run_with_too_many_late_ticks_is_invalid_and_exits_3(monkeypatch, capsys) -> None:
    from types import SimpleNamespace

    from hrsg_bringup.commands import run as cmd_run
    from hrsg_harness.closed_loop import ClosedLoop
    from hrsg_plant_sim.scenario import load_scenario

    sc = load_scenario("short_test")
    ref = ClosedLoop(sc, "smc").run()
    fake = SimpleNamespace(scenario=sc, metrics=ref.metrics, trace=ref.trace,
                           plant_stats={"late_ticks": "390", "commands": "97"}, valve_health=None)
    monkeypatch.setattr(cmd_run, "run_graph", lambda cfg: fake)
    assert cmd_run.run(["--scenario", "short_test", "--domain-id", "5"]) == 3
    captured = capsys.readouterr()
    assert "INVALID run: 390 of 400 ticks late" in captured.out
    assert "the plant got 97 commands for 400 samples" in captured.err and "exit 3" in captured.err
    fake.plant_stats = {"late_ticks": "0", "commands": "400"}
    assert cmd_run.run(["--scenario", "short_test", "--domain-id", "5"]) == 0
