// Finite-strain flat-punch indentation: consistency with the linear model at small depth,
// force control, unilateral contact, and clear failures.
#include <catch2/catch.hpp>
#include <unistd.h>
#include <filesystem>
#include <fstream>
#include <iomanip>

#include "sim/friction.hpp"
#include "sim/indentation_sweep.hpp"
#include "sim/inverse.hpp"
#include "sim/nonlinear_static.hpp"
#include "sim/punch_wall.hpp"
#include "sim/touch_compliance.hpp"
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

// punch_block() meshed with linear tets (surface elements 1 mm) at ν = 0.3: every contact
// node of a flat punch carries a positive normal reaction, and friction alone makes the
// linear model's press nonlinear.
Layout linear_tet_punch_block() {
  Layout layout = punch_block();
  layout.material.poisson_ratio = 0.3;
  layout.mesh.order = 1;
  layout.mesh.surface_size_mm = 1;
  validate_layout(layout);
  return layout;
}

// A press at depth_mm under the 6 mm punch at the block's centre, then the press by force of
// its reaction: the same depth, force and cavity volume.
void check_force_control_round_trip(const NonlinearBody& body, double depth_mm) {
  const IndentResult by_depth = indent_flat_punch_nonlinear(body, {10, 10}, 3, {IndentControl::Kind::depth, depth_mm});
  INFO(model_name(body.model()) << ": F(" << depth_mm << " mm) = " << by_depth.force_N << " N");
  const IndentResult by_force = indent_flat_punch_nonlinear(body, {10, 10}, 3, {IndentControl::Kind::force, by_depth.force_N});
  CHECK(by_force.force_N == Approx(by_depth.force_N).epsilon(1e-8));
  CHECK(by_force.depth_mm == Approx(depth_mm).epsilon(1e-6));
  CHECK(by_force.volume_change_uL[0] == Approx(by_depth.volume_change_uL[0]).epsilon(1e-5));
}
// A 6 mm sphere pressed 1.2 mm into punch_block() with the neo-Hookean model or another
// (the surface slopes by up to 0.5 under it), the touch-surface nodes, and a node's signed
// distance (mm, negative inside) from the sphere of a press.
struct SpherePressOnBlock {
  static constexpr double radius_mm = 6, depth_mm = 1.2;
  explicit SpherePressOnBlock(Model model = Model::neohookean) : body(mesh, layout.material, Volumetric::mean, model) {}
  Layout layout = punch_block();
  TetMesh mesh = test::mesh_of(layout, {Footprint{{10, 10}, 3, 0}});
  NonlinearBody body;
  IndentResult by_depth = indent_rigid_nonlinear(body, {10, 10}, RigidIndenter::sphere(radius_mm), {IndentControl::Kind::depth, depth_mm});
  std::vector<int> touch = touch_nodes_in_region(mesh, {0, 0}, {20, 20}, 0);
  double distance_mm(const IndentResult& press, int node) const {
    const Eigen::Vector3d x = mesh.nodes_mm.col(node) + press.displacement_mm.segment<3>(3 * node);
    return (x - Eigen::Vector3d(10, 10, 8 - press.depth_mm + radius_mm)).norm() - radius_mm;
  }
};

// Settings of the small sweeps below: a 3 × 3 map lattice, one process, calibrated or not.
SweepSettings small_sweep_settings(bool calibrate_level_depths) {
  SweepSettings settings;
  settings.map_nx = settings.map_ny = 3;
  settings.jobs = 1;
  settings.calibrate_level_depths = calibrate_level_depths;
  return settings;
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
  check_force_control_round_trip(NonlinearBody(mesh, layout.material, Volumetric::mean, Model::neohookean), 0.4);
}

TEST_CASE("the Newton log has one line per iteration and per load step attempt of the press", "[sim][nonlinear]") {
  const Layout layout = punch_block();
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{10, 10}, 3, 0}});
  const NonlinearBody body(mesh, layout.material, Volumetric::mean, Model::neohookean);
  int iterations = 0, steps = 0, converged_steps = 0;
  NewtonSettings settings;
  settings.log = [&](const std::string& line) {
    iterations += line.rfind("  iteration ", 0) == 0;
    steps += line.rfind("load step ", 0) == 0;
    converged_steps += line.find(", converged") != std::string::npos;
  };
  const IndentResult press = indent_flat_punch_nonlinear(body, {10, 10}, 3, {IndentControl::Kind::depth, 0.9}, settings);
  CHECK(iterations == press.newton_iterations);
  CHECK(converged_steps == press.depth_steps);
  CHECK(steps >= press.depth_steps);
  CHECK(press.newton_iterations > press.depth_steps);  // the counts are not trivially one per step
}

TEST_CASE("force control recovers the depth of a press at 11 % of the thickness, both models", "[sim][nonlinear]") {
  // The depth is an unknown of the Newton solve (no secant on it), so the force-depth
  // curve may bend either way (both soften here, the corotational more). The depth
  // stays clear of the sharp rim's fold, which moves with the mesh (1.2 to 1.4 mm seen).
  const Layout layout = punch_block();
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{10, 10}, 3, 0}});
  for (Model model : {Model::corotational, Model::neohookean}) check_force_control_round_trip(NonlinearBody(mesh, layout.material, Volumetric::mean, model), 0.9);
}

TEST_CASE("preconditioning with the last factorisation gives the press of a factorisation per tangent, with fewer factorisations", "[sim][nonlinear]") {
  const Layout layout = linear_tet_punch_block();
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{10, 10}, 3, 0}});
  // Both converge to a residual of 1e-10 of the reaction, so that they agree to about the
  // conditioning times that, whatever their paths.
  NewtonSettings reused;
  reused.residual_tolerance = 1e-10;
  NewtonSettings every_tangent = reused;
  every_tangent.reuse_factorization = false;
  for (Model model : {Model::corotational, Model::neohookean})
    for (IndentControl control : {IndentControl{IndentControl::Kind::depth, 0.9}, IndentControl{IndentControl::Kind::force, 2.0}}) {
      const NonlinearBody body(mesh, layout.material, Volumetric::full, model);
      const IndentResult slow = indent_flat_punch_nonlinear(body, {10, 10}, 3, control, every_tangent);
      const IndentResult fast = indent_flat_punch_nonlinear(body, {10, 10}, 3, control, reused);
      INFO(model_name(model) << (control.kind == IndentControl::Kind::depth ? ", depth" : ", force") << ": factorisations " << fast.factorizations << " (reused) vs "
                             << slow.factorizations << ", Newton iterations " << fast.newton_iterations << " vs " << slow.newton_iterations);
      CHECK(slow.factorizations >= slow.newton_iterations);
      CHECK(fast.factorizations < slow.factorizations);
      CHECK(fast.force_N == Approx(slow.force_N).epsilon(1e-8));
      CHECK(fast.depth_mm == Approx(slow.depth_mm).epsilon(1e-8));
      CHECK(fast.volume_change_uL[0] == Approx(slow.volume_change_uL[0]).epsilon(1e-7));
      CHECK((fast.displacement_mm - slow.displacement_mm).cwiseAbs().maxCoeff() <= 1e-8 * slow.displacement_mm.cwiseAbs().maxCoeff());
    }
  // Coulomb friction: after each update of the lagged normal forces the last factor
  // preconditions the next solve (3 factorisations in 22 iterations, against one per
  // iteration; 14 in 39 iterations when every update factorised afresh, before the loose
  // solves until the updates settle). The loose solves, at 1e4 × the residual tolerance
  // asked here, make the same contact and normal-force decisions on both paths: with an
  // absolute 1e-4 they did not, and the forces ended 6e-12 apart.
  const NonlinearBody body(mesh, layout.material, Volumetric::full, Model::linear);
  const RigidIndenter rough = RigidIndenter::flat(3, 0, false, 0.3);
  const IndentControl to_depth{IndentControl::Kind::depth, 0.05};
  const IndentResult slow = indent_rigid_nonlinear(body, {10, 10}, rough, to_depth, every_tangent);
  const IndentResult fast = indent_rigid_nonlinear(body, {10, 10}, rough, to_depth, reused);
  INFO("friction: factorisations " << fast.factorizations << " (reused) vs " << slow.factorizations << ", Newton iterations " << fast.newton_iterations << " vs "
                                   << slow.newton_iterations << ", force " << std::setprecision(15) << fast.force_N << " vs " << slow.force_N);
  CHECK(4 * fast.factorizations < slow.factorizations);
  CHECK(fast.force_N == Approx(slow.force_N).epsilon(1e-12));
}

