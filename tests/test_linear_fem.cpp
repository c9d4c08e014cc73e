// Exact discrete identities of the linear FEM: patch test, the volume functional as the
// derivative of the exact cavity volume, Maxwell–Betti reciprocity, and the punch stiffness
// of a bonded layer against Hayes et al. (1972).
#include <catch2/catch.hpp>
#include <algorithm>
#include <map>
#include <random>

#include "sim/cavity_volume.hpp"
#include "sim/linear_static.hpp"
#include "test_support.hpp"

using namespace cavsim;

namespace {

// All nodes on the boundary of the mesh (faces that belong to one tet only).
std::vector<bool> boundary_nodes(const TetMesh& mesh) {
  std::map<std::array<int, 3>, int> face_count;
  static constexpr int kFaces[4][3] = {{1, 2, 3}, {0, 2, 3}, {0, 1, 3}, {0, 1, 2}};
  for (int t = 0; t < mesh.tet_count(); ++t)
    for (const auto& f : kFaces) {
      std::array<int, 3> key{mesh.tets(f[0], t), mesh.tets(f[1], t), mesh.tets(f[2], t)};
      std::sort(key.begin(), key.end());
      ++face_count[key];
    }
  std::vector<bool> on_boundary(mesh.node_count(), false);
  for (int t = 0; t < mesh.tet_count(); ++t)
    for (int f = 0; f < 4; ++f) {
      std::array<int, 3> key{mesh.tets(kFaces[f][0], t), mesh.tets(kFaces[f][1], t), mesh.tets(kFaces[f][2], t)};
      std::sort(key.begin(), key.end());
      if (face_count[key] != 1) continue;
      // Every node of the boundary face, mid-edge nodes included.
      for (int a = 0; a < mesh.nodes_per_tet(); ++a) {
        const bool corner_on_face = a < 4 && a != f;
        const bool mid_on_face = a >= 4 && kTet10Edges[a - 4][0] != f && kTet10Edges[a - 4][1] != f;
        if (corner_on_face || mid_on_face) on_boundary[mesh.tets(a, t)] = true;
      }
    }
  return on_boundary;
}

// Moves interior corner nodes randomly by up to `fraction` of 1 mm and puts every
// mid-edge node back at its edge midpoint: a distorted mesh of straight elements.
void distort_and_straighten(TetMesh& mesh, const std::vector<bool>& on_boundary, double fraction) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> jitter(-fraction, fraction);
  std::vector<bool> is_corner(mesh.node_count(), false);
  for (int t = 0; t < mesh.tet_count(); ++t)
    for (int a = 0; a < 4; ++a) is_corner[mesh.tets(a, t)] = true;
  for (int v = 0; v < mesh.node_count(); ++v)
    if (is_corner[v] && !on_boundary[v]) mesh.nodes_mm.col(v) += Eigen::Vector3d(jitter(rng), jitter(rng), jitter(rng));
  if (mesh.order == 2)
    for (int t = 0; t < mesh.tet_count(); ++t)
      for (int e = 0; e < 6; ++e)
        mesh.nodes_mm.col(mesh.tets(4 + e, t)) =
            0.5 * (mesh.nodes_mm.col(mesh.tets(kTet10Edges[e][0], t)) + mesh.nodes_mm.col(mesh.tets(kTet10Edges[e][1], t)));
}

}  // namespace

