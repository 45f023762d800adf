# Controller type and gains (ROS 2 params file, node isp_controller).
# The nominal model (gimbal.*), the torque limit (motor.torque_limit_nm) and the control
# rate (timing.*) come from gimbal.yaml: no second copy here.
# Laws, derivations and the tuning reasoning: docs/CONTROLLERS.md. The gains below are
# chosen by reasoning (bandwidths vs the 1 kHz loop and the 125 Hz encoder) and are to be
# confirmed on the closed-loop simulation.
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
      k1: 30.0          # K1 [1/s]; angle-error pole at -(K1 + c1) = -60 rad/s (9.5 Hz)
      c1: 30.0          # c1 [1/s]
      h: 150.0          # h [1/s]; sliding-variable pole ~ -150 rad/s (24 Hz)
      k_lambda: 12000.0 # K_lambda [1/s] >= 0.5 h^2 + 0.5 = 11250.5 (stability condition)
      mu: 1.0e-4        # dead zone |zeta| < mu [rad/s]
      zeta0: 0.01       # zeta(0), Sec. IV-A [rad/s]
    bsmc:
      f_bar: 15.0       # F_bar [rad/s^2] ~ static friction 0.06 N m * b1 (250)
      phi: 0.05         # phi [rad/s] -> h*phi = 5 rad/s^2 extra switching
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
      gamma1: 50.0                # Eq. 48
      gamma2: 1000.0              # Eq. 49
      robust: "none"              # none (paper) | sigma | e | projection
      sigma: 0.0                  # leakage gain for sigma / e modification
      max_weight_norm: 100.0      # radius for projection
    smc:
      c: 60.0            # [1/s], same error pole as backstepping's K1 + c1
      k: 150.0           # [1/s], same reaching rate as h
      eta: 15.0          # [rad/s^2], same switching magnitude as F_bar
      switching: "sign"
      boundary_layer: 0.05   # [rad/s], used by "saturation" only
    pid:
      # [elevation, azimuth]; rate loop crossover ~150 rad/s on J = [4.0e-3, 1.47e-2] kg m^2.
      angle_kp: [60.0, 60.0]       # [1/s], same angle bandwidth as K1 + c1
      angle_ki: [0.0, 0.0]         # [1/s^2]
      rate_kp: [0.6, 2.2]          # [N m s/rad] = J * 150 rad/s
      rate_ki: [22.5, 82.5]        # [N m/rad] = rate_kp * 37.5 rad/s
      rate_kd: [2.0e-4, 7.5e-4]    # [N m s^2/rad] = 0.05 J (mild acceleration feedback)
      derivative_filter_tau_s: 0.002
      anti_windup: "back_calculation"  # none | clamping | back_calculation
      back_calculation_gain: 40.0  # k_b [1/s]
      accel_feedforward: true
    adrc:
      omega_o: 400.0    # ESO bandwidth [rad/s] (omega_o * dt = 0.4)
      omega_c: 60.0     # controller bandwidth [rad/s], same as K1 + c1
      b0_scale: 1.0     # b0 = nominal 1/J