TEST_CASE("a press that needs more Newton iterations than its budget fails, naming the budget and the state reached", "[sim][nonlinear]") {
  const Layout layout = linear_tet_punch_block();
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{10, 10}, 3, 0}});
  const NonlinearBody body(mesh, layout.material, Volumetric::full, Model::neohookean);
  NewtonSettings unlimited;
  const IndentResult r = indent_flat_punch_nonlinear(body, {10, 10}, 3, {IndentControl::Kind::depth, 0.9}, unlimited);
  NewtonSettings budget;
  budget.max_total_iterations = r.newton_iterations - 1;
  CHECK_THROWS_WITH(indent_flat_punch_nonlinear(body, {10, 10}, 3, {IndentControl::Kind::depth, 0.9}, budget),
                    Catch::Contains("budget of " + std::to_string(r.newton_iterations - 1) + " Newton iterations"));
  budget.max_total_iterations = r.newton_iterations;
  CHECK(indent_flat_punch_nonlinear(body, {10, 10}, 3, {IndentControl::Kind::depth, 0.9}, budget).force_N == Approx(r.force_N).epsilon(1e-12));
}

TEST_CASE("a corotational press that flattens a cavity fails naming the cavity whose walls meet", "[sim][nonlinear][slow]") {
  // The test block with a capsule of radius 1 mm along x, its roof 1.5 mm under the
  // surface, pressed 1.2 mm (15 % of the thickness) by the 6 mm punch: the roof comes down
  // on the floor in the second load step (42 s). The sphere of punch_block() meets its
  // walls at 2.1 mm, 26 % of the thickness, in 12 load steps (100 s; without the punch's
  // side wall that press met a limit point at 1.398 mm, the surface beside the rim folding
  // into the punch). The limit-point message is tested by the CLI's collapsing press.
  Layout layout = punch_block();
  layout.cavities[0] = {"tube", Cavity::Shape::cylinder, {4, 10, 5.5}, {16, 10, 5.5}, 1.0};
  validate_layout(layout);
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{10, 10}, 3, 0}});
  CHECK_THROWS_WITH(indent_flat_punch_nonlinear(NonlinearBody(mesh, layout.material, Volumetric::mean, Model::corotational), {10, 10}, 3,
                                                {IndentControl::Kind::depth, 1.2}),
                    Catch::Contains("the walls of cavity tube meet") && Catch::Contains("self-contact is not modelled"));
}

TEST_CASE("the volume rate per force of a press path matches central differences along it", "[sim][nonlinear][derivative]") {
  const Layout layout = linear_tet_punch_block();
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{10, 10}, 3, 0}});
  const NonlinearBody body(mesh, layout.material, Volumetric::full, Model::corotational);
  PressPath path(body, {10, 10}, RigidIndenter::flat(3));
  const double force = path.press_to({IndentControl::Kind::depth, 0.6}).force_N;
  const double rate = path.volume_rate_uL_per_N()[0];
  const double h = 1e-3 * force;
  const double above = path.press_to({IndentControl::Kind::force, force + h}).volume_change_uL[0];
  const double below = path.press_to({IndentControl::Kind::force, force - h}).volume_change_uL[0];
  const double central = (above - below) / (2 * h);
  INFO("F = " << force << " N, dV/dF = " << rate << " uL/N, central difference " << central);
  CHECK(rate == Approx(central).epsilon(1e-5));
  // The finite-strain rate differs from the linear one at this depth (7.5 % of the thickness).
  const LinearBody linear = make_linear_body(mesh, layout.material, Volumetric::full);
  const IndentResult small = indent_flat_punch(linear, {10, 10}, 3, {IndentControl::Kind::force, 1.0});
  CHECK(std::abs(rate / small.volume_change_uL[0] - 1) > 1e-3);
}

TEST_CASE("a press path unloads to rest by depth and by force, and loads again", "[sim][nonlinear]") {
  // The elastic body has no memory: at depth 0 (and at force 0) it is at rest, u = 0. Near
  // no load the reactions vanish, so the residual test needs its round-off floor; force 0
  // is the rest state itself (the contact set would empty on the way).
  const Layout layout = linear_tet_punch_block();
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{10, 10}, 3, 0}});
  const NonlinearBody body(mesh, layout.material, Volumetric::full, Model::corotational);
  PressPath by_depth(body, {10, 10}, RigidIndenter::flat(3));
  const IndentResult loaded = by_depth.press_to({IndentControl::Kind::depth, 0.3});
  const IndentResult unloaded = by_depth.press_to({IndentControl::Kind::depth, 0.0});
  CHECK(std::abs(unloaded.force_N) < 1e-9 * loaded.force_N);
  CHECK(unloaded.displacement_mm.cwiseAbs().maxCoeff() < 1e-9);
  PressPath by_force(body, {10, 10}, RigidIndenter::flat(3));
  const IndentResult pressed = by_force.press_to({IndentControl::Kind::force, 1.0});
  by_force.press_to({IndentControl::Kind::force, 0.0});
  const IndentResult again = by_force.press_to({IndentControl::Kind::force, 1.0});
  CHECK(again.depth_mm == Approx(pressed.depth_mm).epsilon(1e-7));
}

TEST_CASE("nonlinear force inversion recovers the force of a finite-strain press from its volumes", "[sim][nonlinear][inverse]") {
  // On the block of linear tets (1.4 s; 55 s on the quadratic block): the corotational
  // press to 0.8 mm carries 3.811 N, the linear model reads its volume as 4.578 N.
  const Layout layout = linear_tet_punch_block();
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{10, 10}, 3, 0}});
  const NonlinearBody body(mesh, layout.material, Volumetric::full, Model::corotational);
  const IndentResult truth = indent_flat_punch_nonlinear(body, {10, 10}, 3, {IndentControl::Kind::depth, 0.8});
  const Eigen::VectorXd measured = Eigen::Map<const Eigen::VectorXd>(truth.volume_change_uL.data(), 1);
  // Start from the linear model's answer, as the command does.
  const LinearBody linear = make_linear_body(mesh, layout.material, Volumetric::full);
  const IndentResult unit = indent_flat_punch(linear, {10, 10}, 3, {IndentControl::Kind::force, 1.0});
  const double linear_force = measured[0] / unit.volume_change_uL[0];
  INFO("true force " << truth.force_N << " N, linear estimate " << linear_force << " N");
  CHECK(std::abs(linear_force / truth.force_N - 1) > 0.01);  // the linear model is off here
  PressPath path(body, {10, 10}, RigidIndenter::flat(3));
  IndentResult press;
  const Inversion found = force_at_nonlinear(path, {10, 10}, measured, VolumeNoise{}, linear_force, &press);
  CHECK(found.force_N == Approx(truth.force_N).epsilon(1e-5));
  CHECK(press.depth_mm == Approx(truth.depth_mm).epsilon(1e-4));
  CHECK(found.predicted_uL[0] == Approx(measured[0]).epsilon(1e-6));
  CHECK(found.iterations <= 6);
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

TEST_CASE("a rigid sphere on a thick block follows Hertz: force, exponent and contact radius", "[sim][validation][slow]") {
  // Hertz: F = 4/3 E* R^1/2 δ^3/2, contact radius a = (R δ)^1/2, E* = E / (1 − ν²). The
  // block is 33 contact radii thick, so the bonded base changes F by about 1 %.
  Layout layout = test::block_with_sphere(26, 1.0, 1.0, 0.3);
  layout.body.size_mm[2] = 13;
  layout.cavities[0].from_mm = layout.cavities[0].to_mm = {4, 4, 3};  // far from the contact
  layout.indenter = {Indenter::Shape::sphere, 12.5, 0, 4.0};
  layout.mesh.size_mm = 4;
  layout.mesh.surface_size_mm = 2;
  layout.mesh.cavity_size_mm = 1;
  validate_layout(layout);
  const double radius = 4.0, modulus = 1.0 / (1 - 0.3 * 0.3);
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{13, 13}, 0.3, 0.04}, Footprint{{13, 13}, 0.6, 0.04}});
  const NonlinearBody body(mesh, layout.material, Volumetric::mean, Model::linear);
  const RigidIndenter sphere = RigidIndenter::sphere(radius);
  double force[2];
  const double depths[2] = {0.02, 0.04};
  for (int i = 0; i < 2; ++i) {
    const IndentResult r = indent_rigid_nonlinear(body, {13, 13}, sphere, {IndentControl::Kind::depth, depths[i]});
    force[i] = r.force_N;
    const double hertz = 4.0 / 3.0 * modulus * std::sqrt(radius) * std::pow(depths[i], 1.5);
    INFO("depth " << depths[i] << ": force " << r.force_N << " N, Hertz " << hertz << " N, contact area " << r.contact_area_mm2 << " mm2");
    CHECK(r.force_N == Approx(hertz).epsilon(0.05));
    // The contact set is found node by node, and each contact node counts with its share of
    // the surface, so the edge of the area lies halfway to the first free node: π a² within
    // 10 % (+3.8 % and +3.2 %; counting whole triangles only gave +5 % and −12 %).
    CHECK(r.contact_area_mm2 == Approx(test::kPi * radius * depths[i]).epsilon(0.1));
  }
  CHECK(std::log(force[1] / force[0]) / std::log(2.0) == Approx(1.5).epsilon(0.03));
}

