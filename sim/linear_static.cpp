#include "sim/linear_static.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>

#include "layouts/errors.hpp"
#include "layouts/messages.hpp"
#include "sim/cavity_volume.hpp"
#include "sim/footprint_coupling.hpp"

namespace cavsim {

LinearBody make_linear_body(const TetMesh& mesh, const Material& material, Volumetric volumetric) {
  LinearBody body;
  body.mesh = &mesh;
  body.material = material;
  body.volumetric = volumetric;
  // Swapped in: Eigen 3.4's sparse assignment from a returned matrix copies it (82 MB on the pad).
  SparseMatrix stiffness = assemble_stiffness(mesh, material, volumetric);
  body.stiffness.swap(stiffness);
  for (const SurfacePatch& wall : mesh.cavities) body.cavity_gradients.push_back(cavity_volume_gradient(mesh, wall));
  return body;
}

ConstrainedSystem::ConstrainedSystem(const SparseMatrix& k, const std::vector<int>& constrained, const std::vector<int>& condensed)
    : stiffness_(&k) {
  const int n = static_cast<int>(k.rows());
  free_index_.assign(n, 0);
  for (int dof : constrained) free_index_[dof] = -1;
  for (int dof = 0; dof < n; ++dof)
    if (free_index_[dof] >= 0) {
      free_index_[dof] = static_cast<int>(free_dofs_.size());
      free_dofs_.push_back(dof);
    }
  // free_index_ is increasing: each column of K_ff keeps K's row order.
  const SparseMatrix reduced = lower_triangle(k, free_index_);
  std::vector<int> node_of_free(free_dofs_.size());
  for (size_t f = 0; f < free_dofs_.size(); ++f) node_of_free[f] = free_dofs_[f] / 3;
  const auto start = std::chrono::steady_clock::now();
  std::vector<int> condensed_free;
  for (int dof : condensed) {
    if (free_index_[dof] < 0) throw std::logic_error("solver: a condensed DOF is also constrained");
    condensed_free.push_back(free_index_[dof]);
  }
  solver_.analyze_pattern(reduced, node_of_free, condensed_free);
  solver_.factorize(reduced);
  factor_seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

Eigen::MatrixXd ConstrainedSystem::solve(const Eigen::MatrixXd& f, const Eigen::MatrixXd& u_prescribed) const {
  const SparseMatrix& k = *stiffness_;
  const int n = static_cast<int>(k.rows()), cases = static_cast<int>(f.cols());
  Eigen::MatrixXd rhs(free_dofs_.size(), cases);
  for (size_t i = 0; i < free_dofs_.size(); ++i) rhs.row(i) = f.row(free_dofs_[i]);
  Eigen::MatrixXd u = Eigen::MatrixXd::Zero(n, cases);
  // Move the prescribed displacements to the right-hand side: rhs -= K_fc u_c.
  for (int col = 0; col < n; ++col) {
    if (free_index_[col] >= 0 || u_prescribed.row(col).isZero(0)) continue;
    u.row(col) = u_prescribed.row(col);
    for (SparseMatrix::InnerIterator it(k, col); it; ++it)
      if (free_index_[it.row()] >= 0) rhs.row(free_index_[it.row()]) -= it.value() * u_prescribed.row(col);
  }
  const Eigen::MatrixXd free_u = solver_.solve(rhs);
  for (size_t i = 0; i < free_dofs_.size(); ++i) u.row(free_dofs_[i]) = free_u.row(i);
  return u;
}

ConstrainedSystem::Spectrum ConstrainedSystem::spectrum(int iterations) const {
  const SparseMatrix& k = *stiffness_;
  const int n = static_cast<int>(k.rows()), n_free = static_cast<int>(free_dofs_.size());
  const auto multiply = [&](const Eigen::VectorXd& x) {
    Eigen::VectorXd full = Eigen::VectorXd::Zero(n);
    for (int i = 0; i < n_free; ++i) full[free_dofs_[i]] = x[i];
    const Eigen::VectorXd y = k * full;
    Eigen::VectorXd out(n_free);
    for (int i = 0; i < n_free; ++i) out[i] = y[free_dofs_[i]];
    return out;
  };
  // A fixed pseudo-random start (reproducible) that is not orthogonal to any mode in practice.
  Eigen::VectorXd start(n_free);
  for (int i = 0; i < n_free; ++i) start[i] = std::sin(1.0 + 12.9898 * i) + 0.5;
  Spectrum s;
  Eigen::VectorXd x = start.normalized();
  for (int it = 0; it < iterations; ++it) {
    const Eigen::VectorXd y = multiply(x);
    s.lambda_max = x.dot(y);
    x = y.normalized();
  }
  x = start.normalized();
  for (int it = 0; it < iterations; ++it) x = solver_.solve(x).normalized();
  s.lambda_min = x.dot(multiply(x));  // Rayleigh quotient: its error is quadratic in the vector's
  return s;
}

std::vector<int> bottom_dofs(const TetMesh& mesh) {
  std::vector<int> dofs;
  for (int node : mesh.bottom_nodes)
    for (int i = 0; i < 3; ++i) dofs.push_back(3 * node + i);
  return dofs;
}

std::vector<int> nodes_under_punch(const TetMesh& mesh, const Vec2& c, double radius) {
  // Nodes on an imprinted rim sit on the circle up to gmsh's geometric tolerance.
  const double limit = radius * (1 + 1e-7);
  std::vector<int> nodes(mesh.touch_surface.triangles.data(), mesh.touch_surface.triangles.data() + mesh.touch_surface.triangles.size());
  std::sort(nodes.begin(), nodes.end());
  nodes.erase(std::unique(nodes.begin(), nodes.end()), nodes.end());
  nodes.erase(std::remove_if(nodes.begin(), nodes.end(),
                             [&](int v) { return std::hypot(mesh.nodes_mm(0, v) - c[0], mesh.nodes_mm(1, v) - c[1]) > limit; }),
              nodes.end());
  return nodes;
}

std::vector<double> cavity_volume_changes(const LinearBody& body, const Eigen::VectorXd& u) {
  std::vector<double> dv;
  for (const Eigen::VectorXd& a : body.cavity_gradients) dv.push_back(a.dot(u));
  return dv;
}

PressurizeResult pressurize(const LinearBody& body, int cavity, double pressure_MPa) {
  const ConstrainedSystem system(body.stiffness, bottom_dofs(*body.mesh));
  const Eigen::VectorXd f = pressure_MPa * body.cavity_gradients.at(cavity);
  PressurizeResult result;
  result.displacement_mm = system.solve(f, Eigen::VectorXd::Zero(f.size()));
  result.volume_change_uL = cavity_volume_changes(body, result.displacement_mm);
  return result;
}

double contact_area_mm2(const TetMesh& mesh, const std::vector<int>& contact_nodes) {
  std::vector<bool> in_contact(mesh.node_count(), false);
  for (int v : contact_nodes) in_contact[v] = true;
  double area = 0;
  const auto& tris = mesh.touch_surface.triangles;
  for (int t = 0; t < tris.cols(); ++t) {
    if (!in_contact[tris(0, t)] || !in_contact[tris(1, t)] || !in_contact[tris(2, t)]) continue;
    const Eigen::Vector3d a = mesh.nodes_mm.col(tris(0, t)), b = mesh.nodes_mm.col(tris(1, t)), c = mesh.nodes_mm.col(tris(2, t));
    area += 0.5 * (b - a).cross(c - a).norm();
  }
  return area;
}

IndentResult indent_flat_punch(const LinearBody& body, const Vec2& center, double radius, const IndentControl& control) {
  const TetMesh& mesh = *body.mesh;
  const std::vector<int> contact = nodes_under_punch(mesh, center, radius);
  if (contact.empty()) throw InputError("indent: no touch-surface node lies under the punch");
  std::vector<int> constrained = bottom_dofs(mesh);
  std::vector<bool> is_bottom(mesh.node_count(), false);
  for (int v : mesh.bottom_nodes) is_bottom[v] = true;
  Eigen::VectorXd unit_depth = Eigen::VectorXd::Zero(3 * mesh.node_count());
  for (int v : contact) {
    if (is_bottom[v]) continue;
    constrained.push_back(3 * v + 2);
    unit_depth[3 * v + 2] = -1;
  }
  const ConstrainedSystem system(body.stiffness, constrained);
  const Eigen::VectorXd u1 = system.solve(Eigen::VectorXd::Zero(unit_depth.size()), unit_depth);
  // Reaction of the punch on the body per unit depth: the z-rows of K u at the contact nodes.
  const Eigen::VectorXd ku = body.stiffness * u1;
  double force_per_mm = 0;
  for (int v : contact) force_per_mm -= ku[3 * v + 2];
  if (!(force_per_mm > 0)) throw NumericalError("indent: the punch stiffness is not positive (" + format_number(force_per_mm) + " N/mm)");
  IndentResult unit;
  unit.depth_mm = 1;
  unit.force_N = force_per_mm;
  unit.displacement_mm = u1;
  unit.volume_change_uL = cavity_volume_changes(body, u1);
  unit.contact_nodes = static_cast<int>(contact.size());
  unit.contact_area_mm2 = contact_area_mm2(mesh, contact);
  return scaled_linear_press(unit, control);
}

IndentResult scaled_linear_press(const IndentResult& unit, const IndentControl& control) {
  const double depth = control.kind == IndentControl::Kind::depth ? control.value : control.value / unit.force_N;
  IndentResult result = unit;
  result.depth_mm = depth;
  result.force_N = depth * unit.force_N;
  result.displacement_mm = depth * unit.displacement_mm;
  for (double& v : result.volume_change_uL) v *= depth;
  return result;
}

IndentResult indent_flat_punch_weak(const LinearBody& body, const Vec2& center, double radius, const IndentControl& control) {
  const TetMesh& mesh = *body.mesh;
  const FootprintCoupling coupling = footprint_coupling(mesh, center, radius);
  if (coupling.multiplier_nodes.empty()) throw InputError("indent: the punch does not touch the body");
  const ConstrainedSystem system(body.stiffness, bottom_dofs(mesh));
  const int n_dofs = static_cast<int>(body.stiffness.rows()), c = static_cast<int>(coupling.surface_nodes.size());
  Eigen::MatrixXd unit_forces = Eigen::MatrixXd::Zero(n_dofs, c);
  for (int j = 0; j < c; ++j) unit_forces(3 * coupling.surface_nodes[j] + 2, j) = 1;
  const Eigen::MatrixXd responses = system.solve(unit_forces, Eigen::MatrixXd::Zero(n_dofs, c));
  Eigen::MatrixXd compliance(c, c);
  for (int i = 0; i < c; ++i) compliance.row(i) = responses.row(3 * coupling.surface_nodes[i] + 2);
  const Eigen::VectorXd forces = weak_punch_forces(coupling, compliance);
  const double force_per_mm = -forces.sum();
  if (!(force_per_mm > 0)) throw NumericalError("indent: the punch stiffness is not positive (" + format_number(force_per_mm) + " N/mm)");
  IndentResult result;
  result.depth_mm = control.kind == IndentControl::Kind::depth ? control.value : control.value / force_per_mm;
  result.force_N = result.depth_mm * force_per_mm;
  result.displacement_mm = result.depth_mm * (responses * forces);
  result.volume_change_uL = cavity_volume_changes(body, result.displacement_mm);
  result.contact_nodes = c;
  result.contact_area_mm2 = coupling.area_mm2;
  return result;
}

}  // namespace cavsim
