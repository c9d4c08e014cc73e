#include "sim/touch_compliance.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>

#include "layouts/errors.hpp"
#include "layouts/messages.hpp"
#include "sim/footprint_coupling.hpp"

namespace cavsim {

namespace {
std::vector<int> z_dofs(const std::vector<int>& nodes) {
  std::vector<int> dofs;
  for (int v : nodes) dofs.push_back(3 * v + 2);
  return dofs;
}
}  // namespace

std::vector<int> touch_nodes_in_region(const TetMesh& mesh, const Vec2& origin, const Vec2& size, double margin) {
  std::vector<char> take(mesh.node_count(), 0);
  const auto& tris = mesh.touch_surface.triangles;
  for (int t = 0; t < tris.cols(); ++t) {
    bool overlaps = true;
    for (int k = 0; k < 2; ++k) {
      double lo = 1e300, hi = -1e300;
      for (int c = 0; c < 3; ++c) lo = std::min(lo, mesh.nodes_mm(k, tris(c, t))), hi = std::max(hi, mesh.nodes_mm(k, tris(c, t)));
      overlaps = overlaps && hi >= origin[k] - margin && lo <= origin[k] + size[k] + margin;
    }
    if (overlaps)
      for (int c = 0; c < tris.rows(); ++c) take[tris(c, t)] = 1;
  }
  for (int v : mesh.bottom_nodes) take[v] = 0;
  std::vector<int> nodes;
  for (int v = 0; v < mesh.node_count(); ++v)
    if (take[v]) nodes.push_back(v);
  return nodes;
}

TouchCompliance::TouchCompliance(const LinearBody& body, std::vector<int> touch_nodes)
    : body_(&body),
      nodes_(std::move(touch_nodes)),
      local_of_node_(body.mesh->node_count(), -1),
      system_(body.stiffness, bottom_dofs(*body.mesh), z_dofs(nodes_)),
      youngs_modulus_MPa_(body.material.youngs_modulus_MPa) {
  for (size_t j = 0; j < nodes_.size(); ++j) local_of_node_[nodes_[j]] = static_cast<int>(j);
  const auto start = std::chrono::steady_clock::now();
  compliance_ = system_.condensed_compliance();
  // Maxwell–Betti: ΔV_c = a_c·u = (K⁻¹a_c)·f, so the adjoint field of cavity c read at the
  // condensed DOFs is the volume change per unit force there.
  const int n_dofs = static_cast<int>(body.stiffness.rows()), n_cav = static_cast<int>(body.cavity_gradients.size());
  Eigen::MatrixXd gradients(n_dofs, n_cav);
  for (int c = 0; c < n_cav; ++c) gradients.col(c) = body.cavity_gradients[c];
  const Eigen::MatrixXd adjoint = system_.solve(gradients, Eigen::MatrixXd::Zero(n_dofs, n_cav));
  volume_per_force_.resize(n_cav, nodes_.size());
  for (size_t j = 0; j < nodes_.size(); ++j) volume_per_force_.col(j) = adjoint.row(3 * nodes_[j] + 2).transpose();
  condensation_seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

PunchResponse TouchCompliance::flat_punch(const Vec2& center, double radius) const {
  PunchResponse r;
  r.center_mm = center;
  const FootprintCoupling coupling = footprint_coupling(*body_->mesh, center, radius);
  if (coupling.multiplier_nodes.empty()) throw InputError("indent: the punch does not touch the body");
  r.contact_nodes = coupling.surface_nodes;
  const int c = static_cast<int>(r.contact_nodes.size());
  std::vector<int> local(c);
  for (int i = 0; i < c; ++i) {
    local[i] = local_of_node_[r.contact_nodes[i]];
    if (local[i] < 0) throw std::logic_error("touch compliance: the punch reaches a node outside the condensed region (the caller condensed too small a region)");
  }
  Eigen::MatrixXd contact_compliance(c, c);
  for (int j = 0; j < c; ++j)
    for (int i = 0; i < c; ++i) contact_compliance(i, j) = compliance_(local[i], local[j]);
  // The factorised body's forces: under Young's modulus E they scale by E/E_body, and the
  // volume change per mm of depth does not change at all. Scaling once here, from the
  // factorised numbers, keeps each answer independent of the moduli set before it.
  const Eigen::VectorXd body_forces = weak_punch_forces(coupling, contact_compliance);
  r.contact_force_N_per_mm = body_forces / solve_scale_;
  r.force_N_per_mm = -r.contact_force_N_per_mm.sum();
  if (!(r.force_N_per_mm > 0)) throw NumericalError("indent: the punch stiffness is not positive (" + format_number(r.force_N_per_mm) + " N/mm)");
  r.volume_change_uL_per_mm.assign(volume_per_force_.rows(), 0.0);
  for (int i = 0; i < c; ++i)
    for (int k = 0; k < volume_per_force_.rows(); ++k) r.volume_change_uL_per_mm[k] += volume_per_force_(k, local[i]) * body_forces[i];
  r.contact_area_mm2 = coupling.area_mm2;
  return r;
}

Eigen::VectorXd TouchCompliance::displacement_mm(const PunchResponse& response, double depth) const {
  const int n_dofs = static_cast<int>(body_->stiffness.rows());
  Eigen::VectorXd f = Eigen::VectorXd::Zero(n_dofs);
  for (size_t i = 0; i < response.contact_nodes.size(); ++i) f[3 * response.contact_nodes[i] + 2] = depth * response.contact_force_N_per_mm[i];
  return solve_scale_ * system_.solve(f, Eigen::VectorXd::Zero(n_dofs));
}

void TouchCompliance::set_youngs_modulus(double youngs_modulus_MPa) {
  if (!(youngs_modulus_MPa > 0) || !std::isfinite(youngs_modulus_MPa)) throw InputError("youngs_modulus_MPa: must be a positive number");
  solve_scale_ = body_->material.youngs_modulus_MPa / youngs_modulus_MPa;
  youngs_modulus_MPa_ = youngs_modulus_MPa;
}

IndentResult TouchCompliance::indent(const PunchResponse& response, const IndentControl& control, bool with_displacement) const {
  IndentResult result;
  result.depth_mm = control.kind == IndentControl::Kind::depth ? control.value : control.value / response.force_N_per_mm;
  result.force_N = result.depth_mm * response.force_N_per_mm;
  for (double v : response.volume_change_uL_per_mm) result.volume_change_uL.push_back(result.depth_mm * v);
  result.contact_area_mm2 = response.contact_area_mm2;
  result.contact_nodes = static_cast<int>(response.contact_nodes.size());
  if (with_displacement) result.displacement_mm = displacement_mm(response, result.depth_mm);
  return result;
}

}  // namespace cavsim
