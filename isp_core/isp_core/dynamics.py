"""Rigid-body dynamics of the two gimbals on a rotating base (derivation: ``docs/MODEL.md``).

The joint coordinates are ``q = [theta_p, theta_a]`` (elevation about ``x_P``,
azimuth about ``z_A``). The equations of motion are the projections of the Euler
equations on the joint axes:

* elevation: ``x_P`` component of the inner gimbal's Euler equation,
* azimuth: ``z_A`` component of the outer gimbal's Euler equation plus the inner
  gimbal's reaction expressed in A,

which gives ``M(q) qdd + c(q, qd, omega_B, domega_B) = tau`` with a symmetric
positive-definite 2x2 mass matrix. Full inertia tensors (with products of inertia)
about the common pivot, in the gimbal's own frame, are used. ``tau`` is the sum
of every joint torque (motor, friction, mass imbalance); the constraint torques of
the bearings drop out of the projections.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .config import ConfigError, ParamSpec, validate_params

__all__ = [
    "PARAM_SPECS",
    "DynamicsTerms",
    "GimbalInertia",
    "InertiaBatch",
    "bias_torques",
    "dynamics_terms",
    "joint_accelerations",
    "kinetic_energy",
    "mass_matrix",
]

FloatArray = NDArray[np.float64]

_COMPONENTS = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")


def _inertia_specs(body: str, label: str) -> tuple[ParamSpec, ...]:
    specs = []
    for comp in _COMPONENTS:
        diag = comp[1] == comp[2]
        specs.append(
            ParamSpec(
                f"gimbal.{body}.{comp}_kg_m2",
                "double",
                f"{label} gimbal {'moment' if diag else 'product'} of inertia "
                f"{comp[1:].upper()} about the pivot, in its own frame [kg m^2]",
                min_value=1e-6 if diag else -1.0,
                max_value=1.0,
            )
        )
    return tuple(specs)


#: Inertia parameters (``config/gimbal.yaml``, section ``/**``), Table 1 of the paper.
PARAM_SPECS: tuple[ParamSpec, ...] = _inertia_specs("inner", "inner (elevation, P)") + (
    _inertia_specs("outer", "outer (azimuth, A)")
)


def _tensor(ixx: float, iyy: float, izz: float, ixy: float, ixz: float, iyz: float) -> FloatArray:
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=np.float64)


def _check_tensor(name: str, tensor: FloatArray) -> None:
    """A rigid body's inertia tensor is positive definite with triangle-inequality moments."""
    eig = np.linalg.eigvalsh(tensor)
    if eig[0] <= 0.0:
        raise ConfigError(f"gimbal.{name}: inertia tensor is not positive definite ({eig})")
    tol = 1e-12
    if eig[2] > eig[0] + eig[1] + tol:
        raise ConfigError(
            f"gimbal.{name}: principal moments {eig} violate the triangle inequality "
            "(no rigid body has them)"
        )


@dataclass(frozen=True)
class GimbalInertia:
    """Inertia tensors of both gimbals about the pivot, in their own frames [kg m^2].

    Attributes
    ----------
    inner : ndarray, shape (3, 3)
        ``J_P`` of the inner (elevation) gimbal with payload, in P (Eq. 6).
    outer : ndarray, shape (3, 3)
        ``J_A`` of the outer (azimuth) gimbal, in A (Eq. 6).
    """

    inner: FloatArray
    outer: FloatArray

    @classmethod
    def from_params(cls, flat: Mapping[str, Any]) -> GimbalInertia:
        """Build from flat parameters (``gimbal.inner.*``, ``gimbal.outer.*``).

        Raises
        ------
        ConfigError
            Missing/unknown/out-of-range parameter, or a tensor that no rigid body has.
        """
        own = {k: v for k, v in flat.items() if k.startswith(("gimbal.inner.", "gimbal.outer."))}
        p = validate_params(own, PARAM_SPECS)
        tensors = []
        for body in ("inner", "outer"):
            t = _tensor(*(p[f"gimbal.{body}.{c}_kg_m2"] for c in _COMPONENTS))
            _check_tensor(body, t)
            tensors.append(t)
        return cls(inner=tensors[0], outer=tensors[1])

    def batch(self, n_batch: int, factor: ArrayLike = 1.0) -> InertiaBatch:
        """Per-member tensors ``factor * J`` for a batch of ``n_batch`` members.

        Parameters
        ----------
        n_batch : int
        factor : float or array_like, shape (N,)
            Positive scale per member (``plant.perturbation.inertia_factor``).
        """
        f = np.broadcast_to(np.asarray(factor, dtype=np.float64), (n_batch,))
        if not np.all(np.isfinite(f)) or np.any(f <= 0.0):
            raise ValueError("inertia factor must be finite and positive")
        return InertiaBatch(
            inner=f[:, None, None] * self.inner[None], outer=f[:, None, None] * self.outer[None]
        )


