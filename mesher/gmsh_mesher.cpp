// Layout -> gmsh OCC model -> TetMesh, and the mesh worker around it. All gmsh calls of
// cavsim live in this file, which only the cavsim-mesh-worker program links.
#include <gmsh.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <mutex>
#include <string_view>
#include <unordered_map>

#include <unistd.h>

#include "layouts/errors.hpp"
#include "layouts/layouts.hpp"
#include "mesher/gmsh_mesher.hpp"
#include "mesher/mesher_internal.hpp"

namespace cavsim {

namespace {


using DimTags = std::vector<std::pair<int, int>>;

// gmsh keeps one global model: serialise every use of it (the worker meshes one request,
// but the lock costs nothing and keeps run_gmsh safe to call from threads).
std::mutex& gmsh_mutex() {
  static std::mutex m;
  return m;
}

struct GmshSession {
  GmshSession() {
    gmsh::initialize(0, nullptr, false);
    gmsh::option::setNumber("General.Terminal", 0);
    gmsh::option::setNumber("General.Verbosity", 1);
  }
  ~GmshSession() { gmsh::finalize(); }
};

int add_body(const Body& body) {
  if (body.shape == Body::Shape::box) return gmsh::model::occ::addBox(0, 0, 0, body.size_mm[0], body.size_mm[1], body.size_mm[2]);
  std::vector<int> points;
  for (const Vec2& p : body.points_mm) points.push_back(gmsh::model::occ::addPoint(p[0], p[1], 0));
  std::vector<int> curves;
  if (body.curve == Body::Curve::spline) {
    // The closed uniform Catmull-Rom curve that validation samples (layouts/geometry2d), span
    // by span as the cubic Bezier curve it is: from p1 to p2 with inner control points
    // p1 + (p2 - p0)/6 and p2 - (p3 - p1)/6. (gmsh's own spline through the points is another
    // curve: 3.7 mm off on a 4-point square.)
    const std::vector<Vec2>& p = body.points_mm;
    const size_t n = p.size();
    for (size_t k = 0; k < n; ++k) {
      const Vec2 &p0 = p[(k + n - 1) % n], &p1 = p[k], &p2 = p[(k + 1) % n], &p3 = p[(k + 2) % n];
      const int b1 = gmsh::model::occ::addPoint(p1[0] + (p2[0] - p0[0]) / 6, p1[1] + (p2[1] - p0[1]) / 6, 0);
      const int b2 = gmsh::model::occ::addPoint(p2[0] - (p3[0] - p1[0]) / 6, p2[1] - (p3[1] - p1[1]) / 6, 0);
      curves.push_back(gmsh::model::occ::addBezier({points[k], b1, b2, points[(k + 1) % n]}));
    }
  } else {
    for (size_t i = 0; i < points.size(); ++i) curves.push_back(gmsh::model::occ::addLine(points[i], points[(i + 1) % points.size()]));
  }
  const int loop = gmsh::model::occ::addCurveLoop(curves);
  const int face = gmsh::model::occ::addPlaneSurface({loop});
  DimTags out;
  gmsh::model::occ::extrude({{2, face}}, 0, 0, body.thickness_mm, out);
  for (const auto& [dim, tag] : out)
    if (dim == 3) return tag;
  throw NumericalError("mesher: extruding the body outline gave no volume");
}

DimTags add_cavity_tool(const Cavity& c) {
  namespace occ = gmsh::model::occ;
  const Vec3 &a = c.from_mm, &b = c.to_mm;
  if (c.shape == Cavity::Shape::sphere) return {{3, occ::addSphere(a[0], a[1], a[2], c.radius_mm)}};
  const int cylinder = occ::addCylinder(a[0], a[1], a[2], b[0] - a[0], b[1] - a[1], b[2] - a[2], c.radius_mm);
  if (!c.round_ends) return {{3, cylinder}};
  DimTags capsule, map_unused;
  std::vector<DimTags> maps;
  occ::fuse({{3, cylinder}}, {{3, occ::addSphere(a[0], a[1], a[2], c.radius_mm)}, {3, occ::addSphere(b[0], b[1], b[2], c.radius_mm)}},
           capsule, maps);
  return capsule;
}

// Imprints footprint circles on the touch surface and drops the parts of the disks that
// hang outside the body (a footprint may lie partly off the surface).
int imprint_footprints(int volume, const std::vector<Footprint>& footprints, double top_z) {
  if (footprints.empty()) return volume;
  namespace occ = gmsh::model::occ;
  DimTags disks;
  for (const Footprint& f : footprints) {
    const int disk = occ::addDisk(f.center_mm[0], f.center_mm[1], top_z, f.radius_mm, f.radius_mm);
    disks.push_back({2, disk});
  }
  DimTags out;
  std::vector<DimTags> maps;
  occ::fragment({{3, volume}}, disks, out, maps);
  occ::synchronize();
  int new_volume = -1;
  for (const auto& [dim, tag] : out)
    if (dim == 3) new_volume = tag;
  DimTags boundary, loose;
  gmsh::model::getBoundary({{3, new_volume}}, boundary, false, false, false);
  DimTags surfaces;
  gmsh::model::getEntities(surfaces, 2);
  for (const auto& s : surfaces) {
    bool on_volume = false;
    for (const auto& b : boundary) on_volume |= std::abs(b.second) == s.second;
    if (!on_volume) loose.push_back(s);
  }
  if (!loose.empty()) occ::remove(loose, true);
  occ::synchronize();
  return new_volume;
}

struct SurfaceClasses {
  std::vector<std::vector<int>> cavity;  // surface tags per cavity
  std::vector<int> top, bottom;
};

// Classifies the boundary surfaces: top / bottom by their bounding box, cavity walls by
// the distance of a point on the surface to each cavity's wall. (An OCC cut does not say
// which surfaces came from which tool.)
SurfaceClasses classify_surfaces(const Layout& layout, int volume) {
  const double top = layout.body.top_z_mm(), eps = 1e-6 * std::max(1.0, top);
  SurfaceClasses classes;
  classes.cavity.resize(layout.cavities.size());
  DimTags boundary;
  gmsh::model::getBoundary({{3, volume}}, boundary, false, false, false);
  for (const auto& [dim, signed_tag] : boundary) {
    const int tag = std::abs(signed_tag);
    double x0, y0, z0, x1, y1, z1;
    gmsh::model::getBoundingBox(2, tag, x0, y0, z0, x1, y1, z1);
    if (std::abs(z0 - top) < 1e3 * eps && std::abs(z1 - top) < 1e3 * eps) {
      classes.top.push_back(tag);
      continue;
    }
    if (std::abs(z0) < 1e3 * eps && std::abs(z1) < 1e3 * eps) {
      classes.bottom.push_back(tag);
      continue;
    }
    std::vector<double> lo, hi, point;
    gmsh::model::getParametrizationBounds(2, tag, lo, hi);
    gmsh::model::getValue(2, tag, {0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])}, point);
    const Vec3 p{point[0], point[1], point[2]};
    for (size_t c = 0; c < layout.cavities.size(); ++c)
      if (distance_to_cavity_wall_mm(layout.cavities[c], p) < 1e-4 * layout.cavities[c].radius_mm) classes.cavity[c].push_back(tag);
  }
  for (size_t c = 0; c < layout.cavities.size(); ++c)
    if (classes.cavity[c].empty()) throw NumericalError("mesher: found no wall surface for cavity " + layout.cavities[c].name);
  if (classes.top.empty() || classes.bottom.empty()) throw NumericalError("mesher: found no touch surface or no bottom face");
  return classes;
}

