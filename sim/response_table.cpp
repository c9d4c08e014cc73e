#include "sim/response_table.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "layouts/errors.hpp"
#include "layouts/layouts.hpp"
#include "sim/parallel_for.hpp"

namespace cavsim {

Vec2 ResponseTable::point_mm(int i, int j) const { return {origin_mm[0] + spacing_mm(0) * i, origin_mm[1] + spacing_mm(1) * j}; }

namespace {
// Off-body points take the nearest on-body value, at every level (the interpolant's stencil
// reaches them).
void fill_off_body(ResponseTable& table) {
  const int nx = table.nx, ny = table.ny, cells = nx * ny, nc = table.cavities;
  if (std::find(table.on_body.begin(), table.on_body.end(), 1) == table.on_body.end())
    throw InputError("response table: no lattice point lies on the touch surface");
  std::vector<double> filled = table.uL_per_N;
  for (int cell = 0; cell < cells; ++cell) {
    if (table.on_body[cell]) continue;
    int best = -1;
    double best_d = 1e300;
    for (int other = 0; other < cells; ++other) {
      if (!table.on_body[other]) continue;
      const double d = std::hypot((cell % nx - other % nx) * table.spacing_mm(0), (cell / nx - other / nx) * table.spacing_mm(1));
      if (d < best_d) best_d = d, best = other;
    }
    for (int level = 0; level < table.levels(); ++level)
      std::copy_n(table.uL_per_N.begin() + (level * cells + best) * nc, nc, filled.begin() + (level * cells + cell) * nc);
    table.stiffness_N_per_mm[cell] = table.stiffness_N_per_mm[best];
  }
  table.uL_per_N = std::move(filled);
}
}  // namespace

ResponseTable build_response_table(const Layout& layout, const TouchCompliance& surface, int nx, int ny) {
  if (nx < 4 || ny < 4) throw InputError("response table: needs at least 4 × 4 lattice points");
  ResponseTable table;
  table.nx = nx;
  table.ny = ny;
  table.cavities = static_cast<int>(layout.cavities.size());
  table.origin_mm = layout.sampling.origin_mm;
  table.size_mm = layout.sampling.size_mm;
  table.youngs_modulus_MPa = layout.material.youngs_modulus_MPa;
  table.uL_per_N.assign(nx * ny * table.cavities, 0.0);
  table.on_body.assign(nx * ny, 0);
  table.stiffness_N_per_mm.assign(nx * ny, 0.0);
  const double radius = layout.indenter.diameter_mm / 2;
  parallel_for(nx * ny, [&](int cell) {
    const Vec2 at = table.point_mm(cell % nx, cell / nx);
    if (!on_touch_surface(layout, at)) return;
    const PunchResponse r = surface.flat_punch(at, radius);
    for (int c = 0; c < table.cavities; ++c) table.uL_per_N[cell * table.cavities + c] = r.volume_change_uL_per_mm[c] / r.force_N_per_mm;
    table.stiffness_N_per_mm[cell] = r.force_N_per_mm;
    table.on_body[cell] = 1;
  });
  fill_off_body(table);
  return table;
}

ResponseTable response_table_from_map(const SensingMap& map, double youngs_modulus_MPa) {
  ResponseTable table;
  table.nx = map.nx;
  table.ny = map.ny;
  table.cavities = static_cast<int>(map.compression_uL_per_N.size());
  table.origin_mm = map.origin_mm;
  table.size_mm = map.size_mm;
  table.youngs_modulus_MPa = youngs_modulus_MPa;
  table.on_body.assign(map.on_body.begin(), map.on_body.end());
  table.stiffness_N_per_mm.assign(map.nx * map.ny, 0.0);
  table.uL_per_N.assign(map.nx * map.ny * table.cavities, 0.0);
  for (int cell = 0; cell < map.nx * map.ny; ++cell)
    for (int c = 0; c < table.cavities; ++c) table.uL_per_N[cell * table.cavities + c] = -map.compression_uL_per_N[c][cell];
  fill_off_body(table);
  return table;
}

ResponseTable scaled_to_modulus(ResponseTable table, double e) {
  const double factor = table.youngs_modulus_MPa / e;
  for (double& v : table.uL_per_N) v *= factor;
  for (double& f : table.forces_N) f /= factor;
  for (double& k : table.stiffness_N_per_mm) k /= factor;
  table.youngs_modulus_MPa = e;
  return table;
}

namespace {
// Catmull–Rom weights and their derivatives for t in [0, 1] over points -1, 0, 1, 2.
void catmull_rom(double t, double w[4], double dw[4]) {
  const double t2 = t * t, t3 = t2 * t;
  w[0] = 0.5 * (-t3 + 2 * t2 - t);
  w[1] = 0.5 * (3 * t3 - 5 * t2 + 2);
  w[2] = 0.5 * (-3 * t3 + 4 * t2 + t);
  w[3] = 0.5 * (t3 - t2);
  dw[0] = 0.5 * (-3 * t2 + 4 * t - 1);
  dw[1] = 0.5 * (9 * t2 - 10 * t);
  dw[2] = 0.5 * (-9 * t2 + 8 * t + 1);
  dw[3] = 0.5 * (3 * t2 - 2 * t);
}
}  // namespace

namespace {
// The 4 × 4 Catmull–Rom stencil at a point: lattice indices and weights (value, d/dx, d/dy).
struct Stencil {
  int i[4], j[4];
  double w[2][4], dw[2][4];
};
Stencil stencil(const ResponseTable& table, const Vec2& at) {
  Stencil s;
  const int n[2] = {table.nx, table.ny};
  for (int k = 0; k < 2; ++k) {
    const double x = std::clamp((at[k] - table.origin_mm[k]) / table.spacing_mm(k), 0.0, n[k] - 1.0);
    const int base = std::min(static_cast<int>(x), n[k] - 2);
    double* w = s.w[k];
    double* dw = s.dw[k];
    catmull_rom(x - base, w, dw);
    int* index = k == 0 ? s.i : s.j;
    for (int a = 0; a < 4; ++a) index[a] = std::clamp(base - 1 + a, 0, n[k] - 1);
    // In an edge cell the point beyond the lattice is the quadratic through the three edge
    // points (p₋₁ = 3p₀ − 3p₁ + p₂), so that the interpolant reproduces quadratics up to the
    // edge. Repeating the edge point instead would bend the slope there: where the lattice
    // edge runs over a cavity, a response's peak sits at the edge (the pad's sampling region).
    const auto fold = [&](int ghost, int p0, int p1, int p2) {
      for (double* v : {w, dw}) {
        v[p0] += 3 * v[ghost], v[p1] -= 3 * v[ghost], v[p2] += v[ghost];
        v[ghost] = 0;
      }
    };
    if (base == 0) fold(0, 1, 2, 3);
    if (base == n[k] - 2) fold(3, 2, 1, 0);
  }
  return s;
}
}  // namespace

namespace {
// The two levels around a force, the weight of the upper one and d(weight)/dF: piecewise
// linear in between, held beyond the last level.
struct LevelBracket {
  int lo = 0, hi = 0;
  double t = 0, dt_dF = 0;
};
LevelBracket bracket(const ResponseTable& table, double force) {
  const std::vector<double>& f = table.forces_N;
  if (f.size() < 2) return {};
  if (force >= f.back()) return {static_cast<int>(f.size()) - 1, static_cast<int>(f.size()) - 1, 0, 0};
  const int hi = std::max(1, static_cast<int>(std::upper_bound(f.begin(), f.end(), force) - f.begin()));
  const double span = f[hi] - f[hi - 1];
  return {hi - 1, hi, std::max(0.0, force - f[hi - 1]) / span, force < f[0] ? 0.0 : 1 / span};
}
}  // namespace

InterpolatedResponse interpolate(const ResponseTable& table, const Vec2& at, double force) {
  const Stencil st = stencil(table, at);
  const LevelBracket level = bracket(table, force);
  const int n = table.cavities;
  InterpolatedResponse out{Eigen::VectorXd::Zero(n), Eigen::VectorXd::Zero(n), Eigen::VectorXd::Zero(n), Eigen::VectorXd::Zero(n)};
  const double hx = table.spacing_mm(0), hy = table.spacing_mm(1);
  // Expressions over the two levels' maps, so that no temporary is allocated per stencil point.
  for (int b = 0; b < 4; ++b)
    for (int a = 0; a < 4; ++a) {
      const auto lo = table.at(st.i[a], st.j[b], level.lo), hi = table.at(st.i[a], st.j[b], level.hi);
      const double w = st.w[0][a] * st.w[1][b], wx = st.dw[0][a] * st.w[1][b] / hx, wy = st.w[0][a] * st.dw[1][b] / hy;
      if (level.lo == level.hi) {  // a linear table, or beyond the last level: one level to read
        out.value.noalias() += w * lo;
        out.d_dx.noalias() += wx * lo;
        out.d_dy.noalias() += wy * lo;
        continue;
      }
      out.value.noalias() += (w * (1 - level.t)) * lo + (w * level.t) * hi;
      out.d_dx.noalias() += (wx * (1 - level.t)) * lo + (wx * level.t) * hi;
      out.d_dy.noalias() += (wy * (1 - level.t)) * lo + (wy * level.t) * hi;
      if (level.dt_dF != 0) out.d_dF.noalias() += (w * level.dt_dF) * (hi - lo);
    }
  return out;
}

void response_at_lattice(const ResponseTable& table, int i, int j, double force, Eigen::Ref<Eigen::VectorXd> out) {
  const LevelBracket level = bracket(table, force);
  out.noalias() = (1 - level.t) * table.at(i, j, level.lo) + level.t * table.at(i, j, level.hi);
}

ResponseTable with_finite_strain_levels(const ResponseTable& linear, const SweepData& sweep, int force_levels, const ResponseTable* sweep_mesh_linear) {
  const ResponseTable& pressed = sweep_mesh_linear ? *sweep_mesh_linear : linear;
  if (linear.load_dependent() || pressed.load_dependent()) throw InputError("finite-strain levels: the table to correct must be a linear one");
  if (pressed.cavities != linear.cavities || pressed.origin_mm != linear.origin_mm || pressed.size_mm != linear.size_mm)
    throw InputError("finite-strain levels: the sweep's mesh has other cavities or another sampling region than the table's");
  if (sweep.protocol.grids.size() != 1 || sweep.protocol.grids[0].nx < 4 || sweep.protocol.grids[0].ny < 4)
    throw InputError("finite-strain levels: the sweep must be one grid of at least 4 x 4 points over the sampling region");
  if (force_levels < 1) throw InputError("finite-strain levels: at least one force level above 0 is needed");
  const int gx = sweep.protocol.grids[0].nx, gy = sweep.protocol.grids[0].ny, nc = linear.cavities, cells = linear.nx * linear.ny;
  const auto reference_of = [nc](const ResponseTable& t) {
    std::vector<double> r(nc, 0.0);
    for (int cell = 0; cell < t.nx * t.ny; ++cell)
      for (int c = 0; c < nc; ++c) r[c] = std::max(r[c], 0.1 * std::abs(t.uL_per_N[cell * nc + c]));
    return r;
  };
  // q is measured against the linear response of the mesh the sweep pressed on (the press's
  // own linear_uL_per_N where the sweep recorded it) and applied to the table's: a bias of
  // the coarser mesh or of its punch constraint common to both responses cancels in q.
  const std::vector<double> reference = reference_of(linear), pressed_reference = reference_of(pressed);
  struct Sample {
    double force_N;
    Eigen::VectorXd q;
  };
  std::vector<std::vector<Sample>> at_position(gx * gy);
  double top = 0;
  for (const SweepPoint& p : sweep.points) {
    if (!(p.force_N > 0) || static_cast<int>(p.volume_change_uL.size()) != nc) continue;
    const int i = static_cast<int>(std::lround(p.normalised[0] * (gx - 1))), j = static_cast<int>(std::lround(p.normalised[1] * (gy - 1)));
    const Eigen::VectorXd s = static_cast<int>(p.linear_uL_per_N.size()) == nc ? Eigen::Map<const Eigen::VectorXd>(p.linear_uL_per_N.data(), nc).eval()
                                                                              : interpolate(pressed, p.at_mm).value;
    Eigen::VectorXd q(nc);
    for (int c = 0; c < nc; ++c) q[c] = (p.volume_change_uL[c] - p.force_N * s[c]) / (p.force_N * (std::abs(s[c]) + pressed_reference[c]));
    at_position[j * gx + i].push_back({p.force_N, q});
    top = std::max(top, p.force_N);
  }
  if (!(top > 0)) throw NumericalError("finite-strain levels: no press of the sweep succeeded");

  // q on the force levels, per grid position: a coarse table whose "cavities" are levels × cavities.
  std::vector<double> forces(force_levels + 1);
  for (int m = 0; m <= force_levels; ++m) forces[m] = 1.5 * top * m / force_levels;
  ResponseTable coarse;
  coarse.nx = gx, coarse.ny = gy, coarse.cavities = (force_levels + 1) * nc;
  coarse.origin_mm = linear.origin_mm, coarse.size_mm = linear.size_mm;
  coarse.uL_per_N.assign(gx * gy * coarse.cavities, 0.0);
  coarse.on_body.assign(gx * gy, 0);
  coarse.stiffness_N_per_mm.assign(gx * gy, 0.0);
  for (int k = 0; k < gx * gy; ++k) {
    std::vector<Sample>& samples = at_position[k];
    if (samples.empty()) continue;
    std::sort(samples.begin(), samples.end(), [](const Sample& a, const Sample& b) { return a.force_N < b.force_N; });
    // Two levels of (almost) the same force would make a zero-length segment.
    samples.erase(std::unique(samples.begin(), samples.end(), [&](const Sample& a, const Sample& b) { return b.force_N - a.force_N <= 1e-9 * top; }), samples.end());
    coarse.on_body[k] = 1;
    const size_t last = samples.size() - 1;
    for (int m = 0; m <= force_levels; ++m) {
      double f = forces[m];
      Eigen::VectorXd q;
      if (f <= samples[0].force_N || last == 0) {
        q = f <= samples[0].force_N ? samples[0].q : samples[last].q;
      } else {
        size_t b = 1;
        while (b < last && samples[b].force_N < f) ++b;
        const Sample &lo = samples[b - 1], &hi = samples[b];
        f = std::min(f, hi.force_N + (hi.force_N - lo.force_N));
        q = lo.q + (f - lo.force_N) / (hi.force_N - lo.force_N) * (hi.q - lo.q);
      }
      std::copy_n(q.data(), nc, coarse.uL_per_N.begin() + k * coarse.cavities + m * nc);
    }
  }
  fill_off_body(coarse);

  ResponseTable out = linear;
  out.forces_N = forces;
  out.uL_per_N.assign(static_cast<size_t>(force_levels + 1) * cells * nc, 0.0);
  for (int cell = 0; cell < cells; ++cell) {
    const Eigen::VectorXd q = interpolate(coarse, linear.point_mm(cell % linear.nx, cell / linear.nx)).value;
    for (int m = 0; m <= force_levels; ++m)
      for (int c = 0; c < nc; ++c) {
        const double s = linear.uL_per_N[cell * nc + c];
        out.uL_per_N[(m * cells + cell) * nc + c] = s + (std::abs(s) + reference[c]) * q[m * nc + c];
      }
  }
  return out;
}

double stiffness_at(const ResponseTable& table, const Vec2& at) {
  const Stencil st = stencil(table, at);
  double k = 0;
  for (int b = 0; b < 4; ++b)
    for (int a = 0; a < 4; ++a) k += st.w[0][a] * st.w[1][b] * table.stiffness_N_per_mm[st.j[b] * table.nx + st.i[a]];
  return k;
}

namespace {
constexpr char kMagic[16] = "cavsim-resp-v3";
template <class T>
void put(std::string& out, const T& v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof v);
}
template <class T>
bool take(const std::string& in, size_t& pos, T& v) {
  if (pos + sizeof v > in.size()) return false;
  std::memcpy(&v, in.data() + pos, sizeof v);
  pos += sizeof v;
  return true;
}
}  // namespace

