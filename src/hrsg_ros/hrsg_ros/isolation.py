"""One run, one identity on its ROS domain: the domain claim and the run namespace.

:func:`claim_domain` is how ``hrsg run``, ``hrsg replay`` and ``hrsg gateway`` take a domain,
before any process starts:

* no domain given: a free one in 1..101 (:meth:`DomainLease.acquire`, exclusive lock);
* the user's domain (``--domain-id`` / ``$ROS_DOMAIN_ID``), not shared: its exclusive lock
  must be free or held by an ancestor process (which handed the domain down), and, unless
  inherited, no node named ``hrsg_*`` may be discovered on it within :data:`PROBE_S`;
  otherwise :class:`DomainInUse` (a ConfigError: one line, exit 2) naming the domain and the
  way out;
* ``share=True``: any domain; the run gets its own namespace ``/hrsg_run_<id>``.

:class:`RunNamespace` is what the session applies to every process of a run that shares its
domain: ``--ros-args -r __ns:=/hrsg_run_<id>`` (node-private names: lifecycle, start and
parameter services) plus one remap per absolute topic of :mod:`hrsg_core.names`
(``/hrsg/measurement:=/hrsg_run_<id>/hrsg/measurement``, ``/clock``, ``/diagnostics``, ...).
The session also gives every process copies of its ``--params-file`` files with the node keys
in the namespace (:meth:`RunNamespace.params_key`). Messages and the names in the code stay as
they are; a plain run keeps the plain names and its files.
"""
from __future__ import annotations

import time
import uuid
from dataclasses import dataclass

from hrsg_core import names
from hrsg_core.config import ConfigError
from hrsg_ros.procs import DomainLease

#: Prefix of the namespace of a run that shares its domain.
RUN_NAMESPACE_PREFIX = "/hrsg_run_"
#: Seconds the live-graph probe listens: above Fast DDS' 3 s participant announcement period
#: (a live participant answers a new one at once or at its next announcement).
PROBE_S = 3.5
#: Node name of the probe (not counted as a live graph).
PROBE_NODE = "hrsg_domain_probe"
#: The option that lets a run share its domain (named in :class:`DomainInUse`).
SHARE_OPTION = "--share-domain"


def absolute_topics() -> tuple[str, ...]:
    """Every absolute topic of the graph (``TOPIC_*`` of :mod:`hrsg_core.names`)."""
    return tuple(sorted({v for k, v in vars(names).items()
                         if k.startswith("TOPIC_") and isinstance(v, str)}))


@dataclass(frozen=True)
class RunNamespace:
    """The namespace of a run: ``""`` = the plain names, else ``/hrsg_run_<hex>``."""

    namespace: str = ""

    @classmethod
    def new(cls) -> RunNamespace:
        """A fresh namespace ``/hrsg_run_<12 hex digits>``."""
        return cls(RUN_NAMESPACE_PREFIX + uuid.uuid4().hex[:12])

    def ros_args(self) -> list[str]:
        """The ROS arguments giving a process this namespace ([] for the plain names)."""
        if not self.namespace:
            return []
        args = ["--ros-args", "-r", f"__ns:={self.namespace}"]
        for topic in absolute_topics():
            args += ["-r", f"{topic}:={self.resolve(topic)}"]
        return args

    def resolve(self, name: str) -> str:
        """Where the absolute ``name`` (topic or ``/<node>/<service>``) lives in this run."""
        return self.namespace + name if self.namespace else name

    def params_key(self, key: str) -> str:
        """The node key of a ros__parameters file for this run: ``hrsg_pinn`` ->
        ``/hrsg_run_<id>/hrsg_pinn`` (a plain key names a node in ``/``); ``/**...`` as is."""
        if not self.namespace or key.startswith("/**"):
            return key
        return self.resolve(key if key.startswith("/") else "/" + key)


class DomainInUse(ConfigError):
    """The user's domain is in use by another hrsg run or graph; the run starts nothing."""

    def __init__(self, domain_id: int, why: str, share_option: str | None = SHARE_OPTION) -> None:
        beside = (f" or add {share_option} to run beside it in a namespace of its own"
                  if share_option else "")
        super().__init__("ROS_DOMAIN_ID", str(domain_id),
                         f"{why}; run on another domain (--domain-id N, or leave "
                         f"ROS_DOMAIN_ID unset for a free one){beside}")


def live_hrsg_nodes(domain_id: int, window_s: float = PROBE_S) -> list[str]:
    """Nodes named ``hrsg_*`` discovered on ``domain_id`` within ``window_s`` (stops at the
    first), as ``namespace/name``, sorted; the probe's own node excluded."""
    import rclpy  # lazy: rclpy
    from rclpy.context import Context  # lazy: rclpy
    from rclpy.signals import SignalHandlerOptions  # lazy: rclpy

    context = Context()
    rclpy.init(context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node(PROBE_NODE, context=context)
        try:
            deadline = time.monotonic() + window_s
            while True:
                found = sorted(f"{ns.rstrip('/')}/{name}"
                               for name, ns in node.get_node_names_and_namespaces()
                               if name.startswith("hrsg_") and name != PROBE_NODE)
                if found or time.monotonic() > deadline:
                    return found
                time.sleep(0.05)
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


@dataclass
class DomainClaim:
    """A run's domain, how it was claimed, and its namespace; release when the run ends."""

    domain_id: int
    namespace: RunNamespace
    lease: DomainLease

    def describe(self) -> str:
        """``ROS_DOMAIN_ID=N`` plus the namespace of a shared run (for the start line)."""
        ns = f", namespace {self.namespace.namespace}" if self.namespace.namespace else ""
        return f"ROS_DOMAIN_ID={self.domain_id}{ns}"

    def release(self) -> None:
        self.lease.release()

    def __enter__(self) -> DomainClaim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def claim_domain(requested: int | None, share: bool = False, probe_s: float = PROBE_S,
                 share_option: str | None = SHARE_OPTION) -> DomainClaim:
    """The run's domain (module docstring). Raises :class:`DomainInUse` (naming
    ``share_option`` as a way out; None: a command that never shares); ValueError for a
    domain outside 0..232; RuntimeError when no free domain is left."""
    namespace = RunNamespace.new() if share else RunNamespace()
    if requested is None:
        lease = DomainLease.acquire()
        return DomainClaim(lease.domain_id, namespace, lease)
    claimed = DomainLease.claim(requested, share=share)
    if claimed is None:
        pid = DomainLease.holder(requested)
        raise DomainInUse(requested, "another hrsg run holds it (lock "
                          f"{DomainLease.lock_path(requested)}"
                          + (f", pid {pid})" if pid is not None else ")"), share_option)
    if not share and claimed.how == "leased":
        try:
            live = live_hrsg_nodes(requested, probe_s)
        except BaseException:
            claimed.release()
            raise
        if live:
            claimed.release()
            shown = ", ".join(live[:4]) + (", ..." if len(live) > 4 else "")
            raise DomainInUse(requested, f"an hrsg graph is live on it (discovered {shown})",
                              share_option)
    return DomainClaim(requested, namespace, claimed)
