#pragma once
// The `cavsim` subcommands as functions: typed options in, a JSON result out. Parsing of
// the command line stays in designer/main.cpp.
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "layouts/layout.hpp"
#include "sim/indentation_sweep.hpp"

namespace cavsim {

// Options shared by every command that meshes a layout.
struct MeshOverrides {
  std::optional<double> size_mm;  // far-field size; cavity and surface sizes scale with it
  std::optional<int> order;       // 1 or 2
  bool use_cache = true;
};

// Re-executes the running program once (returns if exec fails or nothing is to change):
// - with glibc's transparent-huge-page malloc (GLIBC_TUNABLES=glibc.malloc.hugetlb=1) unless
//   GLIBC_TUNABLES is set: the factorisation's large work arrays then fault in 2 MB pages
//   instead of 4 kB ones, which measured 15-30 % faster assembly and factorisation here;
// - without address-space randomisation: gmsh's 3D mesher and high-order optimiser visit
//   entities in pointer order, so only then are two runs' meshes byte-identical.
// Then routes this process's meshing through the worker program cavsim-mesh-worker beside
// it (mesher.hpp; the worker inherits the fixed address layout). Every cavsim program's
// main starts with it.
void start_process(char** argv);

// "NxM" -> (N, M) with 1 <= N, M <= 1000; InputError naming `key` otherwise.
std::pair<int, int> parse_grid(const std::string& text, const std::string& key);

// Loads a layout file and applies the command-line mesh overrides (InputError on bad values).
Layout load_layout_with(const std::string& path, const MeshOverrides& overrides);

struct MeshCommand {
  std::string layout_path;
  MeshOverrides mesh;
  std::string msh_out;  // write the gmsh .msh here when not empty
};
// JSON: nodes, elements, order, cavities {name: {volume_uL}}, bounds_mm, sampling, quality, cache, seconds.
nlohmann::json run_mesh(const MeshCommand& command);

struct PressurizeCommand {
  std::string layout_path;
  MeshOverrides mesh;
  std::string cavity;
  double pressure_kPa = 0;
  std::string model = "linear";  // linear | corotational | neohookean (follower pressure)
  std::string deformed_path;     // .vtu or .msh: write the deformed mesh and fields
};
// JSON: cavity, pressure_kPa, volume_change_uL {name: value}, nodes, elements, seconds.
nlohmann::json run_pressurize(const PressurizeCommand& command);

struct IndentCommand {
  std::string layout_path;
  MeshOverrides mesh;
  Vec2 at_mm{0, 0};
  // Exactly one of the two, one value or several: several are pressed in the order given
  // along one press path (each level continued from the last; the linear model's sharp
  // frictionless flat punch scales one solve).
  std::vector<double> depths_mm, forces_N;
  std::string model = "linear";             // linear | corotational | neohookean
  std::string deformed_path;                // .vtu or .msh: write the deformed mesh and fields
  bool newton_log = false;                  // finite-strain models: each load step and Newton iteration on stderr
  // Finite-strain models: Newton iterations the press may spend on all its values (0: no
  // limit); over it the press fails (exit 1). Given with the linear model: InputError.
  int newton_budget = 0;
  bool newton_budget_given = false;
};
// JSON: model, x_mm, y_mm, depth_mm, force_N, volume_change_uL {name: value},
// contact_area_mm2, newton_iterations, depth_steps, residual (N), ... of the last value;
// with several values also `levels`, the same keys for each value in order.
nlohmann::json run_indent(const IndentCommand& command);

// The --newton-budget of sweep and evaluate: returns it, or throws InputError when negative.
int checked_newton_budget(int budget);
// Its help text on the command line; `over_it` says what becomes of a position over it.
std::string newton_budget_help(const std::string& over_it);
// The --jobs of sweep, evaluate and explore (worker processes; 0: one per core): returns it,
// or throws InputError when negative.
int checked_jobs(int jobs);
// --jobs and --newton-budget steer finite-strain presses only: throws InputError naming the
// one given when no finite-strain model runs (`models`: the option that picks them).
void check_finite_strain_options(bool jobs_given, bool newton_budget_given, bool finite_strain, const std::string& models);

struct SweepCommand {
  std::string layout_path;
  MeshOverrides mesh;
  std::string protocol = "paper";   // "paper" unless a grid is given
  std::string grid;                 // "NxM": one grid over the sampling region
  std::vector<double> levels_N;     // with --grid: nominal mean forces (default 3 N)
  std::string model = "linear";
  std::string out_dir;              // required: points.csv, summary.json, *.svg, index.html
  std::string map_grid = "25x25";
  double map_force_N = 3;
  int jobs = 0;                     // finite-strain models: positions pressed at once (0: one per core)
  // Finite-strain models: Newton iterations one position may spend on all its levels (0: no
  // limit); a position over it fails (SweepSettings::newton_budget_per_position).
  int newton_budget = SweepSettings{}.newton_budget_per_position;
  std::string level_depths = "linear";  // finite-strain models: "linear" or "calibrated" (SweepSettings::calibrate_level_depths)
  // Finite-strain models: a press that fails is left out with the levels above it at its
  // position, and named under "failed_presses" (SweepSettings::keep_going), instead of
  // stopping the sweep with exit 1; the sweep still fails when no press converged.
  bool keep_going = false;
  // Whether --jobs / --newton-budget were given: they have no meaning for the linear sweep,
  // which is refused rather than silently ignored.
  bool jobs_given = false, newton_budget_given = false;
  bool progress = true;             // progress lines on stderr
};
// Runs the sweep and writes its report files into out_dir (each atomically, after every
// computation has succeeded). JSON: the summary (also summary.json), with "index_html".
nlohmann::json run_sweep(const SweepCommand& command);

struct InvertCommand {
  std::string layout_path;
  MeshOverrides mesh;
  std::string volumes;              // "NAME=UL,NAME=UL,...": every cavity once, µL
  std::optional<Vec2> at_mm;        // known contact point: only the force is solved
  std::vector<Vec2> contacts_mm;    // every --at given; two or more: simultaneous contacts, one force each
  std::string method = "model";     // model | opti (needs at_mm); at_mm alone implies opti
  std::string fit = "cavities";     // opti: fit every cavity's reading, or "total" (paper Eq. 5: their sum)
  bool method_given = false;        // --method was on the command line
  int lattice = 49;                 // response table points per axis
  std::string model = "linear";     // linear | corotational | neohookean (force iterated through it)
  std::string response = "linear";  // the response table: linear, or corotational | neohookean levels (load-dependent)
  double levels_size_scale = 1;     // element sizes of the levels' finite-strain sweep relative to the table's (1..4)
  bool progress = true;             // progress lines on stderr while a load-dependent table is computed
  std::string deformed_path;        // .vtu or .msh: the deformed mesh of the press found
};
// JSON: method, fit (opti), x_mm, y_mm, force_N (with several contacts: contacts [{x_mm, y_mm, force_N}]), residual_uL, predicted_uL {name: value}, chi2,
// degrees_of_freedom, consistent, noise, response {model, from_cache, lattice, seconds}, seconds.
nlohmann::json run_invert(const InvertCommand& command);

}  // namespace cavsim
