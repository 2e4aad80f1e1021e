#include "constrained_dynamics.h"

namespace dreamer {

ConstrainedDynamics CalcConstrainedDynamics(const MatRef& A, const VecRef& b,
                                            const VecRef& g, const MatRef& U,
                                            const MatRef& J_c, const VecRef& Jdot_c_v) {
  ConstrainedDynamics d;
  const Eigen::Index nv = A.rows();
  Eigen::LLT<Mat> llt(A);
  if (llt.info() != Eigen::Success) {
    d.mass_matrix_ok = false;
    return d;
  }
  d.A_inv = Sym(llt.solve(Mat::Identity(nv, nv)));
  const Eigen::Index m = J_c.rows();
  if (m > 0) {
    const Mat JA = J_c * d.A_inv;  // J_c A^-1 (m x nv)
    PinvResult lam = PinvPsd(JA * J_c.transpose());
    d.Lambda_c = std::move(lam.pinv);
    d.constraint_rank = lam.rank;
    d.Jbar_c = JA.transpose() * d.Lambda_c;  // A^-1 symmetric
    d.N_c = Mat::Identity(nv, nv) - d.Jbar_c * J_c;
  } else {
    d.Lambda_c = Mat(0, 0);
    d.Jbar_c = Mat(nv, 0);
    d.N_c = Mat::Identity(nv, nv);
  }
  const Mat UN = U * d.N_c;
  const Mat UNA = UN * d.A_inv;  // (U N_c) A^-1
  d.phi_star = Sym(UNA * UN.transpose());
  PinvResult phi = PinvPsd(d.phi_star);
  d.phi_star_pinv = std::move(phi.pinv);
  d.phi_star_rank = phi.rank;
  d.UNbar = UNA.transpose() * d.phi_star_pinv;
  Vec rhs = d.N_c.transpose() * (b + g);
  if (m > 0) rhs.noalias() += J_c.transpose() * (d.Lambda_c * Jdot_c_v);
  d.qdd0 = -(d.A_inv * rhs);
  if (m > 0) {
    const Mat JA = J_c * d.A_inv;
    d.L = d.Lambda_c * (JA * U.transpose());
    d.l0 = d.Lambda_c * (JA * (-b - g) + Jdot_c_v);
  } else {
    d.L = Mat(0, U.rows());
    d.l0 = Vec(0);
  }
  return d;
}

}  // namespace dreamer
