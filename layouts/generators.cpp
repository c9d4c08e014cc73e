#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

#include "layouts/geometry2d.hpp"
#include "layouts/layouts.hpp"
#include "layouts/messages.hpp"

namespace cavsim {
namespace {

constexpr double pi = 3.14159265358979323846;

Cavity capsule(const std::string& name, const Vec2& from, const Vec2& to, double z_mm, double radius_mm) {
  Cavity cavity;
  cavity.name = name;
  cavity.shape = Cavity::Shape::cylinder;
  cavity.from_mm = {from[0], from[1], z_mm};
  cavity.to_mm = {to[0], to[1], z_mm};
  cavity.radius_mm = radius_mm;
  cavity.round_ends = true;
  return cavity;
}

// Moves every vertex of a counter-clockwise polygon by distance_mm along its inward normal
// (the normal of the chord between its neighbours, which smooths the fine samples).
std::vector<Vec2> inward_offset(const std::vector<Vec2>& polygon, double distance_mm) {
  const std::size_t n = polygon.size();
  std::vector<Vec2> offset(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Vec2& prev = polygon[(i + n - 1) % n];
    const Vec2& next = polygon[(i + 1) % n];
    const double tx = next[0] - prev[0], ty = next[1] - prev[1];
    const double length = std::hypot(tx, ty);
    offset[i] = {polygon[i][0] - distance_mm * ty / length, polygon[i][1] + distance_mm * tx / length};
  }
  return offset;
}

// A closed polyline parametrised by arc length from vertex 0.
struct ArcLengthCurve {
  std::vector<Vec2> points;
  std::vector<double> arc_mm;  // arc_mm[i]: length up to vertex i; one extra entry: the total

  explicit ArcLengthCurve(std::vector<Vec2> closed) : points(std::move(closed)), arc_mm{0} {
    for (std::size_t i = 0; i < points.size(); ++i) {
      const Vec2& a = points[i];
      const Vec2& b = points[(i + 1) % points.size()];
      arc_mm.push_back(arc_mm.back() + std::hypot(b[0] - a[0], b[1] - a[1]));
    }
  }
  double total_mm() const { return arc_mm.back(); }
  Vec2 at(double arc) const {
    arc -= total_mm() * std::floor(arc / total_mm());
    std::size_t i = 0;
    while (i + 2 < arc_mm.size() && arc_mm[i + 1] <= arc) ++i;
    const double s = (arc - arc_mm[i]) / (arc_mm[i + 1] - arc_mm[i]);
    const Vec2& a = points[i];
    const Vec2& b = points[(i + 1) % points.size()];
    return {a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])};
  }
};

}  // namespace

void generate_pad(const PadParams& params, Layout& layout) {
  const std::string source = message_source(layout);
  require_positive(source, "generator.array_size_mm", params.array_size_mm);
  require_non_negative(source, "generator.margin_mm", params.margin_mm);
  require_positive(source, "generator.thickness_mm", params.thickness_mm);
  require_positive(source, "generator.cavity_radius_mm", params.cavity_radius_mm);
  require_positive(source, "generator.cavity_depth_mm", params.cavity_depth_mm);
  const double r = params.cavity_radius_mm;
  if (!(params.cavity_length_mm >= 2 * r))
    throw input_error(source, "generator.cavity_length_mm",
                      "must be at least 2 * cavity_radius_mm = " + format_number(2 * r) + " mm, got " +
                          format_number(params.cavity_length_mm));

  const double side = params.array_size_mm + 2 * params.margin_mm;
  layout.body = Body{};
  layout.body.size_mm = {side, side, params.thickness_mm};

  // The array's corners: low (the sampling origin) and high; each capsule is centred on a side.
  const double low = params.margin_mm, high = params.margin_mm + params.array_size_mm;
  const double middle = (low + high) / 2, half_axis = params.cavity_length_mm / 2 - r;
  const double z = params.thickness_mm - params.cavity_depth_mm;
  layout.cavities = {
      capsule("left", {low, middle - half_axis}, {low, middle + half_axis}, z, r),
      capsule("bottom", {middle - half_axis, low}, {middle + half_axis, low}, z, r),
      capsule("right", {high, middle - half_axis}, {high, middle + half_axis}, z, r),
      capsule("top", {middle - half_axis, high}, {middle + half_axis, high}, z, r),
  };
  layout.sampling = {{low, low}, {params.array_size_mm, params.array_size_mm}};
}

