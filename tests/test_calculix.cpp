// Cross-checks against CalculiX (ccx) on identical meshes and identical nodal loads: the
// load is cavsim's pressure load vector p·a_c, so only the stiffness is compared. The full
// P1/P2 elements are what ccx's C3D4/C3D10 compute and must agree to ccx's print
// precision; cavsim's default mean-dilatation P2 element has no ccx counterpart and is
// compared with a converged (extrapolated) C3D10 reference instead. Run with -s to see
// the measured numbers.
#include <catch2/catch.hpp>
#include <cmath>
#include <sstream>
#include <vector>

#include "calculix_deck.hpp"
#include "sim/cavity_volume.hpp"
#include "sim/elasticity.hpp"
#include "sim/linear_static.hpp"
#include "test_support.hpp"

using namespace cavsim;

namespace {

constexpr double kPressure_MPa = 1e-3;  // 1 kPa

// A meshed sphere block and cavsim's load of a pressure in its cavity: f = p·a_c.
struct PressureCase {
  TetMesh mesh;
  Material material;
  Eigen::VectorXd a, f;  // ΔV = a·u; f = p·a
};
PressureCase pressure_case(const MeshRequest& request) {
  PressureCase pc{mesh_layout(request).mesh, request.layout.material, {}, {}};
  pc.a = cavity_volume_gradient(pc.mesh, pc.mesh.cavities.at(0));
  pc.f = kPressure_MPa * pc.a;
  return pc;
}

Eigen::VectorXd cavsim_displacement(const PressureCase& pc, Volumetric volumetric) {
  const SparseMatrix k = assemble_stiffness(pc.mesh, pc.material, volumetric);  // the system keeps a pointer to it
  const ConstrainedSystem system(k, bottom_dofs(pc.mesh));
  return system.solve(pc.f, Eigen::VectorXd::Zero(pc.f.size()));
}

test::CalculixResult ccx_displacement(const PressureCase& pc) {
  return test::run_calculix(test::calculix_deck(pc.mesh, pc.material, pc.f), pc.mesh.node_count());
}

// ccx prints 7 significant digits, so 1e-6 of the largest displacement is about twice
// the print precision: anything beyond it is a real difference in stiffness.
void check_same_displacements(int order) {
  Layout layout = test::block_with_sphere(30, 1, 1.0, 0.45);
  layout.mesh.order = order;
  layout.mesh.volumetric = "full";
  const PressureCase pc = pressure_case({layout, {}});
  const Eigen::VectorXd u = cavsim_displacement(pc, Volumetric::full);
  const test::CalculixResult ccx = ccx_displacement(pc);
  const double max_u = ccx.displacement_mm.cwiseAbs().maxCoeff();
  const double displacement_error = (u - ccx.displacement_mm).cwiseAbs().maxCoeff() / max_u;
  const double dv = pc.a.dot(u), dv_ccx = pc.a.dot(ccx.displacement_mm);
  INFO("order " << order << ", " << pc.mesh.node_count() << " nodes, ccx " << ccx.seconds << " s");
  INFO("max |u_cavsim - u_ccx| / max |u_ccx| = " << displacement_error << " (max |u| = " << max_u << " mm)");
  INFO("dV cavsim " << dv << " uL, ccx " << dv_ccx << " uL, relative difference " << dv / dv_ccx - 1);
  CHECK(displacement_error < 1e-6);
  CHECK(std::abs(dv / dv_ccx - 1) < 1e-6);
}

// Order p of V(s) = V∞ - C s^p from values v at three mesh scales s1 > s2 > s3: the root of
// (v2 - v1)/(v3 - v2) = (s1^p - s2^p)/(s2^p - s3^p), which increases with p (bisection).
double observed_order(const double v[3], const double s[3]) {
  const double ratio = (v[1] - v[0]) / (v[2] - v[1]);
  double lo = 0.5, hi = 12;
  for (int i = 0; i < 60; ++i) {
    const double p = (lo + hi) / 2;
    const double t1 = std::pow(s[0], p), t2 = std::pow(s[1], p), t3 = std::pow(s[2], p);
    ((t1 - t2) / (t2 - t3) < ratio ? lo : hi) = p;
  }
  return (lo + hi) / 2;
}

}  // namespace

