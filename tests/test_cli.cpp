// The `cavsim` command end to end: JSON keys, exit codes and messages for bad input, and
// that nothing is written when a command fails.
#include <catch2/catch.hpp>
#include <unistd.h>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <sys/wait.h>

#include "test_support.hpp"

namespace {

struct Run {
  int status;
  std::string out, err;
};

// One directory per test process, removed when it ends: two suites running at once do not
// share files.
struct ScratchDirectory {
  std::string path = std::filesystem::temp_directory_path().string() + "/cavsim-cli-test-" + std::to_string(::getpid());
  ScratchDirectory() { std::filesystem::create_directories(path); }
  ~ScratchDirectory() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
};
std::string scratch_dir() {
  static const ScratchDirectory directory;
  return directory.path;
}

// Runs a cavsim program with extra environment assignments ("NAME=value ...", may be empty).
Run run_program_with(const std::string& program, const std::string& environment, const std::string& args) {
  const std::string err_file = scratch_dir() + "/stderr.txt";
  const std::string command = (environment.empty() ? "" : "env " + environment + " ") + program + " " + args + " 2>" + err_file;
  Run run{-1, "", ""};
  FILE* pipe = popen(command.c_str(), "r");
  REQUIRE(pipe != nullptr);
  char buffer[4096];
  size_t n = 0;
  while ((n = fread(buffer, 1, sizeof buffer, pipe)) > 0) run.out.append(buffer, n);
  const int raw = pclose(pipe);
  run.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  std::ifstream err(err_file);
  std::stringstream text;
  text << err.rdbuf();
  run.err = text.str();
  return run;
}

Run run_cavsim_with(const std::string& environment, const std::string& args) { return run_program_with(CAVSIM_BINARY, environment, args); }
Run run_cavsim(const std::string& args) { return run_cavsim_with("", args); }

std::string write_layout(const std::string& name, const std::string& text) {
  const std::string path = scratch_dir() + "/" + name;
  std::ofstream(path) << text;
  return path;
}

// The comma-separated cells of one CSV line.
std::vector<std::string> csv_cells(const std::string& line) {
  std::vector<std::string> cells;
  std::stringstream fields(line);
  for (std::string cell; std::getline(fields, cell, ',');) cells.push_back(cell);
  return cells;
}

// "--volumes a=<dv>" for the single cavity a, written with every digit of dv.
std::string exact_volume_of_a(double dv_uL) {
  std::ostringstream text;
  text.precision(17);
  text << "--volumes a=" << dv_uL;
  return text.str();
}

const std::string kSmallLayout = R"(name = "small"
[body]
shape = "box"
size_mm = [20, 20, 8]
[material]
youngs_modulus_MPa = 0.5
poisson_ratio = 0.45
[[cavity]]
name = "a"
shape = "sphere"
center_mm = [10, 10, 4]
radius_mm = 1.5
[indenter]
diameter_mm = 6
[mesh]
size_mm = 3
surface_size_mm = 1.5
)";

// kSmallLayout with four spherical cavities c0..c3 under the corners of a 8 mm square, so
// that (x, y, F) is identifiable.
std::string four_cavity_layout() {
  std::string text = std::string(kSmallLayout).replace(kSmallLayout.find("[[cavity]]"), std::string::npos, "");
  const char* centres[] = {"6, 6", "14, 6", "6, 14", "14, 14"};
  for (int c = 0; c < 4; ++c)
    text += "[[cavity]]\nname = \"c" + std::to_string(c) + "\"\nshape = \"sphere\"\ncenter_mm = [" + centres[c] + ", 4]\nradius_mm = 1.5\n";
  return text + "[indenter]\ndiameter_mm = 6\n[mesh]\nsize_mm = 3\nsurface_size_mm = 1.5\n";
}

std::string read_all(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

}  // namespace

TEST_CASE("cavsim mesh --json reports the documented keys", "[cli]") {
  const std::string layout = write_layout("small.toml", kSmallLayout);
  const Run run = run_cavsim("mesh " + layout + " --json -o " + scratch_dir() + "/small.msh");
  REQUIRE(run.status == 0);
  const auto j = nlohmann::json::parse(run.out);
  CHECK(j["nodes"].get<int>() > 0);
  CHECK(j["elements"].get<int>() > 0);
  CHECK(j["order"] == 2);
  const double volume = j["cavities"]["a"]["volume_uL"];
  CHECK(volume == Approx(4.0 / 3.0 * cavsim::test::kPi * 1.5 * 1.5 * 1.5).epsilon(1e-3));
  CHECK(j["bounds_mm"][1][2].get<double>() == Approx(8));
  CHECK(j["sampling"]["size_mm"][0].get<double>() == Approx(20));
  // Its physical groups: the solid, the cavity's wall by its name, the touch surface and the
  // fixed bottom, under names a cavity cannot take (the pad has a cavity "bottom").
  const std::string msh = read_all(scratch_dir() + "/small.msh");
  for (const char* group : {"3 1 \"solid\"", "\"a\"", "\"touch surface\"", "\"fixed bottom\""}) CHECK(msh.find(group) != std::string::npos);
  // An output path that cannot be written is refused before any work.
  const Run unwritable = run_cavsim("mesh " + layout + " -o " + layout + "/small.msh");
  CHECK(unwritable.status == 2);
  CHECK(unwritable.err.find("-o: " + layout + "/small.msh cannot be written") != std::string::npos);
}

TEST_CASE("cavsim indent presses a sphere: the contact set grows with the depth", "[cli]") {
  std::string text = kSmallLayout;
  text.replace(text.find("[indenter]\ndiameter_mm = 6\n"), std::string("[indenter]\ndiameter_mm = 6\n").size(), "[indenter]\nshape = \"sphere\"\nradius_mm = 5\n");
  const std::string layout = write_layout("sphere-press.toml", text);
  double area[2], force[2];
  const double depths[2] = {0.1, 0.3};
  for (int i = 0; i < 2; ++i) {
    const Run run = run_cavsim("indent " + layout + " --at 10,10 --depth " + std::to_string(depths[i]) + " --json");
    INFO(run.err);
    REQUIRE(run.status == 0);
    const auto j = nlohmann::json::parse(run.out);
    area[i] = j["contact_area_mm2"].get<double>();
    force[i] = j["force_N"].get<double>();
    CHECK(j["volume_change_uL"]["a"].get<double>() < 0);
    CHECK(j["newton_iterations"].get<int>() >= 1);
  }
  // The contact set is found, not assumed: it grows with the depth, and so the force grows
  // faster than the depth (Hertz: 5.2 × for 3 × the depth; validated on a refined mesh in
  // the sim tests).
  CHECK(area[0] > 0);
  CHECK(area[1] > area[0]);
  CHECK(force[1] > 3 * force[0]);
}

TEST_CASE("cavsim indent and pressurize give signed volume changes", "[cli]") {
  const std::string layout = write_layout("small.toml", kSmallLayout);
  const Run indent = run_cavsim("indent " + layout + " --at 10,10 --depth 0.2 --json");
  REQUIRE(indent.status == 0);
  const auto j = nlohmann::json::parse(indent.out);
  CHECK(j["force_N"].get<double>() > 0);
  CHECK(j["depth_mm"].get<double>() == Approx(0.2));
  CHECK(j["volume_change_uL"]["a"].get<double>() < 0);  // a press shrinks the cavity

  const Run by_force = run_cavsim("indent " + layout + " --at 10,10 --force " + std::to_string(j["force_N"].get<double>()) + " --json");
  REQUIRE(by_force.status == 0);
  CHECK(nlohmann::json::parse(by_force.out)["depth_mm"].get<double>() == Approx(0.2).epsilon(1e-6));

  const Run nonlinear = run_cavsim("indent " + layout + " --at 10,10 --depth 0.2 --model neohookean --json");
  REQUIRE(nonlinear.status == 0);
  const auto n = nlohmann::json::parse(nonlinear.out);
  CHECK(n["model"] == "neohookean");
  CHECK(n["newton_iterations"].get<int>() > 0);
  CHECK(n["residual"].get<double>() < 1e-8 * n["force_N"].get<double>());
  CHECK(n["force_N"].get<double>() == Approx(j["force_N"].get<double>()).epsilon(0.02));  // 2.5 % strain: near linear
  CHECK(n["contact_area_mm2"].get<double>() > 0);
  CHECK(n["folded_elements"] == 0);                 // 2.5 % strain folds nothing
  CHECK(!j.contains("folded_elements"));           // the linear fast path does not look
  // A Newton budget of the press's own iteration count changes nothing; one less stops it
  // with exit 1 naming the budget, and nothing on stdout.
  const int needed = n["newton_iterations"].get<int>();
  REQUIRE(needed > 1);  // a budget of 0 would mean no limit
  const Run enough = run_cavsim("indent " + layout + " --at 10,10 --depth 0.2 --model neohookean --newton-budget " + std::to_string(needed) + " --json");
  REQUIRE(enough.status == 0);
  CHECK(nlohmann::json::parse(enough.out)["force_N"].get<double>() == n["force_N"].get<double>());
  const Run starved = run_cavsim("indent " + layout + " --at 10,10 --depth 0.2 --model neohookean --newton-budget " + std::to_string(needed - 1) + " --json");
  INFO(starved.err);
  CHECK(starved.status == 1);
  CHECK(starved.out.empty());
  CHECK(starved.err.find("within the budget of " + std::to_string(needed - 1) + " Newton iterations") != std::string::npos);

  const std::string vtu = scratch_dir() + "/deformed.vtu";
  std::filesystem::remove(vtu);
  REQUIRE(run_cavsim("indent " + layout + " --at 10,10 --depth 0.2 --deformed " + vtu).status == 0);
  CHECK(std::filesystem::file_size(vtu) > 0);

  const Run inflate = run_cavsim("pressurize " + layout + " --cavity a --pressure 1 --json");
  REQUIRE(inflate.status == 0);
  CHECK(nlohmann::json::parse(inflate.out)["volume_change_uL"]["a"].get<double>() > 0);
  // 1 kPa in a 0.5 MPa body: a small strain, near the linear answer, nothing folded.
  const Run inflate_nh = run_cavsim("pressurize " + layout + " --cavity a --pressure 1 --model neohookean --json");
  REQUIRE(inflate_nh.status == 0);
  const auto nh = nlohmann::json::parse(inflate_nh.out);
  CHECK(nh["folded_elements"] == 0);
  CHECK(nh["volume_change_uL"]["a"].get<double>() == Approx(nlohmann::json::parse(inflate.out)["volume_change_uL"]["a"].get<double>()).epsilon(0.02));
}