class InertiaBatch(NamedTuple):
    """Per-member inertia tensors (N, 3, 3) [kg m^2]: ``inner`` J_P in P, ``outer`` J_A in A."""

    inner: FloatArray
    outer: FloatArray


class _Comp(NamedTuple):
    """Tensor components as (N,) arrays (extracted once; indexing in the hot loop is costly)."""

    ixx: FloatArray
    iyy: FloatArray
    izz: FloatArray
    ixy: FloatArray
    ixz: FloatArray
    iyz: FloatArray
    oxx: FloatArray
    oyy: FloatArray
    ozz: FloatArray
    oxy: FloatArray
    oxz: FloatArray
    oyz: FloatArray


def _components(inertia: InertiaBatch) -> _Comp:
    jp, ja = inertia.inner, inertia.outer
    idx = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
    return _Comp(
        *(np.ascontiguousarray(jp[:, i, j]) for i, j in idx),
        *(np.ascontiguousarray(ja[:, i, j]) for i, j in idx),
    )


class DynamicsTerms(NamedTuple):
    """Terms of ``M qdd + c = tau`` and the gimbal rates at one state (all batched).

    Attributes
    ----------
    m00, m01, m11 : ndarray, shape (N,)
        Mass-matrix entries [kg m^2] (``m10 = m01``).
    c0, c1 : ndarray, shape (N,)
        Bias torques (Coriolis, gyroscopic, base-motion) [N m].
    omega_p : ndarray, shape (N, 3)
        Inner-gimbal inertial rate in P [rad/s].
    omega_a : ndarray, shape (N, 3)
        Outer-gimbal inertial rate in A [rad/s].
    """

    m00: FloatArray
    m01: FloatArray
    m11: FloatArray
    c0: FloatArray
    c1: FloatArray
    omega_p: FloatArray
    omega_a: FloatArray


def _terms(
    k: _Comp,
    sp: FloatArray,
    cp: FloatArray,
    sa: FloatArray,
    ca: FloatArray,
    qdp: FloatArray,
    qda: FloatArray,
    wb: tuple[FloatArray, FloatArray, FloatArray],
    dwb: tuple[FloatArray, FloatArray, FloatArray],
) -> tuple[FloatArray, ...]:
    """Hot-loop core: ``m00, m01, m11, c0, c1, wPx, wPy, wPz`` (component-wise, no stacking).

    Notation as ``docs/MODEL.md``: ``alpha_A0``/``alpha_P0`` are the gimbal angular
    accelerations (time derivatives of the frame components) with ``qdd = 0``.
    """
    p, q, r = wb
    dp, dq, dr = dwb
    # Eq. 4: omega_A = R_B^A omega_B + [0, 0, qd_a]
    wax = ca * p + sa * q
    way = ca * q - sa * p
    waz = r + qda
    # d/dt(R_B^A omega_B) = R_B^A domega_B + qd_a [w_Ay, -w_Ax, 0]
    aax = ca * dp + sa * dq + qda * way
    aay = ca * dq - sa * dp - qda * wax
    aaz = dr
    # Eq. 5: omega_P = R_A^P omega_A + [qd_p, 0, 0]
    wpx = wax + qdp
    wpy = cp * way + sp * waz
    wpz = cp * waz - sp * way
    apx = aax
    apy = cp * aay + sp * aaz + qdp * wpz
    apz = cp * aaz - sp * aay - qdp * wpy
    # Inner gimbal: E_P = J_P alpha_P0 + omega_P x (J_P omega_P)
    hx = k.ixx * wpx + k.ixy * wpy + k.ixz * wpz
    hy = k.ixy * wpx + k.iyy * wpy + k.iyz * wpz
    hz = k.ixz * wpx + k.iyz * wpy + k.izz * wpz
    epx = k.ixx * apx + k.ixy * apy + k.ixz * apz + (wpy * hz - wpz * hy)
    epy = k.ixy * apx + k.iyy * apy + k.iyz * apz + (wpz * hx - wpx * hz)
    epz = k.ixz * apx + k.iyz * apy + k.izz * apz + (wpx * hy - wpy * hx)
    # u = z_A in P = [0, sp, cp]; J_P u
    jux = k.ixy * sp + k.ixz * cp
    juy = k.iyy * sp + k.iyz * cp
    juz = k.iyz * sp + k.izz * cp
    m00 = k.ixx
    m01 = jux
    m11 = k.ozz + sp * juy + cp * juz
    # Outer gimbal, z_A row: (J_A alpha_A0)_z + (omega_A x J_A omega_A)_z
    gx = k.oxx * wax + k.oxy * way + k.oxz * waz
    gy = k.oxy * wax + k.oyy * way + k.oyz * waz
    c0 = epx
    c1 = k.oxz * aax + k.oyz * aay + k.ozz * aaz + (wax * gy - way * gx) + sp * epy + cp * epz
    return m00, m01, m11, c0, c1, wpx, wpy, wpz


