"""Constrained dynamics operators of the paper's Table 1 and Appendix."""

from dreamer_drake.dynamics.constrained_dynamics import (
    ConstrainedDynamics, CalcConstrainedDynamics, pinv_psd)
