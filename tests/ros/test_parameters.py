"""Parameter contract of isp_controller through the real parameter services."""

from __future__ import annotations

import time

import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters

pytestmark = pytest.mark.ros


def _double(name: str, value: float) -> Parameter:
    return Parameter(
        name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    )


def _call(node: object, client: object, request: object, timeout_s: float = 30.0) -> object:
    """Call a service, bounded; re-sent if unanswered (a response sent before the
    client's reader matched is lost, a known DDS start-up race), every request here
    is idempotent."""
    import rclpy

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        future = client.call_async(request)  # type: ignore[attr-defined]
        rclpy.spin_until_future_complete(node, future, timeout_sec=3.0)
        if future.done():
            return future.result()
        client.remove_pending_request(future)  # type: ignore[attr-defined]
    pytest.fail(f"parameter service did not answer within {timeout_s} s")


@pytest.fixture
def client_node(ros_env: dict[str, str]) -> object:
    import rclpy
    from rclpy.node import Node

    rclpy.init()
    node = Node("param_test_client")
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


def test_controller_refuses_unstable_gains_and_accepts_good_ones(
    launch: object, client_node: object
) -> None:
    ctrl = launch("isp_controller")  # type: ignore[operator]
    ctrl.wait_for(r"isp_controller ready", timeout_s=30.0)
    node = client_node
    set_cli = node.create_client(SetParameters, "/isp_controller/set_parameters")  # type: ignore[attr-defined]
    get_cli = node.create_client(GetParameters, "/isp_controller/get_parameters")  # type: ignore[attr-defined]
    desc_cli = node.create_client(DescribeParameters, "/isp_controller/describe_parameters")  # type: ignore[attr-defined]
    deadline = time.monotonic() + 30.0
    while not set_cli.service_is_ready() and time.monotonic() < deadline:
        set_cli.wait_for_service(timeout_sec=0.5)
    assert set_cli.service_is_ready()

    before = _call(
        node, get_cli, GetParameters.Request(names=["backstepping.k_lambda", "backstepping.h"])
    )
    k_lambda, h = (v.double_value for v in before.values)  # type: ignore[attr-defined]

    # K_lambda below 0.5 h^2 + 0.5 violates the paper's stability condition
    bad = 0.5 * h * h + 0.5 - 1.0
    res = _call(
        node, set_cli, SetParameters.Request(parameters=[_double("backstepping.k_lambda", bad)])
    )
    assert not res.results[0].successful  # type: ignore[attr-defined]
    assert res.results[0].reason  # type: ignore[attr-defined]
    after = _call(node, get_cli, GetParameters.Request(names=["backstepping.k_lambda"]))
    assert after.values[0].double_value == k_lambda  # type: ignore[attr-defined]

    # a type mismatch and a read-only parameter are refused too
    res = _call(
        node,
        set_cli,
        SetParameters.Request(
            parameters=[
                Parameter(
                    name="backstepping.h",
                    value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="fast"),
                )
            ]
        ),
    )
    assert not res.results[0].successful  # type: ignore[attr-defined]
    res = _call(
        node,
        set_cli,
        SetParameters.Request(
            parameters=[
                Parameter(
                    name="type",
                    value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="pid"),
                )
            ]
        ),
    )
    assert not res.results[0].successful  # type: ignore[attr-defined]

    # a stable change is accepted and visible
    good = k_lambda * 1.5
    res = _call(
        node, set_cli, SetParameters.Request(parameters=[_double("backstepping.k_lambda", good)])
    )
    assert res.results[0].successful, res.results[0].reason  # type: ignore[attr-defined]
    after = _call(node, get_cli, GetParameters.Request(names=["backstepping.k_lambda"]))
    assert after.values[0].double_value == good  # type: ignore[attr-defined]

    # declared with description and range from the ParamSpec
    desc = _call(
        node, desc_cli, DescribeParameters.Request(names=["backstepping.k_lambda", "type"])
    )
    d_k, d_type = desc.descriptors  # type: ignore[attr-defined]
    assert d_k.type == ParameterType.PARAMETER_DOUBLE and d_k.description
    assert d_type.read_only
    assert ctrl.proc.poll() is None
