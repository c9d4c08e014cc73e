// The inverse-solve core: NNLS against its optimality conditions and brute force, the
// response interpolant against finite differences, and inversion of forward-model volumes.
#include <catch2/catch.hpp>
#include <algorithm>
#include <random>

#include "designer/response_cache.hpp"
#include "sim/inverse.hpp"
#include "test_support.hpp"

using namespace cavsim;

TEST_CASE("NNLS meets the KKT conditions and matches brute force over active sets") {
  std::mt19937 random(3);
  std::normal_distribution<double> gauss;
  for (int trial = 0; trial < 20; ++trial) {
    Eigen::MatrixXd a(6, 4);
    Eigen::VectorXd b(6);
    for (int i = 0; i < 6; ++i) {
      b[i] = gauss(random);
      for (int j = 0; j < 4; ++j) a(i, j) = gauss(random);
    }
    const Eigen::VectorXd x = nonnegative_least_squares(a, b);
    const Eigen::VectorXd g = a.transpose() * (b - a * x);
    for (int j = 0; j < 4; ++j) {
      CHECK(x[j] >= 0);
      if (x[j] > 0) CHECK(std::abs(g[j]) < 1e-10);
      else CHECK(g[j] < 1e-10);
    }
    // Brute force: the best feasible unconstrained solution over all 16 supports.
    double best = (b).squaredNorm();
    for (int mask = 1; mask < 16; ++mask) {
      std::vector<int> cols;
      for (int j = 0; j < 4; ++j)
        if (mask & (1 << j)) cols.push_back(j);
      Eigen::MatrixXd sub(6, cols.size());
      for (size_t k = 0; k < cols.size(); ++k) sub.col(k) = a.col(cols[k]);
      const Eigen::VectorXd z = sub.householderQr().solve(b);
      if ((z.array() >= 0).all()) best = std::min(best, (sub * z - b).squaredNorm());
    }
    CHECK((a * x - b).squaredNorm() == Approx(best).epsilon(1e-10));
  }
}

namespace {
struct PadFixture {
  Layout layout = load_layout(test::source_path("layouts/pad.toml"));
  TetMesh mesh;
  LinearBody body;
  std::unique_ptr<TouchCompliance> surface;
  ResponseTable table;
  PadFixture() {
    layout.mesh = scaled_element_sizes(layout.mesh, 1.6);
    mesh = test::mesh_of(layout);
    body = make_linear_body(mesh, layout.material, Volumetric::mean);
    surface = std::make_unique<TouchCompliance>(body, touch_nodes_in_region(mesh, layout.sampling.origin_mm, layout.sampling.size_mm, layout.indenter.diameter_mm / 2));
    table = build_response_table(layout, *surface, 49, 49);
  }
  // The forward model's volumes for a press of force_N at `at` (µL).
  Eigen::VectorXd volumes(const Vec2& at, double force_N) const {
    const IndentResult r = surface->indent(surface->flat_punch(at, layout.indenter.diameter_mm / 2), {IndentControl::Kind::force, force_N}, false);
    return Eigen::Map<const Eigen::VectorXd>(r.volume_change_uL.data(), r.volume_change_uL.size());
  }
};
const PadFixture& pad() {
  static const PadFixture fixture;
  return fixture;
}
}  // namespace

