"""Real-time scheduling of a node's threads (``ros.realtime_priority``).

On a loaded machine the kernel often runs another process first when a node is
woken by a message or its clock. With ``SCHED_FIFO`` the graph's threads run as soon
as they are woken (measured here with the whole graph and other jobs on two cores,
bench/bench_graph.py): in real time the commands answered before the next sample
went from 70 % to 96-98 % (latency p99 8.3 -> 1.2 ms), and the lock-step graph from
1.2-1.4x to 2.4-2.8x real time. Linux's real-time throttling
(``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default) still leaves the rest of
the system some CPU should a node spin. Threads a switched thread starts inherit the
policy (so do child processes: the launcher switches itself only after starting the
nodes, and back with :func:`reset_scheduling` after the run).
"""

from __future__ import annotations

import math
import os
from collections import deque
from pathlib import Path

import numpy as np

__all__ = [
    "SUPPORT_PRIORITY_OFFSET",
    "FreezePhases",
    "densest_arc",
    "reset_scheduling",
    "rt_runtime_share",
    "set_fifo_priority",
    "support_priority",
]

#: The processes off the control step's path (swing table, isp_record on the wall clock,
#: isp_conformance) run this much below ``ros.realtime_priority``: still ahead of
#: ordinary processes, but under SCHED_FIFO a thread of equal priority is never
#: preempted, and a recorder busy with a backlog would hold the plant off its core.
SUPPORT_PRIORITY_OFFSET = 10


def _thread_ids() -> list[int]:
    """Ids of this process's threads (``[0]``, this thread, without /proc)."""
    try:
        return sorted(int(t) for t in os.listdir("/proc/self/task"))
    except OSError:
        return [0]


def set_fifo_priority(priority: int) -> tuple[int, str]:
    """Put every thread of this process under ``SCHED_FIFO`` at ``priority``.

    Threads started before the call (the DDS receive and event threads) are switched
    one by one; threads they start later inherit the policy.

    Parameters
    ----------
    priority : int
        1 .. 99; 0 leaves the scheduling alone.

    Returns
    -------
    (int, str)
        Threads switched, and what is in effect (``"SCHED_FIFO 50"``, or why not: the
        process lacks ``CAP_SYS_NICE`` / an ``rtprio`` limit, not Linux, ...).
    """
    if priority <= 0:
        return 0, "normal (ros.realtime_priority = 0)"
    if not hasattr(os, "sched_setscheduler"):
        return 0, "normal (no sched_setscheduler on this platform)"
    tids = _thread_ids()
    done = 0
    param = os.sched_param(int(priority))
    for tid in tids:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
            done += 1
        except ProcessLookupError:
            continue  # the thread ended meanwhile
        except OSError as exc:
            return done, f"normal (SCHED_FIFO {priority} refused: {exc.strerror})"
    return done, f"SCHED_FIFO {priority}"


def support_priority(priority: int) -> int:
    """Priority of a support process for the loop's ``priority`` (0 stays 0, else >= 1)."""
    return 0 if priority <= 0 else max(1, priority - SUPPORT_PRIORITY_OFFSET)


def reset_scheduling() -> int:
    """Put every thread of this process back under normal scheduling (``SCHED_OTHER``).

    For a process that set :func:`set_fifo_priority` only for a phase of its life
    (the launcher's recorder: the metrics and plots after the run run normally).
    Returns the number of threads switched.
    """
    if not hasattr(os, "sched_setscheduler"):
        return 0
    tids = _thread_ids()
    done = 0
    for tid in tids:
        try:
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
            done += 1
        except OSError:
            continue  # ended meanwhile, or not ours to change
    return done


def densest_arc(phases: np.ndarray, arc_s: float = 0.06) -> tuple[int, float]:
    """Most of ``phases`` [s] within one ``arc_s`` of the 1 s circle, and where it starts."""
    if phases.size == 0:
        return 0, float("nan")
    p = np.sort(np.asarray(phases, dtype=np.float64) % 1.0)
    ext = np.concatenate([p, p + 1.0])
    counts = np.searchsorted(ext, p + arc_s, side="right") - np.arange(p.size)
    i = int(np.argmax(counts))
    return int(counts[i]), float(p[i])