void add_physical_groups(const Layout& layout, int volume, const SurfaceClasses& classes) {
  auto named = [](int dim, const std::vector<int>& tags, const std::string& name) {
    gmsh::model::setPhysicalName(dim, gmsh::model::addPhysicalGroup(dim, tags), name);
  };
  named(3, {volume}, "solid");
  for (size_t c = 0; c < layout.cavities.size(); ++c) named(2, classes.cavity[c], layout.cavities[c].name);
  // Names with a space: a cavity's name cannot have one (the pad has a cavity "bottom").
  named(2, classes.top, "touch surface");
  named(2, classes.bottom, "fixed bottom");
}

// Key of a triangle by its sorted corner nodes.
struct TriangleKey {
  std::array<int, 3> n;
  bool operator==(const TriangleKey& o) const { return n == o.n; }
};
struct TriangleKeyHash {
  size_t operator()(const TriangleKey& k) const {
    return (static_cast<size_t>(k.n[0]) * 73856093u) ^ (static_cast<size_t>(k.n[1]) * 19349663u) ^ (static_cast<size_t>(k.n[2]) * 83492791u);
  }
};
TriangleKey key_of(int a, int b, int c) {
  std::array<int, 3> n{a, b, c};
  std::sort(n.begin(), n.end());
  return {n};
}

