#!/usr/bin/env python3
"""Fair gain tuning and the paper-comparison runs (docs/TUNING.md, docs/REPRODUCTION.md).

Usage (from the repository root)::

    .venv/bin/python tools/tune.py search [--quick] [--controllers bsmc_nn,bsmc,smc,pid,adrc]
    .venv/bin/python tools/tune.py evaluate [--controllers ...]   # cost of config/controller.yaml
    .venv/bin/python tools/tune.py report [--section case|interp|robust|swing|nn]

``search`` starts from ``config/controller.yaml`` and runs the same procedure for every
controller (docs/TUNING.md): a grid over the common bandwidth budget (outer/angle pole
``w_a``, inner/rate pole ``w_i``), then a coordinate search over each controller's own
parameters, minimising

    J = sum over Case 1, Case 2 of [ RMS LOS rate after 1 s (mrad/s) + peak |e| (mrad) ]

(elevation; Case 1 peak over the whole run, i.e. including the Eq. 54 acquisition as the
paper's "peak tracking angle error"; Case 2 peak after 1 s, i.e. the bump response).
A candidate is infeasible (J = inf) if ``validate_gains`` refuses it, if the run is not
finite, or if the designed torque ``T_c`` exceeds ``motor.torque_limit_nm`` after the first
0.2 s (only the initial catch of the moving base may use the limit). BSMC and BSMC-NN share
``backstepping.*`` (their budget grid is scored on the sum of both costs). It prints the
chosen values; copying them into ``config/controller.yaml`` is a manual, documented step.

``report`` prints the markdown tables of docs/REPRODUCTION.md from full-length runs.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from isp_core.controllers import validate_gains
from isp_core.plant import Perturbation
from isp_core.simulation import Scenario, SimResult, simulate
from isp_core.timing import DELAY_MARGIN_PERIODS

ROOT = Path(__file__).resolve().parents[1]

from isp_core.config import ConfigError  # noqa: E402

CONTROLLERS: tuple[str, ...] = ("bsmc_nn", "bsmc", "smc", "pid", "adrc")
LABELS = {"bsmc_nn": "BSMC-NN", "bsmc": "BSMC", "smc": "SMC", "pid": "PID", "adrc": "ADRC"}
SCENARIO_DIR = ROOT / "config" / "scenarios"

#: Tuning run lengths [s]: the scenario files' own durations (Case 1: 6 s, Case 2: 5 s);
#: --quick: Case 1 transient + 2 whole periods, Case 2 bump 1.375-1.875 s + 1.1 s recovery.
TUNE_DURATION_S: dict[str, float | None] = {"case1": None, "case2": None}
TUNE_DURATION_QUICK_S: dict[str, float | None] = {"case1": 3.0, "case2": 3.0}
#: The initial catch of the base (it moves at t = 0, the gimbal is at rest) may saturate.
TORQUE_GRACE_S = 0.2

#: Command-link delay every candidate is scored with, the same for every controller
#: (docs/TUNING.md): (fixed periods, uniform jitter periods). One period: a driver that
#: applies each command on arrival holds it over the period after the one it answers.
TUNE_DELAY: tuple[int, int] = (1, 0)
#: Delay margin every candidate must have: Case 1 with this delay keeps its peak
#: tracking error after 1 s below MARGIN_PEAK_MRAD (else infeasible).
MARGIN_DELAY: tuple[int, int] = DELAY_MARGIN_PERIODS
MARGIN_PEAK_MRAD = 5.0
MARGIN_DURATION_S = 3.0

#: Common bandwidth budget [rad/s]: outer (angle) and inner (rate / sliding / ESO) poles.
#: Cap: inner <= 300 rad/s (48 Hz, ~f_s / 20 at 1 kHz with ~1.5 samples of delay).
OUTER_GRID = (30.0, 60.0, 100.0)
INNER_GRID = (100.0, 150.0, 200.0, 300.0)
INNER_CAP = max(INNER_GRID)
OUTER_GRID_QUICK = (60.0,)
INNER_GRID_QUICK = (150.0, 300.0)


def sig3(x: float) -> float:
    """Round to 3 significant digits (values written to the YAML)."""
    if x == 0.0:
        return 0.0
    return float(f"{x:.3g}")


def k_lambda_for(h: float) -> float:
    """K_lambda = 1.1 (0.5 h^2 + 0.5) to 3 digits: a 10 % margin over the stability bound."""
    return sig3(1.1 * (0.5 * h * h + 0.5))


def nominal_inertia(flat: Mapping[str, Any]) -> tuple[float, float]:
    """Nominal [elevation, azimuth] inertia [kg m^2] at the initial elevation angle."""
    th = float(flat["scenario.initial_los_rad"][0])
    j_el = float(flat["gimbal.inner.ixx_kg_m2"])
    j_az = (
        float(flat["gimbal.outer.izz_kg_m2"])
        + float(flat["gimbal.inner.iyy_kg_m2"]) * math.cos(th) ** 2
        + float(flat["gimbal.inner.izz_kg_m2"]) * math.sin(th) ** 2
    )
    return j_el, j_az


def bandwidth_gains(ctrl: str, w_a: float, w_i: float, flat: Mapping[str, Any]) -> dict[str, Any]:
    """Map the common budget (w_a outer, w_i inner) [rad/s] onto each controller's gains."""
    if ctrl in ("bsmc", "bsmc_nn"):
        # Only K1 + c1 and h shape the nominal error dynamics (CONTROLLERS.md): equal split.
        return {
            "backstepping.k1": w_a / 2.0,
            "backstepping.c1": w_a / 2.0,
            "backstepping.h": w_i,
            "backstepping.k_lambda": k_lambda_for(w_i),
        }
    if ctrl == "smc":
        return {"smc.c": w_a, "smc.k": w_i}
    if ctrl == "pid":
        j = nominal_inertia(flat)
        ratio = float(flat["pid.rate_ki"][0]) / float(flat["pid.rate_kp"][0]) / w_i0(flat)
        kp = [sig3(jj * w_i) for jj in j]
        return {
            "pid.angle_kp": [w_a, w_a],
            "pid.rate_kp": kp,
            # Keep the PI corner at the same fraction of the crossover.
            "pid.rate_ki": [sig3(k * ratio * w_i) for k in kp],
        }
    if ctrl == "adrc":
        return {"adrc.omega_c": w_a, "adrc.omega_o": w_i}
    raise ValueError(f"unknown controller '{ctrl}'")


