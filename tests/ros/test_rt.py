"""isp_ros_common.rt: SCHED_FIFO for the real-time nodes, or a clear "refused"."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

from isp_ros_common.rt import set_fifo_priority

PROBE = textwrap.dedent(
    """
    import json, os, sys, threading, time
    from isp_ros_common.rt import set_fifo_priority
    stop = threading.Event()
    t = threading.Thread(target=stop.wait, daemon=True)  # started before the call
    t.start()
    before = len(os.listdir("/proc/self/task"))  # the threads the call must switch
    n, what = set_fifo_priority(int(sys.argv[1]))
    late = []  # and one started after it, by a switched thread: it inherits
    t2 = threading.Thread(target=lambda: late.append(os.sched_getscheduler(0)))
    t2.start(); t2.join()
    policies = []
    for tid in os.listdir("/proc/self/task"):
        try:
            policies.append(os.sched_getscheduler(int(tid)))
        except ProcessLookupError:
            pass  # t2 has ended
    stop.set(); t.join()
    print(json.dumps(
        {"n": n, "what": what, "before": before, "policies": policies, "late": late[0]}
    ))
    """
)


FLAG = getattr(os, "SCHED_RESET_ON_FORK", 0)


def _policy(p: object) -> int:
    return int(p) & ~FLAG  # type: ignore[call-overload]


def _probe(priority: int, env: dict[str, str]) -> dict[str, object]:
    out = subprocess.run(
        [sys.executable, "-c", PROBE, str(priority)],
        capture_output=True,
        text=True,
        timeout=30,
        env=env,
    )
    assert out.returncode == 0, out.stderr
    result: dict[str, object] = json.loads(out.stdout)
    return result


def test_zero_leaves_scheduling_alone() -> None:
    assert set_fifo_priority(0) == (0, "normal (ros.realtime_priority = 0)")
    assert os.sched_getscheduler(0) != os.SCHED_FIFO


def test_every_thread_switched_or_refusal_reported(ros_env: dict[str, str]) -> None:
    r = _probe(7, ros_env)
    policies = r["policies"]
    assert isinstance(policies, list) and len(policies) >= 2
    if r["what"] == "SCHED_FIFO 7":
        # every thread there at the call; t2's task may linger after join() returned
        # (Python releases the join lock before the OS thread exits), FIFO by inheritance
        assert r["n"] == r["before"]
        assert all(_policy(p) == os.SCHED_FIFO for p in policies)
        assert _policy(r["late"]) == os.SCHED_FIFO
    else:  # no CAP_SYS_NICE / rtprio limit here: said so, nothing half-switched
        assert str(r["what"]).startswith("normal (SCHED_FIFO 7 refused"), r["what"]
        assert r["n"] == 0 and os.SCHED_FIFO not in [_policy(p) for p in policies]


def test_reset_scheduling_puts_every_thread_back(ros_env: dict[str, str]) -> None:
    code = (
        "import os; from isp_ros_common.rt import set_fifo_priority, reset_scheduling; "
        "set_fifo_priority(5); n = reset_scheduling(); "
        "print(n, sorted({os.sched_getscheduler(int(t)) for t in os.listdir('/proc/self/task')}))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=30, env=ros_env
    )
    assert out.returncode == 0, out.stderr
    n, policies = out.stdout.split(" ", 1)
    assert int(n) >= 1 and policies.strip() == f"[{os.SCHED_OTHER}]", out.stdout
