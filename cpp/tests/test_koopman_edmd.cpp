// Core EDMD checks (no Python): dictionary structure, exact recovery on an invariant
// dictionary (thesis eq. 2.7), solver agreement, RLS = batch, rollout = naive recursion.
#include <gtest/gtest.h>

#include <random>
#include <set>

#include "softkoop/common/errors.hpp"
#include "softkoop/koopman/dictionary.hpp"
#include "softkoop/koopman/edmd.hpp"
#include "softkoop/koopman/linear_model.hpp"
#include "softkoop/koopman/rls.hpp"

using namespace softkoop;
using namespace softkoop::koopman;

namespace {

DictionarySpec spec(Index p, Index m, Index d, Index P) {
  DictionarySpec s;
  s.n_outputs = p;
  s.n_inputs = m;
  s.delays = d;
  s.degree = P;
  return s;
}

// Random stable nonlinear system, y = first p states.
void make_data(int n_traj, Index T, Index p, Index m, unsigned seed, std::vector<RowMatX>& Ys,
               std::vector<RowMatX>& Us) {
  std::mt19937 gen(seed);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  const Index n = p + 1;
  MatX A(n, n), B(n, m);
  for (Index i = 0; i < n; ++i)
    for (Index j = 0; j < n; ++j) A(i, j) = 0.3 * uni(gen) + (i == j ? 0.5 : 0.0);
  for (Index i = 0; i < n; ++i)
    for (Index j = 0; j < m; ++j) B(i, j) = uni(gen);
  for (int t = 0; t < n_traj; ++t) {
    RowMatX Y(T, p), U(T, m);
    VecX x = VecX::Zero(n);
    for (Index k = 0; k < T; ++k) {
      for (Index j = 0; j < m; ++j) U(k, j) = uni(gen);
      Y.row(k) = x.head(p).transpose();
      x = (A * x + B * U.row(k).transpose() + 0.2 * x.array().tanh().matrix()).eval();
    }
    Ys.push_back(Y);
    Us.push_back(U);
  }
}

std::vector<Trajectory> views(const std::vector<RowMatX>& Ys, const std::vector<RowMatX>& Us) {
  std::vector<Trajectory> out;
  for (size_t i = 0; i < Ys.size(); ++i)
    out.push_back(Trajectory{TrajectoryMap(Ys[i].data(), Ys[i].rows(), Ys[i].cols()),
                             TrajectoryMap(Us[i].data(), Us[i].rows(), Us[i].cols())});
  return out;
}

}  // namespace

TEST(KoopmanDictionary, SizesAndUniqueMonomials) {
  Dictionary d(spec(18, 10, 1, 1));
  EXPECT_EQ(d.n_zeta(), 46);
  EXPECT_EQ(d.n_features(), 47);   // thesis arm: N = 47
  Dictionary q(spec(2, 1, 1, 3));  // n_zeta = 5: C(8,3) - 1 - 5 = 50 monomials
  EXPECT_EQ(q.n_monomials(), 50);
  std::set<std::vector<int>> seen;
  for (Index j = 0; j < q.n_monomials(); ++j) seen.insert(q.monomial_exponents(j));
  EXPECT_EQ(static_cast<Index>(seen.size()), q.n_monomials());
}

TEST(KoopmanDictionary, RejectsBadSpec) {
  EXPECT_THROW(Dictionary(spec(0, 1, 1, 1)), InvalidArgument);
  EXPECT_THROW(Dictionary(spec(2, 1, -1, 1)), InvalidArgument);
  DictionarySpec s = spec(2, 1, 1, 1);
  s.rbf = RbfKind::Gaussian;
  s.rbf_centres = MatX::Zero(3, 4);  // n_zeta is 5
  EXPECT_THROW(Dictionary{s}, InvalidArgument);
}

