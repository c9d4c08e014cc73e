// The mesher: geometry of the meshed cavities and surfaces against closed forms, the
// tet10 node convention, and the cache.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>

#include "layouts/geometry2d.hpp"
#include "layouts/layouts.hpp"
#include "mesher/mesher_internal.hpp"
#include "sim/cavity_volume.hpp"
#include "test_support.hpp"

using namespace cavsim;

namespace {
double capsule_volume(const Cavity& c) {
  const Eigen::Vector3d axis = Eigen::Vector3d(c.to_mm[0], c.to_mm[1], c.to_mm[2]) - Eigen::Vector3d(c.from_mm[0], c.from_mm[1], c.from_mm[2]);
  return test::kPi * c.radius_mm * c.radius_mm * (axis.norm() + 4.0 / 3.0 * c.radius_mm);
}
// Σ n dA over a patch: zero for a closed surface.
Eigen::Vector3d area_vector(const TetMesh& mesh, const SurfacePatch& patch) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (int t = 0; t < patch.triangles.cols(); ++t) {
    const Eigen::Vector3d a = mesh.nodes_mm.col(patch.triangles(0, t)), b = mesh.nodes_mm.col(patch.triangles(1, t)),
                          c = mesh.nodes_mm.col(patch.triangles(2, t));
    sum += 0.5 * (b - a).cross(c - a);
  }
  return sum;
}
}  // namespace

TEST_CASE("meshed pad and kidney: cavity volumes, closed walls, surfaces and supports", "[mesher]") {
  const std::string name = GENERATE(std::string("pad"), std::string("kidney"));
  const Layout layout = load_layout(test::source_path("layouts/" + name + ".toml"));
  const TetMesh mesh = test::mesh_of(layout);
  INFO(name << ": " << mesh.node_count() << " nodes");
  REQUIRE(mesh.cavities.size() == layout.cavities.size());
  for (size_t c = 0; c < layout.cavities.size(); ++c) {
    CHECK(mesh.cavities[c].name == layout.cavities[c].name);
    CHECK(cavity_volume_mm3(mesh, mesh.cavities[c]) == Approx(capsule_volume(layout.cavities[c])).epsilon(2e-3));
    CHECK(area_vector(mesh, mesh.cavities[c]).norm() < 1e-9 * capsule_volume(layout.cavities[c]));
  }
  // The touch surface is the whole top face with outward normal +z.
  const Eigen::Vector3d top = area_vector(mesh, mesh.touch_surface);
  double outline_area = 0;
  const std::vector<Vec2> outline = outline_polygon(layout.body);
  for (size_t i = 0; i < outline.size(); ++i) {
    const Vec2& p = outline[i];
    const Vec2& q = outline[(i + 1) % outline.size()];
    outline_area += 0.5 * (p[0] * q[1] - q[0] * p[1]);
  }
  CHECK(top.z() == Approx(outline_area).epsilon(name == "pad" ? 1e-12 : 2e-3));
  CHECK(std::abs(top.x()) + std::abs(top.y()) < 1e-9 * outline_area);

  std::set<int> used(mesh.tets.data(), mesh.tets.data() + mesh.tets.size());
  CHECK(static_cast<int>(used.size()) == mesh.node_count());
  REQUIRE(!mesh.bottom_nodes.empty());
  for (int v : mesh.bottom_nodes) CHECK(std::abs(mesh.nodes_mm(2, v)) < 1e-9);
  CHECK(mesh.quality.inverted_elements == 0);
  // Valid curved elements.
  CHECK(mesh.quality.min_jacobian_ratio > 0);
}

TEST_CASE("tet10 mid-edge nodes follow the documented edge order", "[mesher]") {
  Layout layout = test::block_with_sphere(6, 1, 1.0, 0.45);
  const TetMesh mesh = test::mesh_of(layout);
  double worst = 0;
  for (int t = 0; t < mesh.tet_count(); ++t)
    for (int e = 0; e < 6; ++e) {
      const Eigen::Vector3d mid = 0.5 * (mesh.nodes_mm.col(mesh.tets(kTet10Edges[e][0], t)) + mesh.nodes_mm.col(mesh.tets(kTet10Edges[e][1], t)));
      const double edge = (mesh.nodes_mm.col(mesh.tets(kTet10Edges[e][0], t)) - mesh.nodes_mm.col(mesh.tets(kTet10Edges[e][1], t))).norm();
      worst = std::max(worst, (mesh.nodes_mm.col(mesh.tets(4 + e, t)) - mid).norm() / edge);
    }
  // Straight edges have their node at the midpoint; curved cavity edges bow out a little.
  // A wrong edge table would put nodes half an edge away.
  CHECK(worst < 0.1);
}

