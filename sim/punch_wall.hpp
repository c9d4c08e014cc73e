#pragma once
// The body of a rigid flat punch as a stiff frictionless penalty on one node (used by the
// punch solver of sim/nonlinear_static.cpp for the nodes off the face's contact set): a
// node inside the punch, r < a above the rim, pays k/2 d², d its distance to the nearer of
// the side wall (the cylinder r = a) and the rim's plane, so that the penalty and its force
// vanish wherever a node enters (through the plane or the wall; where the nearer boundary
// changes, the value is continuous and the force turns). Under a sharp punch the rim's
// plane is the face; under a rounded rim, the top of the rounding, below which the curved
// contact takes over.
#include <Eigen/Core>

namespace cavsim {

struct PunchWallPenalty {
  double value = 0;                                    // N·mm
  Eigen::Vector3d gradient = Eigen::Vector3d::Zero();  // N: the punch's force on the node is −gradient
  // N/mm, positive semi-definite: k n nᵀ with n the direction of d. Along the wall the
  // exact Hessian has one more part, −k (a − r)/r (I − n nᵀ) in the horizontal plane:
  // negative and, for a node caught deep inside, large enough to make a tangent
  // indefinite; at equilibrium it is the wall force over r. It is left out.
  Eigen::Matrix3d hessian = Eigen::Matrix3d::Zero();
};

// x_mm: the node's position; axis_mm: the punch axis (x, y); radius_mm: a; rim_z_mm: the
// height of the rim, the face's for a sharp punch; k_N_per_mm: the penalty stiffness.
inline PunchWallPenalty punch_wall_penalty(const Eigen::Vector3d& x_mm, const Eigen::Vector2d& axis_mm, double radius_mm, double rim_z_mm,
                                           double k_N_per_mm) {
  PunchWallPenalty out;
  const Eigen::Vector2d radial = x_mm.head<2>() - axis_mm;
  const double r = radial.norm(), inside_wall = radius_mm - r, above_rim = x_mm[2] - rim_z_mm;
  if (above_rim <= 0 || inside_wall <= 0) return out;
  if (above_rim < inside_wall) {
    out.value = k_N_per_mm / 2 * above_rim * above_rim;
    out.gradient[2] = k_N_per_mm * above_rim;
    out.hessian(2, 2) = k_N_per_mm;
    return out;
  }
  if (r <= 0) return out;  // on the axis, a punch radius or more above the rim: no wall direction
  const Eigen::Vector3d n(radial[0] / r, radial[1] / r, 0);
  out.value = k_N_per_mm / 2 * inside_wall * inside_wall;
  out.gradient = -k_N_per_mm * inside_wall * n;
  out.hessian = k_N_per_mm * n * n.transpose();
  return out;
}

}  // namespace cavsim
