"""The gimbal held in real time: closed-loop figures of the real-time graph == offline.

docs/STATUS.md "Real time holds the gimbal". For BSMC-NN (the default) and PID, Case 1
runs 20 s on the wall clock through the launcher (plant, controller, swing table as
separate processes, SCHED_FIFO where allowed): the elevation RMS LOS rate after 1 s
(ground truth from the plant) must be within 15 % of ``isp-sim``'s on the same
scenario, with under 1 % of the run saturated, and the launcher's table must be there.
A run whose figures are off on a machine that did not keep real time in it (a plant
overrun slip, command latency p99 above 5 ms) skips with the figures that show why; a
run that held the gimbal through such stalls passes.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import REPO

pytestmark = pytest.mark.ros

SCENARIO = REPO / "config" / "scenarios" / "case1.yaml"
DURATION_S = 20.0
TOLERANCE = 0.15
#: What "the machine kept real time" means for the precondition (quiet runs here: 0 slips,
#: p99 1.2-1.4 ms).
MAX_SLIPS = 0
MAX_P99_MS = 5.0


def _logged_slips(plant_log: Path) -> int:
    """The last overrun-slip count the plant logged ("... (N slips, M ms so far)"), or 0."""
    text = plant_log.read_text(errors="replace") if plant_log.exists() else ""
    counts = re.findall(r"\((\d+) slips?, ", text)
    return int(counts[-1]) if counts else 0


@pytest.mark.parametrize("kind", ["bsmc_nn", "pid"])
def test_realtime_matches_offline(kind: str, tmp_path_factory: pytest.TempPathFactory) -> None:
    from conftest import graph_env
    from isp_bringup.graph import graph_figures, metrics_table, run_graph
    from isp_core.simulation import Scenario, simulate

    log_dir = tmp_path_factory.mktemp(f"rt-{kind}")
    run = run_graph(
        SCENARIO,
        mode="realtime",
        controller=kind,
        duration_s=DURATION_S,
        log_dir=log_dir,
        timeout_s=240.0,
        env=graph_env(50),
    )
    if not run.ok:
        # a run that ended early (a node's peer-lost stop) on a machine that stalled:
        # the plant's own log counts its overrun slips up to then
        slips = _logged_slips(log_dir / "isp_plant.log")
        if slips > MAX_SLIPS:
            pytest.skip(
                f"the machine did not keep real time in this run ({slips} plant overrun "
                f"slips before it ended: {run.message})"
            )
    assert run.ok, run.message
    figures, missing = graph_figures(run)
    rt = figures["elevation"]
    off = simulate(
        Scenario.load([SCENARIO])
        .with_overrides("/**", {"scenario.duration_s": DURATION_S})
        .with_controller(kind)
    ).metrics(axis=0, transient_s=1.0)[0]
    ratio = rt.los_rate_rms_mrad_s / off.los_rate_rms_mrad_s
    plant = run.summary.diagnostics.get("isp_plant", {})
    slips = int(float(plant.get("overrun_slips", "0")))
    p99_ms = float(plant.get("command_latency_run_p99_ms", "nan"))
    detail = (
        f"{kind}: real time {rt.los_rate_rms_mrad_s:.3f} mrad/s, offline "
        f"{off.los_rate_rms_mrad_s:.3f} mrad/s (ratio {ratio:.3f}), saturated "
        f"{rt.saturation_pct:.3g} %, missing {missing}; the plant: {slips} overrun slips, "
        f"command latency p99 {p99_ms:.3g} ms"
    )
    held = abs(ratio - 1.0) <= TOLERANCE
    held = held and rt.saturation_pct is not None and rt.saturation_pct < 1.0
    if not held and (slips > MAX_SLIPS or not p99_ms <= MAX_P99_MS):
        # Precondition of a failure: the machine kept real time in this run (the plant's
        # own figures). A host that stalls the whole VM (measured here: p99 18 ms,
        # overrun slips, 56 % on time, with nothing else running) makes the closed-loop
        # figures meaningless; the test then says so instead of judging the controller.
        # A run that held the gimbal through the stalls passes.
        pytest.skip(
            f"the machine did not keep real time in this run (needs <= {MAX_SLIPS} slips, "
            f"p99 <= {MAX_P99_MS} ms) and the figures are off: {detail}"
        )
    assert abs(ratio - 1.0) <= TOLERANCE, detail
    assert rt.saturation_pct is not None and rt.saturation_pct < 1.0, detail
    assert "Angle velocity, RMS" in metrics_table(run)
