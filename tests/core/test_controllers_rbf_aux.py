"""RBF basis (Eq. 30), update laws (Eqs. 48-49) and the auxiliary system (Eq. 37)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from controller_oracle import aux_rate, aux_step, rbf_basis, rbf_centres, update_weights
from scipy.integrate import solve_ivp


def test_centres_evenly_spread_on_the_diagonal() -> None:
    c = rbf_centres(50, -1.0, 1.0, 2)
    assert c.shape == (50, 2)
    assert c[0].tolist() == [-1.0, -1.0] and c[-1].tolist() == [1.0, 1.0]
    assert np.allclose(np.diff(c[:, 0]), 2.0 / 49)
    assert np.array_equal(c[:, 0], c[:, 1])
    with pytest.raises(ValueError):
        rbf_centres(1, -1.0, 1.0, 2)


def test_basis_values_eq30() -> None:
    c = rbf_centres(5, -1.0, 1.0, 2)
    z = np.array([[0.3, -0.4]])
    out = rbf_basis(z, c, 8.0)
    for i in range(5):
        mu = c[i]
        want = math.exp(-((0.3 - mu[0]) ** 2 + (-0.4 - mu[1]) ** 2) / 64.0)
        assert out[0, i] == pytest.approx(want, rel=1e-14)
    # At a centre the basis is exactly 1; far away it vanishes.
    assert rbf_basis(c[2:3], c, 8.0)[0, 2] == 1.0
    assert rbf_basis(np.array([[100.0, 100.0]]), c, 8.0).max() < 1e-100


def test_controller_basis_equals_direct_eq30() -> None:
    """The controller's factorised exponential is Eq. 30 up to rounding."""
    from controller_oracle import BsmcNnOracle
    from isp_core.controllers import ControllerParams

    from isp_core.config import load_node_params

    p = load_node_params("isp_controller")
    ctrl = BsmcNnOracle(ControllerParams.from_params(p), 4)
    rng = np.random.default_rng(0)
    z1, s = rng.normal(size=(4, 2)) * 0.2, rng.normal(size=(4, 2)) * 5
    got = ctrl.basis(z1, s)
    sc = p["bsmc_nn.input_scale"]
    z = np.stack([z1 / sc[0], s / sc[1]], axis=-1)
    lo, hi = p["bsmc_nn.centre_range"]
    want = rbf_basis(z, rbf_centres(p["bsmc_nn.n_neurons"], lo, hi, 2), p["bsmc_nn.width"])
    assert got.shape == (4, 2, 50)
    assert np.allclose(got, want, rtol=1e-12, atol=0)


def test_update_laws_one_euler_step() -> None:
    w = np.full((2, 3), 0.1)
    eps = np.array([0.0, 1.0])
    s = np.array([0.5, -2.0])
    theta = np.array([[1.0, 0.5, 0.25], [0.2, 0.4, 0.8]])
    update_weights(w, eps, s, theta, gamma1=10.0, gamma2=3.0, dt=1e-3)
    assert w[0].tolist() == pytest.approx([0.1 + 1e-3 * 10 * 0.5 * t for t in theta[0]])
    assert w[1].tolist() == pytest.approx([0.1 - 1e-3 * 10 * 2.0 * t for t in theta[1]])
    assert eps.tolist() == pytest.approx([1e-3 * 3 * 0.5, 1.0 - 1e-3 * 3 * 2.0])


def test_update_law_robust_options() -> None:
    theta = np.array([[1.0, 1.0]])
    s = np.array([0.0])
    # sigma-modification: pure leakage when s = 0
    w, e = np.array([[2.0, -2.0]]), np.array([1.0])
    update_weights(w, e, s, theta, 10.0, 4.0, 1e-3, robust="sigma", sigma=5.0)
    assert w[0].tolist() == pytest.approx([2.0 * (1 - 1e-3 * 10 * 5), -2.0 * (1 - 0.05)])
    assert e[0] == pytest.approx(1.0 * (1 - 1e-3 * 4 * 5))
    # e-modification: no leakage when s = 0, leakage proportional to |s| otherwise
    w = np.array([[2.0, -2.0]])
    update_weights(w, np.array([0.0]), s, theta, 10.0, 4.0, 1e-3, robust="e", sigma=5.0)
    assert w[0].tolist() == [2.0, -2.0]
    w = np.array([[2.0, 2.0]])
    update_weights(w, np.array([0.0]), np.array([-1.0]), theta, 10.0, 4.0, 1e-3, "e", 5.0)
    assert w[0, 0] == pytest.approx(2.0 - 1e-3 * 10 * 5 * 2.0 - 1e-3 * 10)
    # projection: the norm is bounded
    w = np.array([[3.0, 4.0]])
    update_weights(
        w, np.array([0.0]), np.array([1.0]), theta, 1.0, 1.0, 1e-3, "projection", max_norm=1.0
    )
    assert np.linalg.norm(w) == pytest.approx(1.0)
    assert w[0, 1] / w[0, 0] == pytest.approx(4.001 / 3.001)


