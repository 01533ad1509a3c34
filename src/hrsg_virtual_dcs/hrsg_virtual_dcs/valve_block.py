"""The virtual DCS's spray valve block: remote cascade / remote output with shed (no I/O).

Modelled on FOUNDATION Fieldbus RCas/ROut with SHED_RCAS and on ABB 800xA's link time-out
(docs/dcs.md, shed table). Per DCS cycle :meth:`ValveBlock.update` decides the mode:

* REMOTE while the operator's permissive is on, the gateway's heartbeat has changed within
  ``shed_timeout_s`` (DCS clock) AND a heartbeat change was seen after the permissive went on,
  and the remote output is a finite number;
* otherwise LOCAL (the DCS's own PID). A REMOTE -> LOCAL transition is a *shed*, recorded with
  its reason (``permissive_off``, ``heartbeat_timeout``, ``bad_remote_out``) and the output step.

The block output is the remote output (clamped to [0, u_max]) in REMOTE, else the PID's. The DCS
keeps its PID tracking the block output while REMOTE (back-calculation,
:meth:`hrsg_virtual_dcs.dcs.VirtualDcs.step`), so a shed is bumpless.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

LOCAL = "LOCAL"
REMOTE = "REMOTE"


@dataclass(frozen=True)
class Shed:
    """One REMOTE -> LOCAL transition: DCS time, reason, block output before and after (kg/s)."""

    t_s: float
    reason: str
    out_before_kg_s: float
    out_after_kg_s: float


@dataclass
class ValveBlock:
    """RCas/ROut block state. Times are seconds on the DCS's own clock."""

    shed_timeout_s: float
    u_max_kg_s: float
    mode: str = LOCAL
    out_kg_s: float = 0.0
    sheds: list[Shed] = field(default_factory=list)
    entries: list[float] = field(default_factory=list)    # DCS times of LOCAL -> REMOTE
    _last_beat: int | None = None
    _last_beat_change_s: float = -math.inf
    _permissive: bool = False
    _beat_since_permissive: bool = False

    def update(self, now_s: float, permissive: bool, heartbeat: int, remote_out_kg_s: float,
               pid_out_kg_s: float) -> float:
        """One cycle: mode from permissive and heartbeat, then the block output (kg/s)."""
        if permissive and not self._permissive:
            self._beat_since_permissive = False
        self._permissive = permissive
        if self._last_beat is None or heartbeat != self._last_beat:
            if self._last_beat is not None:
                self._last_beat_change_s = now_s
                if permissive:
                    self._beat_since_permissive = True
            self._last_beat = heartbeat
        alive = now_s - self._last_beat_change_s <= self.shed_timeout_s
        good_out = math.isfinite(remote_out_kg_s)
        remote = permissive and alive and self._beat_since_permissive and good_out
        before = self.out_kg_s
        if remote:
            if self.mode != REMOTE:
                self.entries.append(now_s)
            self.mode = REMOTE
            self.out_kg_s = min(max(remote_out_kg_s, 0.0), self.u_max_kg_s)
            return self.out_kg_s
        self.out_kg_s = min(max(pid_out_kg_s, 0.0), self.u_max_kg_s)
        if self.mode == REMOTE:
            reason = ("permissive_off" if not permissive else
                      "heartbeat_timeout" if not alive else "bad_remote_out")
            self.sheds.append(Shed(now_s, reason, before, self.out_kg_s))
            self._beat_since_permissive = False
        self.mode = LOCAL
        return self.out_kg_s