TEST_CASE("response interpolant: exact at lattice points, derivatives match finite differences") {
  const ResponseTable& t = pad().table;
  CHECK((interpolate(t, t.point_mm(7, 11)).value - t.at(7, 11)).norm() < 1e-12 * t.at(7, 11).norm());
  const Vec2 p{20.3, 17.9};
  const double h = 1e-5;
  const InterpolatedResponse r = interpolate(t, p);
  const Eigen::VectorXd fd_x = (interpolate(t, {p[0] + h, p[1]}).value - interpolate(t, {p[0] - h, p[1]}).value) / (2 * h);
  const Eigen::VectorXd fd_y = (interpolate(t, {p[0], p[1] + h}).value - interpolate(t, {p[0], p[1] - h}).value) / (2 * h);
  CHECK((r.d_dx - fd_x).norm() < 1e-6 * (1 + fd_x.norm()));
  CHECK((r.d_dy - fd_y).norm() < 1e-6 * (1 + fd_y.norm()));
  // E scaling: a stiffer material, the same response over E.
  const ResponseTable stiffer = scaled_to_modulus(t, 2 * t.youngs_modulus_MPa);
  CHECK(stiffer.at(3, 4)[0] == Approx(0.5 * t.at(3, 4)[0]));
  ResponseTable back;
  REQUIRE(deserialize(serialize(t), back));
  CHECK(back.uL_per_N == t.uL_per_N);
  CHECK(back.on_body == t.on_body);
  CHECK(back.stiffness_N_per_mm == t.stiffness_N_per_mm);
  CHECK(stiffer.stiffness_N_per_mm[7] == Approx(2 * t.stiffness_N_per_mm[7]));
}

TEST_CASE("response interpolant: reproduces quadratics up to the lattice edge, derivatives there match finite differences") {
  // Two "cavities": a peak on the lattice edge x = 0 (a cavity under the edge) and a general quadratic.
  const auto exact = [](const Vec2& p) { return Eigen::Vector2d(5 - 0.3 * p[0] * p[0] - 0.1 * p[1], 1 + 0.2 * p[0] - 0.4 * p[1] + 0.05 * p[0] * p[1] + 0.07 * p[1] * p[1]); };
  ResponseTable t;
  t.nx = 6, t.ny = 5, t.cavities = 2;
  t.origin_mm = {0, 0}, t.size_mm = {10, 8};
  t.on_body.assign(t.nx * t.ny, 1);
  t.stiffness_N_per_mm.assign(t.nx * t.ny, 1.0);
  for (int j = 0; j < t.ny; ++j)
    for (int i = 0; i < t.nx; ++i) {
      const Eigen::Vector2d v = exact(t.point_mm(i, j));
      t.uL_per_N.insert(t.uL_per_N.end(), {v[0], v[1]});
    }
  const double h = 1e-5;
  for (const Vec2& p : {Vec2{0.7, 3.1}, Vec2{9.4, 0.5}, Vec2{0.2, 7.9}, Vec2{10, 8}, Vec2{5.1, 7.3}}) {
    const InterpolatedResponse r = interpolate(t, p);
    CHECK((r.value - exact(p)).norm() < 1e-12);
    const Vec2 inside{std::clamp(p[0], h, 10 - h), std::clamp(p[1], h, 8 - h)};
    const Eigen::VectorXd fd_x = (interpolate(t, {inside[0] + h, inside[1]}).value - interpolate(t, {inside[0] - h, inside[1]}).value) / (2 * h);
    const Eigen::VectorXd fd_y = (interpolate(t, {inside[0], inside[1] + h}).value - interpolate(t, {inside[0], inside[1] - h}).value) / (2 * h);
    CHECK((interpolate(t, inside).d_dx - fd_x).norm() < 1e-6);
    CHECK((interpolate(t, inside).d_dy - fd_y).norm() < 1e-6);
  }
  // The peak's slope across the edge is zero there.
  CHECK(std::abs(interpolate(t, {0, 4}).d_dx[0]) < 1e-12);
}

