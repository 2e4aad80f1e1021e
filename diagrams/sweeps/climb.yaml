# Kinesthetic climbing: where the steep-ramp skill climbs a ramp without falling, over
# the slope, the robot's heading to the ramp, the terrain's friction, the person's pull
# speed, the plant's mass error and the sensor noise. Each run is the compressed
# one-climb scenario: upper body on at 0.5 s, base at 1 s, the person's hand target up
# the ramp from 2 s (0.11 m of board then 0.9 m along the ramp, at the pull speed) and
# straight back down, then 3 s held.
name: climb
description: kinesthetic climbing, slope 0-16 deg, heading, friction, pull speed, mass error, seeds
base: ../slope_16deg.yaml
set:
  events: [{kind: enable_upper_body, time: 0.5}, {kind: enable_base, time: 1.0}]
  disturbances.person.start_time: 2.0
parameters:
  slope_deg: {values: [0.0, 4.0, 8.0, 12.0, 14.0, 16.0]}
  initial_pose.yaw_deg: {uniform: [-30.0, 30.0]}
  terrain.friction: {uniform: [0.6, 1.0]}
  pull_mps: {uniform: [0.1, 0.3]}
  model_error.mass: {uniform: [-0.05, 0.05]}
  sensors.seed: {choice: [0, 1, 2, 3, 4, 5, 6, 7]}
samples: 30
seed: 1
derived:
  terrain.slope_deg: "slope_deg"
  run_m: "0.11 + 0.9 * cos(radians(slope_deg))"
  rise_m: "0.9 * sin(radians(slope_deg))"
  up_s: "hypot(run_m, rise_m) / pull_mps"
  disturbances.person.waypoints: >-
    [[2.0, 0, 0, 0], [2.0 + up_s, run_m, 0, rise_m], [2.0 + 2 * up_s, 0, 0, 0],
     [5.0 + 2 * up_s, 0, 0, 0]]
  duration: "5.0 + 2 * up_s"
pass: "not fell and wheel_slip_fraction < 0.05"
report:
  heatmap: [slope_deg, initial_pose.yaw_deg]
  metric: com_error_max_m
