"""Child processes of a graph session: start, log prefixing, clean stop; ROS domain leases.

ROS-free. :class:`ManagedProcess` runs one command in its own session (so the terminal's Ctrl-C
reaches only the orchestrator, which then stops the children in order), merges its stdout and
stderr into one pipe, and a reader thread prints every line prefixed with the child's name while
keeping the last lines for error reports. :func:`stop_all` sends SIGINT to the process group of
each child that is up (SIGTERM to one still starting: it ends silently, with no
KeyboardInterrupt traceback from the middle of an import), waits, then SIGTERM, then SIGKILL,
so no child outlives the run. Should the orchestrator
itself be killed (SIGKILL cannot be handled), the kernel sends each child SIGTERM
(``PR_SET_PDEATHSIG``), which the nodes handle as a clean shutdown.

:class:`DomainLease` claims a ROS_DOMAIN_ID among the hrsg runs of this machine with ``flock`` on
``/tmp/hrsg-ros-domain-<id>.lock`` (released automatically if the process dies): an exclusive
lock for a run with the plain names (the holder's pid in the file), a shared one for runs in a
namespace of their own. Commands and tools take a domain through
:func:`hrsg_ros.isolation.claim_domain`, which adds the live-graph probe.
"""
from __future__ import annotations

import collections
import ctypes
import ctypes.util
import fcntl
import os
import random
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import IO

_PR_SET_PDEATHSIG = 1
try:  # Linux: let the kernel signal a child when its parent dies (no orphans, even on SIGKILL)
    _LIBC: ctypes.CDLL | None = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6",
                                            use_errno=True)
except OSError:
    _LIBC = None


def _die_with_parent(parent_pid: int) -> Callable[[], None] | None:
    """A ``preexec_fn`` giving the child SIGTERM when ``parent_pid`` exits (None off Linux).

    Only the fork's own thread runs it, between fork and exec: one prctl call, then a check that
    the parent did not die before the call took effect.
    """
    if _LIBC is None or not sys.platform.startswith("linux"):
        return None
    libc = _LIBC

    def preexec() -> None:
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        if os.getppid() != parent_pid:
            os.kill(os.getpid(), signal.SIGTERM)

    return preexec


#: Domain ids handed out (ROS 2's portable range for Fast DDS' default port mapping).
DOMAIN_RANGE = range(1, 102)
LOCK_DIR = Path("/tmp")