void generate_kidney(const KidneyParams& params, Layout& layout) {
  const std::string source = message_source(layout);
  require_positive(source, "generator.length_mm", params.length_mm);
  require_positive(source, "generator.width_mm", params.width_mm);
  require_non_negative(source, "generator.hilum_depth_mm", params.hilum_depth_mm);
  require_positive(source, "generator.thickness_mm", params.thickness_mm);
  require_non_negative(source, "generator.margin_mm", params.margin_mm);
  require_positive(source, "generator.cavity_radius_mm", params.cavity_radius_mm);
  require_positive(source, "generator.cavity_depth_mm", params.cavity_depth_mm);
  require_positive(source, "generator.inset_mm", params.inset_mm);
  require_positive(source, "generator.gap_mm", params.gap_mm);
  if (params.cavity_count < 1)
    throw input_error(source, "generator.cavity_count",
                      "must be at least 1, got " + std::to_string(params.cavity_count));
  if (params.outline_points < 8 || params.outline_points > 2000)
    throw input_error(source, "generator.outline_points",
                      "must be from 8 to 2000, got " + std::to_string(params.outline_points));

  // An ellipse whose upper side is pushed in around its middle (the hilum).
  const auto bean = [&](double t) -> Vec2 {
    const double dent = std::exp(-std::pow(std::cos(t) / 0.45, 2)) * std::pow(std::max(std::sin(t), 0.0), 2);
    return {params.length_mm / 2 * std::cos(t),
            params.width_mm / 2 * std::sin(t) - params.hilum_depth_mm * dent};
  };
  std::vector<Vec2> points;
  for (int k = 0; k < params.outline_points; ++k) points.push_back(bean(2 * pi * k / params.outline_points));
  const Vec2 box_min = bounding_box(points)[0];
  const Vec2 shift{params.margin_mm - box_min[0], params.margin_mm - box_min[1]};
  for (Vec2& p : points) p = {p[0] + shift[0], p[1] + shift[1]};

  layout.body = Body{};
  layout.body.shape = Body::Shape::outline;
  layout.body.points_mm = points;
  layout.body.curve = Body::Curve::spline;
  layout.body.thickness_mm = params.thickness_mm;
  const std::vector<Vec2> outline = outline_polygon(layout.body);
  if (find_self_intersection(outline))
    throw input_error(source, "generator.hilum_depth_mm", "the bean outline intersects itself");

  const ArcLengthCurve inset(inward_offset(outline, params.inset_mm));
  if (find_self_intersection(inset.points) || signed_area_mm2(inset.points) <= 0)
    throw input_error(source, "generator.inset_mm",
                      "the curve at this inset from the outline intersects itself");

  // The arcs start at the left end of the bean (t = pi), so the ends fall into gaps.
  const Vec2 left_end{bean(pi)[0] + shift[0], bean(pi)[1] + shift[1]};
  std::size_t start = 0;
  for (std::size_t i = 0; i < outline.size(); ++i)
    if (std::hypot(outline[i][0] - left_end[0], outline[i][1] - left_end[1]) <
        std::hypot(outline[start][0] - left_end[0], outline[start][1] - left_end[1]))
      start = i;

  const double r = params.cavity_radius_mm;
  const double z = params.thickness_mm - params.cavity_depth_mm;
  const double arc_per_cavity = inset.total_mm() / params.cavity_count;
  layout.cavities.clear();
  for (int k = 0; k < params.cavity_count; ++k) {
    const double arc_start = inset.arc_mm[start] + k * arc_per_cavity;
    const Vec2 tip_a = inset.at(arc_start + params.gap_mm / 2);
    const Vec2 tip_b = inset.at(arc_start + arc_per_cavity - params.gap_mm / 2);
    const double chord = std::hypot(tip_b[0] - tip_a[0], tip_b[1] - tip_a[1]);
    const std::string name = "c" + std::to_string(k + 1);
    if (arc_per_cavity - params.gap_mm < 2 * r || chord < 2 * r)
      throw input_error(source, "generator.cavity_count",
                        "cavity " + name + " would span less than 2 * cavity_radius_mm = " +
                            format_number(2 * r) + " mm tip to tip (use fewer cavities or a smaller gap_mm)");
    // The tips are the caps' outer points; the capsule's axis ends lie r further in.
    const Vec2 step{r * (tip_b[0] - tip_a[0]) / chord, r * (tip_b[1] - tip_a[1]) / chord};
    layout.cavities.push_back(capsule(name, {tip_a[0] + step[0], tip_a[1] + step[1]},
                                      {tip_b[0] - step[0], tip_b[1] - step[1]}, z, r));
  }
  layout.sampling = bounding_region(inset.points);
}

}  // namespace cavsim