TEST_CASE("inversion recovers the press that produced forward-model volumes") {
  const PadFixture& f = pad();
  const VolumeNoise noise;
  // Off-lattice points: what remains is the interpolant's error and the forward model's own
  // roughness (its response steps by up to ~1 % where the rim crosses a node).
  for (const Vec2 at : {Vec2{14.1, 30.2}, Vec2{26.5, 26.5}, Vec2{40.3, 12.7}, Vec2{10.2, 41.0}}) {
    const Eigen::VectorXd v = f.volumes(at, 3.0);
    const Inversion located = locate(f.table, f.layout, v, noise);
    INFO("at (" << at[0] << ", " << at[1] << ") -> (" << located.at_mm[0] << ", " << located.at_mm[1] << "), " << located.force_N << " N, chi2 " << located.chi2);
    CHECK(std::hypot(located.at_mm[0] - at[0], located.at_mm[1] - at[1]) < 0.2);
    CHECK(located.force_N == Approx(3.0).epsilon(0.02));
    CHECK(located.consistent == true);
    // Paper Eq. 5 at the true point with the table's interpolated response (what the
    // inversion has, not the forward model's): the summed form, within the interpolant's error.
    CHECK(force_at(f.table, at, v, noise, ForceFit::total).force_N == Approx(3.0).epsilon(0.02));  // Eq. 5
  }
  // At a lattice point the interpolant is exact: the Opti force is the true one.
  const Vec2 node = f.table.point_mm(10, 14);
  const Inversion opti = force_at(f.table, node, f.volumes(node, 7.5), noise);
  CHECK(opti.force_N == Approx(7.5).epsilon(1e-9));
  CHECK(opti.residual_uL < 1e-9);
  // Eq. 5 by hand there, with one reading off by 10 %: F = Σv / Σs.
  Eigen::VectorXd off = f.volumes(node, 7.5);
  off[1] *= 1.1;
  CHECK(force_at(f.table, node, off, noise, ForceFit::total).force_N == Approx(off.sum() / f.table.at(10, 14).sum()).epsilon(1e-12));
  // Two simultaneous presses at lattice points (linear superposition).
  const Vec2 other = f.table.point_mm(20, 5);
  const Eigen::VectorXd forces = forces_at(f.table, {node, other}, f.volumes(node, 2.0) + f.volumes(other, 4.0), noise).force_N;
  CHECK(forces[0] == Approx(2.0).epsilon(1e-8));
  CHECK(forces[1] == Approx(4.0).epsilon(1e-8));
  // Volumes no single press can explain are reported as inconsistent.
  Eigen::VectorXd corrupted = f.volumes({26.5, 26.5}, 3.0);
  corrupted[0] *= 3;
  CHECK(locate(f.table, f.layout, corrupted, noise).consistent == false);
}

namespace {
// A finite-strain sweep of a 9 × 9 grid whose volumes follow a known law over the linear
// table: ΔV = F·s + F·(|s| + s_ref)·a·F, the correction q = a·F that the load-dependent table
// represents exactly (constant in x and y, linear in F). One position has no press (filled
// from its neighbours), one only its first two levels (extrapolated one level spacing).
// The law is exact at the fine lattice's points (|s| is not interpolated between them).
constexpr double kDrift_per_N = -0.02;  // a shrinking cavity loses more volume per newton as the load grows
std::vector<double> reference_responses(const ResponseTable& linear) {
  std::vector<double> reference(linear.cavities, 0.0);
  for (size_t k = 0; k < linear.uL_per_N.size(); ++k) reference[k % linear.cavities] = std::max(reference[k % linear.cavities], 0.1 * std::abs(linear.uL_per_N[k]));
  return reference;
}
Eigen::VectorXd law_volumes(const ResponseTable& linear, const Vec2& at, double force_N) {
  const std::vector<double> reference = reference_responses(linear);
  const Eigen::VectorXd s = interpolate(linear, at).value;
  Eigen::VectorXd v(s.size());
  for (int c = 0; c < s.size(); ++c) v[c] = force_N * s[c] + force_N * (std::abs(s[c]) + reference[c]) * kDrift_per_N * force_N;
  return v;
}
SweepData law_sweep(const Layout& layout, const ResponseTable& linear) {
  SweepData sweep;
  sweep.protocol = {"law", {{"grid", 9, 9, {2, 6, 10, 14}}}};
  for (int j = 0; j < 9; ++j)
    for (int i = 0; i < 9; ++i) {
      if (i == 4 && j == 4) continue;
      for (int level = 0; level < (i == 8 && j == 0 ? 2 : 4); ++level) {
        SweepPoint p;
        p.level = level;
        p.at_mm = lattice_point_mm(layout.sampling, 9, 9, i, j);
        p.normalised = {i / 8.0, j / 8.0};
        p.force_N = 2 + 4 * level + 0.1 * i;  // the force of a depth level varies over the grid
        const Eigen::VectorXd v = law_volumes(linear, p.at_mm, p.force_N);
        p.volume_change_uL.assign(v.data(), v.data() + v.size());
        sweep.points.push_back(p);
      }
    }
  return sweep;
}
}  // namespace

