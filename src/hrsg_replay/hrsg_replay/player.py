"""The replay player: a process that publishes a recording's measurements to the graph in lockstep.

::

    python -m hrsg_replay.player --source bag:DIR|csv:FILE [--tags FILE] [--max-samples N]
        [--publish-state] [--publish-fault] --pace TOPIC [TOPIC ...] [--window N]
        --ros-args --params-file config/graph.yaml ...

Node ``hrsg_player``. The samples are those of :class:`hrsg_replay.bag_source.BagSource` /
``hrsg_replay.sources.CsvSource`` (invalid ones skipped, the rest renumbered). Per replay
sample k it publishes ``/clock`` = t_k, then (``--publish-state``, ``--publish-fault``) the
RECORDED /hrsg/state_estimate and /hrsg/fault_estimate of sample k, then ``/hrsg/measurement``
(stamped t_k; RELIABLE + TRANSIENT_LOCAL, depth ``qos_depth``). It subscribes the ``--pace``
topics and publishes sample k only while ``k < done + window`` (default 16). A managed lifecycle
node (:class:`hrsg_ros.lifecycle.ShellNode`). Nothing is published before ``/hrsg_player/start``
(std_srvs/Trigger; refused until the start check passes); at the end it publishes ``finished``
on /diagnostics (``hrsg_player: run``) and idles until SIGINT/SIGTERM.

Pacing, lifecycle and start in full: docs/method-notes.md, "Replay of recorded events",
``hrsg_replay/player.py``.
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rosgraph_msgs.msg import Clock as ClockMsg

from hrsg_core import names
from hrsg_msgs.msg import FaultEstimate as FaultMsg
from hrsg_msgs.msg import PlantMeasurement
from hrsg_msgs.msg import StateEstimate as StateMsg
from hrsg_msgs.msg import ValveCommand as CommandMsg
from hrsg_replay.bag_source import open_source
from hrsg_replay.sources import RecordedSource
from hrsg_ros import convert as convert
from hrsg_ros import parameters as params
from hrsg_ros import qos
from hrsg_ros.entry import own_args, run_node
from hrsg_ros.gate import SourceRun, StartGate, parse_required_subscribers
from hrsg_ros.lifecycle import ShellNode

NODE_NAME = names.NODE_PLAYER
DIAG_RUN = names.DIAG_PLAYER_RUN
PACE_TYPES: dict[str, type] = {names.TOPIC_STATE: StateMsg, names.TOPIC_FAULT: FaultMsg,
                               names.TOPIC_RECOMMENDATION: CommandMsg}


class PlayerNode(ShellNode):
    """Publishes the samples of ``source`` in lockstep with the replayed nodes' outputs."""

    def __init__(self, source: RecordedSource, *, publish_state: bool, publish_fault: bool,
                 pace: Sequence[str], window: int, start_subscribers: str = "") -> None:
        super().__init__(NODE_NAME)
        self._source = source
        self._publish_state = publish_state
        self._publish_fault = publish_fault
        self._pace = list(pace)
        self._window = window
        self._start_subscribers = start_subscribers

    def configure(self) -> None:
        """Check the options, read the samples, create publishers, pacing inputs, start gate."""
        source, pace, window = self._source, self._pace, self._window
        publish_state, publish_fault = self._publish_state, self._publish_fault
        required = parse_required_subscribers(self._start_subscribers)
        shell = params.declare_specs(self, params.COMMON_SHELL_SPECS)
        depth = int(shell["qos_depth"])
        if not pace:
            raise ValueError("--pace: at least one output topic of a replayed node is needed")
        unknown = [t for t in pace if t not in PACE_TYPES]
        if unknown:
            raise ValueError(f"--pace {unknown[0]}: not a node output "
                             f"(known: {sorted(PACE_TYPES)})")
        if not 1 <= window < depth:
            raise ValueError(f"--window {window} must be in 1..{depth - 1} (qos_depth)")
        self._samples = source.all_samples()
        self._n = len(self._samples)
        for attr, on in (("state", publish_state), ("fault", publish_fault)):
            if on and any(getattr(s, attr) is None for s in self._samples):
                raise ValueError(f"--publish-{attr}: the source lacks recorded {attr} estimates")
        data = qos.publisher_qos(depth)
        self._pub_clock = self.create_lifecycle_publisher(ClockMsg, names.TOPIC_CLOCK,
                                                          qos.clock_qos())
        self._pub_meas = self.create_lifecycle_publisher(PlantMeasurement, names.TOPIC_MEASUREMENT,
                                                         data)
        outputs: dict[str, Any] = {names.TOPIC_MEASUREMENT: self._pub_meas,
                                   names.TOPIC_CLOCK: self._pub_clock}
        self._pub_state = self._pub_fault = None
        if publish_state:
            self._pub_state = outputs[names.TOPIC_STATE] = self.create_lifecycle_publisher(
                StateMsg, names.TOPIC_STATE, data)
        if publish_fault:
            self._pub_fault = outputs[names.TOPIC_FAULT] = self.create_lifecycle_publisher(
                FaultMsg, names.TOPIC_FAULT, data)
        self._pub_diag = self.create_publisher(DiagnosticArray, names.TOPIC_DIAGNOSTICS,
                                               qos.diagnostics_qos())
        self._seen: dict[str, list[bool]] = {t: [False] * self._n for t in pace}
        self._done_by: dict[str, int] = {t: 0 for t in pace}
        self._subs = [self.create_subscription(PACE_TYPES[t], t, self._on_output(t),
                                               qos.evaluation_qos(depth)) for t in pace]
        self._run = SourceRun(self, self._publish_status)   # waiting -> running -> finished
        self._gate = StartGate(self, outputs, required, self._subs, self._start,
                               lambda: self._run.state, lambda: self.is_active)
        self._next = 0
        self._publish_status()
        self.get_logger().info(f"{source.description}: {self._n} samples "
                               f"({len(source.skipped)} skipped), window {window}, pacing on "
                               f"{', '.join(pace)}; waiting for start")

    # --- start ------------------------------------------------------------------------------
    def unmatched(self) -> list[str]:
        """Why the graph is not ready (empty when it is)."""
        return self._gate.unmatched()

    def _start(self) -> str:
        self._run.start(self._pump)
        return f"started: {self._n} samples"

    # --- lockstep ---------------------------------------------------------------------------
    def _done(self) -> int:
        return min(self._done_by.values())

    def _pump(self) -> None:
        if self._run.state != "running":
            return
        limit = min(self._n, self._done() + self._window)
        while self._next < limit:
            s = self._samples[self._next]
            t = s.meas.t_s
            self._pub_clock.publish(ClockMsg(clock=convert.stamp_from_seconds(t)))
            if self._pub_state is not None and s.state is not None:
                self._pub_state.publish(convert.state_to_msg(s.state, t))
            if self._pub_fault is not None and s.fault is not None:
                self._pub_fault.publish(convert.fault_to_msg(s.fault, t))
            self._pub_meas.publish(convert.measurement_to_msg(s.meas))
            self._next += 1
        if self._done() >= self._n:
            self._finish()

    def _on_output(self, topic: str) -> Any:
        seen = self._seen[topic]

        def callback(msg: Any) -> None:
            k = int(msg.sample_index)
            if 0 <= k < self._n and not seen[k]:
                seen[k] = True
                d = self._done_by[topic]
                while d < self._n and seen[d]:
                    d += 1
                self._done_by[topic] = d
                self._pump()
        return callback

    def _finish(self) -> None:
        if self._run.state == "finished":
            return
        self._run.finish()
        self.get_logger().info(f"finished {self._n} samples in {self._run.wall_s:.3f} s")

    def _publish_status(self) -> None:
        values = {"state": self._run.state, "n_samples": str(self._n),
                  "published": str(self._next),
                  "done": str(self._done()), "window": str(self._window)}
        if self._run.state == "finished":
            values["loop_wall_s"] = repr(self._run.wall_s)
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=DIAG_RUN,
                                  message=self._run.state, hardware_id=NODE_NAME)
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        self._pub_diag.publish(DiagnosticArray(status=[status]))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m hrsg_replay.player``."""
    args_all = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog="python -m hrsg_replay.player",
                                     description="publish a recording's measurements in lockstep")
    parser.add_argument("--source", required=True, help="bag:DIR or csv:FILE")
    parser.add_argument("--tags", default=None, help="CSV tag map (default config/dcs_tags.yaml)")
    parser.add_argument("--max-samples", type=int, default=None)
    parser.add_argument("--dt-s", type=float, default=None,
                        help="CSV resample period, s (default: the tag map's)")
    parser.add_argument("--publish-state", action="store_true",
                        help="publish the recorded /hrsg/state_estimate (observer not replayed)")
    parser.add_argument("--publish-fault", action="store_true",
                        help="publish the recorded /hrsg/fault_estimate (pinn not replayed)")
    parser.add_argument("--pace", nargs="+", required=True, metavar="TOPIC",
                        help="outputs of the replayed nodes to pace on")
    parser.add_argument("--start-subscribers", default="",
                        help="'/topic=node,node;...': subscribers to discover before starting "
                             "(the format of the plant's start_subscribers)")
    parser.add_argument("--window", type=int, default=16,
                        help="samples published ahead of the slowest output (default 16)")
    args = parser.parse_args(own_args(args_all))
    try:
        source = open_source(args.source, tags=args.tags, dt_s=args.dt_s,
                             max_samples=args.max_samples)
    except Exception as exc:  # report what the source could not read, exit non-zero
        print(f"player: error: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
        return 2

    def factory() -> PlayerNode:
        return PlayerNode(source, publish_state=args.publish_state,
                          publish_fault=args.publish_fault, pace=args.pace, window=args.window,
                          start_subscribers=args.start_subscribers)

    return run_node(factory, [NODE_NAME, *args_all])


if __name__ == "__main__":
    sys.exit(main())
