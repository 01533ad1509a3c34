"""``hrsg run`` stopped while its nodes are still starting: children stop quietly.

Ctrl-C within half a second of the start, while every node process is still importing
(rclpy, torch, scipy): the run exits 130 and its stderr names the cause once, with no
KeyboardInterrupt traceback from any child and no child left behind.
"""
from __future__ import annotations

import signal
import subprocess
import time

from graph_helpers import hrsg_run_argv, lease, pid_alive
from hrsg_ros.session import child_environment
from test_orchestrator import PID_LINE


def test_sigint_at_start_up_stops_children_quietly() -> None:
    with lease() as dom:
        env = child_environment(dom.domain_id)
        env.pop("ROS_DOMAIN_ID")
        proc = subprocess.Popen(
            hrsg_run_argv("--scenario", "short_test", "--no-compare", "--domain-id",
                          str(dom.domain_id)),
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        assert proc.stderr is not None
        lines: list[str] = []
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:  # the last node process was launched
            line = proc.stderr.readline()
            if not line:
                break
            lines.append(line.rstrip("\n"))
            if "started hrsg_controller (pid" in line:
                break
        time.sleep(0.3)
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=60.0)
            rest = proc.stderr.read()
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    stderr = lines + rest.splitlines()
    text = "\n".join(stderr)
    assert proc.returncode == 130, text
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text
    assert sum("interrupted by SIGINT" in line for line in stderr) == 1, text
    assert len(stderr) < 12, text
    pids = [int(m.group(2)) for m in map(PID_LINE.search, stderr) if m]
    assert len(pids) == 4, text
    assert not any(pid_alive(p) for p in pids), text
