// Dense linear algebra shared by the core: row-major types that map numpy's C-ordered
// arrays without a copy, and the pseudo-inverse of a positive semi-definite matrix.
#pragma once

#include <Eigen/Dense>

namespace dreamer {

using Mat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Vec = Eigen::VectorXd;
// Inputs of any memory layout without a copy: numpy's C-ordered arrays and pydrake's
// column-major ones alike (a copy would go through numpy's Python-level functions).
using MatRef = Eigen::Ref<const Mat, 0, Eigen::Stride<Eigen::Dynamic, Eigen::Dynamic>>;
using VecRef = Eigen::Ref<const Vec, 0, Eigen::InnerStride<>>;

// Eigenvalues below this fraction of the largest count as zero (the Python reference's
// RELATIVE_RANK_TOL, dynamics/constrained_dynamics.py).
constexpr double kRelativeRankTol = 1e-10;

struct PinvResult {
  Mat pinv;
  int rank = 0;
};

// Pseudo-inverse of a symmetric PSD matrix S and its rank. When S is positive definite
// and its inverse bounds the condition number under 1 / rel_tol (trace S trace S^-1),
// the plain inverse; else the eigen-decomposition with eigenvalues under rel_tol x the
// largest dropped.
PinvResult PinvPsd(const Mat& S, double rel_tol = kRelativeRankTol);

// Eigen-decomposition of the symmetric part of S, eigenvalues in descending order
// (the order of singular values) with their vectors as columns.
void EighDescending(const Mat& S, Vec* values, Mat* vectors);

inline Mat Sym(const Mat& S) { return 0.5 * (S + S.transpose()); }

}  // namespace dreamer
