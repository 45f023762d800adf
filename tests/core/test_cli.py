"""isp-sim: run directory contents, table, reproducibility record, bad input (exit 2)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
from isp_core.cli.sim import apply_sets, main, parse_controllers, parse_set
from isp_core.controllers import CONTROLLER_TYPES
from isp_core.disturbances import isolation_specs
from isp_core.metrics import isolation_curve
from isp_core.simulation import Scenario, simulate

from isp_core.config import default_config_dir

SCEN = default_config_dir() / "scenarios"
CASE1 = str(SCEN / "case1.yaml")
# 0.3 s with a 0.1 s transient; a 10 Hz base motion gives two whole periods in the window
SHORT = [
    "--duration",
    "0.3",
    "--transient",
    "0.1",
    "--set",
    "isp_swing_table:profile.case1.frequency_hz=10",
    "--jobs",
    "1",
    "--quiet",
]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _scenario(overlays: list[str], sets: list[str]) -> Scenario:
    return apply_sets(Scenario.load(overlays), sets)


@pytest.fixture(scope="module")
def case1_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("run") / "case1"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main([CASE1, "--controllers", "bsmc_nn,smc", "--out", str(out), *SHORT])
    assert rc == 0
    return out, buf.getvalue()


def test_run_directory_files_and_npz(case1_run: tuple[Path, str]) -> None:
    out, _ = case1_run
    sc = _scenario([CASE1], ["profile.case1.frequency_hz=10", "/**:scenario.duration_s=0.3"])
    res = simulate(sc.with_controller("smc"))
    with np.load(out / "timeseries_smc.npz") as z:
        keys = set(z.files)
        for key in (
            "t_s",
            "los_angle_rad",
            "los_rate_rad_s",
            "reference_rad",
            "tracking_error_rad",
            "rate_error_rad_s",
            "joint_angle_rad",
            "joint_rate_rad_s",
            "torque_cmd_nm",
            "torque_applied_nm",
            "signal_s",
            "signal_zeta",
            "signal_nn_weight_norm",
        ):
            assert key in keys, key
        assert z["t_s"].shape == (300,)
        assert z["los_angle_rad"].shape == (300, 2)
        np.testing.assert_array_equal(z["los_angle_rad"], res.los_angle_rad[0])
        np.testing.assert_array_equal(z["torque_applied_nm"], res.torque_applied_nm[0])
        np.testing.assert_array_equal(z["signal_s"], res.signals["s"][0])
        np.testing.assert_array_equal(
            z["tracking_error_rad"], res.los_angle_rad[0] - res.reference_rad[0]
        )
        assert [str(a) for a in z["axes"]] == ["elevation", "azimuth"]


def test_csv_header_units_and_rows(case1_run: tuple[Path, str]) -> None:
    out, _ = case1_run
    with (out / "timeseries_bsmc_nn.csv").open(newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    assert len(body) == 300  # one row per control step
    assert all(h.endswith("]") and " [" in h for h in header), header
    assert header[0] == "t [s]"
    for col in ("los_angle_el [rad]", "los_rate_az [rad/s]", "torque_cmd_el [N m]"):
        assert col in header
    assert any(h.startswith("nn_weight_norm_el") for h in header)
    with np.load(out / "timeseries_bsmc_nn.npz") as z:
        i = header.index("los_rate_el [rad/s]")
        col = np.array([float(r[i]) for r in body])
        np.testing.assert_allclose(col, z["los_rate_rad_s"][:, 0], rtol=1e-9, atol=1e-15)
        assert float(body[-1][0]) == pytest.approx(z["t_s"][-1])


def test_metrics_json_equals_recomputed(case1_run: tuple[Path, str]) -> None:
    out, _ = case1_run
    rec = json.loads((out / "metrics.json").read_text())
    assert rec["scenario"] == "case1"
    assert rec["seed"] == 1
    assert rec["controllers"] == ["bsmc_nn", "smc"]
    assert rec["parameter_files"][-1] == CASE1
    assert rec["parameters"]["isp_swing_table"]["profile.case1.frequency_hz"] == 10
    assert rec["isolation"]["elevation"] == {
        "base_axis": "x",
        "frequency_hz": 10.0,
        "stepped_sweep": False,
    }
    sc = _scenario([CASE1], ["profile.case1.frequency_hz=10", "/**:scenario.duration_s=0.3"])
    for ctrl in ("bsmc_nn", "smc"):
        res = simulate(sc.with_controller(ctrl))
        for axis, name in enumerate(("elevation", "azimuth")):
            hz = 10.0 if axis == 0 else None
            want = res.metrics(axis, transient_s=0.1, disturbance_hz=hz, base_axis=0)[0]
            got = rec["metrics"][ctrl][name]
            for key, value in want.to_dict().items():
                if value is None:
                    assert got[key] is None, key
                else:
                    assert got[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key
        assert rec["metrics"][ctrl]["elevation"]["isolation_db"] is not None


def test_recorded_parameters_rerun_the_case(case1_run: tuple[Path, str]) -> None:
    out, _ = case1_run
    rec = json.loads((out / "metrics.json").read_text())
    again = Scenario.load([out / "parameters.yaml"])
    assert dict(again.plant) == rec["parameters"]["isp_plant"]
    assert dict(again.controller) == rec["parameters"]["isp_controller"]
    assert dict(again.swing_table) == rec["parameters"]["isp_swing_table"]


def test_plots_are_png(case1_run: tuple[Path, str]) -> None:
    out, _ = case1_run
    pngs = sorted(out.glob("*.png"))
    names = {p.stem for p in pngs}
    for axis in ("elevation", "azimuth"):
        for q in ("angle", "rate", "tracking_error", "rate_error", "torque"):
            assert f"{axis}_{q}" in names
    for p in pngs:
        assert p.read_bytes()[:8] == PNG_MAGIC
        img = matplotlib.image.imread(p)
        assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100


def test_table_lists_every_controller(case1_run: tuple[Path, str]) -> None:
    _, text = case1_run
    assert "case1, elevation" in text and "case1, azimuth" in text
    header = [ln for ln in text.splitlines() if ln.startswith("| Metric")]
    assert len(header) == 2
    for h in header:
        cols = [c.strip() for c in h.strip("|").split("|")]
        assert cols == ["Metric", "BSMC-NN", "SMC"]
    assert "Tracking angle error, RMS (mrad)" in text


def test_sweep_isolation_curve(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    sets = [
        "profile.sweep.step_frequencies_hz=[20.0, 25.0]",
        "profile.sweep.start_time_s=0.1",
        "profile.sweep.step_cycles=4",
        "profile.sweep.step_ramp_cycles=1",
    ]
    argv = [str(SCEN / "sweep.yaml"), "--controllers", "bsmc", "--out", str(out), "--axis"]
    argv += ["elevation", "--duration", "0.4", "--transient", "0.1", "--jobs", "1", "--quiet"]
    for s in sets:
        argv += ["--set", s]
    assert main(argv) == 0
    rec = json.loads((out / "metrics.json").read_text())
    got = rec["metrics"]["bsmc"]["elevation"]["isolation_curve"]
    # independent: the stored time series and the segments worked out by hand
    # (start 0.1 s, 4 cycles per step, 1 cycle fade at both ends)
    segs = [(20.0, 0.1 + 0.05, 0.1 + 0.2 - 0.05), (25.0, 0.3 + 0.04, 0.3 + 0.16 - 0.04)]
    with np.load(out / "timeseries_bsmc.npz") as z:
        # the second steady window ends at 0.42 s, after the 0.4 s run: left out
        want = isolation_curve(
            z["t_s"], z["los_rate_rad_s"][:, 0], z["base_rate_rad_s"][:, 0], segs[:1]
        )
    assert got["frequency_hz"] == [20.0]
    assert got["isolation_db"] == pytest.approx(list(want.isolation_db[0]), rel=1e-9)
    assert any("beyond the run end" in n for n in rec["notes"])
    assert (out / "elevation_isolation.png").read_bytes()[:8] == PNG_MAGIC
    assert not (out / "azimuth_angle.png").exists()


def test_isolation_specs_per_profile() -> None:
    base = Scenario.load([CASE1]).swing_table
    specs, _ = isolation_specs(base)
    assert set(specs) == {0} and specs[0].base_axis == 0 and specs[0].frequency_hz == 1.0
    specs, _ = isolation_specs({**base, "profile.axis": "z"})
    assert set(specs) == {1} and specs[1].base_axis == 2
    swing = Scenario.load([SCEN / "swing_table.yaml"]).swing_table
    specs, _ = isolation_specs(swing)
    assert specs[0].base_axis == 0 and specs[1].base_axis == 2
    assert specs[1].frequency_hz == swing["profile.swing_table.yaw_frequency_hz"]
    sweep = Scenario.load([SCEN / "sweep.yaml"]).swing_table
    specs, _ = isolation_specs(sweep)
    assert specs[0].segments is not None
    assert [s[0] for s in specs[0].segments] == sweep["profile.sweep.step_frequencies_hz"]
    road = Scenario.load([SCEN / "road.yaml"]).swing_table
    assert isolation_specs(road)[0] == {}


def test_parse_set_and_controllers() -> None:
    assert parse_set("isp_controller:backstepping.k1=40") == (
        "isp_controller",
        "backstepping.k1",
        40,
    )
    assert parse_set("/**:scenario.initial_los_rad=[0.1, 0]") == (
        None,
        "scenario.initial_los_rad",
        [0.1, 0],
    )
    assert parse_set("profile.type=road") == (None, "profile.type", "road")
    assert parse_controllers("all") == list(CONTROLLER_TYPES)
    assert parse_controllers("smc,bsmc,smc") == ["smc", "bsmc"]
    sc = apply_sets(Scenario.load([CASE1]), ["scenario.seed=7", "backstepping.k1=40"])
    assert sc.plant["scenario.seed"] == 7 and sc.swing_table["scenario.seed"] == 7
    assert sc.controller["backstepping.k1"] == 40
    assert "backstepping.k1" not in sc.plant


def test_parallel_jobs_give_the_same_result(tmp_path: Path) -> None:
    argv = [CASE1, "--controllers", "smc,pid", "--axis", "elevation", "--no-plots", *SHORT]
    argv = [a for a in argv if a not in ("--jobs", "1")]
    assert main([*argv, "--jobs", "1", "--out", str(tmp_path / "a")]) == 0
    assert main([*argv, "--jobs", "2", "--out", str(tmp_path / "b")]) == 0
    for ctrl in ("smc", "pid"):
        with np.load(tmp_path / "a" / f"timeseries_{ctrl}.npz") as a:
            with np.load(tmp_path / "b" / f"timeseries_{ctrl}.npz") as b:
                for k in a.files:
                    np.testing.assert_array_equal(a[k], b[k])
    assert not list((tmp_path / "a").glob("*.png"))


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["/nonexistent/scenario.yaml"], "no such parameter file"),
        ([CASE1, "--controllers", "bsmc_nn,lqr"], "unknown controller 'lqr'"),
        ([CASE1, "--set", "backstepping.kk1=3"], "no node has a parameter 'backstepping.kk1'"),
        ([CASE1, "--set", "isp_plant:backstepping.k1=3"], "node isp_plant has no parameter"),
        ([CASE1, "--set", "nodeless"], "expected [NODE:]NAME=VALUE"),
        ([CASE1, "--set", "backstepping.k1=fast", "--controllers", "bsmc"], "backstepping.k1"),
        ([CASE1, "--duration", "-1"], "scenario.duration_s"),
        ([CASE1, "--duration", "0.5", "--transient", "1"], "metrics window starts at 1 s"),
        ([CASE1, "--bogus-option"], "unrecognized arguments"),
        ([CASE1, "--monte-carlo", "0", "--spread-file", "/nonexistent.yaml"], "no such"),
    ],
)
def test_bad_input_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    rc = main([*argv, "--out", str(tmp_path / "r"), "--no-plots", "--jobs", "1", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("isp-sim: error:")
    assert needle in lines[0]
    assert "Traceback" not in err


def test_python_dash_m_entry_point(tmp_path: Path) -> None:
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "isp_core.cli.sim", CASE1, "--controllers", "nope"]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "isp-sim: error: --controllers: unknown controller 'nope' "
        f"(one of {', '.join(CONTROLLER_TYPES)}, all)"
    ]
