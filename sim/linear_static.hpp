#pragma once
// Linear static analyses on a meshed layout: cavity pressure and a rigid frictionless flat
// punch (depth- or force-controlled). Units: mm, N, MPa; volumes in mm³ = µL.
#include <Eigen/Core>
#include <vector>

#include "layouts/layout.hpp"
#include "mesher/tet_mesh.hpp"
#include "sim/elasticity.hpp"
#include "sim/sparse_solver.hpp"

namespace cavsim {

// The assembled linear model of one mesh and material.
struct LinearBody {
  const TetMesh* mesh = nullptr;
  Material material;
  Volumetric volumetric = Volumetric::mean;
  SparseMatrix stiffness;                          // 3n × 3n, N/mm
  std::vector<Eigen::VectorXd> cavity_gradients;   // per cavity: a_c (3n), ΔV_c = a_c·u
};
LinearBody make_linear_body(const TetMesh& mesh, const Material& material, Volumetric volumetric);

// K restricted to the free DOFs and factorised once; solves any number of load cases with
// the same constrained DOF set. Keeps the invariant "factor matches the DOF split".
class ConstrainedSystem {
 public:
  // constrained_dofs: DOF indices whose displacement is prescribed (any order, unique).
  // condensed_dofs (free DOFs, optional): eliminated last, so that condensed_compliance() is
  // available after the one factorisation.
  ConstrainedSystem(const SparseMatrix& stiffness, const std::vector<int>& constrained_dofs, const std::vector<int>& condensed_dofs = {});
  ConstrainedSystem(SparseMatrix&&, const std::vector<int>&, const std::vector<int>& = {}) = delete;  // keeps a reference to K
  // Displacements u (3n × k) for loads f (3n × k, N) and prescribed values taken from the
  // constrained rows of u_prescribed (3n × k, mm; other rows ignored).
  Eigen::MatrixXd solve(const Eigen::MatrixXd& f_N, const Eigen::MatrixXd& u_prescribed_mm) const;
  // Compliance of the free system on condensed_dofs (m × m, mm/N, in their order): the
  // displacement of one of them under a unit force on another, all other free DOFs unloaded.
  Eigen::MatrixXd condensed_compliance() const { return solver_.trailing_inverse(); }
  double factorization_seconds() const { return factor_seconds_; }

  // Extreme eigenvalues (N/mm) of the free system by power iteration on K_ff and inverse
  // iteration with the factor (each `iterations` steps, seeded start): the spectral
  // condition number λmax/λmin that the solver faces.
  struct Spectrum {
    double lambda_min = 0, lambda_max = 0;
    double condition() const { return lambda_max / lambda_min; }
  };
  Spectrum spectrum(int iterations = 100) const;

 private:
  const SparseMatrix* stiffness_;
  std::vector<int> free_index_;  // 3n: index among free DOFs, or -1 when constrained
  std::vector<int> free_dofs_;
  SparseSpdSolver solver_;
  double factor_seconds_ = 0;
};

// DOFs of the fixed bottom face (all three components).
std::vector<int> bottom_dofs(const TetMesh& mesh);

// Touch-surface nodes within radius_mm (plus a round-off tolerance) of center in the xy-plane.
std::vector<int> nodes_under_punch(const TetMesh& mesh, const Vec2& center_mm, double radius_mm);

// Area (mm²) of the touch-surface triangles whose corners are all in contact_nodes.
double contact_area_mm2(const TetMesh& mesh, const std::vector<int>& contact_nodes);

// Volume changes (µL) of every cavity for displacement u (3n).
std::vector<double> cavity_volume_changes(const LinearBody& body, const Eigen::VectorXd& u_mm);

struct PressurizeResult {
  std::vector<double> volume_change_uL;  // per cavity
  Eigen::VectorXd displacement_mm;       // 3n
  int newton_iterations = 0;             // nonlinear models; 0 for the linear one
  int factorizations = 0;                // nonlinear models: numeric factorisations of tangents
  int load_steps = 0;                    // nonlinear models: accepted pressure increments
  double residual_N = 0;                 // nonlinear models: norm of the out-of-balance force on free DOFs; 0 (not computed) for the linear one
  int folded_elements = 0;               // presses through the contact solver (any model): elements with J <= 0 at a node (NonlinearBody::folded_elements); 0 (not computed) on the linear fast path
};
// Pressure (MPa; 1 kPa = 1e-3 MPa) inside one cavity, bottom fixed.
PressurizeResult pressurize(const LinearBody& body, int cavity, double pressure_MPa);

// How an indentation is driven: the punch face moves down by depth_mm, or presses with force_N.
struct IndentControl {
  enum class Kind { depth, force };
  Kind kind = Kind::depth;
  double value = 0;  // mm or N, >= 0
};
// Load steps of a nonlinear press that ended on a contact set held because it cycled
// (the release and penetration rules had no common fixed point there), and what the rule
// would still change in those sets: the deepest free node inside the indenter (mm) and the
// most contact nodes it would release (under tension, or slid past a sharp rim).
struct HeldContact {
  int load_steps = 0;
  double max_penetration_mm = 0;
  int max_nodes_to_release = 0;
};
struct IndentResult {
  double depth_mm = 0;
  double force_N = 0;                    // positive when pressing
  std::vector<double> volume_change_uL;  // per cavity, negative when a cavity shrinks
  double contact_area_mm2 = 0;           // punch face area over the body
  int contact_nodes = 0;
  Eigen::VectorXd displacement_mm;       // 3n
  int newton_iterations = 0;             // nonlinear models; 0 for the linear one
  int factorizations = 0;                // nonlinear models: numeric factorisations of tangents
  int depth_steps = 0;                   // nonlinear models: accepted depth increments
  double residual_N = 0;                 // nonlinear models: norm of the out-of-balance force on free DOFs; 0 (not computed) for the linear one
  int folded_elements = 0;               // presses through the contact solver (any model): elements with J <= 0 at a node (NonlinearBody::folded_elements); 0 (not computed) on the linear fast path
  HeldContact held_contact;              // contact solves (nonlinear models, curved or frictional indenters): held cycling sets, totals along the path
};
// Rigid frictionless flat punch of radius_mm centred at center_mm on the touch surface
// (linear model: the contact set is the footprint, the surface under it moves down by
// the depth, tangential motion is free), bottom fixed. Refactorises K: one solve per call.
IndentResult indent_flat_punch(const LinearBody& body, const Vec2& center_mm, double radius_mm, const IndentControl& control);
// A linear press to `control`, scaled from the press `unit` to a depth of 1 mm (its force
// N/mm, displacement and volume changes per mm): the depth and everything with it scale.
IndentResult scaled_linear_press(const IndentResult& unit, const IndentControl& control);

// The same punch coupled to the surface in the weak sense over its exact disk
// (sim/footprint_coupling.hpp), for meshes that do not follow the rim: one factorisation
// and one solve per surface node under the punch. The reference for TouchCompliance.
IndentResult indent_flat_punch_weak(const LinearBody& body, const Vec2& center_mm, double radius_mm, const IndentControl& control);

}  // namespace cavsim
