#include "mesher/tet_shape.hpp"

#include <cmath>

namespace cavsim {

namespace {
// Barycentric coordinates and their constant ξ-gradients.
Eigen::Vector4d barycentric(const Eigen::Vector3d& xi) {
  return {1 - xi.sum(), xi[0], xi[1], xi[2]};
}
Eigen::Matrix<double, 4, 3> barycentric_gradients() {
  Eigen::Matrix<double, 4, 3> g;
  g << -1, -1, -1, 1, 0, 0, 0, 1, 0, 0, 0, 1;
  return g;
}
}  // namespace

Eigen::VectorXd tet_shape_values(int order, const Eigen::Vector3d& xi) {
  const Eigen::Vector4d L = barycentric(xi);
  if (order == 1) return L;
  Eigen::VectorXd n(10);
  for (int a = 0; a < 4; ++a) n[a] = L[a] * (2 * L[a] - 1);
  for (int e = 0; e < 6; ++e) n[4 + e] = 4 * L[kTet10Edges[e][0]] * L[kTet10Edges[e][1]];
  return n;
}

Eigen::MatrixXd tet_shape_gradients(int order, const Eigen::Vector3d& xi) {
  const Eigen::Matrix<double, 4, 3> dL = barycentric_gradients();
  if (order == 1) return dL;
  const Eigen::Vector4d L = barycentric(xi);
  Eigen::MatrixXd g(10, 3);
  for (int a = 0; a < 4; ++a) g.row(a) = (4 * L[a] - 1) * dL.row(a);
  for (int e = 0; e < 6; ++e) {
    const int i = kTet10Edges[e][0], j = kTet10Edges[e][1];
    g.row(4 + e) = 4 * (L[i] * dL.row(j) + L[j] * dL.row(i));
  }
  return g;
}

Eigen::Matrix3Xd tet_reference_nodes(int order) {
  Eigen::Matrix3Xd x(3, order == 1 ? 4 : 10);
  x.leftCols(4) << 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1;
  if (order == 2)
    for (int e = 0; e < 6; ++e) x.col(4 + e) = 0.5 * (x.col(kTet10Edges[e][0]) + x.col(kTet10Edges[e][1]));
  return x;
}

TetQuadrature tet_quadrature(int degree) {
  TetQuadrature q;
  if (degree <= 1) {
    q.points = Eigen::Matrix3Xd::Constant(3, 1, 0.25);
    q.weights = Eigen::VectorXd::Constant(1, 1.0 / 6);
    return q;
  }
  // 4-point rule with points at barycentric (a, b, b, b), exact for degree 2.
  const double a = (5 + 3 * std::sqrt(5.0)) / 20, b = (5 - std::sqrt(5.0)) / 20;
  q.points.resize(3, 4);
  q.points << b, a, b, b, b, b, a, b, b, b, b, a;
  q.weights = Eigen::VectorXd::Constant(4, 1.0 / 24);
  return q;
}

}  // namespace cavsim