class DomainLease:
    """A claim on a ROS_DOMAIN_ID among the hrsg processes of this machine.

    ``how``: ``leased`` (exclusive lock taken by this process), ``inherited`` (the exclusive
    lock is held by an ancestor process, which handed the domain down), ``shared`` (shared lock,
    or none while a run with the plain names holds the exclusive one).
    """

    def __init__(self, domain_id: int, handle: IO[str] | None, how: str = "leased") -> None:
        self.domain_id = domain_id
        self.how = how
        self._handle = handle

    @staticmethod
    def lock_path(domain_id: int) -> Path:
        return LOCK_DIR / f"hrsg-ros-domain-{domain_id}.lock"

    @classmethod
    def _try(cls, domain_id: int, shared: bool = False) -> IO[str] | None:
        path = cls.lock_path(domain_id)
        try:
            handle = open(path, "a+")
        except OSError:
            return None
        try:
            fcntl.flock(handle.fileno(), (fcntl.LOCK_SH if shared else fcntl.LOCK_EX)
                        | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            return None
        if not shared:
            handle.seek(0)
            handle.truncate()
            handle.write(f"{os.getpid()}\n")
            handle.flush()
        return handle

    @classmethod
    def holder(cls, domain_id: int) -> int | None:
        """The pid an exclusive holder wrote into the lock file (None: none written)."""
        try:
            text = cls.lock_path(domain_id).read_text().strip()
        except OSError:
            return None
        return int(text) if text.isdigit() else None

    @staticmethod
    def _check_range(domain_id: int) -> None:
        if not 0 <= domain_id <= 232:
            raise ValueError(f"ROS_DOMAIN_ID must be in 0..232, got {domain_id}")

    @classmethod
    def acquire(cls) -> DomainLease:
        """A random free id in :data:`DOMAIN_RANGE`, exclusively locked. Raises RuntimeError
        when every id is taken. A domain the user chose is claimed with :meth:`claim`."""
        ids = list(DOMAIN_RANGE)
        random.SystemRandom().shuffle(ids)
        for domain_id in ids:
            handle = cls._try(domain_id)
            if handle is not None:
                return cls(domain_id, handle)
        raise RuntimeError(f"no free ROS_DOMAIN_ID in "
                           f"{DOMAIN_RANGE.start}..{DOMAIN_RANGE.stop - 1} "
                           f"(lock files {LOCK_DIR}/hrsg-ros-domain-*.lock)")

    @classmethod
    def claim(cls, requested: int, *, share: bool) -> DomainLease | None:
        """The user's domain ``requested`` (0..232, else ValueError). ``share``: a shared lock if
        no exclusive holder, else no lock (never None). Not shared: the exclusive lock, or the
        lease of the ancestor process holding it (``inherited``); None while anyone else
        holds the lock."""
        cls._check_range(requested)
        if share:
            return cls(requested, cls._try(requested, shared=True), "shared")
        handle = cls._try(requested)
        if handle is not None:
            return cls(requested, handle)
        pid = cls.holder(requested)
        if pid is not None and pid in ancestors():
            return cls(requested, None, "inherited")
        return None

    def release(self) -> None:
        if self._handle is not None:
            try:
                if self.how == "leased":
                    self._handle.seek(0)
                    self._handle.truncate()
                fcntl.flock(self._handle.fileno(), fcntl.LOCK_UN)
            finally:
                self._handle.close()
                self._handle = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def ancestors(pid: int | None = None) -> list[int]:
    """``pid`` (default: this process) and its ancestors up to init, from /proc."""
    out = [os.getpid() if pid is None else pid]
    while out[-1] > 1 and len(out) < 256:
        try:
            stat = Path(f"/proc/{out[-1]}/stat").read_text()
        except OSError:
            break
        out.append(int(stat.rsplit(")", 1)[1].split()[1]))
    return out


class ManagedProcess:
    """One child process with a name, prefixed log lines and a tail of its output."""

    def __init__(self, name: str, argv: Sequence[str], env: Mapping[str, str],
                 echo: Callable[[str], None] | None = None, tail_lines: int = 40,
                 cwd: str | Path | None = None) -> None:
        self.name = name
        self.argv = list(argv)
        self.env = dict(env)
        self.cwd = cwd
        self.echo = echo if echo is not None else _print_line
        #: set by the session once the node answers (its signal handlers are installed)
        self.up = False
        self._tail: collections.deque[str] = collections.deque(maxlen=tail_lines)
        self._tail_lock = threading.Lock()
        self.popen: subprocess.Popen[str] | None = None
        self._reader: threading.Thread | None = None

    @property
    def pid(self) -> int | None:
        return self.popen.pid if self.popen is not None else None

    def start(self) -> None:
        """Start the child in a new session (own process group), output piped to the reader."""
        self.popen = subprocess.Popen(
            self.argv, env=self.env, cwd=self.cwd, stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1,
            errors="replace", start_new_session=True, preexec_fn=_die_with_parent(os.getpid()))
        self._reader = threading.Thread(target=self._read, name=f"log-{self.name}", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.popen is not None and self.popen.stdout is not None
        for line in self.popen.stdout:
            line = line.rstrip("\n")
            with self._tail_lock:
                self._tail.append(line)
            self.echo(f"[{self.name}] {line}")
        self.popen.stdout.close()

    def poll(self) -> int | None:
        """Exit status if the child has exited (negative: killed by that signal), else None."""
        return self.popen.poll() if self.popen is not None else None

    def tail(self, wait_s: float = 2.0) -> list[str]:
        """The child's last output lines (waits up to ``wait_s`` for the pipe to drain)."""
        if self._reader is not None and self.poll() is not None:
            self._reader.join(timeout=wait_s)
        with self._tail_lock:
            return list(self._tail)

    def cpu_s(self) -> float | None:
        """CPU time (user + system) the child has used so far, s (None if not running)."""
        if self.popen is None or self.popen.poll() is not None:
            return None
        try:
            fields = Path(f"/proc/{self.popen.pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            return None
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def send(self, sig: int) -> None:
        """Send ``sig`` to the child's process group (no-op once it has exited)."""
        if self.popen is None or self.popen.poll() is not None:
            return
        try:
            os.killpg(self.popen.pid, sig)
        except ProcessLookupError:
            pass

    def wait(self, timeout_s: float) -> int | None:
        if self.popen is None:
            return None
        try:
            return self.popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None


def stop_all(procs: Sequence[ManagedProcess], grace_s: float = 8.0, term_s: float = 3.0) -> None:
    """SIGINT to every child that is up (SIGTERM to the others), wait up to ``grace_s``; then
    SIGTERM, ``term_s``; then SIGKILL.

    Afterwards every child has been reaped. Signals go to a child's process group only while
    the child itself is alive (its pid, the group id, cannot have been reused then).
    """
    live = [p for p in procs if p.popen is not None]
    for p in live:
        p.send(signal.SIGINT if p.up else signal.SIGTERM)
    for sig, budget in ((signal.SIGTERM, grace_s), (signal.SIGKILL, term_s)):
        deadline = time.monotonic() + budget
        for p in live:
            p.wait(max(0.0, deadline - time.monotonic()))
        rest = [p for p in live if p.poll() is None]
        if not rest:
            break
        for p in rest:
            p.echo(f"[{p.name}] (no exit after {budget:.0f} s, sending {signal.Signals(sig).name})")
            p.send(sig)
    for p in live:
        p.wait(5.0)
        if p._reader is not None:
            p._reader.join(timeout=2.0)


def _print_line(line: str) -> None:
    print(line, file=sys.stderr, flush=True)
