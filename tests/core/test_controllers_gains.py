"""Gain validation: the paper's stability conditions, sanity, live gain changes."""

from __future__ import annotations

import re
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from isp_core.controllers import CONTROLLER_TYPES, Controller, make_controller, validate_gains

from isp_core.config import ConfigError, load_node_params


def _p(**over: Any) -> dict[str, Any]:
    p = load_node_params("isp_controller")
    p.update(over)
    return p


def test_default_config_builds_every_controller() -> None:
    for kind in CONTROLLER_TYPES:
        validate_gains(kind, _p())
        c = make_controller(_p(type=kind), 2)
        assert c.n_batch == 2 and c.kind == kind
        assert isinstance(c, Controller)


@pytest.mark.parametrize(
    ("kind", "name", "value", "condition"),
    [
        ("bsmc_nn", "backstepping.k1", 0.0, "K1 > 0"),
        ("bsmc", "backstepping.k1", -1.0, "K1 > 0"),
        ("bsmc_nn", "backstepping.c1", -0.1, "c1 >= 0"),
        ("bsmc_nn", "backstepping.h", 0.4, "h >= 0.5"),
        ("bsmc", "backstepping.k_lambda", 5000.0, "K_lambda >= 0.5 h^2 + 0.5"),
        ("bsmc", "bsmc.phi", -0.01, "phi >= 0"),
        ("bsmc_nn", "bsmc_nn.gamma1", 0.0, "gamma1 > 0"),
        ("bsmc_nn", "bsmc_nn.gamma2", -1.0, "gamma2 > 0"),
        ("smc", "smc.c", 0.0, "c > 0"),
        ("adrc", "adrc.omega_o", 1500.0, "omega_o * dt < 1"),
        ("adrc", "adrc.omega_c", 400.0, "omega_c < omega_o"),
    ],
)
def test_violations_are_refused_naming_the_condition(
    kind: str, name: str, value: float, condition: str
) -> None:
    with pytest.raises(ConfigError) as err:
        validate_gains(kind, _p(**{name: value}))
    assert condition in str(err.value)
    with pytest.raises(ConfigError):
        make_controller(_p(type=kind, **{name: value}), 1)


def test_k_lambda_bound_is_computed_from_h() -> None:
    validate_gains("bsmc_nn", _p(**{"backstepping.h": 10.0, "backstepping.k_lambda": 50.5}))
    with pytest.raises(ConfigError, match="K_lambda"):
        validate_gains("bsmc_nn", _p(**{"backstepping.h": 10.0, "backstepping.k_lambda": 50.4}))


def test_conditions_of_other_controllers_do_not_block() -> None:
    """Only the active controller's stability conditions apply (ranges apply to all)."""
    validate_gains("pid", _p(**{"backstepping.h": 0.4}))
    with pytest.raises(ConfigError, match=re.escape("smc.k")):
        validate_gains("pid", _p(**{"smc.k": -1.0}))


@pytest.mark.parametrize(
    ("name", "value", "text"),
    [
        ("backstepping.h", float("nan"), "finite"),
        ("bsmc_nn.width", 0.0, "bsmc_nn.width"),
        ("pid.rate_kp", [0.6], "2 elements"),
        ("pid.anti_windup", "magic", "pid.anti_windup"),
        ("backstepping.hh", 1.0, "unknown parameter"),
    ],
)
def test_sanity_refusals(name: str, value: Any, text: str) -> None:
    with pytest.raises(ConfigError, match=text):
        validate_gains("bsmc_nn", _p(**{name: value}))


def test_missing_parameter_and_unknown_type() -> None:
    p = _p()
    del p["backstepping.k1"]
    with pytest.raises(ConfigError, match=r"backstepping.k1: missing"):
        validate_gains("bsmc_nn", p)
    with pytest.raises(ConfigError, match="type"):
        validate_gains("lqr", _p())


def _ref(n: int) -> SimpleNamespace:
    z = np.zeros((n, 2))
    return SimpleNamespace(angle_rad=z, rate_rad_s=z, accel_rad_s2=z)


