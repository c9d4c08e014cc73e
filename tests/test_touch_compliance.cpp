// The condensed fast path against the direct solve it replaces, on one small layout.
#include <catch2/catch.hpp>

#include "sim/touch_compliance.hpp"
#include "test_support.hpp"

using namespace cavsim;

namespace {

// A 30 × 24 × 10 mm block with a capsule cavity 4 mm under the touch surface.
Layout block_with_capsule() {
  Layout layout;
  layout.name = "capsule-block";
  layout.body.shape = Body::Shape::box;
  layout.body.size_mm = {30, 24, 10};
  layout.material = {0.3, 0.48};
  Cavity cavity;
  cavity.name = "capsule";
  cavity.shape = Cavity::Shape::cylinder;
  cavity.round_ends = true;
  cavity.from_mm = {8, 12, 6};
  cavity.to_mm = {22, 12, 6};
  cavity.radius_mm = 2;
  layout.cavities.push_back(cavity);
  layout.sampling = {{5, 5}, {20, 14}};
  layout.mesh = default_mesh_settings(layout);
  layout.mesh.size_mm = 4;
  layout.mesh.surface_size_mm = 2.5;
  layout.mesh.cavity_size_mm = 1.2;
  validate_layout(layout);
  return layout;
}

double relative(double a, double b) { return std::abs(a - b) / std::max(std::abs(b), 1e-300); }

}  // namespace

TEST_CASE("condensed punch equals the direct per-point solve, depth and force control") {
  const Layout layout = block_with_capsule();
  const TetMesh mesh = test::mesh_of(layout);
  const LinearBody body = make_linear_body(mesh, layout.material, Volumetric::mean);
  const double radius = 4;
  const TouchCompliance fast(body, touch_nodes_in_region(mesh, layout.sampling.origin_mm, layout.sampling.size_mm, radius));

  // Over the cavity, between cavity and edge, and a footprint partly off the body.
  for (const Vec2 at : {Vec2{15, 12}, Vec2{9.3, 7.1}, Vec2{25, 19}}) {
    const PunchResponse response = fast.flat_punch(at, radius);
    for (const IndentControl control : {IndentControl{IndentControl::Kind::depth, 0.4}, IndentControl{IndentControl::Kind::force, 0.2}}) {
      const IndentResult direct = indent_flat_punch_weak(body, at, radius, control);
      const IndentResult condensed = fast.indent(response, control, true);
      INFO("at (" << at[0] << ", " << at[1] << "), force " << direct.force_N << " N, depth " << direct.depth_mm << " mm");
      CHECK(relative(condensed.force_N, direct.force_N) < 1e-8);
      CHECK(relative(condensed.depth_mm, direct.depth_mm) < 1e-8);
      CHECK(relative(condensed.volume_change_uL[0], direct.volume_change_uL[0]) < 1e-8);
      CHECK((condensed.displacement_mm - direct.displacement_mm).norm() < 1e-8 * direct.displacement_mm.norm());
      CHECK(condensed.contact_area_mm2 == direct.contact_area_mm2);
    }
  }
}

TEST_CASE("surface compliance is reciprocal and matches a direct unit-force solve") {
  const Layout layout = block_with_capsule();
  const TetMesh mesh = test::mesh_of(layout);
  const LinearBody body = make_linear_body(mesh, layout.material, Volumetric::mean);
  const TouchCompliance fast(body, touch_nodes_in_region(mesh, layout.sampling.origin_mm, layout.sampling.size_mm, 0));
  const Eigen::MatrixXd& c = fast.compliance_mm_per_N();
  CHECK((c - c.transpose()).norm() < 1e-10 * c.norm());

  // Column j from the Schur complement of the factor vs u = K⁻¹ e_j by the plain solver.
  const int j = static_cast<int>(fast.nodes().size()) / 2;
  const ConstrainedSystem plain(body.stiffness, bottom_dofs(mesh));
  Eigen::VectorXd f = Eigen::VectorXd::Zero(3 * mesh.node_count());
  f[3 * fast.nodes()[j] + 2] = 1;
  const Eigen::VectorXd u = plain.solve(f, Eigen::VectorXd::Zero(f.size()));
  Eigen::VectorXd column(fast.nodes().size());
  for (size_t i = 0; i < fast.nodes().size(); ++i) column[i] = u[3 * fast.nodes()[i] + 2];
  CHECK((c.col(j) - column).norm() < 1e-9 * column.norm());
  // Maxwell–Betti: the volume change under that unit force.
  CHECK(relative(fast.volume_per_force_uL_per_N()(0, j), cavity_volume_changes(body, u)[0]) < 1e-9);
}

TEST_CASE("weak punch on a plain mesh agrees with the punch on a rim-conforming mesh", "[slow]") {
  // The reference mesh follows the rim (imprinted, refined to a third of the surface size),
  // where the nodal constraint is exact; the sweep's mesh does not, and its force carries an
  // O(h/a) rim error (README, sweep accuracy: -2.7 % force, +0.9 % dV/F at a/h = 4 over
  // the cavity, halving the error of a nodal constraint).
  Layout layout = block_with_capsule();
  layout.mesh.surface_size_mm = 1.0;
  const double radius = 4;
  const TetMesh plain = test::mesh_of(layout);
  const LinearBody plain_body = make_linear_body(plain, layout.material, Volumetric::mean);
  const TouchCompliance fast(plain_body, touch_nodes_in_region(plain, layout.sampling.origin_mm, layout.sampling.size_mm, radius));
  for (const Vec2 at : {Vec2{15, 12}, Vec2{9.3, 7.1}, Vec2{21, 15}}) {
    const TetMesh conforming = test::mesh_of(layout, {Footprint{at, radius, 0}});
    const IndentResult reference = indent_flat_punch(make_linear_body(conforming, layout.material, Volumetric::mean), at, radius, {IndentControl::Kind::depth, 1});
    const IndentResult weak = fast.indent(fast.flat_punch(at, radius), {IndentControl::Kind::depth, 1}, false);
    const double ratio_weak = weak.volume_change_uL[0] / weak.force_N, ratio_reference = reference.volume_change_uL[0] / reference.force_N;
    INFO("at (" << at[0] << ", " << at[1] << "): force " << weak.force_N << " vs " << reference.force_N << " N, dV/F " << ratio_weak << " vs " << ratio_reference);
    CHECK(relative(weak.force_N, reference.force_N) < 0.04);
    // dV/F carries about half the force's rim error: measured up to +1.0 % on the meshes of
    // session 2 and +1.5 % on the mesh worker's of session 4 (the error moves with the mesh).
    CHECK(relative(ratio_weak, ratio_reference) < 0.02);
    CHECK(weak.contact_area_mm2 == Approx(test::kPi * radius * radius).epsilon(1e-3));
  }
}