TEST_CASE("cavsim indent presses several values along one path, each as its own press", "[cli]") {
  const std::string layout = write_layout("small.toml", kSmallLayout);
  const auto press = [&](const std::string& args) {
    const Run run = run_cavsim("indent " + layout + " --at 10,10 " + args + " --json");
    INFO(run.err);
    REQUIRE(run.status == 0);
    return nlohmann::json::parse(run.out);
  };
  // Linear: one solve scaled to each force. Each level meets its force, and the press by
  // depth to the first level's depth (the other control) gives its force back; depth and
  // volume change double with the force.
  const auto linear = press("--force 1,2");
  REQUIRE(linear["levels"].size() == 2);
  const auto& low = linear["levels"][0];
  const auto& high = linear["levels"][1];
  CHECK(low["force_N"].get<double>() == Approx(1).epsilon(1e-14));
  CHECK(high["force_N"].get<double>() == Approx(2).epsilon(1e-14));
  CHECK(high["depth_mm"].get<double>() == Approx(2 * low["depth_mm"].get<double>()).epsilon(1e-13));
  CHECK(high["volume_change_uL"]["a"].get<double>() == Approx(2 * low["volume_change_uL"]["a"].get<double>()).epsilon(1e-13));
  CHECK(low["volume_change_uL"]["a"].get<double>() < 0);
  std::ostringstream by_depth;
  by_depth.precision(17);
  by_depth << "--depth " << low["depth_mm"].get<double>();
  const auto linear_single = press(by_depth.str());
  CHECK(!linear_single.contains("levels"));
  CHECK(linear_single["force_N"].get<double>() == Approx(1).epsilon(1e-12));
  CHECK(linear_single["volume_change_uL"]["a"].get<double>() == Approx(low["volume_change_uL"]["a"].get<double>()).epsilon(1e-12));
  // Corotational: the path continues from the first depth; its second level is the press
  // from rest to that depth within Newton's tolerance, and the top-level keys are the last
  // level's, its counters the totals along the path.
  const auto path = press("--depth 0.2,0.4 --model corotational");
  REQUIRE(path["levels"].size() == 2);
  const auto first = press("--depth 0.2 --model corotational"), second = press("--depth 0.4 --model corotational");
  for (const auto& [level, single] : {std::pair{path["levels"][0], first}, std::pair{path["levels"][1], second}}) {
    CHECK(level["depth_mm"].get<double>() == single["depth_mm"].get<double>());
    CHECK(level["force_N"].get<double>() == Approx(single["force_N"].get<double>()).epsilon(1e-8));
    CHECK(level["volume_change_uL"]["a"].get<double>() == Approx(single["volume_change_uL"]["a"].get<double>()).epsilon(1e-7));
    CHECK(level["contact_area_mm2"].get<double>() == Approx(single["contact_area_mm2"].get<double>()).epsilon(1e-9));
  }
  CHECK(path["force_N"] == path["levels"][1]["force_N"]);
  CHECK(path["newton_iterations"] == path["levels"][1]["newton_iterations"]);
  CHECK(path["levels"][0]["newton_iterations"].get<int>() < path["levels"][1]["newton_iterations"].get<int>());
}

TEST_CASE("bad input exits 2 with a message naming file, key and reason, and writes nothing", "[cli]") {
  const std::string good = write_layout("small.toml", kSmallLayout);
  // Its response is computed over x, y in [4, 16] only: (2, 10) is on the surface, outside.
  const std::string narrow = write_layout("narrow.toml", kSmallLayout + "[sampling]\norigin_mm = [4, 4]\nsize_mm = [12, 12]\n");
  const std::string result = scratch_dir() + "/never-written.json";
  std::filesystem::remove(result);
  struct Case {
    std::string args, expected_fragment;
  };
  const std::string bad_nu = write_layout("bad-nu.toml", std::string(kSmallLayout).replace(kSmallLayout.find("0.45"), 4, "0.5"));
  const std::string unknown = write_layout("unknown-key.toml", kSmallLayout + "colour = \"red\"\n");
  const auto with_indenter = [&](const std::string& name, const std::string& table) {
    std::string text = kSmallLayout;
    text.replace(text.find("[indenter]\ndiameter_mm = 6\n"), std::string("[indenter]\ndiameter_mm = 6\n").size(), table);
    return write_layout(name, text);
  };
  const std::string sphere = with_indenter("sphere.toml", "[indenter]\nshape = \"sphere\"\nradius_mm = 5\n");
  const std::vector<Case> cases = {
      {"mesh " + with_indenter("sphere-diameter.toml", "[indenter]\nshape = \"sphere\"\nradius_mm = 5\ndiameter_mm = 6\n"), "sphere-diameter.toml: indenter.diameter_mm: a sphere has radius_mm"},
      {"mesh " + with_indenter("sphere-no-radius.toml", "[indenter]\nshape = \"sphere\"\n"), "sphere-no-radius.toml: indenter.radius_mm"},
      {"mesh " + with_indenter("big-edge.toml", "[indenter]\ndiameter_mm = 6\nedge_radius_mm = 3\n"), "big-edge.toml: indenter.edge_radius_mm: must be >= 0 and smaller than half the diameter"},
      {"mesh " + with_indenter("cone.toml", "[indenter]\nshape = \"cone\"\n"), "cone.toml: indenter.shape"},
      {"mesh " + with_indenter("sticky.toml", "[indenter]\ndiameter_mm = 6\ncontact = \"sticky\"\n"), "sticky.toml: indenter.contact"},
      {"mesh " + with_indenter("no-mu.toml", "[indenter]\ndiameter_mm = 6\ncontact = \"coulomb\"\n"), "no-mu.toml: indenter.friction: missing required key"},
      {"mesh " + with_indenter("zero-mu.toml", "[indenter]\ndiameter_mm = 6\ncontact = \"coulomb\"\nfriction = 0\n"), "zero-mu.toml: indenter.friction: must be a friction coefficient"},
      {"mesh " + with_indenter("stray-mu.toml", "[indenter]\ndiameter_mm = 6\nfriction = 0.3\n"), "stray-mu.toml: indenter.friction: a friction coefficient needs contact = \"coulomb\""},
      {"sweep " + with_indenter("rough.toml", "[indenter]\ndiameter_mm = 6\ncontact = \"coulomb\"\nfriction = 0.3\n") + " --grid 3x3 --out " + scratch_dir() + "/no-sweep", "sweeps, inversions and explorations press a sharp frictionless flat indenter only"},
      {"sweep " + sphere + " --grid 3x3 --out " + scratch_dir() + "/no-sweep", "sweeps, inversions and explorations press a sharp frictionless flat indenter only"},
      {"indent " + good + " --at 30,10 --depth 1", "off the touch surface"},
      {"indent " + good + " --at 10,10", "--depth"},
      {"indent " + good + " --at 10,10 --depth -1", "--depth"},
      {"indent " + good + " --at 10,10 --depth 0.1,nan", "--depth: every value must be a finite number >= 0"},
      {"indent " + good + " --at ten,10 --depth 1", "--at"},
      {"mesh " + good + " --order 3", "--order"},
      {"indent " + good + " --at 10,10 --depth 0.1 --model plastic", "--model"},
      {"indent " + good + " --at 10,10 --depth 0.1 --deformed " + scratch_dir() + "/deformed.txt", "--deformed"},
      {"mesh " + good + " --size 0", "--size"},
      {"pressurize " + good + " --cavity nope --pressure 1", "nope"},
      {"mesh " + bad_nu, "bad-nu.toml: material.poisson_ratio"},
      {"sweep " + write_layout("bad-repeat.toml", kSmallLayout + "[sensor]\nrepeatability = 1.5\n") + " --out " + scratch_dir() + "/no-sweep", "bad-repeat.toml: sensor.repeatability: must lie in [0, 1)"},
      {"invert " + write_layout("no-floor.toml", kSmallLayout + "[sensor]\nnoise_floor_uL = 0\n") + " --volumes a=-1", "no-floor.toml: sensor.noise_floor_uL: must be"},
      {"mesh " + write_layout("sensor-typo.toml", kSmallLayout + "[sensor]\nrepeatibility = 0.01\n"), "sensor-typo.toml: sensor.repeatibility: unknown key"},
      {"mesh " + write_layout("sensor-type.toml", kSmallLayout + "[sensor]\nresponse_time_s = \"fast\"\n"), "sensor-type.toml: sensor.response_time_s: expected a number"},
      {"mesh " + unknown, "unknown-key.toml: mesh.colour: unknown key"},
      {"mesh /nonexistent/layout.toml", "/nonexistent/layout.toml"},
      {"sweep " + good + " --grid 0x3 --out " + scratch_dir() + "/no-sweep", "--grid"},
      {"sweep " + good + " --levels 1,2 --out " + scratch_dir() + "/no-sweep", "--levels"},
      {"sweep " + good + " --grid 3x3 --levels 1,-2 --out " + scratch_dir() + "/no-sweep", "--levels"},
      {"sweep " + good + " --map-grid 1x9 --out " + scratch_dir() + "/no-sweep", "--map-grid"},
      {"sweep " + good + " --protocol spiral --out " + scratch_dir() + "/no-sweep", "--protocol"},
      {"sweep " + good + " --grid 2x2 --model corotational --level-depths nominal --out " + scratch_dir() + "/no-sweep", "--level-depths: unknown value \"nominal\""},
      {"sweep " + good + " --grid 2x2 --level-depths calibrated --out " + scratch_dir() + "/no-sweep", "--level-depths calibrated: only with --model corotational or neohookean"},
      {"sweep " + good, "--out"},
      {"invert " + good + " --volumes b=-1", "no cavity named \"b\""},
      {"invert " + good + " --volumes a=-1,a=-2", "given twice"},
      {"invert " + good + " --volumes a=nan", "finite number"},
      {"invert " + good + " --volumes a=inf", "finite number"},
      {"invert " + good + " --volumes a=lots", "finite number"},
      {"invert " + good + " --volumes a=-1 --at 30,10", "off the touch surface"},
      {"invert " + good + " --volumes a=-1 --method opti", "--at"},
      {"invert " + good + " --volumes a=-1 --method guess", "--method"},
      {"invert " + good + " --volumes a=-1 --fit total", "--fit total: fits the force at a known point"},
      {"invert " + good + " --volumes \"a=-1,\"", "--volumes: an empty item"},
      {"indent " + good + " --at 10,10 --depth 8", "--depth: 8 mm is not less than the body's thickness (8 mm)"},
      {"mesh " + good + " --size 1e-300", "--size 1e-300: " + good + ": mesh.size_mm: must be at least a thousandth of the body's largest dimension (0.02 mm)"},
      {"sweep " + good + " --grid 2x2 --levels 1e9 --out " + scratch_dir() + "/deep", "sweep: a force level of 1e+09 N needs a mean depth of"},
      {"pressurize " + good + " --cavity a --pressure 1e300", "--pressure: must be a finite number of kPa, |p| <= 1e6"},
      {"invert " + good + " --volumes a=-1 --at 10,10 --fit sum", "--fit: expected cavities or total"},
      {"invert " + good + " --volumes a=-1 --model plastic", "--model"},
      {"invert " + good + " --volumes a=-1 --response plastic", "--response: expected linear, corotational or neohookean"},
      {"pressurize " + good + " --cavity a --pressure 1 --model plastic", "--model"},
      {"pressurize " + good + " --cavity a --pressure 1 --deformed " + scratch_dir() + "/deformed.txt", "--deformed"},
      {"invert " + good + " --volumes a=-1 --deformed " + scratch_dir() + "/deformed.txt", "--deformed"},
      {"trace " + scratch_dir() + "/missing.csv", "missing.csv: cannot open file (No such file or directory)"},
      {"trace " + write_layout("bad-trace.csv", "time_s,flow_a_uL_per_s\n0,1\n0,2\n") + " --layout " + good, "bad-trace.csv:3: time_s 0 does not increase"},
      {"bench " + good + " --at 30,10 --levels 1 --out " + scratch_dir() + "/never.csv", "off the touch surface"},
      {"bench " + narrow + " --at 2,10 --levels 1 --out " + scratch_dir() + "/never.csv", "--at: point (2, 10) mm is outside the sampling region [4, 16] x [4, 16] mm"},
      {"invert " + narrow + " --volumes a=-1 --at 2,10", "--at: point (2, 10) mm is outside the sampling region"},
      {"calibrate " + narrow + " --presses " + write_layout("outside.csv", "x_mm,y_mm,force_N,dV_a_uL\n2,10,1,-1\n"), "outside.csv:2: press point: point (2, 10) mm is outside the sampling region"},
      {"bench " + good + " --at 10,10 --levels 1,-1 --out " + scratch_dir() + "/never.csv", "--levels"},
      {"invert " + good + " --volumes a=1e200", "|value| <= 1e6"},
      {"invert " + good + " --volumes a=0", "noise floor"},
      {"invert " + good + " --volumes a=-1 --method model --at 10,10", "--method opti"},
      {"bench " + good + " --at 10,10 --levels 1 --step 0 --out " + scratch_dir() + "/never.csv", "--step"},
      {"evaluate " + good + " --truth-scale 0.1 --out " + scratch_dir() + "/no-sweep", "--truth-scale"},
      {"evaluate " + good + " --truth-scale 1 --out " + scratch_dir() + "/no-sweep", "--truth-scale: must lie in [0.3, 1)"},
      {"evaluate " + good + " --measured-model neohookean --inverting-model neohookean --truth-scale 1 --out " + scratch_dir() + "/no-sweep",
       "--truth-scale 1: with --measured-model and --inverting-model both neohookean at --levels-size-scale 1"},
      {"evaluate " + good + " --measured-model spring --out " + scratch_dir() + "/no-sweep", "--measured-model: expected linear, corotational or neohookean"},
      {"evaluate " + good + " --inverting-model spring --out " + scratch_dir() + "/no-sweep", "--inverting-model: expected linear, corotational or neohookean"},
      {"evaluate " + good + " --measured-model neohookean --jobs -1 --out " + scratch_dir() + "/no-sweep", "--jobs"},
      {"evaluate " + good + " --levels-size-scale 2 --out " + scratch_dir() + "/no-sweep", "--levels-size-scale: only with --inverting-model corotational or neohookean"},
      {"evaluate " + good + " --inverting-model neohookean --levels-size-scale 0.5 --out " + scratch_dir() + "/no-sweep", "--levels-size-scale: must lie in [1, 4]"},
      {"invert " + good + " --volumes a=-1 --levels-size-scale 2", "--levels-size-scale: only with --response corotational or neohookean"},
      {"invert " + good + " --volumes a=-1 --response neohookean --levels-size-scale 5", "--levels-size-scale: must lie in [1, 4]"},
      {"sweep " + good + " --grid 2x2 --model corotational --jobs -1 --out " + scratch_dir() + "/no-sweep", "--jobs"},
      {"sweep " + good + " --grid 2x2 --model corotational --newton-budget -1 --out " + scratch_dir() + "/no-sweep", "--newton-budget: must be >= 0"},
      {"evaluate " + good + " --measured-model neohookean --newton-budget -5 --out " + scratch_dir() + "/no-sweep", "--newton-budget: must be >= 0"},
      {"sweep " + good + " --grid 2x2 --jobs 2 --out " + scratch_dir() + "/no-sweep", "--jobs: only with --model corotational or neohookean"},
      {"sweep " + good + " --grid 2x2 --newton-budget 50 --out " + scratch_dir() + "/no-sweep", "--newton-budget: only with --model corotational or neohookean"},
      {"indent " + good + " --at 10,10 --depth 0.1 --newton-budget 5", "--newton-budget: only with --model corotational or neohookean"},
      {"indent " + good + " --at 10,10 --depth 0.1 --model neohookean --newton-budget -1", "--newton-budget: must be >= 0"},
      {"evaluate " + good + " --jobs 1 --out " + scratch_dir() + "/no-sweep", "--jobs: only with --measured-model or --inverting-model corotational or neohookean"},
      {"trace " + write_layout("short-trace.csv", "time_s,flow_a_uL_per_s\n0,1\n0.01,2\n") + " --size 2", "--size requires --layout"},
      {"calibrate " + good + " --presses " + write_layout("no-dv.csv", "x_mm,y_mm,force_N\n10,10,1\n"), "no dV_<cavity>_uL column"},
      {"explore " + write_layout("bad-space.toml", "name = \"s\"\nbase = \"small.toml\"\ncolour = 1\n") + " --out " + scratch_dir() + "/no-sweep", "bad-space.toml: colour: unknown key"},
      {"explore " + write_layout("bad-key.toml", "name = \"s\"\nbase = \"small.toml\"\n[[parameter]]\nkey = \"mesh.size_mm\"\nvalues = [1]\n[[objective]]\nmetric = \"x\"\ndirection = \"minimize\"\n") + " --out " + scratch_dir() + "/no-sweep", "parameter[0].key: must name a generator, material or sensor key"},
      {"explore " + write_layout("bad-metric.toml", "name = \"s\"\nbase = \"small.toml\"\n[[parameter]]\nkey = \"material.poisson_ratio\"\nvalues = [0.45]\n[[objective]]\nmetric = \"beauty.mean\"\ndirection = \"maximize\"\n") + " --out " + scratch_dir() + "/no-sweep", "objective metric \"beauty.mean\""},
      {"frobnicate", "unknown command \"frobnicate\" (expected one of: mesh, pressurize, indent"},
  };
  std::filesystem::remove_all(scratch_dir() + "/no-sweep");
  for (const Case& c : cases) {
    const Run run = run_cavsim(c.args + " --result " + result);
    INFO(c.args << "\n -> " << run.err);
    CHECK(run.status == 2);
    CHECK(run.out.empty());
    CHECK(run.err.find(c.expected_fragment) != std::string::npos);
    CHECK(!std::filesystem::exists(result));
    CHECK(!std::filesystem::exists(scratch_dir() + "/no-sweep"));
  }
}

