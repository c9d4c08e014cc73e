#pragma once
// The linear body condensed onto the normal (z) DOFs of its touch surface: the fast path
// for many rigid flat-punch indentations on one mesh. One factorisation with the touch
// DOFs ordered last yields their Schur complement; its inverse (the surface compliance)
// and one adjoint solve per cavity (Maxwell–Betti) turn every further indentation into a
// small dense problem over the nodes under the punch. Units: mm, N, µL.
#include <Eigen/Core>
#include <vector>

#include "sim/linear_static.hpp"

namespace cavsim {

// The response of one flat-punch position per mm of depth (the linear model scales with it).
// The punch face is coupled to the surface in the weak sense over its exact disk
// (sim/footprint_coupling.hpp), so the mesh need not follow the rim.
struct PunchResponse {
  Vec2 center_mm{0, 0};
  std::vector<int> contact_nodes;              // mesh nodes whose shape functions overlap the punch disk
  Eigen::VectorXd contact_force_N_per_mm;      // per contact node: z force of the punch on the body (< 0 presses)
  double force_N_per_mm = 0;                   // total pressing force per mm of depth (> 0)
  std::vector<double> volume_change_uL_per_mm; // per cavity
  double contact_area_mm2 = 0;                 // punch disk area on the touch surface
};

// Keeps the invariant "compliance, volume sensitivities and factor belong to one body".
class TouchCompliance {
 public:
  // touch_nodes: mesh nodes of the touch surface whose z DOF is condensed (not on the fixed
  // bottom). Every punch later evaluated must fall on these nodes only.
  // The body (and its mesh) must outlive this object: it keeps a pointer to them.
  TouchCompliance(const LinearBody& body, std::vector<int> touch_nodes);
  TouchCompliance(LinearBody&&, std::vector<int>) = delete;  // keeps a reference to the body

  // Unit-depth response of a flat punch of radius_mm centred at center_mm; throws
  // InputError when the punch does not touch the body, std::logic_error when it reaches
  // nodes that were not condensed, NumericalError when the contact stiffness is not positive.
  PunchResponse flat_punch(const Vec2& center_mm, double radius_mm) const;
  // The indentation of `response` driven by depth or force (as indent_flat_punch_weak),
  // without a solve unless with_displacement asks for the full field (one solve).
  IndentResult indent(const PunchResponse& response, const IndentControl& control, bool with_displacement) const;
  // Displacement field (3n, mm) of `response` pressed to depth_mm: one solve.
  Eigen::VectorXd displacement_mm(const PunchResponse& response, double depth_mm) const;

  // The same body with Young's modulus E (MPa) instead of the current one, without a new
  // factorisation: linear elasticity scales every compliance and volume change as 1/E. The
  // punch responses and displacements that follow are scaled from the factorised body's,
  // so they do not depend on the moduli set before (a PunchResponse made before the call
  // belongs to the old modulus).
  void set_youngs_modulus(double youngs_modulus_MPa);
  double youngs_modulus_MPa() const { return youngs_modulus_MPa_; }

  // Mesh node of each condensed index 0..m−1 (the order of the matrices below).
  const std::vector<int>& nodes() const { return nodes_; }
  // Of the factorised body (its own Young's modulus, whatever set_youngs_modulus set):
  // u_z (mm) of condensed node i under a unit +z force (N) at condensed node j; m × m.
  const Eigen::MatrixXd& compliance_mm_per_N() const { return compliance_; }
  // Volume change of cavity c (µL) per unit +z force (N) at condensed node j; n_cavities × m.
  const Eigen::MatrixXd& volume_per_force_uL_per_N() const { return volume_per_force_; }
  double factorization_seconds() const { return system_.factorization_seconds(); }
  double condensation_seconds() const { return condensation_seconds_; }

 private:
  const LinearBody* body_;
  std::vector<int> nodes_;
  std::vector<int> local_of_node_;  // mesh node -> index in nodes_, or -1
  ConstrainedSystem system_;
  Eigen::MatrixXd compliance_;
  Eigen::MatrixXd volume_per_force_;
  double condensation_seconds_ = 0;
  double youngs_modulus_MPa_ = 0;
  double solve_scale_ = 1;  // E of the factorised body / youngs_modulus_MPa_
};

// Nodes (not on the bottom) of the touch-surface triangles that overlap the box
// [origin - margin, origin + size + margin] in xy: every node a punch of radius margin
// centred anywhere in the box can couple to.
std::vector<int> touch_nodes_in_region(const TetMesh& mesh, const Vec2& origin_mm, const Vec2& size_mm, double margin_mm);

}  // namespace cavsim
