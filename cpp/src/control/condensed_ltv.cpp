// LTV condensing (see condensed_ltv.hpp for the recursion).
#include "softkoop/control/condensed_ltv.hpp"

#include "softkoop/common/checks.hpp"
#include "softkoop/common/errors.hpp"

namespace softkoop::control {

LTVPrediction condense_ltv(CRef<MatX> A, CRef<MatX> B, CRef<MatX> c, CRef<MatX> C, CRef<MatX> y0,
                           CRef<VecX> z0) {
  const Index N = A.cols(), T = c.cols(), m = B.cols(), p = y0.rows();
  require(N > 0 && T > 0 && m > 0 && p > 0, "A, B, c, y0: empty stage matrices");
  require_shape(A, T * N, N, "A");
  require_shape(B, T * N, m, "B");
  require_shape(c, N, T, "c");
  require_shape(C, (T + 1) * p, N, "C");
  require_shape(y0, p, T + 1, "y0");
  require(z0.size() == N, "z0: expected " + std::to_string(N) + " entries");
  require_finite(A, "A");
  require_finite(B, "B");
  require_finite(c, "c");
  require_finite(C, "C");
  require_finite(y0, "y0");
  require_finite(z0, "z0");

  LTVPrediction out;
  out.Gamma = MatX::Zero(p * T, m * T);
  out.free.resize(p * T);
  MatX S = MatX::Zero(N, m * T);
  MatX tmp(N, m * T);
  VecX s = z0;
  for (Index k = 0; k < T; ++k) {
    const auto Ak = A.middleRows(k * N, N);
    const Index cols = k * m;  // inputs u_0..u_{k−1} have reached z_k
    if (cols > 0) {
      tmp.leftCols(cols).noalias() = Ak * S.leftCols(cols);
      S.leftCols(cols) = tmp.leftCols(cols);
    }
    S.middleCols(cols, m) = B.middleRows(k * N, N);
    s = Ak * s + c.col(k);
    const auto Ck = C.middleRows((k + 1) * p, p);
    out.Gamma.block(k * p, 0, p, cols + m).noalias() = Ck * S.leftCols(cols + m);
    out.free.segment(k * p, p).noalias() = Ck * s;
    out.free.segment(k * p, p) += y0.col(k + 1);
  }
  return out;
}

}  // namespace softkoop::control