TEST_CASE("an unwritable --result is refused before any work, and no output is written", "[cli]") {
  const std::string good = write_layout("small.toml", kSmallLayout);
  const std::string out = scratch_dir() + "/unwritten-sweep";
  std::filesystem::remove_all(out);
  // A file name inside a file: its directory cannot exist.
  const Run run = run_cavsim("sweep " + good + " --grid 2x2 --out " + out + " --result " + good + "/result.json");
  INFO(run.err);
  CHECK(run.status == 2);
  CHECK(run.err.find("--result: " + good + "/result.json cannot be written") != std::string::npos);
  CHECK(!std::filesystem::exists(out));
  // So is every other output path (the check's own message: a failure after the work says
  // "cannot write file").
  for (const auto& [args, message] : std::vector<std::pair<std::string, std::string>>{
           {"sweep " + good + " --grid 2x2 --out " + good, "--out: " + good + " exists and is not a directory"},
           {"sweep " + good + " --grid 2x2 --out " + good + "/sweep", "--out: " + good + "/sweep cannot be written"},
           {"indent " + good + " --at 10,10 --depth 0.1 --deformed " + good + "/u.vtu", "--deformed: " + good + "/u.vtu cannot be written"},
           {"evaluate " + good + " --out " + good + "/eval", "--out: " + good + "/eval cannot be written"},
           {"bench " + good + " --at 10,10 --levels 1 --out " + good + "/t.csv", "--out: " + good + "/t.csv cannot be written"}}) {
    const Run refused = run_cavsim(args);
    INFO(args << "\n" << refused.err);
    CHECK(refused.status == 2);
    CHECK(refused.err.find(message) != std::string::npos);
  }
}

TEST_CASE("a report is written all or none, and keeps no map of an earlier layout", "[cli]") {
  const std::string good = write_layout("small.toml", kSmallLayout);
  const std::string dir = scratch_dir() + "/all-or-none";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir + "/summary.json");  // a name taken by a folder
  const Run blocked = run_cavsim("sweep " + good + " --grid 2x2 --map-grid 3x3 --out " + dir);
  CHECK(blocked.status == 2);
  CHECK(blocked.err.find(dir + "/summary.json: cannot write file (a directory of that name is in the way)") != std::string::npos);
  std::vector<std::string> left;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) left.push_back(entry.path().filename().string());
  CHECK(left == std::vector<std::string>{"summary.json"});  // nothing else, no staging folder
  // A map of a cavity this layout does not have, left by an earlier sweep, goes.
  std::filesystem::remove_all(dir + "/summary.json");
  std::ofstream(dir + "/sensitivity_gone.svg") << "<svg/>";
  REQUIRE(run_cavsim("sweep " + good + " --grid 2x2 --map-grid 3x3 --out " + dir).status == 0);
  CHECK(std::filesystem::exists(dir + "/sensitivity_a.svg"));
  CHECK(!std::filesystem::exists(dir + "/sensitivity_gone.svg"));
}

TEST_CASE("cavsim --help exits 0", "[cli]") {
  CHECK(run_cavsim("--help").status == 0);
  CHECK(run_cavsim("indent --help").status == 0);
}

