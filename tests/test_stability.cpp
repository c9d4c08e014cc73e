// Numerical stability under stress: material, depth, wall and mesh extremes. Every case
// either converges (finite results, residual within tolerance) or fails with a
// NumericalError that says what did not converge; nothing non-finite comes out.
#include <catch2/catch.hpp>
#include <chrono>
#include <random>

#include "layouts/errors.hpp"
#include "sim/nonlinear_static.hpp"
#include "test_support.hpp"

using namespace cavsim;

namespace {

// Moves every interior corner node by `fraction` of its shortest edge in a seeded random
// direction and puts each mid-edge node back at the middle of its (moved) edge: straight
// but distorted elements, the surfaces and cavity walls untouched.
TetMesh distorted(TetMesh mesh, double fraction, unsigned seed) {
  const int n = mesh.node_count();
  std::vector<bool> on_surface(n, false);
  std::vector<const SurfacePatch*> patches{&mesh.touch_surface};
  for (const SurfacePatch& wall : mesh.cavities) patches.push_back(&wall);
  for (const SurfacePatch* patch : patches)
    for (int i = 0; i < patch->triangles.size(); ++i) on_surface[patch->triangles.data()[i]] = true;
  const Eigen::Vector3d lo = mesh.nodes_mm.rowwise().minCoeff(), hi = mesh.nodes_mm.rowwise().maxCoeff();
  for (int v = 0; v < n; ++v)
    for (int k = 0; k < 3; ++k)
      if (std::abs(mesh.nodes_mm(k, v) - lo[k]) < 1e-9 || std::abs(mesh.nodes_mm(k, v) - hi[k]) < 1e-9) on_surface[v] = true;
  std::vector<double> shortest(n, 1e300);
  for (int t = 0; t < mesh.tet_count(); ++t)
    for (int a = 0; a < 4; ++a)
      for (int b = a + 1; b < 4; ++b) {
        const double edge = (mesh.nodes_mm.col(mesh.tets(a, t)) - mesh.nodes_mm.col(mesh.tets(b, t))).norm();
        for (int v : {mesh.tets(a, t), mesh.tets(b, t)}) shortest[v] = std::min(shortest[v], edge);
      }
  std::mt19937 random(seed);
  std::normal_distribution<double> normal;
  std::vector<bool> corner(n, false);
  for (int t = 0; t < mesh.tet_count(); ++t)
    for (int a = 0; a < 4; ++a) corner[mesh.tets(a, t)] = true;
  for (int v = 0; v < n; ++v) {
    if (!corner[v] || on_surface[v]) continue;
    const Eigen::Vector3d direction(normal(random), normal(random), normal(random));
    mesh.nodes_mm.col(v) += fraction * shortest[v] * direction.normalized();
  }
  if (mesh.order == 2)
    for (int t = 0; t < mesh.tet_count(); ++t)
      for (int e = 0; e < 6; ++e) {
        const int m = mesh.tets(4 + e, t);
        if (!on_surface[m]) mesh.nodes_mm.col(m) = 0.5 * (mesh.nodes_mm.col(mesh.tets(kTet10Edges[e][0], t)) + mesh.nodes_mm.col(mesh.tets(kTet10Edges[e][1], t)));
      }
  mesh.quality = measure_quality(mesh);
  return mesh;
}

struct Outcome {
  bool converged = false;
  std::string failure;
  IndentResult result;
};

// A step budget keeps every case within about a minute: past it the solver must stop and
// say how far it got.
Outcome press(const Layout& layout, Model model, double depth_mm, int max_depth_steps = 60, double distortion = 0) {
  TetMesh mesh = test::mesh_of(layout, {Footprint{{8, 8}, 3, 0}});
  if (distortion > 0) {
    // Whether a draw inverts an element depends on the mesh (which moves with the mesher's
    // build): the first of a fixed sequence of seeds whose distortion inverts none.
    TetMesh moved;
    for (unsigned seed = 7; seed < 17; ++seed) {
      moved = distorted(mesh, distortion, seed);
      if (moved.quality.inverted_elements == 0) break;
    }
    REQUIRE(moved.quality.inverted_elements == 0);
    mesh = std::move(moved);
  }
  const NonlinearBody body(mesh, layout.material, Volumetric::mean, model);
  NewtonSettings settings;
  settings.max_depth_steps = max_depth_steps;
  settings.max_contact_updates = 10;
  Outcome out;
  const auto start = std::chrono::steady_clock::now();
  try {
    out.result = indent_flat_punch_nonlinear(body, {8, 8}, 3, {IndentControl::Kind::depth, depth_mm}, settings);
    out.converged = true;
  } catch (const NumericalError& e) {
    out.failure = e.what();
  }
  std::fprintf(stderr, "press %s E %g nu %g depth %g nodes %d: %.1f s %s, %d elements folded at a node\n", model_name(model).c_str(),
               layout.material.youngs_modulus_MPa, layout.material.poisson_ratio, depth_mm, mesh.node_count(),
               std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), out.converged ? "ok" : out.failure.c_str(),
               out.result.folded_elements);
  return out;
}