def w_i0(flat: Mapping[str, Any]) -> float:
    """Current PID rate crossover [rad/s] implied by rate_kp / J_el."""
    return float(flat["pid.rate_kp"][0]) / nominal_inertia(flat)[0]


def switching_values(flat: Mapping[str, Any], prefix: str) -> list[Any]:
    """Joint coordinate (switching, boundary layer): sign, or saturation with a Phi [rad/s]."""
    phi0 = float(flat[f"{prefix}.boundary_layer"])
    return [["sign", phi0]] + [["saturation", p] for p in (0.005, 0.05, 0.5, 5.0)]


# Each controller's own parameters: (name, candidate values), searched one at a time; a
# name "a+b" is one coordinate over pairs of values.
def own_space(ctrl: str, flat: Mapping[str, Any], quick: bool) -> list[tuple[str, list[Any]]]:
    """Coordinate-search space of each controller's non-bandwidth parameters."""
    if ctrl == "bsmc":
        space: list[tuple[str, list[Any]]] = [
            ("bsmc.f_bar", [0.0, 5.0, 15.0, 40.0]),
            ("bsmc.phi", [0.0, 0.05, 0.2]),
            ("bsmc.switching+bsmc.boundary_layer", switching_values(flat, "bsmc")),
        ]
    elif ctrl == "smc":
        space = [
            ("smc.eta", [0.0, 5.0, 15.0, 40.0]),
            ("smc.switching+smc.boundary_layer", switching_values(flat, "smc")),
        ]
    elif ctrl == "bsmc_nn":
        space = [
            ("bsmc_nn.gamma2", [100.0, 1000.0, 10000.0, 30000.0]),
            ("bsmc_nn.gamma1", [5.0, 50.0, 500.0, 1500.0]),
            ("bsmc_nn.input_scale", [[0.1, 5.0], [0.01, 0.5]]),
        ]
    elif ctrl == "pid":
        kp = list(map(float, flat["pid.rate_kp"]))
        wi = w_i0(flat)
        space = [
            ("pid.rate_ki", [[sig3(k * wi * r) for k in kp] for r in (0.1, 0.25, 0.5)]),
            ("pid.angle_ki", [[0.0, 0.0], [200.0, 200.0], [800.0, 800.0]]),
        ]
    elif ctrl == "adrc":
        space = [("adrc.b0_scale", [0.7, 1.0, 1.4])]
    else:
        raise ValueError(f"unknown controller '{ctrl}'")
    if quick:
        space = [(n, v) for n, v in space][:2]
    return space


