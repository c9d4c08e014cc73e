// A small spherical cavity in a large block under internal pressure against the closed
// form ΔV = π a³ p / μ (../shared/VALIDATION.md, the project's validation notes); the error's
// convergence under refinement is measured by `cavsim_bench sphere` (README, Benchmarks).
#include <catch2/catch.hpp>
#include <cstdio>

#include "sim/cavity_volume.hpp"
#include "sim/linear_static.hpp"
#include "test_support.hpp"

using namespace cavsim;

namespace {
struct SphereRun {
  double relative_error;
  int nodes;
};
SphereRun sphere_error(double nu, int order, double refine, Volumetric volumetric) {
  Layout layout = test::block_with_sphere(30, 1, 1.0, nu);
  layout.mesh.order = order;
  layout.mesh.cavity_size_mm *= refine;
  layout.mesh.surface_size_mm = layout.mesh.size_mm;  // the top face plays no role here
  const TetMesh mesh = test::mesh_of(layout);
  const LinearBody body = make_linear_body(mesh, layout.material, volumetric);
  const double p = 1e-3;  // 1 kPa
  const double dv = pressurize(body, 0, p).volume_change_uL[0];
  const double mu = 1.0 / (2 * (1 + nu));
  const double expected = test::kPi * p / mu;
  return {dv / expected - 1, mesh.node_count()};
}
}  // namespace

TEST_CASE("pressurised sphere: default mesh within 2 % at nu = 0.45", "[sim][validation]") {
  const SphereRun run = sphere_error(0.45, 2, 1.0, Volumetric::mean);
  INFO("relative error " << run.relative_error << " with " << run.nodes << " nodes");
  CHECK(std::abs(run.relative_error) < 0.02);
}

TEST_CASE("pressurised sphere: default mesh within 3 % at nu = 0.499", "[sim][validation]") {
  const SphereRun run = sphere_error(0.499, 2, 1.0, Volumetric::mean);
  INFO("relative error " << run.relative_error << " with " << run.nodes << " nodes");
  CHECK(std::abs(run.relative_error) < 0.03);
}