void check_sound(const Outcome& o, const std::string& label) {
  INFO(label << (o.converged ? ": converged" : ": failed: " + o.failure));
  if (o.converged) {
    CHECK(std::isfinite(o.result.force_N));
    CHECK(o.result.force_N > 0);
    CHECK(o.result.displacement_mm.allFinite());
    for (double v : o.result.volume_change_uL) CHECK(std::isfinite(v));
    CHECK(o.result.residual_N <= 1e-8 * o.result.force_N);
  } else {
    // The message names what failed.
    const bool named = o.failure.find("no convergence") != std::string::npos || o.failure.find("collapses") != std::string::npos ||
                       o.failure.find("not positive definite") != std::string::npos || o.failure.find("inverted") != std::string::npos ||
                       o.failure.find("no equilibrium beyond") != std::string::npos;
    CHECK(named);
  }
}

}  // namespace

TEST_CASE("stability: Poisson ratio from 0.3 to 0.4999, both models", "[slow][stability]") {
  for (Model model : {Model::neohookean, Model::corotational})
    for (double nu : {0.3, 0.45, 0.49, 0.499, 0.4999}) {
      const Outcome o = press(test::shallow_cavity_block(0.5, nu, 2.0, 1.5), model, 0.6);  // 10 % of the thickness
      check_sound(o, model_name(model) + " nu " + std::to_string(nu));
      if (nu <= 0.49) CHECK(o.converged);  // the working range must converge
    }
}

TEST_CASE("stability: Young's modulus over five decades scales the force exactly", "[slow][stability]") {
  // Depth control: the displacement field does not depend on E, the force is proportional.
  const Outcome soft = press(test::shallow_cavity_block(1e-3, 0.45, 2.0, 1.5), Model::neohookean, 0.6);
  const Outcome stiff = press(test::shallow_cavity_block(1e2, 0.45, 2.0, 1.5), Model::neohookean, 0.6);
  REQUIRE(soft.converged);
  REQUIRE(stiff.converged);
  CHECK(stiff.result.force_N / soft.result.force_N == Approx(1e5).epsilon(1e-6));
  CHECK(stiff.result.volume_change_uL[0] == Approx(soft.result.volume_change_uL[0]).epsilon(1e-6));
}

TEST_CASE("stability: depths to 30 % of the thickness, walls down to 0.5 mm, coarse meshes", "[slow][stability]") {
  for (Model model : {Model::neohookean, Model::corotational})
    check_sound(press(test::shallow_cavity_block(0.5, 0.45, 2.0, 1.5), model, 0.3 * 6, 12), model_name(model) + " depth 30 %");
  for (double wall : {1.0, 0.5}) check_sound(press(test::shallow_cavity_block(0.5, 0.45, wall), Model::neohookean, 0.6, 20), "wall " + std::to_string(wall));
  check_sound(press(test::shallow_cavity_block(0.5, 0.45, 2.0, 2.0), Model::corotational, 0.6, 20), "coarse mesh");
}

TEST_CASE("stability: distorted meshes give the answer of the regular one within the discretisation error", "[slow][stability]") {
  // Interior nodes moved by 20 % of their shortest edge. The continuum answer is the same;
  // the two discretisations differ by their errors (measured: 0.1 to 0.15 %), under 0.5 %.
  const Layout layout = test::shallow_cavity_block(0.5, 0.45, 2.0);
  for (Model model : {Model::linear, Model::corotational, Model::neohookean}) {
    const Outcome regular = press(layout, model, 0.6, 20), moved = press(layout, model, 0.6, 20, 0.2);
    check_sound(regular, model_name(model) + " regular mesh");
    check_sound(moved, model_name(model) + " distorted mesh");
    REQUIRE(regular.converged);
    REQUIRE(moved.converged);
    CHECK(moved.result.force_N == Approx(regular.result.force_N).epsilon(0.005));
    CHECK(moved.result.volume_change_uL[0] == Approx(regular.result.volume_change_uL[0]).epsilon(0.005));
  }
}
