#pragma once
// The precomputed linear response of a layout: the volume change of every cavity per newton
// of punch force, on a lattice over the sampling region, with a smooth interpolant. What
// model-based inversion searches (sim/inverse.hpp). Units: mm, N, µL.
#include <Eigen/Core>
#include <string>
#include <vector>

#include "layouts/layout.hpp"
#include "sim/indentation_sweep.hpp"
#include "sim/touch_compliance.hpp"

namespace cavsim {

struct ResponseTable {
  int nx = 0, ny = 0, cavities = 0;
  Vec2 origin_mm{0, 0}, size_mm{0, 0};
  double youngs_modulus_MPa = 0;    // of the material computed with: responses scale with 1/E
  std::vector<double> uL_per_N;     // (nx·ny) × cavities, lattice point major: [(j·nx + i)·cavities + c]
  std::vector<char> on_body;        // nx·ny: the punch centre lies on the touch surface
  std::vector<double> stiffness_N_per_mm;  // nx·ny: punch force per mm of depth

  Vec2 point_mm(int i, int j) const;
  double spacing_mm(int axis) const { return size_mm[axis] / ((axis == 0 ? nx : ny) - 1); }
  Eigen::Map<const Eigen::VectorXd> at(int i, int j) const { return {uL_per_N.data() + (j * nx + i) * cavities, cavities}; }
};

// Presses the punch (unit force, weak contact) at every lattice point of an nx × ny lattice
// (>= 4 × 4) spanning the sampling region, in parallel.
ResponseTable build_response_table(const Layout& layout, const TouchCompliance& surface, int nx, int ny);

// The same table from a sweep's sensing map (its lattice and per-cavity sensitivities), with
// no further solve; stiffness_N_per_mm is left 0. Throws InputError when no map point is
// on the body.
ResponseTable response_table_from_map(const SensingMap& map, double youngs_modulus_MPa);

// The same table for another Young's modulus (linear elasticity: the response scales as 1/E).
ResponseTable scaled_to_modulus(ResponseTable table, double youngs_modulus_MPa);

// Response (µL/N per cavity) and its x and y derivatives (µL/N/mm) at a point inside the
// lattice: bicubic Catmull–Rom, C¹ across cells. Lattice points off the body carry their
// nearest on-body neighbour's value, so the interpolant stays defined near the outline.
struct InterpolatedResponse {
  Eigen::VectorXd value, d_dx, d_dy;
};
InterpolatedResponse interpolate(const ResponseTable& table, const Vec2& at_mm);
// Punch stiffness (N/mm) at a point, interpolated the same way.
double stiffness_at(const ResponseTable& table, const Vec2& at_mm);

// Binary form for the response cache (a header guards the format).
std::string serialize(const ResponseTable& table);
// Returns false when `bytes` is not a table of this format.
bool deserialize(const std::string& bytes, ResponseTable& table);

}  // namespace cavsim
