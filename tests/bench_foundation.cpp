// Benchmarks of the foundation (not a test): prints Markdown tables for the README.
//   build/cavsim_bench [pad|sphere|indent|conditioning|traces|sweep [naive points]|reuse|nonlinear [size scale [model [force N [compare]]]]|all]
// Times are wall-clock seconds on this machine; errors are against closed forms or the
// finest mesh of the series.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "designer/commands.hpp"
#include "layouts/layouts.hpp"
#include "mesher/mesher.hpp"
#include "sim/indentation_sweep.hpp"
#include "sim/linear_static.hpp"
#include "sim/nonlinear_static.hpp"
#include "sim/touch_compliance.hpp"
#include "sim/trace.hpp"

using namespace cavsim;
using Clock = std::chrono::steady_clock;

namespace {

double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }
constexpr double kPi = 3.14159265358979323846;

struct Timed {
  double mesh_s, assemble_s, solve_s;
  int nodes;
  IndentResult result;
};

Timed timed_indent(const Layout& layout, const Vec2& at) {
  const double radius = layout.indenter.diameter_mm / 2;
  auto t = Clock::now();
  const MeshResult meshed = mesh_layout(MeshRequest{layout, {Footprint{at, radius, 0}}}, false);
  const double mesh_s = since(t);
  t = Clock::now();
  const LinearBody body = make_linear_body(meshed.mesh, layout.material, parse_volumetric(layout.mesh.volumetric));
  const double assemble_s = since(t);
  t = Clock::now();
  IndentResult result = indent_flat_punch(body, at, radius, {IndentControl::Kind::depth, 1.0});
  return {mesh_s, assemble_s, since(t), meshed.mesh.node_count(), result};
}

void pad_series() {
  const Layout base = load_layout(std::string(CAVSIM_SOURCE_DIR) + "/layouts/pad.toml");
  std::printf("\n### Default pad: mesh and solve time per mesh size (indent 1 mm over the left cavity at (8, 26.5))\n\n");
  std::printf("| size scale | nodes | mesh s | assemble s | factor+solve s | force N | dV left uL | dV error vs finest |\n|---|---|---|---|---|---|---|---|\n");
  const double scales[] = {1.5, 1.0, 0.75, 0.5};
  std::vector<Timed> runs;
  for (double s : scales) {
    Layout layout = base;
    layout.mesh = scaled_element_sizes(layout.mesh, s);
    runs.push_back(timed_indent(layout, {8, 26.5}));
  }
  const double reference = runs.back().result.volume_change_uL[0];
  for (size_t i = 0; i < runs.size(); ++i)
    std::printf("| %.2f | %d | %.2f | %.2f | %.2f | %.4f | %.3f | %+.2f %% |\n", scales[i], runs[i].nodes, runs[i].mesh_s, runs[i].assemble_s,
                runs[i].solve_s, runs[i].result.force_N, runs[i].result.volume_change_uL[0], 100 * (runs[i].result.volume_change_uL[0] / reference - 1));
}

void sphere_series() {
  std::printf("\n### Pressurised sphere (a = 1 mm, cube 30 mm, nu = 0.45): error vs run time\n\n");
  std::printf("| order | element | cavity size / a | nodes | assemble+solve s | dV error | observed order |\n|---|---|---|---|---|---|---|\n");
  const double nu = 0.45, p = 1e-3, mu = 1 / (2 * (1 + nu));
  const double expected = kPi * p / mu;
  for (const auto& [order, volumetric] : {std::make_pair(1, Volumetric::full), std::make_pair(2, Volumetric::full), std::make_pair(2, Volumetric::mean)}) {
    double previous_error = 0, previous_h = 0;
    for (double h : {0.6, 0.45, 0.3, 0.2, 0.15}) {
      if (order == 1 && h < 0.2) continue;  // P1 at 0.15 a is beyond this machine's patience
      Layout layout;
      layout.name = "sphere";
      layout.body.size_mm = {30, 30, 30};
      layout.material = {1.0, nu};
      Cavity c;
      c.name = "s";
      c.from_mm = c.to_mm = {15, 15, 15};
      c.radius_mm = 1;
      layout.cavities = {c};
      layout.mesh = default_mesh_settings(layout);
      layout.mesh.order = order;
      layout.mesh.cavity_size_mm = h;
      layout.mesh.surface_size_mm = layout.mesh.size_mm;
      const MeshResult meshed = mesh_layout(MeshRequest{layout, {}}, true);
      const auto t = Clock::now();
      const LinearBody body = make_linear_body(meshed.mesh, layout.material, volumetric);
      const double dv = pressurize(body, 0, p).volume_change_uL[0];
      const double seconds = since(t);
      const double error = dv / expected - 1;
      std::string rate = "";
      if (previous_h > 0) rate = std::to_string(std::log(std::abs(previous_error / error)) / std::log(previous_h / h)).substr(0, 4);
      std::printf("| %d | %s | %.2f | %d | %.2f | %+.3f %% | %s |\n", order, volumetric == Volumetric::mean ? "mean dilatation" : "full", h, meshed.mesh.node_count(),
                  seconds, 100 * error, rate.c_str());
      previous_error = error;
      previous_h = h;
    }
  }
}

