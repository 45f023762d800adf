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

import numpy as np
import pytest
from conftest import REPO, graph_env, processes_in_domain

pytestmark = pytest.mark.ros

SCENARIO = REPO / "config" / "scenarios" / "case1.yaml"
DURATION_S = 20.0
TOLERANCE = 0.15
#: What "the machine kept real time" means for the precondition (quiet runs here: no
#: watchdog trip, p99 1.0-1.4 ms, 3-18 steps on a command 3 or more periods old).
MAX_P99_MS = 5.0
#: Steps the plant integrated on a command DELAY_MARGIN_PERIODS or more old: beyond the
#: delay every controller's gains are designed for (docs/TUNING.md), where every tuned
#: controller limit-cycles; 50 ms of it costs nothing offline (docs/STATUS.md).
MAX_STEPS_BEYOND_MARGIN = 50
#: Steps on a command older than safety.lag_limit_s (4 periods): this many, and the
#: controller must have noticed (its lag fallback, from the drive's echo or its own
#: lateness).
NOTICE_STEPS = 100


def _kept_real_time(plant: dict[str, str]) -> tuple[bool, int, float]:
    """(kept, watchdog trips, p99 [ms]) of the plant's last diagnostics.

    Not kept either with a single step on a command 5 or more periods old (beyond
    safety.lag_limit_s): such an episode is what the lag fallback is for, and one at a
    friction reversal costs a 20 s run 1.35x (measured in CI-like runs here, 15 such
    steps; SAFETY.md "What the fallback cannot hold"), whatever the controller.
    """
    trips = int(float(plant.get("watchdog_trips", "0")))
    p99_ms = float(plant.get("command_latency_run_p99_ms", "nan"))
    beyond = int(float(plant.get("steps_beyond_delay_margin", "0")))
    kept = (
        trips == 0
        and p99_ms <= MAX_P99_MS
        and beyond <= MAX_STEPS_BEYOND_MARGIN
        and _steps_over_limit(plant) == 0
    )
    return kept, trips, p99_ms


def _ages(plant: dict[str, str]) -> list[int]:
    """The plant's steps by the age of the command they integrated (0 .. 4, 5+)."""
    text = plant.get("applied_command_age_steps", "[]").strip("[]")
    return [int(float(x)) for x in text.split(",") if x.strip()]


def _steps_over_limit(plant: dict[str, str]) -> int:
    """The plant's steps on a command 5 or more periods old (beyond safety.lag_limit_s)."""
    return sum(_ages(plant)[5:])


def _noticed_or_skip(case: _Case1, why: str) -> None:
    """A run the machine did not keep in real time: its figures are not the
    controller's, but the stack must have noticed what it could not hold (no silent
    saturation, a lag fallback when commands were applied far too late); then skip."""
    sat = case.rt.saturation_pct
    safety = case.run.summary.diagnostics.get("isp_controller: safety", {})
    fallbacks = int(float(safety.get("lag_fallbacks", "0")))
    faults = int(float(safety.get("faults_latched", "0")))
    late = _steps_over_limit(case.plant)
    detail = f"{case.detail()}; the controller: {fallbacks} lag fallbacks, {faults} faults"
    if late >= NOTICE_STEPS:
        assert fallbacks + faults >= 1, f"{late} steps on commands >= 5 periods old: {detail}"
    if sat is None or sat >= 1.0:
        assert fallbacks + faults >= 1, f"saturated without notice: {detail}"
    pytest.skip(f"{why}: {detail}")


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
        beyond = self.plant.get("steps_beyond_delay_margin", "?")
        return (
            f"real time {self.rt.los_rate_rms_mrad_s:.3f} mrad/s (ratio to offline "
            f"{self.ratio:.3f}), peak error {self.rt.tracking_error_peak_mrad:.3g} mrad, "
            f"saturated {self.rt.saturation_pct:.3g} %, missing {self.missing}; the plant: "
            f"{slips} overrun slips, {trips} watchdog trips, command latency p99 "
            f"{p99_ms:.3g} ms, {beyond} steps beyond the delay margin (by command age "
            f"{self.plant.get('applied_command_age_steps', '?')})"
        )


