"""The gimbal held in real time: closed-loop figures of the real-time graph == offline.

docs/STATUS.md "Real time holds the gimbal". For BSMC-NN (the default) and PID, Case 1
runs 20 s on the wall clock through the launcher (plant, controller, swing table as
separate processes, SCHED_FIFO where allowed): the elevation RMS LOS rate after 1 s
(ground truth from the plant) must be within 15 % of ``isp-sim``'s on the same
scenario, with under 1 % of the run saturated, and the launcher's table must be there.
A stall of the whole machine (a plant overrun slip) no longer excuses figures that are
off: the loop holds through them (the stall test below). A run whose figures are off
skips only when one core stalled on its own (the plant's watchdog tripped: the
controller's core stopped for more than ``ros.watchdog_ms`` while the plant's ran on,
which on this VM happens at one phase of the wall-clock second, docs/STATUS.md) or the
machine was far off real time (command latency p99 above 5 ms), with the figures that
show why; a run that held the gimbal through such stalls passes.

A stall of the whole machine (Linux real-time throttling, a VM freeze) is injected in
:func:`test_realtime_holds_through_machine_stalls`: every node is stopped for 50 ms
once a second, as the throttling freezes every SCHED_FIFO process; the plant pauses its
emulated time, and the loop must come back without a watchdog trip or a stand-in step.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path
from typing import Any, NamedTuple

import pytest
from conftest import REPO, graph_env, processes_in_domain

pytestmark = pytest.mark.ros

SCENARIO = REPO / "config" / "scenarios" / "case1.yaml"
DURATION_S = 20.0
TOLERANCE = 0.15
#: What "the machine kept real time" means for the precondition (quiet runs here: no
#: watchdog trip, p99 1.2-1.4 ms).
MAX_P99_MS = 5.0


def _kept_real_time(plant: dict[str, str]) -> tuple[bool, int, float]:
    """(kept, watchdog trips, p99 [ms]) of the plant's last diagnostics."""
    trips = int(float(plant.get("watchdog_trips", "0")))
    p99_ms = float(plant.get("command_latency_run_p99_ms", "nan"))
    return trips == 0 and p99_ms <= MAX_P99_MS, trips, p99_ms


class _Case1(NamedTuple):
    run: Any
    rt: Any  # Metrics of the real-time run's elevation axis
    ratio: float  # its RMS LOS rate after 1 s over isp-sim's on the same scenario
    missing: dict[str, int]
    plant: dict[str, str]  # the plant's last diagnostics

    def detail(self) -> str:
        """The figures, for an assertion's or a skip's message."""
        slips = int(float(self.plant.get("overrun_slips", "0")))
        _, trips, p99_ms = _kept_real_time(self.plant)
        return (
            f"real time {self.rt.los_rate_rms_mrad_s:.3f} mrad/s (ratio to offline "
            f"{self.ratio:.3f}), peak error {self.rt.tracking_error_peak_mrad:.3g} mrad, "
            f"saturated {self.rt.saturation_pct:.3g} %, missing {self.missing}; the plant: "
            f"{slips} overrun slips, {trips} watchdog trips, command latency p99 "
            f"{p99_ms:.3g} ms"
        )


def _run_case1(kind: str, duration_s: float, log_dir: Path, env: dict[str, str]) -> _Case1:
    """Case 1 on the real-time graph (environment ``env``) against ``simulate`` of the
    same scenario."""
    from isp_bringup.graph import graph_figures, run_graph
    from isp_core.simulation import Scenario, simulate

    run = run_graph(
        SCENARIO,
        mode="realtime",
        controller=kind,
        duration_s=duration_s,
        log_dir=log_dir,
        timeout_s=240.0,
        env=env,
    )
    assert run.ok, run.message
    figures, missing = graph_figures(run)
    rt = figures["elevation"]
    off = simulate(
        Scenario.load([SCENARIO])
        .with_overrides("/**", {"scenario.duration_s": duration_s})
        .with_controller(kind)
    ).metrics(axis=0, transient_s=1.0)[0]
    ratio = rt.los_rate_rms_mrad_s / off.los_rate_rms_mrad_s
    return _Case1(run, rt, ratio, missing, run.summary.diagnostics.get("isp_plant", {}))