void indent_end_to_end() {
  std::printf("\n### One indentation of the default pad, end to end (`cavsim indent layouts/pad.toml --at 8,26.5 --depth 1`)\n\n");
  std::printf("| mesh | wall s | of which mesh s |\n|---|---|---|\n");
  IndentCommand command;
  command.layout_path = std::string(CAVSIM_SOURCE_DIR) + "/layouts/pad.toml";
  command.at_mm = {8, 26.5};
  command.depths_mm = {1.0};
  command.mesh.use_cache = false;
  for (const char* label : {"fresh (no cache)", "cached"}) {
    const auto t = Clock::now();
    const nlohmann::json out = run_indent(command);
    std::printf("| %s | %.2f | %.2f |\n", label, since(t), out["seconds"]["mesh"].get<double>());
    command.mesh.use_cache = true;
  }
}

// The pad pressed over its left cavity at the paper's force levels with each model: the
// volume-per-force ratio (Table I trend), depth, Newton iterations, factorisations and
// time. compare_reuse: each finite-strain press again with a factorisation per tangent.
void nonlinear_levels(double size_scale, const std::string& only_model, double only_force_N, bool compare_reuse) {
  Layout layout = load_layout(std::string(CAVSIM_SOURCE_DIR) + "/layouts/pad.toml");
  layout.mesh = scaled_element_sizes(layout.mesh, size_scale);
  const Vec2 at{8, 26.5};
  const double radius = layout.indenter.diameter_mm / 2;
  const MeshResult meshed = mesh_layout(MeshRequest{layout, {Footprint{at, radius, 0}}});
  std::printf("\n### Pad, force-controlled press over the left cavity at (8, 26.5), mesh size scale %.2f (%d nodes)\n\n", size_scale,
              meshed.mesh.node_count());
  std::printf("| model | force N | depth mm | dV left uL | dV/F uL/N | contact mm2 | Newton its | factorisations | depth steps | s |\n"
              "|---|---|---|---|---|---|---|---|---|---|\n");
  const LinearBody linear = make_linear_body(meshed.mesh, layout.material, Volumetric::mean);
  for (Model model : {Model::linear, Model::corotational, Model::neohookean}) {
    if (!only_model.empty() && model_name(model) != only_model) continue;
    for (double force : {3.3, 6.19, 9.42, 15.0})
      for (bool reuse : {true, false}) {
        if ((only_force_N > 0 && force != only_force_N) || (!reuse && (!compare_reuse || model == Model::linear))) continue;
        const auto t = Clock::now();
        const IndentControl control{IndentControl::Kind::force, force};
        NewtonSettings settings;
        settings.reuse_factorization = reuse;
        const std::string label = model_name(model) + (reuse ? "" : " (factorisation per tangent)");
        IndentResult r;
        try {
          r = model == Model::linear
                  ? indent_flat_punch(linear, at, radius, control)
                  : indent_flat_punch_nonlinear(NonlinearBody(meshed.mesh, layout.material, Volumetric::mean, model), at, radius, control, settings);
        } catch (const NumericalError& e) {
          std::printf("| %s | %.2f | failed after %.1f s: %s |\n", label.c_str(), force, since(t), e.what());
          continue;
        }
        std::printf("| %s | %.2f | %.3f | %.2f | %.2f | %.1f | %d | %d | %d | %.1f |\n", label.c_str(), r.force_N, r.depth_mm, r.volume_change_uL[0],
                    -r.volume_change_uL[0] / r.force_N, r.contact_area_mm2, r.newton_iterations, r.factorizations, r.depth_steps, since(t));
        std::fflush(stdout);
      }
  }
}

