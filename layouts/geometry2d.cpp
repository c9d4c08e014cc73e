#include "layouts/geometry2d.hpp"

#include <algorithm>
#include <cmath>

#include "layouts/layouts.hpp"
#include "layouts/messages.hpp"

namespace cavsim {
namespace {

constexpr double boundary_tolerance_mm = 1e-9;

template <std::size_t N>
using VecN = std::array<double, N>;

template <std::size_t N>
VecN<N> minus(const VecN<N>& a, const VecN<N>& b) {
  VecN<N> out;
  for (std::size_t i = 0; i < N; ++i) out[i] = a[i] - b[i];
  return out;
}

template <std::size_t N>
double dot(const VecN<N>& a, const VecN<N>& b) {
  double sum = 0;
  for (std::size_t i = 0; i < N; ++i) sum += a[i] * b[i];
  return sum;
}

// Distance from p to a + s (b - a) for the given s.
template <std::size_t N>
double distance_to_point_on(const VecN<N>& p, const VecN<N>& a, const VecN<N>& b, double s) {
  VecN<N> offset;
  for (std::size_t i = 0; i < N; ++i) offset[i] = a[i] + s * (b[i] - a[i]) - p[i];
  return std::sqrt(dot(offset, offset));
}

template <std::size_t N>
double point_segment_distance(const VecN<N>& p, const VecN<N>& a, const VecN<N>& b) {
  const VecN<N> ab = minus(b, a);
  const double length2 = dot(ab, ab);
  const double s = length2 > 0 ? std::clamp(dot(minus(p, a), ab) / length2, 0.0, 1.0) : 0.0;
  return distance_to_point_on(p, a, b, s);
}

}  // namespace

double signed_area_mm2(const std::vector<Vec2>& polygon) {
  double twice_area = 0;
  for (std::size_t i = 0; i < polygon.size(); ++i) {
    const Vec2& p = polygon[i];
    const Vec2& q = polygon[(i + 1) % polygon.size()];
    twice_area += p[0] * q[1] - q[0] * p[1];
  }
  return twice_area / 2;
}

bool point_in_polygon(const std::vector<Vec2>& polygon, const Vec2& p) {
  bool inside = false;
  for (std::size_t i = 0, j = polygon.size() - 1; i < polygon.size(); j = i++) {
    const Vec2& a = polygon[j];
    const Vec2& b = polygon[i];
    // The crossing count alone is ambiguous on the boundary, which counts as inside here.
    if (point_segment_distance<2>(p, a, b) <= boundary_tolerance_mm) return true;
    if ((a[1] > p[1]) != (b[1] > p[1]) && p[0] < a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]))
      inside = !inside;
  }
  return inside;
}

template <std::size_t N>
double segment_distance(const VecN<N>& a0, const VecN<N>& a1, const VecN<N>& b0, const VecN<N>& b1) {
  double best = std::min({point_segment_distance<N>(a0, b0, b1), point_segment_distance<N>(a1, b0, b1),
                          point_segment_distance<N>(b0, a0, a1), point_segment_distance<N>(b1, a0, a1)});
  // The squared distance is a convex quadratic in the two segment parameters (s, t): either
  // its free minimum lies inside the unit square, or the minimum is on the square's border,
  // which is one of the endpoint-to-segment distances above.
  const VecN<N> u = minus(a1, a0), v = minus(b1, b0), w = minus(a0, b0);
  const double uu = dot(u, u), uv = dot(u, v), vv = dot(v, v), uw = dot(u, w), vw = dot(v, w);
  const double det = uu * vv - uv * uv;
  if (det > 1e-12 * uu * vv) {
    const double s = (uv * vw - vv * uw) / det;
    const double t = (uu * vw - uv * uw) / det;
    if (s >= 0 && s <= 1 && t >= 0 && t <= 1) {
      VecN<N> gap;
      for (std::size_t i = 0; i < N; ++i) gap[i] = w[i] + s * u[i] - t * v[i];
      best = std::min(best, std::sqrt(dot(gap, gap)));
    }
  }
  return best;
}

template double segment_distance<2>(const Vec2&, const Vec2&, const Vec2&, const Vec2&);
template double segment_distance<3>(const Vec3&, const Vec3&, const Vec3&, const Vec3&);

std::optional<std::pair<std::size_t, std::size_t>> find_self_intersection(const std::vector<Vec2>& polygon) {
  const std::size_t n = polygon.size();
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = i + 2; j < n; ++j) {
      if (i == 0 && j == n - 1) continue;  // adjacent through the closing vertex
      if (segment_distance<2>(polygon[i], polygon[(i + 1) % n], polygon[j], polygon[(j + 1) % n]) <=
          boundary_tolerance_mm)
        return std::make_pair(i, j);
    }
  return std::nullopt;
}

