#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <set>

#include "layouts/geometry2d.hpp"
#include "layouts/layouts.hpp"
#include "layouts/messages.hpp"

namespace cavsim {
namespace {

// Floating-point slack so that a wall designed to be exactly min_wall_mm passes.
constexpr double wall_tolerance_mm = 1e-9;

std::string cavity_label(const Layout& layout, std::size_t index) {
  return "cavity[" + std::to_string(index) + "] (" + layout.cavities[index].name + ")";
}

std::string thin_wall(const std::string& to_what, double wall_mm, double min_wall_mm) {
  return "wall to " + to_what + " is " + format_number(wall_mm) +
         " mm, thinner than min_wall_mm = " + format_number(min_wall_mm) + " mm";
}

// One wall of a cavity: a negative thickness means the cavity leaves the body (or meets
// another cavity), a positive one below min_wall_mm is too fragile to cast.
// Returns the wall.
double check_wall(const Layout& layout, std::size_t cavity, double wall_mm, const std::string& to_what,
                  const std::string& when_negative) {
  const std::string source = message_source(layout);
  if (wall_mm < -wall_tolerance_mm) throw input_error(source, cavity_label(layout, cavity), when_negative);
  if (wall_mm < layout.min_wall_mm - wall_tolerance_mm)
    throw input_error(source, cavity_label(layout, cavity), thin_wall(to_what, wall_mm, layout.min_wall_mm));
  return wall_mm;
}

// Returns the validated outline polygon, which the later checks work on.
std::vector<Vec2> validate_body(const Layout& layout) {
  const std::string source = message_source(layout);
  const Body& body = layout.body;
  if (body.shape == Body::Shape::box) {
    for (double size : body.size_mm) require_positive(source, "body.size_mm", size);
    return outline_polygon(body);
  }
  require_positive(source, "body.thickness_mm", body.thickness_mm);
  if (body.points_mm.size() < 3)
    throw input_error(source, "body.points_mm",
                      "needs at least 3 points, got " + std::to_string(body.points_mm.size()));
  // The crossing test compares every pair of edges.
  if (body.points_mm.size() > 10000)
    throw input_error(source, "body.points_mm", "at most 10000 points, got " + std::to_string(body.points_mm.size()));
  for (const Vec2& p : body.points_mm)
    if (!std::isfinite(p[0]) || !std::isfinite(p[1]))
      throw input_error(source, "body.points_mm", "coordinates must be finite");
  const std::vector<Vec2>& points = body.points_mm;
  if (points.front() == points.back())
    throw input_error(source, "body.points_mm", "the last point repeats the first: leave it out (the outline closes itself)");
  for (std::size_t k = 1; k < points.size(); ++k)
    if (points[k] == points[k - 1])
      throw input_error(source, "body.points_mm", "point " + std::to_string(k) + " repeats point " + std::to_string(k - 1));
  const std::vector<Vec2> outline = outline_polygon(body);
  if (const auto crossing = find_self_intersection(outline)) {
    // Where the two edges meet: the point of the first edge nearest the second.
    const Vec2 &a0 = outline[crossing->first], &a1 = outline[(crossing->first + 1) % outline.size()];
    const Vec2 &b0 = outline[crossing->second], &b1 = outline[(crossing->second + 1) % outline.size()];
    Vec2 at = a0;
    double nearest = 1e300;
    for (int step = 0; step <= 1000; ++step) {
      const double t = step / 1000.0;
      const Vec2 p{a0[0] + t * (a1[0] - a0[0]), a0[1] + t * (a1[1] - a0[1])};
      const double d = segment_distance<2>(p, p, b0, b1);
      if (d < nearest) nearest = d, at = p;
    }
    throw input_error(source, "body.points_mm",
                      "the outline intersects itself near (" + format_number(at[0]) + ", " + format_number(at[1]) + ") mm");
  }
  if (std::abs(signed_area_mm2(outline)) <= 0)
    throw input_error(source, "body.points_mm", "the outline encloses no area");
  return outline;
}

void validate_cavity_fields(const Layout& layout) {
  const std::string source = message_source(layout);
  if (layout.cavities.empty()) throw input_error(source, "cavity", "at least one cavity is required");
  std::set<std::string> names;
  for (std::size_t i = 0; i < layout.cavities.size(); ++i) {
    const Cavity& cavity = layout.cavities[i];
    const std::string key = "cavity[" + std::to_string(i) + "]";
    const bool name_ok =
        !cavity.name.empty() && std::all_of(cavity.name.begin(), cavity.name.end(), [](char c) {
          return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-';
        });
    if (!name_ok)
      throw input_error(source, key + ".name", "must match [A-Za-z0-9_-]+, got \"" + cavity.name + "\"");
    // The sweep's maps and files name the sum over the cavities "total".
    if (cavity.name == "total") throw input_error(source, key + ".name", "\"total\" is reserved (the sweep's total sensitivity map)");
    if (!names.insert(cavity.name).second)
      throw input_error(source, key + ".name", "duplicate name \"" + cavity.name + "\"");
    require_positive(source, key + ".radius_mm", cavity.radius_mm);
    for (int c = 0; c < 3; ++c)
      if (!std::isfinite(cavity.from_mm[c]) || !std::isfinite(cavity.to_mm[c]))
        throw input_error(source, key, "coordinates must be finite");
    if (cavity.shape == Cavity::Shape::cylinder && cavity.from_mm == cavity.to_mm)
      throw input_error(source, key, "a cylinder needs from_mm and to_mm to differ");
  }
}

// Every cavity is checked as a capsule around its axis segment. A flat-ended cylinder lies
// inside the capsule of the same axis and radius, so its checks are conservative.
// Checks every wall and returns the thinnest (mm).
double validate_cavity_walls(const Layout& layout, const std::vector<Vec2>& outline) {
  const double top_z = layout.body.top_z_mm();
  double thinnest = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < layout.cavities.size(); ++i) {
    const Cavity& cavity = layout.cavities[i];
    const double r = cavity.radius_mm;
    const double top = std::max(cavity.from_mm[2], cavity.to_mm[2]) + r;
    thinnest = std::min(thinnest, check_wall(layout, i, top_z - top, "the touch surface",
               "breaks the touch surface (top of cavity at z = " + format_number(top) +
                   " mm, surface at z = " + format_number(top_z) + " mm)"));
    thinnest = std::min(thinnest, check_wall(layout, i, std::min(cavity.from_mm[2], cavity.to_mm[2]) - r, "the bottom face",
                                             "not fully inside the body (it reaches below the bottom face z = 0)"));

    const Vec2 from{cavity.from_mm[0], cavity.from_mm[1]}, to{cavity.to_mm[0], cavity.to_mm[1]};
    double side_wall = -r;  // an axis end outside the outline counts as leaving the body
    if (point_in_polygon(outline, from) && point_in_polygon(outline, to)) {
      double distance = std::numeric_limits<double>::infinity();
      for (std::size_t e = 0; e < outline.size(); ++e)
        distance =
            std::min(distance, segment_distance<2>(from, to, outline[e], outline[(e + 1) % outline.size()]));
      side_wall = distance - r;
    }
    thinnest = std::min(thinnest, check_wall(layout, i, side_wall, "the side of the body", "not fully inside the body (it crosses the side)"));

    for (std::size_t j = 0; j < i; ++j) {
      const Cavity& other = layout.cavities[j];
      const double wall =
          segment_distance<3>(cavity.from_mm, cavity.to_mm, other.from_mm, other.to_mm) - r - other.radius_mm;
      thinnest = std::min(thinnest, check_wall(layout, i, wall, cavity_label(layout, j), "overlaps " + cavity_label(layout, j)));
    }
  }
  return thinnest;
}

void validate_settings(const Layout& layout, const std::vector<Vec2>& outline) {
  const std::string source = message_source(layout);
  const MeshSettings& mesh = layout.mesh;
  // The indenter first: the default surface and rim sizes derive from its size.
  if (layout.indenter.shape == Indenter::Shape::sphere) {
    require_positive(source, "indenter.radius_mm", layout.indenter.radius_mm);
  } else {
    require_positive(source, "indenter.diameter_mm", layout.indenter.diameter_mm);
    if (!(layout.indenter.edge_radius_mm >= 0 && layout.indenter.edge_radius_mm < layout.indenter.diameter_mm / 2))
      throw input_error(source, "indenter.edge_radius_mm", "must be >= 0 and smaller than half the diameter");
  }
  require_positive(source, "mesh.size_mm", mesh.size_mm);
  require_positive(source, "mesh.cavity_size_mm", mesh.cavity_size_mm);
  require_positive(source, "mesh.surface_size_mm", mesh.surface_size_mm);
  if (!(mesh.rim_size_mm >= 0 && std::isfinite(mesh.rim_size_mm)))
    throw input_error(source, "mesh.rim_size_mm", "must be > 0, or 0 for a third of surface_size_mm");
  if (!(mesh.far_cavity_size_factor >= 1 && mesh.far_cavity_size_factor <= 4))
    throw input_error(source, "mesh.far_cavity_size_factor", "must lie in [1, 4] (1: every cavity wall at cavity_size_mm)");
  // A size far below the body would ask gmsh for more elements than memory holds.
  const auto body_box = bounding_box(outline);
  const double extent_mm = std::max({body_box[1][0] - body_box[0][0], body_box[1][1] - body_box[0][1], layout.body.top_z_mm()});
  const std::pair<const char*, double> sizes[] = {
      {"mesh.size_mm", mesh.size_mm}, {"mesh.cavity_size_mm", mesh.cavity_size_mm}, {"mesh.surface_size_mm", mesh.surface_size_mm}, {"mesh.rim_size_mm", mesh.rim_size_mm}};
  for (const auto& [key, size] : sizes)
    if (size > 0 && size < 1e-3 * extent_mm)
      throw input_error(source, key, "must be at least a thousandth of the body's largest dimension (" + format_number(1e-3 * extent_mm) + " mm), got " + format_number(size));
  if (mesh.order != 1 && mesh.order != 2)
    throw input_error(source, "mesh.order", "must be 1 or 2, got " + std::to_string(mesh.order));
  if (mesh.volumetric != "mean" && mesh.volumetric != "full")
    throw input_error(source, "mesh.volumetric",
                      "must be \"mean\" or \"full\", got \"" + mesh.volumetric + "\"");
  if (layout.indenter.friction != 0 && !(layout.indenter.friction > 0 && layout.indenter.friction <= 10))
    throw input_error(source, "indenter.friction", "must be a friction coefficient in (0, 10]");

  const Sampling& sampling = layout.sampling;
  for (double size : sampling.size_mm) require_positive(source, "sampling.size_mm", size);
  for (int c = 0; c < 2; ++c)
    if (!(sampling.origin_mm[c] >= body_box[0][c] - wall_tolerance_mm &&
          sampling.origin_mm[c] + sampling.size_mm[c] <= body_box[1][c] + wall_tolerance_mm))
      throw input_error(source, "sampling",
                        "the region must lie within the body's xy bounding box [" +
                            format_number(body_box[0][0]) + ", " + format_number(body_box[1][0]) + "] x [" +
                            format_number(body_box[0][1]) + ", " + format_number(body_box[1][1]) + "] mm");
}

}  // namespace

