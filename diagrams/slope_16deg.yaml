# Kinesthetic slope climbing (paper Fig. 6 and 9): flat board then a 16 deg ramp; a
# simulated person holds the hand and pulls the robot up the ramp about 0.9 m and back
# down, three times. Paper timeline: upper body enabled at 8 s, base at 10 s, pull from
# 15 s. Skill: CoM > hand relative to base > base following the hand > posture
# (the base drives where the person displaces the hand; see BaseFollowHandTask).
name: slope_16deg
description: kinesthetic climbing of a 16 deg ramp, pulled by the hand
duration: 55.0
state_source: estimator
terrain:
  kind: slope
  slope_deg: 16.0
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
    # up the ramp (0.35 + 0.9 cos 7 deg along x, rising 0.9 sin 16 deg), back, three times.
    waypoints:
      - [15.0, 0.0, 0.0, 0.0]
      - [21.0, 1.215, 0.0, 0.25]
      - [27.0, 0.0, 0.0, 0.0]
      - [33.0, 1.215, 0.0, 0.25]
      - [39.0, 0.0, 0.0, 0.0]
      - [45.0, 1.215, 0.0, 0.25]
      - [51.0, 0.0, 0.0, 0.0]
