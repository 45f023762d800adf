# Controller type and gains (ROS 2 params file, node isp_controller).
# The nominal model (gimbal.*), the torque limit (motor.torque_limit_nm) and the control
# rate (timing.*) come from gimbal.yaml: no second copy here.
# Laws and derivations: docs/CONTROLLERS.md. The gains below come from the fair tuning
# search of tools/tune.py (`tools/tune.py search`, method and log: docs/TUNING.md): one
# bandwidth budget for every controller (outer/angle pole <= 100 rad/s, inner/rate, sliding
# or observer pole <= 300 rad/s ~ f_s/20), grid + coordinate search of
# J = sum(RMS LOS rate after 1 s + peak tracking error) over Case 1 and Case 2, scored
# with one period of command delay in the loop and feasible only with a 3+1-period delay
# margin (TUNING.md; the figures are in REPRODUCTION.md and STATUS.md).
isp_controller:
  ros__parameters:
    # Active controller: smc | bsmc | bsmc_nn (the paper's) | pid | adrc. Read-only.
    type: "bsmc_nn"
    estimator:
      # Joint angles between encoder samples: hold | extrapolate (last encoder rate).
      joint_propagation: "extrapolate"
    nominal:
      # f(t) of Eq. 25 from the rigid-body model at the estimated state (false: f = 0).
      coupling_terms: true
      # b2 = cos(theta_p)/I_A as Eq. 25 ("paper") or 1/I_A ("rigid_body").
      azimuth_gain: "paper"
      # |cos(theta_p)| >= 0.1 in b2 (theta_p beyond 84.3 deg is clamped) [-].
      min_cos_elevation: 0.1
    # Shared by BSMC and BSMC-NN (fair comparison).
    backstepping:
      k1: 50.0          # K1 [1/s]; angle-error pole at -(K1 + c1) = -100 rad/s (16 Hz)
      c1: 50.0          # c1 [1/s]; only K1 + c1 matters (CONTROLLERS.md): equal split
      h: 300.0          # h [1/s]; sliding-variable pole ~ -300 rad/s (48 Hz), the budget cap
      k_lambda: 49500.0 # K_lambda [1/s] = 1.1 (0.5 h^2 + 0.5) >= 45000.5 (stability condition)
      mu: 1.0e-4        # dead zone |zeta| < mu [rad/s]
      zeta0: 0.01       # zeta(0), Sec. IV-A [rad/s]
    bsmc:
      # A small switching term (searched 0, 5, 15, 40); REPRODUCTION.md also shows the
      # paper-style F_bar = 15, phi = 0.05.
      f_bar: 5.0        # F_bar [rad/s^2]
      phi: 0.0          # phi [rad/s]
      switching: "sign" # Eq. 42 as written; "saturation" for a boundary layer
      boundary_layer: 0.05  # Phi [rad/s], used by "saturation" only
    bsmc_nn:
      n_neurons: 50               # Sec. IV-A
      centre_range: [-1.0, 1.0]   # Sec. IV-A
      width: 8.0                  # eta_n = 8, Sec. IV-A
      initial_weight: 0.1         # W_hat(0) = 0.1, Sec. IV-A
      initial_eps_hat: 0.0        # not stated in the paper [rad/s^2]
      # z = [z1 / 0.1 rad, s / 5 rad/s]: the 6 deg (0.105 rad) initial offset and the
      # largest s during acquisition land near the centres' range [-1, 1].
      input_scale: [0.1, 5.0]
      # Adaptation pole sqrt(gamma1 sum Theta_i^2 + gamma2) = sqrt(500 * 48.9 + 30000)
      # = 233 rad/s, inside the 300 rad/s budget.
      gamma1: 500.0               # Eq. 48
      gamma2: 30000.0             # Eq. 49
      # Sampling rules and bounds beyond the paper (CONTROLLERS.md "Adaptation under real
      # sampling"); robust "none", saturation_freeze false, max_adapt_step_s large give
      # the paper's Eqs. 48-49 as written.
      robust: "projection"        # none (paper) | sigma | e | projection
      sigma: 0.0                  # leakage gain for sigma / e modification
      # Projection radii: the drive's whole authority on the elevation axis,
      # b1 T_max = 0.5 N m / 4e-3 kg m^2 = 125 rad/s^2, for eps_hat; ||W_hat|| sqrt(M)
      # Theta_max ~ 20 * 7.1 * 1 = 141 rad/s^2 for the network. An estimate beyond what
      # the drive can deliver cannot be compensated anyway.
      max_weight_norm: 20.0       # ||W_hat|| bound
      max_eps_hat: 125.0          # |eps_hat| bound [rad/s^2]
      # One missed sample (dt = 2 ms) is integrated; a longer gap skips the update.
      max_adapt_step_s: 0.0025    # [s]
      # No learning of the torque deficit while the drive saturates (s delta_tau b > 0).
      saturation_freeze: true
    smc:
      c: 100.0           # [1/s], outer pole, the budget cap (as backstepping's K1 + c1)
      k: 300.0           # [1/s], reaching rate, the inner cap (as h)
      eta: 5.0           # [rad/s^2] switching gain (searched 0, 5, 15, 40)
      # sign won over saturation (a boundary layer adds eta/Phi to the s-gain k, which
      # must stay within the 300 1/s budget).
      switching: "sign"
      boundary_layer: 0.05   # [rad/s], used by "saturation" only
    pid:
      # [elevation, azimuth]; rate loop crossover 300 rad/s on J = [4.0e-3, 1.46e-2] kg m^2.
      angle_kp: [30.0, 30.0]       # [1/s]; 100 (as K1 + c1) has no 3+1-period delay margin
      angle_ki: [0.0, 0.0]         # [1/s^2] (searched 0, 200, 800: 0 best)
      rate_kp: [1.2, 4.38]         # [N m s/rad] = J * 300 rad/s
      rate_ki: [180.0, 657.0]      # [N m/rad] = rate_kp * 150 rad/s (PI corner 0.5 crossover)
      rate_kd: [2.0e-4, 7.5e-4]    # [N m s^2/rad] = 0.05 J (mild acceleration feedback)
      derivative_filter_tau_s: 0.002
      anti_windup: "back_calculation"  # none | clamping | back_calculation
      back_calculation_gain: 40.0  # k_b [1/s]
      accel_feedforward: true
    adrc:
      # The ESO is the inner pole of the budget.
      omega_o: 300.0    # ESO bandwidth [rad/s] (omega_o * dt = 0.3), the inner cap
      omega_c: 100.0    # controller bandwidth [rad/s], same as K1 + c1
      b0_scale: 0.7     # b0 = 0.7 nominal 1/J (searched 0.7, 1, 1.4; lowest value best)
    # Safety supervisor around the controller (isp_core.safety, docs/SAFETY.md): input
    # watchdogs and their reactions. Off by default so the offline cases run the bare
    # controller (with no incident the supervisor is a pass-through anyway);
    # scenarios/faults_*.yaml and real deployments switch it on.
    safety:
      enabled: false
      # ... but on whenever the controller runs in real time (the real-time graph, a real
      # driver): there a lost gimbal must be noticed and made safe.
      enabled_in_realtime: true
      # Lost gimbal: the drive saturated 80 % of a 0.2 s window (exponential) while the
      # tracking error is 2 mrad or more on some axis and above its average over the
      # window (growing, not being brought back) -> zero torque, latched. A healthy
      # loop saturates only in the first catch of the moving base (tools/tune.py refuses
      # gains whose T_c exceeds the limit after 0.2 s). The LOS rate bound is
      # gyro_max_rad_s below; the NN weight bound is bsmc_nn.max_weight_norm.
      saturation_window_s: 0.2
      saturation_share: 0.8
      saturation_error_rad: 0.002
      # ... or a tracking error above 50 mrad on some axis for 0.5 s without a break,
      # saturated or not (a run held 79 mrad at 1.3 % saturation and nothing latched;
      # Case 1 peaks at 0.4 mrad after the first second, a step of the reference is
      # caught in well under 0.5 s).
      tracking_error_max_rad: 0.05
      tracking_error_time_s: 0.5
      # A break starts the dwell anew only once |z1| stayed within the bound for 50 ms:
      # a loop oscillating beyond it passes through zero twice a cycle (a real-time run
      # thrashing between lag fallbacks swung +-600 mrad and nothing latched).
      tracking_error_break_s: 0.05
      # Gyro dropout: hold the last torque up to 50 ms (the disturbance torque of a 1 Hz
      # base changes little in that time: holding costs far less tracking error than
      # zero torque, docs/SAFETY.md); longer, a stale torque would drive the gimbal: zero
      # torque, and a gyro back within 0.2 s re-initialises the controller and ramps it
      # in (a throttling freeze); a longer loss latches the fault, once the gyro has
      # streamed for gyro_timeout_s without such a gap (a source that starts late, or
      # first samples that DDS delivers late, only keep the torque at zero).
      gyro_timeout_s: 0.05
      gyro_lost_latch_s: 0.2
      # Just below the gyro's +-8.552 rad/s range (sensors.yaml): a clipped reading is no
      # measurement any more [rad/s].
      gyro_max_rad_s: 8.5
      # 125 Hz encoder: ~6 missed samples (48 ms) -> stale [s].
      encoder_timeout_s: 0.05
      # Frozen encoder: unchanged for 0.2 s while the gyro integrated > 0.02 rad (1.1 deg,
      # ~1700 LSB of the 19-bit encoder; gyro noise integrates to ~4e-5 rad in 0.2 s).
      encoder_stale_s: 0.2
      encoder_stale_motion_rad: 0.02
      # Plausible readings [elevation, azimuth] [rad]: the elevation stops (plant.yaml,
      # -45 .. +90 deg) plus 5 deg; azimuth multi-turn, +-100 rad (~16 turns).
      encoder_min_rad: [-0.8726646259971648, -100.0]
      encoder_max_rad: [1.6580627893946132, 100.0]
      # A control step longer than 50 ms (50 periods) is a forward time jump [s].
      max_time_step_s: 0.05
      # Fallback T = -K [omega_Px, omega_Az]: K = J * 100 rad/s on J = [4.0e-3, 1.46e-2]
      # kg m^2, a rate loop of 100 rad/s (a third of the PID rate loop's) [N m s/rad].
      fallback_damping_nm_s_rad: [0.4, 1.46]
      # The lag fallback also pulls back the LOS angle the held torque lets drift:
      # T = T_held - K (omega + w z1), z1 the controller's tracking error, a PD with its
      # zero at w = 60 rad/s below the damping's 100 rad/s. Its phase lead eats delay
      # margin (13.7 of the 16 ms at 20 rad/s), so w tapers from whole at 7 ms of delay
      # to none at 17 ms. Offline (BSMC-NN, 7 periods behind for 0.17 s at 10 phases of
      # the base cycle) a 2 s window went from 16.4 to 9.5 mrad/s on average, its worst
      # from 64 to 20 (docs/SAFETY.md).
      fallback_angle_zero_rad_s: 60.0
      fallback_angle_delay_s: [0.007, 0.017]
      # Real time: a sample processed more than 4 ms (4 periods) after its on-time arrival,
      # inside a backlog, is beyond the delay margin the gains are tuned for (3 periods +
      # 1 of jitter, TUNING.md): FALLBACK holds the last torque with the damping above about
      # it (delay margin pi/2 / 100 rad/s = 16 ms) until samples are back within 2 ms [s].
      lag_limit_s: 0.004
      # Bumpless blend into the controller's torque after a takeover / fallback [s].
      takeover_ramp_s: 0.05