// Local index of the tet10 mid-edge node between local corners i and j.
int mid_node(int i, int j) {
  for (int e = 0; e < 6; ++e)
    if ((kTet10Edges[e][0] == i && kTet10Edges[e][1] == j) || (kTet10Edges[e][0] == j && kTet10Edges[e][1] == i)) return 4 + e;
  return -1;
}

// Builds oriented surface patches from gmsh's boundary triangles: each triangle is matched
// to its tet, which fixes the orientation (gmsh's own triangle orientation is not trusted)
// and supplies the mid-edge nodes in the tet's numbering.
void build_patches(TetMesh& mesh, const std::vector<std::vector<int>>& corner_triangles_per_patch, const std::vector<bool>& into_solid,
                   std::vector<SurfacePatch*> patches) {
  std::unordered_map<TriangleKey, std::pair<int, int>, TriangleKeyHash> where;  // key -> (patch, index)
  std::vector<std::vector<std::array<int, 3>>> corners(patches.size());
  for (size_t p = 0; p < patches.size(); ++p) {
    const auto& flat = corner_triangles_per_patch[p];
    for (size_t i = 0; i + 2 < flat.size(); i += 3) {
      where[key_of(flat[i], flat[i + 1], flat[i + 2])] = {static_cast<int>(p), static_cast<int>(corners[p].size())};
      corners[p].push_back({flat[i], flat[i + 1], flat[i + 2]});
    }
    patches[p]->triangles.resize(mesh.order == 1 ? 3 : 6, static_cast<int>(corners[p].size()));
    patches[p]->triangles.setConstant(-1);
  }
  static constexpr int kFaces[4][3] = {{1, 2, 3}, {0, 2, 3}, {0, 1, 3}, {0, 1, 2}};  // face k omits corner k
  for (int t = 0; t < mesh.tet_count(); ++t) {
    for (int k = 0; k < 4; ++k) {
      int local[3] = {kFaces[k][0], kFaces[k][1], kFaces[k][2]};
      const auto it = where.find(key_of(mesh.tets(local[0], t), mesh.tets(local[1], t), mesh.tets(local[2], t)));
      if (it == where.end()) continue;
      const auto [p, index] = it->second;
      auto x = [&](int l) { return mesh.nodes_mm.col(mesh.tets(l, t)); };
      const Eigen::Vector3d normal = (x(local[1]) - x(local[0])).cross(x(local[2]) - x(local[0]));
      const bool points_into_tet = normal.dot(x(k) - x(local[0])) > 0;
      if (points_into_tet != into_solid[p]) std::swap(local[1], local[2]);
      auto& tri = patches[p]->triangles;
      for (int v = 0; v < 3; ++v) tri(v, index) = mesh.tets(local[v], t);
      if (mesh.order == 2)
        for (int v = 0; v < 3; ++v) tri(3 + v, index) = mesh.tets(mid_node(local[v], local[(v + 1) % 3]), t);
    }
  }
  for (SurfacePatch* patch : patches)
    if ((patch->triangles.array() < 0).any()) throw NumericalError("mesher: a boundary triangle of " + patch->name + " has no adjacent tetrahedron");
}

