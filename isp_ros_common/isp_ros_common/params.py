"""Declare ROS 2 parameters from isp_core ParamSpecs, with values from config/*.yaml.

The contract follows ros2_controllers: every parameter is declared with its type,
description, range and read-only flag. The *value* each parameter is declared
with comes from the installed default files (:func:`isp_core.config.load_node_params`),
so ``--params-file`` / ``-p`` overrides given on the command line win over it, exactly
as on any ROS 2 node. The core objects are then built from the node's actual values
(:func:`node_flat_params`), never from the files directly.
"""

from __future__ import annotations

from array import array
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.node import Node
from rclpy.parameter import Parameter

from isp_core.config import (
    NODE_NAMES,
    ConfigError,
    ParamSpec,
    check_value,
    invalid_parameters_text,
    known_names,
    load_node_params,
    params_file_errors,
    unknown_name_reason,
)

__all__ = [
    "ROS_SPECS",
    "check_ros_args",
    "collect_specs",
    "declare_node_params",
    "node_flat_params",
    "reject_invalid",
    "ros_arg_overrides",
    "strip_ros",
]

#: ROS-only settings (``config/ros.yaml``, names under ``ros.``) shared by the nodes.
ROS_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "ros.time_mode",
        "string",
        "time source: 'lockstep' (plant owns /clock, deterministic) or 'realtime' (wall clock)",
        read_only=True,
        choices=("lockstep", "realtime"),
    ),
    ParamSpec(
        "ros.peer_timeout_s",
        "double",
        "wall time [s] a running node waits for a vanished peer before it exits with an error",
        min_value=0.05,
        max_value=3600.0,
    ),
    ParamSpec(
        "ros.lockstep_window_steps",
        "integer",
        "how many control steps [-] the swing table may publish ahead of /clock",
        min_value=2,
        max_value=10000,
        read_only=True,
    ),
    ParamSpec(
        "ros.qos.sensor_depth",
        "integer",
        "history depth [-] of gyro, encoder and torque command topics",
        min_value=1,
        max_value=100000,
        read_only=True,
    ),
    ParamSpec(
        "ros.qos.stream_depth",
        "integer",
        "history depth [-] of base motion and reference topics (> lockstep_window_steps + 2)",
        min_value=4,
        max_value=100000,
        read_only=True,
    ),
    ParamSpec(
        "ros.qos.record_depth",
        "integer",
        "history depth [-] of ground truth and controller signal topics",
        min_value=1,
        max_value=1000000,
        read_only=True,
    ),
    ParamSpec(
        "ros.clock_every_steps",
        "integer",
        "the plant publishes /clock every this many control steps [-] (1: every step); "
        "stamps of all data stay exact, only the nodes' sim time gets coarser",
        min_value=1,
        max_value=1000,
        read_only=True,
    ),
    ParamSpec(
        "ros.realtime_priority",
        "integer",
        "SCHED_FIFO priority [-] of the node's threads in both time modes (0: normal "
        "scheduling); refused without CAP_SYS_NICE or an rtprio limit (a warning, "
        "normal scheduling)",
        min_value=0,
        max_value=98,
        read_only=True,
    ),
    ParamSpec(
        "ros.block_steps",
        "integer",
        "samples per message [-] on the ground-truth, controller-signal and reference "
        "topics (1: one per message); block_steps + clock_every_steps <= "
        "lockstep_window_steps",
        min_value=1,
        max_value=1000,
        read_only=True,
    ),
    ParamSpec(
        "ros.wait_for_recorder",
        "bool",
        "plant and swing table start only once a recorder published on isp/recorder/ready "
        "(set by isp-graph so that no sample is lost)",
        read_only=True,
    ),
    ParamSpec(
        "ros.diagnostics_period_s",
        "double",
        "period [s] of the /diagnostics status, on the steady (wall) clock",
        min_value=0.05,
        max_value=60.0,
    ),
)

_KIND_TO_TYPE = {
    "double": ParameterType.PARAMETER_DOUBLE,
    "integer": ParameterType.PARAMETER_INTEGER,
    "bool": ParameterType.PARAMETER_BOOL,
    "string": ParameterType.PARAMETER_STRING,
    "double_array": ParameterType.PARAMETER_DOUBLE_ARRAY,
    "string_array": ParameterType.PARAMETER_STRING_ARRAY,
}