TEST_CASE("an indenter's nearest surface point lies on its profile, with the profile's normal (central differences of the height)", "[sim][derivative]") {
  const RigidIndenter indenters[] = {RigidIndenter::sphere(6), RigidIndenter::flat(3, 1)};
  const double h = 1e-6;
  for (const RigidIndenter& indenter : indenters)
    for (const double rho : {0.0, 0.7, 1.9, 2.2, 2.6, 2.95})
      for (const double offset : {-0.3, 0.0, 0.2}) {
        // A point off the profile along its normal comes back to the profile point.
        const double slope = (indenter.height_mm(rho + h) - indenter.height_mm(std::abs(rho - h))) / (2 * h);  // the profile is even in rho
        const double norm = std::hypot(slope, 1.0), n_rho = -slope / norm, n_zeta = 1 / norm;  // into the indenter
        const RigidIndenter::ProfilePoint p = indenter.closest_point(rho - offset * n_rho, indenter.height_mm(rho) - offset * n_zeta);
        INFO((indenter.shape == RigidIndenter::Shape::sphere ? "sphere" : "rounded rim") << " at rho " << rho << ", offset " << offset);
        CHECK(p.rho_mm == Approx(rho).margin(1e-9));
        CHECK(p.zeta_mm == Approx(indenter.height_mm(rho)).margin(1e-9));
        CHECK(p.normal_rho == Approx(n_rho).margin(1e-6));
        CHECK(p.normal_zeta == Approx(n_zeta).margin(1e-6));
      }
  // Above a rounded rim's quarter circle the side wall is nearest: normal radial, inward.
  const RigidIndenter::ProfilePoint wall = RigidIndenter::flat(3, 1).closest_point(3.2, 1.5);
  CHECK(wall.rho_mm == 3);
  CHECK(wall.zeta_mm == 1.5);
  CHECK(wall.normal_rho == -1);
}

TEST_CASE("frictionless contact on a sphere: the touching nodes lie on it and their reactions are normal to it", "[sim][nonlinear]") {
  // The contact conditions themselves, at a depth where the surface slopes by up to 0.5
  // under the sphere: no gap and no penetration, a compressive normal reaction (in sum: the
  // corner nodes of quadratic triangles carry tensile shares of a compressive pressure),
  // and no tangential one. (Until 2026-12-18 a contact node kept a height and slid horizontally,
  // which left a horizontal reaction of up to half the normal one here.)
  const SpherePressOnBlock press;
  const IndentResult& r = press.by_depth;
  Eigen::VectorXd internal;
  press.body.evaluate(r.displacement_mm, internal, nullptr);
  const Eigen::Vector3d center(10, 10, 8 - press.depth_mm + press.radius_mm);
  int touching = 0;
  double largest_tangential = 0, largest_gap = 0, deepest = 0, vertical_sum = 0, normal_sum = 0;
  for (int v : press.touch) {
    const Eigen::Vector3d out_of_sphere = (press.mesh.nodes_mm.col(v) + r.displacement_mm.segment<3>(3 * v) - center).normalized();
    const Eigen::Vector3d f = internal.segment<3>(3 * v);
    const double distance = press.distance_mm(r, v);
    deepest = std::min(deepest, distance);
    if (f.norm() < 1e-9 * r.force_N) continue;  // a free node: in equilibrium
    ++touching;
    largest_gap = std::max(largest_gap, std::abs(distance));
    largest_tangential = std::max(largest_tangential, (f - f.dot(out_of_sphere) * out_of_sphere).norm() / f.norm());
    normal_sum += f.dot(out_of_sphere);
    vertical_sum -= f[2];
  }
  INFO(touching << " touching nodes, force " << r.force_N << " N, gap " << largest_gap << " mm, deepest " << deepest << " mm, tangential/normal " << largest_tangential);
  CHECK(touching == r.contact_nodes);
  CHECK(largest_gap < 1e-6);
  CHECK(deepest > -1e-6);
  CHECK(largest_tangential < 1e-7);
  CHECK(vertical_sum == Approx(r.force_N).epsilon(1e-9));
  CHECK(normal_sum > r.force_N);  // the normal reactions are compressive and lean outward
  // The slope at the contact edge is what makes the test: the contact radius exceeds a half
  // of the sphere radius's square-root law (a² ≈ R δ) by construction of the depth.
  CHECK(r.contact_area_mm2 > 0.5 * test::kPi * press.radius_mm * press.depth_mm);
}

TEST_CASE("bonded contact on a sphere: load steps converge, and every touching node stays where it stuck", "[sim][nonlinear]") {
  // Bonded contact depends on the path (a node sticks where it touched), so the press is
  // loaded in steps of at most a twentieth of the depth. Halving the steps (a path of 40
  // steps of a fortieth) changes the force by 0.04 % on this block of linear tets
  // (3.43527 N in 20 steps, 3.43394 N in 40; on the quadratic block at ν = 0.45, 0.07 to
  // 0.08 %, one step 13 to 15 % below, at 15 times the cost).
  // Each step is predicted from the last, which moves a node off the x, y where it stuck:
  // it must still be held at the sphere's height there (until 2026-12-18 its height was
  // taken where the predictor put it).
  const Layout layout = linear_tet_punch_block();
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{10, 10}, 3, 0}});
  const NonlinearBody body(mesh, layout.material, Volumetric::full, Model::linear);
  const double radius = 6, depth = 1.2;
  const RigidIndenter bonded = RigidIndenter::sphere(radius, true);
  const IndentResult r = indent_rigid_nonlinear(body, {10, 10}, bonded, {IndentControl::Kind::depth, depth});
  Eigen::VectorXd internal;
  body.evaluate(r.displacement_mm, internal, nullptr);
  const Eigen::Vector3d center(10, 10, 8 - depth + radius);
  int touching = 0;
  double largest_gap = 0;
  for (int v : touch_nodes_in_region(mesh, {0, 0}, {20, 20}, 0)) {
    if (internal.segment<3>(3 * v).norm() < 1e-9 * r.force_N) continue;  // free: in equilibrium
    ++touching;
    largest_gap = std::max(largest_gap, std::abs((mesh.nodes_mm.col(v) + r.displacement_mm.segment<3>(3 * v) - center).norm() - radius));
  }
  PressPath path(body, {10, 10}, bonded);
  IndentResult fine;
  for (int move = 20; move <= 40; ++move) fine = path.press_to({IndentControl::Kind::depth, depth * move / 40});
  const double frictionless = indent_rigid_nonlinear(body, {10, 10}, RigidIndenter::sphere(radius), {IndentControl::Kind::depth, depth}).force_N;
  INFO(r.depth_steps << " load steps: " << r.force_N << " N, " << touching << " touching nodes, largest gap " << largest_gap << " mm; " << fine.depth_steps
                     << " steps: " << fine.force_N << " N; frictionless " << frictionless << " N");
  CHECK(r.depth_steps >= 20);
  CHECK(touching == r.contact_nodes);
  CHECK(largest_gap < 1e-9);
  CHECK(fine.depth_steps == 40);
  CHECK(r.force_N == Approx(fine.force_N).epsilon(1e-3));
  CHECK(r.force_N > frictionless);  // no slip stiffens the contact
}