TEST_CASE("mesh cache: a repeated request loads the identical mesh without remeshing", "[mesher]") {
  Layout layout = test::block_with_sphere(8, 1, 1.0, 0.45);
  layout.mesh.size_mm = 2.5;  // a request no other test makes, so the first call meshes
  const MeshRequest request{layout, {Footprint{{4, 4}, 2, 0}}};
  const MeshResult fresh = mesh_layout(request, false);
  const MeshResult cached = mesh_layout(request);
  CHECK(cached.from_cache);
  CHECK(cached.cache_key == fresh.cache_key);
  CHECK(cached.mesh.nodes_mm == fresh.mesh.nodes_mm);
  CHECK(cached.mesh.tets == fresh.mesh.tets);
  CHECK(cached.mesh.cavities[0].triangles == fresh.mesh.cavities[0].triangles);
  // Material is not part of the mesh: same key.
  MeshRequest softer = request;
  softer.layout.material.youngs_modulus_MPa *= 0.5;
  CHECK(mesh_cache_key(softer) == fresh.cache_key);
  MeshRequest finer = request;
  finer.layout.mesh.cavity_size_mm *= 0.9;
  CHECK(mesh_cache_key(finer) != fresh.cache_key);
}

TEST_CASE("mesher: after two gmsh crashes a request is meshed at 0.999 x its sizes and cached under its own key", "[mesher]") {
  // A stand-in worker that crashes (SIGABRT, as gmsh's uncaught exceptions do) on its first
  // two runs and hands later ones to the real worker.
  const std::filesystem::path real_worker = std::filesystem::read_symlink("/proc/self/exe").parent_path() / "cavsim-mesh-worker";
  const std::string dir = std::filesystem::temp_directory_path().string() + "/cavsim-mesher-test-" + std::to_string(::getpid());
  std::filesystem::create_directories(dir);
  const std::string counter = dir + "/runs", fake = dir + "/crashing-worker";
  std::ofstream(fake) << "#!/bin/sh\nn=$(/bin/cat " << counter << " 2>/dev/null || echo 0)\necho $((n + 1)) > " << counter
                      << "\n[ \"$n\" -lt 2 ] && kill -ABRT $$\nexec " << real_worker.string() << " \"$@\"\n";
  std::filesystem::permissions(fake, std::filesystem::perms::owner_all);
  const auto runs = [&] {
    int n = 0;
    std::ifstream(counter) >> n;
    return n;
  };
  Layout layout = test::block_with_sphere(8, 1, 1.0, 0.45);
  layout.mesh.size_mm = 2.7;  // a request no other test makes
  const MeshRequest request{layout, {}};
  struct RealWorkerAfterwards {
    std::string path;
    ~RealWorkerAfterwards() { use_mesh_worker(path); }
  } restore{real_worker.string()};
  use_mesh_worker(fake);
  const MeshResult rescued = mesh_layout(request, false);
  CHECK(runs() == 3);
  // The same stand-in, now passing through, meshes the nudged request directly (a worker
  // started through a shell sees another environment than a direct one, and gmsh's mesh
  // follows it: compare like with like).
  MeshRequest nudged = request;
  nudged.layout.mesh = scaled_element_sizes(layout.mesh, 1 - 1e-3);
  const MeshResult expected = mesh_layout(nudged, false);
  CHECK(runs() == 4);
  CHECK(rescued.mesh.nodes_mm == expected.mesh.nodes_mm);
  CHECK(rescued.mesh.tets == expected.mesh.tets);
  const MeshResult again = mesh_layout(request);
  CHECK(again.from_cache);
  CHECK(runs() == 4);
  CHECK(again.mesh.nodes_mm == expected.mesh.nodes_mm);
  // Crashing every time: one error naming all three attempts.
  std::ofstream(counter) << -100;
  layout.mesh.size_mm = 2.8;
  try {
    mesh_layout(MeshRequest{layout, {}}, false);
    FAIL("no error");
  } catch (const NumericalError& e) {
    CHECK(std::string(e.what()).find("a second attempt") != std::string::npos);
    CHECK(std::string(e.what()).find("at 0.999 x the element sizes") != std::string::npos);
  }
  std::filesystem::remove_all(dir);
}

