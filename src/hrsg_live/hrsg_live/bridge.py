"""The live view's server side: foxglove-sdk's WebSocket server, one channel per topic, and a
bounded hand-over queue between the caller (the node's subscriptions) and the server.

* Every ROS topic becomes a channel with message encoding ``cdr`` and a ``ros2msg`` schema:
  the type name ``pkg/msg/Type`` and :func:`hrsg_bags.schemas.message_definition`, the same
  text our MCAP bags carry. The derived channels (:data:`hrsg_live.derive.SCHEMAS`) are JSON
  with a JSON Schema.
* Read-only: no client publishing, no services, no parameters; a client's advertise, service
  call or parameter request is refused by the SDK. With ``playback`` (``hrsg view``) the
  server advertises ``playbackControl`` and ``time``: a client may pause, resume, seek and set
  the speed of the playback (:mod:`hrsg_live.playback`), and the server broadcasts the
  playback time.
* :meth:`LiveBridge.offer` never blocks: it appends to a queue of ``queue_size`` messages and
  a forwarder thread hands them to the SDK; when the queue is full the oldest message is
  dropped and counted (``dropped_queue``). The SDK keeps ``backlog`` outgoing messages per
  client and drops the oldest for a client that does not read; foxglove-sdk does not count
  those, it logs ``outbox for client ... full`` (at most once per 30 s), and
  ``outbox_full_reports`` counts those reports.
"""
from __future__ import annotations

import collections
import json
import logging
import threading
import time
from collections.abc import Mapping
from typing import Any, cast

from hrsg_bags.schemas import message_definition, normalize_type_name
from hrsg_live.address import LiveAddress
from hrsg_live.playback import ENDED, PAUSED, Playback, PlaybackState

#: Messages the hand-over queue holds before it drops the oldest.
DEFAULT_QUEUE_SIZE = 8192
#: Outgoing messages foxglove-sdk buffers per client (its ``message_backlog_size``).
DEFAULT_BACKLOG = 1024


class _OutboxReports(logging.Handler):
    """Counts foxglove-sdk's slow-client log records (``outbox for client ADDR full``)."""

    def __init__(self) -> None:
        super().__init__(level=logging.INFO)
        self.outbox_full = 0

    def emit(self, record: logging.LogRecord) -> None:
        text = record.getMessage()
        if "outbox for client" in text and "full" in text:
            self.outbox_full += 1


def _sdk_state(state: PlaybackState) -> Any:
    from foxglove.websocket import PlaybackState as SdkState  # lazy: foxglove
    from foxglove.websocket import PlaybackStatus  # lazy: foxglove

    status = {PAUSED: PlaybackStatus.Paused, ENDED: PlaybackStatus.Ended}.get(
        state.status, PlaybackStatus.Playing)
    return SdkState(status=status, current_time=state.current_ns, playback_speed=state.speed,
                    did_seek=state.did_seek, request_id=None)


class _Listener:
    """foxglove-sdk ServerListener: which client subscribed to which channel; a client's
    playback control request goes to ``playback`` (None: the capability is not offered)."""

    def __init__(self, playback: Playback | None = None) -> None:
        self.lock = threading.Lock()
        self.subscriptions: dict[int, set[int]] = {}
        self.subscribes = 0
        self.playback = playback

    def on_playback_control_request(self, request: Any) -> Any:
        from foxglove.websocket import PlaybackCommand  # lazy: foxglove

        if self.playback is None:
            return None
        seek = request.seek_time
        state = self.playback.request(request.playback_command == PlaybackCommand.Play,
                                      float(request.playback_speed),
                                      None if seek is None else int(seek))
        return _sdk_state(state)

    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self.lock:
            self.subscriptions.setdefault(int(client.id), set()).add(int(channel.id))
            self.subscribes += 1

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        with self.lock:
            subs = self.subscriptions.get(int(client.id), set())
            subs.discard(int(channel.id))
            if not subs:
                self.subscriptions.pop(int(client.id), None)


