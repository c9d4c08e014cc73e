#include "sim/elasticity.hpp"

#include <algorithm>
#include <string>
#include <vector>

#include "layouts/errors.hpp"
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
