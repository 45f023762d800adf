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

    assert "parameters changed" not in ctrl.output()  # type: ignore[attr-defined]

    # a stable change is accepted and visible
    good = k_lambda * 1.5
    res = _call(
        node, set_cli, SetParameters.Request(parameters=[_double("backstepping.k_lambda", good)])
    )
    assert res.results[0].successful, res.results[0].reason  # type: ignore[attr-defined]
    after = _call(node, get_cli, GetParameters.Request(names=["backstepping.k_lambda"]))
    assert after.values[0].double_value == good  # type: ignore[attr-defined]
    # ... and applied to the running controller (the post-set callback)
    ctrl.wait_for(r"parameters changed: backstepping\.k_lambda", timeout_s=10.0)

    # declared with description and range from the ParamSpec
    desc = _call(
        node, desc_cli, DescribeParameters.Request(names=["backstepping.k_lambda", "type"])
    )
    d_k, d_type = desc.descriptors  # type: ignore[attr-defined]
    assert d_k.type == ParameterType.PARAMETER_DOUBLE and d_k.description
    assert d_type.read_only
    assert ctrl.proc.poll() is None


def test_an_integer_override_stands_for_a_double(ros_env: dict[str, str]) -> None:
    """``-p name:=10`` (rcl: INTEGER) for a double parameter is 10.0, as offline."""
    import rclpy
    from isp_ros_common.params import declare_node_params
    from rclpy.exceptions import InvalidParameterTypeException
    from rclpy.node import Node

    from isp_core.config import ParamSpec

    specs = [
        ParamSpec("g.k", "double", "a gain", min_value=0.0),
        ParamSpec("g.v", "double_array", "a vector", length=2),
        ParamSpec("g.n", "integer", "a count", read_only=True),
    ]
    defaults = {"g.k": 1.5, "g.v": [0.5, 0.5], "g.n": 3}
    args = ["exe", "--ros-args", "-p", "g.k:=10", "-p", "g.v:=[1, 2]", "-p", "g.n:=4"]
    context = rclpy.Context()
    rclpy.init(args=args, context=context)
    try:
        node = Node("int_override_probe", context=context)
        flat = declare_node_params(node, specs, defaults=defaults)
        assert flat == {"g.k": 10.0, "g.v": [1.0, 2.0], "g.n": 4}
        assert isinstance(flat["g.k"], float)
        for name, kind in (("g.k", ParameterType.PARAMETER_DOUBLE),
                           ("g.v", ParameterType.PARAMETER_DOUBLE_ARRAY)):  # fmt: skip
            desc = node.describe_parameter(name)
            assert desc.type == kind and not desc.dynamic_typing and desc.description
        assert node.describe_parameter("g.n").read_only
        node.destroy_node()

        # any other mismatch is refused, as rclpy refuses it
        bad_args = ["--ros-args", "-p", "g.k:=fast"]
        bad = Node("int_override_probe_bad", context=context, cli_args=bad_args)
        with pytest.raises(InvalidParameterTypeException):
            declare_node_params(bad, specs[:1], defaults={"g.k": 1.5})
        assert not bad.has_parameter("g.k")
        bad.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
