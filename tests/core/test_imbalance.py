"""Mass imbalance: static torque by hand, reduction to Eq. 23, azimuth projection."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from isp_core.imbalance import ImbalanceParams, imbalance_torque, pivot_specific_force

from isp_core.config import load_node_params

CONFIG = Path(__file__).resolve().parents[2] / "config"
G = 9.80665


def _params(**kw: object) -> ImbalanceParams:
    base = ImbalanceParams(
        enabled=True,
        inner_mass_kg=3.5,
        inner_cg_offset_m=np.array([0.0, 2e-3, 0.0]),
        outer_mass_kg=0.0,
        outer_cg_offset_m=np.zeros(3),
        pivot_offset_b_m=np.zeros(3),
    )
    return ImbalanceParams(**{**base.__dict__, **kw})  # type: ignore[arg-type]


def test_config_loads() -> None:
    flat = load_node_params("isp_plant", files=[CONFIG / "gimbal.yaml", CONFIG / "plant.yaml"])
    p = ImbalanceParams.from_params(flat)
    assert p.inner_mass_kg == 3.5 and np.linalg.norm(p.inner_cg_offset_m) < 3e-3


def test_static_torque_level_and_tilted() -> None:
    p = _params()
    f = np.array([[0.0, 0.0, G]] * 2)
    q = np.array([[0.0, 0.0], [0.4, 1.0]])
    tau = imbalance_torque(p, q, f)
    # CG 2 mm ahead along the boresight: gravity pulls the nose down, torque -m g r cos(tp)
    np.testing.assert_allclose(tau[:, 0], -3.5 * G * 2e-3 * np.cos(q[:, 0]), rtol=1e-12)
    np.testing.assert_allclose(tau[:, 1], 0.0, atol=1e-15)  # vertical gravity, z_A vertical


def test_reduces_to_eq23() -> None:
    """Base pitching about x_B (the elevation axis at theta_a = 0) with rate th_d about a
    centre r0 below the pivot, vertical acceleration a_z, LOS held level (theta_p = -th_b):
    tau = -[m r1 (g + a_z) - m r0 r1 th_d^2 cos(th_b)]  (Eq. 23, delta = 0)."""
    m, r1, r0, a_z = 3.5, 2e-3, 0.2, 1.7
    p = _params(pivot_offset_b_m=np.array([0.0, 0.0, r0]))
    th_b = np.array([0.0, 0.3, -0.5])
    th_d = np.array([2.0, -1.5, 3.0])
    n = th_b.size
    # specific force at the base origin in B: (g + a_z) vertical in G, rotated into B
    f_g = np.array([0.0, 0.0, G + a_z])
    f_b = np.stack(
        [
            [f_g[0], c * f_g[1] + s * f_g[2], -s * f_g[1] + c * f_g[2]]
            for c, s in zip(np.cos(th_b), np.sin(th_b), strict=True)
        ]
    )
    w_b = np.column_stack([th_d, np.zeros(n), np.zeros(n)])
    f_piv = pivot_specific_force(f_b, w_b, np.zeros((n, 3)), p.pivot_offset_b_m)
    q = np.column_stack([-th_b, np.zeros(n)])
    tau = imbalance_torque(p, q, f_piv)[:, 0]
    eq23 = m * r1 * (G + a_z) - m * r0 * r1 * th_d**2 * np.cos(th_b)
    np.testing.assert_allclose(tau, -eq23, rtol=1e-12)


def test_azimuth_torque_when_base_tilted() -> None:
    # Outer CG 1 mm along x_A, base rolled by phi about x_B: gravity in B has a y part
    phi = 0.2
    p = _params(inner_mass_kg=0.0, outer_mass_kg=2.0, outer_cg_offset_m=np.array([1e-3, 0.0, 0.0]))
    f_b = np.array([[0.0, G * np.sin(phi), G * np.cos(phi)]])
    tau = imbalance_torque(p, np.array([[0.0, 0.0]]), f_b)
    # r x (-m f), z component: -m (r_x f_y) ; independent of theta_p
    assert tau[0, 1] == pytest.approx(-2.0 * 1e-3 * G * np.sin(phi), rel=1e-12)
    off = imbalance_torque(_params(enabled=False), np.zeros((1, 2)), f_b)
    np.testing.assert_array_equal(off, 0.0)
