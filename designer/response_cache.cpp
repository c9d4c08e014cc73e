#include "designer/response_cache.hpp"

#include <chrono>
#include <fstream>
#include <sstream>

#include "layouts/layouts.hpp"
#include "mesher/mesher.hpp"
#include "reports/output_files.hpp"
#include "sim/indentation_sweep.hpp"
#include "sim/touch_compliance.hpp"

namespace cavsim {

CachedResponse response_for(const Layout& layout, int lattice, bool use_cache) {
  require_sharp_flat_indenter(layout);
  const auto start = std::chrono::steady_clock::now();
  const MeshRequest request{layout, {}};
  std::ostringstream key;
  key.precision(17);
  key << "cavsim-response-v2 mesh " << mesh_cache_key(request) << " nu " << layout.material.poisson_ratio << " volumetric " << layout.mesh.volumetric
      << " diameter " << layout.indenter.diameter_mm << " lattice " << lattice << " sampling " << layout.sampling.origin_mm[0] << ' '
      << layout.sampling.origin_mm[1] << ' ' << layout.sampling.size_mm[0] << ' ' << layout.sampling.size_mm[1] << '\n';
  CachedResponse out;
  out.path = cache_dir() + "/response-" + hex_digest(key.str()) + ".bin";
  if (use_cache) {
    std::ifstream in(out.path, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), {});
    const std::string& guard = key.str();
    if (bytes.compare(0, guard.size(), guard) == 0 && deserialize(bytes.substr(guard.size()), out.table)) {
      out.table = scaled_to_modulus(std::move(out.table), layout.material.youngs_modulus_MPa);
      out.from_cache = true;
      out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      return out;
    }
  }
  const MeshResult meshed = mesh_layout(request, use_cache);
  const LinearBody body = make_linear_body(meshed.mesh, layout.material, parse_volumetric(layout.mesh.volumetric));
  const double reach = std::max(layout.sampling.size_mm[0], layout.sampling.size_mm[1]) / (lattice - 1);
  const TouchCompliance surface(body, touch_nodes_in_region(meshed.mesh, layout.sampling.origin_mm, layout.sampling.size_mm, layout.indenter.diameter_mm / 2 + reach));
  out.table = build_response_table(layout, surface, lattice, lattice);
  write_file_atomically(out.path, key.str() + serialize(out.table));
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace cavsim
