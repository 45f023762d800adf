"""A node (and the launcher) given a params file with a typo refuses to start: exit 2."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from conftest import REPO

pytestmark = pytest.mark.ros

SCENARIO = REPO / "config" / "scenarios" / "case1.yaml"


@pytest.mark.parametrize(
    ("node", "text", "needle"),
    [
        (
            "isp_swing_table",
            "isp_swing_table:\n  ros__parameters:\n    profle:\n      type: sweep\n",
            ":4: isp_swing_table: unknown parameter 'profle.type' (did you mean 'profile'?)",
        ),
        (
            "isp_plant",
            "isp_plnt:\n  ros__parameters:\n    plant:\n      friction_enabled: false\n",
            ":1: unknown section 'isp_plnt' (did you mean 'isp_plant'?)",
        ),
    ],
)
def test_node_refuses_a_params_file_with_a_typo(
    launch: Any, tmp_path: Path, node: str, text: str, needle: str
) -> None:
    typo = tmp_path / "typo.yaml"
    typo.write_text(text, encoding="utf-8")
    proc = launch(node, SCENARIO, typo)
    assert proc.wait_exit(timeout_s=60.0) == 2, proc.output()
    lines = [ln for ln in proc.output().splitlines() if "configuration error" in ln]
    assert len(lines) == 1, proc.output()
    assert f"{typo}{needle}" in lines[0]
    assert "Traceback" not in proc.output()


def test_node_refuses_a_misspelled_dash_p(launch: Any) -> None:
    proc = launch("isp_controller", args=("-p", "backstepping.kk1:=40.0"))
    assert proc.wait_exit(timeout_s=60.0) == 2, proc.output()
    assert "did you mean 'backstepping.k1'?" in proc.output()


def test_launcher_refuses_a_scenario_with_a_typo(
    ros_env: dict[str, str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from isp_bringup.graph import main

    typo = tmp_path / "typo.yaml"
    typo.write_text(
        "isp_swing_table:\n  ros__parameters:\n    plant:\n      perturbation:\n"
        "        inertia_factor: 1.2\n",
        encoding="utf-8",
    )
    assert main(["--scenario", str(typo), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "'plant.perturbation.inertia_factor' is a parameter of isp_plant" in err[0]
    assert not (tmp_path / "run" / "isp_plant.log").exists()  # no node was started


def test_ros_args_are_read_as_rcl_reads_them(ros_env: dict[str, str]) -> None:
    from isp_ros_common.params import check_ros_args, ros_arg_overrides

    from isp_core.config import ConfigError

    argv = ["exe", "--params-file", "x", "--ros-args", "--params-file", "a", "-p", "n:=1"]
    argv += ["--log-level", "info", "--", "-p", "y:=2", "--ros-args", "--param", "m:=3"]
    assert ros_arg_overrides(argv) == (["a"], ["n:=1", "m:=3"])
    check_ros_args(["exe", "--ros-args", "-p", "use_sim_time:=true", "-p", "type:=pid"])
    check_ros_args(["exe", "--ros-args", "-p", "/isp_controller:type:=pid"])
    with pytest.raises(ConfigError, match="'type' is a parameter of isp_controller"):
        check_ros_args(["exe", "--ros-args", "-p", "isp_plant:type:=pid"])
    with pytest.raises(ConfigError, match="expected"):
        check_ros_args(["exe", "--ros-args", "-p", "type=pid"])