def adaptation_bandwidth(flat: Mapping[str, Any]) -> float:
    """BSMC-NN adaptation pole sqrt(Gamma) [rad/s] at z = 0 (docs/CONTROLLERS.md).

    Near z = 0 the estimate F_hat = W^T Theta + eps obeys F_hat_dot ~ Gamma s with
    Gamma = gamma1 sum Theta_i(0)^2 + gamma2: an integral action on s whose loop
    s_ddot + h s_dot + Gamma s = ... has the natural frequency sqrt(Gamma).
    """
    lo, hi = (float(v) for v in flat["bsmc_nn.centre_range"])
    c = np.linspace(lo, hi, int(flat["bsmc_nn.n_neurons"]))
    eta = float(flat["bsmc_nn.width"])
    theta0 = np.exp(-2.0 * c * c / eta**2)  # centres c_i [1, 1], z = 0
    gamma = float(flat["bsmc_nn.gamma1"]) * float(np.sum(theta0**2)) + float(flat["bsmc_nn.gamma2"])
    return math.sqrt(gamma)


def budget_violation(ctrl: str, flat: Mapping[str, Any]) -> str:
    """'' if the candidate stays inside the bandwidth budget, else the reason.

    The grid sets each controller's outer and inner poles; three parameters add a loop or
    a small-signal gain the grid does not see, and must stay under the inner cap
    ``INNER_CAP`` too: BSMC-NN's adaptation (an integral action on s, natural frequency
    sqrt(Gamma)); the boundary layer of BSMC / SMC in ``saturation`` mode, whose slope
    adds ``(F_bar + h phi) / Phi`` (``eta / Phi``) to the s-gain ``h`` (``k``). The
    discontinuous ``sign`` mode (the paper's) has no small-signal gain and is allowed as is.
    """
    if ctrl == "bsmc_nn":
        w_nn = adaptation_bandwidth(flat)
        if w_nn > INNER_CAP:
            return f"adaptation sqrt(Gamma) = {w_nn:.0f} rad/s > {INNER_CAP:g} rad/s"
    if ctrl == "bsmc" and flat["bsmc.switching"] == "saturation":
        h = float(flat["backstepping.h"])
        gain = h + (float(flat["bsmc.f_bar"]) + h * float(flat["bsmc.phi"])) / float(
            flat["bsmc.boundary_layer"]
        )
        if gain > INNER_CAP:
            return f"h + (F_bar + h phi) / Phi = {gain:.0f} 1/s > {INNER_CAP:g} 1/s"
    if ctrl == "smc" and flat["smc.switching"] == "saturation":
        gain = float(flat["smc.k"]) + float(flat["smc.eta"]) / float(flat["smc.boundary_layer"])
        if gain > INNER_CAP:
            return f"k + eta / Phi = {gain:.0f} 1/s > {INNER_CAP:g} 1/s"
    return ""


def coordinate_values(name: str, value: Any) -> dict[str, Any]:
    """{parameter: value} of one coordinate ("a+b" takes a pair)."""
    names = name.split("+")
    if len(names) == 1:
        return {name: value}
    return dict(zip(names, value, strict=True))


@dataclass(frozen=True)
class CaseScore:
    """One case's cost terms (elevation)."""

    rate_rms_mrad_s: float
    peak_error_mrad: float
    torque_ok: bool

    @property
    def cost(self) -> float:
        return self.rate_rms_mrad_s + self.peak_error_mrad if self.torque_ok else math.inf


