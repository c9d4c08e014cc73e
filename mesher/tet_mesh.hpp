#pragma once
// The tetrahedral mesh handed from the mesher to the solver: plain arrays, mm.
#include <Eigen/Dense>
#include <string>
#include <vector>

namespace cavsim {

// A closed set of boundary triangles (a cavity wall) oriented with the normal pointing out
// of the cavity, i.e. into the solid. Columns are triangles: 3 corner nodes, then for
// order 2 the mid-edge nodes (0-1), (1-2), (2-0).
struct SurfacePatch {
  std::string name;
  Eigen::Matrix<int, Eigen::Dynamic, Eigen::Dynamic> triangles;  // (3|6) × n_triangles
};

// Element quality figures. Shape quality is 6√2·V / l_rms³ of the corner tetrahedron
// (1 for a regular tet, → 0 for a sliver); the Jacobian ratio is min det J over the
// element's nodes and quadrature points divided by the straight-sided det J (1 for
// straight elements, <= 0 means an inverted curved element).
struct MeshQuality {
  double min_shape = 0, mean_shape = 0;
  double min_jacobian_ratio = 0;
  int inverted_elements = 0;
};

struct TetMesh {
  int order = 1;                                           // 1: 4-node, 2: 10-node tets
  Eigen::Matrix3Xd nodes_mm;                               // 3 × n_nodes
  // (4|10) × n_tets; order-2 node order: corners 0-3, then mid-edges (0-1), (1-2), (0-2),
  // (0-3), (2-3), (1-3) (gmsh's convention).
  Eigen::Matrix<int, Eigen::Dynamic, Eigen::Dynamic> tets;
  std::vector<SurfacePatch> cavities;                      // one per layout cavity, same order
  SurfacePatch touch_surface;                              // top face(s), normal +z (out of the body)
  std::vector<int> bottom_nodes;                           // nodes on z = 0 (fixed support)
  MeshQuality quality;

  int node_count() const { return static_cast<int>(nodes_mm.cols()); }
  int tet_count() const { return static_cast<int>(tets.cols()); }
  int nodes_per_tet() const { return order == 1 ? 4 : 10; }
};

// Local node pairs of the six tet10 mid-edge nodes 4..9 (see TetMesh::tets).
inline constexpr int kTet10Edges[6][2] = {{0, 1}, {1, 2}, {0, 2}, {0, 3}, {2, 3}, {1, 3}};

// Corner-tet shape quality and curved-element Jacobian ratio of every element.
MeshQuality measure_quality(const TetMesh& mesh);


}  // namespace cavsim
