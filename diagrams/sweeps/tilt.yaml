# The tilting platform: where the balance skill holds its CoM within 4 cm of the
# support centroid, over the swing's amplitude (the same forward and backward) and
# period. Each run: the swing ramped in from 2 s over one period, then 1.5 periods
# (both peaks at full amplitude).
name: tilt
description: balance on the tilting platform, amplitude 4-14 deg, period 4-12 s
base: ../balance_tilt.yaml
parameters:
  amplitude_deg: {values: [4.0, 6.0, 8.0, 10.0, 12.0, 14.0]}
  period_s: {values: [4.0, 6.0, 8.0, 12.0]}
  sensors.seed: {values: [0, 1]}
derived:
  terrain.tilt.amplitude_deg: "amplitude_deg"
  terrain.tilt.negative_amplitude_deg: "amplitude_deg"
  terrain.tilt.period_s: "period_s"
  duration: "2.0 + 2.5 * period_s"
pass: "not fell and com_error_max_m < 0.04"
report:
  heatmap: [amplitude_deg, period_s]
  metric: com_error_max_m
