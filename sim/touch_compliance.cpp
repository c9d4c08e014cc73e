#include "sim/touch_compliance.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <chrono>

#include "layouts/errors.hpp"

namespace cavsim {

namespace {
std::vector<int> z_dofs(const std::vector<int>& nodes) {
  std::vector<int> dofs;
  for (int v : nodes) dofs.push_back(3 * v + 2);
  return dofs;
}
}  // namespace

std::vector<int> touch_nodes_in_region(const TetMesh& mesh, const Vec2& origin, const Vec2& size, double margin) {
  std::vector<bool> bottom(mesh.node_count(), false);
  for (int v : mesh.bottom_nodes) bottom[v] = true;
  const auto& tris = mesh.touch_surface.triangles;
  std::vector<int> nodes(tris.data(), tris.data() + tris.size());
  std::sort(nodes.begin(), nodes.end());
  nodes.erase(std::unique(nodes.begin(), nodes.end()), nodes.end());
  const double tol = 1e-7 * (1 + margin);
  nodes.erase(std::remove_if(nodes.begin(), nodes.end(),
                             [&](int v) {
                               if (bottom[v]) return true;
                               for (int k = 0; k < 2; ++k) {
                                 const double x = mesh.nodes_mm(k, v);
                                 if (x < origin[k] - margin - tol || x > origin[k] + size[k] + margin + tol) return true;
                               }
                               return false;
                             }),
              nodes.end());
  return nodes;
}

TouchCompliance::TouchCompliance(const LinearBody& body, std::vector<int> touch_nodes)
    : body_(&body),
      nodes_(std::move(touch_nodes)),
      local_of_node_(body.mesh->node_count(), -1),
      system_(body.stiffness, bottom_dofs(*body.mesh), z_dofs(nodes_)) {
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
  const TetMesh& mesh = *body_->mesh;
  PunchResponse r;
  r.center_mm = center;
  std::vector<int> bottom(mesh.node_count(), 0);
  for (int v : mesh.bottom_nodes) bottom[v] = 1;
  for (int v : nodes_under_punch(mesh, center, radius))
    if (!bottom[v]) r.contact_nodes.push_back(v);
  if (r.contact_nodes.empty()) throw InputError("indent: no touch-surface node lies under the punch");
  const int c = static_cast<int>(r.contact_nodes.size());
  std::vector<int> local(c);
  for (int i = 0; i < c; ++i) {
    local[i] = local_of_node_[r.contact_nodes[i]];
    if (local[i] < 0) throw NumericalError("touch compliance: the punch reaches a node outside the condensed region");
  }
  Eigen::MatrixXd contact_compliance(c, c);
  for (int j = 0; j < c; ++j)
    for (int i = 0; i < c; ++i) contact_compliance(i, j) = compliance_(local[i], local[j]);
  // u_z = -1 mm on every contact node: C_cc λ = -1.
  const Eigen::LLT<Eigen::MatrixXd> llt(contact_compliance);
  if (llt.info() != Eigen::Success) throw NumericalError("touch compliance: the contact compliance is not positive definite");
  r.contact_force_N_per_mm = llt.solve(Eigen::VectorXd::Constant(c, -1.0));
  r.force_N_per_mm = -r.contact_force_N_per_mm.sum();
  if (!(r.force_N_per_mm > 0)) throw NumericalError("indent: the punch stiffness is not positive (" + std::to_string(r.force_N_per_mm) + " N/mm)");
  r.volume_change_uL_per_mm.assign(volume_per_force_.rows(), 0.0);
  for (int i = 0; i < c; ++i)
    for (int k = 0; k < volume_per_force_.rows(); ++k) r.volume_change_uL_per_mm[k] += volume_per_force_(k, local[i]) * r.contact_force_N_per_mm[i];
  r.contact_area_mm2 = contact_area_mm2(mesh, r.contact_nodes);
  return r;
}

Eigen::VectorXd TouchCompliance::displacement_mm(const PunchResponse& response, double depth) const {
  const int n_dofs = static_cast<int>(body_->stiffness.rows());
  Eigen::VectorXd f = Eigen::VectorXd::Zero(n_dofs);
  for (size_t i = 0; i < response.contact_nodes.size(); ++i) f[3 * response.contact_nodes[i] + 2] = depth * response.contact_force_N_per_mm[i];
  return system_.solve(f, Eigen::VectorXd::Zero(n_dofs));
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
