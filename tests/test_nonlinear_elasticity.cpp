// Finite-strain element models: finite-difference checks of gradients and Hessians, the small-strain limit of both models, frame indifference, and folded elements.
#include <catch2/catch.hpp>
#include <random>

#include "mesher/tet_shape.hpp"
#include "sim/nonlinear_elasticity.hpp"
#include "test_support.hpp"

using namespace cavsim;

namespace {
TetMesh small_mesh(int order) {
  Layout layout = test::block_with_sphere(5, 1, 1.0, 0.49);
  layout.mesh.order = order;
  layout.mesh.size_mm = layout.mesh.surface_size_mm = 2;
  layout.mesh.cavity_size_mm = 0.8;
  return test::mesh_of(layout);
}
Eigen::VectorXd random_vector(int n, double scale, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal;
  Eigen::VectorXd v(n);
  for (int i = 0; i < n; ++i) v[i] = scale * normal(rng);
  return v;
}
const Material kSilicone{1.0, 0.49};
}  // namespace

TEST_CASE("element force and tangent of both finite-strain models match finite differences", "[sim][derivative]") {
  const int order = GENERATE(1, 2);
  const Volumetric volumetric = GENERATE(Volumetric::full, Volumetric::mean);
  const Model model = GENERATE(Model::neohookean, Model::corotational);
  const TetMesh mesh = small_mesh(order);
  const NonlinearBody body(mesh, kSilicone, volumetric, model);
  const int n = 3 * mesh.nodes_per_tet();
  for (int t : {0, mesh.tet_count() / 2}) {
    double shortest_edge = 1e300;
    for (int a = 0; a < 4; ++a)
      for (int b = a + 1; b < 4; ++b) shortest_edge = std::min(shortest_edge, (mesh.nodes_mm.col(mesh.tets(a, t)) - mesh.nodes_mm.col(mesh.tets(b, t))).norm());
    const Eigen::VectorXd ue = random_vector(n, 0.03 * shortest_edge, 17 + t);  // strains of several %
    const Eigen::VectorXd direction = random_vector(n, 1.0, 5 + t);
    Eigen::VectorXd f(n), f_plus(n), f_minus(n);
    Eigen::MatrixXd k(n, n), none;
    body.element(t, ue, f, k);
    const double h = 1e-6;
    const double de = (body.element_energy(t, ue + h * direction) - body.element_energy(t, ue - h * direction)) / (2 * h);
    CHECK(de == Approx(f.dot(direction)).epsilon(1e-6));
    body.element(t, ue + h * direction, f_plus, none);
    body.element(t, ue - h * direction, f_minus, none);
    const Eigen::VectorXd df = (f_plus - f_minus) / (2 * h);
    CHECK((df - k * direction).norm() < 1e-6 * df.norm());
    CHECK((k - k.transpose()).norm() < 1e-10 * k.norm());
  }
}

TEST_CASE("both finite-strain models reduce to the linear element at zero displacement", "[sim][identity]") {
  const int order = GENERATE(1, 2);
  const Volumetric volumetric = GENERATE(Volumetric::full, Volumetric::mean);
  const Model model = GENERATE(Model::neohookean, Model::corotational);
  const TetMesh mesh = small_mesh(order);
  const NonlinearBody body(mesh, kSilicone, volumetric, model);
  const int n = 3 * mesh.nodes_per_tet(), t = mesh.tet_count() / 3;
  Eigen::VectorXd f(n);
  Eigen::MatrixXd k(n, n);
  body.element(t, Eigen::VectorXd::Zero(n), f, k);
  const Eigen::MatrixXd k_linear = element_stiffness(mesh, t, elastic_constants(kSilicone), volumetric);
  CHECK(f.norm() < 1e-12 * k_linear.norm());
  CHECK((k - k_linear).norm() < 1e-10 * k_linear.norm());
}

TEST_CASE("the linear model's stiffness, assembled once, gives the element-by-element force, tangent and energy", "[sim][identity]") {
  // The fast path (K u from the stiffness kept by the body) against the element kernels
  // summed tet by tet, including the positive semi-definite projection.
  const int order = GENERATE(1, 2);
  const TetMesh mesh = small_mesh(order);
  const NonlinearBody body(mesh, kSilicone, Volumetric::mean, Model::linear);
  const int n = 3 * mesh.node_count(), m = 3 * mesh.nodes_per_tet();
  const Eigen::VectorXd u = random_vector(n, 0.05, 3);
  Eigen::VectorXd slow_force = Eigen::VectorXd::Zero(n);
  Eigen::MatrixXd slow_tangent = Eigen::MatrixXd::Zero(n, n);
  double slow_energy = 0;
  for (int t = 0; t < mesh.tet_count(); ++t) {
    Eigen::VectorXd ue(m), fe(m);
    Eigen::MatrixXd ke(m, m);
    for (int a = 0; a < mesh.nodes_per_tet(); ++a) ue.segment<3>(3 * a) = u.segment<3>(3 * mesh.tets(a, t));
    slow_energy += body.element(t, ue, fe, ke);
    for (int b = 0; b < mesh.nodes_per_tet(); ++b) {
      slow_force.segment<3>(3 * mesh.tets(b, t)) += fe.segment<3>(3 * b);
      for (int a = 0; a < mesh.nodes_per_tet(); ++a) slow_tangent.block<3, 3>(3 * mesh.tets(a, t), 3 * mesh.tets(b, t)) += ke.block<3, 3>(3 * a, 3 * b);
    }
  }
  for (const bool psd : {false, true}) {
    Eigen::VectorXd force;
    SparseMatrix tangent;
    double energy = 0;
    body.evaluate(u, force, &tangent, &energy, psd);
    CHECK((force - slow_force).norm() < 1e-12 * slow_force.norm());
    CHECK((Eigen::MatrixXd(tangent) - slow_tangent).norm() < 1e-12 * slow_tangent.norm());
    CHECK(energy == Approx(slow_energy).epsilon(1e-12));
  }
}

