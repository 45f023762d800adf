"""Replay workflows of docs/BAGS.md with real processes (isolated domain, bounded waits).

1. A recorded base motion drives the swing-table node (``profile.type: bag``) into the
   simulated plant: same base samples, same LOS as the recorded run.
2. The recorded gyro / encoder / reference streams are played (``isp_play --clock``)
   into a controller of another type; its commands equal an offline open-loop
   evaluation of that controller on the same samples.
3. ``isp-sim --from-bag`` re-runs the recorded scenario from the bag's ``isp_params``
   and gives the bag's LOS.

One lock-step run is recorded (module fixture) and used by all three.
"""

from __future__ import annotations

import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import (
    REPO,
    _require_build,
    find_executable,
    stop_process,
    write_params,
)

pytestmark = pytest.mark.ros

SCENARIO = REPO / "config" / "scenarios" / "case1.yaml"
DURATION_S = 0.4  # replays
N_STEPS = round(DURATION_S * 1000)
# The recording is longer than the replays: isp_record --stop-after closes the bag at the
# last truth sample, and under load the other topics' last samples may still be queued.
RECORD_S = 0.5
WAIT_S = 60.0


def _graph(
    log_dir: Path, bag_dir: Path, duration_s: float, extra: dict[str, str] | None = None
) -> Any:
    """run_graph in lock-step, in a domain of its own, recording a bag."""
    from conftest import graph_env
    from isp_bringup.graph import run_graph

    # Base motion and reference writers keep ros.qos.stream_depth (100) samples: under
    # load the recorder can fall that far behind and lose some (a gap); keep them all.
    params = {"ros.qos.stream_depth": str(10 * N_STEPS), **(extra or {})}
    run = run_graph(
        SCENARIO,
        mode="lockstep",
        duration_s=duration_s,
        log_dir=log_dir,
        extra_params=params,
        timeout_s=120.0,
        bag_dir=bag_dir,
        env=graph_env(50),
    )
    assert run.ok, run.message
    return run


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, Path]:
    """A short lock-step run of case 1, recorded into a bag with its parameters."""
    _require_build()
    missing = ""
    for _attempt in range(2):
        d = tmp_path_factory.mktemp("recorded")
        run = _graph(d / "logs", d / "bag", RECORD_S)
        missing = _incomplete(d / "bag")
        if not missing:
            return run, d / "bag"
        # isp_record lost messages (a machine overloaded by other work): one more take
    pytest.fail(f"the recorded bag misses samples the replays need: {missing}")


