#include "sim/cavity_volume.hpp"

#include <cmath>

#include "sim/triangle_element.hpp"

namespace cavsim {

namespace {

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

Eigen::VectorXd cavity_volume_gradient(const TetMesh& mesh, const SurfacePatch& wall, const Eigen::VectorXd& u) {
  Eigen::VectorXd a = Eigen::VectorXd::Zero(3 * mesh.node_count());
  const int nodes = static_cast<int>(wall.triangles.rows());
  for_each_wall_point(mesh, wall, u, [&](int t, const Eigen::Vector3d&, const Eigen::Vector3d& da, const double* n) {
    for (int k = 0; k < nodes; ++k) a.segment<3>(3 * wall.triangles(k, t)) += n[k] * da;
  });
  return a;
}

}  // namespace cavsim
