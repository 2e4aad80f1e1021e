"""The posture level's command (paper section 5).

Notation: x_p the posture coordinates, eps = x_p - x_p,goal, M_p = J*_p phi* J*_p^T the
level's inverse inertia (rank r), U_r its controllable directions (minimal SVD) and
P = U_r U_r^T their projector. The level achieves U_r^T ẍ_p = U_r^T u_p.

"weighted" (the paper's eqs. 33-39): pseudo-coordinates eps_xi = U_r^T eps obey
eps_xi'' = v' = -Kp eps_xi - Kv eps_xi' when
    u_p = U_r (v' - 2 U_r'^T eps' - U_r''^T eps) + P ẍ_goal.
We use the parallel-transport basis (U_r^T U_r' = 0, hence U_r' = P' U_r), in which
every term is a function of P alone, free of SVD sign and rotation ambiguities:
    U_r U_r'^T = P P',    U_r U_r''^T = P (P'' + P' P'),
    u_p = P ẍ_g - Kp P eps - Kv (P eps' + P P' eps) - 2 P P' eps' - P (P'' + P'^2) eps.
P' and P'' are estimated from P's samples at the controller ticks (backward
differences through first-order low-pass filters, time constant `filter_tau`), which
costs nothing extra per tick; they are reset when the rank r changes.

"weighted_static": the same without the derivative terms, u_p = P ẍ_g - Kp P eps - Kv P
eps' (equal to the plain task-space PD on the controllable directions).

"projection" (eq. 17): a joint-space PD projected into the null space of the levels
above, tau_p = N*_p^T S^T (-Kp eps - Kv eps'), plus the same compensation of drift and of
the higher levels' torques as any level. Its rest points satisfy J*_p phi* S^T eps = 0.
Measured and derived (tests/test_posture_convergence.py): when every posture joint is
a motor joint (Dreamer's waist, hip and arm), J_p UNbar = S and J*_p phi* S^T = M_p, so
these rest points are those of the weighted law (U_r^T eps = 0) and the projection does
NOT stall above the minimum, contrary to the paper's section 5 (docs/design.md section
4); what it does differ in is its closed loop, the weighted law's with the gains scaled by the level's inverse
inertias, which makes it unstable on the light wrist at the default gains and 1 ms.
"""

from dataclasses import dataclass, field

import numpy as np


@dataclass
class ProjectorHistory:
    """Filtered P, P', P'' of one posture level across ticks."""
    t: float = float("nan")
    rank: int = -1
    P: np.ndarray | None = None
    P_dot: np.ndarray | None = None
    P_ddot: np.ndarray | None = None

    def Update(self, t: float, P: np.ndarray, rank: int, filter_tau: float):
        if self.P is None or rank != self.rank or not t > self.t:
            self.t, self.rank, self.P = t, rank, P.copy()
            self.P_dot = np.zeros_like(P)
            self.P_ddot = np.zeros_like(P)
            return self.P_dot, self.P_ddot
        dt = t - self.t
        beta = dt / (dt + filter_tau)
        P_dot = (1 - beta) * self.P_dot + beta * (P - self.P) / dt
        P_ddot = (1 - beta) * self.P_ddot + beta * (P_dot - self.P_dot) / dt
        self.t, self.P, self.P_dot, self.P_ddot = t, P.copy(), P_dot, P_ddot
        return P_dot, P_ddot


def weighted_posture_command(P, P_dot, P_ddot, eps, eps_dot, xdd_goal, kp, kv,
                             with_derivatives: bool) -> np.ndarray:
    u = P @ (xdd_goal - kp * eps - kv * eps_dot)
    if with_derivatives:
        PPd = P @ P_dot
        u -= kv * (PPd @ eps) + 2.0 * (PPd @ eps_dot) + P @ ((P_ddot + P_dot @ P_dot) @ eps)
    return u