TEST(KoopmanEdmd, ThesisExampleExactKoopmanMatrix) {
  // x1+ = a x1, x2+ = b x2 + (b - a^2) x1^2 with psi = [x1, x2, x1^2, x1 x2, x2^2, 1].
  const double a = 0.7, b = 0.4;
  std::vector<RowMatX> Ys, Us;
  std::mt19937 gen(1);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  for (int t = 0; t < 4; ++t) {
    RowMatX Y(25, 2), U(25, 0);
    double x1 = uni(gen), x2 = uni(gen);
    for (Index k = 0; k < 25; ++k) {
      Y(k, 0) = x1;
      Y(k, 1) = x2;
      const double n1 = a * x1, n2 = b * x2 + (b - a * a) * x1 * x1;
      x1 = n1;
      x2 = n2;
    }
    Ys.push_back(Y);
    Us.push_back(U);
  }
  Dictionary dict(spec(2, 0, 0, 2));
  for (Solver s : {Solver::Cholesky, Solver::QR}) {
    EdmdOptions opt;
    opt.solver = s;
    auto r = fit_edmd(dict, views(Ys, Us), opt);
    Eigen::Matrix3d K;
    K << a, 0, 0, 0, b, b - a * a, 0, 0, a * a;
    EXPECT_LT((r.A.topLeftCorner(3, 3) - K).cwiseAbs().maxCoeff(), 1e-10);
    EXPECT_LT(r.A.topRightCorner(3, 3).cwiseAbs().maxCoeff(), 1e-10);
  }
}

TEST(KoopmanEdmd, SolversAgreeAndStructureIsExact) {
  std::vector<RowMatX> Ys, Us;
  make_data(3, 300, 3, 2, 7, Ys, Us);
  Dictionary dict(spec(3, 2, 2, 1));
  EdmdOptions chol, qr;
  qr.solver = Solver::QR;
  auto a = fit_edmd(dict, views(Ys, Us), chol);
  auto b = fit_edmd(dict, views(Ys, Us), qr);
  EXPECT_EQ(a.solver_used, "cholesky");
  EXPECT_EQ(b.solver_used, "qr");
  EXPECT_LT((a.A - b.A).norm() / b.A.norm(), 1e-10);
  EXPECT_LT((a.B - b.B).norm() / b.B.norm(), 1e-10);
  MatX A0, B0;
  structural_rows(dict, A0, B0);
  for (Index row = 3; row < dict.n_features(); ++row) {  // all but the y rows are structural
    EXPECT_EQ((a.A.row(row) - A0.row(row)).cwiseAbs().maxCoeff(), 0.0);
    EXPECT_EQ((a.B.row(row) - B0.row(row)).cwiseAbs().maxCoeff(), 0.0);
  }
}

TEST(KoopmanEdmd, BadInputIsReported) {
  std::vector<RowMatX> Ys, Us;
  make_data(1, 8, 3, 2, 3, Ys, Us);
  Dictionary dict(spec(3, 2, 1, 1));
  EXPECT_THROW(fit_edmd(dict, views(Ys, Us), EdmdOptions{}), InvalidArgument);  // 6 pairs < 14
  Ys[0](2, 1) = std::numeric_limits<double>::quiet_NaN();
  EdmdOptions ridge;
  ridge.alpha = 1.0;
  try {
    fit_edmd(dict, views(Ys, Us), ridge);
    FAIL() << "NaN accepted";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("sample 2"), std::string::npos) << e.what();
  }
}

TEST(KoopmanRls, EqualsBatchAndWindow) {
  std::vector<RowMatX> Ys, Us;
  make_data(3, 120, 3, 2, 11, Ys, Us);
  // Degree 1 on unscaled data (RLS accuracy is ~cond(G) eps; the Python test covers degree 2
  // on scaled data).
  Dictionary dict(spec(3, 2, 1, 1));
  auto all = views(Ys, Us);
  OnlineEdmd on(dict, true, 0.0, 1.0, 0);
  on.fit({all[0]});
  on.partial_fit({all[1], all[2]});
  auto ref = fit_edmd(dict, all, EdmdOptions{});
  EXPECT_LT((on.A() - ref.A).norm() / ref.A.norm(), 1e-9);
  EXPECT_LT((on.B() - ref.B).norm() / ref.B.norm(), 1e-9);
  // window of 60 pairs over the last trajectory = ridge batch on its last 60 pairs
  OnlineEdmd win(dict, true, 1e-3, 1.0, 60);
  win.reset_prior();
  win.partial_fit(all);
  const Index T = Ys[2].rows(), keep = 60 + 2;  // d = 1: keep samples give 60 pairs
  std::vector<Trajectory> tail{Trajectory{TrajectoryMap(Ys[2].data() + (T - keep) * 3, keep, 3),
                                          TrajectoryMap(Us[2].data() + (T - keep) * 2, keep, 2)}};
  EdmdOptions ridge;
  ridge.alpha = 1e-3;
  auto wref = fit_edmd(dict, tail, ridge);
  EXPECT_LT((win.A() - wref.A).norm() / wref.A.norm(), 1e-8);
}

