"""``hrsg view BAG``: a recorded bag served over the live view's WebSocket, paced at 1x..100x,
with playback control.

Every channel of the bag whose type is installed is served as the live node serves it (CDR
bytes as recorded, the ``ros2msg`` schema of :func:`hrsg_bags.schemas.message_definition`),
plus the derived channels (:mod:`hrsg_live.derive`; the setpoint comes from /hrsg/truth where
the bag has it). Messages keep their recorded log time, so Foxglove's timeline shows the
recording's time. Playback starts at once at the given speed; the server offers foxglove-sdk's
playback control over the bag's time range (:mod:`hrsg_live.playback`): a client pauses,
resumes, seeks and changes the speed. After a seek the derived channels restart from the
bag's messages before the target (decoded, not sent), so they show the state at the target.
"""
from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path

from hrsg_bags.errors import BagError
from hrsg_bags.reader import bag_time_range, bag_topic_types, iter_raw_messages
from hrsg_bags.schemas import message_definition, normalize_type_name
from hrsg_live.address import LiveAddress
from hrsg_live.bridge import LiveBridge
from hrsg_live.decode import Decoder, make_decoders
from hrsg_live.derive import SCHEMAS, LiveDeriver
from hrsg_live.playback import ENDED, Playback

#: Allowed ``--speed`` range (times the recording's pace).
SPEED_RANGE = (1.0, 100.0)


def servable_topics(bag_dir: str | Path, say: Callable[[str], None]) -> dict[str, str]:
    """topic -> type of the bag's channels whose message definition is installed (the others
    are named on ``say`` and left out). Raises BagError for an unreadable bag."""
    out: dict[str, str] = {}
    for topic, type_name in bag_topic_types(bag_dir).items():
        try:
            full = normalize_type_name(type_name)
            message_definition(full)
        except BagError as exc:
            say(f"warning: {topic} is not served: {exc}")
            continue
        out[topic] = full
    return out


#: Least wall time between two broadcasts of the playback time, s.
TIME_BROADCAST_S = 0.05


def _messages_from(bag_dir: str | Path, topics: Mapping[str, str], start_ns: int,
                   decoders: Mapping[str, Decoder]) -> Iterator[tuple[str, int, bytes]]:
    """The bag's messages of ``topics`` from log time ``start_ns`` on; the earlier ones only
    feed ``decoders`` (the derived channels' state)."""
    for topic, log_ns, data in iter_raw_messages(bag_dir):
        if topic not in topics:
            continue
        if log_ns < start_ns:
            decoder = decoders.get(topic)
            if decoder is not None:
                decoder(data)
            continue
        yield topic, log_ns, data


def play_bag(bag_dir: str | Path, topics: Mapping[str, str], address: LiveAddress,
             speed: float, *, say: Callable[[str], None], stop: threading.Event,
             hold: bool = False, status_period_s: float = 1.0) -> dict[str, int]:
    """Serve the ``topics`` (:func:`servable_topics`) of ``bag_dir`` from its start at
    ``speed``, under the clients' playback control (module docstring), until its end (then,
    with ``hold``, until ``stop``: a client may still seek back) or ``stop``. Returns the
    bridge's counters plus ``messages`` (handed over), ``playback_requests``, ``seeks``,
    ``discarded`` (queued messages dropped by a seek) and ``complete`` (1: the bag's end was
    reached). Raises BagError, ValueError (speed out of :data:`SPEED_RANGE`), OSError."""
    if not SPEED_RANGE[0] <= speed <= SPEED_RANGE[1]:
        raise ValueError(f"speed {speed} must be in [{SPEED_RANGE[0]:g}, {SPEED_RANGE[1]:g}]")
    start_ns, end_ns = bag_time_range(bag_dir)
    playback = Playback(start_ns, end_ns, speed)
    bridge = LiveBridge(address, topics, SCHEMAS, playback=playback)
    bridge.start()
    played = 0
    complete = False
    try:
        say(f"serving {bag_dir} on {address.url} at {speed:g}x ({len(topics)} topics, "
            f"{len(SCHEMAS)} derived channels, playback control, read-only)")
        deriver = LiveDeriver()
        decoders = make_decoders(deriver)
        messages = _messages_from(bag_dir, topics, start_ns, decoders)
        next_status = next_time = time.monotonic()
        pending: tuple[str, int, bytes] | None = None
        while not stop.is_set():
            seek = playback.take_seek()
            if seek is not None:
                bridge.discard_queued()
                deriver = LiveDeriver()
                decoders = make_decoders(deriver)
                messages = _messages_from(bag_dir, topics, seek, decoders)
                pending = None
                next_status = 0.0              # the derived state at the target, once read
                bridge.broadcast_time(seek)
            if pending is None:
                pending = next(messages, None)
                if pending is None:
                    if playback.end().status == ENDED:
                        if not complete:
                            bridge.broadcast_state(playback.state())
                            if hold:
                                say("end of the bag; still serving (a client may seek back), "
                                    "Ctrl-C to exit")
                        complete = True
                        if not hold:
                            break
                    stop.wait(0.05)            # ended: wait for a seek or the stop
                    continue
                complete = False
            topic, log_ns, data = pending
            now = time.monotonic()
            if now >= next_status:
                for channel, record in deriver.current():
                    bridge.offer_json(channel, record, playback.state().current_ns)
                next_status = now + status_period_s
            wait = playback.admit(log_ns)
            if wait is None or wait > 0:       # paused, a seek pending, or not yet due
                stop.wait(0.05 if wait is None else min(wait, 0.05))
                continue
            bridge.offer(topic, data, log_ns)
            decoder = decoders.get(topic)
            if decoder is not None:
                for channel, record in decoder(data):
                    bridge.offer_json(channel, record, log_ns)
            played += 1
            pending = None
            if now >= next_time:
                bridge.broadcast_time(log_ns)
                next_time = now + TIME_BROADCAST_S
        time.sleep(0.5)                      # the SDK's client outboxes go out before it stops
        return dict(bridge.close(), messages=played, playback_requests=playback.requests,
                    seeks=playback.seeks, discarded=bridge.discarded, complete=int(complete))
    finally:
        bridge.close()
