// The test runner: re-executed like the cavsim binary, so that meshes made in the tests are
// as reproducible as the command's (designer/commands.hpp).
#define CATCH_CONFIG_RUNNER
#include <catch2/catch.hpp>

#include "designer/commands.hpp"

int main(int argc, char** argv) {
  cavsim::start_process(argv);
  return Catch::Session().run(argc, argv);
}
