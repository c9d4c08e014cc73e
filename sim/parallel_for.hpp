#pragma once
// An OpenMP loop over [0, n) that carries the first exception out of the parallel region
// (an exception escaping an OpenMP region would terminate the program).
#include <exception>
#include <mutex>

namespace cavsim {

template <class Body>
void parallel_for(int n, Body&& body) {
  std::exception_ptr error;
  std::mutex guard;
#pragma omp parallel for schedule(dynamic)
  for (int i = 0; i < n; ++i) {
    try {
      body(i);
    } catch (...) {
      const std::lock_guard<std::mutex> lock(guard);
      if (!error) error = std::current_exception();
    }
  }
  if (error) std::rethrow_exception(error);
}

}  // namespace cavsim
