# Posture stability (paper section 5): CoM > hand relative to base (goal 10 cm to the
# side of the nominal hand) > posture, so the posture cannot reach its goal; the
# paper's weighted posture law settles at the minimum posture energy the higher tasks
# allow (python: dreamer_drake.analysis.static_pose). Compare the plain projection
# with --set skills... or the file posture_stability_projection.yaml.
name: posture_stability
description: posture settles at the minimum reachable energy
duration: 8.0
state_source: estimator
initial_skill: posture_conflict
upper_body_enabled: true
base_enabled: true
skills:
  - name: posture_conflict
    posture_law: weighted
    levels:
      - [{type: com, kp: 25, kd: 10, max_velocity: 0.1, max_acceleration: 1.0}]
      - [{type: hand_base, kp: 100, kd: 20, goal: [0.3265, -0.1164, 1.0146]}]
      - [{type: base, kp: 10.0, kd: 6.0}]
      - [{type: posture, kp: 30.0, kd: 11.0}]
