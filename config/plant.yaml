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
      # Mechanical stops (docs/SAFETY.md "Travel limits"). Beyond a stop a one-sided
      # spring-damper acts; the drive's limit switch cuts any torque pushing further in
      # (PlantTruth.at_stop). Off by default: the paper models no stops, and the plant's
      # physics tests spin the free joints through full turns. The stop angles below lie
      # far outside the Case 1/2 motion (a few degrees around the 6 deg start), so
      # enabling them leaves those results unchanged (scenarios/faults_*.yaml do).
      travel_limits:
        enabled: false
        # Azimuth on a continuous slip ring: no azimuth stop (min/max[1] unused).
        azimuth_continuous: true
        # [elevation, azimuth] stop angles [rad]: elevation -45 deg .. +90 deg (a typical
        # EO turret's elevation travel; assumed, not in the paper); azimuth +-170 deg used
        # only with azimuth_continuous: false.
        min_rad: [-0.7853981633974483, -2.9670597283903604]
        max_rad: [1.5707963267948966, 2.9670597283903604]
        # Contact stiffness [N m/rad]: 1 N m presses 5 mrad in; sqrt(k/J) = 224 rad/s
        # (elevation), 117 rad/s (azimuth), well inside RK4's limit at dt = 1 ms.
        stiffness_nm_rad: [200.0, 200.0]
        # Contact damping [N m s/rad]: zeta = c / (2 sqrt(k J)) = 0.56 (el), 0.29 (az).
        damping_nm_s_rad: [1.0, 1.0]