TEST_CASE("force control on a sphere reaches the force of a depth press in one force step", "[sim][nonlinear][slow]") {
  // Force control moves the contact nodes along their normals with the depth. The press by
  // the force found reaches that force exactly, penetrates nowhere and finds the depth
  // (292 contact nodes by depth, 294 by force: at the edge of a Hertzian contact the
  // pressure vanishes, and a node there may touch or not). Judged on the sum of the
  // reactions over each node's patch, the release rule had more than one fixed point there,
  // and the two presses differed by a tenth of a percent in depth (304 against 375 nodes
  // with the neo-Hookean model). The contact conditions do not depend on the material law:
  // the small-strain one (a constant tangent) presses the same curved contact in two
  // thirds of the time. The force step starts from the Hertz estimate of its depth and
  // contact set: without it the first Newton step overshot from the pre-press's few nodes,
  // the frictionless set swung for many updates (two halved steps, 31 s instead of 7).
  // (Coulomb friction on a sphere: the test of its own below.)
  const SpherePressOnBlock press(Model::linear);
  const IndentControl by_force{IndentControl::Kind::force, press.by_depth.force_N};
  const auto deepest_mm = [&](const IndentResult& r) {
    double deepest = 0;
    for (int v : press.touch) deepest = std::min(deepest, press.distance_mm(r, v));
    return deepest;
  };
  const IndentResult frictionless = indent_rigid_nonlinear(press.body, {10, 10}, RigidIndenter::sphere(press.radius_mm), by_force);
  INFO("frictionless by force: depth " << frictionless.depth_mm << " mm, " << frictionless.contact_nodes << " contact nodes (by depth "
                                       << press.by_depth.contact_nodes << "), deepest " << deepest_mm(frictionless) << " mm, " << frictionless.depth_steps
                                       << " load steps");
  CHECK(frictionless.depth_steps == 2);  // the depth pre-press until a few nodes touch, then one force step
  CHECK(frictionless.force_N == Approx(press.by_depth.force_N).epsilon(1e-8));
  CHECK(deepest_mm(frictionless) > -1e-6);
  CHECK(frictionless.depth_mm == Approx(press.depth_mm).epsilon(1e-4));
}

TEST_CASE("a sphere's contact set that swings at its edge is held, and the press by force to its force finds its depth", "[sim][nonlinear]") {
  // At the edge of a curved contact the pressure vanishes: a node there whose recovered
  // pressure is slightly negative is released, penetrates once free, and is added again,
  // with its neighbours by turns (the 6 mm sphere pressed 1 mm into the block: 318, 303,
  // 318, 304 ... nodes). Three swings in a row hold the union of the last three sets. The
  // press by force then finds the same depth: the rule has one answer up to that ring.
  const Layout layout = punch_block();
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{10, 10}, 3, 0}, Footprint{{10, 10}, 1.5, 0}});
  const NonlinearBody body(mesh, layout.material, Volumetric::mean, Model::linear);
  const RigidIndenter sphere = RigidIndenter::sphere(6);
  NewtonSettings settings;
  int held = 0;
  settings.log = [&](const std::string& line) { held += line.find("contact set cycles") != std::string::npos; };
  const IndentResult by_depth = indent_rigid_nonlinear(body, {10, 10}, sphere, {IndentControl::Kind::depth, 1.0}, settings);
  const IndentResult by_force = indent_rigid_nonlinear(body, {10, 10}, sphere, {IndentControl::Kind::force, by_depth.force_N});
  INFO("by depth " << by_depth.force_N << " N, " << by_depth.contact_nodes << " contact nodes, " << held << " sets held; by force " << by_force.depth_mm << " mm, "
                   << by_force.contact_nodes << " contact nodes");
  CHECK(held >= 1);
  // The converged step on a held set is judged by the rule it escaped: the union of the
  // cycle's sets leaves no free node inside the sphere, and holds the nodes by which the
  // sets swung (about 15 of ~320), which the rule would release again.
  CHECK(by_depth.held_contact.load_steps >= 1);
  CHECK(by_depth.held_contact.load_steps <= held);
  CHECK(by_depth.held_contact.max_penetration_mm == 0);
  CHECK(by_depth.held_contact.max_nodes_to_release > 0);
  CHECK(by_depth.held_contact.max_nodes_to_release < 0.1 * by_depth.contact_nodes);
  CHECK(by_force.depth_mm == Approx(1.0).epsilon(1e-4));
  CHECK(std::abs(by_force.contact_nodes - by_depth.contact_nodes) <= 0.02 * by_depth.contact_nodes);
}

TEST_CASE("a rounded punch rim presses between the sharp punches of its flat and full radius", "[sim][nonlinear][slow]") {
  const Layout layout = punch_block();
  // Rim rounded by 1.5 mm: flat out to 1.5 mm, in contact further out as it presses 0.3 mm.
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{10, 10}, 3, 0}, Footprint{{10, 10}, 1.5, 0}});
  const NonlinearBody body(mesh, layout.material, Volumetric::mean, Model::linear);
  const IndentControl control{IndentControl::Kind::depth, 0.3};
  const IndentResult rounded = indent_rigid_nonlinear(body, {10, 10}, RigidIndenter::flat(3, 1.5), control);
  const double inner = indent_rigid_nonlinear(body, {10, 10}, RigidIndenter::flat(1.5), control).force_N;
  const double outer = indent_rigid_nonlinear(body, {10, 10}, RigidIndenter::flat(3), control).force_N;
  INFO("sharp 1.5 mm: " << inner << " N, rounded: " << rounded.force_N << " N, sharp 3 mm: " << outer << " N, rounded contact " << rounded.contact_area_mm2 << " mm2");
  CHECK(1.05 * inner < rounded.force_N);
  CHECK(rounded.force_N < 0.95 * outer);
  CHECK(rounded.contact_area_mm2 > test::kPi * 1.5 * 1.5);
  CHECK(rounded.contact_area_mm2 < test::kPi * 3 * 3);
  // The contact-set solver on the linear model reproduces the one-solve nodal punch.
  const LinearBody linear = make_linear_body(mesh, layout.material, Volumetric::mean);
  CHECK(outer == Approx(indent_flat_punch(linear, {10, 10}, 3, control).force_N).epsilon(1e-6));
}

TEST_CASE("a bonded flat punch is stiffer than a frictionless one by Mossakovskii's factor", "[sim][validation][slow]") {
  // Rigid flat punch on a half-space: bonded (no slip) over frictionless force at equal
  // depth is (1 − ν) ln(3 − 4ν) / (1 − 2ν): ln 3 = 1.0986 at ν = 0, 1 as ν → 0.5. A punch of
  // radius 1.5 mm on a 15 mm block approximates the half-space.
  Layout layout = test::block_with_sphere(30, 1.0, 1.0, 0.0);
  layout.body.size_mm[2] = 15;
  layout.cavities[0].from_mm = layout.cavities[0].to_mm = {4, 4, 3};
  layout.mesh.size_mm = 4;
  layout.mesh.surface_size_mm = 2;
  layout.mesh.cavity_size_mm = 1;
  validate_layout(layout);
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{15, 15}, 1.5, 0.08}});
  const NonlinearBody body(mesh, layout.material, Volumetric::mean, Model::linear);
  const IndentControl control{IndentControl::Kind::depth, 0.01};
  const double slipping = indent_rigid_nonlinear(body, {15, 15}, RigidIndenter::flat(1.5), control).force_N;
  const double bonded = indent_rigid_nonlinear(body, {15, 15}, RigidIndenter::flat(1.5, 0, true), control).force_N;
  INFO("frictionless " << slipping << " N, bonded " << bonded << " N");
  CHECK(bonded / slipping == Approx(std::log(3.0)).epsilon(0.03));
  // Sneddon's half-space force 2 a E δ / (1 − ν²) is a lower bound: the fixed base of a
  // finite block can only stiffen it (measured +8 % at a/h = 0.1).
  CHECK(slipping > 2 * 1.5 * 1.0 * 0.01);
  CHECK(slipping < 1.15 * 2 * 1.5 * 1.0 * 0.01);
}