def _run_case1(
    kind: str,
    duration_s: float,
    log_dir: Path,
    env: dict[str, str],
    extra_params: dict[str, str] | None = None,
) -> _Case1:
    """Case 1 on the real-time graph (environment ``env``, node parameters
    ``extra_params``) against ``simulate`` of the same scenario."""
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
        extra_params=extra_params,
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


@pytest.mark.parametrize(
    ("kind", "scheduling"),
    [("bsmc_nn", "fifo"), ("pid", "fifo"), ("bsmc_nn", "normal")],
)
def test_realtime_matches_offline(
    kind: str, scheduling: str, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """``normal``: every node at normal scheduling (``ros.realtime_priority:=0``, as on a
    machine without ``CAP_SYS_NICE``); the loop must hold there too (issue 9, item 6)."""
    from isp_bringup.graph import metrics_table

    extra = {"ros.realtime_priority": "0"} if scheduling == "normal" else None
    log_dir = tmp_path_factory.mktemp(f"rt-{kind}-{scheduling}")
    case = _run_case1(kind, DURATION_S, log_dir, graph_env(50), extra)
    if scheduling == "normal":
        sched = case.run.summary.diagnostics.get("isp_controller", {}).get("scheduling", "")
        assert sched.startswith("normal"), sched
    kept, _, _ = _kept_real_time(case.plant)
    detail = f"{kind} ({scheduling} scheduling): {case.detail()}"
    if not _held(case) and not kept:
        # Precondition of a failure: the machine kept real time in this run (the plant's
        # own figures). A core that stalls on its own, a host far off real time, or
        # commands applied beyond the controllers' delay margin make the closed-loop
        # figures meaningless; the test then checks that the stack noticed and says so
        # instead of judging the controller. A run that held the gimbal through the
        # stalls passes.
        _noticed_or_skip(
            case,
            f"the machine did not keep real time in this run (needs no watchdog trip, "
            f"p99 <= {MAX_P99_MS} ms, <= {MAX_STEPS_BEYOND_MARGIN} steps beyond the "
            f"delay margin and none on a command 5 or more periods old) and the figures "
            f"are off ({kind})",
        )
    assert abs(case.ratio - 1.0) <= TOLERANCE, detail
    assert case.rt.saturation_pct is not None and case.rt.saturation_pct < 1.0, detail
    assert "Angle velocity, RMS" in metrics_table(case.run)


STALL_S = 0.05
STALL_EVERY_S = 1.0
STALL_DURATION_S = 10.0


def _stop_for(pids: list[int], seconds: float) -> int:
    """Stop ``pids`` for ``seconds`` (SIGSTOP, then SIGCONT whatever happens); returns
    how many were stopped (a process gone meanwhile is skipped)."""
    stopped = []
    try:
        for pid in pids:
            try:
                os.kill(pid, signal.SIGSTOP)
                stopped.append(pid)
            except ProcessLookupError:
                pass
        # the stall itself (fault injection, not synchronisation)
        time.sleep(seconds)
    finally:
        for pid in stopped:
            try:
                os.kill(pid, signal.SIGCONT)
            except ProcessLookupError:
                pass
    return len(stopped)


class _Injector(threading.Thread):
    """A thread that disturbs the processes of ROS domain ``domain`` until ``done``."""

    def __init__(self, domain: str) -> None:
        super().__init__(daemon=True)
        self.domain = domain
        self.done = threading.Event()


class _Stalls(_Injector):
    """Stop every process of ROS domain ``domain`` (the graph's nodes and recorder) for
    ``STALL_S`` once every ``STALL_EVERY_S`` until stopped."""

    count = 0

    def run(self) -> None:
        me = os.getpid()
        while not self.done.wait(STALL_EVERY_S):
            pids = [pid for pid in processes_in_domain(self.domain) if pid != me]
            self.count += int(_stop_for(pids, STALL_S) > 0)


def _run_case1_during(
    injector: _Injector, duration_s: float, log_dir: Path, env: dict[str, str]
) -> _Case1:
    """BSMC-NN's Case 1 in real time while ``injector`` (a thread) disturbs it."""
    injector.start()
    try:
        return _run_case1("bsmc_nn", duration_s, log_dir, env)
    finally:
        injector.done.set()
        injector.join(timeout=5.0)


def test_realtime_holds_through_machine_stalls(tmp_path_factory: pytest.TempPathFactory) -> None:
    """BSMC-NN, Case 1, 10 s real time with a 50 ms stall of every node once a second."""
    env = graph_env(51)
    stalls = _Stalls(env["ROS_DOMAIN_ID"])
    case = _run_case1_during(stalls, STALL_DURATION_S, tmp_path_factory.mktemp("rt-stalls"), env)
    ctrl = case.run.summary.diagnostics.get("isp_controller", {})
    slips = int(float(case.plant.get("overrun_slips", "0")))
    kept, trips, _ = _kept_real_time(case.plant)
    detail = (
        f"{case.detail()}; {stalls.count} stalls injected; the controller: gyro timeouts "
        f"{ctrl.get('gyro_timeouts')}"
    )
    # the stalls reached the run: the plant paused its emulated time for them
    assert slips >= STALL_DURATION_S / STALL_EVERY_S / 2, detail
    if not kept and (not _held(case) or ctrl.get("gyro_timeouts") != "0"):
        # a stall of the whole machine cannot trip the watchdog (it counts emulated
        # time); a trip is a core that stalled on its own, as in the test above, and
        # the plant starved on its own beyond the gyro timeout is a real dropout to the
        # controller (CI, 2026-12-18: 2 gyro timeouts, p99 135 ms, the hypervisor
        # taking a share of the cores)
        _noticed_or_skip(
            case,
            "a core stalled on its own in this run and the figures are off (gyro timeouts "
            f"{ctrl.get('gyro_timeouts')})",
        )
    # none of the injected stalls read as a gyro dropout (the resume grace)
    assert ctrl.get("gyro_timeouts") == "0", detail
    assert trips == 0, detail
    assert abs(case.ratio - 1.0) <= TOLERANCE, detail
    assert case.rt.saturation_pct is not None and case.rt.saturation_pct < 1.0, detail


#: Commands applied this many periods late by the drive (the plant's command-link fault,
#: the controller itself on time) over ECHO_WINDOW_S of a real-time run.
ECHO_DELAY_STEPS = 10
ECHO_WINDOW_S = (3.0, 0.35)
ECHO_DURATION_S = 5.0


def test_commands_late_at_the_drive_go_to_the_lag_fallback(tmp_path: Path) -> None:
    """The drive applies 10-period-old commands for 0.35 s while the controller is on
    time: only the drive's echo (the applied torque in its joint states) shows it. The
    controller must see it, go to the lag fallback naming the drive, and hold the
    gimbal as the offline loop does when its supervisor is told of the delay
    (``faults.command_link.in_controller``: about 6 mrad peak, no saturation); not told,
    it oscillates into saturation (about 20 mrad, docs/STATUS.md)."""
    import yaml

    doc = yaml.safe_load(SCENARIO.read_text())
    start, length = ECHO_WINDOW_S
    doc["isp_plant"] = {
        "ros__parameters": {
            "faults": {
                "command_link": {
                    "enabled": True,
                    "start_s": start,
                    "duration_s": length,
                    "delay_steps": ECHO_DELAY_STEPS,
                    "jitter_steps": 0,
                    "loss_probability": 0.0,
                }
            }
        }
    }
    scenario = tmp_path / "case1_drive_late.yaml"
    scenario.write_text(yaml.safe_dump(doc), encoding="utf-8")
    from isp_bringup.graph import graph_figures, loop_delay_line, run_graph
    from isp_core.simulation import Scenario, simulate

    run = run_graph(
        scenario,
        mode="realtime",
        duration_s=ECHO_DURATION_S,
        log_dir=tmp_path / "graph",
        timeout_s=120.0,
        env=graph_env(52),
    )
    assert run.ok, run.message
    figures, _ = graph_figures(run)
    rt = figures["elevation"]
    diag = run.summary.diagnostics
    ctrl, safety, plant = (
        diag.get("isp_controller", {}),
        diag.get("isp_controller: safety", {}),
        diag.get("isp_plant", {}),
    )
    detail = (
        f"peak error {rt.tracking_error_peak_mrad:.3g} mrad (after the transient), "
        f"saturated {rt.saturation_pct:.3g} %; the controller: "
        f"command age max {ctrl.get('command_age_max_periods')} periods, echoes matched "
        f"{ctrl.get('drive_echoes_matched')} / unmatched {ctrl.get('drive_echoes_unmatched')}"
        f", lag fallbacks {safety.get('lag_fallbacks')}; the plant: ages "
        f"{plant.get('applied_command_age_steps')}"
    )
    # the echo told the controller (the plant's own age count is of the commands it
    # received: an injected delay is not in it)
    assert int(float(ctrl.get("command_age_max_periods", "0"))) >= ECHO_DELAY_STEPS, detail
    assert int(float(ctrl.get("drive_echoes_matched", "0"))) > 0.9 * ECHO_DURATION_S * 125, detail
    assert int(float(safety.get("lag_fallbacks", "0"))) >= 1, detail
    # the launcher's line under its table says so
    line = loop_delay_line(run)
    assert line is not None, detail
    assert f"oldest command applied {ctrl['command_age_max_periods']} periods" in line, line
    kept, _, _ = _kept_real_time(plant)
    if not kept:
        # the machine's own delays on top of the fault's (the plant counts only those):
        # the figures are not the fallback's
        pytest.skip(f"the machine did not keep real time in this run: {detail}")
    # in the fallback through the fault's window (from the first echo inside it)
    from isp_core.safety import SafetyState

    ks = np.asarray(run.summary.signals_k)
    states = np.asarray(run.summary.signals["safety_state"]).reshape(-1, 2)[:, 0]
    dt_s = float(run.params["timing.control_rate_hz"]) ** -1
    inside = (ks * dt_s >= start + 0.01) & (ks * dt_s < start + length)
    share = float(np.mean(states[inside] == int(SafetyState.FALLBACK)))
    assert share > 0.9, f"FALLBACK in {share:.0%} of the fault's window: {detail}"
    log = (tmp_path / "graph" / "isp_controller.log").read_text()
    assert "FALLBACK: commands applied" in log, detail
    # ... and the gimbal held as offline with a told supervisor, far from not told
    told, not_told = (
        simulate(
            Scenario.load([scenario])
            .with_overrides("/**", {"scenario.duration_s": ECHO_DURATION_S})
            .with_overrides(
                "/**",
                {"faults.command_link.in_controller": told_, "safety.enabled": True},
            )
        ).metrics(axis=0, transient_s=1.0)[0]
        for told_ in (True, False)
    )
    detail += (
        f"; offline: told {told.tracking_error_peak_mrad:.3g} mrad, not told "
        f"{not_told.tracking_error_peak_mrad:.3g} mrad"
    )
    assert not_told.tracking_error_peak_mrad > 2.0 * told.tracking_error_peak_mrad, detail
    assert rt.tracking_error_peak_mrad <= 1.5 * told.tracking_error_peak_mrad + 0.5, detail
    assert rt.saturation_pct is not None and rt.saturation_pct < 1.0, detail
    assert safety.get("state") == "NORMAL", detail


#: A slowed controller core (soak 11, docs/STATUS.md): the controller alone stopped for
#: SLOW_STOP_S, let run for SLOW_RUN_S, over SLOW_EPISODE_S, once every SLOW_EVERY_S.
SLOW_STOP_S = 0.010
SLOW_RUN_S = 0.004
SLOW_EPISODE_S = 0.11
SLOW_EVERY_S = 2.0
SLOW_DURATION_S = 10.0
#: The plant's log line when its run starts (isp_plant_node.plant_node).
PLANT_RUNNING = "peers present: running"
#: Bound of the tracking error through the episodes: held, not lost (measured 3.3 and
#: 7.3 mrad; with the controller stopped 12 ms of every 14, commands up to 38 periods
#: old, the damping went beyond its delay margin once: 17.6 mrad).
SLOW_MAX_ERROR_MRAD = 20.0
#: Lag fallbacks an injected episode makes at most: it enters on a stop, leaves once a
#: run caught up to within half the limit, and enters again on a later stop of the
#: same episode (8 stops each). With the true lateness (sample 0 no longer the on-time
#: offset, sixteenth session) 12-15 for 3 episodes in seven runs here, 6-13 in four
#: before (the old offset read every sample 1.1 ms late: fewer exits); beyond
#: this many per episode (23 for 3 in one run on a machine that fell behind in the
#: unslowed runs too) the machine made its own.
OWN_FALLBACKS_PER_EPISODE = 5


class _SlowController(_Injector):
    """Slow the controller process of ROS domain ``domain`` in episodes: behind its
    samples, catching up in bursts, as a core the host takes away now and then.

    The episodes fall inside the run, SLOW_EVERY_S apart from SLOW_EVERY_S after the
    plant's start (its log line in ``plant_log``) to SLOW_EVERY_S before its end at
    ``duration_s``: one at the very end would leave the supervisor ramping back when
    the run stops.
    """

    episodes = 0

    def __init__(self, domain: str, plant_log: Path, duration_s: float) -> None:
        super().__init__(domain)
        self.plant_log = plant_log
        self.duration_s = duration_s

    def _plant_started(self) -> bool:
        try:
            return PLANT_RUNNING in self.plant_log.read_text(errors="replace")
        except OSError:
            return False

    def _controller(self) -> int | None:
        """The process whose executable (argv 0, or 1 after an interpreter) is
        ``isp_controller``."""
        for pid in processes_in_domain(self.domain):
            try:
                argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[:2]
            except OSError:
                continue
            if pid != os.getpid() and any(Path(a.decode()).name == "isp_controller" for a in argv):
                return pid
        return None

    def run(self) -> None:
        # bounded: done is set when the run is over, started or not
        while not self._plant_started():
            if self.done.wait(0.05):
                return
        start = time.monotonic()
        last = start + self.duration_s - SLOW_EVERY_S
        while not self.done.wait(SLOW_EVERY_S) and time.monotonic() < last:
            pid = self._controller()
            if pid is None:
                continue
            end = time.monotonic() + SLOW_EPISODE_S
            while time.monotonic() < end:
                if not _stop_for([pid], SLOW_STOP_S):
                    return  # the controller is gone
                time.sleep(SLOW_RUN_S)  # let it run (fault injection)
            self.episodes += 1


def test_a_slowed_controller_is_noticed_and_held_safe(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    """BSMC-NN, Case 1, 10 s real time, the controller alone slowed for 0.11 s every
    2 s (about 10-20 ms behind its samples, catching up in bursts: soak 11's lost window):
    the supervisor's lag fallback takes the episodes, nothing saturates or latches, the
    tracking error stays bounded, and the law comes back to NORMAL.

    Not asserted: offline quality. An episode that meets one of the base's motion
    reversals (every 0.5 s) costs tens of mrad/s: the held torque with damping rejects
    no disturbance with the commands 10-26 periods old (docs/STATUS.md); the ratio is
    in the message."""
    env = graph_env(53)
    log_dir = tmp_path_factory.mktemp("rt-slow")
    slow = _SlowController(env["ROS_DOMAIN_ID"], log_dir / "isp_plant.log", SLOW_DURATION_S)
    case = _run_case1_during(slow, SLOW_DURATION_S, log_dir, env)
    safety = case.run.summary.diagnostics.get("isp_controller: safety", {})
    fallbacks = int(float(safety.get("lag_fallbacks", "0")))
    faults = int(float(safety.get("faults_latched", "0")))
    detail = (
        f"{case.detail()}; {slow.episodes} episodes injected, {fallbacks} lag fallbacks, "
        f"{faults} faults"
    )
    # the episodes reached the run and the supervisor took them
    assert slow.episodes >= 3 and fallbacks >= slow.episodes // 2, detail
    if fallbacks > OWN_FALLBACKS_PER_EPISODE * slow.episodes + OWN_FALLBACKS_PER_EPISODE:
        # the machine itself could not keep the graph in real time beside the episodes
        # (a slow or loaded machine: the unslowed runs above skip there too)
        why = f"{fallbacks} lag fallbacks for {slow.episodes} episodes injected"
        _noticed_or_skip(case, f"the machine fell behind on its own ({why})")
    assert int(float(case.plant.get("watchdog_trips", "0"))) == 0, detail
    assert faults == 0 and safety.get("state") == "NORMAL", detail
    assert case.rt.saturation_pct is not None and case.rt.saturation_pct < 1.0, detail
    assert case.rt.tracking_error_peak_mrad < SLOW_MAX_ERROR_MRAD, detail