TEST_CASE("cavsim sweep writes points, maps and a report that agree", "[cli]") {
  const std::string layout = write_layout("small.toml", kSmallLayout);
  const std::string dir = scratch_dir() + "/sweep";
  std::filesystem::remove_all(dir);
  const Run run = run_cavsim("sweep " + layout + " --grid 4x3 --levels 0.5,1 --map-grid 6x5 --out " + dir + " --json");
  INFO(run.err);
  REQUIRE(run.status == 0);
  const auto j = nlohmann::json::parse(run.out);
  std::ifstream summary_file(dir + "/summary.json");
  CHECK(nlohmann::json::parse(summary_file) == j);
  CHECK(j["indentations"] == 24);
  CHECK(j["index_html"] == dir + "/index.html");

  // Every level's mean force over its grid is the nominal force (the depth is chosen so).
  std::ifstream csv(dir + "/points.csv");
  std::string line;
  std::getline(csv, line);
  CHECK(line == "set,grid,level,nominal_force_N,x_mm,y_mm,u,v,depth_mm,force_N,contact_area_mm2,dV_a_uL");
  double force_sum[2] = {0, 0};
  int rows = 0;
  while (std::getline(csv, line)) {
    const std::vector<std::string> cells = csv_cells(line);
    REQUIRE(cells.size() == 12);
    force_sum[std::stoi(cells[2])] += std::stod(cells[9]);
    // A press near the cavity shrinks it (one at a corner may make it bulge).
    if (std::abs(std::stod(cells[4]) - 10) < 4 && std::abs(std::stod(cells[5]) - 10) < 1) CHECK(std::stod(cells[11]) < 0);
    ++rows;
  }
  CHECK(rows == 24);
  CHECK(force_sum[0] / 12 == Approx(0.5).epsilon(1e-8));
  CHECK(force_sum[1] / 12 == Approx(1.0).epsilon(1e-8));

  std::ifstream index_file(dir + "/index.html");
  std::stringstream index;
  index << index_file.rdbuf();
  for (const auto& map : j["files"]["maps"]) {
    const std::string name = map.get<std::string>();
    CHECK(index.str().find("src=\"" + name + "\"") != std::string::npos);
    std::ifstream svg(dir + "/" + name);
    std::getline(svg, line);
    CHECK(line.rfind("<svg", 0) == 0);
  }
  const auto& maps = j["maps"];
  CHECK(maps["sensitivity_total_uL_per_N"]["valid_points"] == 30);
  CHECK(maps["sensitivity_a_uL_per_N"]["best"].get<double>() > maps["sensitivity_a_uL_per_N"]["worst"].get<double>());
  // One cavity cannot locate a press: (x, y, F) is not identifiable from one reading.
  CHECK(maps["position_bound_mm"]["valid_points"] == 0);
}

TEST_CASE("cavsim sweep --model corotational: each point is the single press at its depth", "[cli]") {
  const std::string layout = write_layout("small.toml", kSmallLayout);
  const std::string dir = scratch_dir() + "/sweep-corotational";
  std::filesystem::remove_all(dir);
  // --no-cache: these runs press; the cached sweep is checked at the end.
  const Run run = run_cavsim("sweep " + layout + " --grid 2x1 --levels 0.5,1 --map-grid 6x5 --model corotational --no-cache --out " + dir + " --json");
  INFO(run.err);
  REQUIRE(run.status == 0);
  const auto j = nlohmann::json::parse(run.out);
  CHECK(j["finite_strain_from_cache"] == false);
  CHECK(j["resumed_positions"] == 0);
  CHECK(j["model"] == "corotational");
  CHECK(j["newton_budget"] == 400);
  CHECK(j["maps_model"] == "linear");
  CHECK(j["indentations"] == 4);
  CHECK(j["newton_iterations"].get<int>() > 0);
  // The second level of the point at (20, 10): its press along the sweep's path (through the
  // first level) against a press from rest to the same depth.
  const auto& level = j["levels"][1];
  const double depth = level["depth_mm"];
  std::ifstream csv(dir + "/points.csv");
  std::string line, found;
  while (std::getline(csv, line))
    if (line.rfind("grid,2x1,1,1,20,10,", 0) == 0) found = line;
  REQUIRE(!found.empty());
  const std::vector<std::string> cells = csv_cells(found);
  std::ostringstream args;
  args.precision(17);
  args << "indent " << layout << " --at 20,10 --depth " << depth << " --model corotational --json";
  const Run single = run_cavsim(args.str());
  REQUIRE(single.status == 0);
  const auto press = nlohmann::json::parse(single.out);
  CHECK(std::stod(cells[9]) == Approx(press["force_N"].get<double>()).epsilon(1e-6));
  CHECK(std::stod(cells[11]) == Approx(press["volume_change_uL"]["a"].get<double>()).epsilon(1e-5));
  // At the same depth the finite-strain force differs from the linear one, which made the
  // level's mean force nominal.
  CHECK(std::abs(level["mean_force_N"].get<double>() - 1.0) > 1e-4);
  // The two positions ran in two worker processes; one process pressing both gives the
  // same points (up to the round-off of one BLAS thread against two, under Newton's tolerance).
  CHECK(j["jobs"] == 2);
  const std::string serial_dir = dir + "-serial";
  std::filesystem::remove_all(serial_dir);
  const Run serial = run_cavsim("sweep " + layout + " --grid 2x1 --levels 0.5,1 --map-grid 6x5 --model corotational --jobs 1 --no-cache --out " + serial_dir + " --json");
  REQUIRE(serial.status == 0);
  CHECK(nlohmann::json::parse(serial.out)["jobs"] == 1);
  std::ifstream parallel_csv(dir + "/points.csv"), serial_csv(serial_dir + "/points.csv");
  std::string parallel_line, serial_line;
  int rows = 0;
  while (std::getline(parallel_csv, parallel_line) && std::getline(serial_csv, serial_line)) {
    const std::vector<std::string> a = csv_cells(parallel_line), b = csv_cells(serial_line);
    REQUIRE(a.size() == b.size());
    for (size_t c = 0; c < a.size(); ++c) {
      if (rows == 0 || c < 3) CHECK(a[c] == b[c]);
      else CHECK(std::stod(a[c]) == Approx(std::stod(b[c])).epsilon(1e-7).margin(1e-9));
    }
    ++rows;
  }
  CHECK(rows == 5);  // header and 2 positions x 2 levels
  // Cached: the second of two runs presses nothing and writes the serial run's points.
  const std::string cached_dir = dir + "-cached";
  const std::string cached_args = "sweep " + layout + " --grid 2x1 --levels 0.5,1 --map-grid 6x5 --model corotational --jobs 1 --out " + cached_dir + " --json";
  REQUIRE(run_cavsim(cached_args).status == 0);
  const Run cached = run_cavsim(cached_args);
  REQUIRE(cached.status == 0);
  CHECK(nlohmann::json::parse(cached.out)["finite_strain_from_cache"] == true);
  const auto read = [](const std::string& path) {
    std::ifstream in(path);
    return std::string((std::istreambuf_iterator<char>(in)), {});
  };
  CHECK(read(cached_dir + "/points.csv") == read(serial_dir + "/points.csv"));
  // A Newton budget too small for a position stops the sweep with exit 1 naming it, and
  // writes nothing.
  const std::string starved_dir = dir + "-starved";
  const Run starved = run_cavsim("sweep " + layout + " --grid 2x1 --levels 0.5,1 --map-grid 6x5 --model corotational --jobs 1 --newton-budget 2 --no-cache --out " +
                                 starved_dir + " --json");
  CHECK(starved.status == 1);
  CHECK(starved.err.find("budget of 2 Newton iterations") != std::string::npos);
  CHECK(!std::filesystem::exists(starved_dir));
  // With --keep-going the same budget leaves nothing to report: still exit 1, nothing written.
  const Run starved_all = run_cavsim("sweep " + layout + " --grid 2x1 --levels 0.5,1 --map-grid 6x5 --model corotational --jobs 1 --newton-budget 2 --keep-going --no-cache --out " +
                                     starved_dir + " --json");
  CHECK(starved_all.status == 1);
  CHECK(starved_all.err.find("no press converged with the corotational model") != std::string::npos);
  CHECK(!std::filesystem::exists(starved_dir));
}

TEST_CASE("cavsim sweep --keep-going leaves a failed press out and names it", "[cli]") {
  const std::string layout = write_layout("small.toml", kSmallLayout);
  const std::string dir = scratch_dir() + "/sweep-keep-going";
  std::filesystem::remove_all(dir);
  // Three positions along y = 10 mm: the one over the cavity, (10, 10), needs more Newton
  // iterations for its two levels than a budget of 8 allows, the two at the sides do not.
  const Run run = run_cavsim("sweep " + layout + " --grid 3x1 --levels 0.5,1 --map-grid 6x5 --model corotational --jobs 1 --newton-budget 8 --keep-going --no-cache --out " +
                             dir + " --json");
  INFO(run.err);
  REQUIRE(run.status == 0);
  const auto j = nlohmann::json::parse(run.out);
  CHECK(j["keep_going"] == true);
  REQUIRE(j["failed_presses"].size() == 1);
  const std::string failure = j["failed_presses"][0];
  CHECK(failure.find("(10.000, 10.000) mm, level 2") != std::string::npos);
  CHECK(failure.find("budget of 8 Newton iterations") != std::string::npos);
  // The failed position keeps its first level; its second is left out of points.csv and
  // of the level's statistics, which are those of the rows written.
  CHECK(j["indentations"] == 5);
  const auto& second = j["levels"][1];
  CHECK(second["points"] == 2);
  std::ifstream csv(dir + "/points.csv");
  std::string line;
  std::vector<double> second_forces;
  std::getline(csv, line);
  while (std::getline(csv, line)) {
    const std::vector<std::string> cells = csv_cells(line);
    CHECK(std::isfinite(std::stod(cells[9])));
    if (cells[2] == "1") second_forces.push_back(std::stod(cells[9]));
  }
  REQUIRE(second_forces.size() == 2);
  CHECK(second["mean_force_N"].get<double>() == Approx((second_forces[0] + second_forces[1]) / 2).epsilon(1e-8));
  CHECK(second["min_force_N"].get<double>() == Approx(std::min(second_forces[0], second_forces[1])).epsilon(1e-8));
  std::ifstream html(dir + "/index.html");
  const std::string page((std::istreambuf_iterator<char>(html)), {});
  CHECK(page.find("Left out: 1 failed press(es)") != std::string::npos);
  // A budget of 6 fails every position at its second level: that level has no press and
  // no force statistics (null, a dash in index.html), the first keeps all three.
  const Run short_budget = run_cavsim("sweep " + layout + " --grid 3x1 --levels 0.5,1 --map-grid 6x5 --model corotational --jobs 1 --newton-budget 6 --keep-going --no-cache --out " +
                                      dir + "-short --json");
  REQUIRE(short_budget.status == 0);
  const auto s = nlohmann::json::parse(short_budget.out);
  CHECK(s["failed_presses"].size() == 3);
  CHECK(s["indentations"] == 3);
  CHECK(s["levels"][0]["points"] == 3);
  CHECK(s["levels"][0]["mean_force_N"].is_number());
  CHECK(s["levels"][1]["points"] == 0);
  for (const char* key : {"mean_force_N", "min_force_N", "max_force_N"}) CHECK(s["levels"][1][key].is_null());
  std::ifstream short_html(dir + "-short/index.html");
  const std::string short_page((std::istreambuf_iterator<char>(short_html)), {});
  CHECK(short_page.find("<td>–</td><td>–</td><td>–</td><td>0</td>") != std::string::npos);
  // The linear fast path has nothing to leave out.
  const Run linear = run_cavsim("sweep " + layout + " --grid 3x1 --keep-going --out " + dir + "-linear");
  CHECK(linear.status == 2);
  CHECK(linear.err.find("--keep-going: only with --model corotational or neohookean") != std::string::npos);
  CHECK(!std::filesystem::exists(dir + "-linear"));
}

