# Hand rectangle tracking (paper Fig. 5): the hand traces a 15 cm x 15 cm square in the
# vertical plane x = 0.33 m in front of the robot (world frame, the robot at the
# origin facing +x), 3 s per side (5 cm/s), minimum-jerk along each side, two laps,
# starting at the hand's nominal position. Kp = 160 N/m (1/s^2 of the task),
# Kd = eta 2 sqrt(Kp) with eta = 0.9. The robot balances on flat ground:
# CoM > hand > base damping > posture.
name: hand_rectangle
description: hand traces a square at Kp 160 while balancing
duration: 26.0
state_source: estimator
initial_skill: rectangle
upper_body_enabled: true
base_enabled: true
skills:
  - name: rectangle
    levels:
      - [{type: com, kp: 25, kd: 10, max_velocity: 0.1, max_acceleration: 1.0}]
      - - type: hand_position
          name: hand
          kp: 160.0
          kd: 22.77       # 0.9 * 2 * sqrt(160)
          path:
            vertices: [[0.3265, -0.2164, 1.0146], [0.3265, -0.0664, 1.0146],
                       [0.3265, -0.0664, 1.1646], [0.3265, -0.2164, 1.1646]]
            side_time: 3.0
            start_time: 1.0
            laps: 2
      - [{type: base, kp: 20.0, kd: 9.0}]
      - [{type: posture, kp: 30.0, kd: 11.0}]
