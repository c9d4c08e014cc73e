#pragma once
// Quasi-static finite-strain indentation by a rigid indenter (flat punch, rounded rim or
// sphere; frictionless, Coulomb or bonded) and nonlinear cavity pressure: Newton with
// backtracking line search, adaptive load stepping and a unilateral contact active set.
#include <Eigen/Core>
#include <functional>
#include <memory>
#include <string>

#include "sim/linear_static.hpp"
#include "sim/nonlinear_elasticity.hpp"

namespace cavsim {

// Convergence: the free-DOF residual below residual_tolerance × the norm of the constrained
// DOFs' reactions (N; punch and support, at least 1e-6 of the body's force scale) and the
// last Newton correction (whole, before the line search's cut) below increment_tolerance ×
// the body's size (mm).
struct NewtonSettings {
  double residual_tolerance = 1e-8;
  double increment_tolerance = 1e-9;
  int max_iterations = 25;    // per depth step
  int max_depth_steps = 200;  // load steps per advance of the load, cut-backs included (a press_to by force on a curved indenter has two: its depth pre-press and the force)
  int max_contact_updates = 30;
  // Newton iterations a press may spend in all, over every load step and cut-back (0: no
  // limit). A press near a collapse can iterate on projected tangents for an hour; a sweep
  // gives up on it instead (NumericalError naming the budget).
  int max_total_iterations = 0;
  // Solve the tangent systems after a load step's first by conjugate gradients
  // preconditioned with the last numeric factorisation (same constraint set), to 1e-4 of
  // the right-hand side, before factorising: inexact Newton steps, the same converged
  // state within the tolerances above, fewer factorisations. false: factorise every tangent.
  bool reuse_factorization = true;
  // Optional: one line per load step attempt and per Newton iteration that reaches its line
  // search (the target load, the residual, the line-search step, whether the tangent was
  // factorised), for diagnosing a press that does not converge. An iteration whose tangent
  // does not factorise ends its load step without a line of its own.
  std::function<void(const std::string&)> log;
};

// A rigid axisymmetric indenter: its lower surface lies height_mm(r) above its lowest point
// at radial distance r (mm) from its axis.
struct RigidIndenter {
  enum class Shape { flat, sphere };
  Shape shape = Shape::flat;
  double radius_mm = 0;       // flat: face radius (diameter / 2); sphere: sphere radius
  double edge_radius_mm = 0;  // flat: rim rounding (0: sharp)
  bool bonded = false;        // true: no slip and no separation once touched
  double friction = 0;        // Coulomb coefficient when not bonded (0: frictionless)
  static RigidIndenter flat(double radius_mm, double edge_radius_mm = 0, bool bonded = false, double friction = 0) {
    return {Shape::flat, radius_mm, edge_radius_mm, bonded, friction};
  }
  static RigidIndenter sphere(double radius_mm, bool bonded = false, double friction = 0) { return {Shape::sphere, radius_mm, 0, bonded, friction}; }
  bool sharp() const { return shape == Shape::flat && edge_radius_mm == 0; }
  bool frictionless() const { return !bonded && friction == 0; }
  // Height (mm) of the surface at r <= radius_mm; 0 on a flat face.
  double height_mm(double r_mm) const;
  // A point of the lower surface in the meridian plane: radial distance and height above
  // the lowest point (mm), and the unit normal there pointing into the indenter.
  struct ProfilePoint {
    double rho_mm = 0, zeta_mm = 0;
    double normal_rho = 0, normal_zeta = 1;
  };
  // The surface point nearest to the point at (rho_mm, zeta_mm) of the meridian plane
  // (a flat punch's side wall, the cylinder r = radius_mm, counts above a rounded rim).
  ProfilePoint closest_point(double rho_mm, double zeta_mm) const;
};

// Solves the contact problem of a rigid indenter (frictionless, Coulomb or bonded) pressed along −z with any
// model of `body` (linear, corotational or neo-Hookean). Depth control moves the
// indenter's lowest point to depth_mm below the undeformed touch surface; force control
// finds the depth whose reaction is force_N. The contact set is found: it starts as the
// nodes the undeformed surface overlaps (a sharp flat punch: its footprint) and is
// updated until no contact node pulls on the indenter and no free node penetrates it;
// a frictionless contact node slides along the indenter surface, its reaction normal to
// it (on a curved surface in the frame of its nearest surface point). A flat
// punch's side wall (the cylinder r = a above its rim) holds out the free surface that
// wraps around the rim at large depth, by a stiff frictionless penalty. Coulomb
// friction (friction > 0) is nodal and smoothed: a contact node's slip s in a load step
// (its motion relative to the indenter in the indenter's tangent plane, from where the
// step found it or, touching during the step, from where it touched) costs μ N f0(|s|)
// with N its normal reaction lagged from the last solve and f0 = |s| beyond a small slip ε
// (a cubic below it: sticking is a very stiff elastic hold), so each Newton solve keeps a
// symmetric tangent; ε shrinks from the step's depth increment to 2 % of it, and the
// normal forces and tangent planes are iterated until they settle (1e-6 of the punch force
// over μ). Under a curved indenter the press goes in load steps of at most a twentieth of
// the load (friction depends on the path). Fills
// newton_iterations, residual, depth_steps, contact_area_mm2. Throws NumericalError
// when Newton does not converge after the allowed cut-backs, or when a cavity collapses
// after an accepted load step (its volume nearly vanishes or its deformed wall meets
// itself, sim/self_contact.hpp: self-contact is not modelled).
IndentResult indent_rigid_nonlinear(const NonlinearBody& body, const Vec2& center_mm, const RigidIndenter& indenter, const IndentControl& control,
                                    const NewtonSettings& settings = {});

// Pressure (MPa) inside one cavity with the finite-strain model of `body`, bottom fixed.
// The pressure follows the deformed wall: load p·a(u), load stiffness p·H(u) (see
// cavity_volume_hessian), so Newton works on the potential W(u) − p·V(u), with line search
// and adaptive pressure steps; negative pressures (suction) too. Converged means the
// free-DOF residual below residual_tolerance × ‖p·a(u)‖ (the pressure load on the free
// DOFs at the state the load step starts from) and the increment test of NewtonSettings. Fills
// newton_iterations, load_steps, residual_N. Throws NumericalError when a step cannot be converged however
// short (a limit point: the message names the pressure reached) or a cavity collapses.
PressurizeResult pressurize_nonlinear(const NonlinearBody& body, int cavity, double pressure_MPa, const NewtonSettings& settings = {});

// One press followed along its equilibrium path: moved by depth or force from where it
// stands (each move warm-starts from the last equilibrium, with the adaptive load steps of
// indent_rigid_nonlinear), and asked for its sensitivity there. The nonlinear inverse
// iterates on one path. Keeps a reference to body.
class PressPath {
 public:
  PressPath(const NonlinearBody& body, const Vec2& center_mm, const RigidIndenter& indenter, const NewtonSettings& settings = {});
  ~PressPath();
  PressPath(const PressPath&) = delete;
  PressPath& operator=(const PressPath&) = delete;
  // Moves the press to the depth (mm) or force (N) of control; the result of the state
  // reached (iteration and step counts are totals along the path). Throws as
  // indent_rigid_nonlinear.
  IndentResult press_to(const IndentControl& control);
  // dΔV_c/dF (µL/N per cavity) at the current equilibrium with its contact set held: the
  // tangent's response to a depth increment, over the punch stiffness along it. Throws
  // NumericalError when that tangent is not positive definite (the equilibrium is not
  // stable: a regularised tangent would give another matrix's derivative) or the punch
  // force does not grow with depth.
  Eigen::VectorXd volume_rate_uL_per_N();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// indent_rigid_nonlinear with a sharp frictionless flat punch of radius_mm.
IndentResult indent_flat_punch_nonlinear(const NonlinearBody& body, const Vec2& center_mm, double radius_mm, const IndentControl& control,
                                         const NewtonSettings& settings = {});

}  // namespace cavsim
