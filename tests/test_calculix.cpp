// Cross-checks against CalculiX (ccx) on identical meshes and identical nodal loads: the
// load is cavsim's pressure load vector p·a_c, so only the stiffness is compared. The full
// P1/P2 elements are what ccx's C3D4/C3D10 compute and must agree to ccx's print
// precision; cavsim's default mean-dilatation P2 element has no ccx counterpart and is
// compared with a refined C3D10 reference instead. Run with -s to see the measured numbers.
#include <catch2/catch.hpp>
#include <cmath>
#include <sstream>
#include <vector>

#include "calculix_deck.hpp"
#include "sim/linear_static.hpp"
#include "test_support.hpp"

using namespace cavsim;

namespace {

constexpr double kPressure_MPa = 1e-3;  // 1 kPa

struct CavityRun {
  Eigen::VectorXd u_cavsim, u_ccx;  // empty when not computed
  double dv_cavsim = 0, dv_ccx = 0;
  int nodes = 0;
  double ccx_seconds = 0;
};

// Pressurises the sphere of `layout` in cavsim (with `volumetric`) and/or in CalculiX.
CavityRun pressurise_sphere(const Layout& layout, Volumetric volumetric, bool run_cavsim, bool run_ccx) {
  const TetMesh mesh = test::mesh_of(layout);
  const LinearBody body = make_linear_body(mesh, layout.material, volumetric);
  const Eigen::VectorXd& a = body.cavity_gradients.at(0);
  const Eigen::VectorXd f = kPressure_MPa * a;
  CavityRun run;
  run.nodes = mesh.node_count();
  if (run_cavsim) {
    const ConstrainedSystem system(body.stiffness, bottom_dofs(mesh));
    run.u_cavsim = system.solve(f, Eigen::VectorXd::Zero(f.size()));
    run.dv_cavsim = a.dot(run.u_cavsim);
  }
  if (run_ccx) {
    const test::CalculixResult ccx = test::run_calculix(test::calculix_deck(mesh, layout.material, f), mesh.node_count());
    run.u_ccx = ccx.displacement_mm;
    run.dv_ccx = a.dot(run.u_ccx);
    run.ccx_seconds = ccx.seconds;
  }
  return run;
}

// ccx prints 7 significant digits, so 1e-6 of the largest displacement is about twice
// the print precision: anything beyond it is a real difference in stiffness.
void check_same_displacements(int order) {
  Layout layout = test::block_with_sphere(30, 1, 1.0, 0.45);
  layout.mesh.order = order;
  layout.mesh.volumetric = "full";
  const CavityRun run = pressurise_sphere(layout, Volumetric::full, true, true);
  const double max_u = run.u_ccx.cwiseAbs().maxCoeff();
  const double displacement_error = (run.u_cavsim - run.u_ccx).cwiseAbs().maxCoeff() / max_u;
  const double volume_error = std::abs(run.dv_cavsim / run.dv_ccx - 1);
  INFO("order " << order << ", " << run.nodes << " nodes, ccx " << run.ccx_seconds << " s");
  INFO("max |u_cavsim - u_ccx| / max |u_ccx| = " << displacement_error << " (max |u| = " << max_u << " mm)");
  INFO("dV cavsim " << run.dv_cavsim << " uL, ccx " << run.dv_ccx << " uL, relative difference " << volume_error);
  CHECK(displacement_error < 1e-6);
  CHECK(volume_error < 1e-6);
}

}  // namespace

TEST_CASE("calculix: P1 full element matches C3D4 on the sphere block", "[calculix][slow]") { check_same_displacements(1); }

TEST_CASE("calculix: P2 full element matches C3D10 on the sphere block", "[calculix][slow]") { check_same_displacements(2); }

TEST_CASE("calculix: default mean-dilatation P2 within 1 % of converged C3D10 at nu = 0.49", "[calculix][slow]") {
  Layout layout = test::block_with_sphere(30, 1, 1.0, 0.49);
  const double dv_default = pressurise_sphere(layout, Volumetric::mean, true, false).dv_cavsim;

  // C3D10 locks mildly at ν = 0.49: refine the cavity wall twice and check that the
  // reference has settled before trusting it.
  const double refinements[] = {1.0, 0.7, 0.5};
  std::vector<double> dv_ccx;
  std::ostringstream sequence;
  Layout fine = layout;
  fine.mesh.volumetric = "full";
  for (double refine : refinements) {
    fine.mesh.cavity_size_mm = layout.mesh.cavity_size_mm * refine;
    const CavityRun run = pressurise_sphere(fine, Volumetric::full, false, true);
    dv_ccx.push_back(run.dv_ccx);
    sequence << " h x" << refine << ": " << run.dv_ccx << " uL (" << run.nodes << " nodes, " << run.ccx_seconds << " s);";
  }
  const double closed_form = test::kPi * kPressure_MPa * 2 * (1 + 0.49);  // π a³ p / μ, a = 1, E = 1
  const double reference = dv_ccx.back();
  INFO("ccx C3D10:" << sequence.str() << " closed form (infinite body) " << closed_form << " uL");
  INFO("cavsim default mean P2: " << dv_default << " uL, relative to finest ccx " << dv_default / reference - 1);
  CHECK(std::abs(dv_ccx[2] / dv_ccx[1] - 1) < 0.003);
  CHECK(std::abs(dv_default / reference - 1) < 0.01);
}
