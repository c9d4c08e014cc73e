// Self-contact detection on deformed cavity walls: rigid motions and smooth flattening
// keep a wall free of crossings; pushing a cap through the opposite wall does not.
#include <catch2/catch.hpp>
#include <cmath>

#include "sim/self_contact.hpp"
#include "test_support.hpp"

using namespace cavsim;

namespace {
// Displacement field (3n) of u(x) applied at every node.
template <class Field>
Eigen::VectorXd field(const TetMesh& mesh, Field&& u) {
  Eigen::VectorXd out(3 * mesh.node_count());
  for (int v = 0; v < mesh.node_count(); ++v) out.segment<3>(3 * v) = u(Eigen::Vector3d(mesh.nodes_mm.col(v)));
  return out;
}
}  // namespace

TEST_CASE("a cavity wall meets itself only when a part of it is pushed through another", "[sim][contact]") {
  const double a = 1.5;
  const Layout layout = test::block_with_sphere(10, a, 1.0, 0.45);
  const TetMesh mesh = test::mesh_of(layout);
  REQUIRE(mesh.cavities.front().triangles.rows() == 6);
  const Eigen::Vector3d centre(5, 5, 5);
  CHECK(find_wall_self_contact(mesh, Eigen::VectorXd::Zero(3 * mesh.node_count())).cavity == -1);

  // A rigid rotation (40 degrees about a tilted axis) and translation.
  const Eigen::Matrix3d rotation = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  CHECK(find_wall_self_contact(mesh, field(mesh, [&](const Eigen::Vector3d& x) -> Eigen::Vector3d {
          return rotation * (x - centre) + centre + Eigen::Vector3d(0.3, -0.2, 0.1) - x;
        })).cavity == -1);

  // Flattened to a fifth of its height: an oblate spheroid, no crossing.
  CHECK(find_wall_self_contact(mesh, field(mesh, [&](const Eigen::Vector3d& x) -> Eigen::Vector3d {
          return {0, 0, -0.8 * (x[2] - centre[2])};
        })).cavity == -1);

  // The cap above z = centre + a/2 moved down by 1.8 a: it passes through the lower wall.
  const WallSelfContact touch = find_wall_self_contact(mesh, field(mesh, [&](const Eigen::Vector3d& x) -> Eigen::Vector3d {
    return {0, 0, x[2] > centre[2] + 0.5 * a ? -1.8 * a : 0.0};
  }));
  REQUIRE(touch.cavity == 0);
  // The crossing lies within the cavity's footprint, below the unmoved cap's lower edge.
  CHECK(std::hypot(touch.at_mm[0] - centre[0], touch.at_mm[1] - centre[1]) < a);
  CHECK(touch.at_mm[2] < centre[2] + 0.5 * a);
}