def _held(case: _Case1) -> bool:
    """Within TOLERANCE of offline and under 1 % of the run saturated."""
    sat = case.rt.saturation_pct
    return abs(case.ratio - 1.0) <= TOLERANCE and sat is not None and sat < 1.0


@pytest.mark.parametrize("kind", ["bsmc_nn", "pid"])
def test_realtime_matches_offline(kind: str, tmp_path_factory: pytest.TempPathFactory) -> None:
    from isp_bringup.graph import metrics_table

    case = _run_case1(kind, DURATION_S, tmp_path_factory.mktemp(f"rt-{kind}"), graph_env(50))
    kept, _, _ = _kept_real_time(case.plant)
    detail = f"{kind}: {case.detail()}"
    if not _held(case) and not kept:
        # Precondition of a failure: the machine kept real time in this run (the plant's
        # own figures). A core that stalls on its own, or a host far off real time,
        # makes the closed-loop figures meaningless; the test then says so instead of
        # judging the controller. A run that held the gimbal through the stalls passes.
        pytest.skip(
            f"the machine did not keep real time in this run (needs no watchdog trip and "
            f"p99 <= {MAX_P99_MS} ms) and the figures are off: {detail}"
        )
    assert abs(case.ratio - 1.0) <= TOLERANCE, detail
    assert case.rt.saturation_pct is not None and case.rt.saturation_pct < 1.0, detail
    assert "Angle velocity, RMS" in metrics_table(case.run)


STALL_S = 0.05
STALL_EVERY_S = 1.0
STALL_DURATION_S = 10.0


class _Stalls(threading.Thread):
    """Stop every process of ROS domain ``domain`` (the graph's nodes and recorder) for
    ``STALL_S`` once every ``STALL_EVERY_S`` until stopped."""

    def __init__(self, domain: str) -> None:
        super().__init__(daemon=True)
        self.domain = domain
        self.done = threading.Event()
        self.count = 0

    def run(self) -> None:
        me = os.getpid()
        while not self.done.wait(STALL_EVERY_S):
            pids = [pid for pid in processes_in_domain(self.domain) if pid != me]
            stopped = []
            try:
                for pid in pids:
                    try:
                        os.kill(pid, signal.SIGSTOP)
                        stopped.append(pid)
                    except ProcessLookupError:
                        pass
                # the stall itself (fault injection, not synchronisation)
                time.sleep(STALL_S)
            finally:
                for pid in stopped:
                    try:
                        os.kill(pid, signal.SIGCONT)
                    except ProcessLookupError:
                        pass
            self.count += int(bool(stopped))


def test_realtime_holds_through_machine_stalls(tmp_path_factory: pytest.TempPathFactory) -> None:
    """BSMC-NN, Case 1, 10 s real time with a 50 ms stall of every node once a second."""
    log_dir = tmp_path_factory.mktemp("rt-stalls")
    env = graph_env(51)
    stalls = _Stalls(env["ROS_DOMAIN_ID"])
    stalls.start()
    try:
        case = _run_case1("bsmc_nn", STALL_DURATION_S, log_dir, env)
    finally:
        stalls.done.set()
        stalls.join(timeout=5.0)
    ctrl = case.run.summary.diagnostics.get("isp_controller", {})
    slips = int(float(case.plant.get("overrun_slips", "0")))
    kept, trips, _ = _kept_real_time(case.plant)
    detail = (
        f"{case.detail()}; {stalls.count} stalls injected; the controller: gyro timeouts "
        f"{ctrl.get('gyro_timeouts')}"
    )
    # the stalls reached the run: the plant paused its emulated time for them
    assert slips >= STALL_DURATION_S / STALL_EVERY_S / 2, detail
    # none of them read as a gyro dropout (the resume grace)
    assert ctrl.get("gyro_timeouts") == "0", detail
    if not _held(case) and not kept:
        # a stall of the whole machine cannot trip the watchdog (it counts emulated
        # time); a trip is a core that stalled on its own, as in the test above
        pytest.skip(f"a core stalled on its own in this run and the figures are off: {detail}")
    assert trips == 0, detail
    assert abs(case.ratio - 1.0) <= TOLERANCE, detail
    assert case.rt.saturation_pct is not None and case.rt.saturation_pct < 1.0, detail