def collect_specs(*groups: Iterable[ParamSpec]) -> list[ParamSpec]:
    """Concatenate spec groups, dropping exact duplicates; conflicting duplicates raise.

    Several core modules may declare the same shared parameter (``timing.*``); it is
    declared once on the node.
    """
    out: dict[str, ParamSpec] = {}
    for group in groups:
        for spec in group:
            prev = out.get(spec.name)
            if prev is not None and prev != spec:
                # Same name, different declaration: keep the first, they must agree on kind.
                if prev.kind != spec.kind:
                    raise ConfigError(
                        f"{spec.name}: declared as {prev.kind} and as {spec.kind} by two modules"
                    )
                continue
            out[spec.name] = spec
    return list(out.values())


def _descriptor(spec: ParamSpec) -> ParameterDescriptor:
    desc = ParameterDescriptor()
    desc.name = spec.name
    desc.type = _KIND_TO_TYPE[spec.kind]
    desc.description = spec.description
    desc.read_only = spec.read_only
    extra = []
    if spec.choices:
        extra.append("one of: " + ", ".join(spec.choices))
    if spec.length is not None:
        extra.append(f"length {spec.length}")
    if extra:
        desc.additional_constraints = "; ".join(extra)
    lo, hi = spec.min_value, spec.max_value
    if spec.kind == "double" and (lo is not None or hi is not None):
        desc.floating_point_range = [
            FloatingPointRange(
                from_value=float(lo if lo is not None else -1.0e308),
                to_value=float(hi if hi is not None else 1.0e308),
                step=0.0,
            )
        ]
    elif spec.kind == "integer" and (lo is not None or hi is not None):
        desc.integer_range = [
            IntegerRange(
                from_value=int(lo if lo is not None else -(2**63)),
                to_value=int(hi if hi is not None else 2**63 - 1),
                step=0,
            )
        ]
    elif spec.kind == "double_array" and (lo is not None or hi is not None):
        # ROS checks ranges on scalars only; the element range goes into the text and
        # the on-set callback (reject_invalid) enforces it.
        desc.additional_constraints = "; ".join([*extra, f"each element in [{lo}, {hi}]"])
    return desc


def _ros_value(spec: ParamSpec, value: Any) -> Any:
    if spec.kind == "double":
        return float(value)
    if spec.kind == "double_array":
        return [float(v) for v in value]
    if spec.kind == "string_array":
        return [str(v) for v in value]
    return value


def _inferred_descriptor(name: str, value: Any) -> ParameterDescriptor:
    desc = ParameterDescriptor()
    desc.name = name
    desc.description = "no ParamSpec declares this name; value from config/*.yaml"
    desc.dynamic_typing = True
    return desc


