# Gyro and encoder models of the plant node (ROS 2 params file). Equations and the
# reasoning behind each number: isp_core/isp_core/sensors.py and docs/DISTURBANCES.md
# ("Sensors"). Set `ideal: true` for error-free sensors; a 0 disables a single term.
isp_plant:
  ros__parameters:
    sensors:
      gyro:
        # true: the gyro returns the true inner-gimbal rate omega_P (no noise, bias, ...).
        ideal: false
        # Angle random walk as a rate-noise density [rad/s/sqrt(Hz)]. Class: tactical
        # fibre-optic gyro of the kind used in EO gimbals (KVH DSP-1760 data sheet:
        # ARW <= 0.012 deg/sqrt(h)); 0.012 deg/sqrt(h) = 0.012 * (pi/180) / 60 rad/sqrt(s)
        # = 3.49e-6 rad/s/sqrt(Hz). Per sample at 1 kHz: sigma = N / sqrt(dt) = 1.10e-4 rad/s.
        noise_density_rad_s_sqrt_hz: 3.4907e-6
        # Fixed bias per axis [rad/s], added to the seeded turn-on bias below.
        bias_rad_s: [0.0, 0.0, 0.0]
        # Run-to-run (turn-on) bias, 1 sigma per axis [rad/s]: 1 deg/h = 4.848e-6 rad/s,
        # tactical-FOG bias repeatability (same data-sheet class).
        turn_on_bias_sigma_rad_s: 4.8481e-6
        # Rate random walk (bias drift) [rad/s^2/sqrt(Hz)]: 0.02 deg/h/sqrt(h)
        # = 0.02 * (pi/180) / 3600 / 60 = 1.616e-9, consistent with a 0.05 deg/h
        # bias-instability FOG. Negligible over a 20 s run; there for long runs.
        bias_random_walk_rad_s2_sqrt_hz: 1.616e-9
        # Scale-factor error per axis [ppm]. Off by default (FOG: <= 100 ppm; a known
        # constant error, enable per scenario).
        scale_factor_error_ppm: [0.0, 0.0, 0.0]
        # Output LSB [rad/s]; 0 = not quantised (FOG digital output is 32-bit, far finer
        # than the noise).
        resolution_rad_s: 0.0
        # Range [rad/s]: +-490 deg/s (DSP-1760 class) = 8.552 rad/s; 0 = unlimited.
        range_rad_s: 8.552
      encoder:
        # true: encoders return the true joint angles.
        ideal: false
        # Resolution [bits/rev]. 19 bit: LSB = 2 pi / 2^19 = 1.2e-5 rad. The paper's
        # Table 2 reports 0.021 mrad RMS / 0.045 mrad peak tracking error, below the
        # 0.096 mrad LSB of a 16-bit resolver-to-digital chain, so a finer (>= 18-19 bit)
        # angle measurement is implied.
        bits_per_rev: 19
        # White noise before quantisation, per joint [rad]; 0 = none.
        noise_sigma_rad: 0.0
        # Zero offset per joint [rad], [elevation, azimuth].
        offset_rad: [0.0, 0.0]
