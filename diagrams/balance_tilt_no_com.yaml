# Balance on a tilting platform (paper Fig. 4). The platform pitches the robot forward
# and backward about world y (axis_yaw_deg 90: downhill towards the front wheel, then
# towards the rear edge of the support triangle). Static limits of the model
# (python -m dreamer_drake.analysis.tilt_limits): tipping 24.0 deg forward / 19.3 deg
# backward with the best posture, but holding still with friction 0.8 limits the
# forward tilt to 14.1 deg with the best posture and 10.6 deg (forward) / 10.2 deg
# (backward) in the nominal posture the controller keeps (the CoM shift unloads the
# two driving wheels). The amplitude of balance_tilt.yaml, the largest the balance skill
# balances (+-11 deg): without the CoM task the robot falls there (9.6 s, estimator,
# session 6; at +-9 deg, the scenarios' amplitude until session 6, it stands and its
# CoM swings 12.3 cm).
# Skill: base (compliant damping) > posture: the CoM task removed.
name: balance_tilt_no_com
description: no balance task (posture only) on the same platform
duration: 20.0
state_source: estimator
terrain:
  kind: tilt
  tilt: {axis_yaw_deg: 90.0, amplitude_deg: 11.0, period_s: 8.0, start_s: 2.0}
initial_skill: tilt_balance
upper_body_enabled: true
base_enabled: true
skills:
  - name: tilt_balance
    levels:
      - [{type: base, kp: 0.0, kd: 1.0}]
      - [{type: posture, kp: 30.0, kd: 11.0}]
# The joint-limit guard on (off by default), as in balance_tilt.yaml, so that the two
# runs differ only by the CoM task (without the guard this one gives the same CoM
# error, 12.3 cm, measured).
joint_limit_guard:
  enabled: true
