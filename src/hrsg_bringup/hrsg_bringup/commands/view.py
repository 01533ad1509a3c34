"""``hrsg view BAG [--live [HOST:]PORT] [--speed X] [--exit-at-end]``: a recorded bag in Foxglove.

Serves the bag over the live view's WebSocket (:mod:`hrsg_live.view`): every channel with its
``ros2msg`` schema and the derived channels, at X times the recorded pace (1..100, default 1),
on 127.0.0.1:8765 unless ``--live`` says otherwise (another host prints a one-line warning
that it exposes plant data). A client pauses, resumes, seeks and sets the speed (Foxglove's
playback bar; :mod:`hrsg_live.playback`). After the bag's end the server stays up for the
connected clients until Ctrl-C (``--exit-at-end``: it stops). Before anything is served: the
bag (readable metadata and MCAP), ``--speed`` and ``--live`` are checked (one line, exit 2).
Exit status: 0, 2 bad input, 130 / 143 interrupted during playback.
"""
from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

from hrsg_bags.errors import BagError
from hrsg_bringup.live_option import add_live_argument, live_address
from hrsg_core.config import ConfigError
from hrsg_live.address import DEFAULT_PORT

COMMAND = "view"
HELP = ("serve a recorded bag to Foxglove over the live view's WebSocket at 1x..100x, with "
        "pause / resume / seek from the client")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", type=Path, help="bag directory (metadata.yaml + MCAP)")
    add_live_argument(p, default=str(DEFAULT_PORT),
                      help=f"where to serve (default {DEFAULT_PORT} on 127.0.0.1; another host "
                           "exposes plant data)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="times the recorded pace, 1..100 (default 1)")
    p.add_argument("--exit-at-end", action="store_true",
                   help="stop at the bag's end (default: keep serving until Ctrl-C)")


def main(args: argparse.Namespace) -> int:
    from hrsg_live.view import SPEED_RANGE, play_bag, servable_topics  # lazy: startup

    prog = "hrsg view"

    def say(line: str) -> None:
        print(f"{prog}: {line}", file=sys.stderr, flush=True)

    try:
        lo, hi = SPEED_RANGE
        if not lo <= args.speed <= hi:
            raise ConfigError("--speed", str(args.speed), f"must be in [{lo:g}, {hi:g}]")
        topics = servable_topics(args.bag, say)
        if not topics:
            raise ConfigError(str(args.bag), "topics", "no channel of this bag can be served "
                              "(no installed message definition)")
        address = live_address(args, prog)
    except (ConfigError, BagError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    got: list[int] = []

    def on_signal(signum: int, frame: object) -> None:
        got.append(signum)
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        stats = play_bag(args.bag, topics, address, args.speed, say=say, stop=stop,
                         hold=not args.exit_at_end)
        say("played " + " ".join(f"{k}={v}" for k, v in stats.items()))
    except (BagError, OSError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    if stats["complete"] or not got:
        return 0
    return 130 if got[0] == signal.SIGINT else 128 + got[0]