class LiveBridge:
    """A Foxglove WebSocket server for ``ros_topics`` (topic -> ``pkg/msg/Type``) and
    ``json_channels`` (topic -> JSON Schema), listening on ``address`` (module docstring).

    With ``playback``, the server offers playback control over ``playback``'s time range
    (module docstring). Raises OSError (from :meth:`start`) if the address cannot be bound.
    """

    def __init__(self, address: LiveAddress, ros_topics: Mapping[str, str],
                 json_channels: Mapping[str, Mapping[str, Any]], *,
                 queue_size: int = DEFAULT_QUEUE_SIZE, backlog: int = DEFAULT_BACKLOG,
                 name: str = "hrsg-ftc live view", playback: Playback | None = None) -> None:
        if queue_size < 1 or backlog < 1:
            raise ValueError(f"queue_size={queue_size} and backlog={backlog} must be >= 1")
        self.address = address
        self._ros_topics = {t: normalize_type_name(typ) for t, typ in ros_topics.items()}
        self._json = {t: dict(s) for t, s in json_channels.items()}
        self._queue_size = int(queue_size)
        self._backlog = int(backlog)
        self._name = name
        self._queue: collections.deque[tuple[str, bytes, int]] = collections.deque()
        self._cond = threading.Condition()
        self._stop = False
        self._thread: threading.Thread | None = None
        self._server: Any = None
        self._channels: dict[str, Any] = {}
        self._playback = playback
        self._listener = _Listener(playback)
        self._reports = _OutboxReports()
        self.offered = 0
        self.forwarded = 0
        self.dropped_queue = 0
        self.discarded = 0
        self.max_queued = 0
        self._final: dict[str, int] | None = None

    # -- lifecycle --------------------------------------------------------------------------
    def start(self) -> None:
        """Create the channels, start the server and the forwarder thread."""
        import foxglove  # lazy: foxglove

        sdk_logger = logging.getLogger("foxglove")
        sdk_logger.addHandler(self._reports)
        if sdk_logger.getEffectiveLevel() > logging.INFO:
            sdk_logger.setLevel(logging.INFO)   # the SDK's INFO slow-client reports reach us
        foxglove.set_log_level("INFO")
        self._context = foxglove.Context()
        for topic, type_name in self._ros_topics.items():
            schema = foxglove.Schema(name=type_name, encoding="ros2msg",
                                     data=message_definition(type_name).encode("utf-8"))
            self._channels[topic] = foxglove.Channel(topic, schema=schema,
                                                     message_encoding="cdr",
                                                     context=self._context)
        for topic, json_schema in self._json.items():
            self._channels[topic] = foxglove.Channel(
                topic, schema=foxglove.Schema(name=str(json_schema.get("title", topic)),
                                              encoding="jsonschema",
                                              data=json.dumps(json_schema).encode("utf-8")),
                message_encoding="json", context=self._context)
        from foxglove.websocket import Capability  # lazy: foxglove

        pb = self._playback
        try:
            self._server = foxglove.start_server(
                name=self._name, host=self.address.host, port=self.address.port,
                capabilities=[] if pb is None else [Capability.PlaybackControl,
                                                    Capability.Time],
                playback_time_range=None if pb is None else (pb.start_ns, pb.end_ns),
                server_listener=cast(Any, self._listener),
                context=self._context, message_backlog_size=self._backlog)
        except RuntimeError as exc:           # FoxgloveError: e.g. the port is taken
            self.close()
            raise OSError(f"cannot serve {self.address.url}: {exc}") from None
        self._thread = threading.Thread(target=self._forward, name="hrsg-live-forward",
                                        daemon=True)
        self._thread.start()

    def close(self) -> dict[str, int]:
        """Hand the messages still queued to the SDK, stop the forwarder and the server;
        returns the final :meth:`stats` (clients as they were before the server stopped).
        A message offered after this is refused (not counted as offered). Idempotent."""
        with self._cond:
            self._stop = True
            self._cond.notify()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._final is None:
            self._final = self.stats()
        if self._server is not None:
            self._server.stop()
            self._server = None
        for channel in self._channels.values():
            channel.close()
        self._channels.clear()
        logging.getLogger("foxglove").removeHandler(self._reports)
        return dict(self._final)

    # -- data -------------------------------------------------------------------------------
    def offer(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Queue one message of a channel (CDR bytes or JSON text); never blocks."""
        with self._cond:
            if self._stop:
                return
            if len(self._queue) >= self._queue_size:
                self._queue.popleft()
                self.dropped_queue += 1
            self._queue.append((topic, data, log_time_ns))
            self.offered += 1
            self.max_queued = max(self.max_queued, len(self._queue))
            self._cond.notify()

    def discard_queued(self) -> int:
        """Drop the messages not yet handed to the SDK (after a seek); returns how many."""
        with self._cond:
            n = len(self._queue)
            self._queue.clear()
            self.discarded += n
            return n

    def broadcast_time(self, time_ns: int) -> None:
        """Send the playback time to every client (playback only)."""
        if self._server is not None and self._playback is not None:
            self._server.broadcast_time(int(time_ns))

    def broadcast_state(self, state: PlaybackState) -> None:
        """Send a playback state not asked for (e.g. the end of the bag) to every client."""
        if self._server is not None and self._playback is not None:
            self._server.broadcast_playback_state(_sdk_state(state))

    def offer_json(self, topic: str, record: Mapping[str, Any], log_time_ns: int) -> None:
        """Queue one JSON record of a derived channel."""
        self.offer(topic, json.dumps(record, allow_nan=False).encode("utf-8"), log_time_ns)

    def _forward(self) -> None:
        while True:
            with self._cond:
                while not self._queue and not self._stop:
                    self._cond.wait(timeout=0.5)
                stop = self._stop
                batch = list(self._queue)
                self._queue.clear()
            for topic, data, log_time_ns in batch:
                channel = self._channels.get(topic)
                if channel is not None:
                    channel.log(data, log_time=log_time_ns)
                    self.forwarded += 1
            if stop:
                return

    def stats(self) -> dict[str, int]:
        """Counters: clients (with a subscription), subscriptions, messages offered /
        forwarded / dropped by the queue, the queue's high-water mark, the SDK's slow-client
        reports (outbox full)."""
        with self._listener.lock:
            clients = len(self._listener.subscriptions)
            subs = sum(len(s) for s in self._listener.subscriptions.values())
        return {"clients": clients, "subscriptions": subs, "offered": self.offered,
                "forwarded": self.forwarded, "dropped_queue": self.dropped_queue,
                "max_queued": self.max_queued,
                "outbox_full_reports": self._reports.outbox_full}


def now_ns() -> int:
    """Wall-clock time, ns (log time of a message without a stamp)."""
    return time.time_ns()
