# Balance on flat ground with the estimator in the loop and a 30 N push on the thorax
# at 1 s; the controller at 200 Hz (the paper's rate), which a Python controller keeps
# up with in real time on a small machine: the scenario of the hardware rehearsal
# (docs/hardware.md).
name: balance_push
description: balance on flat ground, estimator in the loop, a 30 N push at 1 s
duration: 10.0
controller_period: 0.005
state_source: estimator
initial_skill: balance
events:
  - {kind: enable_upper_body, time: 0.3}
  - {kind: enable_base, time: 0.3}
disturbances:
  pushes:
    - {body: thorax_link, force: [30.0, 0.0, 0.0], point: [0.0, 0.0, 0.0], start_time: 1.0, duration: 0.2}
