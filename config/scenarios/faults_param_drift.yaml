# Plant drift: friction doubles between 1 s and 3 s (and stays), inertia +10 %.
# Use on top of case1/case2 or alone: isp-sim config/scenarios/case1.yaml config/scenarios/faults_param_drift.yaml
# Safety supervisor on and mechanical stops modelled (docs/SAFETY.md); the fault is seeded
# by scenario.seed per member, so every controller meets the same fault.
/**:
  ros__parameters:
    scenario:
      name: "faults_param_drift"
      duration_s: 4.0
isp_swing_table:
  ros__parameters:
    profile:
      type: "case1"
isp_controller:
  ros__parameters:
    safety:
      enabled: true
isp_plant:
  ros__parameters:
    plant:
      travel_limits:
        enabled: true
    faults:
      param_drift:
        enabled: true
        start_s: 1.0
        duration_s: 2.0
        inertia_rate_per_s: 0.05
        friction_rate_per_s: 0.5
        imbalance_rate_per_s: 0.0
