"""Playback control of a recorded bag (``hrsg view``): play / pause / seek / speed, a plain core.

The player asks :meth:`Playback.admit` before it hands each message over; a client's request
(:meth:`Playback.request`) changes the state under the same lock, so no message whose log
time is later than a pause's ``current_ns`` is handed over until playback resumes. Pacing: a
message of log time ``t`` is due ``(t - anchor_ns) / speed`` seconds after ``anchor_wall`` on
the steady clock; every resume, seek and speed change re-anchors at the current position.
Times are ns of the bag's log time; speeds are times the recorded pace.
"""
from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

PLAYING = "playing"
PAUSED = "paused"
ENDED = "ended"

#: Speeds a client may ask for (a request outside is clamped into it).
CLIENT_SPEED_RANGE = (0.01, 100.0)


@dataclass(frozen=True)
class PlaybackState:
    """What the server reports: status (:data:`PLAYING` / :data:`PAUSED` / :data:`ENDED`),
    current position (ns, log time of the last message handed over or the seek target), speed,
    whether this state follows a seek."""

    status: str
    current_ns: int
    speed: float
    did_seek: bool = False


class Playback:
    """Playback state of a bag spanning ``start_ns .. end_ns``, playing from ``start_ns`` at
    ``speed``. Thread-safe. Raises ValueError for an empty range or a non-positive speed."""

    def __init__(self, start_ns: int, end_ns: int, speed: float, *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if end_ns < start_ns or not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"range {start_ns}..{end_ns} ns, speed {speed}: need start <= end "
                             "and speed > 0")
        self.start_ns, self.end_ns = int(start_ns), int(end_ns)
        self._clock = clock
        self._lock = threading.Lock()
        self._status = PLAYING
        self._speed = float(speed)
        self._current = self.start_ns
        self._anchor_ns = self.start_ns
        self._anchor_wall = clock()
        self._pending_seek: int | None = None
        self.requests = 0
        self.seeks = 0

    def _anchor(self) -> None:
        self._anchor_ns, self._anchor_wall = self._current, self._clock()

    def state(self, did_seek: bool = False) -> PlaybackState:
        with self._lock:
            return PlaybackState(self._status, self._current, self._speed, did_seek)

    def request(self, play: bool, speed: float, seek_ns: int | None) -> PlaybackState:
        """A client's request: seek first (to ``seek_ns`` clamped into the range; from the end
        too), then the speed (clamped into :data:`CLIENT_SPEED_RANGE`; a non-finite or
        non-positive one keeps the current speed), then play or pause (a play at the end
        without a seek stays ended). Returns the state in effect."""
        with self._lock:
            self.requests += 1
            did_seek = seek_ns is not None
            if seek_ns is not None:
                self._current = min(max(int(seek_ns), self.start_ns), self.end_ns)
                self._pending_seek = self._current
                self.seeks += 1
                if self._status == ENDED:
                    self._status = PAUSED
            if math.isfinite(speed) and speed > 0:
                lo, hi = CLIENT_SPEED_RANGE
                self._speed = min(max(float(speed), lo), hi)
            if self._status != ENDED:
                self._status = PLAYING if play else PAUSED
            self._anchor()
            return PlaybackState(self._status, self._current, self._speed, did_seek)

    def take_seek(self) -> int | None:
        """The seek target the player has not yet acted on (then cleared), or None."""
        with self._lock:
            seek, self._pending_seek = self._pending_seek, None
            return seek

    def seek_pending(self) -> bool:
        with self._lock:
            return self._pending_seek is not None

    def admit(self, log_ns: int) -> float | None:
        """For the next message (log time ``log_ns``): 0.0 if it is to be handed over now (the
        position moves to it), the seconds until it is due, or None while paused, ended or a
        seek is pending."""
        with self._lock:
            if self._status != PLAYING or self._pending_seek is not None:
                return None
            wait = self._anchor_wall + (log_ns - self._anchor_ns) / 1e9 / self._speed \
                - self._clock()
            if wait > 0:
                return wait
            self._current = max(self._current, int(log_ns))
            return 0.0

    def end(self) -> PlaybackState:
        """The bag's end was reached (unless a seek came in meanwhile): status :data:`ENDED`."""
        with self._lock:
            if self._pending_seek is None:
                self._status = ENDED
            return PlaybackState(self._status, self._current, self._speed, False)
