"""A node whose clean shutdown blocks is still ended: SIGTERM bounds the stop
(hrsg_ros.entry.STOP_BOUND_S, SIGALRM's default action), so no node outlives its orchestrator."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

SCRIPT = """
import sys, time
import rclpy.node
from hrsg_ros import entry
entry.STOP_BOUND_S = 2

class Hangs(rclpy.node.Node):
    drain_s = 0.0
    def __init__(self):
        super().__init__("hrsg_stop_bound_test")
        print("ready", flush=True)
    def finalize(self):
        time.sleep(3600)        # a clean shutdown that never ends
        return True

sys.exit(entry.run_node(Hangs, []))
"""


def test_a_blocked_shutdown_ends_within_the_stop_bound(domain) -> None:
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain)}
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT], stdout=subprocess.PIPE, text=True,
                            env=env)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        proc.send_signal(signal.SIGTERM)
        t0 = time.monotonic()
        rc = proc.wait(timeout=30.0)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert rc == -signal.SIGALRM, rc
    assert 1.5 <= took <= 10.0, took