std::string serialize(const ResponseTable& t) {
  std::string out(kMagic, sizeof kMagic);
  put(out, t.nx), put(out, t.ny), put(out, t.cavities);
  put(out, t.origin_mm), put(out, t.size_mm), put(out, t.youngs_modulus_MPa), put(out, static_cast<int>(t.forces_N.size()));
  out.append(reinterpret_cast<const char*>(t.forces_N.data()), t.forces_N.size() * sizeof(double));
  out.append(reinterpret_cast<const char*>(t.uL_per_N.data()), t.uL_per_N.size() * sizeof(double));
  out.append(reinterpret_cast<const char*>(t.stiffness_N_per_mm.data()), t.stiffness_N_per_mm.size() * sizeof(double));
  out.append(t.on_body.data(), t.on_body.size());
  return out;
}

bool deserialize(const std::string& in, ResponseTable& t) {
  if (in.size() < sizeof kMagic || std::memcmp(in.data(), kMagic, sizeof kMagic) != 0) return false;
  size_t pos = sizeof kMagic;
  if (!take(in, pos, t.nx) || !take(in, pos, t.ny) || !take(in, pos, t.cavities) || !take(in, pos, t.origin_mm) || !take(in, pos, t.size_mm) ||
      !take(in, pos, t.youngs_modulus_MPa))
    return false;
  int levels = 0;
  if (t.nx < 4 || t.ny < 4 || t.cavities < 0 || !take(in, pos, levels) || levels < 0 || in.size() < pos + levels * sizeof(double)) return false;
  t.forces_N.resize(levels);
  std::memcpy(t.forces_N.data(), in.data() + pos, levels * sizeof(double));
  pos += levels * sizeof(double);
  const size_t cells = static_cast<size_t>(t.nx) * t.ny, values = cells * t.cavities * t.levels();
  if (in.size() != pos + (values + cells) * sizeof(double) + cells) return false;
  t.uL_per_N.resize(values);
  std::memcpy(t.uL_per_N.data(), in.data() + pos, values * sizeof(double));
  pos += values * sizeof(double);
  t.stiffness_N_per_mm.resize(cells);
  std::memcpy(t.stiffness_N_per_mm.data(), in.data() + pos, cells * sizeof(double));
  t.on_body.assign(in.begin() + pos + cells * sizeof(double), in.end());
  return true;
}

}  // namespace cavsim
