#pragma once
// The mesh worker's side of mesher/mesher.hpp: the code that calls gmsh, linked into the
// cavsim-mesh-worker program alone, so that cavsim itself loads neither gmsh nor
// OpenCASCADE.

namespace cavsim {

// The worker's main: reads a mesh request and the cache base path on stdin (separated by
// kWorkerSeparator), meshes it with gmsh, checks the element Jacobians and writes
// base + ".msh" and base + ".bin". Exit status 0, or 1 with the error on stderr.
int run_mesh_worker();

}  // namespace cavsim
