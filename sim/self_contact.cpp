// The only CGAL user: exact-predicate triangle intersection tests on deformed cavity walls.
#include "sim/self_contact.hpp"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/self_intersections.h>
#include <CGAL/Surface_mesh.h>

#include <iterator>
#include <utility>
#include <vector>

#include "layouts/errors.hpp"

namespace cavsim {

namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = Kernel::Point_3;
using Wall = CGAL::Surface_mesh<Point>;

// The deformed wall as a flat triangle mesh: a 6-node triangle (corners 0-2, then the
// midpoints of edges 01, 12, 20) becomes four triangles of the same orientation.
Wall deformed_wall(const TetMesh& mesh, const SurfacePatch& patch, const Eigen::VectorXd& u) {
  Wall wall;
  std::vector<Wall::Vertex_index> vertex(mesh.node_count());
  std::vector<char> added(mesh.node_count(), 0);
  const auto at = [&](int node) {
    if (!added[node]) {
      const Eigen::Vector3d x = mesh.nodes_mm.col(node) + u.segment<3>(3 * node);
      vertex[node] = wall.add_vertex(Point(x[0], x[1], x[2]));
      added[node] = 1;
    }
    return vertex[node];
  };
  const auto& tris = patch.triangles;
  const auto add = [&](int a, int b, int c) {
    if (wall.add_face(at(a), at(b), at(c)) == Wall::null_face())
      throw NumericalError("self-contact check: the wall of cavity " + patch.name + " is not a manifold surface");
  };
  for (int t = 0; t < tris.cols(); ++t) {
    if (tris.rows() == 3) {
      add(tris(0, t), tris(1, t), tris(2, t));
      continue;
    }
    const int c0 = tris(0, t), c1 = tris(1, t), c2 = tris(2, t), m01 = tris(3, t), m12 = tris(4, t), m20 = tris(5, t);
    add(c0, m01, m20);
    add(m01, c1, m12);
    add(m20, m12, c2);
    add(m01, m12, m20);
  }
  return wall;
}

}  // namespace

WallSelfContact find_wall_self_contact(const TetMesh& mesh, const Eigen::VectorXd& u) {
  for (size_t c = 0; c < mesh.cavities.size(); ++c) {
    const Wall wall = deformed_wall(mesh, mesh.cavities[c], u);
    std::vector<std::pair<Wall::Face_index, Wall::Face_index>> crossing;
    CGAL::Polygon_mesh_processing::self_intersections(wall, std::back_inserter(crossing));
    if (crossing.empty()) continue;
    // Report the centroid of the first crossing pair's two facets.
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (Wall::Face_index f : {crossing.front().first, crossing.front().second})
      for (Wall::Vertex_index v : wall.vertices_around_face(wall.halfedge(f))) {
        const Point& p = wall.point(v);
        sum += Eigen::Vector3d(p.x(), p.y(), p.z());
      }
    return {static_cast<int>(c), sum / 6};
  }
  return {};
}

}  // namespace cavsim
