# Four one-second runs of the push scenario on two parameters: the sweep pipeline end
# to end (the suite runs it on a local cluster of two workers).
name: smoke
description: balance with a push of 0 or 40 N on the thorax, the plant nominal or 5 % heavier
base: ../balance_push.yaml
duration: 1.0
set:
  disturbances.pushes[0].start_time: 0.5
parameters:
  push_n: {values: [0.0, 40.0]}
  model_error.mass: {values: [0.0, 0.05]}
derived:
  disturbances.pushes[0].force: "[push_n, 0, 0]"
pass: "not fell and com_error_max_m < 0.05"
report:
  heatmap: [push_n, model_error.mass]
  metric: com_error_max_m
