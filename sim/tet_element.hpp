#pragma once
// Per-element geometry shared by the element kernels (internal to sim/): reference
// shape-function gradients at the quadrature points and their physical counterparts.
#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include "layouts/errors.hpp"
#include "mesher/tet_mesh.hpp"
#include "mesher/tet_shape.hpp"
#include "sim/elasticity.hpp"

namespace cavsim {

// Reference gradients of an N-node tet at its quadrature points: the one-point rule for
// straight P1 elements (constant gradients), the 4-point rule for P2 (gradients linear,
// their products quadratic).
template <int N>
struct ReferenceElement {
  static constexpr int order = N == 4 ? 1 : 2;
  static constexpr int points = N == 4 ? 1 : 4;
  TetQuadrature quad = tet_quadrature(order);
  std::vector<Eigen::Matrix<double, N, 3>> dn;
  std::vector<Eigen::Matrix<double, N, 3>> node_dn;  // the same at the element's own nodes
  ReferenceElement() {
    for (int p = 0; p < quad.points.cols(); ++p) dn.push_back(tet_shape_gradients(order, quad.points.col(p)));
    const Eigen::Matrix3Xd nodes = tet_reference_nodes(order);
    for (int a = 0; a < N; ++a) node_dn.push_back(tet_shape_gradients(order, nodes.col(a)));
  }
  static const ReferenceElement& get() {
    static const ReferenceElement element;
    return element;
  }
};

// Physical gradients g (N × 3, per mm) and weights w·det J (mm³) at every quadrature point
// of tet t in the reference configuration.
template <int N>
struct ElementGeometry {
  std::array<Eigen::Matrix<double, N, 3>, ReferenceElement<N>::points> g;
  std::array<double, ReferenceElement<N>::points> w;
  double volume = 0;
};

template <int N>
inline ElementGeometry<N> element_geometry(const TetMesh& mesh, int t) {
  const ReferenceElement<N>& ref = ReferenceElement<N>::get();
  Eigen::Matrix<double, 3, N> x;
  for (int a = 0; a < N; ++a) x.col(a) = mesh.nodes_mm.col(mesh.tets(a, t));
  ElementGeometry<N> geo;
  for (int p = 0; p < ReferenceElement<N>::points; ++p) {
    const Eigen::Matrix3d jac = x * ref.dn[p];  // ∂X/∂ξ
    const double det = jac.determinant();
    if (!(det > 0)) {
      char value[32];
      std::snprintf(value, sizeof value, "%.3g", det);  // a sliver's det J is far below %f's 1e-6
      throw NumericalError("element " + std::to_string(t) + " is inverted or degenerate (det J = " + value + " mm3)");
    }
    geo.g[p] = ref.dn[p] * jac.inverse();
    geo.w[p] = ref.quad.weights[p] * det;
    geo.volume += geo.w[p];
  }
  return geo;
}

// The smallest ratio J = det(∂x/∂ξ) / det(∂X/∂ξ) over the nodes of tet t displaced by ue
// (3N, mm): positive when the element is not folded at any node (a 10-node element's J is
// cubic in ξ: positive values at the quadrature points alone let it fold at a corner, and
// positive values at the nodes may still miss a fold between them); a 4-node element's J
// is constant. −∞ for an element whose reference J is not positive at a node.
template <int N>
inline double smallest_node_jacobian(const TetMesh& mesh, int t, const Eigen::VectorXd& ue) {
  const ReferenceElement<N>& ref = ReferenceElement<N>::get();
  Eigen::Matrix<double, 3, N> x;
  for (int a = 0; a < N; ++a) x.col(a) = mesh.nodes_mm.col(mesh.tets(a, t));
  const Eigen::Map<const Eigen::Matrix<double, 3, N>> u(ue.data());
  const int nodes = N == 4 ? 1 : N;
  double smallest = std::numeric_limits<double>::infinity();
  for (int a = 0; a < nodes; ++a) {
    const double reference = (x * ref.node_dn[a]).determinant();
    // The mesher guarantees reference > 0 at every node (its Jacobian check); any other
    // element counts as folded.
    if (!(reference > 0)) return -std::numeric_limits<double>::infinity();
    smallest = std::min(smallest, ((x + u) * ref.node_dn[a]).determinant() / reference);
  }
  return smallest;
}

template <int N>
using ElementMatrix = Eigen::Matrix<double, 3 * N, 3 * N>;

// Small-strain element stiffness (3N × 3N, N/mm) of tet t; see element_stiffness().
template <int N>
inline void fixed_element_stiffness(const TetMesh& mesh, int t, const ElasticConstants& c, Volumetric volumetric, ElementMatrix<N>& k) {
  const ElementGeometry<N> geo = element_geometry<N>(mesh, t);
  // K_ab,ij = ∫ μ δ_ij g_a·g_b + μ g_a,j g_b,i + λ' g_a,i g_b,j   (+ κ V b̄_a,i b̄_b,j)
  // with λ' = λ for the full element and λ' = -2μ/3 when the volumetric part is taken on
  // the element mean dilatation (P1 has a constant dilatation: the two coincide).
  const bool mean = volumetric == Volumetric::mean && N == 10;
  const double lambda_point = mean ? -2.0 * c.mu / 3.0 : c.lambda;
  k.setZero();
  Eigen::Matrix<double, N, 3> mean_gradient = Eigen::Matrix<double, N, 3>::Zero();
  for (size_t p = 0; p < geo.g.size(); ++p) {
    const Eigen::Matrix<double, N, 3>& g = geo.g[p];
    const double w = geo.w[p];
    const Eigen::Matrix<double, N, N> gg = w * c.mu * g * g.transpose();
    for (int b = 0; b < N; ++b)
      for (int a = 0; a < N; ++a) {
        const Eigen::Matrix3d outer = w * (c.mu * g.row(b).transpose() * g.row(a) + lambda_point * g.row(a).transpose() * g.row(b));
        k.template block<3, 3>(3 * a, 3 * b) += outer + gg(a, b) * Eigen::Matrix3d::Identity();
      }
    mean_gradient += w * g;
  }
  const double volume = geo.volume;
  if (mean) {
    Eigen::Matrix<double, 3 * N, 1> bbar;
    for (int a = 0; a < N; ++a) bbar.template segment<3>(3 * a) = mean_gradient.row(a).transpose() / volume;
    k += c.kappa * volume * bbar * bbar.transpose();
  }
}

}  // namespace cavsim
