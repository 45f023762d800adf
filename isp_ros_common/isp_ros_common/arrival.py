"""Lateness of stamped samples on the receiver's clock (real time: stale samples).

A real-time consumer that fell behind (a scheduling delay, a throttling freeze) works
through a backlog of samples whose periods are over: what it computes for them acts
on nothing. :class:`ArrivalClock` tells them apart without a shared clock: the
offset ``now - stamp`` of an on-time sample is the transport latency plus the clock
offset; its running minimum is the on-time offset, and a sample processed more than
a few periods after that is late. When the source's clock itself moves (the simulated
plant pauses its emulated time after an overrun), samples keep coming at the normal
spacing but all "late": after a few of them the offset is taken anew.
"""

from __future__ import annotations

__all__ = ["ArrivalClock"]


class ArrivalClock:
    """Lateness [s] of each sample against the earliest offset seen (see module doc).

    Parameters
    ----------
    period_s : float
        Nominal sample period [s].
    rebase_after : int
        Consecutive late samples at the normal spacing (not a backlog burst) after
        which the source's clock is taken to have moved.
    """

    def __init__(self, period_s: float, rebase_after: int = 5) -> None:
        if not period_s > 0.0:
            raise ValueError(f"period_s must be positive, got {period_s!r}")
        self.period_s = float(period_s)
        self.rebase_after = int(rebase_after)
        self._offset: float | None = None
        self._last_now: float | None = None
        self._late_run = 0
        #: Whether the last sample was processed at least half a period after the one
        #: before (not inside a backlog burst): nothing newer is waiting behind it.
        self.last_spaced = True

    def lateness(self, stamp_s: float, now_s: float, late_s: float) -> float:
        """Lateness of the sample stamped ``stamp_s`` processed at ``now_s`` [s].

        ``late_s``: the lateness from which a sample counts as late (for the re-basing).
        """
        d = now_s - stamp_s
        spaced = self._last_now is None or now_s - self._last_now >= 0.5 * self.period_s
        self._last_now = now_s
        self.last_spaced = spaced
        if self._offset is None or d < self._offset:
            self._offset = d
            self._late_run = 0
            return 0.0
        late = d - self._offset
        if late > late_s and spaced:
            self._late_run += 1
            if self._late_run >= self.rebase_after:
                self._offset = d
                self._late_run = 0
                return 0.0
        elif late <= late_s:
            self._late_run = 0
        return late