// Trace ingestion: throughput on a long 6-cavity recording, and the sensor round-trip
// error against the sensor's white noise.
void trace_benchmark() {
  const double dt = 1.0 / 2300;
  // A press every 5 s: ten 0.02 s ramps of a tenth of the target each 0.1 s, hold 1 s, release.
  const auto presses = [&](int count, const std::vector<double>& target) {
    std::vector<std::vector<double>> v(target.size());
    const auto push = [&](double f) {
      for (size_t c = 0; c < target.size(); ++c) v[c].push_back(f * target[c]);
    };
    for (int p = 0; p < count; ++p) {
      for (int k = 0; k < 2300; ++k) push(0);
      for (int step = 1; step <= 10; ++step)
        for (int k = 0; k < 230; ++k) push(std::min(1.0 * step, step - 1 + k / 46.0) / 10);
      for (int k = 0; k < 2300; ++k) push(1);
      for (int k = 0; k < 230; ++k) push(1 - k / 230.0);
      for (int k = 0; k < 2300 * 3 / 2; ++k) push(0);
    }
    return v;
  };
  const std::vector<std::string> six = {"c1", "c2", "c3", "c4", "c5", "c6"};
  const std::vector<double> targets = {-40, -12, -3, -1, -0.5, -20};
  const Trace long_trace = record_flows(presses(120, targets), dt, six, FlowSensorModel{}, 3);
  const std::string text = trace_csv(long_trace);
  auto t = Clock::now();
  const Trace parsed = parse_trace(text, "bench.csv", six);
  const double parse_s = since(t);
  t = Clock::now();
  const IngestResult ingested = ingest(parsed, IngestSettings{});
  const double ingest_s = since(t);
  const double duration = parsed.time_s.back() - parsed.time_s.front();
  std::printf("\n### Trace ingestion (6 cavities, %zu samples = %.0f s at 230 Hz, %zu presses found of 120)\n\n", parsed.time_s.size(), duration,
              ingested.presses.size());
  std::printf("| stage | s | samples/s | × real time |\n|---|---|---|---|\n");
  std::printf("| parse CSV | %.3f | %.2e | %.0f |\n| ingest | %.3f | %.2e | %.0f |\n", parse_s, parsed.time_s.size() / parse_s, duration / parse_s, ingest_s,
              parsed.time_s.size() / ingest_s, duration / ingest_s);
  std::printf("\n### Sensor round trip: volume error against white noise (20 presses per row, seeds 1-20)\n\n");
  std::printf("| white noise uL/s | presses found | mean abs error %% (-40 uL) | max %% (-40 uL) | mean abs error uL (-0.5 uL) | max uL (-0.5 uL) |\n|---|---|---|---|---|---|\n");
  for (double noise : {0.5, 1.0, 2.0, 4.0}) {
    FlowSensorModel sensor;
    sensor.white_noise_uL_per_s = noise;
    int found = 0;
    double sum_big = 0, max_big = 0, sum_small = 0, max_small = 0;
    for (unsigned seed = 1; seed <= 20; ++seed) {
      const IngestResult r = ingest(record_flows(presses(1, targets), dt, six, sensor, seed), IngestSettings{});
      if (r.presses.size() != 1) continue;
      ++found;
      const double big = std::abs(r.presses[0].volume_change_uL[0] / targets[0] - 1) * 100, small = std::abs(r.presses[0].volume_change_uL[4] - targets[4]);
      sum_big += big, max_big = std::max(max_big, big), sum_small += small, max_small = std::max(max_small, small);
    }
    std::printf("| %.1f | %d / 20 | %.2f | %.2f | %.3f | %.3f |\n", noise, found, sum_big / std::max(found, 1), max_big, sum_small / std::max(found, 1), max_small);
  }
}

