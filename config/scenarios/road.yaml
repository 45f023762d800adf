# Vehicle driving an ISO 8608 class C road at 10 m/s (half-car + roll-plane body model);
# the road realisation follows scenario.seed (and the batch member).
/**:
  ros__parameters:
    scenario:
      name: "road"
      # [s]
      duration_s: 20.0
isp_swing_table:
  ros__parameters:
    profile:
      type: "road"
