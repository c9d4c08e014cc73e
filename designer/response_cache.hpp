#pragma once
// The layout's precomputed response table (sim/response_table.hpp), computed once per
// geometry, mesh, Poisson ratio and lattice, and kept in the cache directory next to the
// meshes. Young's modulus is not part of the key: the linear response scales with 1/E.
#include <string>

#include "layouts/layout.hpp"
#include "sim/response_table.hpp"

namespace cavsim {

struct CachedResponse {
  ResponseTable table;  // for the layout's own Young's modulus
  bool from_cache = false;
  double seconds = 0;   // to load, or to mesh, factorise and press every lattice point
  std::string path;     // the cache file
};

// lattice: points per axis over the sampling region (>= 4).
CachedResponse response_for(const Layout& layout, int lattice, bool use_cache);

}  // namespace cavsim