def scenario(
    case: str, duration_s: float | None = None, delay: tuple[int, int] = (0, 0)
) -> Scenario:
    """Default config + ``config/scenarios/<case>.yaml`` (+ a run length, + a command delay).

    ``delay = (periods, jitter periods)``: the ``faults.command_link`` fault on the whole
    run without losses (``(0, 0)``: none).
    """
    sc = Scenario.load([SCENARIO_DIR / f"{case}.yaml"])
    if duration_s is not None:
        sc = sc.with_overrides("/**", {"scenario.duration_s": float(duration_s)})
    if delay != (0, 0):
        sc = sc.with_overrides(
            "isp_plant",
            {
                "faults.command_link.enabled": True,
                "faults.command_link.start_s": 0.0,
                "faults.command_link.duration_s": 1e6,
                "faults.command_link.delay_steps": int(delay[0]),
                "faults.command_link.jitter_steps": int(delay[1]),
                "faults.command_link.loss_probability": 0.0,
            },
        )
    return sc


def run(
    ctrl: str,
    gains: Mapping[str, Any],
    sc: Scenario,
    n_batch: int = 1,
    perturbation: Perturbation | None = None,
) -> SimResult:
    """One closed-loop run with ``gains`` overriding config/controller.yaml."""
    s = sc.with_controller(ctrl).with_overrides("isp_controller", dict(gains))
    return simulate(s, n_batch=n_batch, perturbation=perturbation)


def torque_ok(res: SimResult, member: int = 0, axis: int = 0) -> bool:
    """T_c within the limit after the grace time, and the run finite."""
    tc = res.torque_cmd_nm[member, :, axis]
    late = res.t_s >= TORQUE_GRACE_S
    finite = bool(np.all(np.isfinite(res.los_angle_rad[member])))
    return finite and bool(np.all(np.abs(tc[late]) <= res.torque_limit_nm + 1e-12))


def score(res: SimResult, case: str, member: int = 0) -> CaseScore:
    """Cost terms of one run (docs/TUNING.md)."""
    m = res.metrics(axis=0, transient_s=1.0)[member]
    peak = m.tracking_error_peak_total_mrad if case == "case1" else m.tracking_error_peak_mrad
    return CaseScore(float(m.los_rate_rms_mrad_s), float(peak), torque_ok(res, member))


def margin_peak_mrad(res: SimResult, member: int = 0) -> float:
    """Peak elevation tracking error after 1 s [mrad] (inf if the run is not finite)."""
    if not bool(np.all(np.isfinite(res.los_angle_rad[member]))):
        return math.inf
    return float(res.metrics(axis=0, transient_s=1.0)[member].tracking_error_peak_mrad)


class Evaluator:
    """Cached cost of (controller, gains) over the tuning cases."""

    def __init__(
        self,
        durations: Mapping[str, float | None],
        verbose: bool = True,
        delay: tuple[int, int] = TUNE_DELAY,
    ) -> None:
        self.scenarios = {c: scenario(c, d, delay) for c, d in durations.items()}
        self.margin = scenario("case1", MARGIN_DURATION_S, MARGIN_DELAY)
        self.base = self.scenarios["case1"].controller
        self.cache: dict[tuple[str, str], tuple[float, dict[str, CaseScore]]] = {}
        self.verbose = verbose
        self.n_runs = 0

    def __call__(self, ctrl: str, gains: Mapping[str, Any]) -> tuple[float, dict[str, CaseScore]]:
        key = (ctrl, repr(sorted(gains.items())))
        if key in self.cache:
            return self.cache[key]
        try:
            validate_gains(ctrl, {**self.base, **gains})
        except ConfigError as exc:
            out: tuple[float, dict[str, CaseScore]] = (math.inf, {})
            if self.verbose:
                print(f"    refused: {exc}")
            self.cache[key] = out
            return out
        over = budget_violation(ctrl, {**self.base, **gains})
        if over:
            if self.verbose:
                print(f"    over budget: {over}")
            self.cache[key] = (math.inf, {})
            return self.cache[key]
        self.n_runs += 1
        margin_peak = margin_peak_mrad(run(ctrl, gains, self.margin))
        if not margin_peak < MARGIN_PEAK_MRAD:
            if self.verbose:
                print(
                    f"    no delay margin: peak {margin_peak:.3g} mrad after 1 s with "
                    f"{MARGIN_DELAY[0]}+{MARGIN_DELAY[1]} periods of command delay"
                )
            self.cache[key] = (math.inf, {})
            return self.cache[key]
        scores = {}
        for case, sc in self.scenarios.items():
            self.n_runs += 1
            scores[case] = score(run(ctrl, gains, sc), case)
        total = sum(s.cost for s in scores.values())
        out = (total, scores)
        self.cache[key] = out
        if self.verbose:
            terms = "  ".join(
                f"{c}: rate {s.rate_rms_mrad_s:.3f} peak {s.peak_error_mrad:.3f}"
                f"{'' if s.torque_ok else ' TORQUE'}"
                for c, s in scores.items()
            )
            print(f"    J = {total:9.4f}  {terms}", flush=True)
        return out