TEST(KoopmanRollout, MatchesNaiveRecursion) {
  std::mt19937 gen(5);
  std::normal_distribution<double> nd;
  const Index N = 6, m = 2, p = 3, T = 600;
  MatX A(N, N), B(N, m), C(p, N);
  for (Index i = 0; i < N * N; ++i) A.data()[i] = 0.3 * nd(gen);
  for (Index i = 0; i < N * m; ++i) B.data()[i] = nd(gen);
  for (Index i = 0; i < p * N; ++i) C.data()[i] = nd(gen);
  RowMatX U(T, m);
  for (Index i = 0; i < T * m; ++i) U.data()[i] = nd(gen);
  VecX z0 = VecX::Random(N);
  LinearRollout r(A, B, C);
  EXPECT_FALSE(r.output_is_selection());
  RowMatX Y(T + 1, p);
  r.simulate(z0.data(), U.data(), T, Y.data());
  VecX z = z0;
  double err = (Y.row(0).transpose() - C * z).norm();
  for (Index k = 0; k < T; ++k) {
    z = (A * z + B * U.row(k).transpose()).eval();
    err = std::max(err, (Y.row(k + 1).transpose() - C * z).norm() / (1.0 + z.norm()));
  }
  EXPECT_LT(err, 1e-12);
  EXPECT_LT((r.final_state(z0.data(), U.data(), T) - z).norm(), 1e-10 * (1.0 + z.norm()));
  EXPECT_THROW(LinearRollout(MatX::Zero(3, 4), MatX::Zero(3, 1), MatX::Zero(1, 3)),
               InvalidArgument);
}

// Unit-vector rows of [A B] (structured EDMD shift/constant rows) are applied as copies; the
// rollout must equal the plain recursion whether the learned rows are a prefix of the state
// (degree 1) or scattered (monomial rows after the shift rows), for short and blocked T.
TEST(KoopmanRollout, CopyRowsMatchNaiveRecursion) {
  std::mt19937 gen(7);
  std::normal_distribution<double> nd;
  const Index N = 7, m = 2, p = 2;
  for (bool prefix : {true, false}) {
    MatX A = MatX::Zero(N, N), B = MatX::Zero(N, m), C = MatX::Zero(p, N);
    // prefix: learned rows {0, 1, 2}, copies 3 <- z0, 4 <- u1, 5 <- z1, 6 <- z6;
    // scattered: learned {0, 3, 5}, copies 1 <- z0, 2 <- z1, 4 <- u1, 6 <- z6
    std::vector<Index> learned = prefix ? std::vector<Index>{0, 1, 2} : std::vector<Index>{0, 3, 5};
    for (Index i : learned) {
      for (Index j = 0; j < N; ++j) A(i, j) = 0.25 * nd(gen);
      for (Index j = 0; j < m; ++j) B(i, j) = nd(gen);
    }
    if (prefix) {
      A(3, 0) = 1.0;
      B(4, 1) = 1.0;
      A(5, 1) = 1.0;
      A(6, 6) = 1.0;
    } else {
      A(1, 0) = 1.0;
      A(2, 1) = 1.0;
      B(4, 1) = 1.0;
      A(6, 6) = 1.0;
    }
    C(0, 0) = 1.0;
    C(1, 3) = 1.0;
    LinearRollout r(A, B, C);
    EXPECT_EQ(r.n_copy_rows(), 4);
    EXPECT_TRUE(r.output_is_selection());
    for (Index T : {1, 5, 9, 300}) {
      RowMatX U(T, m);
      for (Index i = 0; i < T * m; ++i) U.data()[i] = nd(gen);
      VecX z0(N);
      for (Index i = 0; i < N; ++i) z0[i] = nd(gen);
      RowMatX Y(T + 1, p);
      r.simulate(z0.data(), U.data(), T, Y.data());
      VecX z = z0;
      double err = (Y.row(0).transpose() - C * z).norm();
      for (Index k = 0; k < T; ++k) {
        VecX zn(N);
        r.step(z.data(), U.data() + k * m, zn.data());
        VecX ref = A * z + B * U.row(k).transpose();
        err = std::max(err, (zn - ref).norm() / (1.0 + ref.norm()));
        z = ref;
        err = std::max(err, (Y.row(k + 1).transpose() - C * z).norm() / (1.0 + z.norm()));
      }
      EXPECT_LT(err, 1e-12) << "prefix " << prefix << " T " << T;
      EXPECT_LT((r.final_state(z0.data(), U.data(), T) - z).norm(), 1e-10 * (1.0 + z.norm()));
    }
  }
}

