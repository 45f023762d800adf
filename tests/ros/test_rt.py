"""isp_ros_common.rt: SCHED_FIFO for the real-time nodes, or a clear "refused"."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from isp_ros_common.rt import FreezePhases, densest_arc, rt_runtime_share, set_fifo_priority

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


def test_densest_arc_wraps_around_the_second() -> None:
    count, start = densest_arc(np.array([0.98, 0.99, 0.01, 0.5, 3.02]))
    assert count == 4 and abs(start - 0.98) < 1e-9  # 3.02 is 0.02 into its second
    assert densest_arc(np.array([])) == (0, pytest.approx(float("nan"), nan_ok=True))


def test_freezes_ending_at_one_phase_are_throttling_and_others_not() -> None:
    """Soak 21's signature: 35-50 ms freezes ending at x.796 s, every second."""
    rng = np.random.default_rng(7)
    watch = FreezePhases()
    found = [watch.add(1000.0 + s + 0.796 + rng.uniform(-0.008, 0.008), 0.04) for s in range(8)]
    assert found == [False] * 5 + [True] + [False] * 2  # said once, on the sixth second
    assert watch.phase_s is not None and abs(watch.phase_s - 0.796) < 0.02
    assert "real-time throttling" in watch.explain()
    # freezes at random phases (a machine's stalls, a late peer), one a second: never
    for seed in range(20):
        rng = np.random.default_rng(seed)
        other = FreezePhases()
        assert not any(other.add(s + rng.uniform(0, 1), 0.04) for s in range(60))
    # short delays and a second freeze within one second do not count
    watch = FreezePhases()
    assert not any(watch.add(s + 0.5, 0.005) for s in range(10))
    assert not any(watch.add(5.5 + 0.001 * i, 0.04) for i in range(10))
    with pytest.raises(ValueError):
        FreezePhases(need=9, window=8)


def test_rt_runtime_share_reads_the_kernel_limit(tmp_path) -> None:  # type: ignore[no-untyped-def]
    (tmp_path / "sched_rt_runtime_us").write_text("950000\n")
    (tmp_path / "sched_rt_period_us").write_text("1000000\n")
    assert rt_runtime_share(tmp_path) == pytest.approx(0.95)
    (tmp_path / "sched_rt_runtime_us").write_text("-1\n")
    assert rt_runtime_share(tmp_path) is None  # unlimited
    assert rt_runtime_share(tmp_path / "missing") is None