TEST_CASE("load-dependent response: reproduces a finite-strain law, derivatives match finite differences, inversion recovers the press") {
  const PadFixture& f = pad();
  const ResponseTable table = with_finite_strain_levels(f.table, law_sweep(f.layout, f.table));
  REQUIRE(table.load_dependent());
  CHECK(table.forces_N.front() == 0);
  CHECK(table.forces_N.back() == Approx(1.5 * (14 + 0.8)));
  for (const Vec2 at : {table.point_mm(14, 30), table.point_mm(24, 24), table.point_mm(30, 10)})
    for (double force : {2.9, 7.3, 11.6, 14.0}) {
      const Eigen::VectorXd expected = law_volumes(f.table, at, force);
      CHECK((force * interpolate(table, at, force).value - expected).norm() < 1e-9 * expected.norm());
    }
  // Derivatives against central differences, inside a force level's span.
  const Vec2 p{20.3, 17.9};
  const double force = 8.1, h = 1e-5;
  const InterpolatedResponse r = interpolate(table, p, force);
  const Eigen::VectorXd fd_x = (interpolate(table, {p[0] + h, p[1]}, force).value - interpolate(table, {p[0] - h, p[1]}, force).value) / (2 * h);
  const Eigen::VectorXd fd_f = (interpolate(table, p, force + h).value - interpolate(table, p, force - h).value) / (2 * h);
  CHECK((r.d_dx - fd_x).norm() < 1e-6 * (1 + fd_x.norm()));
  CHECK((r.d_dF - fd_f).norm() < 1e-6 * (1 + fd_f.norm()));
  CHECK(fd_f.norm() > 0);
  // Beyond the last level the response is held.
  CHECK(interpolate(table, p, 2 * table.forces_N.back()).d_dF.norm() == 0);
  // Hyperelastic scaling: twice the modulus presses at force F as the table does at F / 2.
  const ResponseTable stiffer = scaled_to_modulus(table, 2 * table.youngs_modulus_MPa);
  CHECK((2 * force * interpolate(stiffer, p, 2 * force).value - force * interpolate(table, p, force).value).norm() < 1e-12 * r.value.norm() * force);
  ResponseTable back;
  REQUIRE(deserialize(serialize(table), back));
  CHECK(back.forces_N == table.forces_N);
  CHECK(back.uL_per_N == table.uL_per_N);

  // Inversion of the law's volumes: the load-dependent table recovers the press; the linear
  // one, which lacks the drift, overestimates the force.
  const VolumeNoise noise;
  for (const Vec2 at : {table.point_mm(14, 30), table.point_mm(24, 24)})
    for (double force_N : {3.0, 12.0}) {
      const Eigen::VectorXd v = law_volumes(f.table, at, force_N);
      const Inversion located = locate(table, f.layout, v, noise);
      INFO("at (" << at[0] << ", " << at[1] << ") " << force_N << " N -> (" << located.at_mm[0] << ", " << located.at_mm[1] << "), " << located.force_N << " N");
      CHECK(std::hypot(located.at_mm[0] - at[0], located.at_mm[1] - at[1]) < 1e-4);
      CHECK(located.force_N == Approx(force_N).epsilon(1e-6));
      CHECK(located.consistent == true);
      CHECK(force_at(table, at, v, noise).force_N == Approx(force_N).epsilon(1e-9));
      CHECK(force_at(table, at, v, noise, ForceFit::total).force_N == Approx(force_N).epsilon(1e-9));
      CHECK(force_at(f.table, at, v, noise).force_N > force_N * (1 - 0.5 * kDrift_per_N * force_N));
    }
}

