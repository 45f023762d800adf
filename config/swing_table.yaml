# Base motion and reference trajectory of the swing-table node (ROS 2 params file).
# Every profile's parameters are always present; profile.type picks the one in use.
# Equations, units and the interpretation of the paper's Eqs. 52-53: docs/DISTURBANCES.md.
isp_swing_table:
  ros__parameters:
    profile:
      # still | case1 | case2 | swing_table | sweep | road | csv | bag | csv_rates
      type: "case1"
      # Base axis of the single-axis ("pitch") disturbance. The elevation gimbal axis is
      # x_A (= x_B at zero azimuth, docs/DESIGN.md), so a base rotation about x is the
      # one the elevation loop must reject.
      axis: "x"
      heave:
        # Sinusoidal vertical base acceleration a_z (G z) [m/s^2] and its frequency [Hz]
        # for the deterministic profiles (road computes its own). The paper takes a_z
        # from its ref. [36] without giving numbers: off by default.
        amplitude_m_s2: 0.0
        frequency_hz: 1.0
      case1:
        # Paper Eq. 52 "omega_By(t) = 1.5 sin 2 pi t": read as a base ANGLE of 1.5 deg
        # (swing-table test uses +-1.5 deg at 1 Hz; the paper's RMS gimbal angle
        # 17.9-19.2 mrad matches 1.5 deg / sqrt 2 = 18.5 mrad). Alternatives:
        # rate_deg_s, rate_rad_s.
        interpretation: "angle_deg"
        # Amplitude in the unit of `interpretation` (paper: 1.5).
        amplitude: 1.5
        # [Hz] (paper: 1 Hz, near the car-body resonance).
        frequency_hz: 1.0
      case2:
        # Paper Eq. 53 h = 1.22 "rad": read as degrees (1.22 rad = 70 deg is no vehicle
        # motion; mrad would make the base motion smaller than the paper's LOS error).
        # Alternatives: angle_mrad, angle_rad.
        interpretation: "angle_deg"
        # h, in the unit of `interpretation` (peak angle 2 h) (paper: 1.22).
        height: 1.22
        # T_b [s] (paper: 0.5 s).
        period_s: 0.5
        # t_l [s]: a sine trough (t_l = T_b (k - 1/4), k = 3), so the formula as written
        # is continuous; after the 1 s reference transient.
        start_time_s: 1.375
        # t_h = t_l + n_periods * T_b: one bump.
        n_periods: 1
        # continuous (1 - cos form, equal to Eq. 53 at a trough) | as_written
        phase: "continuous"
      swing_table:
        # Paper Sec. IV-C: pitch +-1.5 deg at 1 Hz on profile.axis.
        pitch_amplitude_deg: 1.5
        pitch_frequency_hz: 1.0
        # Simultaneous azimuth (yaw) motion: amplitude/frequency not given by the paper;
        # same amplitude and frequency, 90 deg apart (a Lissajous ellipse as in Fig. 10).
        yaw_amplitude_deg: 1.5
        yaw_frequency_hz: 1.0
        yaw_phase_deg: 90.0
      sweep:
        # log | linear (chirp) | stepped (stepped sine, for isolation curves)
        kind: "stepped"
        # [s]: after the 1 s reference transient.
        start_time_s: 1.0
        # Chirp band [Hz] and length [s].
        start_frequency_hz: 0.2
        end_frequency_hz: 20.0
        duration_s: 30.0
        # Angle amplitude [deg]; with constant_rate it holds at the start (chirp) or first
        # step frequency and falls as 1/f, keeping the rate amplitude (here 2 pi 0.5 Hz
        # * 1 deg = 54.8 mrad/s) inside the range of the case-1 disturbance.
        angle_amplitude_deg: 1.0
        amplitude_law: "constant_rate"
        # Chirp fade-in/out (sin^2) [s].
        ramp_s: 1.0
        # Stepped sine: frequencies [Hz], periods per step, fade periods at each end.
        step_frequencies_hz: [0.5, 1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 15.0, 20.0]
        step_cycles: 8
        step_ramp_cycles: 2
      road:
        # ISO 8608 class (A very good ... H very poor); C: an average-to-poor road.
        iso_class: "C"
        # [m/s] (36 km/h).
        speed_m_s: 10.0
        # Road wavenumber band [cycle/m] (ISO 8608's 0.011 .. 2.83 cycle/m).
        spatial_frequency_min_cyc_m: 0.011
        spatial_frequency_max_cyc_m: 2.83
        # Cosines per track (log-spaced, seeded phases).
        n_waves: 200
        # Independent left/right tracks, giving body roll.
        two_tracks: true
        # Half-car (heave + pitch) and roll-plane body, rigid tyres; mid-size car values
        # chosen for a ~1.2 Hz body bounce (the paper's ~1 Hz car-body resonance [37]).
        mass_kg: 1500.0
        pitch_inertia_kg_m2: 2500.0
        roll_inertia_kg_m2: 550.0
        cg_to_front_axle_m: 1.2
        cg_to_rear_axle_m: 1.5
        track_width_m: 1.55
        # Per axle, both wheels: 42 kN/m (21 kN/m per wheel); damping ratio ~0.3.
        front_stiffness_n_m: 42000.0
        rear_stiffness_n_m: 42000.0
        front_damping_n_s_m: 3500.0
        rear_damping_n_s_m: 3500.0
      csv:
        # Base-attitude CSV (t_s, roll/pitch/yaw _rad or _deg, optional accel_z_m_s2).
        path: ""
      bag:
        # Replay the base motion of a rosbag2 MCAP bag (isp_record, or any bag with a
        # sensor_msgs/Imu stream of a real swing table / vehicle): docs/BAGS.md.
        # Bag directory (or .mcap file); relative to the working directory.
        path: ""
        # Base-motion topic in the bag: the graph's (trajectory_msgs/MultiDOFJointTrajectory
        # blocks) or a sensor_msgs/Imu stream.
        topic: "/isp/base/motion"
        # Bag time after the topic's first stamp played at run time 0 [s].
        start_time_s: 0.0
        # Start over after the last sample (periodic recordings); false: a bag shorter
        # than the run is an error.
        loop: false
        # A stamp spacing above this times the median spacing is a lost sample: refused.
        max_gap_factor: 1.5
      csv_rates:
        # CSV of base inertial rates in B (t_s, omega_x/y/z _rad_s or _deg_s, optional
        # accel_z_m_s2); the attitude is integrated from initial_rpy_rad.
        path: ""
        # Z-Y-X Euler angles [roll, pitch, yaw] of the base at the first row [rad].
        initial_rpy_rad: [0.0, 0.0, 0.0]
    reference:
      # quartic (paper Eq. 54) | hold (constant final_rad)
      type: "quartic"
      # T_r [s] (paper: 1 s). The start angle is scenario.initial_los_rad.
      rise_time_s: 1.0
      # Final LOS angles [rad], [elevation, azimuth] (paper: 0).
      final_rad: [0.0, 0.0]
      # dtheta(0) [rad/s] (paper: a1 = dtheta_2(0) = 0, the system starts at rest).
      initial_rate_rad_s: [0.0, 0.0]
