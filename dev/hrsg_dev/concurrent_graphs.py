"""The concurrent-graph case of the fault matrix: runs on one user-given ROS_DOMAIN_ID.

:func:`run_concurrent_case` runs, as a user does (``python -m hrsg_bringup.cli``, a free domain
in ``$ROS_DOMAIN_ID``):

* ``plain`` (``hrsg run``, the plain names) and ``shared`` (``hrsg run --share-domain
  --record BAG``, its own namespace), started together while this process holds the domain's
  lease and hands it down (as a test harness does; no start-order race on the lock);
* the lease released: ``holder``, a realtime ``hrsg run`` that holds the domain, and
  ``refused (lease)``, a plain ``hrsg run`` meanwhile; then ``holder`` is stopped (SIGINT);
* ``refused (discovery)``: a plain ``hrsg run`` while one hrsg node started by hand (no
  lease) is live on the domain;
* ``hrsg sim`` of the same scenario, the reference: ``plain`` and ``shared`` must write its
  trace.csv byte for byte and its metrics.json (wall-clock figures and the ``graph`` block
  aside).

tests/ros/test_concurrent_graphs.py checks the outcome; the fault matrix prints it.
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hrsg_core import names

SCENARIO = "short_test"
STARTED = re.compile(r"hrsg (?:run|replay): started (\S+) \(pid (\d+)\)")
#: metrics.json keys measured on the wall clock (differ between any two runs)
WALL_CLOCK_KEYS = ("wall_s", "rtf", "rtf_reason", "graph")


class UserRun:
    """``hrsg ARGS`` as a child process (``python -m hrsg_bringup.cli``), stderr collected with
    the monotonic time of each line."""

    def __init__(self, name: str, args: Sequence[str], env: Mapping[str, str],
                 cwd: Path, label: str = "") -> None:
        self.name = name
        self.args = list(args)
        self.label = label or f"hrsg {self.args[0]}"
        self.lines: list[tuple[float, str]] = []
        self.t0 = time.monotonic()
        self.t_end: float | None = None
        self.proc = subprocess.Popen([sys.executable, "-m", "hrsg_bringup.cli", *self.args],
                                     env=dict(os.environ, **env), cwd=cwd,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.append((time.monotonic(), line.rstrip("\n")))
        self.t_end = time.monotonic()   # stderr closed: the run has ended

    def wait_for(self, pattern: str, timeout_s: float) -> float | None:
        """Monotonic time of the first stderr line matching ``pattern`` (None: none in time)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            hit = next((t for t, line in list(self.lines) if re.search(pattern, line)), None)
            if hit is not None or self.proc.poll() is not None and not self._reader.is_alive():
                return hit
            time.sleep(0.05)
        return None

    def wait(self, timeout_s: float) -> int:
        """The exit status; SIGINT, then SIGKILL, if it runs longer than ``timeout_s``."""
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.send_signal(2)
            try:
                self.proc.wait(timeout=30.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._reader.join(timeout=5.0)
        return int(self.proc.returncode)

    @property
    def stderr(self) -> list[str]:
        return [line for _, line in self.lines]

    def started(self) -> list[float]:
        """Monotonic times at which the run started its node processes."""
        return [t for t, line in self.lines if STARTED.search(line)]

    def error_line(self) -> str:
        """The first ``error:`` line of stderr (else its last line)."""
        errors = [ln for ln in self.stderr if "error:" in ln]
        return errors[0] if errors else (self.stderr[-1] if self.stderr else "")


def same_as_sim(run_dir: Path, sim_dir: Path) -> list[str]:
    """How ``run_dir`` differs from ``hrsg sim``'s ``sim_dir`` (empty: trace.csv identical,
    metrics.json equal but for :data:`WALL_CLOCK_KEYS`)."""
    why = []
    if (run_dir / "trace.csv").read_bytes() != (sim_dir / "trace.csv").read_bytes():
        why.append("trace.csv differs")
    docs = [json.loads((d / "metrics.json").read_text()) for d in (run_dir, sim_dir)]
    for doc in docs:
        for key in WALL_CLOCK_KEYS:
            doc.pop(key, None)
    why += [f"metrics.json {k}: {docs[0].get(k)!r} != {docs[1].get(k)!r}"
            for k in sorted(set(docs[0]) | set(docs[1])) if docs[0].get(k) != docs[1].get(k)]
    return why


@dataclass
class ConcurrentCase:
    """What :func:`run_concurrent_case` saw."""

    domain_id: int
    n: int
    runs: dict[str, UserRun] = field(default_factory=dict)
    status: dict[str, int] = field(default_factory=dict)
    #: run -> differences from ``hrsg sim`` (empty = identical)
    vs_sim: dict[str, list[str]] = field(default_factory=dict)
    metrics: dict[str, dict[str, Any]] = field(default_factory=dict)
    bag_topics: dict[str, int] = field(default_factory=dict)
    #: the shared run started its processes before the plain run ended
    overlapped: bool = False


def _hand_started_node(domain_id: int, cwd: Path) -> Any:
    """An hrsg node process started by hand on ``domain_id`` (unconfigured, no lease)."""
    from hrsg_ros.procs import ManagedProcess
    from hrsg_ros.session import child_environment

    proc = ManagedProcess(names.NODE_OBSERVER, [sys.executable, "-m", "hrsg_observer.node"],
                          child_environment(domain_id), echo=lambda line: None, cwd=cwd)
    proc.start()
    return proc


def run_concurrent_case(tmp: Path, duration_s: int = 200,
                        timeout_s: float = 300.0) -> ConcurrentCase:
    """The case of the module docstring, in the scratch directory ``tmp``."""
    from hrsg_bags.metadata import read_metadata
    from hrsg_ros.isolation import claim_domain, live_hrsg_nodes
    from hrsg_ros.procs import stop_all

    lease = claim_domain(None)
    case = ConcurrentCase(lease.domain_id, duration_s)
    env = {"ROS_DOMAIN_ID": str(case.domain_id)}
    common = ["--scenario", SCENARIO, "--controller", "smc", "--set", f"duration_s={duration_s}",
              "--no-compare", "--no-plots"]

    def start(name: str, label: str, *args: str) -> UserRun:
        case.runs[name] = UserRun(name, args, env, tmp, label)
        return case.runs[name]

    def finish(*runs: UserRun) -> None:
        for run in runs:
            case.status[run.name] = run.wait(timeout_s)

    try:  # 1. two graphs at once; this process holds the lease and hands it down
        plain = start("plain", "hrsg run", "run", *common, "--out", str(tmp / "plain"))
        shared = start("shared", "hrsg run --share-domain --record BAG", "run", *common,
                       "--share-domain", "--out", str(tmp / "shared"), "--record",
                       str(tmp / "bag"))
        finish(plain, shared)
    finally:
        lease.release()
    if shared.started() and plain.t_end is not None and shared.t_end is not None:
        case.overlapped = (shared.started()[0] < plain.t_end
                           and plain.started()[0] < shared.t_end)
    # 2. refusals: the domain held by another hrsg run (which never ends by itself) ...
    holder = start("holder", "hrsg run --mode realtime (holds the domain)", "run",
                   "--scenario", SCENARIO, "--mode", "realtime", "--set", "duration_s=3600",
                   "--no-compare", "--no-plots")
    try:
        if holder.wait_for(r"hrsg run: scenario .*ROS_DOMAIN_ID=", 120.0) is not None:
            finish(start("refused (lease)", "hrsg run, while *holder* runs", "run", *common,
                         "--out", str(tmp / "refused")))
    finally:
        holder.proc.send_signal(2)
        finish(holder)
    node = _hand_started_node(case.domain_id, tmp)  # ... an hrsg node live without a lease
    try:
        live_hrsg_nodes(case.domain_id, 60.0)        # until the node is up (discovered)
        finish(start("refused (discovery)", "hrsg run, an hrsg node started by hand is live",
                     "run", *common, "--out", str(tmp / "refused2")))
    finally:
        stop_all([node], grace_s=5.0)
    sim = start("hrsg sim", "hrsg sim", "sim", *common, "--out", str(tmp / "sim"))
    finish(sim)
    for name in ("plain", "shared"):
        out = tmp / name
        if case.status.get(name) == 0 and case.status[sim.name] == 0:
            case.vs_sim[name] = same_as_sim(out, tmp / "sim")
            case.metrics[name] = json.loads((out / "metrics.json").read_text())
    if (tmp / "bag").is_dir():
        case.bag_topics = {t["topic_metadata"]["name"]: int(t["message_count"])
                           for t in read_metadata(tmp / "bag")["topics_with_message_count"]}
    return case


def format_case(case: ConcurrentCase) -> str:
    """The markdown table of the case (fault matrix)."""
    rows = []
    for name, run in case.runs.items():
        if name in ("hrsg sim", "holder"):
            continue
        status = case.status.get(name)
        if name in case.vs_sim:
            m = case.metrics[name]
            what = (f"IAE {m['iae_c_s']:.4g} degC*s, phi RMSE {m['phi_rmse']:.3g}; "
                    + ("trace.csv and metrics.json identical to `hrsg sim`" if not case.vs_sim[name]
                       else "DIFFERS from `hrsg sim`: " + "; ".join(case.vs_sim[name][:3])))
            if name == "shared":
                what += (f"; bag topics {', '.join(sorted(case.bag_topics))}"
                         f" ({case.bag_topics.get(names.TOPIC_MEASUREMENT, 0)} measurements)")
        else:
            what = f"`{run.error_line()}`"
        wall = (run.t_end - run.t0) if run.t_end is not None else float("nan")
        rows.append(f"| {name} | {run.label} | {status} | {what} | {len(run.started())} | "
                    f"{wall:.1f} s |\n")
    head = (f"`ROS_DOMAIN_ID={case.domain_id}` set by the user, `{SCENARIO}` with "
            f"`duration_s={case.n}`, lockstep; *plain* and *shared* ran at the same time "
            f"({'overlapping' if case.overlapped else 'NOT overlapping'}); *started* = node "
            "processes started.\n\n"
            "| run | command | exit status | result | started | wall time |\n"
            + "|---" * 6 + "|\n")
    return head + "".join(rows)
