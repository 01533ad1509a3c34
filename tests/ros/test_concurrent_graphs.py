"""Runs on one user-given ROS_DOMAIN_ID never consume each other's messages.

Two ``hrsg run`` at once on the same ``$ROS_DOMAIN_ID`` (one with the plain names, one with
``--share-domain`` in its own namespace, recording a bag) both write exactly what ``hrsg sim``
writes; a plain run while another ``hrsg run`` holds the domain, and a plain run while an hrsg
node is live on the domain, are refused with one line (exit 2) before any process starts
(hrsg_dev.concurrent_graphs, the fault matrix's case); the shared run's bag has the
standard names and replays, in a namespaced replay graph, float64-identical. The lease: exclusive
for the plain names, handed down to descendants only, shared beside.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from hrsg_core import names
from hrsg_dev.concurrent_graphs import UserRun, run_concurrent_case
from hrsg_ros.isolation import RUN_NAMESPACE_PREFIX, RunNamespace, absolute_topics
from hrsg_ros.procs import DomainLease

pytestmark = pytest.mark.slow


def test_two_graphs_on_one_domain_equal_hrsg_sim_and_a_third_is_refused(tmp_path: Path) -> None:
    n = 120
    case = run_concurrent_case(tmp_path, duration_s=n, timeout_s=240.0)
    runs = case.runs
    logs = {name: "\n".join(run.stderr[-40:]) for name, run in runs.items()}
    assert case.status["plain"] == 0, logs["plain"]
    assert case.status["shared"] == 0, logs["shared"]
    assert case.status["hrsg sim"] == 0, logs["hrsg sim"]
    # both graphs were live at the same time, and their outputs are exactly the simulator's
    assert case.overlapped
    assert case.vs_sim == {"plain": [], "shared": []}
    d = case.domain_id
    plain_line = next(ln for ln in runs["plain"].stderr if "ROS_DOMAIN_ID=" in ln)
    assert plain_line.endswith(f"ROS_DOMAIN_ID={d}")               # the plain names
    shared_line = next(ln for ln in runs["shared"].stderr if "ROS_DOMAIN_ID=" in ln)
    assert re.search(rf"ROS_DOMAIN_ID={d}, namespace {RUN_NAMESPACE_PREFIX}[0-9a-f]{{12}}$",
                     shared_line)
    # the namespaced run's bag holds the standard topic names, every sample once
    assert case.bag_topics[names.TOPIC_MEASUREMENT] == n
    assert case.bag_topics[names.TOPIC_COMMAND] == n
    assert set(case.bag_topics) <= set(absolute_topics())
    # refused: one line naming the domain and the way out, exit 2, nothing started
    for name, why in (("refused (lease)", "another hrsg run holds it"),
                      ("refused (discovery)", "an hrsg graph is live on it (discovered "
                                              f"/{names.NODE_OBSERVER})")):
        run = runs[name]
        assert case.status[name] == 2, logs[name]
        assert run.stderr == [run.stderr[0]], logs[name]
        line = run.stderr[0]
        assert line.startswith(f"hrsg run: error: ROS_DOMAIN_ID: {d}: {why}"), line
        assert "--share-domain" in line and "--domain-id" in line, line
        assert run.started() == []
    lock_pid = re.search(r"pid (\d+)\)", runs["refused (lease)"].stderr[0])
    assert lock_pid is not None and int(lock_pid.group(1)) == runs["holder"].proc.pid
    assert case.status["holder"] == 130                   # stopped by SIGINT, as planned
    # the shared run's bag replays through a namespaced replay graph, float64-identical
    replay = UserRun("replay", ["replay", str(tmp_path / "bag"), "--share-domain", "--check",
                                "--no-plots", "--domain-id", str(d)], {}, tmp_path)
    assert replay.wait(240.0) == 0, "\n".join(replay.stderr[-40:])
    assert any(f"ROS_DOMAIN_ID={d}, namespace {RUN_NAMESPACE_PREFIX}" in ln
               for ln in replay.stderr), "\n".join(replay.stderr[-40:])


def test_run_namespace_arguments() -> None:
    """The plain names need no argument; a namespace remaps every absolute topic and the
    node keys of the parameter files."""
    assert RunNamespace().ros_args() == []
    assert RunNamespace().params_key("hrsg_pinn") == "hrsg_pinn"
    ns = RunNamespace.new()
    other = RunNamespace.new()
    assert ns != other and ns.namespace.startswith(RUN_NAMESPACE_PREFIX)
    args = ns.ros_args()
    assert args[:3] == ["--ros-args", "-r", f"__ns:={ns.namespace}"]
    rules = dict(rule.split(":=") for rule in args[4::2])
    assert rules == {t: ns.namespace + t for t in absolute_topics()}
    assert {names.TOPIC_MEASUREMENT, names.TOPIC_CLOCK, names.TOPIC_DIAGNOSTICS} <= set(rules)
    assert ns.params_key("hrsg_pinn") == f"{ns.namespace}/hrsg_pinn"
    assert ns.params_key("/hrsg_pinn") == f"{ns.namespace}/hrsg_pinn"
    assert ns.params_key("/**") == "/**"
    assert ns.resolve(names.SERVICE_PLANT_START) == ns.namespace + names.SERVICE_PLANT_START


def _holder(domain_id: int, shared: bool) -> subprocess.Popen[str]:
    """A child process holding the lock of ``domain_id`` (as another run would), until stdin
    closes."""
    code = ("import sys; from hrsg_ros.procs import DomainLease; "
            f"lease = DomainLease.claim({domain_id}, share={shared}); "
            "print(lease.how, flush=True); sys.stdin.read()")
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == ("shared" if shared else "leased")
    return proc


def _release(proc: subprocess.Popen[str]) -> None:
    assert proc.stdin is not None
    proc.stdin.close()
    proc.wait(timeout=30.0)


def test_lease_of_a_users_domain() -> None:
    """Exclusive for the plain names, handed down to descendants only; shared runs beside."""
    with DomainLease.acquire() as free:
        d = free.domain_id
        assert DomainLease.holder(d) == os.getpid()
        inherited = DomainLease.claim(d, share=False)     # this process holds it
        assert inherited is not None and inherited.how == "inherited"
    assert DomainLease.holder(d) is None                  # released: the pid is gone
    other = _holder(d, shared=False)                      # another run holds it
    try:
        assert DomainLease.claim(d, share=False) is None
        assert DomainLease.holder(d) == other.pid
        with DomainLease.claim(d, share=True) as beside:   # shared: no lock, still allowed
            assert beside is not None and beside.how == "shared"
    finally:
        _release(other)
    shared = _holder(d, shared=True)                      # a shared run blocks a plain one
    try:
        assert DomainLease.claim(d, share=False) is None
        with DomainLease.claim(d, share=True) as beside:
            assert beside is not None
    finally:
        _release(shared)
    with DomainLease.claim(d, share=False) as mine:
        assert mine is not None and mine.how == "leased"