// Spectral condition number of the free stiffness of the default pad, against ν (at the
// pad's mesh) and against mesh size (at the pad's ν), for both P2 elements.
void conditioning_series() {
  const Layout base = load_layout(std::string(CAVSIM_SOURCE_DIR) + "/layouts/pad.toml");
  std::printf("\n### Conditioning of the pad's stiffness (bottom fixed; power and inverse iteration, 100 steps each)\n\n");
  std::printf("| size scale | nu | element | free DOFs | lambda_min N/mm | lambda_max N/mm | condition | factor s |\n|---|---|---|---|---|---|---|---|\n");
  const auto row = [&](double scale, double nu, Volumetric volumetric) {
    Layout layout = base;
    layout.material.poisson_ratio = nu;
    layout.mesh = scaled_element_sizes(layout.mesh, scale);
    const MeshResult meshed = mesh_layout(MeshRequest{layout, {}});
    const LinearBody body = make_linear_body(meshed.mesh, layout.material, volumetric);
    const ConstrainedSystem system(body.stiffness, bottom_dofs(meshed.mesh));
    const ConstrainedSystem::Spectrum s = system.spectrum(100);
    std::printf("| %.2f | %.4f | %s | %d | %.3e | %.3e | %.2e | %.2f |\n", scale, nu, volumetric == Volumetric::mean ? "P2 mean" : "P2 full",
                static_cast<int>(body.stiffness.rows() - bottom_dofs(meshed.mesh).size()), s.lambda_min, s.lambda_max, s.condition(), system.factorization_seconds());
    std::fflush(stdout);
  };
  for (Volumetric v : {Volumetric::mean, Volumetric::full})
    for (double nu : {0.3, 0.45, 0.48, 0.49, 0.499, 0.4999}) row(1.5, nu, v);
  for (double scale : {2.0, 1.5, 1.0, 0.75}) row(scale, 0.48, Volumetric::mean);
}

// Paper protocol on the default pad: the condensed fast path against the naive path that
// refactorises per indentation and solves for the punch's surface nodes (same weak contact;
// timed on `naive_points` indentations spread over the protocol and scaled to its count).
void sweep_benchmark(int naive_points) {
  const Layout layout = load_layout(std::string(CAVSIM_SOURCE_DIR) + "/layouts/pad.toml");
  const MeshResult meshed = mesh_layout(MeshRequest{layout, {}});
  auto t = Clock::now();
  const LinearBody body = make_linear_body(meshed.mesh, layout.material, Volumetric::mean);
  const double assemble_s = since(t);
  const double plain_factor_s = ConstrainedSystem(body.stiffness, bottom_dofs(meshed.mesh)).factorization_seconds();
  t = Clock::now();
  const SweepData fast = run_linear_sweep(layout, condense_for_sweep(layout, body, SweepSettings{}), paper_protocol(), SweepSettings{});
  const double fast_s = since(t);
  const double radius = layout.indenter.diameter_mm / 2;
  t = Clock::now();
  double worst_difference = 0;
  int naive_indentations = 0;
  const int stride = std::max<int>(1, fast.points.size() / naive_points);
  for (size_t p = 0; p < fast.points.size() && naive_indentations < naive_points; p += stride, ++naive_indentations) {
    const SweepPoint& point = fast.points[p];
    const IndentResult direct = indent_flat_punch_weak(body, point.at_mm, radius, {IndentControl::Kind::depth, point.depth_mm});
    worst_difference = std::max(worst_difference, std::abs(direct.force_N / point.force_N - 1));
    for (size_t c = 0; c < direct.volume_change_uL.size(); ++c)
      worst_difference = std::max(worst_difference, std::abs(direct.volume_change_uL[c] - point.volume_change_uL[c]) / std::abs(direct.volume_change_uL[c]));
  }
  const double naive_per_point_s = since(t) / naive_indentations;
  const double naive_total_s = naive_per_point_s * fast.points.size();
  std::printf("\n### Paper protocol on the default pad (%d nodes, %d condensed touch DOFs, %zu indentations)\n\n", meshed.mesh.node_count(), fast.condensed_dofs,
              fast.points.size());
  std::printf("| quantity | seconds |\n|---|---|\n");
  std::printf("| assembly | %.2f |\n| one plain factorisation (bottom fixed) | %.2f |\n", assemble_s, plain_factor_s);
  std::printf("| fast path: factorisation with touch DOFs last | %.2f |\n| fast path: condensation (trailing inverse + %zu adjoint solves) | %.2f |\n",
              fast.seconds.factorize_s, layout.cavities.size(), fast.seconds.condense_s);
  std::printf("| fast path: %zu indentations | %.3f |\n| fast path: maps (%d × %d, on a lattice grown by one spacing) | %.2f |\n", fast.points.size(),
              fast.seconds.points_s, SweepSettings{}.map_nx, SweepSettings{}.map_ny, fast.seconds.maps_s);
  std::printf("| fast path total (after assembly) | %.2f |\n| naive path per indentation (mean of %d) | %.2f |\n| naive path, %zu indentations (scaled) | %.0f |\n",
              fast_s, naive_indentations, naive_per_point_s, fast.points.size(), naive_total_s);
  std::printf("\nfast total / plain factorisation = %.2f; naive / fast = %.0f; worst relative difference fast vs naive on the timed points = %.1e\n",
              fast_s / plain_factor_s, naive_total_s / fast_s, worst_difference);
}

