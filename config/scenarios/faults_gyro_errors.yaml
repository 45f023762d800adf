# Gyro errors: a noise burst (2-2.5 s), spikes (from 1 s, 5 per s) and a bias step (from 3 s).
# Use on top of case1/case2 or alone: isp-sim config/scenarios/case1.yaml config/scenarios/faults_gyro_errors.yaml
# Safety supervisor on and mechanical stops modelled (docs/SAFETY.md); the fault is seeded
# by scenario.seed per member, so every controller meets the same fault.
/**:
  ros__parameters:
    scenario:
      name: "faults_gyro_errors"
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
      gyro_noise_burst:
        enabled: true
        start_s: 2.0
        duration_s: 0.5
        sigma_rad_s: 0.011
      gyro_spikes:
        enabled: true
        start_s: 1.0
        duration_s: 1000000.0
        rate_hz: 5.0
        amplitude_rad_s: 0.5
      gyro_bias_step:
        enabled: true
        start_s: 3.0
        duration_s: 1000000.0
        bias_rad_s: [0.01, 0.0, 0.0]
