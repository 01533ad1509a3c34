"""Shared fixtures and markers of the whole suite.

* every test under ``tests/ros/`` is marked ``ros`` (``-m "not ros"`` runs the ROS-free part);
* every test of a module in :data:`HEAVY_MODULES` is marked ``heavy`` (``make check`` leaves
  them out; ``make test`` runs them);
* tests run longest first (slow, ROS, heavy, the rest), for the parallel workers;
* ``tests/ros`` is importable (its helper modules: graph_helpers, msg_samples);
* ``domain`` gives a test its own ROS_DOMAIN_ID for as long as it runs;
* every test ends with the process's ``$HRSG_PLANT_FILE`` as it found it: a command run
  in-process with ``--plant`` sets it for the rest of the process (so its node processes inherit
  it), and ``monkeypatch.delenv`` of an unset variable records nothing to undo.
"""
from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
sys.path.insert(0, str(TESTS / "ros"))


#: Unit-test modules of more than about 5 s in all on the reference machine: real OPC UA servers,
#: Dask clusters, bag regeneration, long runs, whole-command runs, fuzzing.
HEAVY_MODULES = frozenset({
    "test_backfill_inputs", "test_backfill_units", "test_dcs_address_space", "test_dcs_log",
    "test_dcs_opcua", "test_dcs_security", "test_diagnosis_loop", "test_diagnosis_mismatch",
    "test_fuzz_inputs", "test_identify_fit", "test_identify_refuse", "test_live_core",
    "test_long_run_memory", "test_make_bags", "test_outputs_commands", "test_regression_tolerance",
    "test_sweep_campaign", "test_sweep_inputs", "test_sweep_report", "test_fidelity",
    "test_replay_source", "test_bagio", "test_run_respawn",
})


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    ros_dir = TESTS / "ros"
    for item in items:
        path = Path(str(item.fspath))
        if ros_dir in path.parents:
            item.add_marker(pytest.mark.ros)
        if path.stem in HEAVY_MODULES:
            item.add_marker(pytest.mark.heavy)
    # Longest first, so parallel workers (scripts/run-tests.sh) do not end on a slow test begun
    # late: slow, then ROS, then heavy, then the rest; file order within each group.
    def rank(item: pytest.Item) -> int:
        for i, mark in enumerate(("slow", "ros", "heavy")):
            if item.get_closest_marker(mark) is not None:
                return i
        return 3
    items.sort(key=rank)


@pytest.fixture(autouse=True)
def _plant_file_env_restored() -> Iterator[None]:
    """Restore ``$HRSG_PLANT_FILE`` after the test (``--plant`` sets it in-process)."""
    name = "HRSG_PLANT_FILE"      # hrsg_core.paths.PLANT_FILE_ENV
    before = os.environ.get(name)
    yield
    if before is None:
        os.environ.pop(name, None)
    else:
        os.environ[name] = before


@pytest.fixture
def domain() -> Iterator[int]:
    """A ROS domain id no other test or run holds, released after the test."""
    from hrsg_ros.procs import DomainLease

    lease = DomainLease.acquire()
    try:
        yield lease.domain_id
    finally:
        lease.release()


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The checkout's top directory."""
    return ROOT
