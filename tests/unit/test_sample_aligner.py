"""hrsg_ros.lockstep.SampleAligner: inputs lined up by sample index (lockstep, in order;
realtime, the newest), a lag-1 input with its first() stand-in, a sample not handled waits."""
from __future__ import annotations

from typing import Any

import pytest

from hrsg_core import names
from hrsg_ros.lockstep import SampleAligner


def _aligner(mode: str, handled: bool = True) -> tuple[SampleAligner, list[tuple[int, dict]]]:
    seen: list[tuple[int, dict[str, Any]]] = []

    def on_sample(k: int, items: dict[str, Any]) -> bool:
        seen.append((k, dict(items)))
        return handled

    al = SampleAligner(mode, 8, on_sample, trigger="meas")
    al.add("meas")
    al.add("phi", lag=1, first=lambda: -1.0)
    return al, seen


def test_lockstep_hands_over_in_order_whatever_the_arrival_order() -> None:
    al, seen = _aligner(names.LOCKSTEP)
    al.put("meas", 1, "m1")             # sample 1 also needs phi of sample 0
    al.put("meas", 0, "m0")             # sample 0: phi from first()
    assert seen == [(0, {"meas": "m0", "phi": -1.0})] and al.next == 1
    al.put("phi", 0, 0.5)
    assert seen[-1] == (1, {"meas": "m1", "phi": 0.5}) and al.next == 2
    al.put("meas", 0, "late")           # an item of a handled sample is dropped
    assert len(seen) == 2


def test_a_sample_not_handled_is_not_passed() -> None:
    al, seen = _aligner(names.LOCKSTEP, handled=False)
    al.put("meas", 0, "m0")
    al.put("meas", 1, "m1")
    al.put("phi", 0, 0.5)
    assert [k for k, _ in seen] == [0] and al.next == 0


def test_realtime_takes_the_newest_trigger_and_the_newest_lagged_input() -> None:
    al, seen = _aligner(names.REALTIME)
    al.put("phi", 3, 0.3)
    al.put("meas", 5, "m5")
    assert seen == [(5, {"meas": "m5", "phi": 0.3})] and al.next == 6
    al.put("meas", 4, "m4")             # older than next: not handed over
    assert len(seen) == 1


def test_bad_lag_or_mode_is_refused() -> None:
    with pytest.raises(ValueError, match="lag 2"):
        _aligner(names.LOCKSTEP)[0].add("x", lag=2)
    with pytest.raises(ValueError, match="realtime"):
        _aligner(names.LOCKSTEP)[0].add("x", realtime="later")
    with pytest.raises(ValueError, match="timing mode"):
        SampleAligner("fast", 8, lambda k, items: True, trigger="meas")
