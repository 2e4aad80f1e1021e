# Balance on a tilting platform (paper Fig. 4). The platform pitches the robot forward
# and backward about world y (axis_yaw_deg 90: downhill towards the front wheel, then
# towards the rear edge of the support triangle). Static limits of the model
# (python -m dreamer_drake.analysis.tilt_limits): tipping 24.0 deg forward / 19.3 deg
# backward with the best posture, but holding still with friction 0.8 limits the
# forward tilt to 14.1 deg with the best posture and 10.6 deg (forward) / 10.2 deg
# (backward) in the nominal posture the controller keeps (the CoM shift unloads the
# two driving wheels). The amplitude is the largest this skill balances (session 6,
# estimator, 1 deg steps): +-10 and +-11 deg no fall (+-11 for 40 s too), +-12 deg a
# fall at 14.0 s (the wheels slip); without the CoM task (balance_tilt_no_com.yaml)
# the robot falls at +-10 (16.5 s) and +-11 deg (9.6 s). Until session 6 the scenarios
# ran +-9 deg (README.md has both).
# Skill: CoM > base (compliant damping: its position estimate drifts on the moving
# platform, so it does not servo a position) > posture.
name: balance_tilt
description: balance skill on a platform tilting +-11 deg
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
      - [{type: com, kp: 25, kd: 10, max_velocity: 0.1, max_acceleration: 1.0}]
      - [{type: base, kp: 0.0, kd: 1.0}]
      - [{type: posture, kp: 30.0, kd: 11.0}]
# The joint-limit guard on (off by default): on the tilting platform the CoM task
# leans the torso into its stops; without the guard the robot fell at 29.1 s of a 40 s
# run (estimator, measured, session 6; 8.57 cm in the first 20 s), with it no fall.
joint_limit_guard:
  enabled: true
