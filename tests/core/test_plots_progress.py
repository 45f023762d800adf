"""Figures: every controller visible, the paper's on top; Monte Carlo scaled on the steady
window; a progress line for long runs."""

from __future__ import annotations

import multiprocessing
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from isp_core.cli import plots, sim
from isp_core.montecarlo import MonteCarloParams, draw_perturbation
from isp_core.simulation import Scenario, simulate

from isp_core.config import default_config_dir

ROAD = default_config_dir() / "scenarios" / "road.yaml"


def _capture(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    figs: list[Any] = []
    real = plots._save

    def save(fig: Any, path: Path) -> Path:
        figs.append(fig)
        return real(fig, path)

    monkeypatch.setattr(plots, "_save", save)
    return figs


def _lines(ax: Any) -> dict[str, Any]:
    return {ln.get_label(): ln for ln in ax.get_lines()}


def test_styles_are_distinct_and_the_paper_controller_is_drawn_last() -> None:
    styles = {(s["color"], str(s["ls"])) for s in plots.CONTROLLER_STYLES.values()}
    assert len(styles) == len(plots.CONTROLLER_STYLES)
    order = plots._draw_order(["bsmc_nn", "pid", "smc"])
    assert [c for _, c, _ in order][-1] == "bsmc_nn"
    z = {c: zz for zz, c, _ in order}
    lw = {c: st["lw"] for _, c, st in order}
    assert z["bsmc_nn"] > max(z["pid"], z["smc"])
    assert lw["bsmc_nn"] < min(lw["pid"], lw["smc"])  # narrower on top: the others show


@pytest.fixture(scope="module")
def road_runs() -> dict[str, Any]:
    sc = Scenario.load([ROAD]).with_overrides("/**", {"scenario.duration_s": 1.5})
    pert = draw_perturbation(MonteCarloParams.from_params(sc.plant), sc.seed, range(6))
    return {c: simulate(sc.with_controller(c), 6, pert) for c in ("bsmc_nn", "pid")}


def test_axis_plot_puts_bsmc_nn_on_top_with_a_log_panel(
    road_runs: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    figs = _capture(monkeypatch)
    single = {c: r for c, r in road_runs.items()}
    paths = plots.plot_axis(single, 0, tmp_path)
    by_name = dict(zip([p.stem for p in paths], figs, strict=True))
    fig = by_name["elevation_tracking_error"]
    assert len(fig.axes) == 2 and fig.axes[1].get_yscale() == "log"
    lines = _lines(fig.axes[0])
    assert lines["BSMC-NN"].get_zorder() > lines["PID"].get_zorder()
    assert lines["BSMC-NN"].get_linestyle() != lines["PID"].get_linestyle()
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend == ["BSMC-NN", "PID"]  # the given order, not the drawing order


def test_monte_carlo_is_scaled_on_the_steady_window(
    road_runs: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    figs = _capture(monkeypatch)
    plots.plot_monte_carlo(road_runs, 0, tmp_path, quantities=("rate",), steady_from_s=1.0)
    ax = figs[0].axes[0]
    lo_lim, hi_lim = ax.get_ylim()
    res = road_runs["pid"]
    x = res.los_rate_rad_s[:, :, 0] * 1e3
    steady = res.t_s >= 1.0
    # the transient reaches far beyond the steady band: the limits follow the latter
    assert np.abs(x[:, ~steady]).max() > 3.0 * max(abs(lo_lim), abs(hi_lim))
    for r in road_runs.values():
        y = r.los_rate_rad_s[:, steady, 0] * 1e3
        assert lo_lim <= np.percentile(y, 5.0, axis=0).min()
        assert hi_lim >= np.percentile(y, 95.0, axis=0).max()
    lines = _lines(ax)
    assert lines["BSMC-NN"].get_zorder() > lines["PID"].get_zorder()
    bands = ax.collections
    assert len(bands) == 2 and max(b.get_zorder() for b in bands) < lines["PID"].get_zorder()


def test_progress_line_every_few_seconds(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    done = multiprocessing.get_context("fork").Value("q", 0)
    monkeypatch.setattr(sim, "_DONE", done)
    seen = ""

    def wait_for(text: str) -> None:
        nonlocal seen
        deadline = time.monotonic() + 10.0
        while text not in seen and time.monotonic() < deadline:
            seen += capsys.readouterr().err
            time.sleep(0.01)  # polling the captured output, bounded
        assert text in seen, seen

    with sim._Progress(1000, "3 x 10 x 100 member-steps", every_s=0.02):
        wait_for("preparing 3 x 10 x 100 member-steps")
        sim._count(250)
        wait_for("25 % of 3 x 10 x 100 member-steps")
        sim._count(250)
        wait_for("s left")
        sim._count(500)
        wait_for("done, collecting the results")
    assert all(line.startswith("isp-sim: ") for line in seen.splitlines())
