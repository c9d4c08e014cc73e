#include "sim/cavity_volume.hpp"

#include <cmath>

#include "sim/triangle_element.hpp"

namespace cavsim {

namespace {

// Calls visit(triangle, point x, area vector x_ξ × x_η scaled by the weight, shape values,
// the tangents x_ξ and x_η, the shape derivatives, weight) at every quadrature point of
// every wall triangle.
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
      visit(t, x, Eigen::Vector3d(q.weight * x_xi.cross(x_eta)), n, x_xi, x_eta, dxi, deta, q.weight);
    }
}

}  // namespace

double cavity_volume_mm3(const TetMesh& mesh, const SurfacePatch& wall, const Eigen::VectorXd& u) {
  // V = (1/3) ∮ x·n dA with n the cavity's outward normal (into the solid).
  double volume = 0;
  for_each_wall_point(mesh, wall, u, [&](int, const Eigen::Vector3d& x, const Eigen::Vector3d& da, auto&&...) { volume += x.dot(da); });
  return volume / 3;
}

Eigen::VectorXd cavity_volume_gradient(const TetMesh& mesh, const SurfacePatch& wall, const Eigen::VectorXd& u) {
  Eigen::VectorXd a = Eigen::VectorXd::Zero(3 * mesh.node_count());
  const int nodes = static_cast<int>(wall.triangles.rows());
  for_each_wall_point(mesh, wall, u, [&](int t, const Eigen::Vector3d&, const Eigen::Vector3d& da, const double* n, auto&&...) {
    for (int k = 0; k < nodes; ++k) a.segment<3>(3 * wall.triangles(k, t)) += n[k] * da;
  });
  return a;
}

Eigen::SparseMatrix<double> cavity_volume_hessian(const TetMesh& mesh, const SurfacePatch& wall, const Eigen::VectorXd& u) {
  // a_a = Σ_q w N_a (x_ξ × x_η), so ∂a_a/∂x_b = Σ_q w N_a (∂_η N_b [x_ξ]× − ∂_ξ N_b [x_η]×),
  // [v]× the cross-product matrix. One triangle's blocks are not symmetric; their sum over
  // the closed wall is (it is a Hessian), and the average with the transpose removes the
  // round-off.
  const auto cross_matrix = [](const Eigen::Vector3d& v) {
    Eigen::Matrix3d m;
    m << 0, -v[2], v[1], v[2], 0, -v[0], -v[1], v[0], 0;
    return m;
  };
  const int nodes = static_cast<int>(wall.triangles.rows());
  std::vector<Eigen::Triplet<double>> entries;
  entries.reserve(static_cast<size_t>(wall.triangles.cols()) * 6 * nodes * nodes * 9);
  for_each_wall_point(mesh, wall, u,
                      [&](int t, const Eigen::Vector3d&, const Eigen::Vector3d&, const double* n, const Eigen::Vector3d& x_xi, const Eigen::Vector3d& x_eta,
                          const double* dxi, const double* deta, double weight) {
                        const Eigen::Matrix3d c_xi = cross_matrix(x_xi), c_eta = cross_matrix(x_eta);
                        for (int a = 0; a < nodes; ++a)
                          for (int b = 0; b < nodes; ++b) {
                            const Eigen::Matrix3d block = weight * n[a] * (deta[b] * c_xi - dxi[b] * c_eta);
                            const int ra = 3 * wall.triangles(a, t), cb = 3 * wall.triangles(b, t);
                            for (int i = 0; i < 3; ++i)
                              for (int j = 0; j < 3; ++j) {
                                entries.emplace_back(ra + i, cb + j, 0.5 * block(i, j));
                                entries.emplace_back(cb + j, ra + i, 0.5 * block(i, j));
                              }
                          }
                      });
  Eigen::SparseMatrix<double> h(3 * mesh.node_count(), 3 * mesh.node_count());
  h.setFromTriplets(entries.begin(), entries.end());
  return h;
}

}  // namespace cavsim
