# Kinesthetic slope climbing (paper Fig. 6 and 9) on a 16 deg ramp: a simulated person
# holds the hand and pulls the robot about 0.9 m up the ramp and back, three times, on
# the paper's timeline (upper body at 8 s, base at 10 s, pull from 15 s), estimator in
# the loop. Skill kinesthetic_steep: CoM > heading > hand relative to base > base
# following the hand > posture. The options below are what this ramp needs beyond the
# 7 deg file; each comment gives the reason, docs/experiments.md the runs (no fall in
# 8 of 8 across sensor seeds and Pythons; the CoM error sits at the static floor).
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
    # [t, dx, dy, dz] of the person's hand target from where the hand is at 14 s (x =
    # 0.83 m), up the ramp and back, three times. The target brings the base 0.9 m up
    # the ramp (base x = 0.9 + 0.9 cos 16 deg = 1.765 m) with the hand at its rest point,
    # which on the 16 deg ramp is only 0.04 m ahead of the base (0.33 m forward, 1.01 m
    # up in the base's frame, pitched back 16 deg): dx = 1.765 + 0.04 - 0.83 = 0.975 m,
    # rising 0.9 sin 16 deg. (The flat ground's 1.215 m would take the front wheel past
    # the ramp's top edge at x = 2.05 m.)
    waypoints:
      - [15.0, 0.0, 0.0, 0.0]
      - [21.0, 0.975, 0.0, 0.25]
      - [27.0, 0.0, 0.0, 0.0]
      - [33.0, 0.975, 0.0, 0.25]
      - [39.0, 0.0, 0.0, 0.0]
      - [45.0, 0.975, 0.0, 0.25]
      - [51.0, 0.0, 0.0, 0.0]
hand_force_observer:
  enabled: true
  # The person's force at the hand estimated and put into the controller's model:
  # without it the model puts adhesion on the front wheel at the ramp's foot (where the
  # person's pull presses it down) and the base stalls there. The default stop_margin
  # also estimates the hip's and elbow's stop torques.
# Parameters of the built-in kinesthetic_steep skill (controller/paper_skills.py; its
# heading level sits above the hand so that where the QP's friction cones bind, the
# hand gives way rather than the base turning):
#  * com: the goal slope_offset x tan(slope) downhill of the centroid, at the static
#    floor (9.7 cm with the hand held: 0.34 m), the slope from the plane through the
#    three contacts: at the foot the mean of the wheels' normals understates the base's
#    tilt, and holding that goal keeps the base from advancing.
#  * base_follow_hand follows the person's estimated force (force_gain, m/s per N),
#    not the hand's displacement, which the CoM level's use of the arm (the hand 19 cm
#    ahead of its rest point here) would read as a pull; it cancels the levels above's
#    reaction on the base (xy_ and yaw_compensation: on two planes the base's travel
#    and pitch are coupled); up to the paper's 0.35 m/s.
skill_parameters:
  kinesthetic_steep.com.slope_offset: 0.34
  kinesthetic_steep.com.slope_from_contacts: 1.0
  kinesthetic_steep.base_follow_hand.force_gain: 0.015
  kinesthetic_steep.base_follow_hand.force_deadband: 4.0
  kinesthetic_steep.base_follow_hand.xy_compensation: 1.0
  kinesthetic_steep.base_follow_hand.yaw_compensation: 1.0
  kinesthetic_steep.base_follow_hand.max_velocity: 0.35
# At the ramp's foot a wheel leaving one surface gets the other's normal within
# corner_band of where it meets it (otherwise the model plans it into that surface and
# it stalls in the corner). The band is narrow because rolling_creep (m/s per N, the
# simulated plant's, from analysis.ramp_creep) counts the wheels' creep down the ramp,
# which keeps the estimate within a few mm at the wheels.
estimator:
  corner_band: 0.005
  rolling_creep: 0.8e-4
# The motors' limits (hard), the wheels' least load, a friction cone under the
# terrain's (0.6 of 0.8) and the joint limits (soft) as inequalities of the
# lexicographic QP (controller/inequality_qp.py). The least load is 70 N, not the
# default 50: the plant's front wheel carries less than the model's, and at 50 N it
# lifts at the ramp's foot on the way down.
inequality_qp:
  enabled: true
  friction: 0.6
  min_normal_force: 70.0
