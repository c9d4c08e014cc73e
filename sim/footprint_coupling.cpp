#include "sim/footprint_coupling.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <array>
#include <cmath>

#include "layouts/errors.hpp"
#include "sim/triangle_element.hpp"

namespace cavsim {

namespace {

using P2 = Eigen::Vector2d;

double distance_to_segment(const P2& p, const P2& a, const P2& b) {
  const P2 ab = b - a;
  const double t = std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
  return (p - a - t * ab).norm();
}

double cross(const P2& a, const P2& b) { return a[0] * b[1] - a[1] * b[0]; }

double distance_to_triangle(const P2& p, const P2& a, const P2& b, const P2& c) {
  const double s0 = cross(b - a, p - a), s1 = cross(c - b, p - b), s2 = cross(a - c, p - c);
  if ((s0 >= 0 && s1 >= 0 && s2 >= 0) || (s0 <= 0 && s1 <= 0 && s2 <= 0)) return 0;
  return std::min({distance_to_segment(p, a, b), distance_to_segment(p, b, c), distance_to_segment(p, c, a)});
}

// Accumulates ∫ φ_k φ_l and ∫ φ_k over the part of one surface triangle inside the disk.
struct TriangleIntegrator {
  int nodes;
  P2 corner[3];
  P2 center;
  double radius;
  Eigen::MatrixXd mass;
  Eigen::VectorXd load;
  double area = 0;

  P2 point(const P2& xi_eta) const { return corner[0] + xi_eta[0] * (corner[1] - corner[0]) + xi_eta[1] * (corner[2] - corner[0]); }

