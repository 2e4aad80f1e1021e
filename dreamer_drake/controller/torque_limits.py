"""Motor torque limits that keep the priorities.

The torque of the hierarchy is a sum of per-level terms, tau = sum_k tau_k, each in the
null space of the levels above it (nothing a lower level adds changes a higher level's
accelerations). When the sum exceeds the motor limits we scale the levels from the
lowest up: the lowest level k gets the largest alpha_k in [0, 1] with
sum_{j<k} tau_j + alpha_k tau_k within limits; if even alpha_k = 0 is not enough it is
dropped and the next level up is scaled, and so on. The higher levels keep their
full torque as long as they fit alone; only when the first level alone exceeds the
limits is the result clipped per motor (priority can then no longer be kept). A scaled
level gets alpha_k of its commanded correction; the status reports every alpha_k.
"""

import numpy as np

# A torque this close to its limit (N m) counts as within it: a motor held exactly at
# its limit (torque_limit_level.py) must not have rounding decide that a level is
# scaled. The controller clips the sent torque to the exact limits afterwards.
WITHIN_TOLERANCE = 1e-6


def _max_scale(base: np.ndarray, step: np.ndarray, limits: np.ndarray) -> float:
    """Largest alpha in [0, 1] with |base + alpha step| <= limits (base within limits).
    A step under WITHIN_TOLERANCE is left out: a level in the null space of a motor
    held at its limit puts rounding-level torque on it, which must not scale it."""
    alpha = 1.0
    for b, s, lim in zip(base, step, limits):
        if abs(s) <= WITHIN_TOLERANCE:
            continue
        if s > 0 and b + s > lim:
            alpha = min(alpha, (lim - b) / s)
        elif s < 0 and b + s < -lim:
            alpha = min(alpha, (-lim - b) / s)
    return max(0.0, alpha)


def limit_by_priority(level_torques: list, limits: np.ndarray):
    """(tau, alphas, clipped): the limited total torque, the scale of each level and
    whether a final per-motor clip was needed."""
    n = len(level_torques)
    alphas = np.ones(n)
    if n == 0:
        return np.zeros_like(limits), alphas, False
    within = limits + WITHIN_TOLERANCE
    total = np.sum(level_torques, axis=0)
    if np.all(np.abs(total) <= within):
        return total, alphas, False
    prefix = np.cumsum(level_torques, axis=0)
    # The highest k whose prefix (levels 0..k-1) fits: levels below k are dropped.
    k = n - 1
    while k > 0 and np.any(np.abs(prefix[k - 1]) > within):
        alphas[k] = 0.0
        k -= 1
    if k == 0 and np.any(np.abs(level_torques[0]) > within):
        alphas[1:] = 0.0
        scale = float(np.min(limits / np.maximum(np.abs(level_torques[0]), 1e-300)))
        alphas[0] = min(1.0, scale)
        return np.clip(level_torques[0], -limits, limits), alphas, True
    base = prefix[k - 1] if k > 0 else np.zeros_like(limits)
    alphas[k] = _max_scale(base, level_torques[k], limits)
    alphas[k + 1:] = 0.0
    return base + alphas[k] * level_torques[k], alphas, False
