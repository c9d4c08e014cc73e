#pragma once
// Quasi-static finite-strain indentation by a rigid frictionless flat punch: Newton with
// backtracking line search, adaptive depth stepping and a unilateral contact active set.
#include <Eigen/Core>

#include "sim/linear_static.hpp"
#include "sim/nonlinear_elasticity.hpp"

namespace cavsim {

// Convergence: the free-DOF residual below residual_tolerance × the punch reaction (N) and
// the last increment below increment_tolerance × the body's size (mm).
struct NewtonSettings {
  double residual_tolerance = 1e-8;
  double increment_tolerance = 1e-9;
  int max_iterations = 25;    // per depth step
  int max_depth_steps = 200;  // in all, including cut-backs
  int max_contact_updates = 30;
};

// Solves the punch problem with the finite-strain model of `body` (corotational or
// neo-Hookean). Depth control presses the punch face to depth_mm below the undeformed
// touch surface; force control finds the depth whose reaction is force_N. The contact set
// starts as the footprint and is updated until no contact node pulls on the punch and no
// free node penetrates it. Fills newton_iterations, residual, depth_steps. Throws
// NumericalError when Newton does not converge after the allowed cut-backs, or when a
// cavity collapses (self-contact is not modelled).
IndentResult indent_flat_punch_nonlinear(const NonlinearBody& body, const Vec2& center_mm, double radius_mm, const IndentControl& control,
                                         const NewtonSettings& settings = {});

}  // namespace cavsim
