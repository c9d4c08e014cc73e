#pragma once
// Coulomb friction as a smoothed dissipation potential, after Li et al. (2020), Incremental
// Potential Contact: a slip s (mm, in the contact plane) under a normal force N costs
// μN·f0(|s|), with f0(y) = y for y >= ε and the C¹ cubic −y³/(3ε²) + y²/ε + ε/3 below, so
// that sticking is a very stiff elastic hold of at most ε of creep. Convex in s.
#include <Eigen/Core>

namespace cavsim {

struct SmoothedFriction {
  double value = 0;                                      // N·mm
  Eigen::Vector2d gradient = Eigen::Vector2d::Zero();    // N: the friction force on the body is −gradient
  Eigen::Matrix2d hessian = Eigen::Matrix2d::Zero();     // N/mm, symmetric positive semi-definite
  // N/mm: k of the quadratic k/2 |s|² + c that touches the potential at this slip and lies
  // above it everywhere (f0'(y)/y falls with y): k·I is the Hessian of a descent that
  // lowers the potential at every whole step (iteratively reweighted least squares).
  double majorizer_stiffness = 0;
};

// scale = μN (N), eps = ε (mm, > 0).
inline SmoothedFriction smoothed_friction(const Eigen::Vector2d& slip_mm, double scale, double eps) {
  const double y = slip_mm.norm();
  const bool smooth = y < eps;
  // f0, f1/y with f1 = f0', and f1' (all finite at y = 0).
  const double f0 = smooth ? -y * y * y / (3 * eps * eps) + y * y / eps + eps / 3 : y;
  const double f1_over_y = smooth ? 2 / eps - y / (eps * eps) : 1 / y;
  const double f1_prime = smooth ? 2 / eps - 2 * y / (eps * eps) : 0.0;
  const Eigen::Vector2d dir = y > 0 ? Eigen::Vector2d(slip_mm / y) : Eigen::Vector2d(1, 0);
  const Eigen::Matrix2d along = dir * dir.transpose();
  SmoothedFriction out;
  out.value = scale * f0;
  out.gradient = scale * f1_over_y * slip_mm;
  out.hessian = scale * (f1_prime * along + f1_over_y * (Eigen::Matrix2d::Identity() - along));
  out.majorizer_stiffness = scale * f1_over_y;
  return out;
}

}  // namespace cavsim