TEST_CASE("the punch wall penalty: gradient matches central differences, its Hessian the exact one but for the dropped wall curvature", "[sim][derivative]") {
  const Eigen::Vector2d axis(10, 10);
  const double a = 3, rim_z = 6.75, k = 40, h = 1e-7;
  // Outside the punch, below its rim, and outside the cylinder: no penalty at all.
  for (const Eigen::Vector3d& x : {Eigen::Vector3d(13.2, 10, 7.2), Eigen::Vector3d(11, 10, 6.7), Eigen::Vector3d(10, 13.01, 8)})
    CHECK(punch_wall_penalty(x, axis, a, rim_z, k).value == 0);
  // Continuous where a node enters through the rim's plane (1 mm inside the wall: the
  // value k/2 · 1 mm² if the plane did not count) and where the nearer boundary changes.
  const double tiny = 1e-9;
  CHECK(punch_wall_penalty(Eigen::Vector3d(12, 10, rim_z + tiny), axis, a, rim_z, k).value <= k * tiny * tiny);
  CHECK(punch_wall_penalty(Eigen::Vector3d(12, 10, rim_z + tiny), axis, a, rim_z, k).gradient.norm() <= 2 * k * tiny);
  const double below_switch = punch_wall_penalty(Eigen::Vector3d(12, 10, rim_z + 1 - tiny), axis, a, rim_z, k).value;
  const double above_switch = punch_wall_penalty(Eigen::Vector3d(12, 10, rim_z + 1 + tiny), axis, a, rim_z, k).value;
  CHECK(below_switch == Approx(k / 2).epsilon(1e-8));
  CHECK(above_switch == Approx(k / 2).epsilon(1e-8));
  // On the axis the plane still counts (the wall has no direction there).
  CHECK(punch_wall_penalty(Eigen::Vector3d(10, 10, rim_z + 0.5), axis, a, rim_z, k).value == Approx(k / 2 * 0.25));
  // Inside: nearer the wall, nearer the rim's plane.
  for (const Eigen::Vector3d& x : {Eigen::Vector3d(12.5, 11.4, 7.3), Eigen::Vector3d(11.0, 10.5, 6.8)}) {
    const PunchWallPenalty p = punch_wall_penalty(x, axis, a, rim_z, k);
    REQUIRE(p.value > 0);
    Eigen::Matrix3d exact;  // central differences of the gradient
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector3d step = h * Eigen::Vector3d::Unit(i);
      const PunchWallPenalty plus = punch_wall_penalty(x + step, axis, a, rim_z, k), minus = punch_wall_penalty(x - step, axis, a, rim_z, k);
      CHECK((plus.value - minus.value) / (2 * h) == Approx(p.gradient[i]).margin(1e-6 * k));
      exact.col(i) = (plus.gradient - minus.gradient) / (2 * h);
    }
    const Eigen::Vector2d radial = x.head<2>() - axis;
    const double r = radial.norm();
    const bool on_wall = x[2] - rim_z >= a - r;
    Eigen::Matrix3d dropped = Eigen::Matrix3d::Zero();
    if (on_wall) {
      const Eigen::Vector2d n = radial / r;
      dropped.topLeftCorner<2, 2>() = -k * (a - r) / r * (Eigen::Matrix2d::Identity() - n * n.transpose());
    }
    INFO("on the wall: " << on_wall);
    CHECK((exact - (p.hessian + dropped)).norm() <= 1e-5 * k);
    CHECK(p.hessian.selfadjointView<Eigen::Lower>().eigenvalues().minCoeff() >= -1e-12 * k);
  }
}

TEST_CASE("the smoothed friction potential: gradient and Hessian match central differences, Coulomb's force beyond the stick", "[sim][friction][derivative]") {
  const double scale = 0.7, eps = 1e-3, h = 1e-8;
  for (const Eigen::Vector2d& slip : {Eigen::Vector2d(3e-4, -2e-4), Eigen::Vector2d(-8e-4, 5e-4), Eigen::Vector2d(4e-3, 1e-3), Eigen::Vector2d(0, 0)}) {
    const SmoothedFriction f = smoothed_friction(slip, scale, eps);
    for (int k = 0; k < 2; ++k) {
      const Eigen::Vector2d step = h * Eigen::Vector2d::Unit(k);
      const SmoothedFriction plus = smoothed_friction(slip + step, scale, eps), minus = smoothed_friction(slip - step, scale, eps);
      CHECK((plus.value - minus.value) / (2 * h) == Approx(f.gradient[k]).margin(1e-6 * scale));
      const Eigen::Vector2d column = (plus.gradient - minus.gradient) / (2 * h);
      CHECK((column - f.hessian.col(k)).norm() <= 1e-5 * f.hessian.norm());
    }
    CHECK(f.hessian.selfadjointView<Eigen::Lower>().eigenvalues().minCoeff() >= -1e-12 * f.hessian.norm());
  }
  // Beyond ε the force is μN along the slip, whatever its size.
  const Eigen::Vector2d far(3e-2, -4e-2);
  CHECK(smoothed_friction(far, scale, eps).gradient.isApprox(scale * far.normalized(), 1e-14));
  // The value and the force are continuous where the cubic meets the line.
  const Eigen::Vector2d in(0.999999 * eps, 0), out(1.000001 * eps, 0);
  CHECK(smoothed_friction(in, scale, eps).value == Approx(smoothed_friction(out, scale, eps).value).epsilon(1e-5));
  CHECK(smoothed_friction(in, scale, eps).gradient[0] == Approx(scale).epsilon(1e-5));
  // The majoriser: the quadratic with the potential's value and gradient at a slip and
  // Hessian k·I lies above the potential everywhere, so a whole step on it lowers the
  // potential. Checked on rings of slips around stick and slip points, touching at s0.
  for (const Eigen::Vector2d& s0 : {Eigen::Vector2d(3e-4, -2e-4), Eigen::Vector2d(-8e-4, 5e-4), Eigen::Vector2d(4e-3, 1e-3), Eigen::Vector2d(0, 0)}) {
    const SmoothedFriction f0 = smoothed_friction(s0, scale, eps);
    CHECK(f0.majorizer_stiffness >= f0.hessian.selfadjointView<Eigen::Lower>().eigenvalues().maxCoeff() * (1 - 1e-12));
    double closest = 1e300;
    for (const double radius : {1e-5, 3e-4, 1e-3, 5e-3, 2e-2})
      for (int a = 0; a < 16; ++a) {
        const Eigen::Vector2d d = radius * Eigen::Vector2d(std::cos(a * M_PI / 8), std::sin(a * M_PI / 8));
        const double quadratic = f0.value + f0.gradient.dot(d) + 0.5 * f0.majorizer_stiffness * d.squaredNorm();
        const double gap = quadratic - smoothed_friction(s0 + d, scale, eps).value;
        CHECK(gap >= -1e-15 * scale);
        closest = std::min(closest, gap / d.squaredNorm());
      }
    INFO("slip " << s0.transpose());
    CHECK(closest < 0.51 * f0.majorizer_stiffness);  // tight: the gap is second order in the step
  }
}

TEST_CASE("Coulomb friction under a flat punch lies between frictionless and bonded contact and reaches both limits", "[sim][nonlinear][friction]") {
  // Linear elasticity (ν = 0.3), small depth: friction alone makes the problem nonlinear.
  // On linear tets every contact node carries a positive normal reaction, so a vanishing
  // coefficient must give the frictionless force (to solver precision) and a large one the
  // bonded force (to the slip at the rim), with the force growing with the coefficient.
  const Layout layout = linear_tet_punch_block();
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{10, 10}, 3, 0}});
  const NonlinearBody body(mesh, layout.material, Volumetric::full, Model::linear);
  const IndentControl control{IndentControl::Kind::depth, 0.05};
  const auto force = [&](const RigidIndenter& indenter) { return indent_rigid_nonlinear(body, {10, 10}, indenter, control).force_N; };
  const double frictionless = force(RigidIndenter::flat(3)), bonded = force(RigidIndenter::flat(3, 0, true));
  const double tiny = force(RigidIndenter::flat(3, 0, false, 1e-9)), large = force(RigidIndenter::flat(3, 0, false, 10));
  const double low = force(RigidIndenter::flat(3, 0, false, 0.1)), mid = force(RigidIndenter::flat(3, 0, false, 0.3));
  INFO("frictionless " << frictionless << ", mu 0.1 " << low << ", mu 0.3 " << mid << ", mu 10 " << large << ", bonded " << bonded << " N");
  CHECK(bonded > 1.01 * frictionless);
  CHECK(tiny == Approx(frictionless).epsilon(1e-7));
  // Near the rim the tangential traction outgrows any finite coefficient (Spence): a few
  // nodes there slip even at μ = 10.
  CHECK(large == Approx(bonded).epsilon(1e-3));
  CHECK(frictionless < low);
  CHECK(low < mid);
  CHECK(mid < bonded);
}

