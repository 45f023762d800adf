"""Fault injection: each fault has its intended effect, is seeded and per member."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from isp_core.faults import FAULT_NAMES, FaultInjector, FaultParams, make_fault_injector
from isp_core.plant import GimbalPlant, Perturbation, PlantParams, level_base
from isp_core.simulation import Scenario, simulate

from isp_core.config import load_node_params

CONFIG = Path(__file__).resolve().parents[2] / "config"
SCEN = CONFIG / "scenarios"
DT = 1e-3


def _flat(**over: Any) -> dict[str, Any]:
    flat = load_node_params("isp_plant")
    flat.update({f"faults.{k}": v for k, v in over.items()})
    return flat


def _inj(n: int = 1, seed: int = 3, members: list[int] | None = None, **over: Any) -> FaultInjector:
    return FaultInjector(FaultParams.from_params(_flat(**over)), n, DT, seed, members)


def test_all_disabled_by_default() -> None:
    flat = load_node_params("isp_plant")
    assert make_fault_injector(flat, 1, DT, 1) is None
    assert not FaultParams.from_params(flat).any_enabled
    assert make_fault_injector({"x": 1}, 1, DT, 1) is None  # no faults.* at all


def _gyro_run(inj: FaultInjector, steps: int, n: int = 1) -> np.ndarray:
    return np.array([inj.on_gyro(k, k * DT, np.zeros((n, 3))) for k in range(steps)])


def test_noise_burst_only_in_window_with_sigma() -> None:
    inj = _inj(
        **{
            "gyro_noise_burst.enabled": True,
            "gyro_noise_burst.start_s": 0.5,
            "gyro_noise_burst.duration_s": 1.0,
            "gyro_noise_burst.sigma_rad_s": 0.02,
        }
    )
    y = _gyro_run(inj, 2000)[:, 0, :]
    assert np.all(y[:500] == 0.0) and np.all(y[1500:] == 0.0)
    # 3000 draws: the sample std is within 5 % of sigma (chi-square, ~4 sigma)
    assert np.std(y[500:1500]) == pytest.approx(0.02, rel=0.05)


def test_spikes_rate_axis_and_amplitude() -> None:
    inj = _inj(
        **{
            "gyro_spikes.enabled": True,
            "gyro_spikes.start_s": 0.0,
            "gyro_spikes.rate_hz": 50.0,
            "gyro_spikes.amplitude_rad_s": 0.7,
        }
    )
    y = _gyro_run(inj, 10000)[:, 0, :]
    nz = y != 0.0
    assert nz.sum(axis=1).max() == 1  # one axis per spike
    np.testing.assert_allclose(np.abs(y[nz]), 0.7)
    count = int(nz.sum())  # Binomial(10000, 0.05): mean 500, sd 21.8
    assert abs(count - 500) < 5 * 21.8 and count == inj.counts["gyro_spikes"]
    assert (y[nz] > 0).any() and (y[nz] < 0).any() and nz.any(axis=0).all()


def test_bias_step_exact() -> None:
    inj = _inj(
        **{
            "gyro_bias_step.enabled": True,
            "gyro_bias_step.start_s": 0.1,
            "gyro_bias_step.duration_s": 0.1,
            "gyro_bias_step.bias_rad_s": [0.1, -0.2, 0.3],
        }
    )
    y = _gyro_run(inj, 300)[:, 0, :]
    np.testing.assert_array_equal(y[100:200], np.tile([0.1, -0.2, 0.3], (100, 1)))
    assert np.all(y[:100] == 0.0) and np.all(y[200:] == 0.0)


@pytest.mark.parametrize("mode", ["nan", "hold"])
def test_dropout_modes(mode: str) -> None:
    inj = _inj(
        **{
            "gyro_dropout.enabled": True,
            "gyro_dropout.start_s": 0.01,
            "gyro_dropout.duration_s": 0.005,
            "gyro_dropout.mode": mode,
        }
    )
    out = [inj.on_gyro(k, k * DT, np.full((1, 3), float(k))) for k in range(20)]
    y = np.array(out)[:, 0, 0]
    assert list(y[:10]) == list(range(10)) and list(y[15:]) == list(range(15, 20))
    if mode == "nan":
        assert np.isnan(y[10:15]).all()
    else:
        np.testing.assert_array_equal(y[10:15], 9.0)
    assert inj.counts["gyro_dropouts"] == 5


def test_encoder_stuck_freezes_last_reading() -> None:
    inj = _inj(
        **{
            "encoder_stuck.enabled": True,
            "encoder_stuck.start_s": 0.016,
            "encoder_stuck.duration_s": 0.02,
        }
    )
    got = []
    for k in range(64):
        enc = np.array([[k * 1.0, -k * 1.0]]) if k % 8 == 0 else None
        e = inj.on_encoder(k, k * DT, enc)
        assert (e is None) == (enc is None)
        if e is not None:
            got.append(e[0, 0])
    # samples at k = 0, 8 pass; 16, 24, 32 (t < 0.036) frozen at 8; 40.. pass again
    assert got == [0.0, 8.0, 8.0, 8.0, 8.0, 40.0, 48.0, 56.0]


def test_command_delay_exact_and_loss_holds() -> None:
    inj = _inj(
        **{
            "command_link.enabled": True,
            "command_link.delay_steps": 3,
            "command_link.jitter_steps": 0,
            "command_link.loss_probability": 0.0,
        }
    )
    out = [inj.on_command(k, k * DT, np.full((1, 2), k + 1.0))[0, 0] for k in range(10)]
    assert out == [0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    inj = _inj(
        **{
            "command_link.enabled": True,
            "command_link.start_s": 0.005,
            "command_link.delay_steps": 0,
            "command_link.loss_probability": 1.0,
        }
    )
    out = [inj.on_command(k, k * DT, np.full((1, 2), k + 1.0))[0, 0] for k in range(10)]
    assert out == [1.0, 2.0, 3.0, 4.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0]


def test_command_jitter_lag_bounded_and_never_older() -> None:
    inj = _inj(
        n=4,
        **{
            "command_link.enabled": True,
            "command_link.delay_steps": 1,
            "command_link.jitter_steps": 3,
            "command_link.loss_probability": 0.1,
        },
    )
    stamps = []
    for k in range(2000):
        stamps.append(inj.on_command(k, k * DT, np.full((4, 2), float(k)))[:, 0])
    s = np.array(stamps)[10:]
    lag = np.arange(10, 2000)[:, None] - s
    assert np.all(np.diff(s, axis=0) >= 0)  # an older command never replaces a newer
    assert lag.min() >= 1 and lag.max() > 4  # lag >= delay; losses make it longer sometimes
    assert set(np.unique(lag[lag <= 4])) == {1, 2, 3, 4}  # every jitter value occurs


def test_param_drift_matches_a_plant_built_with_the_factors() -> None:
    inj = _inj(
        **{
            "param_drift.enabled": True,
            "param_drift.start_s": 0.1,
            "param_drift.duration_s": 0.2,
            "param_drift.inertia_rate_per_s": 0.5,
            "param_drift.friction_rate_per_s": 1.0,
            "param_drift.imbalance_rate_per_s": -2.0,
        }
    )
    nom = Perturbation(np.array([1.0]), np.array([1.5]), np.array([1.0]))
    assert inj.on_params(0.05, nom) is None
    p = inj.on_params(0.2, nom)
    assert p is not None
    np.testing.assert_allclose(
        [p.inertia_factor[0], p.friction_factor[0], p.imbalance_factor[0]], [1.05, 1.65, 0.8]
    )
    end = inj.on_params(0.5, nom)
    assert end is not None and end.friction_factor[0] == pytest.approx(1.8)
    assert inj.on_params(0.6, nom) is None  # unchanged after the window
    params = PlantParams.from_params(load_node_params("isp_plant"))
    a = GimbalPlant(params, 1)
    b = GimbalPlant(params, 1, p)
    base = level_base(1)
    for pl in (a, b):
        pl.reset(np.array([[0.1, 0.0]]), np.array([[0.3, 0.2]]), base)
    a.set_perturbation(p)
    for _ in range(50):
        ta = a.step(np.array([[0.1, -0.05]]), base, base)
        tb = b.step(np.array([[0.1, -0.05]]), base, base)
    np.testing.assert_array_equal(ta.joint_angles_rad, tb.joint_angles_rad)


def _all_random(n: int, seed: int, members: list[int] | None) -> FaultInjector:
    return _inj(
        n=n,
        seed=seed,
        members=members,
        **{
            "gyro_noise_burst.enabled": True,
            "gyro_spikes.enabled": True,
            "gyro_spikes.start_s": 0.0,
            "gyro_spikes.rate_hz": 100.0,
            "gyro_noise_burst.start_s": 0.0,
            "gyro_dropout.enabled": True,
            "gyro_dropout.start_s": 0.0,
            "gyro_dropout.probability": 0.05,
        },
    )


def test_seeded_reproducible_and_per_member() -> None:
    a = _gyro_run(_all_random(3, 5, None), 500, 3)
    b = _gyro_run(_all_random(3, 5, None), 500, 3)
    c = _gyro_run(_all_random(3, 6, None), 500, 3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(np.nan_to_num(a), np.nan_to_num(c))
    single = _gyro_run(_all_random(1, 5, [2]), 500, 1)
    np.testing.assert_array_equal(a[:, 2:3], single)
    # an enabled fault outside its window draws but adds nothing, and does not shift the others
    lone = _gyro_run(
        _inj(
            seed=5,
            **{
                "gyro_spikes.enabled": True,
                "gyro_spikes.start_s": 0.0,
                "gyro_spikes.rate_hz": 100.0,
            },
        ),
        500,
    )
    both = _gyro_run(
        _inj(
            seed=5,
            **{
                "gyro_spikes.enabled": True,
                "gyro_spikes.start_s": 0.0,
                "gyro_spikes.rate_hz": 100.0,
                "gyro_noise_burst.enabled": True,
                "gyro_noise_burst.start_s": 9.0,
            },
        ),
        500,
    )
    np.testing.assert_array_equal(lone, both)


def _short(path: Path, dur: float = 0.6) -> Scenario:
    return Scenario.load([path]).with_overrides("/**", {"scenario.duration_s": dur})


def test_simulate_unchanged_when_faults_outside_run() -> None:
    sc = _short(SCEN / "case1.yaml", 0.3)
    ref = simulate(sc)
    late = {f"faults.{n}.start_s": 100.0 for n in FAULT_NAMES}
    late.update({f"faults.{n}.enabled": True for n in FAULT_NAMES})
    late["faults.gyro_dropout.mode"] = "hold"
    got = simulate(sc.with_overrides("isp_plant", late))
    for name in ("los_angle_rad", "gyro_rad_s", "torque_applied_nm"):
        np.testing.assert_array_equal(getattr(ref, name), getattr(got, name))


@pytest.mark.parametrize("name", sorted(p.stem for p in SCEN.glob("faults_*.yaml")))
def test_fault_scenarios_run_and_act(name: str) -> None:
    sc = Scenario.load([SCEN / f"{name}.yaml"])
    # move every fault window to 0.1 s so a short run shows it
    starts = {k: 0.1 for k in sc.plant if k.startswith("faults.") and k.endswith(".start_s")}
    sc = sc.with_overrides("isp_plant", starts).with_overrides("/**", {"scenario.duration_s": 0.4})
    clean = sc.with_overrides("isp_plant", {f"faults.{n}.enabled": False for n in FAULT_NAMES})
    a, b = simulate(sc), simulate(clean)
    assert np.isfinite(a.torque_sent_nm).all() and a.safety_state is not None
    assert not np.array_equal(a.los_angle_rad, b.los_angle_rad)  # the fault acted
    np.testing.assert_array_equal(a.los_angle_rad[:, :100], b.los_angle_rad[:, :100])
