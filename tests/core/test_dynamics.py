"""Rigid-body dynamics: mass matrix, Lagrangian cross-check, reduction to Eqs. 9-12."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from isp_core.dynamics import (
    GimbalInertia,
    bias_torques,
    dynamics_terms,
    joint_accelerations,
    kinetic_energy,
    mass_matrix,
)

from isp_core import kinematics as kin
from isp_core.config import ConfigError, load_node_params

CONFIG = Path(__file__).resolve().parents[2] / "config"
RNG = np.random.default_rng(3)


def _inertia() -> GimbalInertia:
    return GimbalInertia.from_params(load_node_params("isp_plant", files=[CONFIG / "gimbal.yaml"]))


def _sym(d: tuple[float, float, float], o: tuple[float, float, float]) -> np.ndarray:
    xx, yy, zz = d
    xy, xz, yz = o
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def _strong_inertia() -> GimbalInertia:
    """Large products of inertia, so every coupling term matters in the checks."""
    return GimbalInertia(
        inner=_sym((4e-3, 4.8e-3, 4.9e-3), (4e-4, -3e-4, 5e-4)),
        outer=_sym((6.4e-3, 8.3e-3, 9.8e-3), (6e-4, 4e-4, -5e-4)),
    )


def test_mass_matrix_symmetric_positive_definite() -> None:
    q = np.column_stack([RNG.uniform(-3, 3, 200), RNG.uniform(-3, 3, 200)])
    for inertia in (_inertia(), _strong_inertia()):
        m = mass_matrix(inertia, q)
        np.testing.assert_allclose(m, np.swapaxes(m, 1, 2))
        assert np.linalg.eigvalsh(m).min() > 0.0


def test_mass_matrix_is_hessian_of_kinetic_energy() -> None:
    inertia = _strong_inertia()
    q = np.array([[0.7, -1.2]])
    m = mass_matrix(inertia, q)[0]
    # T is quadratic in qd (base at rest): M_ij = d2T/dqd_i dqd_j, exact by polarisation
    e = np.eye(2)
    t = lambda v: kinetic_energy(inertia, q, v[None], np.zeros((1, 3)))[0]  # noqa: E731
    hess = np.array([[t(e[i] + e[j]) - t(e[i]) - t(e[j]) for j in range(2)] for i in range(2)])
    np.testing.assert_allclose(m, hess, rtol=1e-12)


def test_equations_match_lagrangian_finite_differences() -> None:
    """d/dt dT/dqd - dT/dq = tau along a trajectory, base rotating and accelerating."""
    inertia = _strong_inertia()
    w0, dw = np.array([0.6, -0.4, 0.9]), np.array([2.0, 1.5, -3.0])
    q, qd = np.array([0.5, -0.8]), np.array([1.3, -0.7])
    t0 = 0.1
    tau = np.array([0.21, -0.17])

    def energy(qv: np.ndarray, qdv: np.ndarray, t: float) -> float:
        return float(kinetic_energy(inertia, qv[None], qdv[None], (w0 + dw * t)[None])[0])

    def grad(f, x: np.ndarray, h: float) -> np.ndarray:
        return np.array([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(2)])

    def momentum(qv: np.ndarray, qdv: np.ndarray, t: float) -> np.ndarray:
        return grad(lambda v: energy(qv, v, t), qdv, 1e-3)  # exact: T quadratic in qd

    wb = (w0 + dw * t0)[None]
    qdd = joint_accelerations(inertia, q[None], qd[None], wb, dw[None], tau[None])[0]
    h = 1e-5
    dp = (
        momentum(q + qd * h + 0.5 * qdd * h * h, qd + qdd * h, t0 + h)
        - momentum(q - qd * h + 0.5 * qdd * h * h, qd - qdd * h, t0 - h)
    ) / (2 * h)
    dtdq = grad(lambda v: energy(v, qd, t0), q, 1e-6)
    residual = dp - dtdq
    np.testing.assert_allclose(residual, tau, atol=2e-7 * np.abs(tau).max() * 10)


def test_eq10_reduction_zero_products_still_azimuth() -> None:
    """Zero products, theta_a_dot = 0: Ixx domega_Px = T_Px + (Iyy - Izz) w_Py w_Pz (Eqs. 9-12)."""
    ixx, iyy, izz = 4e-3, 4.8e-3, 4.9e-3
    inertia = GimbalInertia(inner=np.diag([ixx, iyy, izz]), outer=np.diag([6.4e-3, 8.3e-3, 9.8e-3]))
    n = 50
    q = np.column_stack([RNG.uniform(-1.5, 1.5, n), RNG.uniform(-3, 3, n)])
    qd = np.column_stack([RNG.uniform(-2, 2, n), np.zeros(n)])
    wb, dwb = RNG.normal(size=(n, 3)), RNG.normal(size=(n, 3))
    tau = RNG.normal(scale=0.2, size=(n, 2))
    qdd = joint_accelerations(inertia, q, qd, wb, dwb, tau)
    w_a = kin.outer_gimbal_rate(wb, q, qd)
    # d(omega_Ax)/dt from the A-frame components: R_B^A domega_B + theta_a_dot [w_Ay, -w_Ax, 0]
    dwax = np.cos(q[:, 1]) * dwb[:, 0] + np.sin(q[:, 1]) * dwb[:, 1]
    domega_px = dwax + qdd[:, 0]
    tp = q[:, 0]
    way, waz = w_a[:, 1], w_a[:, 2]
    # Eq. 11 + Eq. 12 with zero products (Eq. 12's sign corrected, see MODEL.md)
    t_pe = (iyy - izz) * np.cos(2 * tp) * way * waz + 0.5 * (iyy - izz) * np.sin(2 * tp) * waz**2
    t_pc = -0.5 * (iyy - izz) * np.sin(2 * tp) * way**2
    np.testing.assert_allclose(ixx * domega_px, tau[:, 0] + t_pe + t_pc, atol=1e-12)


def test_elevation_equation_matches_corrected_eqs_11_13() -> None:
    """Full products of inertia: the corrected closed forms of MODEL.md (T_Pd = 0)."""
    inertia = _strong_inertia()
    (ixx, ixy, ixz), (_, iyy, iyz), (_, _, izz) = inertia.inner
    n = 30
    q = np.column_stack([RNG.uniform(-1.5, 1.5, n), RNG.uniform(-3, 3, n)])
    qd = RNG.normal(size=(n, 2))
    wb, dwb = RNG.normal(size=(n, 3)), RNG.normal(size=(n, 3))
    tau = RNG.normal(scale=0.2, size=(n, 2))
    qdd = joint_accelerations(inertia, q, qd, wb, dwb, tau)
    w_a = kin.outer_gimbal_rate(wb, q, qd)
    ca, sa = np.cos(q[:, 1]), np.sin(q[:, 1])
    dw_a = np.column_stack(
        [
            ca * dwb[:, 0] + sa * dwb[:, 1] + qd[:, 1] * w_a[:, 1],
            ca * dwb[:, 1] - sa * dwb[:, 0] - qd[:, 1] * w_a[:, 0],
            dwb[:, 2] + qdd[:, 1],
        ]
    )
    c, s = np.cos(q[:, 0]), np.sin(q[:, 0])
    c2, s2 = np.cos(2 * q[:, 0]), np.sin(2 * q[:, 0])
    wax, way, waz = w_a.T
    t_pe = (
        -(ixy * s + ixz * c) * (dw_a[:, 2] + wax * way)
        + (ixy * c - ixz * s) * wax * waz
        + ((iyy - izz) * c2 - 2 * iyz * s2) * way * waz
        + (iyz * c2 + 0.5 * (iyy - izz) * s2) * waz**2
    )
    t_pc = (ixz * s - ixy * c) * dw_a[:, 1] - (0.5 * (iyy - izz) * s2 + iyz * c2) * way**2
    domega_px = dw_a[:, 0] + qdd[:, 0]
    np.testing.assert_allclose(ixx * domega_px, tau[:, 0] + t_pe + t_pc, atol=1e-12)


def test_bias_is_zero_at_rest_and_terms_consistent() -> None:
    inertia = _inertia()
    q = np.array([[0.3, 0.2]])
    z = np.zeros((1, 3))
    np.testing.assert_allclose(bias_torques(inertia, q, np.zeros((1, 2)), z, z), 0.0)
    t = dynamics_terms(inertia, q, np.array([[0.5, -0.2]]), z + 0.1, z)
    np.testing.assert_allclose(
        t.omega_p, kin.inner_gimbal_rate(z + 0.1, q, np.array([[0.5, -0.2]]))
    )


def test_table1_izz_choice_and_physical_checks() -> None:
    flat = load_node_params("isp_plant", files=[CONFIG / "gimbal.yaml"])
    assert _inertia().inner[2, 2] == pytest.approx(4.9e-3)
    bad = dict(flat)
    bad["gimbal.inner.izz_kg_m2"] = 4.9e-2  # Table 1 as printed: impossible rigid body
    with pytest.raises(ConfigError, match="triangle"):
        GimbalInertia.from_params(bad)
    bad = dict(flat)
    bad["gimbal.inner.izz_kgm2"] = 1e-3
    with pytest.raises(ConfigError, match="unknown"):
        GimbalInertia.from_params(bad)
