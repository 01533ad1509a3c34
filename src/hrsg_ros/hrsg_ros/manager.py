"""The lifecycle manager side: ChangeState/GetState clients and a non-blocking bring-up.

As nav2's lifecycle_manager: each managed node is driven through its transitions over
``<node>/change_state`` and ``<node>/get_state`` (lifecycle_msgs; relative names, resolved in
the manager node's namespace, which is the run's). :class:`Bringup` steps
one node through a list of transitions without blocking the caller's spin loop; a lost reply
is recovered by asking the node's state again (so a transition is never sent twice), and a
refused transition raises :class:`TransitionFailure` naming the node and the transition.
"""
from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState

#: transition -> (lifecycle_msgs id, state it starts from, state it ends in)
TRANSITIONS: dict[str, tuple[int, str, str]] = {
    "configure": (Transition.TRANSITION_CONFIGURE, "unconfigured", "inactive"),
    "activate": (Transition.TRANSITION_ACTIVATE, "inactive", "active"),
    "deactivate": (Transition.TRANSITION_DEACTIVATE, "active", "inactive"),
    "cleanup": (Transition.TRANSITION_CLEANUP, "inactive", "unconfigured"),
}
#: Seconds after which an unanswered request is followed by a fresh GetState.
RETRY_S = 2.0


class TransitionFailure(RuntimeError):
    """A node refused or failed a lifecycle transition."""

    def __init__(self, node: str, transition: str, state: str) -> None:
        self.node = node
        self.transition = transition
        self.state = state
        super().__init__(f"node {node} failed the lifecycle transition {transition} "
                         f"(now {state})")


class LifecycleClient:
    """GetState and ChangeState clients of the managed node ``target``, on ``node``."""

    def __init__(self, node: Any, target: str) -> None:
        self.target = target
        self._get = node.create_client(GetState, f"{target}/get_state")
        self._change = node.create_client(ChangeState, f"{target}/change_state")

    def ready(self) -> bool:
        """True once both services are discovered (the node process is up)."""
        return bool(self._get.service_is_ready() and self._change.service_is_ready())

    def get_state(self) -> Any:
        """A future of GetState.Response."""
        return self._get.call_async(GetState.Request())

    def destroy(self, node: Any) -> None:
        """Destroy both clients (created on ``node``)."""
        node.destroy_client(self._get)
        node.destroy_client(self._change)

    def change_state(self, transition: str) -> Any:
        """A future of ChangeState.Response for ``transition`` (a key of TRANSITIONS)."""
        request = ChangeState.Request()
        request.transition.id = TRANSITIONS[transition][0]
        return self._change.call_async(request)


class Bringup:
    """Drives one node through ``transitions`` in order; :meth:`step` from the spin loop."""

    def __init__(self, client: LifecycleClient, transitions: Sequence[str]) -> None:
        self.client = client
        self._todo = list(transitions)
        self._future: Any = None
        self._kind = ""
        self._sent = 0.0
        #: the node's last known lifecycle state ("" before the first answer)
        self.state = ""

    @property
    def done(self) -> bool:
        return not self._todo

    def waiting_for(self) -> str:
        """What the bring-up waits for (for timeout messages)."""
        if self.done:
            return "done"
        if not self.state:
            return f"{self.client.target}: lifecycle service not available (process starting)"
        return f"{self.client.target}: {self._todo[0]} pending (state {self.state})"

    def step(self) -> bool:
        """Advance without blocking; True when every transition is done. Raises
        :class:`TransitionFailure`."""
        if self.done:
            return True
        now = time.monotonic()
        if self._future is not None:
            if not self._future.done():
                if now - self._sent < RETRY_S:
                    return False
                self._future = None  # reply lost: ask for the state again
            else:
                future, self._future = self._future, None
                self._on_reply(future.result())
                return self.done
        if not self.client.ready():
            return False
        self._future, self._kind, self._sent = self.client.get_state(), "get", now
        return False

    def _on_reply(self, reply: Any) -> None:
        transition = self._todo[0]
        _, start, goal = TRANSITIONS[transition]
        if self._kind == "change":
            if not reply.success:
                raise TransitionFailure(self.client.target, transition, start)
            self.state = goal
            self._todo.pop(0)
            return
        self.state = str(reply.current_state.label)
        if self.state == goal:
            self._todo.pop(0)
        elif self.state == start:
            self._future, self._kind = self.client.change_state(transition), "change"
            self._sent = time.monotonic()
        elif self.state not in ("configuring", "activating", "deactivating", "cleaningup"):
            raise TransitionFailure(self.client.target, transition, self.state)


def drive(node: Any, executor: Any, target: str,
          transitions: Sequence[str] = ("configure", "activate"), timeout_s: float = 60.0) -> None:
    """Blocking: drive ``target`` through ``transitions`` from ``node``, spinning ``executor``.

    Raises :class:`TransitionFailure`, or TimeoutError after ``timeout_s``.
    """
    client = LifecycleClient(node, target)
    bringup = Bringup(client, transitions)
    deadline = time.monotonic() + timeout_s
    try:
        while not bringup.step():
            if time.monotonic() > deadline:
                raise TimeoutError(f"{bringup.waiting_for()} after {timeout_s:g} s")
            executor.spin_once(timeout_sec=0.05)
    finally:
        client.destroy(node)