TEST_CASE("size field: fine at cavity walls, touch surface and punch rim, graded in between", "[mesher]") {
  Layout layout = test::block_with_sphere(30, 1, 1.0, 0.45);
  const MeshRequest request{layout, {Footprint{{10, 10}, 3, 0.2}}};
  CHECK(mesh_size_at(request, {15, 16, 15}) == Approx(layout.mesh.cavity_size_mm));           // on the sphere
  CHECK(mesh_size_at(request, {13, 10, 30}) == Approx(0.2));                                  // on the rim
  CHECK(mesh_size_at(request, {25, 25, 30}) == Approx(layout.mesh.surface_size_mm));          // on the top
  CHECK(mesh_size_at(request, {15, 15, 0}) == Approx(layout.mesh.size_mm));                   // far away
  CHECK(mesh_size_at(request, {15, 18, 15}) == Approx(layout.mesh.cavity_size_mm + 0.35 * 2));  // 2 mm off the wall
  // A footprint without a size of its own takes the layout's rim size, else a third of the
  // surface size.
  MeshRequest by_layout{layout, {Footprint{{10, 10}, 3, 0}}};
  CHECK(mesh_size_at(by_layout, {13, 10, 30}) == Approx(layout.mesh.surface_size_mm / 3));
  by_layout.layout.mesh.rim_size_mm = 0.15;
  CHECK(mesh_size_at(by_layout, {13, 10, 30}) == Approx(0.15));
  CHECK(mesh_size_at(by_layout, {10, 14, 30}) == Approx(0.15 + 0.35 * 1));  // 1 mm off the rim
  CHECK(mesh_size_at(MeshRequest{by_layout.layout, request.footprints}, {13, 10, 30}) == Approx(0.2));
  CHECK(mesh_cache_key(by_layout) != mesh_cache_key(MeshRequest{layout, {Footprint{{10, 10}, 3, 0}}}));
}

TEST_CASE("cavity walls far from a press's footprint coarsen to far_cavity_size_factor times cavity_size_mm", "[mesher]") {
  // A 60 x 20 x 4 mm slab with one long capsule along x; the press at x = 5 (radius 2):
  // its walls keep cavity_size_mm out to 2 + 4 mm (one thickness beyond the rim) and
  // reach twice that size 4 mm (one thickness) further out.
  Layout layout = test::block_with_sphere(30, 1, 1.0, 0.45);
  layout.body.size_mm = {60, 20, 4};
  layout.cavities[0].shape = Cavity::Shape::cylinder;
  layout.cavities[0].from_mm = {5, 10, 2};
  layout.cavities[0].to_mm = {55, 10, 2};
  layout.cavities[0].radius_mm = 0.5;
  layout.mesh.cavity_size_mm = 0.2;
  layout.mesh.far_cavity_size_factor = 2;
  const MeshRequest press{layout, {Footprint{{5, 10}, 2, 0}}};
  const auto wall_size = [&](const MeshRequest& request, double x) { return mesh_size_at(request, {x, 10, 2.5}); };  // on the capsule's top
  CHECK(far_cavity_size_scale(press, {5, 10, 2.5}) == 1);
  CHECK(wall_size(press, 10.9) == Approx(0.2));
  CHECK(far_cavity_size_scale(press, {13, 10, 2.5}) == Approx(1.5));  // halfway up the ramp
  CHECK(wall_size(press, 13) == Approx(0.3));
  CHECK(wall_size(press, 40) == Approx(0.4));
  CHECK(wall_size(press, 50) == Approx(0.4));
  // Factor 1, or no footprint (a mesh every press of a sweep shares): uniform walls.
  MeshRequest uniform = press;
  uniform.layout.mesh.far_cavity_size_factor = 1;
  CHECK(wall_size(uniform, 40) == Approx(0.2));
  CHECK(wall_size(MeshRequest{layout, {}}, 40) == Approx(0.2));
  // The factor is part of a press mesh's key, and survives the request's text (the worker's copy).
  CHECK(mesh_cache_key(uniform) != mesh_cache_key(press));
  CHECK(mesh_cache_key(MeshRequest{uniform.layout, {}}) != mesh_cache_key(MeshRequest{layout, {}}));  // keys built on the layout alone
  CHECK(parse_mesh_request_text(mesh_request_text(press)).layout.mesh.far_cavity_size_factor == 2);
  CHECK(parse_mesh_request_text(mesh_request_text(uniform)).layout.mesh.far_cavity_size_factor == 1);
}

