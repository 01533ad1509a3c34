"""The Dask engine: an embedded LocalCluster on 127.0.0.1, or an existing scheduler.

:class:`Engine` (a context manager) starts, by default, a ``distributed.LocalCluster`` of
``workers`` processes (default: the CPU count), one thread each, every socket bound to
127.0.0.1 on a free port (the scheduler's HTTP endpoint too; no worker dashboards); with
``scheduler="tcp://HOST:8786"`` it connects to a running cluster instead (workers started with
``dask worker``, or dask-jobqueue: docs/scaling.md) and leaves it running on exit.

:meth:`Engine.map_unordered` submits ``fn(item)`` per item and yields ``(item, result, error)``
as tasks finish, ``error`` None or one line. A task whose worker dies is rescheduled by the
scheduler on another worker (the item is lost only after it killed
``distributed.scheduler.allowed-failures`` workers, then it comes back with a ``KilledWorker``
error); an exception raised by ``fn`` itself comes back as its error, never retried.
"""
from __future__ import annotations

import logging
import os
import socket
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from hrsg_core.config import ConfigError

T = TypeVar("T")
LOCALHOST = "127.0.0.1"
MAX_LOCAL_WORKERS = 64


def default_workers() -> int:
    """Local workers when none is asked for: one per CPU."""
    return max(1, os.cpu_count() or 1)


#: Seconds :func:`check_scheduler_reachable` waits for the scheduler's port.
REACH_TIMEOUT_S = 5.0


def check_scheduler(address: str | None) -> None:
    """ConfigError unless ``address`` is None or ``tcp://HOST:PORT`` / ``tls://HOST:PORT``
    (port 1..65535; ``tls://`` only with Dask's TLS settings: :func:`tls_security`)."""
    if address is None:
        return
    scheme, sep, rest = address.partition("://")
    host, colon, port = rest.rpartition(":")
    if (not sep or scheme not in ("tcp", "tls") or not colon or not host or not port.isdigit()
            or not 1 <= int(port) <= 65535):
        raise ConfigError("--scheduler", address, "must be tcp://HOST:PORT with a port in "
                          "1..65535 (e.g. tcp://head:8786)")
    if scheme == "tls":
        tls_security(address)


def tls_security(address: str) -> Any:
    """The ``distributed.Security`` of a ``tls://`` scheduler from Dask's configuration
    (``distributed.comm.tls.ca-file``, ``.client.cert``, ``.client.key``, e.g. the
    ``DASK_DISTRIBUTED__COMM__TLS__CA_FILE`` environment variables); ConfigError without them."""
    from distributed.security import Security  # lazy: dask

    sec = Security()
    if not (getattr(sec, "tls_ca_file", None) and getattr(sec, "tls_client_cert", None)):
        raise ConfigError("--scheduler", address, "tls:// needs Dask's TLS settings: "
                          "distributed.comm.tls.ca-file and .client.cert (+ .client.key), e.g. "
                          "DASK_DISTRIBUTED__COMM__TLS__CA_FILE / __CLIENT__CERT / __CLIENT__KEY")
    return sec


def check_scheduler_reachable(address: str | None, timeout_s: float = REACH_TIMEOUT_S) -> None:
    """ConfigError unless something accepts a TCP connection at the scheduler's HOST:PORT
    within ``timeout_s`` (None: the embedded cluster, nothing to check)."""
    if address is None:
        return
    check_scheduler(address)
    host, _, port = address.partition("://")[2].rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise ConfigError("--scheduler", address, f"no Dask scheduler reachable ({why}): start "
                          "one (dask scheduler --port PORT) or leave --scheduler out for the "
                          "embedded cluster") from None


class Engine:
    """A Dask client over a local or remote cluster (module docstring)."""

    def __init__(self, scheduler: str | None = None, workers: int | None = None, *,
                 memory_limit: str | int = "auto") -> None:
        check_scheduler(scheduler)
        if workers is not None and not 1 <= workers <= MAX_LOCAL_WORKERS:
            raise ConfigError("--workers", str(workers), f"must be in [1, {MAX_LOCAL_WORKERS}]")
        if scheduler is not None and workers is not None:
            raise ConfigError("--workers", str(workers),
                              "applies to the embedded cluster only (not with --scheduler)")
        self.scheduler = scheduler
        self.workers = workers if workers is not None else default_workers()
        self.memory_limit = memory_limit
        self.cluster: Any = None
        self.client: Any = None

    def __enter__(self) -> Engine:
        from distributed import Client, LocalCluster  # lazy: dask

        if self.scheduler is None:
            self.cluster = LocalCluster(
                n_workers=self.workers, threads_per_worker=1, processes=True, host=LOCALHOST,
                scheduler_port=0, dashboard_address=f"{LOCALHOST}:0",
                silence_logs=logging.ERROR, memory_limit=self.memory_limit,
                worker_dashboard_address=None)
            self.client = Client(self.cluster)
        else:
            sec = (tls_security(self.scheduler) if self.scheduler.startswith("tls://")
                   else None)
            try:
                self.client = Client(self.scheduler, timeout="20s", security=sec)
            except (OSError, TimeoutError) as exc:
                raise ConfigError("--scheduler", self.scheduler, "no Dask scheduler answered "
                                  f"({' '.join(str(exc).split())[:200]})") from None
        return self

    def __exit__(self, *exc: object) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.client = self.cluster = None

    @property
    def description(self) -> str:
        if self.scheduler is not None:
            return f"Dask scheduler {self.scheduler} ({self.n_workers()} workers)"
        return f"embedded Dask LocalCluster on {LOCALHOST}, {self.workers} processes x 1 thread"

    def n_workers(self) -> int:
        return len(self.client.scheduler_info(n_workers=-1)["workers"]) if self.client else 0

    def worker_pids(self) -> dict[str, int]:
        """Worker address -> its process id (for the measurements and the worker-kill test)."""
        return dict(self.client.run(os.getpid))

    def map_unordered(self, fn: Callable[[T], Any], items: Sequence[T], *,
                      prefix: str = "hrsg") -> Iterator[tuple[T, Any, str | None]]:
        """Run ``fn`` over ``items`` on the cluster; yield ``(item, result, error)`` as done."""
        from distributed import as_completed  # lazy: dask

        if self.client is None:
            raise RuntimeError("Engine used outside its with-block")
        futures = {}
        for i, item in enumerate(items):
            fut = self.client.submit(fn, item, key=f"{prefix}-{i}-{id(items):x}", pure=False)
            futures[fut.key] = (fut, item)
        for fut in as_completed([f for f, _ in futures.values()]):
            item = futures.pop(fut.key)[1]
            if fut.status == "error":
                exc = fut.exception()
                yield item, None, " ".join(f"{type(exc).__name__}: {exc}".split())
            else:
                yield item, fut.result(), None
            fut.release()


def batches(items: Sequence[T], size: int) -> list[list[T]]:
    """``items`` cut into consecutive lists of at most ``size``."""
    return [list(items[i:i + size]) for i in range(0, len(items), max(1, size))]


def auto_batch_size(n_runs: int, workers: int, *, tasks_per_worker: int = 8,
                    most: int = 20) -> int:
    """Runs per task: about ``tasks_per_worker`` tasks per worker, 1 .. ``most`` runs each."""
    return max(1, min(most, -(-n_runs // max(1, workers * tasks_per_worker))))
