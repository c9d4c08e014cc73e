// The sensing figures of merit against closed forms and a Monte-Carlo estimator.
#include <catch2/catch.hpp>
#include <Eigen/QR>
#include <random>

#include "sim/sensor_model.hpp"

using namespace cavsim;

TEST_CASE("Cramér–Rao bound: decoupled readings give the closed form") {
  // Cavity 1 sees only x, cavity 2 only y, cavity 3 only F: each variance is (sigma/slope)².
  Eigen::MatrixXd j = Eigen::MatrixXd::Zero(3, 3);
  j(0, 0) = 2.0, j(1, 1) = -0.5, j(2, 2) = 4.0;
  const Eigen::Vector3d volumes(-10, -20, -40);
  const VolumeNoise noise{0.01, 0.1};
  const double sx = 0.01 * 10 + 0.1, sy = 0.01 * 20 + 0.1, sf = 0.01 * 40 + 0.1;
  const ErrorBound b = cramer_rao_bound(j, volumes, noise);
  REQUIRE(b.identifiable);
  CHECK(b.position_mm == Approx(std::hypot(sx / 2.0, sy / 0.5)).epsilon(1e-12));
  CHECK(b.force_N == Approx(sf / 4.0).epsilon(1e-12));
}

TEST_CASE("Cramér–Rao bound: the weighted least-squares estimator attains it") {
  // For a linear Gaussian model the weighted least-squares estimate is efficient: its
  // sample covariance over many noisy readings approaches the bound.
  Eigen::MatrixXd j(4, 3);
  j << 1.0, 0.2, 3.0, -0.4, 1.1, 2.5, 0.3, -0.9, 2.0, -0.8, -0.5, 1.0;
  const Eigen::Vector4d volumes(-30, -25, -20, -10);
  const VolumeNoise noise{0.005, 0.05};
  const ErrorBound b = cramer_rao_bound(j, volumes, noise);
  REQUIRE(b.identifiable);
  const Eigen::Array4d sigma = noise.relative * volumes.array().abs() + noise.floor_uL;
  const Eigen::MatrixXd weighted = sigma.inverse().matrix().asDiagonal() * j;
  const auto qr = weighted.colPivHouseholderQr();
  std::mt19937 random(7);
  std::normal_distribution<double> gauss;
  const int samples = 40000;
  double sum_pos2 = 0, sum_f2 = 0;
  for (int s = 0; s < samples; ++s) {
    Eigen::Vector4d e;
    for (int i = 0; i < 4; ++i) e[i] = gauss(random);  // whitened noise
    const Eigen::Vector3d error = qr.solve(e);
    sum_pos2 += error[0] * error[0] + error[1] * error[1];
    sum_f2 += error[2] * error[2];
  }
  CHECK(std::sqrt(sum_pos2 / samples) == Approx(b.position_mm).epsilon(0.02));
  CHECK(std::sqrt(sum_f2 / samples) == Approx(b.force_N).epsilon(0.02));
}

TEST_CASE("Cramér–Rao bound: too few independent readings are not identifiable") {
  Eigen::MatrixXd j(2, 3);
  j << 1, 2, 3, 2, 4, 6.000000001;
  CHECK_FALSE(cramer_rao_bound(j, Eigen::Vector2d(-1, -2), VolumeNoise{}).identifiable);
  Eigen::MatrixXd one(1, 3);
  one << 1, 0.5, 2;
  CHECK_FALSE(cramer_rao_bound(one, Eigen::VectorXd::Constant(1, -1.0), VolumeNoise{}).identifiable);
}

TEST_CASE("minimum detectable force: the step whose flow reaches the threshold") {
  const ContactDetection detection{5.0, 0.08};
  const double f = min_detectable_force_N({-2.0, -11.0, 0.5}, detection);
  // A step of f newtons changes the most sensitive cavity by 11 f µL over 0.08 s.
  CHECK(11.0 * f / 0.08 == Approx(5.0).epsilon(1e-12));
  CHECK(std::isinf(min_detectable_force_N({0.0, 0.0}, detection)));
}