def fmt(gains: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in gains.items())


def search(controllers: Sequence[str], quick: bool) -> dict[str, dict[str, Any]]:
    """The tuning procedure of docs/TUNING.md; returns the chosen overrides per controller."""
    ev = Evaluator(TUNE_DURATION_QUICK_S if quick else TUNE_DURATION_S)
    flat = ev.base
    outer = OUTER_GRID_QUICK if quick else OUTER_GRID
    inner = INNER_GRID_QUICK if quick else INNER_GRID
    chosen: dict[str, dict[str, Any]] = {c: {} for c in controllers}
    t0 = time.time()

    def grid(group: Sequence[str]) -> None:
        best: tuple[float, float, float] = (math.inf, 0.0, 0.0)
        for w_a in outer:
            for w_i in inner:
                total = 0.0
                for c in group:
                    g = {**chosen[c], **bandwidth_gains(c, w_a, w_i, {**flat, **chosen[c]})}
                    print(f"  [{c}] w_a={w_a:g} w_i={w_i:g}: {fmt(g)}")
                    total += ev(c, g)[0]
                if total < best[0]:
                    best = (total, w_a, w_i)
        _, w_a, w_i = best
        if not math.isfinite(best[0]):
            raise RuntimeError(f"no feasible bandwidth for {group}")
        print(f"  -> {'+'.join(group)}: w_a = {w_a:g}, w_i = {w_i:g} (J = {best[0]:.4f})")
        for c in group:
            chosen[c].update(bandwidth_gains(c, w_a, w_i, {**flat, **chosen[c]}))

    def coordinate(c: str) -> None:
        for name, values in own_space(c, {**flat, **chosen[c]}, quick):
            best_v, best_j = None, math.inf
            for v in values:
                g = {**chosen[c], **coordinate_values(name, v)}
                print(f"  [{c}] {name} = {v}")
                j = ev(c, g)[0]
                if j < best_j - 1e-9:
                    best_v, best_j = v, j
            if best_v is not None:
                chosen[c].update(coordinate_values(name, best_v))
                print(f"  -> {name} = {best_v} (J = {best_j:.4f})")

    # Rounds of: 1. the bandwidth-budget grid (BSMC and BSMC-NN jointly: they share
    # backstepping.*), 2. a coordinate pass over each controller's own parameters.
    shared = [c for c in ("bsmc", "bsmc_nn") if c in controllers]
    for rnd in range(1 if quick else 2):
        if shared:
            print(f"== round {rnd + 1}: bandwidth grid {'+'.join(shared)} (shared backstepping.*)")
            grid(shared)
        for c in controllers:
            if c not in shared:
                print(f"== round {rnd + 1}: bandwidth grid {c}")
                grid([c])
        for c in controllers:
            print(f"== round {rnd + 1}: own parameters {c}")
            coordinate(c)
    print(f"\n== result ({ev.n_runs} runs, {time.time() - t0:.0f} s)")
    for c in controllers:
        j, _ = ev(c, chosen[c])
        print(f"{LABELS[c]:8s} J = {j:.4f}  {fmt(chosen[c])}")
    return chosen


# ---------------------------------------------------------------------------------------
# Report runs (docs/REPRODUCTION.md)


def _num(x: float | None) -> float:
    if x is None:
        raise ValueError("metric missing (torque not recorded?)")
    return float(x)


