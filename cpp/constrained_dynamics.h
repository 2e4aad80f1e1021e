// The constraint-consistent operators of Sentis, Petersen and Philippsen (2013), Table 1
// and Appendix (docs/design.md, "Constrained dynamics"):
//   Lambda_c = (J_c A^-1 J_c^T)^+,  Jbar_c = A^-1 J_c^T Lambda_c,  N_c = I - Jbar_c J_c,
//   phi* = (U N_c) A^-1 (U N_c)^T,  UNbar = A^-1 (U N_c)^T phi*^+,
//   qdd0 = -A^-1 (N_c^T (b + g) + J_c^T Lambda_c J̇_c v),
// and the constraint-force map lambda_c = L tau + l0, L = Lambda_c J_c A^-1 U^T.
#pragma once

#include "linalg.h"

namespace dreamer {

struct ConstrainedDynamics {
  Mat A_inv;
  Mat Lambda_c;
  Mat Jbar_c;
  Mat N_c;
  int constraint_rank = 0;
  Mat phi_star;
  Mat phi_star_pinv;
  int phi_star_rank = 0;
  Mat UNbar;
  Vec qdd0;
  Mat L;   // constraint-force map, lambda_c = L tau + l0
  Vec l0;
  bool mass_matrix_ok = true;  // false: A is not positive definite (nothing else set)
};

// A (nv x nv), b and g (nv; A qdd + b + g + J_c^T lambda = U^T tau), U (nu x nv),
// J_c (m x nv), J̇_c v (m). m may be 0.
ConstrainedDynamics CalcConstrainedDynamics(const MatRef& A, const VecRef& b,
                                            const VecRef& g, const MatRef& U,
                                            const MatRef& J_c, const VecRef& Jdot_c_v);

}  // namespace dreamer
