"""Constraint-consistent dynamics (Sentis, Petersen, Philippsen 2013, Table 1, Appendix).

The paper's model, in Drake's terms:
    A qdd + b + g + J_c^T lambda_c = U^T tau,      J_c qdd + J̇_c v = 0,
with A = M(q), b = C(q,v) v (CalcBiasTerm), g = -CalcGravityGeneralizedForces (the
paper's sign), U the actuation matrix. Eliminating lambda_c:
    Lambda_c = (J_c A^-1 J_c^T)^-1,  Jbar_c = A^-1 J_c^T Lambda_c,  N_c = I - Jbar_c J_c,
    qdd = A^-1 N_c^T (U^T tau - b - g) - A^-1 J_c^T Lambda_c J̇_c v
        = UNbar phi* tau + qdd0,
    phi* = (U N_c) A^-1 (U N_c)^T,   UNbar = A^-1 (U N_c)^T phi*^+,
    qdd0 = -A^-1 (N_c^T (b + g) + J_c^T Lambda_c J̇_c v)   (drift, tau = 0).
UNbar phi* = A^-1 N_c^T U^T on every torque (a torque in the null space of phi* has
N_c^T U^T tau = 0), so the second form is exact also when phi* is singular.

Robust to a rank-deficient J_c (dependent rows, or a wheel switched off): the
inverses of positive semi-definite matrices are pseudo-inverses by eigen-decomposition
with a relative threshold, which keeps N_c a projector and lambda_c finite.
"""

import dataclasses
from dataclasses import dataclass
import functools

import numpy as np

from dreamer_drake import _core

RELATIVE_RANK_TOL = 1e-10
# The implementations of the operators: the compiled core (cpp/constrained_dynamics.cpp)
# and this module's numpy code, the reference it is tested against.
BACKENDS = ("compiled", "reference")


def pinv_psd(S: np.ndarray, rel_tol: float = RELATIVE_RANK_TOL):
    """Pseudo-inverse of a symmetric positive semi-definite matrix and its rank: the
    eigenvalues below rel_tol * the largest are treated as zero. Fast path: when S is
    positive definite (a Cholesky factor exists) and its inverse proves the condition
    number below 1/rel_tol (lambda_max <= trace S, 1/lambda_min <= trace S^-1), the
    plain inverse is exact. (numpy's inv is ~10x cheaper here than scipy's triangular
    solve, whose argument checks dominate at this size.)"""
    if S.size == 0:
        return S.copy(), 0
    S = 0.5 * (S + S.T)
    try:
        np.linalg.cholesky(S)
        S_inv = np.linalg.inv(S)
        if np.trace(S) * np.trace(S_inv) * rel_tol < 1.0:
            return 0.5 * (S_inv + S_inv.T), S.shape[0]
    except np.linalg.LinAlgError:
        pass
    w, V = np.linalg.eigh(S)
    cut = rel_tol * max(w[-1], 0.0)
    keep = w > cut
    if not np.any(keep):
        return np.zeros_like(S), 0
    Vk = V[:, keep]
    return (Vk / w[keep]) @ Vk.T, int(np.count_nonzero(keep))


