"""Helpers of the node-graph tests: a private ROS domain, node processes, an in-test rclpy node.

Every test takes its own ROS_DOMAIN_ID through :class:`hrsg_ros.procs.DomainLease` (the
lock files ``hrsg run`` uses too), so concurrent tests and runs never share a domain.
"""
from __future__ import annotations

import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import yaml

from hrsg_ros import qos
from hrsg_ros.entry import make_executor
from hrsg_ros.manager import drive
from hrsg_ros.procs import DomainLease, ManagedProcess, stop_all
from hrsg_ros.session import child_environment, node_argv, params_files

ROOT = Path(__file__).resolve().parents[2]


def hrsg_run_argv(*args: str) -> list[str]:
    """``hrsg run ARGS`` as a child process command."""
    return [sys.executable, "-m", "hrsg_bringup.cli", "run", *args]


class NodeProcess:
    """One node of the graph as its own process, with the graph's files plus ``params``.

    Entering starts it and, with ``activate`` (default), configures and activates it as the
    session's lifecycle manager does (TimeoutError / TransitionFailure otherwise).
    """

    def __init__(self, module: str, node: str, domain_id: int, params: Mapping[str, Any],
                 tmp: Path, activate: bool = True, startup_s: float = 90.0) -> None:
        run_file = tmp / f"{node}_params.yaml"
        run_file.write_text(yaml.safe_dump({node: {"ros__parameters": dict(params)}}))
        self.lines: list[str] = []
        self.name = node
        self.domain_id = domain_id
        self.activate = activate
        self.startup_s = startup_s
        self.proc = ManagedProcess(node, node_argv(module, params_files(run_file)),
                                   child_environment(domain_id), echo=self.lines.append)

    def __enter__(self) -> NodeProcess:
        self.proc.start()
        if self.activate:
            try:
                with ProbeNode(self.domain_id, "hrsg_test_manager") as manager:
                    drive(manager.node, manager.executor, self.name, timeout_s=self.startup_s)
            except BaseException:
                stop_all([self.proc], grace_s=5.0)
                raise
        return self

    def __exit__(self, *exc: object) -> None:
        stop_all([self.proc], grace_s=5.0)

    def output(self) -> str:
        return "\n".join(self.lines)


class ProbeNode:
    """An rclpy node in the test process, in its own context and domain."""

    def __init__(self, domain_id: int, name: str = "hrsg_test") -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)

    def publisher(self, msg_type: type, topic: str, depth: int = 1000) -> Any:
        return self.node.create_publisher(msg_type, topic, qos.publisher_qos(depth))

    def collect(self, msg_type: type, topic: str, depth: int = 1000) -> list[Any]:
        """Subscribe reliably; returns the list the messages are appended to."""
        got: list[Any] = []
        self.node.create_subscription(msg_type, topic, got.append, qos.evaluation_qos(depth))
        return got

    def spin_until(self, condition: Callable[[], bool], timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.05)

    def wait_matched(self, pub: Any, n: int, timeout_s: float = 30.0) -> None:
        self.spin_until(lambda: pub.get_subscription_count() >= n, timeout_s,
                        f"{n} subscriber(s) of {pub.topic_name}")

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> ProbeNode:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def controller_inputs(probe: ProbeNode) -> tuple[Any, Any, Any]:
    """Publishers of the controller node's inputs: measurement, state and fault estimate."""
    from hrsg_core import names
    from hrsg_msgs.msg import FaultEstimate, PlantMeasurement, StateEstimate

    return (probe.publisher(PlantMeasurement, names.TOPIC_MEASUREMENT),
            probe.publisher(StateEstimate, names.TOPIC_STATE),
            probe.publisher(FaultEstimate, names.TOPIC_FAULT))


def lease() -> DomainLease:
    """A free ROS domain for one test."""
    return DomainLease.acquire()


def pid_alive(pid: int) -> bool:
    """True if ``pid`` exists and is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state != "Z"


__all__ = ["NodeProcess", "ProbeNode", "lease", "pid_alive", "hrsg_run_argv", "ROOT"]
