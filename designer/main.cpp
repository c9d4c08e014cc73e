// The `cavsim` command: parses the command line, runs one subcommand, prints its result.
// Exit status: 0 success, 2 bad input, 1 numerical failure.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>
#include <sstream>

#include "designer/commands.hpp"
#include "designer/evaluate.hpp"
#include "designer/explore.hpp"
#include "designer/traces.hpp"
#include "layouts/errors.hpp"
#include "reports/output_files.hpp"
#include "sim/ordering_cache.hpp"

namespace {

using cavsim::InputError;

// "X,Y" -> {X, Y} in mm.
cavsim::Vec2 parse_point(const std::string& text, const std::string& option) {
  std::istringstream in(text);
  double x = 0, y = 0;
  char comma = 0;
  if (!(in >> x >> comma >> y) || comma != ',' || !(in >> std::ws).eof())
    throw InputError(option + ": expected X,Y in mm, got \"" + text + "\"");
  return {x, y};
}

void print_human(const nlohmann::json& value, int indent = 0) {
  for (const auto& [key, item] : value.items()) {
    std::cout << std::string(indent, ' ') << key << ':';
    if (item.is_object()) {
      std::cout << '\n';
      print_human(item, indent + 2);
    } else {
      std::cout << ' ' << item.dump() << '\n';
    }
  }
}

void add_mesh_options(CLI::App* command, cavsim::MeshOverrides& mesh) {
  command->add_option("--size", mesh.size_mm, "far-field element size (mm); cavity, surface and rim sizes scale with it");
  command->add_option("--order", mesh.order, "element order: 1 (4-node) or 2 (10-node tets)");
  command->add_flag("!--no-cache", mesh.use_cache, "remesh even when a cached mesh exists (and order the system afresh)");
}

}  // namespace