def row_metrics(res: SimResult, member: int = 0, transient_s: float = 1.0) -> dict[str, float]:
    """The paper's quantities for one elevation run."""
    m = res.metrics(axis=0, transient_s=transient_s, disturbance_hz=None)[member]
    t = res.t_s
    w = t >= t[0] + transient_s
    joint = res.joint_angle_rad[member, :, 0]
    return {
        "peak_err_total": float(m.tracking_error_peak_total_mrad),
        "peak_err_w": float(m.tracking_error_peak_mrad),
        "rms_err_w": float(m.tracking_error_rms_mrad),
        "rate_rms": float(m.los_rate_rms_mrad_s),
        "rate_peak": float(m.los_rate_peak_mrad_s),
        "los_ptp": float(m.los_angle_ptp_mrad),
        "joint_rms": 1e3 * float(np.sqrt(np.mean(joint[w] ** 2))),
        "torque_peak": _num(m.torque_peak_nm),
        "sat_pct": _num(m.saturation_pct),
        "torque_cmd_peak_late": float(
            np.max(np.abs(res.torque_cmd_nm[member, t >= TORQUE_GRACE_S, 0]))
        ),
    }


def table(rows: Mapping[str, Mapping[str, float]], keys: Sequence[tuple[str, str]]) -> str:
    names = list(rows)
    out = ["| quantity | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for key, label in keys:
        out.append(f"| {label} | " + " | ".join(f"{rows[n][key]:.4g}" for n in names) + " |")
    return "\n".join(out)


CASE_KEYS = [
    ("peak_err_total", "peak tracking error, whole run [mrad]"),
    ("peak_err_w", "peak tracking error after 1 s [mrad]"),
    ("rms_err_w", "RMS tracking error after 1 s [mrad]"),
    ("rate_rms", "RMS LOS rate after 1 s [mrad/s]"),
    ("rate_peak", "peak LOS rate after 1 s [mrad/s]"),
    ("los_ptp", "LOS angle peak-to-peak after 1 s [mrad]"),
    ("joint_rms", "RMS gimbal (joint) angle after 1 s [mrad]"),
    ("torque_peak", "peak applied torque [N m]"),
    ("torque_cmd_peak_late", "peak designed torque T_c after 0.2 s [N m]"),
    ("sat_pct", "T_c saturated [% of run]"),
]


#: Untuned variants shown beside the tuned controllers (context, not part of the comparison).
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "BSMC paper-style (F_bar 15, phi 0.05, sgn)": ("bsmc", {"bsmc.f_bar": 15.0, "bsmc.phi": 0.05}),
    "BSMC-NN slow NN (gamma 50/1000)": (
        "bsmc_nn",
        {"bsmc_nn.gamma1": 50.0, "bsmc_nn.gamma2": 1000.0},
    ),
}


def report_cases(
    overrides: Mapping[str, Any] | None = None,
    label: str = "",
    cases: Sequence[str] = ("case1", "case2"),
) -> None:
    """Tables of the paper's quantities for every controller (and VARIANTS)."""
    for case in cases:
        sc = scenario(case)
        if overrides:
            sc = sc.with_overrides("isp_swing_table", dict(overrides))
        rows = {LABELS[c]: row_metrics(run(c, {}, sc)) for c in CONTROLLERS}
        for name, (c, g) in VARIANTS.items():
            rows[name] = row_metrics(run(c, g, sc))
        print(f"\n### {case} {label} ({sc.duration_s:g} s)\n")
        print(table(rows, CASE_KEYS))


def report_interp() -> None:
    """Case 1 with the base-rate reading of Eq. 52 (DISTURBANCES.md)."""
    report_cases({"profile.case1.interpretation": "rate_deg_s"}, "(case1 rate_deg_s)", ("case1",))


