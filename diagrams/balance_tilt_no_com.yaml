# balance_tilt.yaml with its CoM task removed: the same platform (6 deg forward, 9 deg
# back), base level and posture goal, posture only: the paper's comparison run. Nothing
# moves the CoM as the platform turns, and on the backward half-cycle the raised arm
# adds to the tilt: the robot falls (with the paper's nominal posture goal it stands
# and its CoM swings about ten times as far as with the CoM task; docs/experiments.md).
# Skill: base (compliant damping, heading held) > posture.
name: balance_tilt_no_com
description: no balance task (posture only) on the same platform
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
      - [{type: base, kp: 0.0, kd: 1.0, heading_kp: 16.0}]
      - [{type: posture, kp: 30.0, kd: 11.0,
          goal: [-0.157, -0.267, 1.146, 2.48, 1.384, 0.163, -0.279, -0.005, 0.018]}]
joint_limit_guard:
  enabled: true
