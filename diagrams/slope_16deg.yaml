# Kinesthetic slope climbing (paper Fig. 6 and 9): flat board then a 16 deg ramp; a
# simulated person holds the hand and pulls the robot up the ramp about 0.9 m and back
# down, three times. Paper timeline: upper body enabled at 8 s, base at 10 s, pull from
# 15 s. Skill: CoM > hand relative to base > base following the hand > posture
# (the base drives where the person displaces the hand; see BaseFollowHandTask).
#
# Our additions on this ramp (session 6), each measured on the full run with the
# estimator: the person's force at the hand estimated and put into the controller's
# model (hand_force_observer; without it the model put 400 N of adhesion on the front
# wheel at the ramp's foot, where the plant had 340 N of compression, and the base
# stalled there); the base level cancelling the levels above's reaction on it
# (xy_compensation, yaw_compensation 1: with 0 its 1.8 m/s^2 up the ramp came out as
# 0.3), holding its heading (heading_kp 16; 40 fell at the same time) and driving at up
# to the paper's 0.35 m/s (0.5 before). With them the robot gets onto the ramp and
# climbs 0.7-0.8 m up it, then falls as the person starts back down (README.md); without
# them it fell at the ramp's foot on the first climb (19.1 s). Session 12: the CoM
# goal's slope from the contact plane and the inequality QP (below); with them the
# robot gets over the ramp's foot and 0.55-0.57 m up the ramp, and falls on the way
# back down (27.5 s on Python 3.11, 24.4 s on 3.12; README.md). Session 14: the
# corner band below; 3.11 no fall (climbs 0.57, 0.46, 0.18 m), 3.12 a fall at 26.8 s.
# Session 15: the estimator's first touch of the ramp counts the wheels' 1.2 mm sink;
# the first climb no longer stalls at the foot, and both fall on the first way down
# (25.1 / 26.1 s after 0.62 m; README.md).
# Session 16: the skill below (a heading level above the hand, the base following the
# person's estimated force) and a corner band that covers the estimate's drift along
# the ramp: no fall in 6 of 8 full runs (sensor seeds 0-3, both Pythons), three climbs
# up and back down across the foot; two fell (26.9 s, 43.2 s; README.md).
# Session 19: the estimator counts the wheels' creep and the corner band (below) is 5
# mm, for climbing wheels too: no fall in 7 of 8 full runs; one fell at 44.0 s on the
# third climb, after the front wheel lifted on the second way down (README.md).
# Session 21: the wheels' least load 70 N (below): no fall in 8 of 8 full runs.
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
    # rising 0.9 sin 16 deg. (Before session 6: 1.215 m, the flat ground's offset, which
    # takes the front wheel past the ramp's top edge at x = 2.05 m.)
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
  # With its hard-stop handling (the default stop_margin 0.02): the estimate follows
  # the person within about 10 N on this ramp (session 7). Until session 12 the file
  # ran the plain estimate (stop_margin 0), whose error, the hip's and elbow's stop
  # torques read as a force of the person, is what got the robot over the ramp's foot
  # (README.md); the contact-plane slope below does that now.
# The built-in kinesthetic_steep skill: CoM > heading > hand relative to base > base
# following the hand > posture (controller/paper_skills.py), with these parameters.
#  * com: the goal c tan(slope) downhill of the centroid at the static floor (9.7 cm
#    at 16 deg with the hand held: c = 0.34 m), the slope taken from the plane through
#    the three contact points (session 12): at the ramp's foot the mean of the wheels'
#    normals said 5 deg where the base stood at 12, and the CoM level, holding that
#    goal, kept the base from advancing (a stall with the front wheel on the ramp).
#  * base_heading above the hand (session 16): the yaw held at 0, kp 16, kd 8.
#    Below the hand (the built-in skill's heading_kp on the base level), the QP,
#    holding the wheels' friction cones (the front wheel carries only its 50 N least
#    load here), dropped the base level and kept the hand level's reaction on the
#    base: 20-40 rad/s^2 of yaw on those ticks, the base turned 0.7 rad in 0.3 s at
#    the top of the first climb and fell (25.1 / 26.1 s on Python 3.11 / 3.12).
#    Above it, the hand gives way instead: 3.11 got through the first way down.
#  * base_follow_hand follows the person's force estimated at the hand (force_gain,
#    session 16), not the hand's displacement: the CoM level holds the hand 19 cm
#    ahead of its rest point on this ramp, which the displacement law read as a pull
#    and drove the base up the ramp at its 0.35 m/s limit while the person led it
#    down. xy_compensation, yaw_compensation 1: the levels above's reaction cancelled
#    (with 0 the base level's 1.8 m/s^2 up the ramp came out as 0.3; session 6); up
#    to the paper's 0.35 m/s.
skill_parameters:
  kinesthetic_steep.com.slope_offset: 0.34
  kinesthetic_steep.com.slope_from_contacts: 1.0
  kinesthetic_steep.base_follow_hand.force_gain: 0.015
  kinesthetic_steep.base_follow_hand.force_deadband: 4.0
  kinesthetic_steep.base_follow_hand.xy_compensation: 1.0
  kinesthetic_steep.base_follow_hand.yaw_compensation: 1.0
  kinesthetic_steep.base_follow_hand.max_velocity: 0.35
# At the ramp's foot a wheel coming down is given the board's normal within
# corner_band of where it meets the board, and a wheel climbing the ramp's within
# corner_band before its first touch (session 19; estimator.corner_band): with the
# surface it leaves, the model plans it on into the other one and forbids its way on,
# and the wheel stalls in the corner. Session 16: 8 cm, which covered the estimate's
# drift along the ramp (5.7 cm up it when the rear wheels reached the foot on the first
# way down). Session 19: the drift is the wheels' creep, which the estimator now counts
# (rolling_creep: the simulated plant's, analysis.ramp_creep, driven on 16 deg: 0.68-
# 0.98e-4 m/s per N), so the estimate is within a few mm at the wheels and the band is
# 5 mm, measured from where a wheel coming down meets the board (8.5 mm further up the
# ramp than before, for the wheels' 1.2 mm sink). README.md has the runs.
estimator:
  corner_band: 0.005
  rolling_creep: 0.8e-4
# The motors' limits, the wheels' least load and a friction cone under the terrain's
# (0.6 of 0.8) and the joint limits, as inequalities of the lexicographic QP (session
# 12; controller/inequality_qp.py). The least load is 70 N here (session 21; 50 N, the
# default, before): up the ramp the model holds the front wheel at the least load (the
# CoM at its static floor), and the plant's front wheel carried less than the model's
# (5th percentile 24-26 N at 50 N, measured on 15.7 deg), so at the ramp's foot coming
# down it lifted for 0.2-1.0 s (3.12 seed 2 fell). At 70 N on 16 deg: 43-44 N, lifted
# 0.03-0.36 s; 90 N fell at 48.5 s on that seed (README.md).
inequality_qp:
  enabled: true
  friction: 0.6
  min_normal_force: 70.0