@dataclass
class ConstrainedDynamics:
    A: np.ndarray  # mass matrix (nv, nv)
    A_inv: np.ndarray
    b: np.ndarray  # Coriolis and centrifugal, C(q,v) v
    g: np.ndarray  # gravity with the paper's sign (A qdd + b + g = ...)
    J_c: np.ndarray  # (m, nv)
    Jdot_c_v: np.ndarray  # (m,)
    U: np.ndarray  # (nu, nv)
    Lambda_c: np.ndarray  # (m, m)
    Jbar_c: np.ndarray  # (nv, m), dynamically consistent generalized inverse
    N_c: np.ndarray  # (nv, nv), constraint null-space projector
    constraint_rank: int
    phi_star: np.ndarray  # (nu, nu)
    phi_star_pinv: np.ndarray
    phi_star_rank: int
    UNbar: np.ndarray  # (nv, nu)
    qdd0: np.ndarray  # (nv,) drift acceleration at tau = 0
    # The part of qdd0 due to a known external generalized force tau_ext (included in
    # b as b - tau_ext): A^-1 N_c^T tau_ext; zeros without one (WithExternalForce).
    qdd_ext: np.ndarray | None = None

    def WithExternalForce(self, tau_ext: np.ndarray) -> "ConstrainedDynamics":
        """The same operators with a known external generalized force tau_ext (nv) on
        the right-hand side: A qdd + b + g + J_c^T lambda_c = U^T tau + tau_ext. Only b
        (as b - tau_ext) and the drift change; the operators do not depend on it."""
        tau_ext = np.asarray(tau_ext, float)
        qdd_ext = self.A_inv @ (self.N_c.T @ tau_ext)
        out = dataclasses.replace(self, b=self.b - tau_ext, qdd0=self.qdd0 + qdd_ext,
                                  qdd_ext=qdd_ext)
        if "constraint_force_map" in self.__dict__:
            # L does not depend on b; l0 gains Lambda_c J_c A^-1 tau_ext.
            L, l0 = self.__dict__["constraint_force_map"]
            out.__dict__["constraint_force_map"] = (
                L, l0 + self.Lambda_c @ (self.J_c @ (self.A_inv @ tau_ext)))
        return out

    def Accelerations(self, tau: np.ndarray) -> np.ndarray:
        """The model's constrained accelerations for motor torques tau (nu)."""
        return self.UNbar @ (self.phi_star @ tau) + self.qdd0

    @functools.cached_property
    def constraint_force_map(self):
        """(L, l0) with lambda_c = L tau + l0 for motor torques tau: from
        A qdd + b + g + J_c^T lambda = U^T tau, L = Lambda_c J_c A^-1 U^T."""
        JA = self.J_c @ self.A_inv
        return self.Lambda_c @ (JA @ self.U.T), \
            self.Lambda_c @ (JA @ (-self.b - self.g) + self.Jdot_c_v)

    def ConstraintForces(self, tau: np.ndarray) -> np.ndarray:
        """lambda_c for motor torques tau."""
        L, l0 = self.constraint_force_map
        return L @ tau + l0


def CalcConstrainedDynamics(plant, context, U, J_c, Jdot_c_v,
                            backend: str = "compiled") -> ConstrainedDynamics:
    """All operators at the plant's state in `context` for the given constraint rows.
    Raises np.linalg.LinAlgError when the mass matrix is not positive definite."""
    A = plant.CalcMassMatrix(context)
    b = plant.CalcBiasTerm(context)
    g = -plant.CalcGravityGeneralizedForces(context)
    if backend == "compiled":
        return _compiled(A, b, g, U, J_c, Jdot_c_v)
    if backend != "reference":
        raise ValueError(f"backend '{backend}' unknown, allowed {list(BACKENDS)}")
    return _reference(A, b, g, U, J_c, Jdot_c_v)


def _compiled(A, b, g, U, J_c, Jdot_c_v) -> ConstrainedDynamics:
    J_c = np.ascontiguousarray(J_c, float).reshape(-1, A.shape[0])
    out = _core.constrained_dynamics(A, b, g, U, J_c, np.asarray(Jdot_c_v, float))
    if not out[0]:
        raise np.linalg.LinAlgError("Matrix is not positive definite")
    _, A_inv, Lambda_c, Jbar_c, N_c, rank_c, phi, phi_pinv, rank_phi, UNbar, qdd0, L, l0 = out
    dyn = ConstrainedDynamics(A, A_inv, b, g, J_c, Jdot_c_v, U, Lambda_c, Jbar_c, N_c,
                              rank_c, phi, phi_pinv, rank_phi, UNbar, qdd0)
    dyn.__dict__["constraint_force_map"] = (L, l0)  # the cached_property's slot
    return dyn


def _reference(A, b, g, U, J_c, Jdot_c_v) -> ConstrainedDynamics:
    nv = A.shape[0]
    np.linalg.cholesky(A)  # raises if the mass matrix is not positive definite
    A_inv = np.linalg.inv(A)
    A_inv = 0.5 * (A_inv + A_inv.T)
    if J_c.shape[0]:
        Lambda_c, rank_c = pinv_psd(J_c @ A_inv @ J_c.T)
        Jbar_c = A_inv @ J_c.T @ Lambda_c
        N_c = np.eye(nv) - Jbar_c @ J_c
    else:
        Lambda_c, rank_c = np.zeros((0, 0)), 0
        Jbar_c = np.zeros((nv, 0))
        N_c = np.eye(nv)
    UN = U @ N_c
    phi_star = UN @ A_inv @ UN.T
    phi_star = 0.5 * (phi_star + phi_star.T)
    phi_star_pinv, rank_phi = pinv_psd(phi_star)
    UNbar = A_inv @ UN.T @ phi_star_pinv
    qdd0 = -A_inv @ (N_c.T @ (b + g) + J_c.T @ (Lambda_c @ Jdot_c_v))
    return ConstrainedDynamics(A, A_inv, b, g, J_c, Jdot_c_v, U, Lambda_c, Jbar_c, N_c,
                               rank_c, phi_star, phi_star_pinv, rank_phi, UNbar, qdd0)