TEST_CASE("Coulomb friction on a sphere obeys Coulomb's law in its tangent plane and presses between frictionless and bonded contact", "[sim][nonlinear][friction][slow]") {
  // A 6 mm sphere pressed 1.2 mm into the block of linear tets (ν = 0.3), μ = 0.3 and 10. At
  // every touching node the indenter's force on the body (the internal force there)
  // splits along the sphere's normal into a compressive N and a tangential part of at most
  // μN, which is μN where the node slips. The press goes in load steps of a twentieth of
  // the depth, as bonded contact on a sphere does: friction depends on the path. Until
  // 2026-12-21 the slip was measured and the friction applied in x and y, in one load step
  // from where the node was when the press began: on the slope (up to 0.45 here) no node
  // reached μN, and the force went 14 % of the way from frictionless (3.3644 N) to bonded
  // contact (3.4353 N), 3.3743 N; now 82 %, 3.4229 N. μ = 10 sticks everywhere, 3.4283 N
  // (it stalled at 0.389 mm until the friction Hessians were majorised where line
  // searches kept cutting).
  const Layout layout = linear_tet_punch_block();
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{10, 10}, 3, 0}});
  const NonlinearBody body(mesh, layout.material, Volumetric::full, Model::linear);
  const double radius = 6, depth = 1.2;
  const IndentControl to_depth{IndentControl::Kind::depth, depth};
  const double frictionless = indent_rigid_nonlinear(body, {10, 10}, RigidIndenter::sphere(radius), to_depth).force_N;
  const double bonded = indent_rigid_nonlinear(body, {10, 10}, RigidIndenter::sphere(radius, true), to_depth).force_N;
  const Eigen::Vector3d center(10, 10, 8 - depth + radius);
  double force_below = frictionless, force_at_mu_03 = 0;
  for (const double mu : {0.3, 10.0}) {
    const IndentResult press = indent_rigid_nonlinear(body, {10, 10}, RigidIndenter::sphere(radius, false, mu), to_depth);
    Eigen::VectorXd internal;
    body.evaluate(press.displacement_mm, internal, nullptr);
    int compressive = 0, slipping = 0, steep_slipping = 0;
    double worst_excess = 0, deepest = 0;
    for (int v : touch_nodes_in_region(mesh, {0, 0}, {20, 20}, 0)) {
      const Eigen::Vector3d x = mesh.nodes_mm.col(v) + press.displacement_mm.segment<3>(3 * v);
      deepest = std::min(deepest, (x - center).norm() - radius);
      const Eigen::Vector3d n = (x - center).normalized(), f = internal.segment<3>(3 * v);
      const double normal = f.dot(n), tangential = (f - normal * n).norm();
      if (normal < 1e-6 * press.force_N) continue;
      ++compressive;
      // In N, against the punch force: the normal forces are settled to 1e-6 of it over μ.
      worst_excess = std::max(worst_excess, (tangential - mu * normal) / press.force_N);
      if (tangential > (1 - 1e-4) * mu * normal) {
        ++slipping;
        if (std::hypot(n[0], n[1]) > 0.3) ++steep_slipping;
      }
    }
    INFO("mu " << mu << ": " << press.force_N << " N in " << press.depth_steps << " load steps (frictionless " << frictionless << ", bonded " << bonded << "), "
               << press.contact_nodes << " contact nodes, " << compressive << " compressive, " << slipping << " slipping (" << steep_slipping
               << " where the slope exceeds 0.3), tangential − μN at most " << worst_excess << " of the force, deepest " << deepest << " mm");
    CHECK(press.depth_steps >= 20);
    CHECK(deepest > -1e-6);
    CHECK(worst_excess < 2e-6);
    // At μ = 0.3 nodes slip where the slope is steep; at μ = 10, above the largest ratio
    // of tangential to normal force that sticking needs here, none does.
    CHECK((mu < 1 ? steep_slipping > 0 : slipping == 0));
    CHECK(force_below < press.force_N);  // more friction, a stiffer press
    CHECK(press.force_N < bonded);
    force_below = press.force_N;
    if (mu == 0.3) force_at_mu_03 = press.force_N;
  }
  // The press by force to that force finds the depth but for its path (its load steps are
  // steps of force, and a node slips from where it touched within one).
  const IndentResult by_force = indent_rigid_nonlinear(body, {10, 10}, RigidIndenter::sphere(radius, false, 0.3), {IndentControl::Kind::force, force_at_mu_03});
  double deepest_by_force = 0;
  for (int v : touch_nodes_in_region(mesh, {0, 0}, {20, 20}, 0)) {
    const Eigen::Vector3d x = mesh.nodes_mm.col(v) + by_force.displacement_mm.segment<3>(3 * v);
    deepest_by_force = std::min(deepest_by_force, (x - Eigen::Vector3d(10, 10, 8 - by_force.depth_mm + radius)).norm() - radius);
  }
  INFO("by force: " << by_force.depth_mm << " mm in " << by_force.depth_steps << " load steps, deepest " << deepest_by_force << " mm");
  CHECK(by_force.force_N == Approx(force_at_mu_03).epsilon(1e-8));
  CHECK(by_force.depth_mm == Approx(depth).epsilon(2e-4));
  CHECK(deepest_by_force > -1e-6);
}

TEST_CASE("force control finds the depth whose press carries its force: sharp and rounded punch, frictionless and Coulomb", "[sim][nonlinear][friction][slow]") {
  // The block of the test above. Frictionless, a press by force and the press by depth to
  // the depth it finds are one problem; with friction they differ by their paths (a slip
  // counts from where its load step found the node, and a press by force sizes the stick
  // of its friction by the depth its first solve reaches; measured 2e-5 for the sharp
  // punch), while friction itself stiffens the press by 1.7 % (sharp) and 0.35 %
  // (rounded). The rounded rim's friction depends on the path and takes 20 load steps a
  // press (15 s each here): its press by force with friction is left to the sphere's test
  // above (the rim's round trip measured 1e-5). Before the contact pressure decided the
  // release (update_contact), the rounded punch's press by depth kept a ring of nodes that
  // pulled on it: 7.6 % below the press by force at the same depth. Before the force step
  // started from the power law of its contact, the presses with friction stalled at a
  // hundredth of their force.
  const Layout layout = linear_tet_punch_block();
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{10, 10}, 3, 0}});
  const NonlinearBody body(mesh, layout.material, Volumetric::full, Model::linear);
  const IndentControl to_depth{IndentControl::Kind::depth, 0.05};
  for (const double edge_radius : {0.0, 1.5}) {
    const RigidIndenter smooth = RigidIndenter::flat(3, edge_radius), rough = RigidIndenter::flat(3, edge_radius, false, 0.3);
    const double smooth_force = indent_rigid_nonlinear(body, {10, 10}, smooth, to_depth).force_N;
    const double rough_force = indent_rigid_nonlinear(body, {10, 10}, rough, to_depth).force_N;
    const IndentResult smooth_by_force = indent_rigid_nonlinear(body, {10, 10}, smooth, {IndentControl::Kind::force, smooth_force});
    INFO("edge radius " << edge_radius << " mm: frictionless " << smooth_force << " N, by force at " << smooth_by_force.depth_mm << " mm; Coulomb " << rough_force << " N");
    CHECK(smooth_by_force.force_N == Approx(smooth_force).epsilon(1e-8));
    CHECK(smooth_by_force.depth_mm == Approx(to_depth.value).epsilon(1e-6));
    CHECK(rough_force > 1.003 * smooth_force);
    if (edge_radius > 0) continue;
    const IndentResult rough_by_force = indent_rigid_nonlinear(body, {10, 10}, rough, {IndentControl::Kind::force, rough_force});
    const double rough_at_its_depth = indent_rigid_nonlinear(body, {10, 10}, rough, {IndentControl::Kind::depth, rough_by_force.depth_mm}).force_N;
    INFO("Coulomb by force at " << rough_by_force.depth_mm << " mm, where the press by depth carries " << rough_at_its_depth << " N");
    CHECK(rough_by_force.force_N == Approx(rough_force).epsilon(1e-8));
    CHECK(rough_at_its_depth == Approx(rough_force).epsilon(1e-3));
  }
}

namespace {
// The linear sweep of `protocol` on the layout's plain mesh (the finite-strain sweeps' input).
SweepData linear_sweep_of(const Layout& layout, const SweepProtocol& protocol, const SweepSettings& settings) {
  const TetMesh mesh = test::mesh_of(layout);
  const LinearBody body = make_linear_body(mesh, layout.material, Volumetric::mean);
  return run_linear_sweep(layout, condense_for_sweep(layout, body, settings), protocol, settings);
}
}  // namespace

TEST_CASE("a linear sweep without maps presses the same points and skips the maps", "[sim]") {
  const Layout layout = test::shallow_cavity_block(0.5, 0.45, 2.0, 1.5);
  SweepSettings settings;
  settings.map_nx = settings.map_ny = 5;
  const SweepProtocol protocol{"grid", {{"grid", 3, 2, {1.0, 2.0}}}};
  const SweepData with_maps = linear_sweep_of(layout, protocol, settings);
  settings.maps = false;
  const SweepData points_only = linear_sweep_of(layout, protocol, settings);
  CHECK(with_maps.map.at_mm.size() == 25);
  CHECK(points_only.map.at_mm.empty());
  REQUIRE(points_only.points.size() == with_maps.points.size());
  for (size_t k = 0; k < with_maps.points.size(); ++k) {
    CHECK(points_only.points[k].depth_mm == with_maps.points[k].depth_mm);
    CHECK(points_only.points[k].force_N == with_maps.points[k].force_N);
    CHECK(points_only.points[k].volume_change_uL == with_maps.points[k].volume_change_uL);
  }
}

