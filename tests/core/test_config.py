"""The parameter-file loader: ROS 2 merge rules, validation, refusals."""

from __future__ import annotations

from pathlib import Path

import pytest

from isp_core.config import (
    ConfigError,
    ParamSpec,
    check_value,
    default_config_dir,
    load_node_params,
    load_yaml_sections,
    subtree,
    validate_params,
)


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_merge_order_follows_ros2(tmp_path: Path) -> None:
    base = _write(
        tmp_path,
        "a.yaml",
        "/**:\n  ros__parameters:\n    x: 1.0\n    g:\n      y: 2\n"
        "node_a:\n  ros__parameters:\n    x: 3.0\n",
    )
    over = _write(tmp_path, "b.yaml", "/node_a:\n  ros__parameters:\n    g:\n      y: 5\n")
    merged = load_node_params("node_a", [base], overlays=[over])
    # Node section beats /** in the same file; a later file beats an earlier one.
    assert merged == {"x": 3.0, "g.y": 5}
    other = load_node_params("node_b", [base, over])
    assert other == {"x": 1.0, "g.y": 2}
    # A later file's wildcard does not beat an earlier file's node section (rcl semantics).
    wild = _write(tmp_path, "c.yaml", "/**:\n  ros__parameters:\n    x: 9.0\n")
    assert load_node_params("node_a", [base, wild])["x"] == 3.0
    assert load_node_params("node_b", [base, wild])["x"] == 9.0


def test_bad_files_are_refused_with_the_reason(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_yaml_sections(tmp_path / "missing.yaml")
    bad = _write(tmp_path, "bad.yaml", "a: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_yaml_sections(bad)
    no_params = _write(tmp_path, "np.yaml", "node:\n  x: 1\n")
    with pytest.raises(ConfigError, match="ros__parameters"):
        load_yaml_sections(no_params)


SPECS = (
    ParamSpec("gain", "double", "a gain [1/s]", min_value=0.0, max_value=10.0),
    ParamSpec("count", "integer", "neurons [-]", min_value=1, read_only=True),
    ParamSpec("mode", "string", "mode", choices=("a", "b")),
    ParamSpec("vec", "double_array", "vector [rad]", length=2),
    ParamSpec("flag", "bool", "a switch"),
)


def test_validate_normalises_and_accepts() -> None:
    out = validate_params(
        {"gain": 2, "count": 50, "mode": "a", "vec": (1, 2.5), "flag": True}, SPECS
    )
    assert out == {"gain": 2.0, "count": 50, "mode": "a", "vec": [1.0, 2.5], "flag": True}
    assert isinstance(out["gain"], float)


@pytest.mark.parametrize(
    ("name", "value", "fragment"),
    [
        ("gain", -1.0, "below the minimum"),
        ("gain", 11.0, "above the maximum"),
        ("gain", float("nan"), "finite"),
        ("gain", "x", "expected a number"),
        ("gain", True, "expected a number"),
        ("count", 1.5, "expected an integer"),
        ("count", 0, "below the minimum"),
        ("mode", "c", "not one of"),
        ("vec", [1.0], "expected 2 elements"),
        ("vec", [1.0, float("inf")], "finite"),
        ("flag", 1, "true or false"),
    ],
)
def test_each_bad_value_names_parameter_and_reason(name: str, value: object, fragment: str) -> None:
    spec = next(s for s in SPECS if s.name == name)
    reason = check_value(spec, value)
    assert reason is not None
    assert reason.startswith(name) and fragment in reason


def test_missing_and_unknown_parameters_are_errors() -> None:
    with pytest.raises(ConfigError) as info:
        validate_params({"gain": 1.0, "typo": 3}, SPECS)
    text = str(info.value)
    assert "count: missing" in text and "typo: unknown parameter" in text
    # Parameters owned by another consumer of the same section can be let through.
    params = {"gain": 1.0, "count": 2, "mode": "b", "vec": [0, 0], "flag": False, "other.x": 1}
    assert "other.x" not in validate_params(params, SPECS, allow_unknown_prefixes=("other.",))


def test_subtree_strips_prefix() -> None:
    assert subtree({"a.b": 1, "a.c.d": 2, "ab": 3}, "a") == {"b": 1, "c.d": 2}


def test_default_files_are_found_and_parse() -> None:
    base = default_config_dir()
    assert (base / "gimbal.yaml").is_file()
    for node in ("isp_plant", "isp_controller", "isp_swing_table"):
        params = load_node_params(node)
        assert "scenario.duration_s" in params