def test_set_gains_live_and_refusal_leaves_controller_untouched() -> None:
    # A small initial error keeps step 0 out of saturation with the tuned (stiff) gains.
    c = make_controller(_p(type="bsmc"), 1)
    c.reset(np.array([[0.001, 0.0]]), np.zeros((1, 2)))
    before = c.step(0.0, np.zeros((1, 3)), np.zeros((1, 2)), _ref(1)).torque_cmd_nm.copy()
    assert np.all(np.abs(before) < _p()["motor.torque_limit_nm"])  # no saturation at step 0
    params_before = c.params
    with pytest.raises(ConfigError, match=re.escape("h >= 0.5")):
        c.set_gains(_p(type="bsmc", **{"backstepping.h": 0.1}))
    with pytest.raises(ConfigError, match="read-only"):
        c.set_gains(_p(type="bsmc_nn"))
    assert c.params is params_before
    # Accepted change: the law uses the new h from the next step on.
    c2 = make_controller(_p(type="bsmc"), 1)
    c2.reset(np.array([[0.001, 0.0]]), np.zeros((1, 2)))
    c2.step(0.0, np.zeros((1, 3)), np.zeros((1, 2)), _ref(1))
    new = _p(type="bsmc", **{"backstepping.h": 50.0})
    c2.set_gains(new)
    c.step(1e-3, np.zeros((1, 3)), None, _ref(1))
    o2 = c2.step(1e-3, np.zeros((1, 3)), None, _ref(1))
    fresh = make_controller(new, 1)
    fresh.reset(np.array([[0.001, 0.0]]), np.zeros((1, 2)))
    fresh.step(0.0, np.zeros((1, 3)), np.zeros((1, 2)), _ref(1))
    o3 = fresh.step(1e-3, np.zeros((1, 3)), None, _ref(1))
    # Same state after step 0 (no saturation there, so zeta did not depend on h): the
    # switched controller now computes exactly what a fresh one with the new h computes.
    assert o2.torque_cmd_nm == pytest.approx(o3.torque_cmd_nm, rel=1e-9)
    assert not np.allclose(o2.torque_cmd_nm, before)


def test_set_gains_keeps_learned_weights() -> None:
    # the 0.05 rad error saturates the drive: learn anyway (the saturation rule would hold)
    free = {"bsmc_nn.saturation_freeze": False}
    c = make_controller(_p(type="bsmc_nn", **free), 1)
    c.reset(np.array([[0.05, 0.0]]), np.zeros((1, 2)))
    for k in range(5):
        out = c.step(k * 1e-3, np.zeros((1, 3)), np.zeros((1, 2)) if k == 0 else None, _ref(1))
    norm = out.signals["nn_weight_norm"].copy()
    c.set_gains(_p(type="bsmc_nn", **{**free, "bsmc_nn.gamma1": 1.0}))
    out = c.step(5e-3, np.zeros((1, 3)), None, _ref(1))
    assert not np.allclose(out.signals["nn_weight_norm"], np.full((1, 2), 0.1 * np.sqrt(50)))
    assert out.signals["nn_weight_norm"] == pytest.approx(norm, rel=0.05)


def test_check_gains_judges_without_changing_and_adopt_gains_adopts() -> None:
    """The node's two callbacks: check_gains (on-set) changes nothing, adopt_gains (post-set)."""
    c = make_controller(_p(type="bsmc_nn"), 1)
    before = c.params
    checked = c.check_gains(_p(type="bsmc_nn", **{"backstepping.k1": 7.0}))
    assert c.params is before and checked.backstepping.k1 == 7.0
    with pytest.raises(ConfigError, match="K1 > 0"):
        c.check_gains(_p(type="bsmc_nn", **{"backstepping.k1": 0.0}))
    with pytest.raises(ConfigError, match="read-only"):
        c.check_gains(_p(type="bsmc_nn", **{"bsmc_nn.n_neurons": 7}))
    assert c.params is before
    c.adopt_gains(checked)
    assert c.params is checked
    # set_gains is the two in one: the same packed gains as the two steps
    d = make_controller(_p(type="bsmc_nn"), 1)
    d.set_gains(_p(type="bsmc_nn", **{"backstepping.k1": 7.0}))
    assert np.array_equal(d._par, c._par)