void validate_layout(const Layout& layout) {
  const std::string source = message_source(layout);
  if (layout.name.empty()) throw input_error(source, "name", "must not be empty");
  require_non_negative(source, "min_wall_mm", layout.min_wall_mm);
  require_positive(source, "material.youngs_modulus_MPa", layout.material.youngs_modulus_MPa);
  // Silicone is 0.01 to 10 MPa; steel 2e5. Beyond 1e6 the numbers are a typo, and near the
  // double range the stiffness overflows.
  if (layout.material.youngs_modulus_MPa > 1e6)
    throw input_error(source, "material.youngs_modulus_MPa", "must be at most 1e6 MPa, got " + format_number(layout.material.youngs_modulus_MPa));
  const double nu = layout.material.poisson_ratio;
  if (!(nu > -1 && nu < 0.5))
    throw input_error(source, "material.poisson_ratio", "must lie in (-1, 0.5), got " + format_number(nu));

  const Sensor& sensor = layout.sensor;
  if (!(sensor.noise.relative >= 0 && sensor.noise.relative < 1))
    throw input_error(source, "sensor.repeatability", "must lie in [0, 1) (a fraction of the reading), got " + format_number(sensor.noise.relative));
  // The floor keeps every reading's weight finite, a zero reading's too.
  require_positive(source, "sensor.noise_floor_uL", sensor.noise.floor_uL);
  require_positive(source, "sensor.contact_threshold_uL_per_s", sensor.detection.threshold_uL_per_s);
  require_positive(source, "sensor.response_time_s", sensor.detection.response_time_s);

  const std::vector<Vec2> outline = validate_body(layout);
  validate_cavity_fields(layout);
  validate_cavity_walls(layout, outline);
  validate_settings(layout, outline);
}

double thinnest_wall_mm(const Layout& layout) { return validate_cavity_walls(layout, validate_body(layout)); }

MeshSettings default_mesh_settings(const Layout& layout, double size_mm) {
  MeshSettings mesh;
  // A third of the height keeps at least three elements through the body; the bounds keep
  // tiny or huge bodies reasonable.
  mesh.size_mm = size_mm > 0 ? size_mm : std::clamp(layout.body.top_z_mm() / 3, 2.0, 4.0);
  mesh.cavity_size_mm = mesh.size_mm;
  // 0.3·r keeps the P2 cavity-pressure error near 1 % (measured on the sphere test).
  for (const Cavity& cavity : layout.cavities)
    mesh.cavity_size_mm = std::min(mesh.cavity_size_mm, 0.3 * cavity.radius_mm);
  const double contact_scale_mm = layout.indenter.shape == Indenter::Shape::sphere ? layout.indenter.radius_mm / 2 : layout.indenter.diameter_mm;
  mesh.surface_size_mm = std::min(contact_scale_mm / 8, mesh.size_mm);
  return mesh;
}

}  // namespace cavsim