// What each reuse path of `cavsim explore` saves on one pad design (the pad space's sweep:
// 5x5 presses at 3 N, 13x13 maps), against a cold evaluation (fresh mesh, on all cores).
void reuse_benchmark() {
  const Layout layout = load_layout(std::string(CAVSIM_SOURCE_DIR) + "/layouts/pad.toml");
  SweepSettings settings;
  settings.map_nx = settings.map_ny = 13;
  const SweepProtocol protocol{"grid 5x5", {{"grid", 5, 5, {3.0}}}};
  const SweepProtocol other{"grid 7x7", {{"grid", 7, 7, {3.0, 9.0}}}};
  const auto evaluate = [&](bool use_cache) {
    const auto t = Clock::now();
    const MeshResult meshed = mesh_layout(MeshRequest{layout, {}}, use_cache);
    const LinearBody body = make_linear_body(meshed.mesh, layout.material, Volumetric::mean);
    TouchCompliance surface = condense_for_sweep(layout, body, settings);
    run_linear_sweep(layout, surface, protocol, settings);
    return since(t);
  };
  const double cold_s = evaluate(false), cached_mesh_s = evaluate(true);
  const MeshResult meshed = mesh_layout(MeshRequest{layout, {}});
  const LinearBody body = make_linear_body(meshed.mesh, layout.material, Volumetric::mean);
  TouchCompliance surface = condense_for_sweep(layout, body, settings);
  auto t = Clock::now();
  surface.set_youngs_modulus(2 * layout.material.youngs_modulus_MPa);
  Layout stiffer = layout;
  stiffer.material.youngs_modulus_MPa *= 2;
  run_linear_sweep(stiffer, surface, protocol, settings);
  const double material_s = since(t);
  t = Clock::now();
  run_linear_sweep(stiffer, surface, other, settings);
  const double protocol_s = since(t);
  std::printf("\n### Reuse paths of one pad design (%d nodes)\n\n| evaluation | s | speed-up |\n|---|---|---|\n", meshed.mesh.node_count());
  std::printf("| cold (mesh, assemble, factorise + condense, sweep) | %.2f | 1 |\n", cold_s);
  std::printf("| cached mesh | %.2f | %.1f |\n", cached_mesh_s, cold_s / cached_mesh_s);
  std::printf("| material only (E scaled, no refactorisation) | %.2f | %.0f |\n", material_s, cold_s / material_s);
  std::printf("| protocol only (7x7 at 3 and 9 N on the same factorisation) | %.2f | %.0f |\n", protocol_s, cold_s / protocol_s);
}

}  // namespace

int main(int argc, char** argv) {
  start_process(argv);
  const std::string which = argc > 1 ? argv[1] : "all";
  if (which == "reuse" || which == "all") reuse_benchmark();
  if (which == "pad" || which == "all") pad_series();
  if (which == "sphere" || which == "all") sphere_series();
  if (which == "indent" || which == "all") indent_end_to_end();
  if (which == "conditioning" || which == "all") conditioning_series();
  if (which == "traces" || which == "all") trace_benchmark();
  if (which == "sweep" || which == "all") sweep_benchmark(argc > 2 ? std::atoi(argv[2]) : 20);
  if (which == "nonlinear" || which == "all")
    nonlinear_levels(argc > 2 ? std::atof(argv[2]) : 1.0, argc > 3 ? argv[3] : "", argc > 4 ? std::atof(argv[4]) : 0.0, argc > 5 && std::string(argv[5]) == "compare");
  return 0;
}
