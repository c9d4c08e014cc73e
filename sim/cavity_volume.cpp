#include "sim/cavity_volume.hpp"

#include <array>
#include <cmath>

namespace cavsim {

namespace {

// 6-point rule on the reference triangle, exact for degree 4: enough for x·(x_ξ × x_η)
// and N_a (x_ξ × x_η) on quadratic triangles. Weights sum to 1/2.
struct TrianglePoint {
  double xi, eta, weight;
};
const std::array<TrianglePoint, 6>& triangle_rule() {
  static const std::array<TrianglePoint, 6> rule = [] {
    const double a1 = 0.445948490915965, w1 = 0.223381589678011 / 2;
    const double a2 = 0.091576213509771, w2 = 0.109951743655322 / 2;
    return std::array<TrianglePoint, 6>{{{a1, a1, w1}, {1 - 2 * a1, a1, w1}, {a1, 1 - 2 * a1, w1},
                                         {a2, a2, w2}, {1 - 2 * a2, a2, w2}, {a2, 1 - 2 * a2, w2}}};
  }();
  return rule;
}

// Triangle shape functions (values and ξ/η derivatives) for 3 or 6 nodes, node order as
// in SurfacePatch: corners, then mid-edges (0-1), (1-2), (2-0).
void triangle_shape(int nodes, double xi, double eta, double* n, double* dxi, double* deta) {
  const double l[3] = {1 - xi - eta, xi, eta};
  const double dl_xi[3] = {-1, 1, 0}, dl_eta[3] = {-1, 0, 1};
  if (nodes == 3) {
    for (int a = 0; a < 3; ++a) n[a] = l[a], dxi[a] = dl_xi[a], deta[a] = dl_eta[a];
    return;
  }
  for (int a = 0; a < 3; ++a) {
    n[a] = l[a] * (2 * l[a] - 1);
    dxi[a] = (4 * l[a] - 1) * dl_xi[a];
    deta[a] = (4 * l[a] - 1) * dl_eta[a];
    const int b = (a + 1) % 3;
    n[3 + a] = 4 * l[a] * l[b];
    dxi[3 + a] = 4 * (dl_xi[a] * l[b] + l[a] * dl_xi[b]);
    deta[3 + a] = 4 * (dl_eta[a] * l[b] + l[a] * dl_eta[b]);
  }
}

// Calls visit(point x, area vector x_ξ × x_η scaled by the weight, shape values) at every
// quadrature point of every wall triangle.
template <typename Visit>
void for_each_wall_point(const TetMesh& mesh, const SurfacePatch& wall, const Eigen::VectorXd& u, Visit visit) {
  const int nodes = static_cast<int>(wall.triangles.rows());
  double n[6], dxi[6], deta[6];
  for (int t = 0; t < wall.triangles.cols(); ++t)
    for (const TrianglePoint& q : triangle_rule()) {
      triangle_shape(nodes, q.xi, q.eta, n, dxi, deta);
      Eigen::Vector3d x = Eigen::Vector3d::Zero(), x_xi = Eigen::Vector3d::Zero(), x_eta = Eigen::Vector3d::Zero();
      for (int a = 0; a < nodes; ++a) {
        const int node = wall.triangles(a, t);
        Eigen::Vector3d p = mesh.nodes_mm.col(node);
        if (u.size() > 0) p += u.segment<3>(3 * node);
        x += n[a] * p;
        x_xi += dxi[a] * p;
        x_eta += deta[a] * p;
      }
      visit(t, x, Eigen::Vector3d(q.weight * x_xi.cross(x_eta)), n);
    }
}

}  // namespace

double cavity_volume_mm3(const TetMesh& mesh, const SurfacePatch& wall, const Eigen::VectorXd& u) {
  // V = (1/3) ∮ x·n dA with n the cavity's outward normal (into the solid).
  double volume = 0;
  for_each_wall_point(mesh, wall, u, [&](int, const Eigen::Vector3d& x, const Eigen::Vector3d& da, const double*) { volume += x.dot(da); });
  return volume / 3;
}

Eigen::VectorXd cavity_volume_gradient(const TetMesh& mesh, const SurfacePatch& wall) {
  Eigen::VectorXd a = Eigen::VectorXd::Zero(3 * mesh.node_count());
  const int nodes = static_cast<int>(wall.triangles.rows());
  for_each_wall_point(mesh, wall, {}, [&](int t, const Eigen::Vector3d&, const Eigen::Vector3d& da, const double* n) {
    for (int k = 0; k < nodes; ++k) a.segment<3>(3 * wall.triangles(k, t)) += n[k] * da;
  });
  return a;
}

}  // namespace cavsim