TEST_CASE("a finite-strain sweep's linear reference is the small-load limit of its own presses", "[sim][nonlinear]") {
  const Layout layout = test::shallow_cavity_block(0.5, 0.45, 2.0, 1.5);
  SweepSettings settings;
  settings.map_nx = settings.map_ny = 3;
  settings.jobs = 1;
  const SweepData linear = linear_sweep_of(layout, {"centre", {{"grid", 1, 1, {0.002, 1.0}}}}, settings);
  REQUIRE(linear.points.size() == 2);
  settings.linear_reference = true;
  const SweepData pressed = run_nonlinear_sweep(layout, Model::neohookean, linear, settings, true);
  REQUIRE(pressed.points.size() == 2);
  const SweepPoint& small = pressed.points[0];
  REQUIRE(small.linear_uL_per_N.size() == layout.cavities.size());
  CHECK(pressed.points[1].linear_uL_per_N == small.linear_uL_per_N);  // one linear press per position
  // Neo-Hookean deviates from linear in proportion to the load: at 0.002 N (depth ~1e-4 of
  // the cavity's depth) the two agree to 1e-4, at 1 N they do not (the test can tell).
  const double small_ratio = small.volume_change_uL[0] / small.force_N, large_ratio = pressed.points[1].volume_change_uL[0] / pressed.points[1].force_N;
  CHECK(small_ratio == Approx(small.linear_uL_per_N[0]).epsilon(1e-4));
  CHECK(std::abs(large_ratio / small.linear_uL_per_N[0] - 1) > 1e-3);
  // The linear press differs from the weak punch of the linear sweep (another contact model
  // and mesh), which the reference is there to keep out of the correction.
  CHECK(linear.points[0].volume_change_uL[0] / linear.points[0].force_N != Approx(small.linear_uL_per_N[0]).epsilon(1e-4));
  SweepData restored = linear;
  REQUIRE(deserialize_finite_strain_points(serialize_finite_strain_points(pressed), restored));
  CHECK(restored.points[0].linear_uL_per_N == small.linear_uL_per_N);
  settings.linear_reference = false;
  CHECK(run_nonlinear_sweep(layout, Model::neohookean, linear, settings, true).points[0].linear_uL_per_N.empty());
}

TEST_CASE("calibrated level depths make the finite-strain press carry the linear force at the calibrating position", "[sim][nonlinear]") {
  const Layout layout = test::shallow_cavity_block(0.5, 0.45, 2.0, 1.5);
  SweepSettings settings = small_sweep_settings(false);
  const SweepData linear = linear_sweep_of(layout, {"centre", {{"grid", 1, 1, {0.3, 1.0}}}}, settings);
  REQUIRE(linear.points.size() == 2);
  const SweepData at_linear_depths = run_nonlinear_sweep(layout, Model::neohookean, linear, settings, true);
  settings.calibrate_level_depths = true;
  const SweepData calibrated = run_nonlinear_sweep(layout, Model::neohookean, linear, settings, true);
  REQUIRE(calibrated.points.size() == 2);
  for (int l = 0; l < 2; ++l) {
    INFO("level " << l + 1 << ": linear " << linear.levels[l].depth_mm << " mm, " << linear.points[l].force_N << " N; at that depth "
                  << at_linear_depths.points[l].force_N << " N; calibrated " << calibrated.levels[l].depth_mm << " mm");
    CHECK(at_linear_depths.levels[l].depth_mm == linear.levels[l].depth_mm);
    // One position: the force-controlled calibration and the depth-controlled press of
    // the sweep meet at the linear force, and the depth moves against the force mismatch.
    CHECK(calibrated.points[l].depth_mm == calibrated.levels[l].depth_mm);
    CHECK(calibrated.points[l].force_N == Approx(linear.points[l].force_N).epsilon(1e-6));
    CHECK(std::abs(at_linear_depths.points[l].force_N / linear.points[l].force_N - 1) > 1e-3);
    CHECK((calibrated.levels[l].depth_mm - linear.levels[l].depth_mm) * (linear.points[l].force_N - at_linear_depths.points[l].force_N) > 0);
  }
}

TEST_CASE("a finite-strain sweep that keeps going: a failed calibration keeps the depth ratio of the level below, a failed press is listed, both cached", "[sim][nonlinear][slow]") {
  // The centre of a block whose sphere lies 2 mm under the surface, at 1 N and 10 N: the
  // corotational press folds the sphere shut before 10 N (after 6.95 N by force, 1.24 mm
  // by depth), so neither the force-controlled calibration nor the second level's press,
  // at the first level's depth ratio, reaches its level. With a budget of 40 Newton
  // iterations a position, which the first level stays within, both fail on the budget
  // on their way (at 3.25 of 10 N and 0.97 of 1.76 mm), as a sweep's presses do that would
  // grind on: 28 s. (With the default budget they end at the collapse, 60 to 75 s each;
  // tests/test_cli.cpp and the 30 % press above test that message.)
  const Layout layout = test::shallow_cavity_block(0.5, 0.45, 2.0, 1.5);
  SweepSettings settings = small_sweep_settings(true);
  settings.keep_going = true;
  settings.newton_budget_per_position = 40;
  const SweepData linear = linear_sweep_of(layout, {"centre", {{"grid", 1, 1, {1.0, 10.0}}}}, settings);
  REQUIRE(linear.points.size() == 2);
  const SweepData pressed = run_nonlinear_sweep(layout, Model::corotational, linear, settings, true);
  REQUIRE(pressed.calibration_notes.size() == 1);
  CHECK_THAT(pressed.calibration_notes[0], Catch::Contains("calibrating the level depths of grid 1") && Catch::Contains("keep the depth ratio") &&
                                                Catch::Contains("within the budget of 40 Newton iterations"));
  const double ratio = pressed.levels[0].depth_mm / linear.levels[0].depth_mm;
  CHECK(ratio != Approx(1).epsilon(1e-3));  // level 1 was calibrated
  CHECK(pressed.levels[1].depth_mm == Approx(ratio * linear.levels[1].depth_mm).epsilon(1e-12));
  REQUIRE(pressed.failures.size() == 1);
  CHECK_THAT(pressed.failures[0], Catch::Contains("level 2 of grid 1") && Catch::Contains("within the budget of 40 Newton iterations"));
  REQUIRE(pressed.points.size() == 1);
  CHECK(pressed.points[0].level == 0);
  CHECK(pressed.points[0].force_N == Approx(linear.points[0].force_N).epsilon(1e-6));  // level 1 carries its linear force
  CHECK(pressed.levels[1].points == 0);
  // The cache record restores what the finite-strain sweep added to the linear one.
  SweepData restored = linear;
  REQUIRE(deserialize_finite_strain_points(serialize_finite_strain_points(pressed), restored));
  CHECK(restored.calibration_notes == pressed.calibration_notes);
  CHECK(restored.failures == pressed.failures);
  CHECK(restored.levels[1].depth_mm == pressed.levels[1].depth_mm);
  CHECK(restored.levels[0].mean_force_N == pressed.levels[0].mean_force_N);
  REQUIRE(restored.points.size() == 1);
  CHECK(restored.points[0].volume_change_uL == pressed.points[0].volume_change_uL);
  CHECK(restored.points[0].force_N == pressed.points[0].force_N);
  CHECK(restored.newton_iterations == pressed.newton_iterations);
  std::string truncated = serialize_finite_strain_points(pressed);
  truncated.pop_back();
  CHECK_FALSE(deserialize_finite_strain_points(truncated, restored));
}

