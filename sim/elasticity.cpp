#include "sim/elasticity.hpp"

#include <algorithm>
#include <string>
#include <vector>

#include "layouts/errors.hpp"
#include "mesher/tet_shape.hpp"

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

// Physical shape-function gradients at every quadrature point of one element, with the
// integration weights w·det J folded in.
struct ElementGradients {
  std::vector<Eigen::MatrixXd> g;  // per point: n_el × 3
  std::vector<double> weight;      // per point: w · det J (mm³)
  double volume = 0;
};

const std::vector<Eigen::MatrixXd>& reference_gradients(int order, const TetQuadrature& quad) {
  static const std::vector<Eigen::MatrixXd> by_order[2] = {
      {tet_shape_gradients(1, tet_quadrature(1).points.col(0))},
      [] {
        std::vector<Eigen::MatrixXd> g;
        const TetQuadrature q = tet_quadrature(2);
        for (int p = 0; p < q.points.cols(); ++p) g.push_back(tet_shape_gradients(2, q.points.col(p)));
        return g;
      }()};
  return by_order[order - 1];
}

ElementGradients element_gradients(const TetMesh& mesh, int t) {
  // Degree 1 suffices for straight P1 elements; P2 needs the 4-point rule (the gradients
  // are linear, their products quadratic).
  static const TetQuadrature quad_by_order[2] = {tet_quadrature(1), tet_quadrature(2)};
  const TetQuadrature& quad = quad_by_order[mesh.order - 1];
  const std::vector<Eigen::MatrixXd>& dn = reference_gradients(mesh.order, quad);
  const int n = mesh.nodes_per_tet();
  Eigen::Matrix3Xd x(3, n);
  for (int a = 0; a < n; ++a) x.col(a) = mesh.nodes_mm.col(mesh.tets(a, t));
  ElementGradients out;
  for (int p = 0; p < quad.points.cols(); ++p) {
    const Eigen::Matrix3d jac = x * dn[p];  // ∂x/∂ξ
    const double det = jac.determinant();
    if (!(det > 0)) throw NumericalError("element " + std::to_string(t) + " is inverted or degenerate (det J = " + std::to_string(det) + ")");
    out.g.push_back(dn[p] * jac.inverse());
    out.weight.push_back(quad.weights[p] * det);
    out.volume += out.weight.back();
  }
  return out;
}

}  // namespace

Eigen::MatrixXd element_stiffness(const TetMesh& mesh, int t, const ElasticConstants& c, Volumetric volumetric) {
  const int n = mesh.nodes_per_tet();
  const ElementGradients eg = element_gradients(mesh, t);
  // K_ab,ij = ∫ μ δ_ij g_a·g_b + μ g_a,j g_b,i + λ' g_a,i g_b,j   (+ κ V b̄_a,i b̄_b,j)
  // with λ' = λ for the full element and λ' = -2μ/3 when the volumetric part is taken on
  // the element mean dilatation.
  const bool mean = volumetric == Volumetric::mean && mesh.order == 2;
  const double lambda_point = mean ? -2.0 * c.mu / 3.0 : c.lambda;
  Eigen::MatrixXd k = Eigen::MatrixXd::Zero(3 * n, 3 * n);
  Eigen::MatrixXd mean_gradient = Eigen::MatrixXd::Zero(n, 3);
  for (size_t p = 0; p < eg.g.size(); ++p) {
    const Eigen::MatrixXd& g = eg.g[p];
    const double w = eg.weight[p];
    const Eigen::MatrixXd gg = g * g.transpose();
    for (int b = 0; b < n; ++b)
      for (int a = 0; a < n; ++a) {
        const Eigen::Matrix3d block = c.mu * w * (gg(a, b) * Eigen::Matrix3d::Identity() + g.row(b).transpose() * g.row(a)) +
                                      lambda_point * w * g.row(a).transpose() * g.row(b);
        k.block<3, 3>(3 * a, 3 * b) += block;
      }
    mean_gradient += w * g;
  }
  if (mean) {
    const Eigen::VectorXd bbar = Eigen::Map<const Eigen::VectorXd>(Eigen::MatrixXd(mean_gradient.transpose()).data(), 3 * n) / eg.volume;
    k += c.kappa * eg.volume * bbar * bbar.transpose();
  }
  return k;
}

SparseMatrix assemble_stiffness(const TetMesh& mesh, const Material& material, Volumetric volumetric) {
  const int n_nodes = mesh.node_count(), n_el = mesh.nodes_per_tet();
  // Node adjacency gives the pattern; every 3×3 node block is dense.
  std::vector<std::vector<int>> neighbours(n_nodes);
  for (int t = 0; t < mesh.tet_count(); ++t)
    for (int a = 0; a < n_el; ++a)
      for (int b = 0; b < n_el; ++b) neighbours[mesh.tets(b, t)].push_back(mesh.tets(a, t));
  std::vector<int> col_start(3 * n_nodes + 1, 0);
  for (int node = 0; node < n_nodes; ++node) {
    auto& list = neighbours[node];
    std::sort(list.begin(), list.end());
    list.erase(std::unique(list.begin(), list.end()), list.end());
    for (int j = 0; j < 3; ++j) col_start[3 * node + j + 1] = col_start[3 * node + j] + 3 * static_cast<int>(list.size());
  }
  SparseMatrix k(3 * n_nodes, 3 * n_nodes);
  k.resizeNonZeros(col_start.back());
  std::copy(col_start.begin(), col_start.end(), k.outerIndexPtr());
  for (int node = 0; node < n_nodes; ++node)
    for (int j = 0; j < 3; ++j) {
      int pos = col_start[3 * node + j];
      for (int row_node : neighbours[node])
        for (int i = 0; i < 3; ++i) k.innerIndexPtr()[pos++] = 3 * row_node + i;
    }
  double* values = k.valuePtr();
  std::fill(values, values + k.nonZeros(), 0.0);

  const ElasticConstants c = elastic_constants(material);
  std::string failure;
#pragma omp parallel for schedule(dynamic, 256)
  for (int t = 0; t < mesh.tet_count(); ++t) {
    Eigen::MatrixXd ke;
    try {
      ke = element_stiffness(mesh, t, c, volumetric);
    } catch (const NumericalError& e) {
#pragma omp critical
      failure = e.what();
      continue;
    }
    for (int b = 0; b < n_el; ++b) {
      const int nb = mesh.tets(b, t);
      const auto& rows = neighbours[nb];
      for (int a = 0; a < n_el; ++a) {
        const int offset = 3 * static_cast<int>(std::lower_bound(rows.begin(), rows.end(), mesh.tets(a, t)) - rows.begin());
        for (int j = 0; j < 3; ++j)
          for (int i = 0; i < 3; ++i) {
#pragma omp atomic
            values[col_start[3 * nb + j] + offset + i] += ke(3 * a + i, 3 * b + j);
          }
      }
    }
  }
  if (!failure.empty()) throw NumericalError("assembly: " + failure);
  return k;
}

}  // namespace cavsim
