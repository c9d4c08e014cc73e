#pragma once
// What an air-flow cavity sensor can resolve: the contact-detection limit and the
// Cramér–Rao bound of contact position and force given the volume noise. Units: µL, N, mm, s.
#include <Eigen/Core>
#include <vector>

#include "layouts/layout.hpp"

namespace cavsim {

// Smallest force step (N) whose flow in the most sensitive cavity reaches the threshold;
// sensitivity_uL_per_N holds dΔV_i/dF per cavity. Infinite when no cavity responds.
double min_detectable_force_N(const std::vector<double>& sensitivity_uL_per_N, const ContactDetection& detection);

struct ErrorBound {
  bool identifiable = false;  // false: the Fisher information is singular (for (x, y, F): fewer than 3 independent readings; for F alone: no responding cavity)
  double position_mm = 0;     // sqrt(var x + var y): RMS distance of an unbiased estimate from the truth
  double force_N = 0;         // standard deviation of an unbiased force estimate
};

// Cramér–Rao bound of (x, y, F) from cavity volumes with independent Gaussian noise.
// jacobian: n_cavities × 3 with columns dΔV/dx, dΔV/dy (µL/mm) and dΔV/dF (µL/N);
// volumes_uL: the readings at that point (for the relative part of the noise).
ErrorBound cramer_rao_bound(const Eigen::MatrixXd& jacobian, const Eigen::VectorXd& volumes_uL, const VolumeNoise& noise);

}  // namespace cavsim
