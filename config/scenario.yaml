# Scenario-wide values every node needs (ROS 2 params file, section /** = all nodes).
# Scenario overlays under scenarios/ override these.
/**:
  ros__parameters:
    scenario:
      name: "default"
      # Simulated duration of a run [s].
      duration_s: 10.0
      # Master seed: sensor noise, road profile, Monte Carlo perturbations [-].
      seed: 1
      # Initial line-of-sight angles in G [rad], [elevation, azimuth]. The paper starts
      # 6 deg off target in elevation (Sec. IV-A); the reference of Eq. 54 starts here too.
      initial_los_rad: [0.10471975511965977, 0.0]
