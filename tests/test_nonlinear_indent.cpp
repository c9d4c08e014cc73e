// Finite-strain flat-punch indentation: consistency with the linear model at small depth,
// force control, unilateral contact, and clear failures.
#include <catch2/catch.hpp>

#include "sim/nonlinear_static.hpp"
#include "test_support.hpp"

using namespace cavsim;

namespace {
// A 20 × 20 × 8 mm block with one spherical cavity under a 6 mm punch.
Layout punch_block() {
  Layout layout = test::block_with_sphere(20, 1.5, 0.5, 0.45);
  layout.body.size_mm[2] = 8;
  layout.cavities[0].from_mm = layout.cavities[0].to_mm = {10, 10, 4};
  layout.indenter.diameter_mm = 6;
  layout.mesh = default_mesh_settings(layout);
  layout.mesh.size_mm = 3;
  layout.mesh.surface_size_mm = 1.5;
  layout.mesh.cavity_size_mm = 0.6;
  validate_layout(layout);
  return layout;
}
}  // namespace

TEST_CASE("finite-strain indentation tends to the linear answer as the depth goes to zero", "[sim][nonlinear]") {
  const Layout layout = punch_block();
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{10, 10}, 3, 0}});
  const LinearBody linear = make_linear_body(mesh, layout.material, Volumetric::mean);
  const IndentResult reference = indent_flat_punch(linear, {10, 10}, 3, {IndentControl::Kind::depth, 1.0});
  for (Model model : {Model::neohookean, Model::corotational}) {
    const NonlinearBody body(mesh, layout.material, Volumetric::mean, model);
    // Geometric nonlinearity makes F/δ deviate in proportion to δ: a tenfold smaller depth
    // gives a tenfold smaller deviation, and at 1e-4 mm the deviation is tiny.
    double deviation[2];
    const double depths[2] = {1e-3, 1e-4};
    for (int i = 0; i < 2; ++i) {
      const IndentResult r = indent_flat_punch_nonlinear(body, {10, 10}, 3, {IndentControl::Kind::depth, depths[i]});
      deviation[i] = r.force_N / (depths[i] * reference.force_N) - 1;
      CHECK(r.residual_N <= 1e-8 * r.force_N);
      CHECK(r.volume_change_uL[0] / depths[i] == Approx(reference.volume_change_uL[0]).epsilon(1e-3));
    }
    INFO(model_name(model) << ": relative deviation of F/δ at 1e-3 and 1e-4 mm: " << deviation[0] << ", " << deviation[1]);
    CHECK(std::abs(deviation[1]) < 1e-4);
    CHECK(std::abs(deviation[0] / deviation[1]) == Approx(10).epsilon(0.1));
    if (model == Model::neohookean) CHECK(std::abs(deviation[1]) < 1e-6);
  }
}

TEST_CASE("force control finds the depth whose reaction is the requested force", "[sim][nonlinear]") {
  const Layout layout = punch_block();
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{10, 10}, 3, 0}});
  const NonlinearBody body(mesh, layout.material, Volumetric::mean, Model::neohookean);
  const IndentResult by_depth = indent_flat_punch_nonlinear(body, {10, 10}, 3, {IndentControl::Kind::depth, 0.4});
  const IndentResult by_force = indent_flat_punch_nonlinear(body, {10, 10}, 3, {IndentControl::Kind::force, by_depth.force_N});
  CHECK(by_force.force_N == Approx(by_depth.force_N).epsilon(1e-8));
  CHECK(by_force.depth_mm == Approx(0.4).epsilon(1e-6));
  CHECK(by_force.volume_change_uL[0] == Approx(by_depth.volume_change_uL[0]).epsilon(1e-5));
}

TEST_CASE("unilateral contact: a punch partly off the body presses only the surface under it", "[sim][nonlinear]") {
  Layout layout = punch_block();
  const Vec2 at{18.5, 10};  // the 3 mm punch overhangs the x = 20 edge by 1.5 mm
  const TetMesh mesh = test::mesh_of(layout, {Footprint{at, 3, 0}});
  const NonlinearBody body(mesh, layout.material, Volumetric::mean, Model::neohookean);
  const IndentResult r = indent_flat_punch_nonlinear(body, at, 3, {IndentControl::Kind::depth, 0.3});
  CHECK(r.force_N > 0);
  // The covered part of the circle: area of a disc minus the segment beyond the edge.
  const double d = 1.5, a = 3, segment = a * a * std::acos(d / a) - d * std::sqrt(a * a - d * d);
  const double covered = test::kPi * a * a - segment;
  CHECK(r.contact_area_mm2 == Approx(covered).epsilon(0.05));
  CHECK(r.contact_area_mm2 < covered * 1.001);
}
