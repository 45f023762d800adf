"""ArrivalClock: stale samples of a backlog against a source clock that moved."""

from __future__ import annotations

from isp_ros_common.arrival import ArrivalClock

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