TEST_CASE("frame indifference: a rigid rotation gives zero internal force", "[sim][identity]") {
  const Model model = GENERATE(Model::neohookean, Model::corotational);
  const TetMesh mesh = small_mesh(2);
  const NonlinearBody body(mesh, kSilicone, Volumetric::mean, model);
  const Eigen::Matrix3d rotation = Eigen::AngleAxisd(1.1, Eigen::Vector3d(1, 2, -0.5).normalized()).toRotationMatrix();
  Eigen::VectorXd u(3 * mesh.node_count());
  for (int v = 0; v < mesh.node_count(); ++v) u.segment<3>(3 * v) = rotation * mesh.nodes_mm.col(v) - mesh.nodes_mm.col(v) + Eigen::Vector3d(3, -1, 2);
  Eigen::VectorXd force, stretched_force;
  body.evaluate(u, force, nullptr);
  // Scale of a genuinely loaded state: 1 % stretch along x.
  Eigen::VectorXd stretch(u.size());
  for (int v = 0; v < mesh.node_count(); ++v) stretch.segment<3>(3 * v) = Eigen::Vector3d(0.01 * mesh.nodes_mm(0, v), 0, 0);
  body.evaluate(stretch, stretched_force, nullptr);
  CHECK(force.norm() < 1e-9 * stretched_force.norm());
}

TEST_CASE("a 10-node element folded at a corner is counted as folded, though J is positive at its quadrature points", "[sim][identity]") {
  // The reference tet with the mid node of edge 0-1 moved along the edge to m: along that
  // edge x(s) = s(2s - 1) + 4 m s(1 - s), so J at corner 0 is dx/ds(0) = 4m - 1 (J = 1
  // across the edge), negative below m = 1/4, while J at the four quadrature points stays
  // positive (0.46 at m = 0.2): both kernels evaluate it.
  TetMesh mesh;
  mesh.order = 2;
  mesh.nodes_mm = tet_reference_nodes(2);
  mesh.tets.resize(10, 1);
  for (int a = 0; a < 10; ++a) mesh.tets(a, 0) = a;
  for (const double m : {0.2, 0.24, 0.26, 0.3}) {
    INFO("mid node at " << m);
    Eigen::VectorXd u = Eigen::VectorXd::Zero(30);
    u[3 * 4] = m - 0.5;
    const bool folded = 4 * m - 1 <= 0;
    for (Model model : {Model::neohookean, Model::corotational}) {
      const NonlinearBody body(mesh, kSilicone, Volumetric::mean, model);
      INFO(model_name(model));
      CHECK(body.folded_elements(u) == (folded ? 1 : 0));
      Eigen::VectorXd force;
      CHECK_NOTHROW(body.evaluate(u, force, nullptr));
      CHECK(force.allFinite());
      CHECK(body.element_stress(u).allFinite());
    }
  }
}

TEST_CASE("a corotational element turned inside out has the rotated frame's stress and counts as folded", "[sim][identity]") {
  // u_x = -1.5 X turns every element inside out along x: F = diag(-0.5, 1, 1), J = -0.5.
  // The proper polar factor flips the smallest stretch: R = I, S = F, tr(S - I) = -1.5.
  // P Fᵀ / J would flip the sign of the y and z stresses; the rotated frame's stress is
  // P Rᵀ = P = 2μ(S - I) + λ tr(S - I) I (displacement element: pointwise λ).
  const TetMesh mesh = small_mesh(2);
  const NonlinearBody body(mesh, kSilicone, Volumetric::full, Model::corotational);
  const ElasticConstants c = elastic_constants(kSilicone);
  Eigen::VectorXd u = Eigen::VectorXd::Zero(3 * mesh.node_count());
  for (int v = 0; v < mesh.node_count(); ++v) u[3 * v] = -1.5 * mesh.nodes_mm(0, v);
  CHECK(body.folded_elements(u) == mesh.tet_count());
  Eigen::Matrix3d expected = -1.5 * c.lambda * Eigen::Matrix3d::Identity();
  expected(0, 0) += 2 * c.mu * -1.5;
  const Eigen::Matrix<double, 6, 1> voigt_expected = voigt(expected);
  const StressField stress = body.element_stress(u);
  REQUIRE(stress.allFinite());
  CHECK((stress.colwise() - voigt_expected).cwiseAbs().maxCoeff() < 1e-8 * voigt_expected.norm());
}
