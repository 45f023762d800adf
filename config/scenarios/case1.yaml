# Paper Sec. IV-A/B case 1 (Eq. 52): 1 Hz sinusoidal base pitch near the car-body
# resonance, with the Eq. 54 quartic reference from 6 deg.
/**:
  ros__parameters:
    scenario:
      name: "case1"
      # [s]: the paper's Fig. 5 spans a few seconds; 5 periods after the 1 s transient.
      duration_s: 6.0
isp_swing_table:
  ros__parameters:
    profile:
      type: "case1"