def report_robust() -> None:
    """Perturbed plants, one batch per controller (members = perturbations)."""
    cases = [(1.0, 1.0, 1.0), (1.3, 1.0, 1.0), (1.0, 2.0, 1.0), (1.3, 2.0, 1.0), (0.7, 2.0, 2.0)]
    pert = Perturbation(*(np.array(v, dtype=np.float64) for v in zip(*cases, strict=True)))
    for case in ("case1", "case2"):
        sc = scenario(case)
        print(f"\n### robustness {case}: inertia x, friction x, imbalance x\n")
        head = "| controller | " + " | ".join(f"J{a}/F{b}/M{c}" for a, b, c in cases) + " |"
        print(head + "\n|---|" + "---|" * len(cases))
        for c in CONTROLLERS:
            res = run(c, {}, sc, n_batch=len(cases), perturbation=pert)
            cells = []
            for i in range(len(cases)):
                r = row_metrics(res, i)
                pk = r["peak_err_total"] if case == "case1" else r["peak_err_w"]
                ok = "" if torque_ok(res, i) else "*"
                cells.append(f"{pk:.3g} / {r['rate_rms']:.3g}{ok}")
            print(f"| {LABELS[c]} | " + " | ".join(cells) + " |")
        print(
            "\n(peak tracking error [mrad] / RMS LOS rate after 1 s [mrad/s]; * = T_c over the"
            " limit after 0.2 s)"
        )


def report_swing() -> None:
    """Table 2: swing table, 4-18 s window, gyro reading as the LOS rate."""
    sc = scenario("swing_table", 18.0)
    rows = {}
    for c in CONTROLLERS:
        res = run(c, {}, sc)
        m = res.metrics(axis=0, transient_s=4.0)[0]
        gyro_x = res.gyro_rad_s[0, :, 0]
        w = res.t_s >= 4.0
        rows[LABELS[c]] = {
            "err_max": float(m.tracking_error_peak_mrad),
            "err_rms": float(m.tracking_error_rms_mrad),
            "rate_max": float(m.los_rate_peak_mrad_s),
            "rate_rms": float(m.los_rate_rms_mrad_s),
            "gyro_max": 1e3 * float(np.max(np.abs(gyro_x[w]))),
            "gyro_rms": 1e3 * float(np.sqrt(np.mean(gyro_x[w] ** 2))),
            "az_err_max": float(res.metrics(axis=1, transient_s=4.0)[0].tracking_error_peak_mrad),
        }
    print("\n### swing table, 4-18 s\n")
    print(
        table(
            rows,
            [
                ("err_max", "tracking error abs max [mrad]"),
                ("err_rms", "tracking error RMS [mrad]"),
                ("rate_max", "LOS rate abs max (truth) [mrad/s]"),
                ("rate_rms", "LOS rate RMS (truth) [mrad/s]"),
                ("gyro_max", "gyro x abs max [mrad/s]"),
                ("gyro_rms", "gyro x RMS [mrad/s]"),
                ("az_err_max", "azimuth tracking error abs max [mrad]"),
            ],
        )
    )


def report_nn() -> None:
    """What the network learns: its output against the disturbance it should cancel."""
    for case in ("case1", "case2"):
        sc = scenario(case)
        res = run("bsmc_nn", {}, sc)
        t = res.t_s
        est = res.signals["disturbance_est"][0, :, 0]
        b = res.signals["b_nominal"][0, :, 0]
        # Lumped disturbance in rad/s^2 seen by the elevation loop: friction + imbalance
        # (the dominant parts of F) times b.
        dist = (res.friction_torque_nm[0, :, 0] + res.imbalance_torque_nm[0, :, 0]) * b
        w = t >= 1.0
        corr = float(np.corrcoef(est[w], dist[w])[0, 1])
        gain = float(np.dot(est[w], dist[w]) / np.dot(dist[w], dist[w]))
        wn = res.signals["nn_weight_norm"][0, :, 0]
        print(
            f"{case}: NN output (W^T Theta + eps) vs -(friction+imbalance)*b after 1 s: "
            f"corr {corr:+.3f}, LS gain {gain:+.3f}; RMS NN {np.sqrt(np.mean(est[w] ** 2)):.2f}, "
            f"RMS dist {np.sqrt(np.mean(dist[w] ** 2)):.2f} rad/s^2; "
            f"||W|| {wn[0]:.3f} -> {wn[-1]:.3f}; eps_hat end "
            f"{res.signals['eps_hat'][0, -1, 0]:+.3f}"
        )
        # Theta spread: how much the basis varies with z (it is nearly constant).
        s = res.signals["s"][0, :, 0]
        z1 = res.signals["z1"][0, :, 0]
        print(
            f"       |s| max after 1 s {np.max(np.abs(s[w])):.4f} rad/s, |z1| max "
            f"{np.max(np.abs(z1[w])):.5f} rad"
        )