TetMesh extract_mesh(const Layout& layout, int order, const SurfaceClasses& classes) {
  TetMesh mesh;
  mesh.order = order;
  const int per_tet = order == 1 ? 4 : 10, tet_type = order == 1 ? 4 : 11, tri_type = order == 1 ? 2 : 9;
  std::vector<std::size_t> element_tags, element_nodes;
  gmsh::model::mesh::getElementsByType(tet_type, element_tags, element_nodes);
  // Keep only nodes that belong to a tet: construction points (e.g. the points a spline
  // passes through) get mesh nodes of their own but no stiffness.
  std::unordered_map<std::size_t, int> index_of;
  for (std::size_t tag : element_nodes) index_of.emplace(tag, -1);
  std::vector<std::size_t> node_tags;
  std::vector<double> coords, param;
  gmsh::model::mesh::getNodes(node_tags, coords, param, -1, -1, false, false);
  mesh.nodes_mm.resize(3, static_cast<int>(index_of.size()));
  int next = 0;
  for (size_t i = 0; i < node_tags.size(); ++i) {
    const auto it = index_of.find(node_tags[i]);
    if (it == index_of.end() || it->second >= 0) continue;
    it->second = next;
    mesh.nodes_mm.col(next++) << coords[3 * i], coords[3 * i + 1], coords[3 * i + 2];
  }
  if (next != mesh.nodes_mm.cols()) throw NumericalError("mesher: gmsh returned tets with unknown nodes");
  mesh.tets.resize(per_tet, static_cast<int>(element_tags.size()));
  for (size_t i = 0; i < element_nodes.size(); ++i) mesh.tets(static_cast<int>(i % per_tet), static_cast<int>(i / per_tet)) = index_of.at(element_nodes[i]);

  auto corner_triangles = [&](const std::vector<int>& surfaces) {
    std::vector<int> flat;
    const size_t per_tri = order == 1 ? 3 : 6;
    for (int s : surfaces) {
      std::vector<std::size_t> tags, nodes;
      gmsh::model::mesh::getElementsByType(tri_type, tags, nodes, s);
      for (size_t i = 0; i < nodes.size(); i += per_tri)
        for (size_t v = 0; v < 3; ++v) flat.push_back(index_of.at(nodes[i + v]));
    }
    return flat;
  };
  std::vector<std::vector<int>> per_patch;
  std::vector<bool> into_solid;
  std::vector<SurfacePatch*> patches;
  mesh.cavities.resize(layout.cavities.size());
  for (size_t c = 0; c < layout.cavities.size(); ++c) {
    mesh.cavities[c].name = layout.cavities[c].name;
    per_patch.push_back(corner_triangles(classes.cavity[c]));
    into_solid.push_back(true);
    patches.push_back(&mesh.cavities[c]);
  }
  mesh.touch_surface.name = "touch_surface";
  per_patch.push_back(corner_triangles(classes.top));
  into_solid.push_back(false);
  patches.push_back(&mesh.touch_surface);
  build_patches(mesh, per_patch, into_solid, patches);

  std::vector<bool> is_bottom(mesh.node_count(), false);
  for (int s : classes.bottom) {
    std::vector<std::size_t> tags;
    gmsh::model::mesh::getNodes(tags, coords, param, 2, s, true, false);
    for (std::size_t tag : tags)
      if (const auto it = index_of.find(tag); it != index_of.end()) is_bottom[it->second] = true;
  }
  for (size_t i = 0; i < is_bottom.size(); ++i)
    if (is_bottom[i]) mesh.bottom_nodes.push_back(static_cast<int>(i));
  return mesh;
}

