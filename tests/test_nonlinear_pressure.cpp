// Finite-strain cavity pressure (a follower load on the deformed wall): the linear limit,
// and the large-stretch closed form of a spherical cavity in an incompressible neo-Hookean
// solid.
#include <catch2/catch.hpp>
#include <cmath>

#include "sim/cavity_volume.hpp"
#include "sim/nonlinear_static.hpp"
#include "test_support.hpp"

using namespace cavsim;

TEST_CASE("finite-strain cavity pressure tends to the linear answer as the pressure goes to zero", "[sim][nonlinear]") {
  const Layout layout = test::block_with_sphere(10, 1.5, 1.0, 0.45);
  const TetMesh mesh = test::mesh_of(layout);
  const LinearBody linear = make_linear_body(mesh, layout.material, Volumetric::mean);
  const double working_MPa = 0.1;  // a third of the shear modulus: ΔV/V ≈ 25 %
  const double reference = pressurize(linear, 0, working_MPa).volume_change_uL[0] / working_MPa;
  for (Model model : {Model::neohookean, Model::corotational}) {
    const NonlinearBody body(mesh, layout.material, Volumetric::mean, model);
    // The deviation from the linear response is proportional to the pressure.
    double deviation[2];
    const double fractions[2] = {1e-3, 1e-4};
    for (int i = 0; i < 2; ++i) {
      const double p = fractions[i] * working_MPa;
      const PressurizeResult r = pressurize_nonlinear(body, 0, p);
      deviation[i] = r.volume_change_uL[0] / (p * reference) - 1;
      CHECK(r.newton_iterations >= 1);
    }
    INFO(model_name(model) << ": relative deviation at 1e-3 and 1e-4 of the working pressure: " << deviation[0] << ", " << deviation[1]);
    CHECK(std::abs(deviation[1]) < 1e-4);
    CHECK(std::abs(deviation[0] / deviation[1]) == Approx(10).epsilon(0.1));
    // Suction shrinks the cavity by the same amount to first order.
    const double suction = pressurize_nonlinear(body, 0, -fractions[1] * working_MPa).volume_change_uL[0] / (-fractions[1] * working_MPa * reference) - 1;
    CHECK(suction == Approx(-deviation[1]).margin(1e-2 * std::abs(deviation[1])));
  }
}

TEST_CASE("a spherical cavity inflated to half the shear modulus follows the incompressible neo-Hookean closed form",
          "[sim][nonlinear][validation][slow]") {
  // Infinite incompressible neo-Hookean solid, cavity stretch λ = a/A: p/μ = 5/2 − 2/λ −
  // 1/(2λ⁴) (Green & Zerna); ΔV/V = λ³ − 1. Here ν = 0.499 and a 1 mm cavity in a 30 mm
  // cube. At p = μ/2 the linear answer (3p/4μ = 37.5 %) is a third below the closed form.
  const double nu = 0.499, mu = 1.0 / (2 * (1 + nu)), p = 0.5 * mu;
  Layout layout = test::block_with_sphere(30, 1, 1.0, nu);
  layout.mesh.surface_size_mm = layout.mesh.size_mm;
  const TetMesh mesh = test::mesh_of(layout);
  double lo = 1, hi = 2;
  for (int it = 0; it < 100; ++it) {
    const double lambda = 0.5 * (lo + hi);
    (2.5 - 2 / lambda - 0.5 / std::pow(lambda, 4) < p / mu ? lo : hi) = lambda;
  }
  const double expected = std::pow(0.5 * (lo + hi), 3) - 1;
  const NonlinearBody body(mesh, layout.material, Volumetric::mean, Model::neohookean);
  const PressurizeResult r = pressurize_nonlinear(body, 0, p);
  const double relative = r.volume_change_uL[0] / cavity_volume_mm3(mesh, mesh.cavities[0]);
  INFO("dV/V " << relative << ", closed form " << expected << ", " << r.newton_iterations << " Newton iterations in " << r.load_steps
               << " steps, " << mesh.node_count() << " nodes");
  CHECK(expected > 1.4 * 0.75 * p / mu);
  CHECK(relative == Approx(expected).epsilon(0.02));
}

TEST_CASE("preconditioning with the last factorisation inflates a cavity as a factorisation per tangent does", "[sim][nonlinear]") {
  const Layout layout = test::block_with_sphere(10, 1.5, 1.0, 0.45);
  const TetMesh mesh = test::mesh_of(layout);
  // Both converge to a residual of 1e-10 of the reaction, so that they agree to about the
  // conditioning times that, whatever their paths.
  NewtonSettings reused;
  reused.residual_tolerance = 1e-10;
  NewtonSettings every_tangent = reused;
  every_tangent.reuse_factorization = false;
  for (Model model : {Model::neohookean, Model::corotational}) {
    const NonlinearBody body(mesh, layout.material, Volumetric::mean, model);
    const double p_MPa = 0.1;  // ΔV/V ≈ 25 %
    const PressurizeResult slow = pressurize_nonlinear(body, 0, p_MPa, every_tangent), fast = pressurize_nonlinear(body, 0, p_MPa, reused);
    INFO(model_name(model) << ": factorisations " << fast.factorizations << " (reused) vs " << slow.factorizations);
    CHECK(fast.factorizations < slow.factorizations);
    CHECK(fast.volume_change_uL[0] == Approx(slow.volume_change_uL[0]).epsilon(1e-8));
    CHECK((fast.displacement_mm - slow.displacement_mm).cwiseAbs().maxCoeff() <= 1e-8 * slow.displacement_mm.cwiseAbs().maxCoeff());
  }
}