TEST_CASE("load-dependent response measured on a coarser mesh: a bias common to its linear table and its presses cancels") {
  const PadFixture& f = pad();
  // The coarser mesh's responses are 4 % larger everywhere; its finite-strain presses follow
  // the same law over its own linear table.
  ResponseTable coarse = f.table;
  for (double& s : coarse.uL_per_N) s *= 1.04;
  const SweepData coarse_sweep = law_sweep(f.layout, coarse);
  const ResponseTable corrected = with_finite_strain_levels(f.table, coarse_sweep, 24, &coarse);
  const ResponseTable same_mesh_reading = with_finite_strain_levels(f.table, coarse_sweep);  // q measured against the wrong linear table
  for (const Vec2 at : {f.table.point_mm(14, 30), f.table.point_mm(24, 24)})
    for (double force : {2.9, 11.6}) {
      const Eigen::VectorXd expected = law_volumes(f.table, at, force);
      CHECK((force * interpolate(corrected, at, force).value - expected).norm() < 1e-9 * expected.norm());
      CHECK((force * interpolate(same_mesh_reading, at, force).value - expected).norm() > 0.03 * expected.norm());
    }
  // Presses that carry their own linear reference (the same mesh and punch constraint, here
  // 2 % off the coarse table's weak punch): q is measured against it, not the table.
  SweepData referenced = coarse_sweep;
  for (SweepPoint& p : referenced.points) {
    const Eigen::VectorXd s = 1.02 * interpolate(coarse, p.at_mm).value;
    const std::vector<double> reference = reference_responses(coarse);
    p.linear_uL_per_N.assign(s.data(), s.data() + s.size());
    for (int c = 0; c < s.size(); ++c)
      p.volume_change_uL[c] = p.force_N * s[c] + p.force_N * (std::abs(s[c]) + reference[c]) * kDrift_per_N * p.force_N;
  }
  const ResponseTable from_references = with_finite_strain_levels(f.table, referenced, 24, &coarse);
  for (const Vec2 at : {f.table.point_mm(14, 30), f.table.point_mm(24, 24)})
    for (double force : {2.9, 11.6}) {
      const Eigen::VectorXd expected = law_volumes(f.table, at, force);
      CHECK((force * interpolate(from_references, at, force).value - expected).norm() < 1e-9 * expected.norm());
    }
  ResponseTable other_cavities = coarse;
  other_cavities.cavities = 3;
  CHECK_THROWS_AS(with_finite_strain_levels(f.table, coarse_sweep, 24, &other_cavities), InputError);
}

TEST_CASE("a coarser finite-strain correction is pressed with the table's rim size") {
  // The pad's sizes: the rim a third of the surface size unless the layout gives it.
  MeshSettings table = load_layout(test::source_path("layouts/pad.toml")).mesh;
  REQUIRE(table.rim_size_mm == 0);
  const MeshSettings coarse = levels_mesh_settings(table, 1.9);
  CHECK(coarse.size_mm == Approx(1.9 * table.size_mm));
  CHECK(coarse.cavity_size_mm == Approx(1.9 * table.cavity_size_mm));
  CHECK(coarse.surface_size_mm == Approx(1.9 * table.surface_size_mm));
  CHECK(rim_element_size_mm(coarse) == Approx(table.surface_size_mm / 3));
  table.rim_size_mm = 0.39;
  CHECK(rim_element_size_mm(levels_mesh_settings(table, 1.9)) == 0.39);
  CHECK(rim_element_size_mm(scaled_element_sizes(table, 1.9)) == Approx(1.9 * 0.39));
}