def _as(x: ArrayLike, width: int, name: str) -> FloatArray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"{name}: expected shape (N, {width}), got {arr.shape}")
    return arr


def _inertia_batch(inertia: GimbalInertia | InertiaBatch, n: int) -> InertiaBatch:
    if isinstance(inertia, GimbalInertia):
        return inertia.batch(n)
    if inertia.inner.shape != (n, 3, 3) or inertia.outer.shape != (n, 3, 3):
        raise ValueError(f"inertia batch must be (N, 3, 3) with N = {n}")
    return inertia


def dynamics_terms(
    inertia: GimbalInertia | InertiaBatch,
    joint_angles_rad: ArrayLike,
    joint_rates_rad_s: ArrayLike,
    omega_b_rad_s: ArrayLike,
    domega_b_rad_s2: ArrayLike,
) -> DynamicsTerms:
    """Mass matrix, bias torques and gimbal rates at one state.

    Parameters
    ----------
    inertia : GimbalInertia or InertiaBatch
    joint_angles_rad, joint_rates_rad_s : array_like, shape (N, 2)
        ``[theta_p, theta_a]`` [rad], [rad/s].
    omega_b_rad_s : array_like, shape (N, 3)
        Base inertial rate in B [rad/s].
    domega_b_rad_s2 : array_like, shape (N, 3)
        Time derivative of the B components of ``omega_B`` [rad/s^2].

    Returns
    -------
    DynamicsTerms
    """
    q = _as(joint_angles_rad, 2, "joint_angles_rad")
    qd = _as(joint_rates_rad_s, 2, "joint_rates_rad_s")
    wb = _as(omega_b_rad_s, 3, "omega_b_rad_s")
    dwb = _as(domega_b_rad_s2, 3, "domega_b_rad_s2")
    n = q.shape[0]
    if not (qd.shape[0] == wb.shape[0] == dwb.shape[0] == n):
        raise ValueError("batch sizes of the state and base-motion inputs differ")
    k = _components(_inertia_batch(inertia, n))
    s, c = np.sin(q), np.cos(q)
    m00, m01, m11, c0, c1, wpx, wpy, wpz = _terms(
        k,
        s[:, 0],
        c[:, 0],
        s[:, 1],
        c[:, 1],
        qd[:, 0],
        qd[:, 1],
        (wb[:, 0], wb[:, 1], wb[:, 2]),
        (dwb[:, 0], dwb[:, 1], dwb[:, 2]),
    )
    ca, sa = c[:, 1], s[:, 1]
    omega_a = np.stack(
        [ca * wb[:, 0] + sa * wb[:, 1], ca * wb[:, 1] - sa * wb[:, 0], wb[:, 2] + qd[:, 1]], axis=1
    )
    return DynamicsTerms(
        m00=np.broadcast_to(m00, (n,)).copy(),
        m01=m01,
        m11=m11,
        c0=c0,
        c1=c1,
        omega_p=np.stack([wpx, wpy, wpz], axis=1),
        omega_a=omega_a,
    )