TEST_CASE("patch test: a linear field is reproduced exactly on a distorted mesh", "[sim][identity]") {
  const auto [order, volumetric] = GENERATE(std::make_pair(1, Volumetric::full), std::make_pair(2, Volumetric::full), std::make_pair(2, Volumetric::mean));
  Layout layout = test::block_with_sphere(6, 1, 1.0, 0.49);
  layout.mesh.order = order;
  layout.mesh.size_mm = layout.mesh.surface_size_mm = 1.5;
  layout.mesh.cavity_size_mm = 0.6;
  TetMesh mesh = test::mesh_of(layout);
  const std::vector<bool> on_boundary = boundary_nodes(mesh);
  distort_and_straighten(mesh, on_boundary, 0.15);
  REQUIRE(measure_quality(mesh).inverted_elements == 0);

  // u = u0 + ω×x + ε0 x: translation, rotation and a general constant strain.
  const Eigen::Vector3d u0(0.1, -0.2, 0.05), omega(0.01, 0.02, -0.03);
  Eigen::Matrix3d strain;
  strain << 0.01, 0.002, -0.003, 0.002, -0.02, 0.004, -0.003, 0.004, 0.015;
  Eigen::VectorXd exact(3 * mesh.node_count());
  for (int v = 0; v < mesh.node_count(); ++v) {
    const Eigen::Vector3d x = mesh.nodes_mm.col(v);
    exact.segment<3>(3 * v) = u0 + omega.cross(x) + strain * x;
  }
  std::vector<int> constrained;
  for (int v = 0; v < mesh.node_count(); ++v)
    if (on_boundary[v])
      for (int i = 0; i < 3; ++i) constrained.push_back(3 * v + i);
  const SparseMatrix k = assemble_stiffness(mesh, layout.material, volumetric);
  const ConstrainedSystem system(k, constrained);
  const Eigen::VectorXd u = system.solve(Eigen::VectorXd::Zero(exact.size()), exact);
  INFO("order " << order << ", interior nodes " << mesh.node_count() - std::count(on_boundary.begin(), on_boundary.end(), true));
  CHECK((u - exact).cwiseAbs().maxCoeff() < 1e-10 * exact.cwiseAbs().maxCoeff());
}

TEST_CASE("cavity volume functional is the derivative of the exact cavity volume", "[sim][derivative]") {
  const int order = GENERATE(1, 2);
  Layout layout = test::block_with_sphere(8, 1.5, 1.0, 0.45);
  layout.mesh.order = order;
  const TetMesh mesh = test::mesh_of(layout);
  const SurfacePatch& wall = mesh.cavities[0];
  const double v0 = cavity_volume_mm3(mesh, wall);
  // The discrete sphere is inscribed: slightly smaller, closer for curved P2 walls.
  const double sphere = 4.0 / 3.0 * test::kPi * std::pow(1.5, 3);
  CHECK(v0 < sphere);
  CHECK(v0 > sphere * (order == 1 ? 0.95 : 0.999));

  std::mt19937 rng(3);
  std::normal_distribution<double> normal;
  Eigen::VectorXd u(3 * mesh.node_count());
  for (int i = 0; i < u.size(); ++i) u[i] = normal(rng);
  const Eigen::VectorXd a = cavity_volume_gradient(mesh, wall);
  const double h = 1e-6;
  const double central = (cavity_volume_mm3(mesh, wall, h * u) - cavity_volume_mm3(mesh, wall, -h * u)) / (2 * h);
  CHECK(central == Approx(a.dot(u)).epsilon(1e-6));

  // At a deformed configuration (a large random displacement field, 0.1 mm RMS) the gradient
  // is the derivative there.
  const Eigen::VectorXd base = 0.1 * u, direction = u.reverse();
  const Eigen::VectorXd a_deformed = cavity_volume_gradient(mesh, wall, base);
  const double central_deformed = (cavity_volume_mm3(mesh, wall, base + h * direction) - cavity_volume_mm3(mesh, wall, base - h * direction)) / (2 * h);
  CHECK(central_deformed == Approx(a_deformed.dot(direction)).epsilon(1e-6));
  CHECK(std::abs(a_deformed.dot(direction) - a.dot(direction)) > 1e-3 * std::abs(a.dot(direction)));

  // The Hessian is the derivative of the gradient there (V is cubic in u, so the central
  // difference is exact up to round-off). It is built symmetrised: were the summed
  // triangle blocks not symmetric already, H·d would miss the difference.
  const Eigen::SparseMatrix<double> hessian = cavity_volume_hessian(mesh, wall, base);
  const Eigen::VectorXd central_gradient =
      (cavity_volume_gradient(mesh, wall, base + h * direction) - cavity_volume_gradient(mesh, wall, base - h * direction)) / (2 * h);
  const Eigen::VectorXd h_d = hessian * direction;
  CHECK((h_d - central_gradient).norm() <= 1e-6 * h_d.norm());
  CHECK(h_d.norm() > 0);
}

