// The `cavsim` command end to end: JSON keys, exit codes and messages for bad input, and
// that nothing is written when a command fails.
#include <catch2/catch.hpp>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <sys/wait.h>

#include "test_support.hpp"

namespace {

struct Run {
  int status;
  std::string out, err;
};

std::string scratch_dir() {
  const std::string dir = std::filesystem::temp_directory_path().string() + "/cavsim-cli-test";
  std::filesystem::create_directories(dir);
  return dir;
}

Run run_cavsim(const std::string& args) {
  const std::string err_file = scratch_dir() + "/stderr.txt";
  const std::string command = std::string(CAVSIM_BINARY) + " " + args + " 2>" + err_file;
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

std::string write_layout(const std::string& name, const std::string& text) {
  const std::string path = scratch_dir() + "/" + name;
  std::ofstream(path) << text;
  return path;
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
  CHECK(std::filesystem::file_size(scratch_dir() + "/small.msh") > 0);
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

  const std::string vtu = scratch_dir() + "/deformed.vtu";
  std::filesystem::remove(vtu);
  REQUIRE(run_cavsim("indent " + layout + " --at 10,10 --depth 0.2 --deformed " + vtu).status == 0);
  CHECK(std::filesystem::file_size(vtu) > 0);

  const Run inflate = run_cavsim("pressurize " + layout + " --cavity a --pressure 1 --json");
  REQUIRE(inflate.status == 0);
  CHECK(nlohmann::json::parse(inflate.out)["volume_change_uL"]["a"].get<double>() > 0);
}

TEST_CASE("bad input exits 2 with a message naming file, key and reason, and writes nothing", "[cli]") {
  const std::string good = write_layout("small.toml", kSmallLayout);
  const std::string result = scratch_dir() + "/never-written.json";
  std::filesystem::remove(result);
  struct Case {
    std::string args, expected_fragment;
  };
  const std::string bad_nu = write_layout("bad-nu.toml", std::string(kSmallLayout).replace(kSmallLayout.find("0.45"), 4, "0.5"));
  const std::string unknown = write_layout("unknown-key.toml", kSmallLayout + "colour = \"red\"\n");
  const std::vector<Case> cases = {
      {"indent " + good + " --at 30,10 --depth 1", "off the touch surface"},
      {"indent " + good + " --at 10,10", "--depth"},
      {"indent " + good + " --at 10,10 --depth -1", "--depth"},
      {"indent " + good + " --at ten,10 --depth 1", "--at"},
      {"mesh " + good + " --order 3", "--order"},
      {"indent " + good + " --at 10,10 --depth 0.1 --model plastic", "--model"},
      {"indent " + good + " --at 10,10 --depth 0.1 --deformed " + scratch_dir() + "/deformed.txt", "--deformed"},
      {"mesh " + good + " --size 0", "--size"},
      {"pressurize " + good + " --cavity nope --pressure 1", "nope"},
      {"mesh " + bad_nu, "bad-nu.toml: material.poisson_ratio"},
      {"mesh " + unknown, "unknown-key.toml: mesh.colour: unknown key"},
      {"mesh /nonexistent/layout.toml", "/nonexistent/layout.toml"},
      {"frobnicate", ""},
  };
  for (const Case& c : cases) {
    const Run run = run_cavsim(c.args + " --result " + result);
    INFO(c.args << "\n -> " << run.err);
    CHECK(run.status == 2);
    CHECK(run.out.empty());
    CHECK(run.err.find(c.expected_fragment) != std::string::npos);
    CHECK(!std::filesystem::exists(result));
  }
}

TEST_CASE("cavsim --help exits 0", "[cli]") {
  CHECK(run_cavsim("--help").status == 0);
  CHECK(run_cavsim("indent --help").status == 0);
}
