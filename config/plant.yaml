# Plant node (isp_plant): integration, mass imbalance, parameter perturbation, initial
# state. The physical constants themselves are in gimbal.yaml. See docs/MODEL.md.
isp_plant:
  ros__parameters:
    plant:
      friction:
        enabled: true            # false: frictionless joints (ideal runs)
      integration:
        # Re-evaluate the drive limit (torque, voltage vs back-EMF) at every RK4 stage
        # from the stage joint rate; false: once per sub-step from its start rate.
        drive_limit_per_stage: true
      # Joint rates at reset [rad/s], [elevation, azimuth]. The initial joint angles come
      # from scenario.initial_los_rad and the base attitude (kinematics.joint_angles_for_los).
      initial_joint_rates_rad_s: [0.0, 0.0]
      imbalance:
        enabled: true
        inner_mass_kg: 3.5       # paper Sec. IV: payload mass 3.5 kg (inner gimbal included)
        # CG offsets: the paper only says "< 3 mm". Inner: 2.5 mm along the boresight and
        # -1 mm along z_P (|r| = 2.7 mm); static torque m g r = 0.086 N m > M_s, so the
        # controller must hold it (the paper's point). Outer: 1.5 mm in x_A, 1 mm in y_A.
        inner_cg_offset_m: [0.0, 2.5e-3, -1.0e-3]
        outer_mass_kg: 1.5       # assumed (not in the paper)
        outer_cg_offset_m: [1.5e-3, 1.0e-3, 0.0]
        # Pivot above the base-frame origin (the base-motion reference point) [m]: gives
        # the centripetal r0 * theta_b_dot^2 term of Eq. 23 (r0 = 0.2 m assumed).
        pivot_offset_b_m: [0.0, 0.0, 0.2]
      # Plant/nominal factors (1 = plant equals the controller's nominal model).
      perturbation:
        inertia_factor: 1.0      # both inertia tensors
        friction_factor: 1.0     # M_c, M_s, sigma
        imbalance_factor: 1.0    # both CG offsets
