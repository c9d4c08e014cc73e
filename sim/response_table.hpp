#pragma once
// The precomputed response of a layout: the volume change of every cavity per newton of
// punch force, on a lattice over the sampling region, with a smooth interpolant; linear (one
// response per point) or load-dependent (the secant response ΔV/F at a ladder of force
// levels, from a finite-strain sweep). What model-based inversion searches
// (sim/inverse.hpp). Units: mm, N, µL.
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
  // Load-dependent tables: the force levels (N, ascending, the first 0) at which uL_per_N
  // holds the secant response ΔV/F. Empty: a linear table, one level for every force.
  std::vector<double> forces_N;
  // levels × (nx·ny) × cavities, lattice point major within a level: [((level·ny + j)·nx + i)·cavities + c]
  std::vector<double> uL_per_N;
  std::vector<char> on_body;        // nx·ny: the punch centre lies on the touch surface
  std::vector<double> stiffness_N_per_mm;  // nx·ny: linear punch force per mm of depth

  Vec2 point_mm(int i, int j) const;
  double spacing_mm(int axis) const { return size_mm[axis] / ((axis == 0 ? nx : ny) - 1); }
  int levels() const { return forces_N.empty() ? 1 : static_cast<int>(forces_N.size()); }
  bool load_dependent() const { return !forces_N.empty(); }
  Eigen::Map<const Eigen::VectorXd> at(int i, int j, int level = 0) const {
    return {uL_per_N.data() + ((level * ny + j) * nx + i) * cavities, cavities};
  }
};

// Presses the punch (unit force, weak contact) at every lattice point of an nx × ny lattice
// (>= 4 × 4) spanning the sampling region, in parallel.
ResponseTable build_response_table(const Layout& layout, const TouchCompliance& surface, int nx, int ny);

// The same table from a sweep's sensing map (its lattice and per-cavity sensitivities), with
// no further solve; stiffness_N_per_mm is left 0. Throws InputError when no map point is
// on the body.
ResponseTable response_table_from_map(const SensingMap& map, double youngs_modulus_MPa);

// A load-dependent table: `linear` (a linear table) corrected by a finite-strain sweep of one
// grid spanning the sampling region (nx, ny >= 4; pressed by depth at several levels, failed
// presses left out). At each grid position the finite-strain volumes give, per cavity,
// q = (ΔV − F·s)/(F·(|s| + s_ref)) with s the linear response there (the point's
// linear_uL_per_N when the sweep recorded it: the same mesh and punch constraint as the
// finite-strain press; else the linear table's, interpolated) and s_ref a tenth of the
// cavity's largest |s| (relative to s where the cavity responds, an additive correction
// where it barely does). q is resampled in F onto `force_levels` + 1 levels from 0 to 1.5 ×
// the largest force pressed (held below the first level, extrapolated one level spacing
// past a position's last, then held), spread over the fine lattice by the bicubic
// interpolant (positions without a press take their nearest neighbour's), and the table
// holds s + (|s| + s_ref)·q. sweep_mesh_linear (optional): the linear table of the mesh the
// sweep pressed on, when that is another (e.g. coarser) one than `linear`'s; q is then
// measured against it (its s_ref, and its s where the points carry none) and applied to
// `linear`. Throws InputError for an
// unusable sweep or tables of different cavities or sampling regions, NumericalError when
// no press of it succeeded.
ResponseTable with_finite_strain_levels(const ResponseTable& linear, const SweepData& sweep, int force_levels = 24,
                                        const ResponseTable* sweep_mesh_linear = nullptr);

// The same table for another Young's modulus. Linear: the response scales as 1/E. Load-
// dependent (hyperelastic, stresses ∝ E): the press of force F under E is that of F·E₀/E
// under E₀, so the levels' forces scale with E and the responses with 1/E, exactly.
ResponseTable scaled_to_modulus(ResponseTable table, double youngs_modulus_MPa);

// Response (µL/N per cavity) and its x, y (µL/N/mm) and force (µL/N²) derivatives at a point
// inside the lattice: bicubic Catmull–Rom in x and y, C¹ across cells; piecewise linear
// in the force between levels, held beyond the last (d_dF = 0 for a linear table). Lattice
// points off the body carry their nearest on-body neighbour's value, so the interpolant
// stays defined near the outline. The predicted volumes are force_N · value.
struct InterpolatedResponse {
  Eigen::VectorXd value, d_dx, d_dy, d_dF;
};
InterpolatedResponse interpolate(const ResponseTable& table, const Vec2& at_mm, double force_N = 0);
// The response at lattice point (i, j) and a force (the interpolant's value there), into
// `out` (one value per cavity).
void response_at_lattice(const ResponseTable& table, int i, int j, double force_N, Eigen::Ref<Eigen::VectorXd> out);
// Punch stiffness (N/mm) at a point, interpolated the same way.
double stiffness_at(const ResponseTable& table, const Vec2& at_mm);

// Binary form for the response cache (a header guards the format).
std::string serialize(const ResponseTable& table);
// Returns false when `bytes` is not a table of this format.
bool deserialize(const std::string& bytes, ResponseTable& table);

}  // namespace cavsim
