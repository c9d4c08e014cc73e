#pragma once
// Error types shared by every cavsim library. The `cavsim` command maps InputError to
// exit status 2 and NumericalError to exit status 1.
#include <stdexcept>
#include <string>

namespace cavsim {

// Bad user input: a file, key or value that cannot be accepted. `what()` is one line
// naming the file, the key (or line) and the reason, e.g. "pad.toml: material.poisson_ratio:
// must lie in (-1, 0.5), got 0.5".
struct InputError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// A computation that did not produce a trustworthy result (a factorisation that failed,
// an inverted element, a mesher that gave up). `what()` says what did not converge.
struct NumericalError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

}  // namespace cavsim
