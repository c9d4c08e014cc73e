#include "sim/elasticity.hpp"

#include <algorithm>
#include <string>
#include <vector>

#include "layouts/errors.hpp"
#include "mesher/tet_shape.hpp"
#include "sim/assembly.hpp"

namespace cavsim {

Volumetric parse_volumetric(const std::string& name) {
  if (name == "full") return Volumetric::full;
  if (name == "mean") return Volumetric::mean;
  throw InputError("volumetric: expected \"full\" or \"mean\", got \"" + name + "\"");
}

ElasticConstants elastic_constants(const Material& m) {
  const double e = m.youngs_modulus_MPa, nu = m.poisson_ratio;
  ElasticConstants c;
  c.mu = e / (2 * (1 + nu));
  c.lambda = e * nu / ((1 + nu) * (1 - 2 * nu));
  c.kappa = e / (3 * (1 - 2 * nu));
  return c;
}

namespace {

// Reference gradients of the shape functions at the quadrature points of an N-node tet:
// the one-point rule for straight P1 elements (constant gradients), the 4-point rule for
// P2 (the gradients are linear, their products quadratic).
template <int N>
struct ReferenceElement {
  static constexpr int order = N == 4 ? 1 : 2;
  TetQuadrature quad = tet_quadrature(order);
  std::vector<Eigen::Matrix<double, N, 3>> dn;
  ReferenceElement() {
    for (int p = 0; p < quad.points.cols(); ++p) dn.push_back(tet_shape_gradients(order, quad.points.col(p)));
  }
  static const ReferenceElement& get() {
    static const ReferenceElement element;
    return element;
  }
};

template <int N>
using ElementMatrix = Eigen::Matrix<double, 3 * N, 3 * N>;

template <int N>
void fixed_element_stiffness(const TetMesh& mesh, int t, const ElasticConstants& c, Volumetric volumetric, ElementMatrix<N>& k) {
  const ReferenceElement<N>& ref = ReferenceElement<N>::get();
  Eigen::Matrix<double, 3, N> x;
  for (int a = 0; a < N; ++a) x.col(a) = mesh.nodes_mm.col(mesh.tets(a, t));
  // K_ab,ij = ∫ μ δ_ij g_a·g_b + μ g_a,j g_b,i + λ' g_a,i g_b,j   (+ κ V b̄_a,i b̄_b,j)
  // with λ' = λ for the full element and λ' = -2μ/3 when the volumetric part is taken on
  // the element mean dilatation (P1 has a constant dilatation: the two coincide).
  const bool mean = volumetric == Volumetric::mean && N == 10;
  const double lambda_point = mean ? -2.0 * c.mu / 3.0 : c.lambda;
  k.setZero();
  Eigen::Matrix<double, N, 3> mean_gradient = Eigen::Matrix<double, N, 3>::Zero();
  double volume = 0;
  for (size_t p = 0; p < ref.dn.size(); ++p) {
    const Eigen::Matrix3d jac = x * ref.dn[p];  // ∂x/∂ξ
    const double det = jac.determinant();
    if (!(det > 0)) throw NumericalError("element " + std::to_string(t) + " is inverted or degenerate (det J = " + std::to_string(det) + ")");
    const Eigen::Matrix<double, N, 3> g = ref.dn[p] * jac.inverse();
    const double w = ref.quad.weights[p] * det;
    const Eigen::Matrix<double, N, N> gg = w * c.mu * g * g.transpose();
    for (int b = 0; b < N; ++b)
      for (int a = 0; a < N; ++a) {
        const Eigen::Matrix3d outer = w * (c.mu * g.row(b).transpose() * g.row(a) + lambda_point * g.row(a).transpose() * g.row(b));
        k.template block<3, 3>(3 * a, 3 * b) += outer + gg(a, b) * Eigen::Matrix3d::Identity();
      }
    mean_gradient += w * g;
    volume += w;
  }
  if (mean) {
    Eigen::Matrix<double, 3 * N, 1> bbar;
    for (int a = 0; a < N; ++a) bbar.template segment<3>(3 * a) = mean_gradient.row(a).transpose() / volume;
    k += c.kappa * volume * bbar * bbar.transpose();
  }
}

}  // namespace

Eigen::MatrixXd element_stiffness(const TetMesh& mesh, int t, const ElasticConstants& c, Volumetric volumetric) {
  if (mesh.order == 1) {
    ElementMatrix<4> k;
    fixed_element_stiffness<4>(mesh, t, c, volumetric, k);
    return k;
  }
  ElementMatrix<10> k;
  fixed_element_stiffness<10>(mesh, t, c, volumetric, k);
  return k;
}

SparseMatrix assemble_stiffness(const TetMesh& mesh, const Material& material, Volumetric volumetric) {
  const ElasticConstants c = elastic_constants(material);
  SparseMatrix k;
  const ElementKernel kernel = [&](int t, Eigen::Ref<Eigen::MatrixXd> ke, Eigen::Ref<Eigen::VectorXd>) {
    if (mesh.order == 1) {
      ElementMatrix<4> fixed;
      fixed_element_stiffness<4>(mesh, t, c, volumetric, fixed);
      ke = fixed;
    } else {
      ElementMatrix<10> fixed;
      fixed_element_stiffness<10>(mesh, t, c, volumetric, fixed);
      ke = fixed;
    }
  };
  assemble(mesh, block_pattern(mesh), kernel, &k, nullptr);
  return k;
}

}  // namespace cavsim
