"""ArrivalClock: stale samples of a backlog against a source clock that moved."""

from __future__ import annotations

import math

import pytest
from isp_ros_common.arrival import ArrivalClock, CommandEcho, StreamCount

DT = 1e-3


def test_on_time_backlog_and_rebase() -> None:
    c = ArrivalClock(DT)
    late_s = 2 * DT
    t0 = 100.0  # the receiver's clock is offset from the stamps
    # on time, with a little jitter
    for k in range(50):
        assert c.lateness(k * DT, t0 + k * DT + 3e-4 * (k % 3), late_s) < 1e-3
    # a 30 ms freeze of the receiver: samples 50..79 are processed in a burst at 80 ms
    lates, spaced = [], []
    for k in range(50, 80):
        lates.append(c.lateness(k * DT, t0 + 0.080 + (k - 50) * 1e-4, late_s))
        spaced.append(c.last_spaced)
    assert lates[0] > 0.029 and all(x > late_s for x in lates[:25])  # stale
    # the first after the freeze came on its own; the rest were queued behind it
    assert spaced[0] and not any(spaced[1:])
    assert c.lateness(80 * DT, t0 + 0.0805, late_s) < late_s  # caught up: on time again
    # the source pauses its clock by 20 ms: samples come at the normal spacing, all late
    got = []
    for k in range(81, 95):
        got.append(c.lateness(k * DT, t0 + 0.020 + (k + 1) * DT, late_s))
        assert c.last_spaced  # late, but each the newest there is (its command goes out)
    assert got[0] > late_s
    assert all(x == 0.0 or x < late_s for x in got[5:])  # re-based after 5 of them


def test_a_sample_before_the_source_clock_is_not_the_on_time_offset() -> None:
    """The simulated plant sends sample 0, then starts its period clock when that
    sample's command arrives: every later sample comes one round trip (here 1.6 ms)
    later against sample 0. Taken as the on-time offset, sample 0 made every later
    sample read 1.6 ms late, and 0.5 ms of jitter then made one stale."""
    late_s = 2 * DT
    rtt = 1.6e-3

    def run(on_grid_0: bool) -> list[float]:
        c = ArrivalClock(DT)
        got = [c.lateness(0.0, 100.0, late_s, on_grid=on_grid_0)]
        for k in range(1, 200):
            jitter = 5e-4 if k % 20 == 0 else 1e-4 * (k % 3)
            got.append(c.lateness(k * DT, 100.0 + rtt + k * DT + jitter, late_s))
        return got

    anchored = run(True)  # the old rule: sample 0 anchors the clock
    assert min(anchored[1:]) > 1.5e-3
    assert sum(x > late_s for x in anchored) == 9  # every jittered sample "stale"
    fixed = run(False)
    assert fixed[0] == 0.0
    assert max(fixed) < 6e-4 and sum(x > late_s for x in fixed) == 0


def test_command_echo_gives_the_age_of_the_applied_command() -> None:
    e = CommandEcho(depth=8)
    for k in range(20):
        e.sent(k, (0.01 * (k + 1), -0.02 * (k + 1)))
    # sample 20's echo: the torque of period 19; sent for 19 -> on time, for 12 -> 7 old
    assert e.age(20, (0.20, -0.40)) == 0
    assert e.age(20, (0.13, -0.26)) == 7
    # older than the memory, a measured torque, a zero, a NaN: nothing known
    assert e.age(20, (0.01, -0.02)) is None
    assert e.age(20, (0.2000001, -0.40)) is None
    assert e.age(20, (0.0, 0.0)) is None
    assert e.age(20, (math.nan, 0.1)) is None
    # a command newer than the period echoed cannot have been applied in it
    assert e.age(15, (0.20, -0.40)) is None
    # a value sent twice: the newest (the age errs low, never high)
    e.sent(20, (0.13, -0.26))
    assert e.age(21, (0.13, -0.26)) == 0
    # ... and the older sending of it leaving the memory does not forget the newer one
    for k in range(21, 28):
        e.sent(k, (1.0 + k, 0.0))
    assert e.age(28, (0.13, -0.26)) == 7
    with pytest.raises(ValueError, match="depth"):
        CommandEcho(depth=0)


def test_stream_count_names_the_samples_that_never_came() -> None:
    c = StreamCount(stride=8)
    assert c.missing == 0 and c.received == 0
    for k in (16, 24, 40, 48):  # 32 lost; 0 and 8 came before this reader joined
        c.note(k)
    assert (c.received, c.missing) == (4, 1)
    c.note(32)  # late, but it came: it fills the gap
    assert c.missing == 0
    c.note(32)  # a duplicate fills nothing
    assert c.missing == 0
    c.note(72)  # 56 and 64 not (yet) come
    assert c.missing == 2
    # time went back (a bag loops): a new time line, the old one's losses kept
    for k in (0, 8, 24):
        c.note(k)
    assert c.missing == 3
    assert c.received == 10
    with pytest.raises(ValueError, match="stride"):
        StreamCount(stride=0)
