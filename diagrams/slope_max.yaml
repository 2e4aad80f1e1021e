# The steepest ramp the robot climbs kinesthetically without falling (issue 7): 16.5
# deg, three climbs up about 0.9 m and back down, the estimator in the loop, with
# slope_16deg.yaml's skill and options (the kinesthetic_steep skill, the person's
# force estimated at the hand, the wheels' creep counted, the 5 mm corner band for
# wheels leaving and climbing onto the ramp, the inequality QP with the wheels' least
# load 70 N; their reasons are in that file). No fall in all eight full runs (sensor
# seeds 0-3 on Python 3.11 and 3.12; session 21). The model's static limits for this
# heading (wheel 0 uphill), with the hand held at its rest point: 17.4 deg (friction
# 0.8) and 17.7 deg (tipping); 16.5 deg is 95 % of the lower (the person's pull at the
# hand, which those limits leave out, helps: README.md). Sessions 19-20 (least load 50
# N): 15 deg (86 %), no fall in eight runs; 15.7 and 16 deg fell in one of eight.
# 17 deg (98 %): 3.12 seed 2 fell at 47.4 s, stalled at the foot on the third climb.
# Until session 19 this file ran 9 deg with the plain kinesthetic skill and a 0.2 m
# CoM slope offset (52 %): without the corner band every ramp over 9 deg fell at the
# foot, and with session 16-18's band 12 and 14 deg fell in one run of two or four.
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
