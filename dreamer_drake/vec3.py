"""Small 3-vector helpers for the per-tick path: numpy.cross costs ~40 us a call on
3-vectors (axis handling), these cost ~1 us."""

import numpy as np


def cross(a, b) -> np.ndarray:
    a0, a1, a2 = a[0], a[1], a[2]
    b0, b1, b2 = b[0], b[1], b[2]
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def skew(p) -> np.ndarray:
    """[p]x, so that skew(p) @ w = p x w."""
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
