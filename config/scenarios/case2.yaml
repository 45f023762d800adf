# Paper Sec. IV-A/B case 2 (Eq. 53): one sinusoidal speed bump (t_l = 1.375 s, T_b = 0.5 s).
/**:
  ros__parameters:
    scenario:
      name: "case2"
      # [s]: bump at 1.375-1.875 s, then 3 s of recovery.
      duration_s: 5.0
isp_swing_table:
  ros__parameters:
    profile:
      type: "case2"