TEST_CASE("calculix: P1 full element matches C3D4 on the sphere block", "[calculix][slow]") { check_same_displacements(1); }

TEST_CASE("calculix: P2 full element matches C3D10 on the sphere block", "[calculix][slow]") { check_same_displacements(2); }

TEST_CASE("calculix: default mean-dilatation P2 within 1 % of refined C3D10 at nu = 0.49", "[calculix][slow]") {
  const double nu = 0.49;
  const Layout layout = test::block_with_sphere(30, 1, 1.0, nu);
  const PressureCase default_case = pressure_case({layout, {}});
  const double dv_default = default_case.a.dot(cavsim_displacement(default_case, Volumetric::mean));

  // C3D10 locks mildly at ν = 0.49: its ΔV is still 0.6 % low on the finest mesh ccx solves
  // in this time budget (17k nodes; its direct solver takes ~45 s at 34k). So refine the
  // whole graded mesh (wall size and growth together, h ∝ s), check that the three levels
  // converge at the expected rate (ΔV is the compliance of the pressure load: O(h⁴) for P2),
  // and extrapolate. The top face is 14 mm from the cavity: keep it coarse.
  const double levels[3] = {1.0, 0.8, 0.7};
  double dv_ccx[3];
  std::ostringstream sequence;
  for (int i = 0; i < 3; ++i) {
    MeshRequest request{layout, {}};
    request.layout.mesh.volumetric = "full";
    request.layout.mesh.surface_size_mm = layout.mesh.size_mm;
    request.layout.mesh.cavity_size_mm *= levels[i];
    request.growth *= levels[i];
    const PressureCase pc = pressure_case(request);
    const test::CalculixResult ccx = ccx_displacement(pc);
    dv_ccx[i] = pc.a.dot(ccx.displacement_mm);
    sequence << " s " << levels[i] << ": " << dv_ccx[i] << " uL (" << pc.mesh.node_count() << " nodes, " << ccx.seconds << " s);";
  }
  const double order = observed_order(dv_ccx, levels);
  const double converged = dv_ccx[2] + (dv_ccx[2] - dv_ccx[1]) / (std::pow(levels[1] / levels[2], order) - 1);
  // π a³ p / μ with a = 1 mm, E = 1 MPa; a cube of 30 a changes it by < 0.1 % (../shared/VALIDATION.md, the project's validation notes).
  const double closed_form = test::kPi * kPressure_MPa * 2 * (1 + nu);
  INFO("ccx C3D10:" << sequence.str() << " observed order " << order << ", extrapolated " << converged << " uL");
  INFO("closed form (infinite body) " << closed_form << " uL; extrapolated C3D10 relative to it " << converged / closed_form - 1);
  INFO("cavsim default mean P2 (" << default_case.mesh.node_count() << " nodes): " << dv_default << " uL, relative to converged C3D10 "
                                  << dv_default / converged - 1 << ", to finest C3D10 " << dv_default / dv_ccx[2] - 1);
  // Measured (meshes are reproducible): order 3.47, extrapolated C3D10 +0.065 % from the
  // closed form, the default element −0.89 % from it and −0.18 % from the finest level.
  // C3D10 converges monotonically from below at an order near the theoretical 4, to the
  // closed form within the cube's 0.1 % plus the extrapolation's error; the default
  // element agrees with that converged C3D10 result to 1 %.
  CHECK(dv_ccx[0] < dv_ccx[1]);
  CHECK(dv_ccx[1] < dv_ccx[2]);
  CHECK(order > 2.5);
  CHECK(order < 5.0);
  CHECK(std::abs(converged / closed_form - 1) < 0.003);
  CHECK(std::abs(dv_default / converged - 1) < 0.01);
}