#: The gains before the delay-margin retune and the paper's update law (for the tables of
#: docs/REPRODUCTION.md "Delay margin": the old figures beside the new).
BEFORE_MARGIN: dict[str, dict[str, Any]] = {
    "bsmc_nn": {
        "bsmc_nn.robust": "none",
        "bsmc_nn.saturation_freeze": False,
        "bsmc_nn.max_adapt_step_s": 1e3,
    },
    "bsmc": {"bsmc.f_bar": 0.0},
    "smc": {},
    "pid": {"pid.angle_kp": [100.0, 100.0]},
    "adrc": {},
}
DELAY_COLUMNS: tuple[tuple[int, int], ...] = (
    (0, 0),
    (1, 0),
    (2, 0),
    (3, 0),
    (3, 1),
    (4, 0),
    (5, 0),
)


def report_delay() -> None:
    """Delay margin: Case 1 (3 s) per controller and command delay, now and before."""
    for label, gains in (("now", None), ("before the retune (paper law)", BEFORE_MARGIN)):
        print(f"\n### delay margin, case1 3 s, {label}\n")
        head = " | ".join(f"{d}+{j}" if j else f"{d}" for d, j in DELAY_COLUMNS)
        print(f"| controller | {head} |\n|---|" + "---|" * len(DELAY_COLUMNS))
        for c in CONTROLLERS:
            cells = []
            for d in DELAY_COLUMNS:
                res = run(c, {} if gains is None else gains[c], scenario("case1", 3.0, d))
                if not bool(np.all(np.isfinite(res.los_angle_rad))):
                    cells.append("diverged")
                    continue
                m = res.metrics(axis=0, transient_s=1.0)[0]
                late = res.t_s >= 1.0
                tc = np.abs(res.torque_cmd_nm[0, late]) > res.torque_limit_nm
                sat = 100.0 * float(np.mean(np.any(tc, axis=1)))
                cells.append(
                    f"{m.los_rate_rms_mrad_s:.3g} / {m.tracking_error_peak_mrad:.3g} ({sat:.0f} %)"
                )
            print(f"| {LABELS[c]} | " + " | ".join(cells) + " |")
    print(
        "\n(RMS LOS rate after 1 s [mrad/s] / peak tracking error after 1 s [mrad] (T_c"
        " saturated after 1 s); columns: command delay in periods + uniform jitter periods)"
    )


def evaluate(controllers: Sequence[str]) -> None:
    """Cost of the gains in config/controller.yaml, with the tuning delay and without."""
    for label, delay in (("tuning delay", TUNE_DELAY), ("no delay", (0, 0))):
        ev = Evaluator(TUNE_DURATION_S, verbose=False, delay=delay)
        print(f"-- {label} ({delay[0]}+{delay[1]} periods)")
        for c in controllers:
            j, sc = ev(c, {})
            terms = "  ".join(
                f"{k}: rate {s.rate_rms_mrad_s:.3f} peak {s.peak_error_mrad:.3f}"
                f"{'' if s.torque_ok else ' TORQUE'}"
                for k, s in sc.items()
            )
            print(f"{LABELS[c]:8s} J = {j:8.4f}  {terms}", flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("command", choices=("search", "evaluate", "report"))
    ap.add_argument("--quick", action="store_true", help="smaller grids, one pass")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument(
        "--section",
        default="all",
        choices=("all", "case", "interp", "robust", "swing", "nn", "delay"),
    )
    a = ap.parse_args(argv)
    ctrls = [c.strip() for c in a.controllers.split(",") if c.strip()]
    for c in ctrls:
        if c not in CONTROLLERS:
            ap.error(f"unknown controller '{c}'")
    if a.command == "search":
        search(ctrls, a.quick)
    elif a.command == "evaluate":
        evaluate(ctrls)
    else:
        sections: dict[str, Callable[[], None]] = {
            "case": report_cases,
            "interp": report_interp,
            "robust": report_robust,
            "swing": report_swing,
            "nn": report_nn,
            "delay": report_delay,
        }
        for name, fn in sections.items():
            if a.section in ("all", name):
                fn()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
