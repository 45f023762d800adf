"""Parameter files with typos are refused (exit 2, one line: file, key, close match)."""

from __future__ import annotations

from pathlib import Path

import pytest
from isp_core.cli.sim import main
from isp_core.simulation import Scenario

from isp_core.config import (
    ConfigError,
    check_params_file,
    default_config_dir,
    known_names,
    load_yaml_sections,
    params_file_errors,
    split_by_node,
    validate_params,
)

CASE1 = str(default_config_dir() / "scenarios" / "case1.yaml")

#: (file text, what the one line must say)
TYPOS: dict[str, tuple[str, list[str]]] = {
    "node_section": (
        "isp_plnt:\n  ros__parameters:\n    plant:\n      friction_enabled: false\n",
        [":1:", "unknown section 'isp_plnt'", "did you mean 'isp_plant'?"],
    ),
    "profile_prefix": (
        "isp_swing_table:\n  ros__parameters:\n    profle:\n      type: sweep\n",
        [":4:", "isp_swing_table", "'profle.type'", "did you mean 'profile'?"],
    ),
    "backstepping_prefix": (
        "isp_controller:\n  ros__parameters:\n    backsteping:\n      k1: 40.0\n",
        [":4:", "isp_controller", "'backsteping.k1'", "did you mean 'backstepping'?"],
    ),
    "plant_prefix": (
        "isp_plant:\n  ros__parameters:\n    plnt:\n      friction_enabled: false\n",
        [":4:", "isp_plant", "'plnt.friction_enabled'", "did you mean 'plant'?"],
    ),
    "leaf": (
        "isp_controller:\n  ros__parameters:\n    backstepping:\n      kk1: 40.0\n",
        [":4:", "'backstepping.kk1'", "did you mean 'backstepping.k1'?"],
    ),
    "wrong_node": (
        "isp_swing_table:\n  ros__parameters:\n    plant:\n      perturbation:\n"
        "        inertia_factor: 1.2\n",
        [":5:", "'plant.perturbation.inertia_factor' is a parameter of isp_plant", "not of"],
    ),
    "wildcard": (
        "/**:\n  ros__parameters:\n    scenario:\n      duraton_s: 2.0\n",
        [":4:", "/**", "'scenario.duraton_s'", "did you mean 'scenario.duration_s'?"],
    ),
}


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("case", sorted(TYPOS))
def test_isp_sim_refuses_a_typo_with_file_key_and_close_match(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    text, needles = TYPOS[case]
    path = _write(tmp_path, case, text)
    rc = main([CASE1, str(path), "--out", str(tmp_path / "r"), "--no-plots", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"isp-sim: error: {path}:")
    for needle in needles:
        assert needle in lines[0], lines[0]
    assert not (tmp_path / "r").exists()  # refused before anything ran


def test_every_typo_of_a_file_is_named_on_one_line(tmp_path: Path) -> None:
    text = "".join(TYPOS[c][0] for c in ("profile_prefix", "backstepping_prefix", "plant_prefix"))
    path = _write(tmp_path, "three", text)
    errors = params_file_errors(path)
    assert len(errors) == 3
    with pytest.raises(ConfigError) as info:
        check_params_file(path)
    assert "\n" not in str(info.value)
    assert all(e in str(info.value) for e in errors)


def test_spread_files_are_checked_too(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(
        tmp_path, "spread", "isp_plant:\n  ros__parameters:\n    monte_carlo:\n      memberz: 3\n"
    )
    argv = [CASE1, "--monte-carlo", "2", "--spread-file", str(path), "--no-plots", "--quiet"]
    assert main([*argv, "--out", str(tmp_path / "r")]) == 2
    assert "did you mean 'monte_carlo.members'?" in capsys.readouterr().err


def test_scenario_load_refuses_and_accepts() -> None:
    # every shipped scenario passes; the library call refuses what the tool refuses
    for path in sorted((default_config_dir() / "scenarios").glob("*.yaml")):
        assert params_file_errors(path) == [], path
        Scenario.load([path])


def test_scenario_load_raises_config_error(tmp_path: Path) -> None:
    path = _write(tmp_path, "t", TYPOS["profile_prefix"][0])
    with pytest.raises(ConfigError, match="did you mean 'profile'"):
        Scenario.load([path])


def test_known_names_follow_the_default_files() -> None:
    known = known_names()
    assert "profile.type" in known["isp_swing_table"]
    assert "profile.type" not in known["isp_plant"]
    assert "backstepping.k1" in known["isp_controller"]
    assert "gimbal.inner.ixx_kg_m2" in known["isp_controller"]  # a /** name
    assert "use_sim_time" in known["isp_plant"]
    assert known["/**"] == known["isp_plant"] | known["isp_controller"] | known["isp_swing_table"]


def test_split_by_node_sends_each_name_to_its_readers() -> None:
    split = split_by_node({"type": "smc", "scenario.duration_s": 2.0})
    assert split["isp_controller"] == {"type": "smc", "scenario.duration_s": 2.0}
    assert split["isp_plant"] == {"scenario.duration_s": 2.0}
    with pytest.raises(ConfigError, match="did you mean 'backstepping'"):
        split_by_node({"backsteping.k1": 3.0})


def test_yaml_syntax_error_names_file_and_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, "bad", "isp_plant:\n  ros__parameters:\n    a: [1, 2\n    b: 3\n")
    with pytest.raises(ConfigError) as info:
        load_yaml_sections(path)
    assert str(info.value).startswith(f"{path}:4:")
    assert "<unicode string>" not in str(info.value)
    assert main([CASE1, str(path), "--out", str(tmp_path / "r"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{path}:4:" in err[0], err


def test_invalid_parameters_message_is_proper_text() -> None:
    from isp_core.config import ParamSpec

    specs = [ParamSpec("a", "double", "a [-]", min_value=0.0), ParamSpec("b", "integer", "b")]
    with pytest.raises(ConfigError) as info:
        validate_params({"a": -1.0, "b": 1.5}, specs)
    text = str(info.value)
    assert text.startswith("2 invalid parameters: a: ")
    assert "; b: expected an integer" in text
    assert ":;" not in text and "\n" not in text
    with pytest.raises(ConfigError) as info:
        validate_params({"a": -1.0, "b": 1}, specs)
    assert str(info.value).startswith("invalid parameter: a: -1.0 is below the minimum")


def test_parameter_errors_come_before_the_metrics_window_check(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 0.5 s is shorter than the 1 s transient, but the refused gain is the real error
    path = _write(
        tmp_path, "gain", "isp_controller:\n  ros__parameters:\n    backstepping:\n      k1: -5.0\n"
    )
    argv = [CASE1, str(path), "--duration", "0.5", "--out", str(tmp_path / "r"), "--quiet"]
    assert main([*argv, "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert "backstepping.k1" in err
    assert "metrics window" not in err
