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

import os

__all__ = ["SUPPORT_PRIORITY_OFFSET", "reset_scheduling", "set_fifo_priority", "support_priority"]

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