  // Sub-triangle given by three points of the reference triangle.
  void integrate(const P2& r0, const P2& r1, const P2& r2, int depth) {
    const P2 q0 = point(r0), q1 = point(r1), q2 = point(r2);
    const bool inside = (q0 - center).norm() <= radius && (q1 - center).norm() <= radius && (q2 - center).norm() <= radius;
    if (!inside && distance_to_triangle(center, q0, q1, q2) >= radius) return;
    if (!inside && depth > 0) {
      const P2 m01 = (r0 + r1) / 2, m12 = (r1 + r2) / 2, m20 = (r2 + r0) / 2;
      integrate(r0, m01, m20, depth - 1);
      integrate(m01, r1, m12, depth - 1);
      integrate(m20, m12, r2, depth - 1);
      integrate(m01, m12, m20, depth - 1);
      return;
    }
    // The disk is convex, so three corners inside means the whole piece is inside; at the
    // finest level of a cut piece each quadrature point counts if it is inside.
    const double jacobian = std::abs(cross(q1 - q0, q2 - q0));
    double n[6], dxi[6], deta[6];
    for (const TrianglePoint& qp : triangle_rule()) {
      const P2 r = r0 + qp.xi * (r1 - r0) + qp.eta * (r2 - r0);
      if (!inside && (point(r) - center).norm() > radius) continue;
      triangle_shape(nodes, r[0], r[1], n, dxi, deta);
      const double w = qp.weight * jacobian;
      area += w;
      for (int k = 0; k < nodes; ++k) {
        load[k] += w * n[k];
        for (int l = 0; l < nodes; ++l) mass(k, l) += w * n[k] * n[l];
      }
    }
  }
};

}  // namespace

FootprintCoupling footprint_coupling(const TetMesh& mesh, const Vec2& center_mm, double radius) {
  const auto& tris = mesh.touch_surface.triangles;
  const int nodes = static_cast<int>(tris.rows());
  const P2 center(center_mm[0], center_mm[1]);
  std::vector<int> local_nodes;  // J before filtering, in order of discovery (a few hundred)
  auto local = [&](int v) {
    const auto it = std::find(local_nodes.begin(), local_nodes.end(), v);
    if (it != local_nodes.end()) return static_cast<int>(it - local_nodes.begin());
    local_nodes.push_back(v);
    return static_cast<int>(local_nodes.size()) - 1;
  };
  FootprintCoupling out;
  std::vector<std::array<int, 6>> touched;
  std::vector<TriangleIntegrator> pieces;
  for (int t = 0; t < tris.cols(); ++t) {
    P2 corner[3];
    for (int k = 0; k < 3; ++k) corner[k] = mesh.nodes_mm.col(tris(k, t)).head<2>();
    if (distance_to_triangle(center, corner[0], corner[1], corner[2]) >= radius) continue;
    TriangleIntegrator piece{nodes, {corner[0], corner[1], corner[2]}, center, radius, Eigen::MatrixXd::Zero(nodes, nodes), Eigen::VectorXd::Zero(nodes)};
    piece.integrate({0, 0}, {1, 0}, {0, 1}, 5);
    if (piece.area <= 0) continue;
    out.area_mm2 += piece.area;
    std::array<int, 6> ids{};
    for (int k = 0; k < nodes; ++k) ids[k] = local(tris(k, t));
    touched.push_back(ids);
    pieces.push_back(std::move(piece));
  }
  std::vector<bool> bottom_flag(mesh.node_count(), false);
  for (int v : mesh.bottom_nodes) bottom_flag[v] = true;
  // ∫ φ_i² over the whole support of every node in J, for the overlap fraction.
  std::vector<double> support(mesh.node_count(), 0.0);
  {
    std::vector<char> in_j(mesh.node_count(), 0);
    for (int v : local_nodes) in_j[v] = 1;
    double n[6], dxi[6], deta[6];
    for (int t = 0; t < tris.cols(); ++t) {
      bool any = false;
      for (int k = 0; k < nodes; ++k) any = any || in_j[tris(k, t)];
      if (!any) continue;
      const P2 a = mesh.nodes_mm.col(tris(0, t)).head<2>(), b = mesh.nodes_mm.col(tris(1, t)).head<2>(), c = mesh.nodes_mm.col(tris(2, t)).head<2>();
      const double jacobian = std::abs(cross(b - a, c - a));
      for (const TrianglePoint& qp : triangle_rule()) {
        triangle_shape(nodes, qp.xi, qp.eta, n, dxi, deta);
        for (int k = 0; k < nodes; ++k) support[tris(k, t)] += qp.weight * jacobian * n[k] * n[k];
      }
    }
  }
  const int n_local = static_cast<int>(local_nodes.size());
  Eigen::MatrixXd mass = Eigen::MatrixXd::Zero(n_local, n_local);
  Eigen::VectorXd gap = Eigen::VectorXd::Zero(n_local);
  for (size_t p = 0; p < pieces.size(); ++p)
    for (int k = 0; k < nodes; ++k) {
      gap[touched[p][k]] += pieces[p].load[k];
      for (int l = 0; l < nodes; ++l) mass(touched[p][k], touched[p][l]) += pieces[p].mass(k, l);
    }
  std::vector<int> keep_j, keep_r;
  for (int j = 0; j < n_local; ++j)
    if (!bottom_flag[local_nodes[j]]) keep_j.push_back(j);
  // A node carries pressure when at least half of its weight ∫φ_i² lies on the face. Taking
  // every overlapping node instead constrains whole cut elements (the face grows by up to an
  // element: +7 % force on the default pad); nodes barely inside make the problem singular.
  for (int j : keep_j)
    if (mass(j, j) >= 0.5 * support[local_nodes[j]]) keep_r.push_back(j);
  for (int j : keep_j) out.surface_nodes.push_back(local_nodes[j]);
  for (int r : keep_r) out.multiplier_nodes.push_back(local_nodes[r]);
  out.coupling_mm2.resize(keep_r.size(), keep_j.size());
  out.gap_mm2.resize(keep_r.size());
  for (size_t a = 0; a < keep_r.size(); ++a) {
    out.gap_mm2[a] = gap[keep_r[a]];
    for (size_t b = 0; b < keep_j.size(); ++b) out.coupling_mm2(a, b) = mass(keep_r[a], keep_j[b]);
  }
  return out;
}

Eigen::VectorXd weak_punch_forces(const FootprintCoupling& c, const Eigen::MatrixXd& compliance) {
  const Eigen::MatrixXd& m = c.coupling_mm2;
  const Eigen::MatrixXd contact = m * compliance * m.transpose();
  const Eigen::LLT<Eigen::MatrixXd> llt(contact);
  if (llt.info() != Eigen::Success) throw NumericalError("indent: the punch contact problem is singular (no load-bearing surface under the punch)");
  return m.transpose() * llt.solve(-c.gap_mm2);
}

}  // namespace cavsim
