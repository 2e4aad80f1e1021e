"""The state estimator: IMU orientation filter, constraint-based odometry, terrain
normals, bad-input handling (DESIGN.md section 5); its benchmark figures."""

from dreamer_drake.estimator.estimator import (
    Estimator, EstimatorConfig, EstimatorCore, EstimatorGains, EstimatorStatus,
    FAULT_KINDS)
from dreamer_drake.estimator.benchmark import benchmark_estimator, odometry_figures