// The learned rows' product runs in the per-ISA DenseRows kernel (row blocks of two vectors,
// column segments of z and u, four partial sums): every remainder of rows and columns must give
// the plain product to round-off, including no u columns and a model too big for the rollout's
// stack buffers (2 N + n_dense > 512).
TEST(KoopmanRollout, DenseRowsKernelEqualsProductForEveryBlockRemainder) {
  std::mt19937 gen(11);
  std::normal_distribution<double> nd;
  for (Index rows : {1, 7, 8, 9, 16, 17, 18, 24, 33}) {
    for (Index N : {1, 3, 4, 5, 47}) {
      for (Index m : {0, 1, 10}) {
        MatX Ad(rows, N), Bd(rows, m);
        for (Index i = 0; i < rows * N; ++i) Ad.data()[i] = nd(gen);
        for (Index i = 0; i < rows * m; ++i) Bd.data()[i] = nd(gen);
        VecX z(N), u(std::max<Index>(m, 1));
        for (Index i = 0; i < N; ++i) z[i] = nd(gen);
        for (Index i = 0; i < m; ++i) u[i] = nd(gen);
        const DenseRows d = pack_dense_rows(Ad, Bd);
        EXPECT_EQ(d.ld % 8, 0);
        VecX out = VecX::Constant(rows + 1, 7.0);  // the entry past `rows` must stay untouched
        d.apply(z.data(), u.data(), out.data());
        VecX ref = Ad * z;
        if (m > 0) ref += Bd * u.head(m);
        const double scale = Ad.cwiseAbs().sum() + Bd.cwiseAbs().sum();
        EXPECT_LT((out.head(rows) - ref).cwiseAbs().maxCoeff(), 1e-14 * scale)
            << "rows " << rows << " N " << N << " m " << m << " isa " << dense_rows_isa();
        EXPECT_EQ(out[rows], 7.0);
        // Every kernel this CPU runs gives the product; the FMA kernels give the same bits.
        VecX o512 = out, o2 = out, o0 = out;
        const bool has512 = apply_dense_rows_on("avx512", d, z.data(), u.data(), o512.data());
        const bool has2 = apply_dense_rows_on("avx2", d, z.data(), u.data(), o2.data());
        ASSERT_TRUE(apply_dense_rows_on("baseline", d, z.data(), u.data(), o0.data()));
        EXPECT_LT((o0.head(rows) - ref).cwiseAbs().maxCoeff(), 1e-14 * scale);
        if (has512 && has2) {
          EXPECT_EQ((o512 - o2).cwiseAbs().maxCoeff(), 0.0);
        }
        if (has2) {
          EXPECT_LT((o2.head(rows) - ref).cwiseAbs().maxCoeff(), 1e-14 * scale);
        }
      }
    }
  }
  // A rollout whose buffers do not fit on the stack: N = 300 (2 N + 300 > 512).
  const Index N = 300, m = 3, T = 4;
  MatX A(N, N), B(N, m), C = MatX::Identity(2, N);
  for (Index i = 0; i < N * N; ++i) A.data()[i] = 0.05 * nd(gen);
  for (Index i = 0; i < N * m; ++i) B.data()[i] = nd(gen);
  RowMatX U(T, m);
  for (Index i = 0; i < T * m; ++i) U.data()[i] = nd(gen);
  VecX z0 = VecX::Random(N), z = z0;
  LinearRollout r(A, B, C);
  RowMatX Y(T + 1, 2);
  r.simulate(z0.data(), U.data(), T, Y.data());
  for (Index k = 0; k < T; ++k) z = (A * z + B * U.row(k).transpose()).eval();
  EXPECT_LT((Y.row(T).transpose() - z.head(2)).norm(), 1e-12 * (1.0 + z.norm()));
}