def mass_matrix(inertia: GimbalInertia | InertiaBatch, joint_angles_rad: ArrayLike) -> FloatArray:
    """Joint-space mass matrix ``M(q)``, shape (N, 2, 2) [kg m^2].

    ``M = [[Ixx, Ixy sin(tp) + Ixz cos(tp)],
    [., Ozz + Iyy sin^2(tp) + Iyz sin(2 tp) + Izz cos^2(tp)]]``; it does not depend
    on ``theta_a``.
    """
    q = _as(joint_angles_rad, 2, "joint_angles_rad")
    z3 = np.zeros((q.shape[0], 3))
    t = dynamics_terms(inertia, q, np.zeros_like(q), z3, z3)
    out = np.empty((q.shape[0], 2, 2))
    out[:, 0, 0] = t.m00
    out[:, 0, 1] = t.m01
    out[:, 1, 0] = t.m01
    out[:, 1, 1] = t.m11
    return out


def bias_torques(
    inertia: GimbalInertia | InertiaBatch,
    joint_angles_rad: ArrayLike,
    joint_rates_rad_s: ArrayLike,
    omega_b_rad_s: ArrayLike,
    domega_b_rad_s2: ArrayLike,
) -> FloatArray:
    """Bias torques ``c(q, qd, omega_B, domega_B)``, shape (N, 2) [N m]."""
    t = dynamics_terms(inertia, joint_angles_rad, joint_rates_rad_s, omega_b_rad_s, domega_b_rad_s2)
    return np.stack([t.c0, t.c1], axis=1)


def joint_accelerations(
    inertia: GimbalInertia | InertiaBatch,
    joint_angles_rad: ArrayLike,
    joint_rates_rad_s: ArrayLike,
    omega_b_rad_s: ArrayLike,
    domega_b_rad_s2: ArrayLike,
    joint_torque_nm: ArrayLike,
) -> FloatArray:
    """Joint accelerations ``qdd = M^-1 (tau - c)``, both axes solved together.

    Parameters
    ----------
    inertia : GimbalInertia or InertiaBatch
    joint_angles_rad, joint_rates_rad_s : array_like, shape (N, 2)
    omega_b_rad_s, domega_b_rad_s2 : array_like, shape (N, 3)
        Base inertial rate [rad/s] and its derivative [rad/s^2], in B.
    joint_torque_nm : array_like, shape (N, 2)
        Total joint torque (motor + friction + imbalance) [N m].

    Returns
    -------
    ndarray, shape (N, 2)
        ``[theta_p_ddot, theta_a_ddot]`` [rad/s^2].
    """
    tau = _as(joint_torque_nm, 2, "joint_torque_nm")
    t = dynamics_terms(inertia, joint_angles_rad, joint_rates_rad_s, omega_b_rad_s, domega_b_rad_s2)
    if tau.shape[0] != t.c0.shape[0]:
        raise ValueError("joint_torque_nm: batch size differs from the state")
    r0 = tau[:, 0] - t.c0
    r1 = tau[:, 1] - t.c1
    det = t.m00 * t.m11 - t.m01 * t.m01
    return np.stack([(t.m11 * r0 - t.m01 * r1) / det, (t.m00 * r1 - t.m01 * r0) / det], axis=1)


def kinetic_energy(
    inertia: GimbalInertia | InertiaBatch,
    joint_angles_rad: ArrayLike,
    joint_rates_rad_s: ArrayLike,
    omega_b_rad_s: ArrayLike,
) -> FloatArray:
    """Rotational kinetic energy of both gimbals ``(w_P.J_P w_P + w_A.J_A w_A) / 2`` [J], (N,)."""
    q = _as(joint_angles_rad, 2, "joint_angles_rad")
    n = q.shape[0]
    batch = _inertia_batch(inertia, n)
    t = dynamics_terms(batch, q, joint_rates_rad_s, omega_b_rad_s, np.zeros((n, 3)))
    e_p = np.einsum("ni,nij,nj->n", t.omega_p, batch.inner, t.omega_p)
    e_a = np.einsum("ni,nij,nj->n", t.omega_a, batch.outer, t.omega_a)
    out: FloatArray = 0.5 * (e_p + e_a)
    return out