int main(int argc, char** argv) {
  cavsim::start_process(argv);
  CLI::App app{"cavsim: design and simulation of pneumatic soft mechanosensors (units: mm, N, MPa, kPa for --pressure, uL)"};
  app.require_subcommand(1);
  bool json = false;
  std::string result_path;
  app.add_flag("--json", json, "print one JSON object on stdout and nothing else");
  app.add_option("--result", result_path, "also write the JSON result to this file (atomically)");

  cavsim::MeshCommand mesh;
  CLI::App* mesh_cmd = app.add_subcommand("mesh", "mesh a layout with gmsh and report sizes, cavity volumes and quality");
  mesh_cmd->add_option("layout", mesh.layout_path, "layout TOML file")->required();
  mesh_cmd->add_option("-o", mesh.msh_out, "write the mesh as a gmsh .msh file");
  add_mesh_options(mesh_cmd, mesh.mesh);

  cavsim::PressurizeCommand pressurize;
  CLI::App* pressurize_cmd = app.add_subcommand("pressurize", "pressure inside one cavity -> volume change of every cavity");
  pressurize_cmd->add_option("layout", pressurize.layout_path, "layout TOML file")->required();
  pressurize_cmd->add_option("--cavity", pressurize.cavity, "cavity name")->required();
  pressurize_cmd->add_option("--pressure", pressurize.pressure_kPa, "gauge pressure in kPa (positive inflates)")->required();
  pressurize_cmd->add_option("--model", pressurize.model, "linear (default), corotational or neohookean (the pressure follows the deformed wall)");
  pressurize_cmd->add_option("--deformed", pressurize.deformed_path, "write the deformed mesh with displacement and stress (.vtu or .msh)");
  add_mesh_options(pressurize_cmd, pressurize.mesh);

  cavsim::IndentCommand indent;
  std::string at_text;
  CLI::App* indent_cmd = app.add_subcommand("indent", "press the layout's indenter (flat, rounded rim or sphere) at X,Y -> force, contact area and cavity volume changes");
  indent_cmd->add_option("layout", indent.layout_path, "layout TOML file")->required();
  indent_cmd->add_option("--at", at_text, "indentation point X,Y in the layout frame (mm)")->required();
  auto* depth = indent_cmd->add_option("--depth", indent.depths_mm, "indentation depth (mm), depth-controlled; several, comma separated, are pressed in turn along one path")
                    ->delimiter(',');
  auto* force = indent_cmd->add_option("--force", indent.forces_N, "indentation force (N), force-controlled; several, comma separated, are pressed in turn along one path")
                    ->delimiter(',');
  depth->excludes(force);
  indent_cmd->add_option("--model", indent.model, "linear (default), corotational or neohookean");
  indent_cmd->add_flag("--newton-log", indent.newton_log, "finite-strain models: print each load step and Newton iteration on stderr");
  indent_cmd->add_option("--newton-budget", indent.newton_budget,
                         "finite-strain models: Newton iterations the press may spend on all its values; over it the press fails (exit 1; default 0: no limit)");
  indent_cmd->add_option("--deformed", indent.deformed_path, "write the deformed mesh with displacement and stress (.vtu or .msh)");
  add_mesh_options(indent_cmd, indent.mesh);

  cavsim::SweepCommand sweep;
  CLI::App* sweep_cmd = app.add_subcommand("sweep", "press the load button over the touch surface -> points.csv, sensing maps, index.html (linear fast path)");
  sweep_cmd->add_option("layout", sweep.layout_path, "layout TOML file")->required();
  auto* protocol = sweep_cmd->add_option("--protocol", sweep.protocol, "paper (default): the paper's training and test grids and levels");
  auto* grid = sweep_cmd->add_option("--grid", sweep.grid, "NxM: one grid spanning the sampling region instead of the protocol");
  protocol->excludes(grid);
  sweep_cmd->add_option("--levels", sweep.levels_N, "with --grid: nominal mean forces in N, comma separated (default 3)")->delimiter(',');
  sweep_cmd->add_option("--model", sweep.model, "linear (default; the condensed fast path), corotational or neohookean (a press per position, in --jobs worker processes)");
  sweep_cmd->add_option("--out", sweep.out_dir, "output directory")->required();
  sweep_cmd->add_option("--map-grid", sweep.map_grid, "NxM resolution of the sensing maps (default 25x25)");
  sweep_cmd->add_option("--map-force", sweep.map_force_N, "force (N) at which the error bounds are evaluated (default 3)");
  sweep_cmd->add_option("--level-depths", sweep.level_depths,
                        "finite-strain models: linear (default; the linear sweep's level depths) or calibrated (depths at which the finite-strain mean force is near the nominal one)");
  sweep_cmd->add_option("--jobs", sweep.jobs, "finite-strain models: worker processes pressing positions at once (default: one per core)");
  sweep_cmd->add_option("--newton-budget", sweep.newton_budget, cavsim::newton_budget_help("fails"));
  sweep_cmd->add_flag("--keep-going", sweep.keep_going,
                      "finite-strain models: leave out a press that fails and the levels above it at its position (listed under failed_presses) instead of stopping the sweep");
  add_mesh_options(sweep_cmd, sweep.mesh);

  cavsim::InvertCommand invert;
  std::vector<std::string> invert_at;
  CLI::App* invert_cmd = app.add_subcommand("invert", "cavity volume changes -> contact point and force (precomputed linear response; --model iterates the force through a finite-strain press)");
  invert_cmd->add_option("layout", invert.layout_path, "layout TOML file")->required();
  invert_cmd->add_option("--volumes", invert.volumes, "measured volume changes NAME=UL,... for every cavity (negative: shrunk)")->required();
  invert_cmd->add_option("--at", invert_at, "known contact point X,Y (mm): solve the force only; repeated: simultaneous contacts, one force each");
  auto* method = invert_cmd->add_option("--method", invert.method, "model (default: locate and force from the response), ann (the paper's network, trained on the response) or opti (force at --at)");
  invert_cmd->add_option("--fit", invert.fit, "with --at: fit the force to every cavity's reading (cavities, default) or to their sum (total: the paper's Eq. 5)");
  invert_cmd->add_option("--lattice", invert.lattice, "response table points per axis over the sampling region (default 49)");
  invert_cmd->add_option("--model", invert.model, "linear (default), corotational or neohookean: the force is iterated through a press of this model");
  invert_cmd->add_option("--response", invert.response,
                         "response table: linear (default), or corotational or neohookean for a load-dependent table (a 9x9 finite-strain sweep, computed once, cached)");
  invert_cmd->add_option("--levels-size-scale", invert.levels_size_scale,
                         "with --response corotational|neohookean: element sizes of the finite-strain sweep relative to the table's, but the rim's, 1 to 4 (default 1)");
  invert_cmd->add_option("--deformed", invert.deformed_path, "write the deformed mesh of the press found (.vtu or .msh)");
  add_mesh_options(invert_cmd, invert.mesh);

  cavsim::EvaluateCommand evaluate;
  CLI::App* evaluate_cmd = app.add_subcommand("evaluate", "the paper's scenarios (R-ANN, Opti, Transfer, Model) on virtual data -> Tables III/IV");
  evaluate_cmd->add_option("layout", evaluate.layout_path, "layout TOML file")->required();
  evaluate_cmd->add_option("--out", evaluate.out_dir, "output directory")->required();
  evaluate_cmd->add_option("--truth-scale", evaluate.truth_scale, "element sizes of the measured model relative to the inverting one (default 0.7)");
  evaluate_cmd->add_option("--measured-model", evaluate.measured_model, "model of the measured data: linear (default), corotational or neohookean");
  evaluate_cmd->add_option("--inverting-model", evaluate.inverting_model,
                           "response table of the inverting model: linear (default), or corotational or neohookean levels from a 9x9 finite-strain sweep");
  evaluate_cmd->add_option("--levels-size-scale", evaluate.levels_size_scale,
                           "with --inverting-model corotational|neohookean: element sizes of its finite-strain sweep relative to the inverting mesh, but the rim's, 1 to 4 (default 1)");
  evaluate_cmd->add_option("--jobs", evaluate.jobs, "finite-strain sweeps: worker processes pressing positions at once (default: one per core)");
  evaluate_cmd->add_option("--newton-budget", evaluate.newton_budget, cavsim::newton_budget_help("is left out"));
  evaluate_cmd->add_option("--seed", evaluate.seed, "seed of the sensor noise and the networks (default 1)");
  evaluate_cmd->add_option("--epochs", evaluate.epochs, "network training epochs (default 2000)");
  evaluate_cmd->add_flag("--measured-test-only", evaluate.measured_test_only,
                         "the measured model presses the test set only (a third of the presses); R-ANN and Opti, which need its training set, are left out");
  add_mesh_options(evaluate_cmd, evaluate.mesh);

  cavsim::TraceCommand trace;
  CLI::App* trace_cmd = app.add_subcommand("trace", "a bench trace (CSV) -> presses with cavity volumes, inverted when a layout is given");
  trace_cmd->add_option("file", trace.trace_path, "trace CSV file")->required();
  CLI::Option* trace_layout = trace_cmd->add_option("--layout", trace.layout_path, "layout TOML file: names the cavities and estimates each press");
  trace_cmd->add_option("--mean-filter", trace.mean_filter, "extra moving-mean window in samples (default 0: none)");
  trace_cmd->add_option("--max-gap", trace.max_gap_s, "largest allowed time step between samples, s (default 0.1)");
  add_mesh_options(trace_cmd, trace.mesh);
  for (const char* mesh_option : {"--size", "--order", "--no-cache"}) trace_cmd->get_option(mesh_option)->needs(trace_layout);

  cavsim::BenchCommand bench;
  std::string bench_at;
  CLI::App* bench_cmd = app.add_subcommand("bench", "the virtual test bench: presses at X,Y through the flow-sensor model -> a trace CSV");
  bench_cmd->add_option("layout", bench.layout_path, "layout TOML file")->required();
  bench_cmd->add_option("--at", bench_at, "press point X,Y (mm)")->required();
  bench_cmd->add_option("--levels", bench.levels_N, "force levels in N, comma separated, one press each")->required()->delimiter(',');
  bench_cmd->add_option("--out", bench.out_path, "trace CSV file to write")->required();
  bench_cmd->add_option("--seed", bench.seed, "seed of the sensor noise (default 1)");
  bench_cmd->add_option("--step", bench.step_mm, "carriage step in mm (default 0.04, the printer's full step; the paper used 0.1 at the pad's centre)");
  add_mesh_options(bench_cmd, bench.mesh);

  cavsim::CalibrateCommand calibrate;
  CLI::App* calibrate_cmd = app.add_subcommand("calibrate", "fit the Young's modulus that explains recorded presses (linear model)");
  calibrate_cmd->add_option("layout", calibrate.layout_path, "layout TOML file")->required();
  calibrate_cmd->add_option("--presses", calibrate.presses_path, "recorded presses CSV (see layouts/recorded/pad_table1.csv)")->required();
  calibrate_cmd->add_flag("--fit-nu", calibrate.fit_nu, "also fit the Poisson ratio (golden-section search on 0.40-0.4995, one response table per value tried)");
  add_mesh_options(calibrate_cmd, calibrate.mesh);

  cavsim::ValidateCommand validate;
  CLI::App* validate_cmd = app.add_subcommand("validate", "invert every press of recorded traces and compare with the recorded point and force");
  validate_cmd->add_option("layout", validate.layout_path, "layout TOML file")->required();
  validate_cmd->add_option("--traces", validate.traces_dir, "directory of trace CSV files (metadata x_mm, y_mm; a force_N column)")->required();
  validate_cmd->add_option("--out", validate.out_dir, "output directory")->required();
  add_mesh_options(validate_cmd, validate.mesh);

  cavsim::ExploreCommand explore;
  std::string shard_text;
  CLI::App* explore_cmd = app.add_subcommand("explore", "sweep every design of a design space and rank them (linear fast path)");
  explore_cmd->add_option("space", explore.space_path, "design-space TOML file (see layouts/spaces/)")->required();
  explore_cmd->add_option("--out", explore.out_dir, "output directory")->required();
  explore_cmd->add_option("--budget", explore.budget, "only the first N designs of the sample");
  explore_cmd->add_option("--shard", shard_text, "K/N: take the designs whose index is K modulo N");
  explore_cmd->add_flag("--resume", explore.resume, "keep the result files of finished designs");
  explore_cmd->add_option("--jobs", explore.jobs, "designs evaluated at once (default: one per core, each on one thread)");

  cavsim::MergeCommand merge;
  CLI::App* merge_cmd = app.add_subcommand("merge", "combine the output folders of explore shards into one exploration");
  merge_cmd->add_option("dirs", merge.dirs, "output folders of the shards (or one shared folder)")->required();
  merge_cmd->add_option("--out", merge.out_dir, "folder of the merged exploration (default: the first folder)");

  for (CLI::App* sub : {mesh_cmd, pressurize_cmd, indent_cmd, sweep_cmd, invert_cmd, evaluate_cmd, trace_cmd, bench_cmd, calibrate_cmd, validate_cmd, explore_cmd, merge_cmd}) {
    sub->add_flag("--json", json, "print one JSON object on stdout and nothing else");
    sub->add_option("--result", result_path, "also write the JSON result to this file (atomically)");
  }

  // A first word that is neither an option nor a command: name the commands there are.
  if (argc > 1 && argv[1][0] != '-') {
    std::string names;
    bool known = false;
    for (const CLI::App* sub : app.get_subcommands({})) {
      known = known || sub->get_name() == argv[1];
      names += (names.empty() ? "" : ", ") + sub->get_name();
    }
    if (!known) {
      std::cerr << "cavsim: error: unknown command \"" << argv[1] << "\" (expected one of: " << names << ")\n";
      return 2;
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);
    std::cerr << "cavsim: error: " << e.what() << "\n";
    return 2;
  }

  try {
    // --no-cache: nothing from the cache, the solver's orderings neither.
    for (const CLI::App* sub : app.get_subcommands())
      if (sub->get_option_no_throw("--no-cache") && sub->count("--no-cache") > 0) cavsim::use_ordering_cache(false);
    // Every output path is checked before any work: a finite-strain run may take hours.
    if (!result_path.empty()) cavsim::check_writable_file_path(result_path, "--result");
    const auto output_file = [](const std::string& path, const char* key) {
      if (!path.empty()) cavsim::check_writable_file_path(path, key);
    };
    if (*mesh_cmd) output_file(mesh.msh_out, "-o");
    if (*pressurize_cmd) output_file(pressurize.deformed_path, "--deformed");
    if (*indent_cmd) output_file(indent.deformed_path, "--deformed");
    if (*invert_cmd) output_file(invert.deformed_path, "--deformed");
    if (*bench_cmd) output_file(bench.out_path, "--out");
    if (*sweep_cmd) cavsim::check_writable_directory(sweep.out_dir, "--out");
    if (*evaluate_cmd) cavsim::check_writable_directory(evaluate.out_dir, "--out");
    if (*validate_cmd) cavsim::check_writable_directory(validate.out_dir, "--out");
    if (*explore_cmd) cavsim::check_writable_directory(explore.out_dir, "--out");
    if (*merge_cmd && !merge.out_dir.empty()) cavsim::check_writable_directory(merge.out_dir, "--out");
    nlohmann::json result;
    if (*mesh_cmd) result = cavsim::run_mesh(mesh);
    if (*pressurize_cmd) result = cavsim::run_pressurize(pressurize);
    if (*indent_cmd) {
      indent.at_mm = parse_point(at_text, "--at");
      indent.newton_budget_given = indent_cmd->count("--newton-budget") > 0;
      if (!*depth && !*force) throw InputError("indent: give one of --depth MM or --force N");
      result = cavsim::run_indent(indent);
    }
    if (*invert_cmd) {
      for (const std::string& at : invert_at) invert.contacts_mm.push_back(parse_point(at, "--at"));
      if (invert.contacts_mm.size() == 1) invert.at_mm = invert.contacts_mm.front();
      invert.method_given = method->count() > 0;
      invert.progress = !json;
      result = cavsim::run_invert(invert);
    }
    if (*trace_cmd) result = cavsim::run_trace(trace);
    if (*calibrate_cmd) result = cavsim::run_calibrate(calibrate);
    if (*explore_cmd) {
      if (!shard_text.empty()) {
        char slash = 0, extra = 0;
        if (std::sscanf(shard_text.c_str(), "%d%c%d%c", &explore.shard, &slash, &explore.shards, &extra) != 3 || slash != '/')
          throw InputError("--shard: expected K/N, got \"" + shard_text + "\"");
      }
      explore.progress = !json;
      result = cavsim::run_explore(explore);
    }
    if (*merge_cmd) result = cavsim::run_merge(merge);
    if (*validate_cmd) result = cavsim::run_validate(validate);
    if (*bench_cmd) {
      bench.at_mm = parse_point(bench_at, "--at");
      result = cavsim::run_bench(bench);
    }
    if (*evaluate_cmd) {
      evaluate.jobs_given = evaluate_cmd->count("--jobs") > 0;
      evaluate.newton_budget_given = evaluate_cmd->count("--newton-budget") > 0;
      evaluate.progress = !json;
      result = cavsim::run_evaluate(evaluate);
    }
    if (*sweep_cmd) {
      sweep.jobs_given = sweep_cmd->count("--jobs") > 0;
      sweep.newton_budget_given = sweep_cmd->count("--newton-budget") > 0;
      sweep.progress = !json;
      result = cavsim::run_sweep(sweep);
    }
    const std::string text = cavsim::json_text(result);
    if (!result_path.empty()) cavsim::write_file_atomically(result_path, text);
    if (json) {
      std::cout << text;
    } else {
      print_human(result);
      if (!result_path.empty()) std::cout << "result written to " << result_path << "\n";
    }
    return 0;
  } catch (const cavsim::InputError& e) {
    std::cerr << "cavsim: error: " << e.what() << "\n";
    return 2;
  } catch (const cavsim::NumericalError& e) {
    std::cerr << "cavsim: numerical failure: " << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "cavsim: internal error: " << e.what() << "\n";
    return 1;
  }
}
