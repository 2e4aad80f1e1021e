"""The state estimator: IMU orientation filter, constraint-based odometry, terrain
normals, bad-input handling (docs/design.md section 5)."""

from dreamer_drake.estimator.estimator import (
    Estimator, EstimatorConfig, EstimatorCore, EstimatorGains, EstimatorStatus,
    FAULT_KINDS)
