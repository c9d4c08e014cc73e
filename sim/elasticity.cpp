#include "sim/elasticity.hpp"

#include <algorithm>
#include <string>
#include <vector>

#include "layouts/errors.hpp"
#include "sim/parallel_for.hpp"
#include "sim/tet_element.hpp"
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
  return assemble_stiffness(mesh, block_pattern(mesh), material, volumetric);
}

SparseMatrix assemble_stiffness(const TetMesh& mesh, const BlockPattern& pattern, const Material& material, Volumetric volumetric) {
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
  assemble(mesh, pattern, kernel, &k, nullptr);
  return k;
}

Eigen::Matrix<double, 6, 1> voigt(const Eigen::Matrix3d& s) {
  Eigen::Matrix<double, 6, 1> v;
  v << s(0, 0), s(1, 1), s(2, 2), 0.5 * (s(1, 2) + s(2, 1)), 0.5 * (s(0, 2) + s(2, 0)), 0.5 * (s(0, 1) + s(1, 0));
  return v;
}

namespace {
template <int N>
Eigen::Matrix3d linear_mean_stress(const TetMesh& mesh, int t, const ElasticConstants& c, bool mean, const Eigen::VectorXd& u) {
  const ElementGeometry<N> geo = element_geometry<N>(mesh, t);
  Eigen::Matrix<double, 3, N> ue;
  for (int a = 0; a < N; ++a) ue.col(a) = u.segment<3>(3 * mesh.tets(a, t));
  double dilatation = 0;
  for (size_t p = 0; p < geo.g.size(); ++p) dilatation += geo.w[p] * (ue * geo.g[p]).trace() / geo.volume;
  // Same split as the stiffness: pointwise deviatoric part, volumetric part on the mean.
  const double lambda_point = mean ? -2.0 * c.mu / 3.0 : c.lambda;
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  for (size_t p = 0; p < geo.g.size(); ++p) {
    const Eigen::Matrix3d grad = ue * geo.g[p];
    const Eigen::Matrix3d strain = 0.5 * (grad + grad.transpose());
    sum += geo.w[p] * (2 * c.mu * strain + lambda_point * strain.trace() * Eigen::Matrix3d::Identity());
  }
  Eigen::Matrix3d stress = sum / geo.volume;
  if (mean) stress += c.kappa * dilatation * Eigen::Matrix3d::Identity();
  return stress;
}
}  // namespace

StressField linear_element_stress(const TetMesh& mesh, const Material& material, Volumetric volumetric, const Eigen::VectorXd& u) {
  const ElasticConstants c = elastic_constants(material);
  const bool mean = volumetric == Volumetric::mean && mesh.order == 2;
  StressField stress(6, mesh.tet_count());
  parallel_for(mesh.tet_count(), [&](int t) {
    stress.col(t) = voigt(mesh.order == 1 ? linear_mean_stress<4>(mesh, t, c, false, u) : linear_mean_stress<10>(mesh, t, c, mean, u));
  });
  return stress;
}

}  // namespace cavsim
