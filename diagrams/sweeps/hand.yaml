# The hand square: where the hand tracks a square within 1 mm RMS and 3 mm at most,
# over its size, the hand's speed along it and the position of its vertical plane in
# front of the robot. One lap from 1 s, the square's first corner at the hand's
# nominal point moved with the plane (x), rising and going left from it.
name: hand
description: hand square of 10-30 cm at 2.5-15 cm/s, its plane 2 cm nearer or farther
base: ../hand_rectangle.yaml
parameters:
  size_m: {values: [0.10, 0.15, 0.20, 0.25, 0.30]}
  speed_mps: {values: [0.025, 0.05, 0.10, 0.15]}
  plane_x_m: {uniform: [0.3065, 0.3465]}
  sensors.seed: {choice: [0, 1, 2, 3, 4, 5, 6, 7]}
samples: 3
seed: 4
derived:
  side_s: "size_m / speed_mps"
  skills[0].levels[1][0].path.vertices: >-
    [[plane_x_m, -0.2164, 1.0146], [plane_x_m, -0.2164 + size_m, 1.0146],
     [plane_x_m, -0.2164 + size_m, 1.0146 + size_m], [plane_x_m, -0.2164, 1.0146 + size_m]]
  skills[0].levels[1][0].path.side_time: "side_s"
  skills[0].levels[1][0].path.laps: "1"
  duration: "1.5 + 4 * side_s"
pass: "not fell and hand_error_rms_m < 0.001 and hand_error_max_m < 0.003"
report:
  heatmap: [size_m, speed_mps]
  metric: hand_error_rms_m
