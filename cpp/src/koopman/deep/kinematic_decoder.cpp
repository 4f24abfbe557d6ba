#include "softkoop/koopman/deep/kinematic_decoder.hpp"

#include "softkoop/common/checks.hpp"

namespace softkoop::koopman::deep {

KinematicDecoder::KinematicDecoder(std::shared_ptr<const ForwardKinematics> fk, Index n_blocks,
                                   bool residual, Eigen::VectorXd y_centre,
                                   Eigen::VectorXd y_half_range, Eigen::VectorXd q_centre,
                                   Eigen::VectorXd q_half_range)
    : fk_(std::move(fk)), n_blocks_(n_blocks), residual_(residual), y_centre_(std::move(y_centre)),
      y_half_(std::move(y_half_range)), q_centre_(std::move(q_centre)),
      q_half_(std::move(q_half_range)) {
  require(fk_ != nullptr, "kinematics: missing forward kinematics");
  require(n_blocks_ >= 1, "n_blocks: must be >= 1");
  require(y_centre_.size() == output_rows() && y_half_.size() == output_rows(),
          "y_centre/y_half_range: expected n_blocks * 3 * n_points entries each");
  require(q_centre_.size() == fk_->n_coordinates() && q_half_.size() == fk_->n_coordinates(),
          "q_centre/q_half_range: expected one entry per kinematic coordinate");
  require(
      y_centre_.allFinite() && q_centre_.allFinite() && y_half_.allFinite() && q_half_.allFinite(),
      "kinematic decoder scalers: contain NaN or inf");
  require((y_half_.array() > 0).all() && (q_half_.array() > 0).all(),
          "y_half_range/q_half_range: must be > 0");
}

KinematicDecoder::Index KinematicDecoder::input_rows() const {
  return n_blocks_ * fk_->n_coordinates() + (residual_ ? output_rows() : 0);
}

template <class S>
void KinematicDecoder::forward(const Mat<S>& raw, Mat<S>& Q, Mat<S>& Y) const {
  require(raw.rows() == input_rows(), "raw: rows do not match the kinematic decoder");
  const Index nq = fk_->n_coordinates(), no = fk_->n_outputs(), n = raw.cols();
  Q.resize(n_blocks_ * nq, n);
  Y.resize(output_rows(), n);
  using Arr = Eigen::Array<S, Eigen::Dynamic, 1>;
  const Arr qc = q_centre_.cast<S>().array(), qh = q_half_.cast<S>().array();
  const Arr yc = y_centre_.cast<S>().array(), yih = y_half_.cast<S>().array().inverse();
  for (Index b = 0; b < n_blocks_; ++b)
    Q.middleRows(b * nq, nq) =
        ((raw.middleRows(b * nq, nq).array().colwise() * qh).colwise() + qc).matrix();
  for (Index b = 0; b < n_blocks_; ++b)
    fk_->forward(Q.data() + b * nq, Q.rows(), n, Y.data() + b * no, Y.rows());
  Y = ((Y.array().colwise() - yc).colwise() * yih).matrix();
  if (residual_) Y += raw.bottomRows(output_rows());
}

template <class S>
void KinematicDecoder::backward(const Mat<S>& Q, const Mat<S>& gY, Mat<S>& graw) const {
  const Index nq = fk_->n_coordinates(), no = fk_->n_outputs(), n = gY.cols();
  require(gY.rows() == output_rows() && Q.rows() == n_blocks_ * nq && Q.cols() == n,
          "gradient: shapes do not match the kinematic decoder");
  graw.resize(input_rows(), n);
  const Eigen::Array<S, Eigen::Dynamic, 1> yih = y_half_.cast<S>().array().inverse();
  const Mat<S> gphys = (gY.array().colwise() * yih).matrix();  // ∂L/∂FK(q)
  for (Index b = 0; b < n_blocks_; ++b)
    fk_->backward(Q.data() + b * nq, Q.rows(), n, gphys.data() + b * no, gphys.rows(),
                  graw.data() + b * nq, graw.rows());
  const Eigen::Array<S, Eigen::Dynamic, 1> qh = q_half_.cast<S>().array();
  for (Index b = 0; b < n_blocks_; ++b) graw.middleRows(b * nq, nq).array().colwise() *= qh;
  if (residual_) graw.bottomRows(output_rows()) = gY;
}

template void KinematicDecoder::forward<float>(const Mat<float>&, Mat<float>&, Mat<float>&) const;
template void KinematicDecoder::forward<double>(const Mat<double>&, Mat<double>&,
                                                Mat<double>&) const;
template void KinematicDecoder::backward<float>(const Mat<float>&, const Mat<float>&,
                                                Mat<float>&) const;
template void KinematicDecoder::backward<double>(const Mat<double>&, const Mat<double>&,
                                                 Mat<double>&) const;

}  // namespace softkoop::koopman::deep