TEST_CASE("the inversion's Cramér–Rao bound matches the scatter of its estimates under the noise model") {
  // Volumes from the table itself (an exact model) plus the noise model's Gaussian noise: an
  // efficient estimator's RMS position error and force std equal the bound (large-sample
  // identity), so the bound is checked against the estimator, not against its own formula.
  const PadFixture& f = pad();
  const VolumeNoise noise;
  std::mt19937 random(11);
  std::normal_distribution<double> gauss;
  for (const Vec2 at : {Vec2{20.3, 17.9}, Vec2{33.2, 36.1}}) {
    const double force = 5.0;
    const Eigen::VectorXd exact = force * interpolate(f.table, at).value;
    const int draws = 400;
    double squared_distance = 0, squared_force = 0, squared_force_known_point = 0;
    // The bound at the truth: the noise-free inversion's (its estimate is the true press).
    const ErrorBound bound = locate(f.table, f.layout, exact, noise).bound, force_bound = force_at(f.table, at, exact, noise).bound;
    for (int d = 0; d < draws; ++d) {
      Eigen::VectorXd v = exact;
      for (int c = 0; c < v.size(); ++c) v[c] += (noise.relative * std::abs(exact[c]) + noise.floor_uL) * gauss(random);
      const Inversion located = locate(f.table, f.layout, v, noise);
      squared_distance += std::pow(std::hypot(located.at_mm[0] - at[0], located.at_mm[1] - at[1]), 2);
      squared_force += std::pow(located.force_N - force, 2);
      const Inversion known = force_at(f.table, at, v, noise);
      squared_force_known_point += std::pow(known.force_N - force, 2);
    }
    REQUIRE(bound.identifiable);
    REQUIRE(force_bound.identifiable);
    CHECK(force_bound.position_mm == 0);
    INFO("at (" << at[0] << ", " << at[1] << "): RMS distance " << std::sqrt(squared_distance / draws) << " mm against the bound " << bound.position_mm);
    // 400 draws: the RMS scatters by about 4 % (a χ² of 800 or 400 degrees of freedom).
    CHECK(std::sqrt(squared_distance / draws) == Approx(bound.position_mm).epsilon(0.12));
    CHECK(std::sqrt(squared_force / draws) == Approx(bound.force_N).epsilon(0.12));
    CHECK(std::sqrt(squared_force_known_point / draws) == Approx(force_bound.force_N).epsilon(0.12));
    // Knowing the point can only help.
    CHECK(force_bound.force_N <= bound.force_N);
  }
  // The summary carries the bounds beside the errors.
  std::vector<ScoredPress> presses{{{10, 10}, {10.3, 10.4}, 4, 4.2, ErrorBound{true, 0.5, 0.1}}, {{20, 10}, {20, 10}, 4, 4, ErrorBound{true, 1.0, 0.2}},
                                   {{20, 20}, {21, 20}, 4, 4.4, std::nullopt}};
  const ErrorSummary e = summarize_errors(presses, 0, 100);
  CHECK(e.bounded_points == 2);
  CHECK(e.position_bound_rms_mm == Approx(std::sqrt((0.25 + 1.0) / 2)));
  CHECK(e.force_bound_percent == Approx(100 * (0.1 + 0.2) / 2 / 4));
  CHECK(e.position_rms_mm == Approx(std::sqrt((0.25 + 1.0) / 3)));
}

