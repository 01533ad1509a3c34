"""The process entry point of every graph node: init, spin, clean shutdown.

:func:`run_node` is ``main()`` of the plant, observer, PINN, controller, player and recorder
processes; :func:`make_executor` is the executor of every graph process (nodes, session).
"""
from __future__ import annotations

import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from hrsg_core.config import ConfigError

#: Seconds a node may take from SIGINT/SIGTERM to its exit; then the kernel ends it (SIGALRM,
#: default action), so a node never outlives its orchestrator (parent-death SIGTERM) even if
#: its clean shutdown blocks. The alarm stays armed past :func:`run_node`'s return, on purpose:
#: it is the process's main, and a stop can also block in interpreter exit (thread joins).
STOP_BOUND_S = 12


def make_executor(context: Context | None = None) -> Executor:
    """rclpy's events executor (``rclpy.experimental``): callbacks one at a time, in arrival
    order per entity, like the single-threaded executor."""
    return EventsExecutor(context=context)


def own_args(argv: Sequence[str]) -> list[str]:
    """``argv`` without its ROS arguments (``--ros-args ... [--]``), program name dropped."""
    return list(remove_ros_args(args=["prog", *argv]))[1:]


def run_node(factory: Callable[[], Any], args: Sequence[str] | None = None, *,
             autostart: bool = False,
             executor_factory: Callable[[], Executor] = make_executor) -> int:
    """Create the node ``factory()`` returns, spin it until SIGINT/SIGTERM, shut down cleanly.

    ``args``: the process arguments for rclpy (default ``sys.argv``); ``executor_factory``:
    the executor (default :func:`make_executor`; a node whose callbacks take the message info
    needs rclpy's SingleThreadedExecutor, which delivers it). The node waits for its
    lifecycle manager (``autostart``: configures and activates itself). SIGINT and SIGTERM set a
    flag and bound the stop to :data:`STOP_BOUND_S`; the node's callbacks are then served
    ``node.drain_s`` more seconds, and it goes through its lifecycle shutdown and is destroyed
    in order. Returns the exit status: 0 after SIGINT/SIGTERM, 2 for a configuration error (one
    line on stderr), 1 if the node failed (traceback or error line on stderr).
    """
    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        if not stop.is_set():   # the stop is bounded: SIGALRM's default action ends the process
            signal.signal(signal.SIGALRM, signal.SIG_DFL)
            signal.alarm(STOP_BOUND_S)
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    node: Any = None
    status = 0
    try:
        rclpy.init(args=list(args) if args is not None else None,
                   signal_handler_options=SignalHandlerOptions.NO)
        executor = executor_factory()
        try:
            node = factory()
            executor.add_node(node)
            if autostart:
                status = _self_activate(node)
            while status == 0 and not stop.is_set() and rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
            end = time.monotonic() + (node.drain_s if status == 0 else 0.0)
            while time.monotonic() < end and rclpy.ok():
                executor.spin_once(timeout_sec=0.02)
            if not node.finalize() and status == 0:
                print(f"{node.get_name()}: {node.failure}", file=sys.stderr, flush=True)
                status = 1
        finally:
            executor.shutdown(timeout_sec=1.0)
    except ExternalShutdownException:
        status = 0
    except ConfigError as exc:
        print(f"configuration error: {exc}", file=sys.stderr, flush=True)
        status = 2
    except Exception:  # a core or the node failed: report and exit non-zero
        traceback.print_exc()
        sys.stderr.flush()
        status = 1
    finally:
        if node is not None:
            node.finalize()
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return status


def _self_activate(node: Any) -> int:
    """Configure and activate ``node`` in-process; 0, or 2 (configuration error) / 1."""
    for transition in (node.trigger_configure, node.trigger_activate):
        if transition() != TransitionCallbackReturn.SUCCESS:
            print(f"{node.get_name()}: {node.failure or 'lifecycle transition failed'}",
                  file=sys.stderr, flush=True)
            return 2 if (node.failure or "").startswith("configuration error") else 1
    return 0
