"""The three-node graph against the contract of docs/INTERFACES.md (real processes)."""

from __future__ import annotations

import signal
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, bag_arrays, processes_in_domain, write_params

pytestmark = pytest.mark.ros

SCENARIO = REPO / "config" / "scenarios" / "case1.yaml"
DURATION_S = 0.8


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory: pytest.TempPathFactory) -> object:
    """One lock-step run of the graph through the launcher's API (recording all topics)."""
    from conftest import graph_env
    from isp_bringup.graph import run_graph

    return run_graph(
        SCENARIO,
        mode="lockstep",
        duration_s=DURATION_S,
        log_dir=tmp_path_factory.mktemp("graph"),
        record_all=True,
        timeout_s=120.0,
        env=graph_env(50),
    )


def test_lockstep_completes_and_nodes_exit_cleanly(lockstep_run: object) -> None:
    run = lockstep_run
    assert run.ok, run.message  # type: ignore[attr-defined]
    codes = {"isp_record": 0, "isp_plant": 0, "isp_controller": 0, "isp_swing_table": 0}
    assert run.exit_codes == codes  # type: ignore[attr-defined]


def test_lockstep_rates_in_sim_time(lockstep_run: object) -> None:
    arr = bag_arrays(lockstep_run.bag)  # type: ignore[attr-defined]
    n = round(DURATION_S * 1000)
    # gyro: every 1 ms of sim time, exactly once; encoder: every 8th sample (125 Hz)
    assert sorted(arr["gyro_k"].tolist()) == list(range(n + 1))
    assert sorted(arr["encoder_k"].tolist()) == list(range(0, n + 1, 8))
    assert arr["k"].tolist() == list(range(n + 1))
    np.testing.assert_array_equal(arr["t_s"], np.arange(n + 1) * 1e-3)
    # one command per sample, stamped with the sample it answers
    assert arr["command_k"].tolist()[:n] == list(range(n))


def test_lockstep_equals_offline_simulation(lockstep_run: object) -> None:
    from isp_core.simulation import Scenario, simulate

    arr = bag_arrays(lockstep_run.bag)  # type: ignore[attr-defined]
    scen = Scenario.load([SCENARIO]).with_overrides("/**", {"scenario.duration_s": DURATION_S})
    off = simulate(scen)
    n = off.t_s.shape[0]  # offline records k = 0 .. n-1, the graph also k = n
    los = off.los_angle_rad[0]
    err = np.abs(arr["los_rad"][:n] - los).max()
    assert err <= 1e-9, f"graph LOS differs from the offline simulation by {err:.3g} rad"
    # the commands that crossed the topic are the offline T_u, sample by sample
    np.testing.assert_allclose(arr["command_nm"][:n], off.torque_sent_nm[0], rtol=0, atol=1e-12)
    # and the run is not trivial: the LOS actually moved
    assert np.ptp(los[:, 0]) > 1e-3


def test_metrics_table_from_topics(lockstep_run: object) -> None:
    from isp_bringup.graph import metrics_table

    table = metrics_table(lockstep_run)  # type: ignore[arg-type]
    assert "Tracking angle error, RMS (mrad)" in table
    assert "elevation" in table and "azimuth" in table


@pytest.mark.parametrize("name", ["isp_plant", "isp_controller", "isp_swing_table"])
def test_node_alone_waits_then_stops_on_sigint(launch: object, name: str) -> None:
    node = launch(name)  # type: ignore[operator]
    node.wait_for(r"waiting for", timeout_s=30.0)
    assert node.proc.poll() is None, "a node without peers must wait, not exit"
    node.signal(signal.SIGINT)
    assert node.wait_exit(timeout_s=10.0) == 0


def test_sigterm_exit_code_zero(launch: object) -> None:
    node = launch("isp_plant")  # type: ignore[operator]
    node.wait_for(r"waiting for", timeout_s=30.0)
    node.signal(signal.SIGTERM)
    assert node.wait_exit(timeout_s=10.0) == 0


def test_controller_killed_mid_run_gives_bounded_error(launch: object, tmp_path: Path) -> None:
    over = write_params(
        tmp_path / "over.yaml", {"scenario.duration_s": 100.0, "ros.peer_timeout_s": 1.0}
    )
    scen = SCENARIO
    plant = launch("isp_plant", scen, over)  # type: ignore[operator]
    ctrl = launch("isp_controller", scen, over)  # type: ignore[operator]
    table = launch("isp_swing_table", scen, over)  # type: ignore[operator]
    plant.wait_for(r"peers present: running", timeout_s=60.0)
    ctrl.signal(signal.SIGKILL)
    code = plant.wait_exit(timeout_s=15.0)
    assert code == 3, plant.output()[-2000:]
    assert "did not arrive within ros.peer_timeout_s" in plant.output()
    # the swing table notices the plant's end the same way
    assert table.wait_exit(timeout_s=15.0) == 3


def test_launcher_ctrl_c_stops_everything(ros_env: dict[str, str], tmp_path: Path) -> None:
    import os
    import subprocess
    import sys
    import time

    log = tmp_path / "launcher.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "isp_bringup.graph",
                "--scenario",
                str(SCENARIO),
                "--duration",
                "100",
                "--out",
                str(tmp_path / "run"),
            ],
            env=ros_env,
            stdout=out,
            stderr=subprocess.STDOUT,
            cwd=REPO,
        )
    try:
        deadline = time.monotonic() + 60.0
        plant_log = tmp_path / "run" / "isp_plant.log"
        while time.monotonic() < deadline:
            if plant_log.is_file() and "peers present: running" in plant_log.read_text():
                break
            assert proc.poll() is None, log.read_text()
            time.sleep(0.1)  # polling an observable condition
        else:
            pytest.fail("the graph did not start running:\n" + log.read_text())
        assert len(processes_in_domain(ros_env["ROS_DOMAIN_ID"])) >= 4
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20.0) == 130, log.read_text()
        assert processes_in_domain(ros_env["ROS_DOMAIN_ID"]) == [], "children left running"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)
        for pid in processes_in_domain(ros_env["ROS_DOMAIN_ID"]):
            os.kill(pid, signal.SIGKILL)
