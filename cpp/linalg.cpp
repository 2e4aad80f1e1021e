#include "linalg.h"

namespace dreamer {

PinvResult PinvPsd(const Mat& S_in, double rel_tol) {
  PinvResult out;
  const Eigen::Index n = S_in.rows();
  if (n == 0) {
    out.pinv = Mat(0, 0);
    return out;
  }
  const Mat S = Sym(S_in);
  Eigen::LLT<Mat> llt(S);
  if (llt.info() == Eigen::Success) {
    const Mat S_inv = llt.solve(Mat::Identity(n, n));
    if (S.trace() * S_inv.trace() * rel_tol < 1.0 && S_inv.allFinite()) {
      out.pinv = Sym(S_inv);
      out.rank = static_cast<int>(n);
      return out;
    }
  }
  Eigen::SelfAdjointEigenSolver<Mat> eig(S);
  const Vec& w = eig.eigenvalues();  // ascending
  const double cut = rel_tol * std::max(w(n - 1), 0.0);
  out.pinv = Mat::Zero(n, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    if (w(i) > cut) {
      const Vec vi = eig.eigenvectors().col(i);
      out.pinv.noalias() += (vi / w(i)) * vi.transpose();
      ++out.rank;
    }
  }
  return out;
}

void EighDescending(const Mat& S, Vec* values, Mat* vectors) {
  Eigen::SelfAdjointEigenSolver<Mat> eig(Sym(S));
  *values = eig.eigenvalues().reverse();
  *vectors = eig.eigenvectors().rowwise().reverse();
}

}  // namespace dreamer
