# Fault injection (isp_core.faults, docs/SAFETY.md "Fault catalogue"), plant side: the
# offline loop and the plant node apply these between plant, sensors and controller.
# Everything is off by default; scenarios/faults_*.yaml switch single faults on. Each
# fault acts in its window start_s <= t < start_s + duration_s; random faults draw from
# their own seeded stream per member (scenario.seed), so every controller meets the
# very same faults.
isp_plant:
  ros__parameters:
    faults:
      gyro_noise_burst:
        enabled: false
        start_s: 2.0
        duration_s: 0.5
        # Extra white noise per sample [rad/s]: 100x the FOG's 1.1e-4 rad/s (EMI burst).
        sigma_rad_s: 0.011
      gyro_spikes:
        enabled: false
        start_s: 1.0
        duration_s: 1000000.0
        rate_hz: 5.0              # mean spikes per second
        amplitude_rad_s: 0.5      # on one random axis, random sign
      gyro_bias_step:
        enabled: false
        start_s: 2.0
        duration_s: 1000000.0
        # Bias jump per axis [rad/s]: 0.01 rad/s = 2060 deg/h (a failing FOG).
        bias_rad_s: [0.01, 0.0, 0.0]
      gyro_dropout:
        enabled: false
        start_s: 2.0
        duration_s: 0.003         # 3 samples: within safety.gyro_timeout_s
        probability: 1.0          # every sample in the window is lost
        mode: "nan"               # nan: missing sample; hold: last sample repeated
      encoder_stuck:
        enabled: false
        start_s: 2.0
        duration_s: 0.5
      command_link:
        enabled: false
        start_s: 0.0
        duration_s: 1000000.0
        delay_steps: 2            # fixed delay [control periods]
        jitter_steps: 1           # + uniform 0..1 periods
        loss_probability: 0.01    # 1 % of the commands lost
        # The fixed delay is the controller's own (it processes its samples that late, as
        # one starved of CPU does) and it knows: the supervisor's lag fallback.
        in_controller: false
      param_drift:
        enabled: false
        start_s: 1.0
        duration_s: 4.0
        inertia_rate_per_s: 0.0
        friction_rate_per_s: 0.25     # friction doubles over 4 s (cold grease, wear)
        imbalance_rate_per_s: 0.0
