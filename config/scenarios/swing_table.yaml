# Paper Sec. IV-C swing-table experiment: pitch +-1.5 deg at 1 Hz with simultaneous
# azimuth motion. The paper evaluates 4 s to 18 s (Fig. 11, Table 2).
/**:
  ros__parameters:
    scenario:
      name: "swing_table"
      # [s]: covers the paper's 4-18 s window.
      duration_s: 20.0
isp_swing_table:
  ros__parameters:
    profile:
      type: "swing_table"
