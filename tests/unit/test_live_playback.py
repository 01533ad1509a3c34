"""``hrsg view``'s playback control core (hrsg_live.playback): pacing, pause, seek, speed, end."""
from __future__ import annotations

import pytest

from hrsg_live.playback import CLIENT_SPEED_RANGE, ENDED, PAUSED, PLAYING, Playback

S = 1_000_000_000


class Clock:
    """A steady clock the test advances by hand."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_messages_are_due_at_their_log_time_over_the_speed() -> None:
    clock = Clock()
    pb = Playback(10 * S, 20 * S, 2.0, clock=clock)
    assert pb.admit(10 * S) == 0.0
    assert pb.admit(12 * S) == pytest.approx(1.0)       # 2 s of bag at 2x
    clock.t += 1.0
    assert pb.admit(12 * S) == 0.0
    assert pb.state().current_ns == 12 * S and pb.state().status == PLAYING


def test_a_pause_holds_the_position_and_a_resume_re_anchors() -> None:
    clock = Clock()
    pb = Playback(0, 100 * S, 1.0, clock=clock)
    clock.t += 5.0
    assert pb.admit(5 * S) == 0.0
    st = pb.request(False, 1.0, None)
    assert (st.status, st.current_ns, st.did_seek) == (PAUSED, 5 * S, False)
    clock.t += 30.0                                      # paused for 30 s
    assert pb.admit(6 * S) is None
    st = pb.request(True, 1.0, None)
    assert (st.status, st.current_ns) == (PLAYING, 5 * S)
    assert pb.admit(6 * S) == pytest.approx(1.0)         # 1 s after the resume, not at once


def test_a_seek_is_clamped_pending_until_taken_and_restarts_the_pacing() -> None:
    clock = Clock()
    pb = Playback(0, 100 * S, 1.0, clock=clock)
    clock.t += 50.0
    assert pb.admit(50 * S) == 0.0
    st = pb.request(True, 1.0, 20 * S)
    assert (st.status, st.current_ns, st.did_seek) == (PLAYING, 20 * S, True)
    assert pb.seek_pending() and pb.admit(20 * S) is None    # the player restarts first
    assert pb.take_seek() == 20 * S and pb.take_seek() is None
    assert pb.admit(20 * S) == 0.0 and pb.admit(21 * S) == pytest.approx(1.0)
    assert pb.request(True, 1.0, -5 * S).current_ns == 0
    assert pb.request(True, 1.0, 500 * S).current_ns == 100 * S
    assert (pb.requests, pb.seeks) == (3, 3)


def test_the_speed_is_clamped_and_a_nonsense_speed_keeps_the_current_one() -> None:
    pb = Playback(0, S, 5.0, clock=Clock())
    lo, hi = CLIENT_SPEED_RANGE
    assert pb.request(True, 1e6, None).speed == hi
    assert pb.request(True, 1e-9, None).speed == lo
    assert pb.request(True, 3.0, None).speed == 3.0
    for bad in (0.0, -2.0, float("nan"), float("inf")):
        assert pb.request(True, bad, None).speed == 3.0


def test_the_end_stays_ended_until_a_seek() -> None:
    pb = Playback(0, 10 * S, 1.0, clock=Clock())
    assert pb.end().status == ENDED
    assert pb.request(True, 1.0, None).status == ENDED        # play at the end: nothing to play
    st = pb.request(True, 1.0, 2 * S)
    assert (st.status, st.current_ns) == (PLAYING, 2 * S)
    pb.request(False, 1.0, 3 * S)
    assert pb.end().status == PAUSED            # a seek came in before the end was noticed


def test_a_bad_range_or_speed_is_refused() -> None:
    for args in ((10, 5, 1.0), (0, 5, 0.0), (0, 5, float("nan"))):
        with pytest.raises(ValueError):
            Playback(*args)
