# The steepest ramp the robot climbs kinesthetically without falling: 16.5 deg, three
# climbs of about 0.9 m up and back, estimator in the loop, with slope_16deg.yaml's
# skill and options (their reasons are in that file) and the person's target scaled to
# the slope. 16.5 deg is 95 % of the model's static limit for this heading with the
# hand held (17.4 deg); no fall in 8 of 8 runs across sensor seeds and Pythons, while
# 17 deg fell in one of two (docs/experiments.md, "The steepest ramp").
name: slope_max
description: the steepest ramp climbed, 16.5 deg, pulled by the hand
duration: 55.0
state_source: estimator
terrain:
  kind: slope
  slope_deg: 16.5
  friction: 0.8
initial_pose:
  x: 0.50
  joints_deg: {right_j3: 90.0}
initial_skill: kinesthetic_steep
events:
  - {kind: enable_upper_body, time: 8.0}
  - {kind: enable_base, time: 10.0}
disturbances:
  person:
    enabled: true
    stiffness: 400.0
    damping: 60.0
    max_force: 180.0
    start_time: 14.0
    relative: true
    # [t, dx, dy, dz] of the person's hand target from where the hand is at 14 s, up
    # the ramp and back, three times: as slope_16deg.yaml's, for 16.5 deg (base x = 0.9
    # + 0.9 cos 16.5 deg, the hand at its rest point 0.04 m ahead of it: dx = 0.973 m,
    # rising 0.9 sin 16.5 deg = 0.256 m).
    waypoints:
      - [15.0, 0.0, 0.0, 0.0]
      - [21.0, 0.973, 0.0, 0.256]
      - [27.0, 0.0, 0.0, 0.0]
      - [33.0, 0.973, 0.0, 0.256]
      - [39.0, 0.0, 0.0, 0.0]
      - [45.0, 0.973, 0.0, 0.256]
      - [51.0, 0.0, 0.0, 0.0]
hand_force_observer:
  enabled: true
skill_parameters:
  kinesthetic_steep.com.slope_offset: 0.34
  kinesthetic_steep.com.slope_from_contacts: 1.0
  kinesthetic_steep.base_follow_hand.force_gain: 0.015
  kinesthetic_steep.base_follow_hand.force_deadband: 4.0
  kinesthetic_steep.base_follow_hand.xy_compensation: 1.0
  kinesthetic_steep.base_follow_hand.yaw_compensation: 1.0
  kinesthetic_steep.base_follow_hand.max_velocity: 0.35
estimator:
  corner_band: 0.005
  rolling_creep: 0.8e-4
inequality_qp:
  enabled: true
  friction: 0.6
  min_normal_force: 70.0