TEST_CASE("Maxwell-Betti: volume change under a surface load equals load times the unit-pressure field", "[sim][identity]") {
  Layout layout = test::block_with_sphere(10, 1.5, 1.0, 0.49);
  layout.body.size_mm[2] = 6;  // flatter block, cavity closer to the top
  layout.cavities[0].from_mm[2] = layout.cavities[0].to_mm[2] = 3.5;
  layout.mesh = default_mesh_settings(layout);
  const TetMesh mesh = test::mesh_of(layout);
  const LinearBody body = make_linear_body(mesh, layout.material, Volumetric::mean);
  const ConstrainedSystem system(body.stiffness, bottom_dofs(mesh));

  // Random nodal forces on the touch surface, mostly downward.
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> uniform(-1, 1);
  Eigen::VectorXd f = Eigen::VectorXd::Zero(3 * mesh.node_count());
  for (int i = 0; i < mesh.touch_surface.triangles.size(); ++i) {
    const int v = mesh.touch_surface.triangles.data()[i];
    f.segment<3>(3 * v) = Eigen::Vector3d(0.2 * uniform(rng), 0.2 * uniform(rng), -1 + 0.5 * uniform(rng));
  }
  Eigen::MatrixXd loads(f.size(), 2);
  loads << f, body.cavity_gradients[0];  // the surface load, and a unit (1 MPa) cavity pressure
  const Eigen::MatrixXd u = system.solve(loads, Eigen::MatrixXd::Zero(f.size(), 2));
  const double dv_direct = body.cavity_gradients[0].dot(u.col(0));
  const double dv_betti = f.dot(u.col(1));
  CHECK(dv_direct < 0);
  CHECK(dv_betti == Approx(dv_direct).epsilon(1e-9));
}

TEST_CASE("flat punch on a bonded layer: force within 5 % of Hayes et al. (a/h = 0.25, nu = 0.45)", "[sim][validation]") {
  // Punch radius a = 2.5 mm on a layer h = 10 mm thick bonded to a rigid base, lateral
  // extent 6h; the project's validation notes (../shared/VALIDATION.md) give κ(0.25, 0.45) ≈ 1.330. A small cavity sits in a far corner
  // because a layout needs one; its effect on the punch is far below the tolerance.
  const double a = 2.5, h = 10, e = 1.0, nu = 0.45;
  Layout layout = test::block_with_sphere(60, 0.5, e, nu);
  layout.body.size_mm[2] = h;
  layout.cavities[0].from_mm = layout.cavities[0].to_mm = {4, 4, 5};
  layout.indenter.diameter_mm = 2 * a;
  layout.mesh = default_mesh_settings(layout);
  layout.mesh.surface_size_mm = layout.mesh.size_mm;  // the rim refinement resolves the punch
  validate_layout(layout);
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{30, 30}, a, 0.08}});
  const LinearBody body = make_linear_body(mesh, layout.material, Volumetric::mean);
  const double depth = 0.01 * h;
  const IndentResult result = indent_flat_punch(body, {30, 30}, a, {IndentControl::Kind::depth, depth});
  const double expected = 2 * e * a * depth * 1.330 / (1 - nu * nu);
  INFO("force " << result.force_N << " N, Hayes " << expected << " N, nodes " << mesh.node_count());
  CHECK(std::abs(result.force_N / expected - 1) < 0.05);
  CHECK(result.contact_area_mm2 == Approx(test::kPi * a * a).epsilon(0.01));

  // Force control is the same linear problem driven by the force.
  const IndentResult by_force = indent_flat_punch(body, {30, 30}, a, {IndentControl::Kind::force, result.force_N});
  CHECK(by_force.depth_mm == Approx(depth).epsilon(1e-9));
  CHECK(by_force.volume_change_uL[0] == Approx(result.volume_change_uL[0]).epsilon(1e-9));
}
