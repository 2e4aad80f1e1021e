# The steepest ramp the robot climbs kinesthetically without falling (issue 7): 7 deg,
# three climbs, the estimator in the loop (as slope_7deg.yaml). Search, one compressed
# climb each (upper body at 0.5 s, base at 1 s, the pull from 2 s to 8 s; the command is
# in README.md), true state: 7 deg climbs 0.92-0.94 m with the CoM within 1.1 cm (the
# estimator too); 8, 9, 10 and 13 deg fall at the foot or on the ramp (8 deg in session
# 4 with the traction control: falls at 8.6 s, the base turned 0.9 rad under the pull
# on the right hand and stalled). With the base level stiff in yaw to the arm's
# reaction (base_follow_hand yaw_compensation 1) and the base's speed limit at the
# paper's 0.35 m/s, one 8 deg climb does not fall (CoM error max 4.5 cm, over the 3 cm
# target) but three (the estimator, a 0.6 m pull) fell at 40.5 s, and 10 deg falls at
# the foot. The model's static limits for this heading (wheel 0 uphill) are 19.2 deg
# (friction 0.8, best posture) and 19.3 deg (tipping, best posture; 10.2 deg in the
# nominal posture): 7 deg is 36 % of the lower, far from the issue's 90 %.
name: slope_max
description: the steepest ramp climbed, 7 deg, pulled by the hand
duration: 55.0
state_source: estimator
terrain:
  kind: slope
  slope_deg: 7.0
  friction: 0.8
initial_pose:
  # The front wheel 0.16 m before the foot of the ramp (x = 0.9 m).
  x: 0.50
  joints_deg: {right_j3: 90.0}
initial_skill: kinesthetic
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
    # [t, dx, dy, dz] of the person's hand target from where the hand is at 14 s:
    # up the ramp (0.35 + 0.9 cos 7 deg along x, rising 0.9 sin 7 deg), back, three times.
    waypoints:
      - [15.0, 0.0, 0.0, 0.0]
      - [21.0, 1.24, 0.0, 0.11]
      - [27.0, 0.0, 0.0, 0.0]
      - [33.0, 1.24, 0.0, 0.11]
      - [39.0, 0.0, 0.0, 0.0]
      - [45.0, 1.24, 0.0, 0.11]
      - [51.0, 0.0, 0.0, 0.0]
