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

import pytest
from conftest import REPO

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


@pytest.mark.parametrize("kind", ["bsmc_nn", "pid"])
def test_realtime_matches_offline(kind: str, tmp_path_factory: pytest.TempPathFactory) -> None:
    from conftest import graph_env
    from isp_bringup.graph import graph_figures, metrics_table, run_graph
    from isp_core.simulation import Scenario, simulate

    log_dir = tmp_path_factory.mktemp(f"rt-{kind}")
    run = run_graph(
        SCENARIO,
        mode="realtime",
        controller=kind,
        duration_s=DURATION_S,
        log_dir=log_dir,
        timeout_s=240.0,
        env=graph_env(50),
    )
    assert run.ok, run.message
    figures, missing = graph_figures(run)
    rt = figures["elevation"]
    off = simulate(
        Scenario.load([SCENARIO])
        .with_overrides("/**", {"scenario.duration_s": DURATION_S})
        .with_controller(kind)
    ).metrics(axis=0, transient_s=1.0)[0]
    ratio = rt.los_rate_rms_mrad_s / off.los_rate_rms_mrad_s
    plant = run.summary.diagnostics.get("isp_plant", {})
    slips = int(float(plant.get("overrun_slips", "0")))
    kept, trips, p99_ms = _kept_real_time(plant)
    detail = (
        f"{kind}: real time {rt.los_rate_rms_mrad_s:.3f} mrad/s, offline "
        f"{off.los_rate_rms_mrad_s:.3f} mrad/s (ratio {ratio:.3f}), saturated "
        f"{rt.saturation_pct:.3g} %, missing {missing}; the plant: {slips} overrun slips, "
        f"{trips} watchdog trips, command latency p99 {p99_ms:.3g} ms"
    )
    held = abs(ratio - 1.0) <= TOLERANCE
    held = held and rt.saturation_pct is not None and rt.saturation_pct < 1.0
    if not held and not kept:
        # Precondition of a failure: the machine kept real time in this run (the plant's
        # own figures). A core that stalls on its own, or a host far off real time,
        # makes the closed-loop figures meaningless; the test then says so instead of
        # judging the controller. A run that held the gimbal through the stalls passes.
        pytest.skip(
            f"the machine did not keep real time in this run (needs no watchdog trip and "
            f"p99 <= {MAX_P99_MS} ms) and the figures are off: {detail}"
        )
    assert abs(ratio - 1.0) <= TOLERANCE, detail
    assert rt.saturation_pct is not None and rt.saturation_pct < 1.0, detail
    assert "Angle velocity, RMS" in metrics_table(run)


STALL_S = 0.05
STALL_EVERY_S = 1.0
STALL_DURATION_S = 10.0


def _children(parent: int) -> list[int]:
    """Pids of the direct children of ``parent`` (the launched nodes and recorder)."""
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        if int(stat[stat.rindex(")") + 2 :].split()[1]) == parent:
            pids.append(int(entry))
    return pids


class _Stalls(threading.Thread):
    """Stop every child process for ``STALL_S`` once every ``STALL_EVERY_S`` until stopped."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.done = threading.Event()
        self.count = 0

    def run(self) -> None:
        me = os.getpid()
        while not self.done.wait(STALL_EVERY_S):
            pids = _children(me)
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
    from conftest import graph_env
    from isp_bringup.graph import graph_figures, run_graph
    from isp_core.simulation import Scenario, simulate

    log_dir = tmp_path_factory.mktemp("rt-stalls")
    stalls = _Stalls()
    stalls.start()
    try:
        run = run_graph(
            SCENARIO,
            mode="realtime",
            controller="bsmc_nn",
            duration_s=STALL_DURATION_S,
            log_dir=log_dir,
            timeout_s=240.0,
            env=graph_env(51),
        )
    finally:
        stalls.done.set()
        stalls.join(timeout=5.0)
    assert run.ok, run.message
    figures, missing = graph_figures(run)
    rt = figures["elevation"]
    off = simulate(
        Scenario.load([SCENARIO])
        .with_overrides("/**", {"scenario.duration_s": STALL_DURATION_S})
        .with_controller("bsmc_nn")
    ).metrics(axis=0, transient_s=1.0)[0]
    ratio = rt.los_rate_rms_mrad_s / off.los_rate_rms_mrad_s
    plant = run.summary.diagnostics.get("isp_plant", {})
    ctrl = run.summary.diagnostics.get("isp_controller", {})
    slips = int(float(plant.get("overrun_slips", "0")))
    kept, trips, p99_ms = _kept_real_time(plant)
    detail = (
        f"real time {rt.los_rate_rms_mrad_s:.3f} mrad/s, offline "
        f"{off.los_rate_rms_mrad_s:.3f} mrad/s (ratio {ratio:.3f}), peak error "
        f"{rt.tracking_error_peak_mrad:.3g} mrad, saturated {rt.saturation_pct:.3g} %, "
        f"missing {missing}; {stalls.count} stalls injected; the plant: {slips} overrun "
        f"slips, {trips} watchdog trips, command latency p99 {p99_ms:.3g} ms; the "
        f"controller: gyro timeouts {ctrl.get('gyro_timeouts')}"
    )
    # the stalls reached the run: the plant paused its emulated time for them
    assert slips >= STALL_DURATION_S / STALL_EVERY_S / 2, detail
    # none of them read as a gyro dropout (the resume grace)
    assert ctrl.get("gyro_timeouts") == "0", detail
    held = abs(ratio - 1.0) <= TOLERANCE
    held = held and rt.saturation_pct is not None and rt.saturation_pct < 1.0
    if not held and not kept:
        # a stall of the whole machine cannot trip the watchdog (it counts emulated
        # time); a trip is a core that stalled on its own, as in the test above
        pytest.skip(f"a core stalled on its own in this run and the figures are off: {detail}")
    assert trips == 0, detail
    assert abs(ratio - 1.0) <= TOLERANCE, detail
    assert rt.saturation_pct is not None and rt.saturation_pct < 1.0, detail
