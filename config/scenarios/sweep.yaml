# Stepped-sine base sweep 0.5-20 Hz about the elevation axis for isolation curves
# (metrics.isolation_curve over SweepProfile.segments()).
/**:
  ros__parameters:
    scenario:
      name: "sweep"
      # [s]: 1 s start + 8 periods at each of the 9 frequencies (36.1 s).
      duration_s: 37.0
isp_swing_table:
  ros__parameters:
    profile:
      type: "sweep"
