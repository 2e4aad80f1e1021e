# Upper-body compliance (paper Fig. 10): the hand touches four points on a table top
# (z = 0.95 m, 7-15 cm from the hand's rest point, in front of the robot) in turn, 2 s
# moving and 2 s dwelling on each, while the torso and the forearm are pushed during
# the dwells (at 2.5-4.5, 6.5-8.5, 10.5-12.5, 14.5-16.5 s); the robot yields and then
# resumes. Pushes: 40 N backwards on the thorax for 0.3 s at 2.8 s, 15 N sideways on
# the forearm for 0.3 s at 6.8 s, 40 N forwards on the thorax for 0.3 s at 14.8 s.
# The "touch_points" skill: CoM > hand > base > posture.
# The dwell at each point is a path side of zero length: vertices repeat.
# The table was at 0.90 m with points up to 0.45 m ahead: the elbow straightened to
# 0.35 rad, the upper arm's and forearm's rotations lined up, and their self-motion
# (not held by the rank-4 posture level) spun right_j2 to 17 rad/s into its stop and
# right_j4 to its 4 rad limit: with the estimator the robot fell (measured).
name: upper_body_compliance
description: touching points on a table while pushed on the torso and forearm
duration: 18.0
state_source: estimator
initial_skill: touch_points
upper_body_enabled: true
base_enabled: true
skills:
  - name: touch_points
    levels:
      - [{type: com, kp: 25, kd: 10, max_velocity: 0.1, max_acceleration: 1.0}]
      - - type: hand_position
          name: hand
          kp: 100.0
          kd: 20.0
          path:
            vertices: [[0.3265, -0.2164, 1.0146], [0.37, -0.25, 0.95], [0.37, -0.25, 0.95],
                       [0.41, -0.14, 0.95], [0.41, -0.14, 0.95], [0.35, -0.08, 0.95],
                       [0.35, -0.08, 0.95], [0.31, -0.19, 0.95], [0.31, -0.19, 0.95]]
            side_time: 2.0
            start_time: 0.5
            laps: 1
      - [{type: base, kp: 20.0, kd: 9.0}]
      - [{type: posture, kp: 30.0, kd: 11.0}]
disturbances:
  pushes:
    - {body: thorax_link, force: [-40.0, 0.0, 0.0], point: [0.0, 0.0, 0.15], start_time: 2.8, duration: 0.3}
    - {body: right_forearm_link, force: [0.0, 15.0, 0.0], point: [0.0, 0.0, 0.1], start_time: 6.8, duration: 0.3}
    - {body: thorax_link, force: [40.0, 0.0, 0.0], point: [0.0, 0.0, 0.15], start_time: 14.8, duration: 0.3}
# The joint-limit guard on (off by default), with its speed damper (beyond 2 x the
# motors' rated speeds): without the damper the 15 N forearm push swings the hand
# 93 mm away (back in 0.86 s); with it 33 mm (back in 0.36 s), measured with the
# estimator.
joint_limit_guard:
  enabled: true
  velocity_fraction: 2.0
  velocity_gain: 200.0
