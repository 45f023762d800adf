# Monte Carlo spreads of the plant/nominal factors (isp-sim --monte-carlo N).
# Section isp_plant: the factors perturb the plant (plant.perturbation.*); in Monte Carlo
# mode each member i draws its own factors from member_rng(scenario.seed, stream 4, i),
# replacing the single plant.perturbation.* values. The nodes ignore these names.
# Code and definitions: isp_core/isp_core/montecarlo.py, docs/TOOLS.md.
isp_plant:
  ros__parameters:
    monte_carlo:
      # Members of a run when --monte-carlo is given without a number [-].
      members: 100
      # uniform: factor ~ U(low, high); normal: truncated normal, mean (low + high) / 2,
      # sigma (high - low) / 4, cut at low and high (+-2 sigma).
      distribution: "uniform"
      # [low, high] of each factor [-]: the ranges plant.yaml names for Monte Carlo
      # (inertia +-20 % for payload/CAD uncertainty, friction x0.5..x2 as friction
      # varies with temperature and wear, imbalance 0..2x the assumed CG offsets).
      inertia_factor_range: [0.8, 1.2]
      friction_factor_range: [0.5, 2.0]
      imbalance_factor_range: [0.0, 2.0]
