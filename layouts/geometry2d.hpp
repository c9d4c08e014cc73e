#pragma once
// Small geometry kernels for validation and the generators: planar polygons (closed,
// vertices in order, not repeated at the end) and segment distances in 2D and 3D. Units: mm.
#include <array>
#include <cstddef>
#include <optional>
#include <utility>
#include <vector>

#include "layouts/layout.hpp"

namespace cavsim {

// Signed area of a closed polygon in mm²: positive when counter-clockwise.
double signed_area_mm2(const std::vector<Vec2>& polygon);

// True when p lies inside the closed polygon or on its boundary (within 1e-9 mm).
bool point_in_polygon(const std::vector<Vec2>& polygon, const Vec2& p);

// Shortest distance in mm between the segments a0-a1 and b0-b1 (N = 2 or 3; a segment may
// degenerate to a point).
template <std::size_t N>
double segment_distance(const std::array<double, N>& a0, const std::array<double, N>& a1,
                        const std::array<double, N>& b0, const std::array<double, N>& b1);

// Two non-adjacent edges (edge i runs from vertex i to vertex i+1) that touch or cross, or
// nullopt when the closed polygon is simple.
std::optional<std::pair<std::size_t, std::size_t>> find_self_intersection(const std::vector<Vec2>& polygon);

// The closed uniform Catmull-Rom curve through `points`, sampled samples_per_span times per
// span; sample k * samples_per_span is control point k.
std::vector<Vec2> sample_closed_catmull_rom(const std::vector<Vec2>& points, int samples_per_span);

// Axis-aligned bounding box {min corner, max corner} of a point set (zeros when empty).
std::array<Vec2, 2> bounding_box(const std::vector<Vec2>& points);

// The sampling region that is the points' bounding box.
Sampling bounding_region(const std::vector<Vec2>& points);

}  // namespace cavsim