TEST_CASE("a journaled sweep keeps its level calibration beside the journal and a resumed run reads it", "[sim][nonlinear]") {
  const Layout layout = test::shallow_cavity_block(0.5, 0.45, 2.0, 1.5);
  SweepSettings settings = small_sweep_settings(true);
  const SweepData linear = linear_sweep_of(layout, {"centre", {{"grid", 1, 1, {0.3}}}}, settings);
  const std::string journal = std::filesystem::temp_directory_path().string() + "/cavsim-calibration-test-" + std::to_string(::getpid()) + ".journal";
  const std::string kept = journal + ".levels";
  std::filesystem::remove(journal);
  std::filesystem::remove(kept);
  settings.journal_path = journal;
  const SweepData first = run_nonlinear_sweep(layout, Model::neohookean, linear, settings, true);
  REQUIRE(std::filesystem::exists(kept));
  // A plain resume: the depths read back name the same sweep, so its journal is read.
  const SweepData resumed = run_nonlinear_sweep(layout, Model::neohookean, linear, settings, true);
  CHECK(resumed.resumed_positions == 1);
  CHECK(resumed.levels[0].depth_mm == first.levels[0].depth_mm);
  // A calibration file edited to another depth: the next run takes that depth, so it read
  // the file instead of calibrating again (the journal, of the other depth, is not read).
  std::ifstream in(kept);
  std::string header, depth;
  std::getline(in, header);
  std::getline(in, depth);
  in.close();
  CHECK(std::stod(depth) == Approx(first.levels[0].depth_mm).epsilon(1e-15));
  const double edited_mm = 0.9 * first.levels[0].depth_mm;
  std::ofstream(kept, std::ios::trunc) << header << '\n' << std::setprecision(17) << edited_mm << '\n';
  const SweepData second = run_nonlinear_sweep(layout, Model::neohookean, linear, settings, true);
  CHECK(second.resumed_positions == 0);
  REQUIRE(second.points.size() == 1);
  CHECK(second.points[0].depth_mm == Approx(edited_mm).epsilon(1e-15));
  // A file of another sweep is not read: the calibration is pressed again.
  std::ofstream(kept, std::ios::trunc) << "another sweep\n" << edited_mm << '\n';
  const SweepData third = run_nonlinear_sweep(layout, Model::neohookean, linear, settings, true);
  CHECK(third.levels[0].depth_mm == Approx(first.levels[0].depth_mm).epsilon(1e-12));
  // The journals of the other depths were set aside, not deleted (they may hold hours).
  for (const std::string& file : {journal, kept, journal + ".set-aside-1", journal + ".set-aside-2"}) std::filesystem::remove(file);
}

TEST_CASE("a finite-strain sweep resumes from its journal: finished positions are read, a record cut short is pressed again", "[sim][nonlinear]") {
  const Layout layout = test::shallow_cavity_block(0.5, 0.45, 2.0, 1.5);
  SweepSettings settings;
  settings.map_nx = settings.map_ny = 3;
  settings.jobs = 1;
  const SweepData linear = linear_sweep_of(layout, {"row", {{"grid", 2, 1, {1.0}}}}, settings);
  REQUIRE(linear.points.size() == 2);
  const std::string journal = std::filesystem::temp_directory_path().string() + "/cavsim-journal-test-" + std::to_string(::getpid()) + ".journal";
  std::filesystem::remove(journal);
  settings.journal_path = journal;
  const SweepData full = run_nonlinear_sweep(layout, Model::corotational, linear, settings, true);
  CHECK(full.resumed_positions == 0);
  const auto same_points = [&](const SweepData& other) {
    REQUIRE(other.points.size() == full.points.size());
    for (size_t k = 0; k < full.points.size(); ++k) {
      CHECK(other.points[k].at_mm == full.points[k].at_mm);
      CHECK(other.points[k].force_N == full.points[k].force_N);
      CHECK(other.points[k].volume_change_uL == full.points[k].volume_change_uL);
    }
    CHECK(other.levels[0].mean_force_N == Approx(full.levels[0].mean_force_N).epsilon(1e-14));
  };
  // A run stopped while writing its second record: the first is read, the second pressed again.
  const auto complete_size = std::filesystem::file_size(journal);
  std::filesystem::resize_file(journal, complete_size - 7);
  const SweepData resumed = run_nonlinear_sweep(layout, Model::corotational, linear, settings, true);
  CHECK(resumed.resumed_positions == 1);
  same_points(resumed);
  CHECK(std::filesystem::file_size(journal) == complete_size);
  // A complete journal: nothing is pressed, and the Newton count is the sum of its records.
  const SweepData replayed = run_nonlinear_sweep(layout, Model::corotational, linear, settings, true);
  CHECK(replayed.resumed_positions == 2);
  CHECK(replayed.newton_iterations == full.newton_iterations);
  same_points(replayed);
  // The journal of another protocol (other level depths) is not read, and it is set aside,
  // not overwritten; a second one goes beside the first.
  SweepData deeper = linear;
  for (SweepLevel& level : deeper.levels) level.depth_mm *= 1.01;
  for (SweepPoint& point : deeper.points) point.depth_mm *= 1.01;
  std::filesystem::remove(journal + ".set-aside-1");
  std::filesystem::remove(journal + ".set-aside-2");
  const SweepData other = run_nonlinear_sweep(layout, Model::corotational, deeper, settings, true);
  CHECK(other.resumed_positions == 0);
  CHECK(other.points[0].force_N > full.points[0].force_N);
  CHECK(std::filesystem::file_size(journal + ".set-aside-1") == complete_size);
  const SweepData back = run_nonlinear_sweep(layout, Model::corotational, linear, settings, true);
  CHECK(back.resumed_positions == 0);
  CHECK(std::filesystem::file_size(journal + ".set-aside-1") == complete_size);
  CHECK(std::filesystem::exists(journal + ".set-aside-2"));
  for (const std::string& file : {journal, journal + ".set-aside-1", journal + ".set-aside-2"}) std::filesystem::remove(file);
}

TEST_CASE("a contact set that cycles at the sharp rim is held, and the press converges", "[sim][nonlinear][slow]") {
  // On this block the displacement element (pointwise J) pressed 1.575 mm deep sees the
  // contact set come back to an earlier one: a rim node released under tension and re-added
  // as penetrating by turns. Holding the nodes of the cycle settles it. (The full depth in
  // one step fails and is halved; the cycle comes in the second half, 40 s. Pressed to
  // 1.6 mm, every step that ends there fails down to 1.59 mm: 17 load steps, 230 s.)
  const Layout layout = punch_block();
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{10, 10}, 3, 0}});
  const NonlinearBody body(mesh, layout.material, Volumetric::full, Model::neohookean);
  int cycles = 0, iteration_lines = 0, lines_naming_the_solve = 0;
  NewtonSettings settings;
  settings.log = [&](const std::string& line) {
    cycles += line.find("contact set cycles") != std::string::npos;
    if (line.rfind("  iteration ", 0) != 0) return;
    ++iteration_lines;
    lines_naming_the_solve += line.find(", factorised") != std::string::npos || line.find(", preconditioned CG") != std::string::npos;
  };
  const IndentResult press = indent_flat_punch_nonlinear(body, {10, 10}, 3, {IndentControl::Kind::depth, 1.575}, settings);
  INFO("F(1.575 mm) = " << press.force_N << " N, " << press.depth_steps << " load steps, " << cycles << " cycles held");
  CHECK(cycles >= 1);
  CHECK(press.depth_mm == 1.575);
  // That state folds elements at the rim's corner nodes (J > 0 at their quadrature points,
  // so the neo-Hookean kernel accepts it: 2 of them on this mesh), as the press reports.
  CHECK(press.folded_elements > 0);
  CHECK(press.held_contact.load_steps >= 1);
  CHECK(press.held_contact.max_nodes_to_release > 0);
  CHECK(press.residual_N <= 1e-8 * press.force_N);
  CHECK(lines_naming_the_solve == iteration_lines);
}

TEST_CASE("the punch's side wall keeps the surface that wraps around a sharp rim out of the punch", "[sim][nonlinear]") {
  // Pressed 1.25 mm deep, the free surface beside the 6 mm punch bulges up and leans over
  // the rim: without the side wall, nodes from outside the footprint ended up inside the
  // punch above its face. Every touch-surface node must stay outside the punch's body
  // {r < a, z > face}, within the side wall penalty's compliance.
  const Layout layout = punch_block();
  const TetMesh mesh = test::mesh_of(layout, {Footprint{{10, 10}, 3, 0}});
  const NonlinearBody body(mesh, layout.material, Volumetric::mean, Model::neohookean);
  const double depth_mm = 1.25;
  const IndentResult press = indent_flat_punch_nonlinear(body, {10, 10}, 3, {IndentControl::Kind::depth, depth_mm});
  const double face_z = mesh.nodes_mm.row(2).maxCoeff() - depth_mm;
  double deepest_mm = 0;
  int held = 0;  // nodes the wall holds: inside by no more than its compliance
  for (int v = 0; v < mesh.node_count(); ++v) {
    const Eigen::Vector3d x = mesh.nodes_mm.col(v) + press.displacement_mm.segment<3>(3 * v);
    const double inside_mm = std::min(3 - std::hypot(x[0] - 10, x[1] - 10), x[2] - face_z);
    if (inside_mm <= 1e-9) continue;  // contact nodes lie on the face
    ++held;
    deepest_mm = std::max(deepest_mm, inside_mm);
  }
  // Measured without the wall: 0.146 mm inside, and 6.262 N instead of 6.446 N.
  INFO("F = " << press.force_N << " N; " << held << " nodes at the wall, the deepest " << deepest_mm << " mm inside the punch");
  CHECK(held > 0);
  CHECK(deepest_mm < 1e-3);
}
