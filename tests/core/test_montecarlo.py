"""Monte Carlo: seeded per-member factors, batch == single runs, percentiles."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from isp_core.cli.sim import main
from isp_core.metrics import TABLE2_ROWS
from isp_core.montecarlo import FACTOR_NAMES, MonteCarloParams, draw_perturbation
from isp_core.plant import Perturbation
from isp_core.simulation import Scenario, simulate
from scipy import stats

from isp_core.config import ConfigError, default_config_dir, load_node_params

CASE1 = str(default_config_dir() / "scenarios" / "case1.yaml")


def _params(**over: object) -> MonteCarloParams:
    flat = dict(load_node_params("isp_plant"))
    flat.update({f"monte_carlo.{k}": v for k, v in over.items()})
    return MonteCarloParams.from_params(flat)


def test_members_are_independent_of_the_batch() -> None:
    p = _params()
    batch = draw_perturbation(p, 5, list(range(6)))
    for i in range(6):
        single = draw_perturbation(p, 5, [i])
        for name in FACTOR_NAMES:
            assert getattr(single, name)[0] == getattr(batch, name)[i]
    shuffled = draw_perturbation(p, 5, [4, 1])
    assert shuffled.inertia_factor[0] == batch.inertia_factor[4]
    other_seed = draw_perturbation(p, 6, list(range(6)))
    assert not np.array_equal(other_seed.inertia_factor, batch.inertia_factor)


@pytest.mark.parametrize("dist", ["uniform", "normal"])
def test_factor_distributions(dist: str) -> None:
    ranges = {"inertia_factor": (0.8, 1.2), "friction_factor": (0.5, 2.0)}
    ranges["imbalance_factor"] = (0.0, 2.0)
    p = _params(distribution=dist, **{f"{k}_range": list(v) for k, v in ranges.items()})
    pert = draw_perturbation(p, 3, list(range(4000)))
    for name, (lo, hi) in ranges.items():
        x = getattr(pert, name)
        assert x.min() >= lo and x.max() <= hi
        if dist == "uniform":
            ref = stats.uniform(loc=lo, scale=hi - lo)
        else:
            ref = stats.truncnorm(-2.0, 2.0, loc=0.5 * (lo + hi), scale=0.25 * (hi - lo))
        # seeded, so this outcome is fixed; a wrong mapping gives p ~ 0
        assert stats.kstest(x, ref.cdf).pvalue > 1e-3, name


def test_bad_spreads_are_config_errors() -> None:
    with pytest.raises(ConfigError, match=r"low 1\.2 exceeds high 0\.8"):
        _params(inertia_factor_range=[1.2, 0.8])
    with pytest.raises(ConfigError, match=r"monte_carlo\.distribution"):
        _params(distribution="lognormal")
    with pytest.raises(ConfigError, match=r"monte_carlo\.inertia_factor_range"):
        _params(inertia_factor_range=[0.0, 1.0])  # below the plant's 0.1
    with pytest.raises(ConfigError, match=r"monte_carlo\.typo: unknown"):
        _params(typo=1)


def test_batch_equals_single_runs() -> None:
    sc = Scenario.load([CASE1]).with_overrides("/**", {"scenario.duration_s": 0.12})
    sc = sc.with_controller("bsmc_nn")
    p = _params()
    n = 3
    pert = draw_perturbation(p, sc.seed, list(range(n)))
    batch = simulate(sc, n_batch=n, perturbation=pert)
    for i in range(n):
        one = draw_perturbation(p, sc.seed, [i])
        single = simulate(sc, n_batch=1, perturbation=one, members=[i])
        for field in ("los_angle_rad", "los_rate_rad_s", "torque_applied_nm", "gyro_rad_s"):
            np.testing.assert_allclose(
                getattr(single, field)[0], getattr(batch, field)[i], rtol=1e-12, atol=1e-15
            )
    # the members really differ (perturbed plant, own sensor noise)
    assert not np.allclose(batch.torque_applied_nm[0], batch.torque_applied_nm[1])


def test_monte_carlo_cli_percentiles(tmp_path: Path) -> None:
    out = tmp_path / "mc"
    argv = [CASE1, "--monte-carlo", "5", "--controllers", "smc", "--out", str(out)]
    argv += ["--duration", "0.3", "--transient", "0.1", "--jobs", "1", "--quiet"]
    assert main(argv) == 0
    rec = json.loads((out / "metrics.json").read_text())
    mc = rec["monte_carlo"]
    assert mc["members"] == 5
    want = draw_perturbation(_params(), 1, list(range(5)))
    for name in FACTOR_NAMES:
        assert mc["factors"][name] == list(getattr(want, name))
    for axis in ("elevation", "azimuth"):
        entry = rec["metrics"]["smc"][axis]
        members = entry["members"]
        assert len(members) == 5
        for key, pct in entry["percentiles"].items():
            vals = np.array([m[key] for m in members], dtype=float)
            for q in (5, 50, 95):
                assert pct[f"p{q}"] == pytest.approx(np.percentile(vals, q), rel=1e-12, abs=0)
    # member 2 of the batch == a single run of member 2
    sc = Scenario.load([CASE1]).with_overrides("/**", {"scenario.duration_s": 0.3})
    pert = Perturbation(*(np.array([mc["factors"][k][2]]) for k in FACTOR_NAMES))
    single = simulate(sc.with_controller("smc"), 1, pert, members=[2]).metrics(0, 0.1, None)[0]
    got = rec["metrics"]["smc"]["elevation"]["members"][2]
    for key, value in single.to_dict().items():
        if value is not None and key != "disturbance_hz":
            assert got[key] == pytest.approx(value, rel=1e-9, abs=1e-15), key
    with (out / "monte_carlo_smc.csv").open(newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:4] == ["member", *FACTOR_NAMES]
    assert len(rows) == 6
    key = TABLE2_ROWS[1][0]
    col = rows[0].index(f"{key}_elevation")
    assert float(rows[3][col]) == pytest.approx(got[key], rel=1e-9)
    assert (out / "elevation_mc_tracking_error.png").is_file()