TEST_CASE("a footprint's rim is meshed at the layout's rim size", "[mesher]") {
  // The rim circle (radius 3 mm) is imprinted, so its nodes (corners and mid-edge nodes of
  // order 2) lie on it: about 2 · 2π · 3 mm / h of them for an element size h on the rim.
  Layout layout = test::block_with_sphere(16, 1.5, 1.0, 0.45);
  layout.mesh.size_mm = 4;
  layout.mesh.surface_size_mm = 1.5;
  const auto rim_nodes = [](const TetMesh& mesh) {
    int count = 0;
    for (int n = 0; n < mesh.node_count(); ++n) {
      const Eigen::Vector3d p = mesh.nodes_mm.col(n);
      count += std::abs(p[2] - 16) < 1e-9 && std::abs(std::hypot(p[0] - 8, p[1] - 8) - 3) < 1e-6;
    }
    return count;
  };
  for (const double rim_mm : {0.5, 0.25}) {
    layout.mesh.rim_size_mm = rim_mm;
    const int nodes = rim_nodes(test::mesh_of(layout, {Footprint{{8, 8}, 3, 0}}));
    INFO("rim size " << rim_mm << " mm: " << nodes << " nodes on the rim");
    const double expected = 2 * 2 * M_PI * 3 / rim_mm;
    CHECK(nodes > 0.9 * expected);
    CHECK(nodes < 1.15 * expected);
  }
}

TEST_CASE("a spline outline is meshed on the curve it is validated on", "[mesher]") {
  // Four points: the closed Catmull-Rom curve through them bulges 2.5 mm beyond the square
  // (at the middle of each side: (p1 + p2)/2 + (p1 - p0 + p2 - p3)/8), and validation,
  // inside tests and the sampling region all use that curve.
  const Layout layout = parse_layout(R"(name = "rounded"
[body]
shape = "outline"
points_mm = [[0, 0], [20, 0], [20, 20], [0, 20]]
thickness_mm = 8
curve = "spline"
[material]
youngs_modulus_MPa = 0.3
poisson_ratio = 0.45
[[cavity]]
name = "c"
shape = "sphere"
center_mm = [10, 10, 4]
radius_mm = 2
[mesh]
size_mm = 3
order = 1
)", "rounded.toml");
  const TetMesh mesh = test::mesh_of(layout);
  const std::array<Vec2, 2> box = bounding_box(outline_polygon(layout.body));
  CHECK(box[0][0] == Approx(-2.5).margin(1e-12));
  for (int axis = 0; axis < 2; ++axis) {
    CHECK(mesh.nodes_mm.row(axis).minCoeff() == Approx(box[0][axis]).margin(1e-6));
    CHECK(mesh.nodes_mm.row(axis).maxCoeff() == Approx(box[1][axis]).margin(1e-6));
  }
  // No node lies outside the curve by more than the sampled polygon's chord error (a 16th
  // of a span): the meshed body is the checked one, its walls no thinner.
  const std::vector<Vec2> outline = outline_polygon(layout.body);
  double farthest = 0;
  for (int v = 0; v < mesh.node_count(); ++v) {
    const Vec2 p{mesh.nodes_mm(0, v), mesh.nodes_mm(1, v)};
    if (point_in_polygon(outline, p)) continue;
    double nearest = 1e300;
    for (size_t k = 0; k < outline.size(); ++k) nearest = std::min(nearest, segment_distance<2>(p, p, outline[k], outline[(k + 1) % outline.size()]));
    farthest = std::max(farthest, nearest);
  }
  CHECK(farthest < 0.02);
}
