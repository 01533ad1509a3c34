"""Active-mode handover to the DCS valve block (no I/O): when to write RemoteOut and beat.

Per gateway cycle :meth:`Handover.cycle` gets what the gateway knows now and returns whether to
write ``RemoteOut`` (and which value) and increment ``Heartbeat``. The gateway never writes the
block mode: the operator owns it through ``RemotePermissive``; the DCS sheds to its PID when
the heartbeat stops (docs/dcs.md, handover sequence).

* Blocked (no write, no beat) unless: the permissive is read as on from a fresh Good value, every
  measurement is valid, no node reports ERROR, the controller's newest command is finite and
  younger than ``command_timeout_s``, and the block output can be read back. Every blocked
  cycle leaves REMOTE; the next entry starts again from the read-back.
* Entry (bumpless): the written value starts from the block's current output (read back) and
  moves toward the controller's command at the valve rate limit per cycle, then follows it
  (still rate-limited, like the valve).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

OFF = "off"
ENTERING = "entering"
FOLLOWING = "following"


@dataclass(frozen=True)
class HandoverInputs:
    """What the gateway knows at one cycle (units kg/s, s)."""

    permissive: bool            # fresh Good read of RemotePermissive is True
    readback_kg_s: float        # block output (valve command tag), NaN if invalid
    command_kg_s: float         # newest controller command, NaN if none
    command_age_s: float        # its age, inf if none
    inputs_valid: bool          # every measurement tag valid this cycle
    error: bool                 # some node reports ERROR on /diagnostics (or controller inactive)


@dataclass(frozen=True)
class Decision:
    """Write ``remote_out_kg_s`` and beat (not None), or not; ``reason`` when blocked."""

    remote_out_kg_s: float | None
    state: str
    reason: str = ""


class Handover:
    """The state machine of the module docstring."""

    def __init__(self, rate_limit_kg_s2: float, dt_s: float, u_max_kg_s: float,
                 command_timeout_s: float) -> None:
        self.step_kg_s = rate_limit_kg_s2 * dt_s
        self.u_max_kg_s = u_max_kg_s
        self.command_timeout_s = command_timeout_s
        self.state = OFF
        self._u = math.nan
        self.blocked: dict[str, int] = {}

    def _block(self, reason: str) -> Decision:
        self.state = OFF
        self._u = math.nan
        self.blocked[reason] = self.blocked.get(reason, 0) + 1
        return Decision(None, OFF, reason)

    def cycle(self, x: HandoverInputs) -> Decision:
        """One gateway cycle (module docstring)."""
        if not x.permissive:
            return self._block("no_permissive")
        if not x.inputs_valid:
            return self._block("invalid_inputs")
        if x.error:
            return self._block("error")
        if not (math.isfinite(x.command_kg_s) and x.command_age_s <= self.command_timeout_s):
            return self._block("no_fresh_command")
        if self.state == OFF:
            if not math.isfinite(x.readback_kg_s):
                return self._block("no_readback")
            self._u = x.readback_kg_s
            self.state = ENTERING
        target = min(max(x.command_kg_s, 0.0), self.u_max_kg_s)
        u = min(max(target, self._u - self.step_kg_s), self._u + self.step_kg_s)
        if abs(u - target) <= 1e-9 * max(1.0, self.u_max_kg_s):
            u = target
            self.state = FOLLOWING
        self._u = u
        return Decision(u, self.state)
