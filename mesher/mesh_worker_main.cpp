// The mesh worker program (see use_mesh_worker in mesher/mesher.hpp): its image holds only
// the mesher, so the meshes it makes do not move when other parts of cavsim, or the test
// runner, are rebuilt.
#include "mesher/gmsh_mesher.hpp"

int main() { return cavsim::run_mesh_worker(); }