TEST_CASE("a press that folds a cavity shut exits 1 naming the cavity and writes nothing", "[cli][slow]") {
  // A sphere (radius 1.5 mm) 2 mm under the surface of a 6 mm block, pressed by the 6 mm
  // punch with the corotational model, which lets it fold shut (the neo-Hookean volume
  // term holds it open longer): on this mesh its walls meet at 2.01 mm. With the cavity's
  // elements at 0.9 mm the path ends sooner, at a snap at 1.77 mm with 59 % of the volume
  // gone, in 23 load steps, three times the time.
  std::string text = kSmallLayout;
  const auto edit = [&text](const std::string& from, const std::string& to) { text.replace(text.find(from), from.size(), to); };
  edit("name = \"small\"\n", "name = \"shallow\"\nmin_wall_mm = 1.0\n");
  edit("size_mm = [20, 20, 8]", "size_mm = [16, 16, 6]");
  edit("center_mm = [10, 10, 4]", "center_mm = [8, 8, 2.5]");
  edit("[mesh]\nsize_mm = 3\nsurface_size_mm = 1.5\n", "[mesh]\nsize_mm = 4.5\nsurface_size_mm = 2.25\ncavity_size_mm = 1.2\n");
  const std::string layout = write_layout("collapsing.toml", text);
  const std::string deformed = scratch_dir() + "/collapsed.vtu";
  std::filesystem::remove(deformed);
  const Run run = run_cavsim("indent " + layout + " --at 8,8 --depth 2.3 --model corotational --deformed " + deformed + " --json");
  CHECK(run.status == 1);
  CHECK(run.out.empty());
  // Caught either as the walls meeting or as the snap of the folding wall (a limit point
  // of the press): which one comes first depends on the mesh.
  INFO(run.err);
  CHECK((run.err.find("the walls of cavity a meet") != std::string::npos || run.err.find("or cavity a, which has lost") != std::string::npos));
  CHECK(run.err.find("self-contact is not modelled") != std::string::npos);
  CHECK(!std::filesystem::exists(deformed));
}

TEST_CASE("meshing is reproducible: runs from different environments write identical files", "[cli]") {
  // gmsh's result follows its heap layout; the mesh worker (fixed environment, request read
  // into a fixed buffer) makes that depend on the request alone, so neither the cache
  // directory's name nor the caller's environment shows in the mesh.
  const std::string layout = write_layout("small.toml", kSmallLayout);
  const std::string a = scratch_dir() + "/first.msh", b = scratch_dir() + "/second.msh";
  REQUIRE(run_cavsim("mesh " + layout + " --no-cache -o " + a).status == 0);
  const std::string other_cache = scratch_dir() + "/a-cache-directory-with-a-much-longer-name";
  // A long variable moves everything the process start-up lays out after the environment.
  const std::string long_setting = " UNRELATED_SETTING=" + std::string(5000, 'x');
  REQUIRE(run_cavsim_with("CAVSIM_CACHE_DIR=" + other_cache + long_setting, "mesh " + layout + " --no-cache -o " + b).status == 0);
  // Nor where the programs are installed: the same build copied under a longer path (the
  // kernel puts the executable's path on the worker's stack; CI checks out elsewhere).
  const std::filesystem::path build = std::filesystem::path(CAVSIM_BINARY).parent_path();
  const std::filesystem::path elsewhere = scratch_dir() + "/installed-under-a-directory-of-another-length";
  std::filesystem::create_directories(elsewhere);
  for (const char* program : {"cavsim", "cavsim-mesh-worker"})
    std::filesystem::copy_file(build / program, elsewhere / program, std::filesystem::copy_options::overwrite_existing);
  const std::string c = scratch_dir() + "/third.msh";
  REQUIRE(run_program_with((elsewhere / "cavsim").string(), "", "mesh " + layout + " --no-cache -o " + c).status == 0);
  const auto read = [](const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), {});
  };
  const std::string ta = read(a);
  CHECK(!ta.empty());
  CHECK(ta == read(b));
  CHECK(ta == read(c));
}

TEST_CASE("a mesher that exceeds its time limit is stopped and reported", "[cli]") {
  const std::string layout = write_layout("small.toml", kSmallLayout);
  const Run run = run_cavsim_with("CAVSIM_MESH_TIMEOUT_S=0.001", "mesh " + layout + " --no-cache --json");
  CHECK(run.status == 1);
  CHECK(run.out.empty());
  CHECK(run.err.find("gmsh did not finish within 0.001 s") != std::string::npos);
  // A limit that is not a time is bad input, not ignored.
  const Run bad = run_cavsim_with("CAVSIM_MESH_TIMEOUT_S=soon", "mesh " + layout + " --no-cache --json");
  CHECK(bad.status == 2);
  CHECK(bad.err.find("CAVSIM_MESH_TIMEOUT_S: expected a number of seconds > 0, got \"soon\"") != std::string::npos);
}

TEST_CASE("cavsim invert recovers the force of an indentation at a known point", "[cli]") {
  const std::string layout = write_layout("small.toml", kSmallLayout);
  const Run indent = run_cavsim("indent " + layout + " --at 10,10 --force 0.4 --json");
  REQUIRE(indent.status == 0);
  const double dv = nlohmann::json::parse(indent.out)["volume_change_uL"]["a"];
  const Run run = run_cavsim("invert " + layout + " " + exact_volume_of_a(dv) + " --at 10,10 --lattice 11 --json");
  INFO(run.err);
  REQUIRE(run.status == 0);
  const auto j = nlohmann::json::parse(run.out);
  CHECK(j["method"] == "opti");
  // The indent mesh follows the rim, the response table's does not: a few per cent apart.
  CHECK(j["force_N"].get<double>() == Approx(0.4).epsilon(0.05));
  CHECK(j["predicted_uL"]["a"].get<double>() == Approx(dv).epsilon(1e-6));
  CHECK(j["consistent"].is_null());  // one cavity, one unknown: an exact fit, nothing to judge
  CHECK(j["fit"] == "cavities");
  // With one cavity the summed fit (Eq. 5) is the same fit.
  const Run total = run_cavsim("invert " + layout + " " + exact_volume_of_a(dv) + " --at 10,10 --lattice 11 --fit total --json");
  REQUIRE(total.status == 0);
  CHECK(nlohmann::json::parse(total.out)["fit"] == "total");
  CHECK(nlohmann::json::parse(total.out)["force_N"].get<double>() == Approx(j["force_N"].get<double>()).epsilon(1e-12));
  // Another modulus reads the same cached table, scaled: the answer of a fresh table to the
  // last digit, whichever modulus filled the cache.
  const std::string softer = write_layout("small-softer.toml", std::string(kSmallLayout).replace(kSmallLayout.find("youngs_modulus_MPa = 0.5"), 24, "youngs_modulus_MPa = 0.7"));
  const std::string query = "invert " + softer + " --volumes a=-0.3 --at 10,10 --lattice 11 --json";
  REQUIRE(run_cavsim(query).status == 0);  // the table is in the cache from here on, whatever ran before
  const Run cached = run_cavsim(query), fresh = run_cavsim(query + " --no-cache");
  REQUIRE(cached.status == 0);
  REQUIRE(fresh.status == 0);
  CHECK(nlohmann::json::parse(cached.out)["response"]["from_cache"] == true);
  CHECK(nlohmann::json::parse(cached.out)["force_N"] == nlohmann::json::parse(fresh.out)["force_N"]);
  // Missing cavities are an error for a layout with more than the one given.
  const std::string two = write_layout("two.toml", kSmallLayout + "[[cavity]]\nname = \"b\"\nshape = \"sphere\"\ncenter_mm = [5, 5, 4]\nradius_mm = 1\n");
  const Run missing = run_cavsim("invert " + two + " --volumes a=-1");
  CHECK(missing.status == 2);
  CHECK(missing.err.find("missing cavity \"b\"") != std::string::npos);
}

TEST_CASE("cavsim invert with --at given twice finds one force per contact of two simultaneous presses", "[cli]") {
  const std::string layout = write_layout("four-contacts.toml", four_cavity_layout());
  // The linear model superposes: the volumes of the two presses made one at a time add up.
  double sum[4] = {0, 0, 0, 0};
  for (const auto& [at, force] : std::vector<std::pair<std::string, double>>{{"6,6", 1.0}, {"14,14", 2.0}}) {
    const Run press = run_cavsim("indent " + layout + " --at " + at + " --force " + std::to_string(force) + " --json");
    REQUIRE(press.status == 0);
    for (int c = 0; c < 4; ++c) sum[c] += nlohmann::json::parse(press.out)["volume_change_uL"]["c" + std::to_string(c)].get<double>();
  }
  char volumes[200];
  std::snprintf(volumes, sizeof volumes, "--volumes c0=%.17g,c1=%.17g,c2=%.17g,c3=%.17g", sum[0], sum[1], sum[2], sum[3]);
  const Run run = run_cavsim("invert " + layout + " " + volumes + " --at 6,6 --at 14,14 --lattice 11 --json");
  INFO(run.err);
  REQUIRE(run.status == 0);
  const auto j = nlohmann::json::parse(run.out);
  REQUIRE(j["contacts"].size() == 2);
  // The presses' meshes follow the rim, the response table's does not: a few per cent apart.
  CHECK(j["contacts"][0]["force_N"].get<double>() == Approx(1.0).epsilon(0.05));
  CHECK(j["contacts"][1]["force_N"].get<double>() == Approx(2.0).epsilon(0.05));
  CHECK(j["degrees_of_freedom"] == 2);
  // --method opti says the same (the method of known points).
  const Run opti = run_cavsim("invert " + layout + " " + volumes + " --at 6,6 --at 14,14 --lattice 11 --method opti --json");
  REQUIRE(opti.status == 0);
  CHECK(nlohmann::json::parse(opti.out)["contacts"] == j["contacts"]);
  // Superposition is the linear model's: a finite-strain model is refused.
  const Run nonlinear = run_cavsim("invert " + layout + " " + volumes + " --at 6,6 --at 14,14 --model neohookean");
  CHECK(nonlinear.status == 2);
  CHECK(nonlinear.err.find("superpose in the linear model only") != std::string::npos);
}

