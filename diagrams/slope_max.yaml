# The steepest ramp the robot climbs kinesthetically without falling (issue 7): 9 deg,
# three climbs, the estimator in the loop, the kinesthetic skill with its CoM goal
# 0.2 m tan(slope) downhill of the support centroid (3.2 cm here; the skill's default
# is 0.14 m, see ComTask). Session 15 (the estimator's first touch of the ramp counts
# the wheels' sink, Terrain.wheel_normal): 9 deg climbs three times on Python 3.11 and
# 3.12 (0.89 m, CoM error max 3.8 cm); 10 deg falls at the foot on the first climb
# (21.7 s). Session 8 (the simulated person's damping made relative to its target,
# disturbances.py): 9 deg turned the base round over the climbs (yaw 2 rad) and fell at
# 47.0 s on the third; 8 deg climbed three times (CoM error max 3.3 cm, 0.89 m). Search
# before that (session 4): with 0.14 m, 9 and 10 deg fell at the foot on the first
# climb (22.2 s, 21.7 s). With the paper's goal (0) every slope over 7 deg fell: the
# CoM level chased a goal at the edge of what the posture reaches and folded the arm
# into its stops. The model's static limits for this heading (wheel 0 uphill) are 19.2
# deg (friction 0.8, best posture) and 19.3 deg (tipping, best posture; 10.2 deg in the
# nominal posture), with the hand held at its rest point 17.4 / 17.7 deg: 9 deg is 52 %
# of the lower, far from the issue's 90 %.
name: slope_max
description: the steepest ramp climbed, 9 deg, pulled by the hand
duration: 55.0
state_source: estimator
terrain:
  kind: slope
  slope_deg: 9.0
  friction: 0.8
initial_pose:
  # The front wheel 0.16 m before the foot of the ramp (x = 0.9 m).
  x: 0.50
  joints_deg: {right_j3: 90.0}
initial_skill: kinesthetic
skill_parameters:
  kinesthetic.com.slope_offset: 0.2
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
    # up the ramp (0.35 + 0.9 cos 9 deg along x, rising 0.9 sin 9 deg), back, three times.
    waypoints:
      - [15.0, 0.0, 0.0, 0.0]
      - [21.0, 1.239, 0.0, 0.141]
      - [27.0, 0.0, 0.0, 0.0]
      - [33.0, 1.239, 0.0, 0.141]
      - [39.0, 0.0, 0.0, 0.0]
      - [45.0, 1.239, 0.0, 0.141]
      - [51.0, 0.0, 0.0, 0.0]
