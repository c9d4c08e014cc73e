#pragma once
// An OpenMP loop over [0, n) that carries an exception out of the parallel region (an
// exception escaping an OpenMP region would terminate the program): that of the lowest
// index that threw, so the message does not depend on the threads' timing.
#include <exception>
#include <mutex>

namespace cavsim {

template <class Body>
void parallel_for(int n, Body&& body) {
  std::exception_ptr error;
  int error_index = n;
  std::mutex guard;
#pragma omp parallel for schedule(dynamic)
  for (int i = 0; i < n; ++i) {
    try {
      body(i);
    } catch (...) {
      const std::lock_guard<std::mutex> lock(guard);
      if (i < error_index) error = std::current_exception(), error_index = i;
    }
  }
  if (error) std::rethrow_exception(error);
}

}  // namespace cavsim