TEST_CASE("a layout's [sensor] scales the error bounds, the detection limit and the fit's chi2 as their closed forms say", "[cli]") {
  // Four cavities, so that (x, y, F) is identifiable. Doubling both noise terms doubles every
  // reading's sigma: the weighted fit keeps its answer, chi2 falls to a quarter and the
  // Cramér–Rao bounds double. The detection limit is threshold·response time / dΔV/dF.
  const std::string text = four_cavity_layout();
  const std::string quiet = write_layout("four.toml", text);
  const std::string noisy = write_layout("four-noisy.toml", text + "[sensor]\nrepeatability = 0.01\nnoise_floor_uL = 0.1\ncontact_threshold_uL_per_s = 7.5\nresponse_time_s = 0.143\n");
  nlohmann::json maps[2];
  for (int k = 0; k < 2; ++k) {
    const std::string dir = scratch_dir() + "/sensor-sweep-" + std::to_string(k);
    const Run run = run_cavsim("sweep " + (k ? noisy : quiet) + " --grid 3x3 --levels 1 --map-grid 5x5 --out " + dir + " --json");
    INFO(run.err);
    REQUIRE(run.status == 0);
    maps[k] = nlohmann::json::parse(run.out)["maps"];
    std::ifstream index_file(dir + "/index.html");
    const std::string index((std::istreambuf_iterator<char>(index_file)), {});
    CHECK(index.find(k ? "1 % of the reading + 0.1 µL" : "0.5 % of the reading + 0.05 µL") != std::string::npos);
  }
  REQUIRE(maps[0]["position_bound_mm"]["valid_points"].get<int>() > 0);
  for (const char* key : {"position_bound_mm", "force_bound_percent"}) {
    INFO(key);
    CHECK(maps[1][key]["valid_points"] == maps[0][key]["valid_points"]);
    CHECK(maps[1][key]["mean"].get<double>() == Approx(2 * maps[0][key]["mean"].get<double>()).epsilon(1e-9));
  }
  const double detection_ratio = 7.5 * 0.143 / (5 * (0.05 + 5.0 / 230));
  CHECK(maps[1]["min_detectable_force_N"]["mean"].get<double>() == Approx(detection_ratio * maps[0]["min_detectable_force_N"]["mean"].get<double>()).epsilon(1e-9));

  nlohmann::json inverted[2];
  for (int k = 0; k < 2; ++k) {
    const Run run = run_cavsim("invert " + (k ? noisy : quiet) + " --volumes c0=-2,c1=-0.6,c2=-0.5,c3=-0.2 --lattice 11 --json");
    INFO(run.err);
    REQUIRE(run.status == 0);
    inverted[k] = nlohmann::json::parse(run.out);
  }
  CHECK(inverted[1]["noise"]["relative"] == 0.01);
  CHECK(inverted[1]["noise"]["floor_uL"] == 0.1);
  for (const char* key : {"x_mm", "y_mm", "force_N"}) CHECK(inverted[1][key].get<double>() == Approx(inverted[0][key].get<double>()).epsilon(1e-6));
  CHECK(inverted[1]["chi2"].get<double>() == Approx(inverted[0]["chi2"].get<double>() / 4).epsilon(1e-6));
  REQUIRE(inverted[0]["error_bound"].is_object());
  for (const char* key : {"force_N", "position_mm"})
    CHECK(inverted[1]["error_bound"][key].get<double>() == Approx(2 * inverted[0]["error_bound"][key].get<double>()).epsilon(1e-6));
}

TEST_CASE("cavsim pressurize --model: the follower pressure inflates more than the linear model and tends to it at low pressure", "[cli]") {
  const std::string layout = write_layout("small.toml", kSmallLayout);
  const auto inflation = [&](const std::string& model, double kPa) {
    const Run run = run_cavsim("pressurize " + layout + " --cavity a --pressure " + std::to_string(kPa) + " --model " + model + " --json");
    INFO(run.err);
    REQUIRE(run.status == 0);
    const auto j = nlohmann::json::parse(run.out);
    CHECK(j["model"] == model);
    return j["volume_change_uL"]["a"].get<double>();
  };
  // E = 0.5 MPa: at 0.1 kPa the geometric nonlinearity is of order ΔV/V (0.04 %); 60 kPa
  // inflates the cavity by about a third.
  CHECK(inflation("neohookean", 0.1) == Approx(inflation("linear", 0.1)).epsilon(1e-3));
  CHECK(inflation("neohookean", 60) > 1.05 * inflation("linear", 60));
}

TEST_CASE("cavsim invert --model iterates the force through a finite-strain press and writes its deformation", "[cli]") {
  const std::string layout = write_layout("small.toml", kSmallLayout);
  const Run indent = run_cavsim("indent " + layout + " --at 10,10 --force 2 --model corotational --json");
  REQUIRE(indent.status == 0);
  const double dv = nlohmann::json::parse(indent.out)["volume_change_uL"]["a"];
  const std::string deformed = scratch_dir() + "/inverted.vtu";
  std::filesystem::remove(deformed);
  const Run run = run_cavsim("invert " + layout + " " + exact_volume_of_a(dv) + " --at 10,10 --lattice 11 --model corotational --deformed " + deformed + " --json");
  INFO(run.err);
  REQUIRE(run.status == 0);
  const auto j = nlohmann::json::parse(run.out);
  CHECK(j["model"] == "corotational");
  // The press on the same mesh with the same model: the force that made the volume.
  CHECK(j["force_N"].get<double>() == Approx(2).epsilon(1e-4));
  CHECK(j["press"]["volume_change_uL"]["a"].get<double>() == Approx(dv).epsilon(1e-6));
  // The linear start is off by more than the answer's accuracy: the iteration did work.
  CHECK(std::abs(j["linear_force_N"].get<double>() / 2 - 1) > 1e-2);
  CHECK(j["force_iterations"].get<int>() >= 2);
  std::ifstream file(deformed);
  std::string head;
  std::getline(file, head);
  CHECK(head.find("<?xml") == 0);
}

TEST_CASE("cavsim invert --method ann trains the paper's network once and answers the same from its cache", "[cli]") {
  const std::string layout = write_layout("small-ann.toml", kSmallLayout + "[[cavity]]\nname = \"b\"\nshape = \"sphere\"\ncenter_mm = [5, 5, 4]\nradius_mm = 1\n");
  const std::string cache = scratch_dir() + "/ann-cache";
  std::filesystem::remove_all(cache);
  const std::string args = "invert " + layout + " --volumes a=-1.5,b=-0.2 --method ann --lattice 11 --json";
  const Run first = run_cavsim_with("CAVSIM_CACHE_DIR=" + cache, args), second = run_cavsim_with("CAVSIM_CACHE_DIR=" + cache, args);
  INFO(first.err << second.err);
  REQUIRE(first.status == 0);
  REQUIRE(second.status == 0);
  const auto a = nlohmann::json::parse(first.out), b = nlohmann::json::parse(second.out);
  CHECK(a["method"] == "ann");
  CHECK_FALSE(a["network"]["from_cache"].get<bool>());
  CHECK(a["network"]["training_presses"].get<int>() == 11 * 11 * 3 + 7 * 7 * 2);
  CHECK(b["network"]["from_cache"].get<bool>());
  for (const char* key : {"x_mm", "y_mm", "force_N", "chi2"}) CHECK(a[key].get<double>() == b[key].get<double>());
  CHECK(a["force_N"].get<double>() >= 0);
  const Run with_point = run_cavsim(args + " --at 10,10");
  CHECK(with_point.status == 2);
  CHECK(with_point.err.find("--method ann") != std::string::npos);
}

TEST_CASE("cavsim evaluate scores the four scenarios and says which model made which data", "[cli]") {
  const std::string layout = write_layout("small.toml", kSmallLayout);
  const std::string dir = scratch_dir() + "/evaluate";
  std::filesystem::remove_all(dir);
  const Run run = run_cavsim("evaluate " + layout + " --out " + dir + " --epochs 20 --json");
  INFO(run.err);
  REQUIRE(run.status == 0);
  const auto j = nlohmann::json::parse(run.out);
  CHECK(j["scenarios"].size() == 12);
  CHECK(j["test_points"] == 192);
  CHECK(j["models"]["measured"]["nodes"].get<int>() > j["models"]["inverting"]["nodes"].get<int>());
  CHECK(j["data"].contains("Model"));
  for (const char* file : {"evaluation.json", "table.md", "index.html", "predictions.csv"}) CHECK(std::filesystem::exists(dir + "/" + file));
  // Subsets partition the test set.
  CHECK(j["scenarios"][1]["points"].get<int>() + j["scenarios"][2]["points"].get<int>() == 192);
  CHECK(j["scenarios_left_out"].empty());
  // The measured model on the test set only: the scenarios that need its training set go.
  const std::string test_only_dir = dir + "-test-only";
  const Run test_only = run_cavsim("evaluate " + layout + " --out " + test_only_dir + " --epochs 20 --measured-test-only --json");
  REQUIRE(test_only.status == 0);
  const auto t = nlohmann::json::parse(test_only.out);
  CHECK(t["test_points"] == 192);
  CHECK(t["scenarios_left_out"] == nlohmann::json::array({"R-ANN", "Opti"}));
  REQUIRE(t["scenarios"].size() == 6);
  CHECK(t["scenarios"][0]["name"] == "Transfer");
  CHECK(t["scenarios"][3]["name"] == "Model");
  CHECK_FALSE(t["data"].contains("R-ANN"));
  // Each press draws its own noise: the test set reads the same volumes either way, so the
  // scenarios that need no measured training data score the same to the last digit.
  for (int row = 0; row < 6; ++row) CHECK(t["scenarios"][row] == j["scenarios"][6 + row]);
  std::ifstream predictions(test_only_dir + "/predictions.csv");
  std::string header;
  std::getline(predictions, header);
  CHECK(header == "x_mm,y_mm,force_N,transfer_x_mm,transfer_y_mm,transfer_force_N,model_x_mm,model_y_mm,model_force_N");
  // A rerun (now from the cache) writes the same files, byte for byte.
  const Run again = run_cavsim("evaluate " + layout + " --out " + test_only_dir + "-again --epochs 20 --measured-test-only --json");
  REQUIRE(again.status == 0);
  for (const char* file : {"/evaluation.json", "/predictions.csv", "/table.md", "/index.html"})
    CHECK(read_all(test_only_dir + file) == read_all(test_only_dir + "-again" + file));
}

