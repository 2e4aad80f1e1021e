# Balance under pushes: where the balance skill (estimator in the loop, controller at
# 200 Hz) stands a push on the thorax, over its force, direction in the ground plane,
# duration and time, with the sensor noise drawn.
name: push
description: balance under a thorax push of 0-150 N, any direction, 0.1-0.3 s, at 1-2 s
base: ../balance_push.yaml
duration: 4.0
parameters:
  push_n: {uniform: [0.0, 150.0]}
  push_dir_deg: {uniform: [0.0, 360.0]}
  disturbances.pushes[0].duration: {values: [0.1, 0.2, 0.3]}
  disturbances.pushes[0].start_time: {choice: [1.0, 1.5, 2.0]}
  sensors.seed: {choice: [0, 1, 2, 3, 4, 5, 6, 7]}
samples: 80
seed: 2
derived:
  disturbances.pushes[0].force: "[push_n * cos(radians(push_dir_deg)), push_n * sin(radians(push_dir_deg)), 0]"
pass: "not fell"
report:
  heatmap: [push_n, push_dir_deg]
  metric: tilt_max_deg
