"""Lateness of stamped samples on the receiver's clock (real time: stale samples).

A real-time consumer that fell behind (a scheduling delay, a throttling freeze) works
through a backlog of samples whose periods are over: what it computes for them acts
on nothing. :class:`ArrivalClock` tells them apart without a shared clock: the
offset ``now - stamp`` of an on-time sample is the transport latency plus the clock
offset; its running minimum is the on-time offset, and a sample processed more than
a few periods after that is late. When the source's clock itself moves (the simulated
plant pauses its emulated time after an overrun), samples keep coming at the normal
spacing but all "late": after a few of them the offset is taken anew.

That one-way view cannot tell a source that moved its clock from a consumer that runs
slowly behind it (a starved core processing each sample in half a period: spaced, late,
re-based, and the loop 40 ms behind while every sample reads on time, measured here).
:class:`CommandEcho` measures the loop's delay itself: the drive reports in its joint
states' ``effort`` the torque it applied, which is one of the commands sent, bit for
bit; the sample that command answers gives the age of what the drive applies, whatever
delayed it (the consumer, the transport, the drive).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

__all__ = ["ArrivalClock", "CommandEcho", "StreamCount"]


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

    def lateness(self, stamp_s: float, now_s: float, late_s: float, on_grid: bool = True) -> float:
        """Lateness of the sample stamped ``stamp_s`` processed at ``now_s`` [s].

        ``late_s``: the lateness from which a sample counts as late (for the re-basing).
        ``on_grid``: False for a sample that may precede the source's period clock (the
        simulated plant's sample 0: its clock starts when that sample's command arrives,
        one round trip after it): not judged (0.0), and not the on-time offset, which
        it would set one round trip early (every later sample then read ~1.2 ms late
        in a real-time run, measured: 2 ms of stale margin became 0.8).
        """
        d = now_s - stamp_s
        spaced = self._last_now is None or now_s - self._last_now >= 0.5 * self.period_s
        self._last_now = now_s
        self.last_spaced = spaced
        if not on_grid:
            return 0.0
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


class CommandEcho:
    """Age of the command a drive applies, from its echo of the applied torque.

    The controller records each command it sends (:meth:`sent`); a drive's joint state
    of sample ``k`` carries the torque it applied over the period before. That torque
    equals, bit for bit, the command of some sample ``j``: the drive ran period
    ``k - 1`` on a command ``k - 1 - j`` periods old (0: the command came within its
    period). A torque that matches nothing recent (a drive reporting a measured
    torque, its watchdog's zero) says nothing; nor does an exact zero (a drive's
    start, a fault's zero torque: ambiguous), nor a non-finite one.

    Parameters
    ----------
    depth : int
        Commands remembered (older ones no longer match) [-].
    """

    def __init__(self, depth: int = 256) -> None:
        if depth < 1:
            raise ValueError(f"depth must be >= 1, got {depth}")
        self.depth = int(depth)
        self._order: deque[tuple[int, tuple[float, ...]]] = deque()
        self._newest: dict[tuple[float, ...], int] = {}

    def sent(self, k: int, torque_nm: Sequence[float]) -> None:
        """The command of sample ``k`` went out (``torque_nm``, the values sent)."""
        key = tuple(map(float, torque_nm))
        self._newest[key] = int(k)  # a repeated value: the newest (the age errs low)
        self._order.append((int(k), key))
        if len(self._order) > self.depth:
            old_k, old_key = self._order.popleft()
            if self._newest.get(old_key) == old_k:
                del self._newest[old_key]

    def age(self, k: int, applied_nm: Sequence[float]) -> int | None:
        """Periods by which the command applied before sample ``k`` was old, or None.

        ``applied_nm``: the drive's echo in sample ``k`` (the torque of period ``k - 1``).
        """
        key = tuple(float(x) for x in applied_nm)
        if not key or not all(math.isfinite(x) for x in key) or not any(key):
            return None  # nothing, not finite, or an exact zero (ambiguous)
        j = self._newest.get(key)
        if j is None or j > k - 1:
            return None
        return k - 1 - j


class StreamCount:
    """Samples of one stamped stream received, and those missing so far.

    A sample is missing when it never arrived while a newer one did: the count covers
    the samples from the first received to the newest, every ``stride`` samples (the
    encoder comes every 8 control periods), so what is still in flight is not counted.
    A sample older than the first one received starts a new time line (a bag that
    loops, a restarted source); what was missing before is kept.

    Parameters
    ----------
    stride : int
        Samples between two of the stream's [-] (1: every control period).
    """

    def __init__(self, stride: int = 1) -> None:
        if stride < 1:
            raise ValueError(f"stride must be >= 1, got {stride}")
        self.stride = int(stride)
        #: Samples received, every time line [-].
        self.received = 0
        self._first = -1  # first sample of the current time line (-1: none yet)
        self._newest = -1
        self._line_received = 0  # ... received on it
        self._missing_before = 0  # missing on the time lines before

    def note(self, k: int) -> None:
        """Sample ``k`` arrived (its index on the control grid)."""
        self.received += 1
        if self._first < 0 or k < self._first:
            self._missing_before = self.missing
            self._first = self._newest = k
            self._line_received = 1
            return
        if k > self._newest:
            self._newest = k
            self._line_received += 1
        elif self._line_received < self._expected():
            self._line_received += 1  # a late one that fills a gap (not a duplicate)

    def _expected(self) -> int:
        return (self._newest - self._first) // self.stride + 1

    @property
    def missing(self) -> int:
        """Samples that never arrived while a newer one did, every time line [-]."""
        line = self._expected() - self._line_received if self._first >= 0 else 0
        return self._missing_before + max(line, 0)
