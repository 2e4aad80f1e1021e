# The steepest ramp the robot climbs kinesthetically without falling (issue 7): 7 deg,
# the slope_7deg scenario with the true state. Search (one compressed climb each, true
# state: upper body at 0.5 s, base at 1 s, the pull from 2 s to 8 s; the command is in
# README.md): 7 deg climbs 0.94 m with the CoM within 1.0 cm; 8, 9, 10 and 13 deg fall
# at the foot of the ramp (8 and 10 re-run in session 3 with the wheels' rolling
# constraint switching to the ramp at first touch: still falling; the base turns under
# the pull on the right hand and the wheels slip). The model's static limits for this
# heading (wheel 0 uphill) are 19.2 deg (friction 0.8, best posture) and 19.3 deg
# (tipping, best posture; 10.2 deg in the nominal posture): 7 deg is 36 % of the
# lower, far from the issue's 90 %.
name: slope_max
description: the steepest ramp climbed, 7 deg, pulled by the hand (true state)
duration: 55.0
state_source: true_state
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