TEST_CASE("cavsim bench writes a trace that cavsim trace turns back into the presses", "[cli]") {
  // A larger cavity, so that the presses' flows pass the 5 µL/s contact threshold.
  const std::string layout = write_layout("big-cavity.toml", std::string(kSmallLayout).replace(kSmallLayout.find("radius_mm = 1.5"), 15, "radius_mm = 3.0"));
  const std::string file = scratch_dir() + "/bench.csv";
  const Run bench = run_cavsim("bench " + layout + " --at 10,10 --levels 1,2 --out " + file + " --json");
  INFO(bench.err);
  REQUIRE(bench.status == 0);
  const auto truth = nlohmann::json::parse(bench.out)["presses"];
  const Run trace = run_cavsim("trace " + file + " --layout " + layout + " --json");
  INFO(trace.err);
  REQUIRE(trace.status == 0);
  const auto presses = nlohmann::json::parse(trace.out)["presses"];
  REQUIRE(presses.size() == 2);
  // The bench rests, presses, holds and releases: nothing to warn about.
  CHECK(nlohmann::json::parse(trace.out)["warnings"].empty());
  CHECK(nlohmann::json::parse(trace.out)["rest_samples"].get<int>() > 0);
  for (int i = 0; i < 2; ++i) {
    const double expected = truth[i]["volume_change_uL"]["a"], got = presses[i]["volume_change_uL"]["a"];
    CHECK(std::abs(got - expected) <= 0.05 * std::abs(expected) + 0.2);  // the sensor's stated accuracy
    // The force over the hold: the load cell's 6 mN noise averaged over its samples (the peak
    // of the press lies above it).
    CHECK(presses[i]["force_N"].get<double>() == Approx(truth[i]["force_N"].get<double>()).margin(0.003));
    CHECK(presses[i]["peak_force_N"].get<double>() > presses[i]["force_N"].get<double>());
    CHECK(presses[i]["estimate"]["force_N"].get<double>() > 0);
  }
  // validate: the directory of traces against their recorded point and force.
  const std::string traces = scratch_dir() + "/traces";
  std::filesystem::remove_all(traces);
  std::filesystem::create_directories(traces);
  std::filesystem::copy_file(file, traces + "/one.csv");
  const Run validate = run_cavsim("validate " + layout + " --traces " + traces + " --out " + scratch_dir() + "/validate --json");
  INFO(validate.err);
  REQUIRE(validate.status == 0);
  const auto v = nlohmann::json::parse(validate.out);
  CHECK(v["presses"] == 2);
  CHECK(v["warnings"].empty());
  CHECK(v["statistics"][0]["points"] == 2);
  // No press above 11 N: that subset has no statistics (null), not a perfect score.
  CHECK(v["statistics"][2]["points"] == 0);
  CHECK(v["statistics"][2]["position_error_mm"]["mean"].is_null());
  CHECK(v["statistics"][2]["force_error_percent"].is_null());
  CHECK(std::filesystem::exists(scratch_dir() + "/validate/worst_1.svg"));
  // Without a layout the cavities come from the header.
  const Run bare = run_cavsim("trace " + file + " --json");
  REQUIRE(bare.status == 0);
  CHECK(nlohmann::json::parse(bare.out)["cavities"][0] == "a");
}

TEST_CASE("cavsim calibrate recovers the modulus of recorded presses", "[cli]") {
  const std::string truth = write_layout("small.toml", kSmallLayout);
  // The same layout with a wrong modulus (1.0 instead of 0.5 MPa) is to be calibrated.
  const std::string guess = write_layout("stiff.toml", std::string(kSmallLayout).replace(kSmallLayout.find("youngs_modulus_MPa = 0.5"), 24, "youngs_modulus_MPa = 1.0"));
  std::ostringstream presses;
  presses.precision(17);
  presses << "# made by cavsim indent on small.toml\nx_mm,y_mm,force_N,dV_a_uL\n";
  for (const char* at : {"10,10", "8,11"}) {
    const Run indent = run_cavsim(std::string("indent ") + truth + " --at " + at + " --force 0.5 --json");
    REQUIRE(indent.status == 0);
    const auto j = nlohmann::json::parse(indent.out);
    presses << j["x_mm"].get<double>() << ',' << j["y_mm"].get<double>() << ',' << j["force_N"].get<double>() << ',' << j["volume_change_uL"]["a"].get<double>() << '\n';
  }
  const std::string file = write_layout("presses.csv", presses.str());
  // The calibration's tables on plain meshes at twice the layout's element sizes: a fit of
  // ν builds one per value tried (12 here), 44 s at the layout's sizes with an empty mesh
  // cache, 12 s at these.
  const Run run = run_cavsim("calibrate " + guess + " --presses " + file + " --size 6 --json");
  INFO(run.err);
  REQUIRE(run.status == 0);
  const auto j = nlohmann::json::parse(run.out);
  // The presses come from rim-conforming meshes, the calibration's table from a plain one.
  CHECK(j["youngs_modulus_MPa"].get<double>() == Approx(0.5).epsilon(0.05));
  CHECK(j["readings"] == 2);
  const Run with_nu = run_cavsim("calibrate " + guess + " --presses " + file + " --size 6 --fit-nu --json");
  REQUIRE(with_nu.status == 0);
  const auto n = nlohmann::json::parse(with_nu.out);
  CHECK(n["poisson_ratio"].get<double>() >= 0.40);
  CHECK(n["poisson_ratio"].get<double>() <= 0.4995);
  CHECK(n["nu_profile"].size() == 12);
  CHECK(n["chi2"].get<double>() <= j["chi2"].get<double>() * (1 + 1e-9));  // ν free: never a worse fit than at the layout's ν... within the search
}

namespace {
// Every file under dir (relative path -> bytes).
std::map<std::string, std::string> folder_files(const std::string& dir) {
  std::map<std::string, std::string> files;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(dir))
    if (entry.is_regular_file()) files[std::filesystem::relative(entry.path(), dir).string()] = read_all(entry.path().string());
  return files;
}
// A pad from the generator, small and coarse: design spaces vary its generator keys.
const std::string kSmallPad = R"(name = "small-pad"
[generator]
type = "pad"
array_size_mm = 20.0
margin_mm = 4.0
thickness_mm = 8.0
cavity_radius_mm = 1.5
cavity_depth_mm = 4.0
cavity_length_mm = 14.0
[material]
youngs_modulus_MPa = 0.5
poisson_ratio = 0.45
[indenter]
diameter_mm = 6
[mesh]
size_mm = 5
cavity_size_mm = 1.2
surface_size_mm = 2.5
)";
// Two objectives: the total sensitivity up, the position bound down.
const std::string kSensitivityAndBound = R"([[objective]]
metric = "sensitivity_total_uL_per_N.mean"
direction = "maximize"
[[objective]]
metric = "position_bound_mm.mean"
direction = "minimize"
)";
// The sweep every test design space asks for: small and quick.
const std::string kSmallSweep = R"([sweep]
grid = "3x3"
levels_N = [0.5]
map_grid = "5x5"
)";
const std::string kMaterialSpace = R"(name = "small-material"
base = "small.toml"
[[parameter]]
key = "material.youngs_modulus_MPa"
values = [0.5, 1.0]
[[parameter]]
key = "material.poisson_ratio"
values = [0.45, 0.5]
)" + kSmallSweep + R"([[objective]]
metric = "sensitivity_total_uL_per_N.mean"
direction = "maximize"
[[objective]]
metric = "min_detectable_force_N.worst"
direction = "minimize"
)";
}  // namespace

TEST_CASE("cavsim explore scores a design space, records infeasible designs and resumes", "[cli]") {
  write_layout("small.toml", kSmallLayout);
  const std::string space = write_layout("space.toml", kMaterialSpace);
  const std::string dir = scratch_dir() + "/explore";
  std::filesystem::remove_all(dir);
  const Run run = run_cavsim("explore " + space + " --out " + dir + " --json");
  INFO(run.err);
  REQUIRE(run.status == 0);
  const auto j = nlohmann::json::parse(run.out);
  CHECK(j["designs"] == 4);
  CHECK(j["ok"] == 2);
  CHECK(j["infeasible"] == 2);  // ν = 0.5 breaks the layout rules: recorded, not fatal
  const auto design = [&](int k) { return nlohmann::json::parse(read_all(dir + "/designs/design-" + std::to_string(k) + ".json")); };
  CHECK(design(2)["reason"].get<std::string>().find("poisson_ratio") != std::string::npos);
  CHECK(j["pareto"] == nlohmann::json::array({0}));  // the softer material is better on both
  CHECK(j["ranking"] == nlohmann::json::array({0, 1}));
  // The sphere (r = 1.5 at z = 4 in an 8 mm block) has 2.5 mm walls to the top and bottom.
  CHECK(design(0)["metrics"]["min_wall_mm"].get<double>() == Approx(2.5).epsilon(1e-12));
  CHECK(design(0)["metrics"]["inversion_force_error_percent.mean"].is_number());
  CHECK(std::filesystem::exists(dir + "/pareto.svg"));
  CHECK(std::filesystem::exists(dir + "/designs/design-0/position_bound_mm.svg"));
  CHECK(read_all(dir + "/index.html").find("designs/design-0/min_detectable_force_N.svg") != std::string::npos);
  // The E = 1 MPa design reuses the body of the E = 0.5 MPa one (scaled, no refactorisation):
  // it must agree with a cold sweep of the same layout at E = 1 MPa.
  std::string stiff_layout = kSmallLayout;
  stiff_layout.replace(stiff_layout.find("youngs_modulus_MPa = 0.5"), 24, "youngs_modulus_MPa = 1.0");
  const std::string stiff = write_layout("small-stiff.toml", stiff_layout);
  const Run sweep = run_cavsim("sweep " + stiff + " --grid 3x3 --levels 0.5 --map-grid 5x5 --out " + scratch_dir() + "/stiff-sweep --json");
  REQUIRE(sweep.status == 0);
  const auto maps = nlohmann::json::parse(sweep.out)["maps"];
  const auto metrics = design(1)["metrics"];
  CHECK(metrics["sensitivity_total_uL_per_N.mean"].get<double>() == Approx(maps["sensitivity_total_uL_per_N"]["mean"].get<double>()).epsilon(1e-9));
  CHECK(metrics["min_detectable_force_N.worst"].get<double>() == Approx(maps["min_detectable_force_N"]["worst"].get<double>()).epsilon(1e-9));
  // Resume keeps finished designs: a marked result file survives and shows in the tables.
  nlohmann::json marked = design(1);
  marked["metrics"]["sensitivity_total_uL_per_N.mean"] = 1e6;
  std::ofstream(dir + "/designs/design-1.json") << marked.dump();
  const Run again = run_cavsim("explore " + space + " --out " + dir + " --resume --json");
  REQUIRE(again.status == 0);
  CHECK(design(1)["metrics"]["sensitivity_total_uL_per_N.mean"] == 1e6);
  CHECK(nlohmann::json::parse(again.out)["pareto"] == nlohmann::json::array({0, 1}));  // now each is best on one objective
  // A design recorded as failed because its worker process died is evaluated again.
  nlohmann::json died = design(0);
  died["status"] = "failed";
  died["reason"] = "the worker process evaluating this design died (see the messages above)";
  died.erase("metrics");
  std::ofstream(dir + "/designs/design-0.json") << died.dump();
  REQUIRE(run_cavsim("explore " + space + " --out " + dir + " --resume --json").status == 0);
  CHECK(design(0)["status"] == "ok");
  // A result file with mistyped fields (an older format, a hand edit) is run again on
  // resume, and merge refuses it naming the file.
  nlohmann::json mistyped = design(0);
  mistyped["index"] = "0";
  std::ofstream(dir + "/designs/design-0.json") << mistyped.dump();
  const Run merge_mistyped = run_cavsim("merge " + dir + " --out " + scratch_dir() + "/merged-mistyped --json");
  CHECK(merge_mistyped.status == 2);
  CHECK(merge_mistyped.err.find("design-0.json: not a design result") != std::string::npos);
  const Run rerun = run_cavsim("explore " + space + " --out " + dir + " --resume --json");
  INFO(rerun.err);
  REQUIRE(rerun.status == 0);
  CHECK(design(0)["index"] == 0);
  CHECK(design(0)["metrics"]["min_wall_mm"].get<double>() == Approx(2.5).epsilon(1e-12));
  CHECK(design(1)["metrics"]["sensitivity_total_uL_per_N.mean"] == 1e6);  // still kept
  // merge is as strict as resume: a result under another design's name, or without one of
  // the space's parameters, is refused naming the file and the reason.
  nlohmann::json renamed = design(1);
  std::ofstream(dir + "/designs/design-0.json") << renamed.dump();
  const Run merge_renamed = run_cavsim("merge " + dir + " --out " + scratch_dir() + "/merged-renamed --json");
  CHECK(merge_renamed.status == 2);
  CHECK(merge_renamed.err.find("design-0.json: its \"index\" is 1, not the one its file name says") != std::string::npos);
  nlohmann::json unparametrised = design(1);
  unparametrised["parameters"].erase(unparametrised["parameters"].begin());
  unparametrised["index"] = 0;
  std::ofstream(dir + "/designs/design-0.json") << unparametrised.dump();
  const Run merge_unparametrised = run_cavsim("merge " + dir + " --out " + scratch_dir() + "/merged-unparametrised --json");
  CHECK(merge_unparametrised.status == 2);
  CHECK(merge_unparametrised.err.find("design-0.json: parameters.") != std::string::npos);
}

