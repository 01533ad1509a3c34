"""``hrsg run`` as a user runs it: Ctrl-C mid-run, a failing node, a graph that cannot connect.

Each test starts ``python -m hrsg_bringup.cli run ...`` as a child process in its own ROS
domain and reads its output; the child pids come from its ``started NODE (pid N)`` lines.
"""
from __future__ import annotations

import queue
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

from graph_helpers import hrsg_run_argv, lease, pid_alive
from hrsg_ros.session import child_environment

PID_LINE = re.compile(r"hrsg run: started (\S+) \(pid (\d+)\)")


class HrsgRun:
    """A running ``hrsg run`` whose output lines are collected by a thread."""

    def __init__(self, args: list[str], domain_id: int) -> None:
        env = child_environment(domain_id)
        env.pop("ROS_DOMAIN_ID")
        self.proc = subprocess.Popen(hrsg_run_argv(*args, "--domain-id", str(domain_id)),
                                     env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True)
        self.lines: list[str] = []
        self._queue: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))
            self._queue.put(line)

    def wait_for(self, pattern: str, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self._queue.get(timeout=0.2)
            except queue.Empty:
                if self.proc.poll() is not None and self._queue.empty():
                    break
                continue
            if re.search(pattern, line):
                return line
        raise AssertionError(f"no line matching {pattern!r} within {timeout_s} s:\n" + self.text())

    def wait(self, timeout_s: float) -> int:
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.stop()
            raise AssertionError("hrsg run did not exit:\n" + self.text()) from None

    def stop(self) -> None:
        """Ctrl-C, then (if need be) SIGKILL: the children then get SIGTERM from the kernel."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=30.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()

    def text(self) -> str:
        return "\n".join(self.lines[-80:])

    def child_pids(self) -> dict[str, int]:
        return {m.group(1): int(m.group(2)) for m in map(PID_LINE.search, self.lines) if m}


def test_ctrl_c_stops_every_child_and_leaves_a_readable_bag(tmp_path: Path) -> None:
    from hrsg_bags.metadata import read_metadata
    from hrsg_bags.reader import read_bag_rosbags

    bag = tmp_path / "bag"
    with lease() as dom:
        run = HrsgRun(["--scenario", "short_test", "--controller", "smc", "--mode", "realtime",
                       "--rate", "5", "--record", str(bag), "--no-compare"], dom.domain_id)
        try:
            run.wait_for(r"graph connected, plant started", 90.0)
            # mid-run: the orchestrator reports progress every 10 % (40 of 400 samples)
            run.wait_for(r"hrsg run: 40/400 samples", 60.0)
            pids = run.child_pids()
            assert set(pids) == {"hrsg_plant_sim", "hrsg_observer", "hrsg_pinn", "hrsg_controller",
                                 "hrsg_recorder"}
            assert all(pid_alive(p) for p in pids.values())
            run.proc.send_signal(signal.SIGINT)
            status = run.wait(60.0)
        finally:
            run.stop()
    assert status == 130, run.text()
    assert "interrupted by SIGINT" in run.text()
    alive = {name: pid for name, pid in pids.items() if pid_alive(pid)}
    assert alive == {}, alive
    meta = read_metadata(bag)
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in meta["topics_with_message_count"]}
    assert counts["/hrsg/measurement"] > 0 and counts["/hrsg/valve_command"] > 0
    messages = read_bag_rosbags(bag)
    assert len(messages["/hrsg/measurement"]) == counts["/hrsg/measurement"]


def test_failing_node_fails_the_run_naming_it(tmp_path: Path) -> None:
    with lease() as dom:
        run = HrsgRun(["--scenario", "short_test", "--controller", "smc",
                       "--set", "duration_s=60", "--set", "hrsg_pinn.fail_at_sample=3",
                       "--no-compare"], dom.domain_id)
        status = run.wait(120.0)
    text = run.text()
    assert status == 1, text
    assert "hrsg run: error: node hrsg_pinn exited with status 1" in text
    # its last log lines are quoted in the error
    quoted = "[hrsg_pinn] RuntimeError: hrsg_pinn: test hook fail_at_sample reached at sample 3"
    assert quoted in text
    assert not any(pid_alive(p) for p in run.child_pids().values())


def test_graph_that_does_not_connect_fails_with_a_clear_message() -> None:
    with lease() as dom:
        run = HrsgRun(["--scenario", "short_test", "--connect-timeout", "1", "--no-compare"],
                      dom.domain_id)
        status = run.wait(60.0)
    text = run.text()
    assert status == 1, text
    assert "the graph did not connect within 1 s" in text
    # which phase 1 s reaches depends on how fast the node processes start (machine load): the
    # message names a node of the graph and what it waits for, whichever phase that is
    after = text.split("the graph did not connect within 1 s:", 1)[1]
    assert re.search(r"hrsg_(plant_sim|observer|pinn|controller|recorder)\S*: (lifecycle "
                     r"service not available \(process starting\)|\w+ pending \(state \w+\))"
                     r"|no publisher hrsg_plant_sim|service not available", after), text
    assert not any(pid_alive(p) for p in run.child_pids().values())


def _started(pid: int) -> int | None:
    """The process's start time (clock ticks since boot; None: gone): with the pid, its
    identity (pids are reused, /proc/sys/kernel/pid_max may be as low as 32768)."""
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19])
    except (OSError, IndexError, ValueError):
        return None


def _wait_gone(pids: dict[str, int], timeout_s: float) -> dict[str, int]:
    """The processes of ``pids`` still alive (not a zombie, same start time) after up to
    ``timeout_s``."""
    starts = {name: _started(pid) for name, pid in pids.items()}
    deadline = time.monotonic() + timeout_s
    alive = dict(pids)
    while alive and time.monotonic() < deadline:
        alive = {name: pid for name, pid in alive.items()
                 if pid_alive(pid) and _started(pid) == starts[name]}
        time.sleep(0.1)
    return alive


def _proc_state(pid: int) -> str:
    """A live process for a failure message: its command line, parent, state, signal masks
    (pending, blocked, ignored, caught), and per thread its name, wait channel and kernel
    stack (readable as root)."""
    base = Path(f"/proc/{pid}")
    try:
        status = dict(line.split(":\t", 1) for line in (base / "status").read_text().splitlines()
                      if ":\t" in line)
        cmd = (base / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError as exc:
        return f"pid {pid}: {exc}"
    out = [f"pid {pid} ({cmd[:120]}): ppid {status.get('PPid')}, {status.get('State')}, "
           + ", ".join(f"{k} {status.get(k)}" for k in ("ShdPnd", "SigPnd", "SigBlk", "SigIgn",
                                                        "SigCgt"))]
    for task in sorted((base / "task").glob("*")):
        try:
            name = (task / "comm").read_text().strip()
            wchan = (task / "wchan").read_text()
            stack = (task / "stack").read_text().strip().replace("\n", " | ")
        except OSError as exc:
            name, wchan, stack = "?", "?", str(exc)
        out.append(f"  thread {task.name} {name}: wchan {wchan}; {stack[:240]}")
    return "\n".join(out)


def test_killed_orchestrator_leaves_no_orphans() -> None:
    """SIGKILL cannot be handled: the kernel's parent-death signal stops the nodes anyway."""
    with lease() as dom:
        run = HrsgRun(["--scenario", "short_test", "--controller", "smc", "--mode", "realtime",
                       "--rate", "5", "--no-compare"], dom.domain_id)
        try:
            run.wait_for(r"graph connected, plant started", 90.0)
            pids = run.child_pids()
            assert len(pids) == 4 and all(pid_alive(p) for p in pids.values())
            run.proc.kill()
            run.proc.wait(timeout=10.0)
            alive = _wait_gone(pids, 20.0)
            where = {name: _proc_state(pid) for name, pid in alive.items()}
        finally:
            run.stop()
    assert alive == {}, "\n".join(where.values()) + "\n" + "\n".join(run.lines[-30:])
