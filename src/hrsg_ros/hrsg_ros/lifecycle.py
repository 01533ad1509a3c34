"""The node base class of the graph: a managed lifecycle node (``rclpy.lifecycle``).

Transitions (driven by the session's lifecycle manager over ``lifecycle_msgs`` ChangeState;
every node answers GetState):

* ``configure``: :meth:`ShellNode.configure` declares and checks the parameters (with their
  ranges), builds the core and creates publishers, subscriptions, timers and services. A
  :class:`~hrsg_core.config.ConfigError` fails the transition with its one-line message
  (``configuration error: ...``, logged and kept in :attr:`ShellNode.failure`); any other
  exception fails it with ``<type>: <message>``. Either way nothing created stays behind.
* ``activate``: the lifecycle publishers start publishing, then :meth:`ShellNode.activate`.
* ``deactivate``: :meth:`ShellNode.deactivate`, then the lifecycle publishers stop publishing.
* ``cleanup``: :meth:`ShellNode.release`, then every entity created by ``configure`` is
  destroyed; ``shutdown`` (from any state) deactivates and cleans up first.
"""
from __future__ import annotations

from typing import Any

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.lifecycle.publisher import LifecyclePublisher

from hrsg_core import names
from hrsg_core.config import ConfigError

_KINDS = ("publishers", "subscriptions", "timers", "services", "clients")


class ShellNode(LifecycleNode):
    """What every node shares; a subclass shows only its wiring (:meth:`configure`)."""

    #: seconds of callbacks the process entry serves after SIGINT/SIGTERM, before shutdown
    drain_s = 0.0

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        #: why the last configure failed (None after a successful one)
        self.failure: str | None = None
        self._active = False
        self._configured = False
        self._baseline: dict[str, set[int]] = self._entities()

    # --- what a node implements ------------------------------------------------------------
    def configure(self) -> None:
        """Read and check the parameters, build the core, create the entities."""
        raise NotImplementedError

    def activate(self) -> None:
        """Called once the node is active (its lifecycle publishers enabled)."""

    def deactivate(self) -> None:
        """Called before the lifecycle publishers are disabled."""

    def release(self) -> None:
        """Release what :meth:`configure` built beyond ROS entities (called on cleanup)."""

    def handling_time_s(self, mode: str, t_s: float) -> float:
        """When an input of sample time ``t_s`` (s) is handled, s: ``t_s`` in lockstep (the
        harness's time base); in realtime the node clock, never earlier than ``t_s``: on sim
        time the clock reads 0 until the node's first /clock, which can come after the first
        sample (another topic), and no sample is handled before its own time."""
        if mode == names.LOCKSTEP:
            return t_s
        return max(self.get_clock().now().nanoseconds * 1e-9, t_s)

    @property
    def is_active(self) -> bool:
        """True in the lifecycle state ``active``."""
        return self._active

    # --- transitions -----------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Configure: parameters, core, entities (module docstring)."""
        self.failure = None
        self._baseline = self._entities()
        try:
            self.configure()
        except ConfigError as exc:
            self.failure = f"configuration error: {exc}"
        except Exception as exc:  # any failure of a core: reported by the manager, by name
            self.failure = f"{type(exc).__name__}: {exc}"
        if self.failure is not None:
            self.get_logger().error(self.failure)
            self._destroy_created()
            return TransitionCallbackReturn.FAILURE
        self._configured = True
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the lifecycle publishers, then :meth:`activate`."""
        ret = super().on_activate(state)
        if ret == TransitionCallbackReturn.SUCCESS:
            self._active = True
            self.activate()
        return ret

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """:meth:`deactivate`, then disable the lifecycle publishers."""
        self.deactivate()
        self._active = False
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """:meth:`release`, then destroy every entity of :meth:`configure`."""
        self._release()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Deactivate and clean up as needed, from any primary state; a failure is logged and
        kept in :attr:`failure`."""
        try:
            if self._active:
                self.deactivate()
                self._active = False
            self._release()
        except Exception as exc:  # reported: the process exits non-zero
            self.failure = f"{type(exc).__name__}: {exc}"
            self.get_logger().error(f"shutdown failed: {self.failure}")
            return TransitionCallbackReturn.FAILURE
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """After an exception in a transition: drop everything, back to ``unconfigured``."""
        self._active = False
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def finalize(self) -> bool:
        """The ``shutdown`` transition unless the node is finalized already (process exit);
        False if it failed."""
        if self._state_machine.current_state[1] not in ("unconfigured", "inactive", "active"):
            return True
        return bool(self.trigger_shutdown() == TransitionCallbackReturn.SUCCESS)

    # --- entity bookkeeping ----------------------------------------------------------------
    def _release(self) -> None:
        if self._configured:
            self._configured = False
            try:
                self.release()
            finally:
                self._destroy_created()

    def _entities(self) -> dict[str, set[int]]:
        return {kind: {id(e) for e in getattr(self, kind)} for kind in _KINDS}

    def _destroy_created(self) -> None:
        """Destroy the entities created since the last configure began."""
        for kind in _KINDS:
            for entity in [e for e in getattr(self, kind) if id(e) not in self._baseline[kind]]:
                if isinstance(entity, LifecyclePublisher):
                    self.destroy_lifecycle_publisher(entity)
                else:
                    getattr(self, "destroy_" + kind[:-1])(entity)