TEST_CASE("explore: three shards merged equal the unsharded run byte for byte, and a rerun too", "[cli]") {
  write_layout("small-pad.toml", kSmallPad);
  // Moduli whose ratio is not a power of two: a shard sets them on the shared body in
  // another order than the whole run, which must not change a digit.
  const std::string space = write_layout("space-geometry.toml", R"(name = "small-geometry"
base = "small-pad.toml"
[[parameter]]
key = "material.youngs_modulus_MPa"
values = [0.45, 0.7]
[[parameter]]
key = "generator.cavity_radius_mm"
values = [1.2, 1.5]
)" + kSmallSweep + kSensitivityAndBound);
  const std::string root = scratch_dir() + "/shards";
  std::filesystem::remove_all(root);
  REQUIRE(run_cavsim("explore " + space + " --out " + root + "/whole --json").status == 0);
  REQUIRE(run_cavsim("explore " + space + " --out " + root + "/again --json").status == 0);
  for (int k = 0; k < 3; ++k) REQUIRE(run_cavsim("explore " + space + " --out " + root + "/part" + std::to_string(k) + " --shard " + std::to_string(k) + "/3 --json").status == 0);
  const Run merged = run_cavsim("merge " + root + "/part0 " + root + "/part1 " + root + "/part2 --out " + root + "/merged --json");
  INFO(merged.err);
  REQUIRE(merged.status == 0);
  CHECK(nlohmann::json::parse(merged.out)["missing"].empty());
  // Four cavities locate a press: the held-out inversion is scored. Its presses sit at the
  // centres of the 3 × 3 grid's cells over the 20 mm array, L/(2√2) = 7.07 mm from the
  // middle: a locator must beat always answering the middle. (This coarse 3 × 3, 0.5 N
  // space scores about 5 mm; the figure moves with the mesh, which moves with the build.)
  const auto small_pad = nlohmann::json::parse(read_all(root + "/whole/designs/design-0.json"))["metrics"];
  CHECK(small_pad["inversion_position_error_mm.mean"].get<double>() >= 0);
  CHECK(small_pad["inversion_position_error_mm.mean"].get<double>() < 20 / (2 * std::sqrt(2.0)));
  const auto whole = folder_files(root + "/whole");
  CHECK(whole.size() > 10);
  CHECK(folder_files(root + "/again") == whole);
  CHECK(folder_files(root + "/merged") == whole);
  // Shards of another space are refused.
  const std::string other_space = write_layout("space-other.toml", R"(name = "small-other"
base = "small-pad.toml"
[[parameter]]
key = "material.youngs_modulus_MPa"
values = [0.5]
)" + kSmallSweep + R"([[objective]]
metric = "sensitivity_total_uL_per_N.mean"
direction = "maximize"
)");
  REQUIRE(run_cavsim("explore " + other_space + " --out " + root + "/other --json").status == 0);
  const Run other = run_cavsim("merge " + root + "/part0 " + root + "/other --out " + root + "/bad --json");
  CHECK(other.status == 2);
  CHECK(other.err.find("different spaces") != std::string::npos);
  CHECK(!std::filesystem::exists(root + "/bad"));
  // A fresh run of a smaller sample into the folder of the whole space leaves none of the
  // larger run's designs beyond its own: the folder merges as an exploration of its own.
  REQUIRE(run_cavsim("explore " + space + " --out " + root + "/again --budget 2 --json").status == 0);
  CHECK(!std::filesystem::exists(root + "/again/designs/design-2.json"));
  CHECK(!std::filesystem::exists(root + "/again/designs/design-3.json"));
  const Run smaller = run_cavsim("merge " + root + "/again --json");
  INFO(smaller.err);
  CHECK(smaller.status == 0);
}

TEST_CASE("explore: an objective no design has a value for is not scored as zero", "[cli]") {
  // One cavity cannot locate a press: every position bound is null, so no design is best at
  // it, none is ranked or on the front, and there is no scatter of it.
  write_layout("small.toml", kSmallLayout);
  const std::string space = write_layout("space-unlocatable.toml", R"(name = "small-unlocatable"
base = "small.toml"
[[parameter]]
key = "material.youngs_modulus_MPa"
values = [0.5, 1.0]
)" + kSmallSweep + kSensitivityAndBound);
  const std::string dir = scratch_dir() + "/unlocatable";
  std::filesystem::remove_all(dir);
  const Run run = run_cavsim("explore " + space + " --out " + dir + " --json");
  INFO(run.err);
  REQUIRE(run.status == 0);
  const auto j = nlohmann::json::parse(run.out);
  CHECK(j["ok"] == 2);
  CHECK(j["best"]["position_bound_mm.mean"].is_null());
  CHECK(j["best"]["sensitivity_total_uL_per_N.mean"] == 0);  // the softer material
  CHECK(j["ranking"].empty());
  CHECK(j["pareto"].empty());
  CHECK(!std::filesystem::exists(dir + "/pareto.svg"));
}

TEST_CASE("explore refines the best sampled design with Nelder-Mead steps", "[cli]") {
  write_layout("small-pad.toml", kSmallPad);
  const std::string space = write_layout("space-refine.toml", R"(name = "small-refine"
base = "small-pad.toml"
[[parameter]]
key = "generator.cavity_radius_mm"
range = [1.0, 2.0]
steps = 2
)" + kSmallSweep + R"([[objective]]
metric = "position_bound_mm.mean"
direction = "minimize"
[refine]
evaluations = 3
)");
  const std::string dir = scratch_dir() + "/refine";
  std::filesystem::remove_all(dir);
  const Run run = run_cavsim("explore " + space + " --out " + dir + " --json");
  INFO(run.err);
  REQUIRE(run.status == 0);
  const auto j = nlohmann::json::parse(run.out);
  const int refined = j["refined"].get<int>();
  CHECK(refined >= 1);
  CHECK(refined <= 3);  // the budget
  CHECK(j["designs"] == 2 + refined);
  CHECK(j.contains("refine_stop"));
  std::vector<double> radii = {1.0, 2.0};
  for (int k = 2; k < 2 + refined; ++k) {
    const auto d = nlohmann::json::parse(read_all(dir + "/designs/design-" + std::to_string(k) + ".json"));
    CHECK(d["origin"] == "refine");
    const double r = d["parameters"]["generator.cavity_radius_mm"].get<double>();
    CHECK(r >= 1.0);
    CHECK(r <= 2.0);
    CHECK(std::find(radii.begin(), radii.end(), r) == radii.end());  // no design evaluated twice
    radii.push_back(r);
  }
  // A run on a budget of one design numbers its refinement steps from 1; a resume without
  // the budget finds design 1 there, a refinement step, and runs the sampled design 1 (r = 2).
  const std::string budget_dir = scratch_dir() + "/refine-budget";
  std::filesystem::remove_all(budget_dir);
  REQUIRE(run_cavsim("explore " + space + " --out " + budget_dir + " --budget 1 --json").status == 0);
  REQUIRE(nlohmann::json::parse(read_all(budget_dir + "/designs/design-1.json"))["origin"] == "refine");
  REQUIRE(run_cavsim("explore " + space + " --out " + budget_dir + " --resume --json").status == 0);
  const auto resumed = nlohmann::json::parse(read_all(budget_dir + "/designs/design-1.json"));
  CHECK(resumed["origin"] == "sample");
  CHECK(resumed["parameters"]["generator.cavity_radius_mm"] == 2.0);
}

TEST_CASE("without its mesh worker program cavsim still starts, and meshing says what is missing", "[cli]") {
  const std::string dir = scratch_dir() + "/lonely";
  std::filesystem::create_directories(dir);
  std::filesystem::copy_file(CAVSIM_BINARY, dir + "/cavsim", std::filesystem::copy_options::overwrite_existing);
  CHECK(run_program_with(dir + "/cavsim", "", "--help").status == 0);
  const Run run = run_program_with(dir + "/cavsim", "CAVSIM_CACHE_DIR=" + dir + "/cache", "mesh " + write_layout("small.toml", kSmallLayout) + " --json");
  INFO(run.err);
  CHECK(run.status == 1);
  CHECK(run.err.find("cannot read the mesh worker program " + dir + "/cavsim-mesh-worker") != std::string::npos);
  CHECK(run.out.empty());
}
