# Physical plant of the two-axis ISP (paper Table 1), drive limits and timing.
# Section /** = every node: the plant integrates these, the controllers use them as the
# nominal model (the plant may differ through plant.perturbation.* in plant.yaml).
# Sources and reasoning for every value: docs/MODEL.md, "Parameters".
/**:
  ros__parameters:
    gimbal:
      # Inner (elevation) gimbal with payload, tensor about the pivot in frame P [kg m^2].
      inner:
        ixx_kg_m2: 4.0e-3        # Table 1
        iyy_kg_m2: 4.8e-3        # Table 1
        # Table 1 prints 4.9e-2: read as a typo for 4.9e-3. 4.9e-2 > Ixx + Iyy = 8.8e-3
        # violates the triangle inequality no rigid body can break (MODEL.md).
        izz_kg_m2: 4.9e-3
        # Products of inertia: not in the paper; small nonzero (~0.5 % of the moments,
        # a realistic CAD/assembly misalignment) so the coupling terms are exercised.
        ixy_kg_m2: 2.0e-5
        ixz_kg_m2: -1.5e-5
        iyz_kg_m2: 2.5e-5
      # Outer (azimuth) gimbal, tensor about the pivot in frame A [kg m^2].
      outer:
        ixx_kg_m2: 6.4e-3        # Table 1 (Oxx)
        iyy_kg_m2: 8.3e-3        # Table 1 (Oyy)
        izz_kg_m2: 9.8e-3        # Table 1 (Ozz)
        ixy_kg_m2: 3.0e-5        # assumed, see above
        ixz_kg_m2: 2.0e-5        # assumed
        iyz_kg_m2: -2.0e-5       # assumed
    # Stribeck friction, Eq. 24, the same at both joints (Table 1).
    friction:
      coulomb_nm: 0.03           # M_c
      static_nm: 0.06            # M_s
      viscous_nm_s_rad: 0.057    # sigma
      stribeck_velocity_rad_s: 0.05  # omega_s
      # Karnopp dead band (not in the paper): 2 % of omega_s, where Eq. 24 is within
      # 0.04 % of M_s, so stick/breakaway joins the Stribeck curve continuously.
      stick_band_rad_s: 1.0e-3
    # Brushless torque motor and drive, Eqs. 20-22 (Table 1), both axes.
    motor:
      torque_constant_nm_a: 0.3  # K_T
      back_emf_v_s_rad: 0.3      # K_b
      peak_voltage_v: 28.0       # supply
      resistance_ohm: 10.0       # R_a
      inductance_h: 0.0          # L_a neglected, as the paper allows (algebraic current)
      torque_limit_nm: 0.5       # T_max (Sec. IV, Eq. 28)
    timing:
      control_rate_hz: 1000.0    # controller and gyro rate (dt = 1 ms)
      encoder_rate_hz: 125.0     # encoder every 8 control steps
      substeps: 1                # plant RK4 sub-steps per control period (MODEL.md)
