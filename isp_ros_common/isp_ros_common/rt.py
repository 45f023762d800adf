"""Real-time scheduling of a node's threads (real-time mode only).

On a loaded machine the 1 kHz loop loses whole periods whenever the kernel schedules
another process first. With ``SCHED_FIFO`` the plant and controller threads run as
soon as they are woken (measured here with the whole graph and other jobs on two
cores: commands on time 70 % -> 98 %, latency p99 8.3 -> 1.2 ms; bench/bench_graph.py).
Linux's real-time throttling (``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by
default) still leaves the rest of the system some CPU should a node spin.
"""

from __future__ import annotations

import os

__all__ = ["set_fifo_priority"]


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
    try:
        tids = sorted(int(t) for t in os.listdir("/proc/self/task"))
    except OSError:
        tids = [0]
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