TEST_CASE("modulus fit recovers the modulus that produced the volumes") {
  const PadFixture& f = pad();
  // Volumes of a material twice as stiff, two cavities of each press measured, one not.
  const double nan = std::nan("");
  std::vector<PressReading> presses;
  for (const Vec2 at : {f.table.point_mm(5, 30), f.table.point_mm(24, 24)}) {
    const Eigen::VectorXd v = 0.5 * f.volumes(at, 4.0);
    presses.push_back({at, 4.0, {v[0], v[1], nan, v[3]}, {0, 0, 0, 0}});
  }
  const ModulusFit fit = fit_modulus(f.table, presses, VolumeNoise{});
  CHECK(fit.readings == 6);
  CHECK(fit.youngs_modulus_MPa == Approx(2 * f.layout.material.youngs_modulus_MPa).epsilon(1e-9));
  CHECK(fit.chi2 < 1e-12);
  // Scatter raises the standard error.
  presses[0].volume_uL[0] *= 1.1;
  const ModulusFit noisy = fit_modulus(f.table, presses, VolumeNoise{});
  CHECK(noisy.standard_error_MPa > fit.standard_error_MPa);
  // Its interval: ± z·SE while the stated stds explain the scatter, ± t(5 dof)·SE once the
  // scatter sets the error.
  CHECK(fit.interval_95_MPa[1] - fit.youngs_modulus_MPa == Approx(1.959964 * fit.standard_error_MPa).epsilon(1e-6));
  CHECK(noisy.interval_95_MPa[1] - noisy.youngs_modulus_MPa == Approx(2.570582 * noisy.standard_error_MPa).epsilon(1e-6));
  CHECK(noisy.youngs_modulus_MPa - noisy.interval_95_MPa[0] == Approx(2.570582 * noisy.standard_error_MPa).epsilon(1e-6));
}

TEST_CASE("Student's t quantiles match the closed forms and the tables") {
  // Closed forms: ν = 1 (Cauchy) tan(π(p − 1/2)); ν = 2 (2p − 1)·sqrt(2/(1 − (2p − 1)²)).
  for (const double p : {0.6, 0.975, 0.9995}) {
    CHECK(student_t_quantile(p, 1) == Approx(std::tan(M_PI * (p - 0.5))).epsilon(1e-9));
    const double a = 2 * p - 1;
    CHECK(student_t_quantile(p, 2) == Approx(a * std::sqrt(2 / (1 - a * a))).epsilon(1e-9));
  }
  // Published 97.5 % points (5 and 30 degrees of freedom) and the normal limit.
  CHECK(student_t_quantile(0.975, 5) == Approx(2.570582).epsilon(1e-6));
  CHECK(student_t_quantile(0.975, 30) == Approx(2.042272).epsilon(1e-6));
  CHECK(student_t_quantile(0.975, 100000) == Approx(1.959964).epsilon(1e-4));
  CHECK(student_t_quantile(0.5, 7) == Approx(0.0).margin(1e-12));
}

TEST_CASE("chi-square quantiles match the closed forms and the tables") {
  // Closed forms: k = 2 is exponential, x = −2 ln(1 − p); k = 1 is a squared normal, so its
  // quantile at p is the normal's at (1 + p)/2, squared: the 0.95 point 1.959964².
  for (const double p : {0.5, 0.9, 0.999}) CHECK(chi_square_quantile(p, 2) == Approx(-2 * std::log(1 - p)).epsilon(1e-10));
  CHECK(chi_square_quantile(0.95, 1) == Approx(1.959964 * 1.959964).epsilon(1e-6));
  // Published 99.9 % points, the limit an inversion is judged by (1, 3, 5 and 10 degrees
  // of freedom), and the 95 % point for 4.
  CHECK(chi_square_quantile(0.999, 1) == Approx(10.828).epsilon(1e-4));
  CHECK(chi_square_quantile(0.999, 3) == Approx(16.266).epsilon(1e-4));
  CHECK(chi_square_quantile(0.999, 5) == Approx(20.515).epsilon(1e-4));
  CHECK(chi_square_quantile(0.999, 10) == Approx(29.588).epsilon(1e-4));
  CHECK(chi_square_quantile(0.95, 4) == Approx(9.4877).epsilon(1e-4));
  CHECK_THROWS_AS(chi_square_quantile(1.0, 3), InputError);
}