def declare_node_params(
    node: Node,
    specs: Sequence[ParamSpec],
    *,
    defaults: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Declare every parameter the node sees in the default files, typed from ``specs``.

    Parameters
    ----------
    node : rclpy.node.Node
        The node (its name selects the params-file section).
    specs : sequence of ParamSpec
        Specs of every consumer on this node (core modules + :data:`ROS_SPECS` + own).
    defaults : mapping, optional
        Flat default values; :func:`load_node_params` of the node name when omitted.

    Returns
    -------
    dict
        Flat ``{name: value}`` of the node's actual values after overrides.

    Raises
    ------
    ConfigError
        If a spec'd parameter has no value in the default files, or a value is invalid.
    """
    flat = dict(load_node_params(node.get_name()) if defaults is None else defaults)
    by_name = {s.name: s for s in specs}
    missing = [s.name for s in specs if s.name not in flat]
    if missing:
        raise ConfigError(
            "parameters declared by the code but absent from config/*.yaml: " + ", ".join(missing)
        )
    unspecced = sorted(n for n in flat if n not in by_name)
    for name in sorted(flat):
        spec = by_name.get(name)
        if spec is None:
            node.declare_parameter(name, flat[name], _inferred_descriptor(name, flat[name]))
        else:
            _declare_typed(node, spec, flat[name])
    if unspecced:
        node.get_logger().debug("parameters without a ParamSpec: " + ", ".join(unspecced))
    actual = node_flat_params(node, flat.keys())
    errors = [r for s in specs if (r := check_value(s, actual[s.name]))]
    if errors:
        raise ConfigError(invalid_parameters_text(errors))
    return actual


def ros_arg_overrides(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """The ``--params-file`` paths and ``-p``/``--param`` items of a command line.

    Only the ROS arguments count: those after ``--ros-args`` up to ``--`` (rcl's rules;
    several ``--ros-args`` blocks are allowed).

    Returns
    -------
    (files, params)
        Paths as given, and ``[node:]name:=value`` items as given.
    """
    files: list[str] = []
    params: list[str] = []
    in_ros = False
    it = iter(argv)
    for arg in it:
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--" and in_ros:
            in_ros = False
        elif in_ros and arg == "--params-file":
            files += [next(it, "")]
        elif in_ros and arg in ("-p", "--param"):
            params += [next(it, "")]
    return files, params


def check_ros_args(argv: Sequence[str], known: Mapping[str, frozenset[str]] | None = None) -> None:
    """Refuse a command line whose params files or ``-p`` set a name no node reads there.

    The same rules as the offline tools (:func:`isp_core.config.params_file_errors`):
    a misspelled section or name, or a name of another node, is an error naming the
    file, the line and a close match. A ``-p`` name must be read by the node it names
    (``-p node:name:=value``) or, without a node, by some node.

    Raises
    ------
    ConfigError
        One line with every reason (``"; "`` between them).
    """
    files, params = ros_arg_overrides(argv)
    if not files and not params:
        return
    ref = known_names() if known is None else known
    errors: list[str] = []
    for path in files:
        errors += params_file_errors(path, ref)
    for item in params:
        name, sep, _value = item.partition(":=")
        node, colon, bare = name.rpartition(":")
        node = node.lstrip("/")
        section = node if colon and node in NODE_NAMES else "/**"
        if colon and section == "/**":
            continue  # another node's (or an unknown node's) parameter: not ours to judge
        if not sep:
            errors.append(f"-p {item}: expected [node:]name:=value")
        elif bare not in ref[section]:
            errors.append(f"-p {item}: {unknown_name_reason(section, bare, ref)}")
    if errors:
        raise ConfigError("; ".join(errors))


def _declare_typed(node: Node, spec: ParamSpec, default: Any) -> None:
    """Declare ``spec`` with its descriptor; an integer override stands for a double.

    rclpy refuses an INTEGER override (``--params-file``, ``-p``) for a DOUBLE
    parameter; YAML writes ``10`` for ``10.0`` easily, and the offline tools accept it,
    so the node must too. Such an override is taken once dynamically typed (its value
    as rcl resolved it), undeclared, and the parameter declared with its descriptor
    and the value as a double. Any other type mismatch raises as rclpy raises it.
    """
    try:
        node.declare_parameter(spec.name, _ros_value(spec, default), _descriptor(spec))
        return
    except InvalidParameterTypeException:
        if spec.kind not in ("double", "double_array"):
            raise
        loose = ParameterDescriptor(dynamic_typing=True)
        given = node.declare_parameter(spec.name, _ros_value(spec, default), loose).value
        node.undeclare_parameter(spec.name)
        as_double = _integer_as_double(spec, given)
        if as_double is None:
            raise
    node.declare_parameter(spec.name, as_double, _descriptor(spec), ignore_override=True)


def _integer_as_double(spec: ParamSpec, value: Any) -> float | list[float] | None:
    """``value`` (an integer, or integers and doubles) as the double (array) of ``spec``."""

    def number(v: Any) -> bool:
        return isinstance(v, int | float) and not isinstance(v, bool)

    if spec.kind == "double" and number(value):
        return float(value)
    if spec.kind == "double_array" and isinstance(value, Sequence | array):
        items = list(value)
        if all(number(v) for v in items):
            return [float(v) for v in items]
    return None


def node_flat_params(node: Node, names: Iterable[str]) -> dict[str, Any]:
    """Current values of ``names`` on ``node`` as a flat dict of plain Python values."""
    out: dict[str, Any] = {}
    for name in names:
        value = node.get_parameter(name).value
        if isinstance(value, tuple):
            value = list(value)
        elif hasattr(value, "tolist"):  # array.array for double arrays
            value = list(value)
        out[name] = value
    return out


def strip_ros(flat: Mapping[str, Any]) -> dict[str, Any]:
    """The flat set without the ROS-only ``ros.*`` names (what the core consumers see)."""
    return {k: v for k, v in flat.items() if not k.startswith("ros.")}


def reject_invalid(
    specs: Sequence[ParamSpec], params: Sequence[Parameter]
) -> SetParametersResult | None:
    """Check a candidate change against the specs; a refusal result or None when fine."""
    by_name = {s.name: s for s in specs}
    for p in params:
        spec = by_name.get(p.name)
        if spec is None:
            continue
        value = p.value
        if isinstance(value, tuple) or hasattr(value, "tolist"):
            value = list(value)
        reason = check_value(spec, value)
        if reason:
            return SetParametersResult(successful=False, reason=reason)
    return None
