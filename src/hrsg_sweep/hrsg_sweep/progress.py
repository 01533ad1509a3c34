"""A text progress bar: runs done of total, rate, ETA, failures.

On a terminal the bar redraws in place (``\\r``); otherwise (a log file, CI) it prints one line
at most every ``every_s`` seconds and a final line. The rate counts only runs finished in this
session (a resumed campaign starts with ``done`` already stored).
"""
from __future__ import annotations

import sys
import time
from typing import TextIO


def format_duration(s: float) -> str:
    if s != s or s == float("inf"):
        return "?"
    s = int(round(s))
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else (f"{m}m{sec:02d}s" if m else f"{sec}s")


class ProgressBar:
    """``update(ok, failed)`` after each finished task; ``close()`` at the end."""

    def __init__(self, total: int, done: int = 0, failed: int = 0, *, stream: TextIO | None = None,
                 width: int = 30, every_s: float = 5.0, label: str = "runs") -> None:
        self.total = total
        self.start_done = done
        self.done = done
        self.failed = failed
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.width = width
        self.every_s = every_s
        self.label = label
        self.t0 = time.monotonic()
        self._last = -float("inf")

    def line(self) -> str:
        elapsed = time.monotonic() - self.t0
        new = self.done - self.start_done
        rate = new / elapsed if elapsed > 0 else 0.0
        left = self.total - self.done
        eta = left / rate if rate > 0 else float("inf")
        frac = self.done / self.total if self.total else 1.0
        fill = int(round(frac * self.width))
        return (f"[{'#' * fill}{'.' * (self.width - fill)}] {self.done}/{self.total} "
                f"{self.label}, {rate:.2f}/s, ETA {format_duration(eta) if left else '0s'}, "
                f"{self.failed} failed")

    def update(self, ok: int = 0, failed: int = 0) -> None:
        self.done += ok + failed
        self.failed += failed
        now = time.monotonic()
        if self.tty:
            self.stream.write("\r" + self.line())
            self.stream.flush()
        elif now - self._last >= self.every_s:
            self._last = now
            print(self.line(), file=self.stream, flush=True)

    def close(self) -> None:
        if self.tty:
            self.stream.write("\r" + self.line() + "\n")
        else:
            print(self.line(), file=self.stream, flush=True)
        self.stream.flush()
