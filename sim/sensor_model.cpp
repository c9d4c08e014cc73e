#include "sim/sensor_model.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>

namespace cavsim {

double min_detectable_force_N(const std::vector<double>& sensitivity, const ContactDetection& detection) {
  double best = 0;
  for (double s : sensitivity) best = std::max(best, std::abs(s));
  if (!(best > 0)) return std::numeric_limits<double>::infinity();
  return detection.threshold_uL_per_s * detection.response_time_s / best;
}

ErrorBound cramer_rao_bound(const Eigen::MatrixXd& jacobian, const Eigen::VectorXd& volumes, const VolumeNoise& noise) {
  const Eigen::ArrayXd sigma = noise.relative * volumes.array().abs() + noise.floor_uL;
  const Eigen::MatrixXd whitened = (1.0 / sigma).matrix().asDiagonal() * jacobian;
  // Scale the parameters to unit columns first: mm and N columns differ by orders of
  // magnitude, and the singularity test must not depend on the units.
  const Eigen::VectorXd scale = whitened.colwise().norm();
  ErrorBound bound;
  if ((scale.array() <= 0).any()) return bound;
  const Eigen::MatrixXd fisher = (whitened * scale.cwiseInverse().asDiagonal()).transpose() * (whitened * scale.cwiseInverse().asDiagonal());
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(fisher);
  if (eig.info() != Eigen::Success || eig.eigenvalues().minCoeff() < 1e-12 * eig.eigenvalues().maxCoeff()) return bound;
  const Eigen::MatrixXd scaled_cov = eig.eigenvectors() * eig.eigenvalues().cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
  const Eigen::Matrix3d cov = scale.cwiseInverse().asDiagonal() * scaled_cov * scale.cwiseInverse().asDiagonal();
  bound.identifiable = true;
  bound.position_mm = std::sqrt(cov(0, 0) + cov(1, 1));
  bound.force_N = std::sqrt(cov(2, 2));
  return bound;
}

}  // namespace cavsim
