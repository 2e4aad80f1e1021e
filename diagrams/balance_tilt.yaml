# Balance on a tilting platform (paper Fig. 4): the platform pitches the robot 6 deg
# forward and 9 deg backward about world y (axis_yaw_deg 90), period 8 s, estimator in
# the loop. The amplitudes are the largest tilts at which some posture within the joint
# limits holds the CoM over the support centroid (analysis/tilt_limits.py,
# balance_posture); the paper's +-30 deg is past this model's tipping limit. Larger
# platforms: --set terrain.tilt.amplitude_deg=A --set terrain.tilt.negative_amplitude_deg=A
# (docs/experiments.md). Skill: CoM > base (a damping, heading held) > posture.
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
      # A damping, not a position servo (the position estimate drifts on the moving
      # platform); heading_kp holds the yaw at 0: free, the base turns over the cycles
      # and turns the lean away from the tilt.
      - [{type: base, kp: 0.0, kd: 1.0, heading_kp: 16.0}]
      # The posture goal: the posture that holds the CoM over the centroid at the
      # largest forward tilt with every joint 0.1 rad (the joint-limit guard's margin)
      # inside its limits (balance_posture(model, 0, nominal, margin=0.1); waist, hip,
      # right_j0..j6, rad): the arm raised and stretched. With the paper's nominal
      # posture goal the CoM level leans the hip into its stop and folds the arm, and
      # the error on the forward half-cycle is over three times as large.
      - [{type: posture, kp: 30.0, kd: 11.0,
          goal: [-0.157, -0.267, 1.146, 2.48, 1.384, 0.163, -0.279, -0.005, 0.018]}]
# The joint-limit guard on (off by default): on the tilting platform the CoM task
# leans the torso into its stops, and on larger platforms the robot falls without it.
joint_limit_guard:
  enabled: true
