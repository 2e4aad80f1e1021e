# Balance on a tilting platform (paper Fig. 4). The platform pitches the robot forward
# and backward about world y (axis_yaw_deg 90: downhill towards the front wheel, then
# towards the rear edge of the support triangle).
#
# Amplitude: the largest tilts at which the model can hold its CoM exactly over the
# support centroid (the CoM task's goal) within the joint limits, 6.06 deg forward and
# 9.21 deg backward (python -m dreamer_drake.analysis.tilt_limits, balance_posture):
# 6 and 9 deg. Its static limits on the support triangle alone are higher (tipping
# 24.0 / 19.3 deg with the best posture; holding still with friction 0.8, 14.1 deg
# forward), but past 6 deg forward the CoM error has a static floor (9 deg: 3.6 cm, 11
# deg: 6.0 cm) whatever the controller does. The largest amplitude this skill
# survives, +-13 deg (session 15; +-14 falls), is in README.md: `--set
# terrain.tilt.amplitude_deg=13 --set terrain.tilt.negative_amplitude_deg=13`.
#
# Skill: CoM > base (compliant damping: its position estimate drifts on the moving
# platform, so it does not servo a position; its heading held) > posture.
name: balance_tilt
description: balance skill on a platform tilting 6 deg forward and 9 deg backward
duration: 20.0
state_source: estimator
terrain:
  kind: tilt
  tilt: {axis_yaw_deg: 90.0, amplitude_deg: 6.0, negative_amplitude_deg: 9.0,
         period_s: 8.0, start_s: 2.0}
initial_skill: tilt_balance
upper_body_enabled: true
base_enabled: true
skills:
  - name: tilt_balance
    levels:
      - [{type: com, kp: 25, kd: 10, max_velocity: 0.1, max_acceleration: 1.0}]
      # heading_kp: the yaw held at 0 (session 15): compliant, the base turned up to
      # 1 rad over the cycles, which turns the lean away from the tilt (6 / 9 deg: CoM
      # error max 1.37 cm without it, 1.15 cm with it).
      - [{type: base, kp: 0.0, kd: 1.0, heading_kp: 16.0}]
      # The posture goal: the posture that holds the CoM over the centroid at the
      # largest forward tilt with every joint 0.1 rad (the joint-limit guard's margin)
      # inside its limits, 5.07 deg (balance_posture(model, 0, nominal, margin=0.1);
      # waist, hip, right_j0..j6, rad): the arm raised and stretched. With the
      # paper's nominal posture goal the CoM level leaned the hip into its stop and
      # folded the arm, and the error on the forward half-cycle grew to 3.99 cm at 6
      # deg (1.15 cm with this goal) and 9.58 cm at +-11 deg (6.96 cm; README.md).
      - [{type: posture, kp: 30.0, kd: 11.0,
          goal: [-0.157, -0.267, 1.146, 2.48, 1.384, 0.163, -0.279, -0.005, 0.018]}]
# The joint-limit guard on (off by default): on the tilting platform the CoM task
# leans the torso into its stops; without the guard the robot fell at 29.1 s of a 40 s
# +-11 deg run (estimator, measured, session 6), with it none.
joint_limit_guard:
  enabled: true