std::vector<Vec2> sample_closed_catmull_rom(const std::vector<Vec2>& points, int samples_per_span) {
  const std::size_t n = points.size();
  std::vector<Vec2> samples;
  samples.reserve(n * samples_per_span);
  for (std::size_t k = 0; k < n; ++k) {
    const Vec2& p0 = points[(k + n - 1) % n];
    const Vec2& p1 = points[k];
    const Vec2& p2 = points[(k + 1) % n];
    const Vec2& p3 = points[(k + 2) % n];
    for (int step = 0; step < samples_per_span; ++step) {
      const double u = double(step) / samples_per_span;
      Vec2 p;
      for (int c = 0; c < 2; ++c)
        p[c] = 0.5 * (2 * p1[c] + (p2[c] - p0[c]) * u + (2 * p0[c] - 5 * p1[c] + 4 * p2[c] - p3[c]) * u * u +
                      (3 * p1[c] - p0[c] - 3 * p2[c] + p3[c]) * u * u * u);
      samples.push_back(p);
    }
  }
  return samples;
}

std::array<Vec2, 2> bounding_box(const std::vector<Vec2>& points) {
  if (points.empty()) return {};
  std::array<Vec2, 2> box{points.front(), points.front()};
  for (const Vec2& p : points)
    for (int c = 0; c < 2; ++c) {
      box[0][c] = std::min(box[0][c], p[c]);
      box[1][c] = std::max(box[1][c], p[c]);
    }
  return box;
}

Sampling bounding_region(const std::vector<Vec2>& points) {
  const auto box = bounding_box(points);
  return {box[0], {box[1][0] - box[0][0], box[1][1] - box[0][1]}};
}

std::vector<Vec2> outline_polygon(const Body& body) {
  if (body.shape == Body::Shape::box)
    return {{0, 0}, {body.size_mm[0], 0}, {body.size_mm[0], body.size_mm[1]}, {0, body.size_mm[1]}};
  // Validation and inside tests use this sampled uniform Catmull-Rom curve; the mesher
  // gives gmsh the same curve (one cubic Bezier segment per span), so the two differ only
  // by the sampling's chords (a 16th of a span).
  constexpr int samples_per_span = 16;
  std::vector<Vec2> polygon = body.curve == Body::Curve::spline
                                  ? sample_closed_catmull_rom(body.points_mm, samples_per_span)
                                  : body.points_mm;
  if (signed_area_mm2(polygon) < 0) std::reverse(polygon.begin(), polygon.end());
  return polygon;
}

bool on_touch_surface(const Layout& layout, const Vec2& xy_mm) {
  return point_in_polygon(outline_polygon(layout.body), xy_mm);
}

void check_indent_point(const Layout& layout, const Vec2& xy_mm, const std::string& key) {
  if (!on_touch_surface(layout, xy_mm))
    throw InputError(key + ": point (" + format_number(xy_mm[0]) + ", " + format_number(xy_mm[1]) +
                     ") mm is off the touch surface of " + message_source(layout));
}

Vec2 clamped_to_sampling(const Layout& layout, Vec2 xy_mm) {
  const Sampling& s = layout.sampling;
  for (int k = 0; k < 2; ++k) xy_mm[k] = std::clamp(xy_mm[k], s.origin_mm[k], s.origin_mm[k] + s.size_mm[k]);
  return xy_mm;
}

void check_sampled_point(const Layout& layout, const Vec2& xy_mm, const std::string& key) {
  check_indent_point(layout, xy_mm, key);
  const Sampling& s = layout.sampling;
  const Vec2 inside = clamped_to_sampling(layout, xy_mm);
  constexpr double kSlack_mm = 1e-9;
  if (std::abs(inside[0] - xy_mm[0]) > kSlack_mm || std::abs(inside[1] - xy_mm[1]) > kSlack_mm)
    throw InputError(key + ": point (" + format_number(xy_mm[0]) + ", " + format_number(xy_mm[1]) + ") mm is outside the sampling region [" +
                     format_number(s.origin_mm[0]) + ", " + format_number(s.origin_mm[0] + s.size_mm[0]) + "] x [" + format_number(s.origin_mm[1]) + ", " +
                     format_number(s.origin_mm[1] + s.size_mm[1]) + "] mm of " + message_source(layout) + ", where the layout's response is computed");
}

}  // namespace cavsim