def test_aux_rate_eq37_by_hand_and_dead_zone() -> None:
    zeta = np.array([0.02, -0.03, 5e-5, 0.0])
    s = np.array([1.0, 2.0, 1.0, 1.0])
    dtau = np.array([-0.1, 0.2, 0.3, 0.3])
    b = np.full(4, 250.0)
    kl, mu = 10.0, 1e-4
    got = aux_rate(zeta, s, dtau, b, kl, mu)
    for i in range(2):
        want = -kl * zeta[i] - (abs(b[i] * s[i] * dtau[i]) + 0.5 * dtau[i] ** 2) / zeta[i] + dtau[i]
        assert got[i] == pytest.approx(want, rel=1e-14)
    assert got[2] == 0.0 and got[3] == 0.0  # |zeta| < mu: frozen, no division by zero
    assert np.all(np.isfinite(got))


def test_aux_step_dead_zone_and_no_division_by_zero() -> None:
    b = np.full(3, 250.0)
    with np.errstate(all="raise"):  # any division by zero / invalid op would raise
        z = aux_step(
            np.array([0.0, 1e-5, -5e-5]), np.ones(3), np.full(3, 0.4), b, 6000.0, 1e-4, 1e-3
        )
    assert z.tolist() == [0.0, 1e-5, -5e-5]  # inside the dead zone nothing moves
    # Decay into the dead zone (K dt = 6): stops just inside, keeping its sign.
    z = aux_step(np.array([0.01, -0.01]), np.zeros(2), np.zeros(2), b[:2], 6000.0, 1e-4, 1e-3)
    assert np.all(np.abs(z) < 1e-4) and np.all(np.abs(z) > 0.9999e-4)
    assert z[0] > 0 > z[1]
    # A huge singular term (|b s dtau| / zeta) cannot overshoot through zero.
    z = aux_step(np.array([2e-4]), np.array([100.0]), np.array([0.5]), b[:1], 6000.0, 1e-4, 1e-3)
    assert 0.0 < z[0] < 1e-4


def test_aux_step_matches_fine_integration() -> None:
    """Away from the dead zone the split step converges to the ODE solution."""
    kl, mu, bb, s, dtau = 5.0, 1e-4, 250.0, 0.001, 0.5
    z0 = 0.2

    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        return aux_rate(y, np.array([s]), np.array([dtau]), np.array([bb]), kl, mu)

    sol = solve_ivp(rhs, (0.0, 0.02), [z0], rtol=1e-11, atol=1e-14)
    want = sol.y[0, -1]
    errs = []
    for n in (20, 40):
        z = np.array([z0])
        for _ in range(n):
            z = aux_step(z, np.array([s]), np.array([dtau]), np.array([bb]), kl, mu, 0.02 / n)
        errs.append(abs(z[0] - want))
    assert errs[0] < 2e-3 * abs(want)
    assert errs[1] < 0.6 * errs[0]  # first-order convergence of the splitting


def test_aux_step_exact_without_saturation() -> None:
    """With delta_tau = 0 Eq. 37 is zeta_dot = -K zeta: exact exponential, any K dt."""
    z = aux_step(np.array([0.5, -0.5]), np.ones(2), np.zeros(2), np.ones(2), 300.0, 1e-4, 1e-3)
    assert z.tolist() == pytest.approx([0.5 * math.exp(-0.3), -0.5 * math.exp(-0.3)], rel=1e-14)