def _incomplete(bag: Path) -> str:
    """What the bag lacks of samples k = 0 .. N_STEPS (empty: complete)."""
    from isp_core.bag import BagReader

    want = {
        "/isp/gyro": range(N_STEPS + 1),
        "/isp/joint_states": range(0, N_STEPS + 1, 8),
        "/isp/reference": range(N_STEPS + 1),
        "/isp/base/motion": range(N_STEPS + 1),
        "/isp/torque_command": range(N_STEPS),
    }
    seen: dict[str, set[int]] = {t: set() for t in want}
    per_sample = [t for t in want if t not in ("/isp/reference", "/isp/base/motion")]
    with BagReader(bag) as r:
        for topic, _log, m in r.decoded(per_sample):
            st = m.header.stamp
            seen[topic].add((int(st.sec) * 10**9 + int(st.nanosec)) // 1_000_000)
    seen["/isp/reference"] = {t // 1_000_000 for t in _reference_stream(bag)}  # blocks
    seen["/isp/base/motion"] = {t // 1_000_000 for t in _base_stream(bag)}
    gaps = {t: sorted(set(ks) - seen[t])[:3] for t, ks in want.items()}
    return ", ".join(f"{t} k={g}" for t, g in gaps.items() if g)


def _stream(bag: Path, topic: str, fields: Any) -> dict[int, np.ndarray]:
    """stamp [ns] -> values of one topic of a bag (decoded by isp_core.bag)."""
    from isp_core.bag import BagReader

    out: dict[int, np.ndarray] = {}
    with BagReader(bag) as r:
        for _t, _log, m in r.decoded([topic]):
            st = m.header.stamp
            out[int(st.sec) * 10**9 + int(st.nanosec)] = np.asarray(fields(m), dtype=np.float64)
    return out


def _points_stream(bag: Path, topic: str, fields: Any) -> dict[int, np.ndarray]:
    """stamp [ns] -> ``fields(point)`` of every point of a trajectory topic (blocks)."""
    from isp_core.bag import BagReader

    out: dict[int, np.ndarray] = {}
    with BagReader(bag) as r:
        for _t, _log, m in r.decoded([topic]):
            st = m.header.stamp
            t0 = int(st.sec) * 10**9 + int(st.nanosec)
            for p in m.points:
                d = p.time_from_start
                out[t0 + int(d.sec) * 10**9 + int(d.nanosec)] = np.asarray(fields(p))
    return out


def _reference_stream(bag: Path) -> dict[int, np.ndarray]:
    """stamp [ns] -> [angle, rate, accel] of every reference point."""
    return _points_stream(
        bag, "/isp/reference", lambda p: [*p.positions, *p.velocities, *p.accelerations]
    )


def _base_stream(bag: Path) -> dict[int, np.ndarray]:
    """stamp [ns] -> [quat, rate, specific force] of every base-motion point."""

    def fields(p: Any) -> list[float]:
        o, w, a = p.transforms[0].rotation, p.velocities[0].angular, p.accelerations[0].linear
        return [o.x, o.y, o.z, o.w, w.x, w.y, w.z, a.x, a.y, a.z]

    return _points_stream(bag, "/isp/base/motion", fields)


def _truth_los(bag: Path, duration_s: float) -> np.ndarray:
    """Truth row ``los_rad`` of samples k = 0 .. n (every one: the recorder counts them)."""
    from isp_core.bag import BagReader
    from isp_ros_common.wire import read_multiarray

    los: dict[int, np.ndarray] = {}
    with BagReader(bag) as r:
        for _t, _log, m in r.decoded(["/isp/truth"]):
            for t_s, rows in read_multiarray(m):  # a block of samples
                los[round(t_s * 1000)] = rows["los_rad"]
    n = round(duration_s * 1000)
    assert sorted(los) == list(range(n + 1)), f"{bag}: truth samples missing"
    return np.array([los[k] for k in range(n + 1)])


# Process timing under load (two graph runs back to back on a loaded machine): a failed
# attempt is retried (three in all); a run that never works still fails.
@pytest.mark.flaky(reruns=2)
def test_1_recorded_base_motion_drives_the_swing_table(
    recorded: tuple[Any, Path], tmp_path: Path
) -> None:
    run1, bag1 = recorded
    extra = {"profile.type": "bag", "profile.bag.path": str(bag1)}
    run2 = _graph(tmp_path / "logs", tmp_path / "bag2", DURATION_S, extra)
    base1 = _base_stream(bag1)
    base2 = _base_stream(tmp_path / "bag2")
    grid = [k * 1_000_000 for k in range(N_STEPS + 1)]
    assert set(grid) <= set(base1)
    # the second bag's base stream (its tail may be cut by --stop-after, see RECORD_S)
    got = sorted(base2)
    assert got == grid[: len(got)] and len(got) > N_STEPS // 2
    for t in got:  # what the swing table published is the recording, bit for bit
        np.testing.assert_array_equal(base2[t], base1[t])
    # the plant saw the same base motion: the same LOS as the recorded run (the truth
    # streams of both bags: complete, --stop-after counts them)
    los1, los2 = _truth_los(bag1, RECORD_S), _truth_los(tmp_path / "bag2", DURATION_S)
    np.testing.assert_allclose(los2, los1[: N_STEPS + 1], rtol=0, atol=1e-9)
    assert np.ptp(los1[:, 0]) > 1e-3 and np.ptp([base1[t][4] for t in grid]) > 1e-3
    assert run1.ok and run2.ok


def _tool(env: dict[str, str], exe: str, args: list[str], log: Path) -> subprocess.Popen[bytes]:
    with open(log, "wb") as out:
        return subprocess.Popen(
            [str(find_executable("isp_recorder", exe, env)), *args],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )


@pytest.fixture
def procs() -> Iterator[list[subprocess.Popen[bytes]]]:
    started: list[subprocess.Popen[bytes]] = []
    yield started
    for p in started:
        stop_process(p, grace_s=2.0, term_s=2.0)


def _open_loop(bag: Path, controller_type: str) -> np.ndarray:
    """The controller stepped offline over the bag's gyro, encoder and reference samples."""
    from isp_core.controllers import make_controller
    from isp_core.kinematics import JOINT_NAMES
    from isp_core.recorded_motion import bag_run_params
    from isp_core.trajectory import ReferenceSample

    flat = {**bag_run_params(bag), "type": controller_type}
    gyro = _stream(
        bag,
        "/isp/gyro",
        lambda m: [m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z],
    )

    def enc_fields(m: Any) -> list[float]:
        assert list(m.name) == list(JOINT_NAMES)
        return list(m.position)

    enc = _stream(bag, "/isp/joint_states", enc_fields)
    ref = _reference_stream(bag)
    ctrl = make_controller(flat, 1)
    dt = 1.0 / float(flat["timing.control_rate_hz"])
    ctrl.reset(np.asarray(flat["scenario.initial_los_rad"], dtype=np.float64)[None], enc[0][None])
    out = np.empty((N_STEPS, 2))
    for k in range(N_STEPS):
        t = k * 1_000_000
        r = ref[t]
        step = ctrl.step(
            k * dt,
            gyro[t][None],
            enc[t][None] if t in enc else None,
            ReferenceSample(r[None, 0:2], r[None, 2:4], r[None, 4:6]),
        )
        out[k] = step.torque_sat_nm[0]
    return out


# Process timing under load (a recorder starting late, a reader queue overflowing): a
# failed attempt is retried (three in all); a replay that never works still fails.
@pytest.mark.flaky(reruns=2)
def test_2_recorded_sensors_replayed_into_another_controller(
    recorded: tuple[Any, Path],
    ros_env: dict[str, str],
    launch: Any,
    procs: list[subprocess.Popen[bytes]],
    tmp_path: Path,
) -> None:
    from isp_core.recorded_motion import bag_run_params

    _run1, bag1 = recorded
    other = "smc" if bag_run_params(bag1)["type"] != "smc" else "pid"
    over = write_params(
        tmp_path / "over.yaml",
        {
            "type": other,
            "scenario.duration_s": DURATION_S,
            "ros.wait_for_recorder": False,
        },
    )
    ctrl = launch("isp_controller", SCENARIO, over, args=("-p", "use_sim_time:=true"))
    cmds = tmp_path / "commands"
    rec = _tool(
        ros_env,
        "isp_record",
        [
            "-o",
            str(cmds),
            "--topics",
            "/isp/torque_command",
            "--stop-after",
            f"/isp/torque_command:{N_STEPS}",
            "--ros-args",
            "-p",
            "use_sim_time:=true",
        ],
        tmp_path / "rec.log",
    )
    procs.append(rec)
    # A reader that has not matched the player's writer on its own side drops the first
    # samples, which the player cannot see; the controller creates its command
    # publisher only once its inputs matched, and the command recorder announces itself
    # (isp/recorder/ready) once it matched that publisher: the player waits for both.
    play = _tool(
        ros_env,
        "isp_play",
        [
            str(bag1),
            "--topics",
            "/isp/gyro",
            "/isp/joint_states",
            "/isp/reference",
            "--clock",
            "--rate",
            "1.0",  # with the controller's default reader depth (ros.qos.sensor_depth)
            "--wait-for-subscribers",
            str(WAIT_S),
            "--wait-for-publisher",
            "/isp/torque_command",
            "--wait-for-publisher",
            "/isp/recorder/ready",
        ],
        tmp_path / "play.log",
    )
    procs.append(play)
    assert play.wait(timeout=WAIT_S) == 0, (tmp_path / "play.log").read_text()[-2000:]
    assert rec.wait(timeout=WAIT_S) == 0, (tmp_path / "rec.log").read_text()[-2000:]
    assert ctrl.proc.poll() is None, ctrl.output()[-2000:]
    got = _stream(cmds, "/isp/torque_command", lambda m: list(m.effort))
    # every replayed step answered (the recorder drains after its stop count, so it may
    # also hold answers to the bag's later samples)
    assert sorted(got)[:N_STEPS] == [k * 1_000_000 for k in range(N_STEPS)]
    replayed = np.array([got[k * 1_000_000] for k in range(N_STEPS)])
    offline = _open_loop(bag1, other)
    np.testing.assert_allclose(replayed, offline, rtol=0, atol=1e-9)
    recorded_cmd = _stream(bag1, "/isp/torque_command", lambda m: list(m.effort))
    original = np.array([recorded_cmd[k * 1_000_000] for k in range(N_STEPS)])
    assert np.abs(replayed - original).max() > 1e-6  # really another controller


def test_3_isp_sim_from_bag_reproduces_the_recorded_los(
    recorded: tuple[Any, Path], tmp_path: Path
) -> None:
    from isp_core.cli import sim
    from isp_core.recorded_motion import bag_run_params

    _run1, bag1 = recorded
    n = round(RECORD_S * 1000)
    recorded_los = _truth_los(bag1, RECORD_S)[:n]
    out = tmp_path / "rerun"
    argv = ["--from-bag", str(bag1), "--out", str(out), "--no-plots", "--quiet"]
    assert sim.main([*argv, "--transient", "0.1"]) == 0
    ts = np.load(out / f"timeseries_{bag_run_params(bag1)['type']}.npz")
    np.testing.assert_allclose(ts["los_angle_rad"], recorded_los, rtol=0, atol=1e-9)
    assert np.ptp(recorded_los[:, 0]) > 1e-3