def rt_runtime_share(proc_dir: Path = Path("/proc/sys/kernel")) -> float | None:
    """Share of each second the kernel gives real-time tasks (0.95 by default).

    None when unknown (not Linux) or unlimited (``sched_rt_runtime_us`` = -1).
    """
    try:
        runtime = int((proc_dir / "sched_rt_runtime_us").read_text())
        period = int((proc_dir / "sched_rt_period_us").read_text())
    except (OSError, ValueError):
        return None
    if runtime < 0 or period <= 0:
        return None
    return runtime / period


class FreezePhases:
    """Whether a node's freezes end at one phase of the wall-clock second.

    Linux's real-time throttling, once the ``SCHED_FIFO`` tasks on a core used their
    ``sched_rt_runtime_us`` of a ``sched_rt_period_us`` (950 of 1000 ms), stops them
    all until the period ends: freezes of up to 50 ms that end at the same phase of
    every second (soak 21: the controller's samples 35-50 ms late at x.796 s, every
    second for minutes). A stall of the machine or a late peer ends anywhere: with
    the defaults, 600 freezes at random phases, one a second, lock in 1 of 2000
    trials; throttled ones ending within +-8 ms of one phase lock in their sixth second.

    Parameters
    ----------
    min_freeze_s : float
        Shorter delays are not freezes [s].
    arc_s : float
        Width of "the same phase" [s].
    need : int
        Freezes within one arc, each in another second, among the last ``window``.
    window : int
        Freezes kept (one per wall-clock second: the first).
    """

    def __init__(
        self, min_freeze_s: float = 0.01, arc_s: float = 0.03, need: int = 6, window: int = 8
    ) -> None:
        if not (0.0 < arc_s < 1.0 and 2 <= need <= window):
            raise ValueError(f"FreezePhases: bad arc_s {arc_s!r} / need {need} / window {window}")
        self.min_freeze_s = float(min_freeze_s)
        self.arc_s = float(arc_s)
        self.need = int(need)
        self._ends: deque[float] = deque(maxlen=int(window))
        self._last_second = -math.inf
        #: Phase of the second [s] the freezes end at, once found (else None).
        self.phase_s: float | None = None

    def add(self, wall_end_s: float, freeze_s: float) -> bool:
        """A freeze of ``freeze_s`` that ended at wall-clock time ``wall_end_s`` [s].

        Returns True exactly once: when the freezes first lock to one phase.
        """
        if freeze_s < self.min_freeze_s or self.phase_s is not None:
            return False
        second = math.floor(wall_end_s)
        if second == self._last_second:
            return False
        self._last_second = second
        self._ends.append(wall_end_s)
        ends = np.array(self._ends)
        count, start = densest_arc(ends, self.arc_s)
        if count < self.need:
            return False
        into = (ends - start) % 1.0  # how far into the arc each end is
        self.phase_s = float((start + into[into <= self.arc_s].mean()) % 1.0)
        return True

    def explain(self) -> str:
        """One line on what the freezes suggest (after :meth:`add` returned True)."""
        share = rt_runtime_share()
        limit = (
            f"kernel.sched_rt_runtime_us allows real-time tasks {share * 100:.0f} % of each "
            "second per core"
            if share is not None
            else "real-time throttling is off or unknown here"
        )
        return (
            f"freezes of {self.min_freeze_s * 1e3:g} ms or more end at {self.phase_s:.3f} s "
            f"of the wall-clock second, {self.need} seconds of the last {self._ends.maxlen}: "
            f"Linux real-time throttling ({limit}); the SCHED_FIFO processes on this "
            "machine need more CPU than that: give them more cores, or run a node off "
            "the control path at normal scheduling (its ros.realtime_priority:=0)"
        )
