#pragma once
// Layout -> TetMesh with gmsh (OCC kernel), meshed by the worker program and cached.
#include <string>
#include <vector>

#include "layouts/layout.hpp"
#include "mesher/tet_mesh.hpp"

namespace cavsim {

// A circle on the touch surface that the mesh must follow: the rim of a flat indenter.
// Its edge is imprinted into the surface mesh and refined to edge_size_mm, so that the
// contact area of a depth-controlled punch is exactly the circle.
struct Footprint {
  Vec2 center_mm{0, 0};
  double radius_mm = 0;
  double edge_size_mm = 0;  // element size on the rim; 0: the layout's mesh.rim_size_mm (default a third of the surface size)
};

// Everything that determines a mesh (and hence its cache key).
struct MeshRequest {
  Layout layout;                    // geometry and layout.mesh settings are used
  std::vector<Footprint> footprints;
  double growth = 0.35;             // size increase per mm of distance from a refined feature
};

// Result of meshing: the mesh, where it came from, and timing.
struct MeshResult {
  TetMesh mesh;
  bool from_cache = false;
  std::string cache_key;            // hex digest of the request
  std::string msh_path;             // the gmsh .msh file of this mesh (in the cache dir)
  double seconds = 0;               // wall time of meshing or loading
};

// Meshes body minus cavities: graded sizes (fine on cavity walls, the touch surface and
// footprint rims), order 1 or 2 (with high-order optimisation), tagged cavity walls, a
// Jacobian check. Uses the cache in cache_dir() unless use_cache is false. When gmsh
// crashes twice on a request (a signal other than SIGKILL), meshes it at 0.999 × its
// element sizes (a warning on stderr). Throws NumericalError when gmsh fails otherwise or
// then too, or an element is inverted.
MeshResult mesh_layout(const MeshRequest& request, bool use_cache = true);

// Sets the worker program that meshes: cavsim-mesh-worker (mesher/gmsh_mesher.hpp), the
// only program that links gmsh. It is read on first use (NumericalError when it cannot
// be) and runs from an in-memory copy, in a child process with a fixed environment, for
// every mesh that is not cached: a gmsh hang is cut off after timeout_s (overridden by
// $CAVSIM_MESH_TIMEOUT_S), a gmsh crash becomes a NumericalError, and the mesh depends on
// the request alone (gmsh's element order follows its heap layout, which in a fresh worker
// that reads only the request is the same for every caller and installation path). Must
// be called before mesh_layout.
void use_mesh_worker(const std::string& executable, double timeout_s = 300);

// Cache directory: $CAVSIM_CACHE_DIR, else $XDG_CACHE_HOME/cavsim, else ~/.cache/cavsim.
std::string cache_dir();

// Hex digest of everything in the request that affects the mesh, and of the mesher that
// makes it (the worker program's bytes: NumericalError when that program cannot be read).
std::string mesh_cache_key(const MeshRequest& request);

// Target element size (mm) at point p: the graded size field used by mesh_layout.
double mesh_size_at(const MeshRequest& request, const Vec3& p_mm);
// What multiplies cavity_size_mm on a cavity wall at p: 1 without footprints (a mesh shared
// by every press) and within the body's thickness beyond the nearest footprint's rim
// (horizontally), rising linearly to far_cavity_size_factor one thickness further out.
double far_cavity_size_scale(const MeshRequest& request, const Vec3& p_mm);

}  // namespace cavsim
