#pragma once
// What an air-flow cavity sensor can resolve: the contact-detection limit and the
// Cramér–Rao bound of contact position and force given the volume noise. Units: µL, N, mm, s.
#include <Eigen/Core>
#include <vector>

namespace cavsim {

// Contact detection by a flow threshold (paper Sec. III-C). A bench step delivers its volume
// change over the sensor's response time, so the peak flow of a force step ΔF is about
// |dΔV/dF|·ΔF / response_time_s.
struct ContactDetection {
  double threshold_uL_per_s = 5.0;              // paper: contact threshold
  double response_time_s = 0.05 + 5.0 / 230.0;  // paper: ~0.05 s thermal lag + 5-frame mean filter at 230 FPS
};

// Volume noise of one cavity reading: sigma = relative·|ΔV| + floor_uL.
struct VolumeNoise {
  double relative = 0.005;  // paper Table I: repeatability 0.3-0.5 % of the reading
  double floor_uL = 0.05;   // ASSUMPTION: offset drift (2.5 µL/s, paper Sec. III-C) over a short hold
};

// Smallest force step (N) whose flow in the most sensitive cavity reaches the threshold;
// sensitivity_uL_per_N holds dΔV_i/dF per cavity. Infinite when no cavity responds.
double min_detectable_force_N(const std::vector<double>& sensitivity_uL_per_N, const ContactDetection& detection);

struct ErrorBound {
  bool identifiable = false;  // false: the Fisher information is singular (fewer than 3 independent readings)
  double position_mm = 0;     // sqrt(var x + var y): RMS distance of an unbiased estimate from the truth
  double force_N = 0;         // standard deviation of an unbiased force estimate
};

// Cramér–Rao bound of (x, y, F) from cavity volumes with independent Gaussian noise.
// jacobian: n_cavities × 3 with columns dΔV/dx, dΔV/dy (µL/mm) and dΔV/dF (µL/N);
// volumes_uL: the readings at that point (for the relative part of the noise).
ErrorBound cramer_rao_bound(const Eigen::MatrixXd& jacobian, const Eigen::VectorXd& volumes_uL, const VolumeNoise& noise);

}  // namespace cavsim