// Writes the .msh file to cache_base + ".msh". The path is a view, turned into a string only
// after meshing: the worker's heap before gmsh runs must depend on the request alone.
TetMesh run_gmsh(const MeshRequest& request, std::string_view cache_base) {
  const Layout& layout = request.layout;
  std::lock_guard<std::mutex> lock(gmsh_mutex());
  static GmshSession session;
  gmsh::clear();
  gmsh::model::add("cavsim");
  try {
    const int body = add_body(layout.body);
    DimTags tools;
    for (const Cavity& c : layout.cavities)
      for (const auto& t : add_cavity_tool(c)) tools.push_back(t);
    DimTags out;
    std::vector<DimTags> maps;
    gmsh::model::occ::cut({{3, body}}, tools, out, maps);
    gmsh::model::occ::synchronize();
    int volume = -1;
    for (const auto& [dim, tag] : out)
      if (dim == 3) volume = tag;
    if (volume < 0 || out.size() != 1) throw NumericalError("mesher: cutting the cavities out of the body did not leave one solid");
    volume = imprint_footprints(volume, request.footprints, layout.body.top_z_mm());
    const SurfaceClasses classes = classify_surfaces(layout, volume);
    add_physical_groups(layout, volume, classes);

    gmsh::option::setNumber("Mesh.MeshSizeExtendFromBoundary", 0);
    gmsh::option::setNumber("Mesh.MeshSizeFromPoints", 0);
    gmsh::option::setNumber("Mesh.MeshSizeFromCurvature", 0);
    gmsh::option::setNumber("Mesh.Algorithm3D", 10);  // HXT: much faster than Delaunay here
    gmsh::option::setNumber("Mesh.MaxNumThreads3D", 1);  // one thread: HXT is deterministic only then
    gmsh::option::setNumber("Mesh.Optimize", 1);
    gmsh::model::mesh::setSizeCallback([&request](int, int, double x, double y, double z) { return mesh_size_at(request, {x, y, z}); });
    gmsh::model::mesh::generate(3);
    gmsh::model::mesh::removeSizeCallback();
    if (layout.mesh.order == 2) {
      gmsh::model::mesh::setOrder(2);
      // Curving boundary elements can invert thin ones; optimise, then check below.
      gmsh::model::mesh::optimize("HighOrder");
    }
    TetMesh mesh = extract_mesh(layout, layout.mesh.order, classes);
    {
      gmsh::option::setNumber("Mesh.SaveAll", 0);
      const std::string path = std::string(cache_base) + ".msh", tmp = path + ".tmp" + std::to_string(::getpid()) + ".msh";
      gmsh::write(tmp);
      std::filesystem::rename(tmp, path);
    }
    gmsh::clear();
    return mesh;
  } catch (const NumericalError&) {
    gmsh::clear();
    throw;
  } catch (const std::exception& e) {
    gmsh::clear();
    throw NumericalError(std::string("mesher: gmsh failed: ") + e.what());
  }
}

// Quality statistics, and the Jacobian check that no mesh is used (or cached) without.
void finish_mesh(TetMesh& mesh) {
  mesh.quality = measure_quality(mesh);
  if (mesh.quality.inverted_elements > 0)
    throw NumericalError("mesher: " + std::to_string(mesh.quality.inverted_elements) + " inverted element(s) after high-order optimisation (min Jacobian ratio " +
                         std::to_string(mesh.quality.min_jacobian_ratio) + "); try a smaller cavity_size_mm (or far_cavity_size_factor, for a press), or order = 1");
}

}  // namespace

int run_mesh_worker() {
  // One buffer of a fixed capacity: the heap gmsh starts from is then the same for every
  // caller of the same request (paths and environment of the caller do not show).
  std::string input;
  input.reserve(1 << 20);
  char buffer[4096];
  for (ssize_t n; (n = ::read(0, buffer, sizeof buffer)) > 0;) input.append(buffer, static_cast<size_t>(n));
  const size_t split = input.find(kWorkerSeparator);
  try {
    if (split == std::string::npos) throw NumericalError("mesher: the mesh worker got no cache path");
    const std::string_view text(input.data(), split), base(input.data() + split + kWorkerSeparator.size(), input.size() - split - kWorkerSeparator.size());
    const MeshRequest request = parse_mesh_request_text(std::string(text));
    TetMesh mesh = run_gmsh(request, base);
    finish_mesh(mesh);
    // The cache file is how the mesh reaches the caller: unwritable, it is an error.
    if (!write_cached_mesh(std::string(base) + ".bin", std::string(text), mesh))
      throw NumericalError("mesher: cannot write the mesh file " + std::string(base) + ".bin (the cache directory, $CAVSIM_CACHE_DIR, must be writable)");
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
}

}  // namespace cavsim
