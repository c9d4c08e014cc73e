#include "sim/indentation_sweep.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "layouts/errors.hpp"
#include "layouts/files.hpp"
#include "layouts/layouts.hpp"
#include "layouts/messages.hpp"
#include "mesher/mesher.hpp"
#include "sim/nonlinear_static.hpp"
#include "sim/parallel_for.hpp"
#include "sim/worker_processes.hpp"

namespace cavsim {

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

void report(const SweepSettings& settings, const std::string& line) {
  if (settings.progress) settings.progress(line);
}

}  // namespace

void validate_sweep(const SweepProtocol& protocol, const SweepSettings& settings, const SweepKeys& keys) {
  if (settings.map_nx < 2 || settings.map_ny < 2) throw InputError(keys.map_grid + ": a map needs at least 2x2 points");
  if (!(settings.map_force_N > 0) || !std::isfinite(settings.map_force_N)) throw InputError(keys.map_force + ": must be a finite number > 0 N");
  if (protocol.grids.empty()) throw InputError("sweep: the protocol has no grid");
  for (const SweepGrid& grid : protocol.grids) {
    if (grid.nx < 1 || grid.ny < 1) throw InputError("sweep: a grid needs at least 1 × 1 points");
    if (grid.levels_N.empty()) throw InputError(keys.levels + ": needs at least one force level");
    for (double f : grid.levels_N)
      if (!(f > 0) || !std::isfinite(f)) throw InputError(keys.levels + ": every force level must be a finite number > 0 N");
  }
}

namespace {

// Volume change per unit force (µL/N) at a punch position.
Eigen::VectorXd volume_per_force(const PunchResponse& r) {
  return Eigen::Map<const Eigen::VectorXd>(r.volume_change_uL_per_mm.data(), r.volume_change_uL_per_mm.size()) / r.force_N_per_mm;
}

}  // namespace

SweepProtocol paper_protocol() {
  return {"paper", {{"train", 11, 11, {0.5, 3, 9}}, {"train", 7, 7, {4, 10}}, {"test", 8, 8, {3, 10, 15}}}};
}

Vec2 lattice_point_mm(const Sampling& s, int nx, int ny, int i, int j) {
  const auto along = [](double origin, double size, int n, int k) { return n == 1 ? origin + size / 2 : origin + size * k / (n - 1); };
  return {along(s.origin_mm[0], s.size_mm[0], nx, i), along(s.origin_mm[1], s.size_mm[1], ny, j)};
}

void require_sharp_flat_indenter(const Layout& layout) {
  if (layout.indenter.shape != Indenter::Shape::flat || layout.indenter.edge_radius_mm > 0 || layout.indenter.bonded || layout.indenter.friction > 0)
    throw InputError(layout.source + ": indenter: sweeps, inversions and explorations press a sharp frictionless flat indenter only (shape = \"flat\", no "
                     "edge_radius_mm, contact = \"frictionless\"); `cavsim indent` takes any indenter");
}

TouchCompliance condense_for_sweep(const Layout& layout, const LinearBody& body, const SweepSettings& settings) {
  require_sharp_flat_indenter(layout);
  if (settings.map_nx < 2 || settings.map_ny < 2) throw std::logic_error("condense_for_sweep: a map lattice below 2 x 2 (validate_sweep first)");
  report(settings, "sweep: factorising and condensing the touch surface");
  const Sampling& region = layout.sampling;
  // The maps' lattice reaches one spacing beyond the region (for derivatives at its edge).
  const double map_reach = std::max(region.size_mm[0] / (settings.map_nx - 1), region.size_mm[1] / (settings.map_ny - 1));
  return TouchCompliance(body, touch_nodes_in_region(*body.mesh, region.origin_mm, region.size_mm, layout.indenter.diameter_mm / 2 + map_reach));
}

SweepData run_linear_sweep(const Layout& layout, const TouchCompliance& surface, const SweepProtocol& protocol, const SweepSettings& settings) {
  validate_sweep(protocol, settings);
  const double radius = layout.indenter.diameter_mm / 2;
  const Sampling& region = layout.sampling;
  SweepData data;
  data.protocol = protocol;
  data.seconds.factorize_s = surface.factorization_seconds();
  data.seconds.condense_s = surface.condensation_seconds();
  data.condensed_dofs = static_cast<int>(surface.nodes().size());

  // Unit-depth responses per grid position; every level of a grid scales them.
  const auto points_start = Clock::now();
  for (size_t g = 0; g < protocol.grids.size(); ++g) {
    const SweepGrid& grid = protocol.grids[g];
    std::vector<Vec2> positions;
    for (int j = 0; j < grid.ny; ++j)
      for (int i = 0; i < grid.nx; ++i) {
        const Vec2 at = lattice_point_mm(region, grid.nx, grid.ny, i, j);
        if (on_touch_surface(layout, at)) positions.push_back(at);
      }
    if (positions.empty()) throw InputError("sweep: no point of the " + std::to_string(grid.nx) + "×" + std::to_string(grid.ny) + " grid lies on the touch surface");
    std::vector<PunchResponse> responses(positions.size());
    parallel_for(static_cast<int>(positions.size()), [&](int p) { responses[p] = surface.flat_punch(positions[p], radius); });
    double mean_stiffness = 0;
    for (const PunchResponse& r : responses) mean_stiffness += r.force_N_per_mm / responses.size();
    for (size_t l = 0; l < grid.levels_N.size(); ++l) {
      SweepLevel level{static_cast<int>(g), static_cast<int>(l), grid.levels_N[l], grid.levels_N[l] / mean_stiffness, 0, 1e300, 0, static_cast<int>(responses.size())};
      if (level.depth_mm >= layout.body.top_z_mm())
        throw InputError("sweep: a force level of " + format_number(level.nominal_N) + " N needs a mean depth of " + format_number(level.depth_mm) +
                         " mm, not less than the body's thickness (" + format_number(layout.body.top_z_mm()) + " mm)");
      for (const PunchResponse& r : responses) {
        const IndentResult result = surface.indent(r, {IndentControl::Kind::depth, level.depth_mm}, false);
        SweepPoint point{level.grid, level.level, r.center_mm, {0, 0}, result.depth_mm, result.force_N, result.contact_area_mm2, result.volume_change_uL, {}};
        for (int k = 0; k < 2; ++k) point.normalised[k] = region.size_mm[k] > 0 ? (r.center_mm[k] - region.origin_mm[k]) / region.size_mm[k] : 0.5;
        level.mean_force_N += result.force_N / responses.size();
        level.min_force_N = std::min(level.min_force_N, result.force_N);
        level.max_force_N = std::max(level.max_force_N, result.force_N);
        data.points.push_back(std::move(point));
      }
      data.levels.push_back(level);
    }
    report(settings, "sweep: grid " + std::to_string(g + 1) + "/" + std::to_string(protocol.grids.size()) + " done (" + std::to_string(positions.size()) + " points)");
  }
  data.seconds.points_s = since(points_start);
  if (!settings.maps) return data;

  // Maps: sensitivity from the unit-force response; position derivatives by central
  // differences between lattice neighbours (one-sided where a neighbour is off the body),
  // on a lattice grown by one spacing on every side.
  const auto maps_start = Clock::now();
  SensingMap& map = data.map;
  map.nx = settings.map_nx;
  map.ny = settings.map_ny;
  map.origin_mm = region.origin_mm;
  map.size_mm = region.size_mm;
  const int cells = map.nx * map.ny, n_cav = static_cast<int>(layout.cavities.size());
  const int gx = map.nx + 2, gy = map.ny + 2;
  const double step[2] = {region.size_mm[0] / (map.nx - 1), region.size_mm[1] / (map.ny - 1)};
  std::vector<Eigen::VectorXd> grown(gx * gy);  // volume per force; empty when off the body
  parallel_for(gx * gy, [&](int g) {
    const Vec2 at{region.origin_mm[0] + step[0] * (g % gx - 1), region.origin_mm[1] + step[1] * (g / gx - 1)};
    if (on_touch_surface(layout, at)) grown[g] = volume_per_force(surface.flat_punch(at, radius));
  });
  map.at_mm.resize(cells);
  map.on_body.assign(cells, 0);
  map.identifiable.assign(cells, 0);
  map.compression_uL_per_N.assign(n_cav, std::vector<double>(cells, 0.0));
  map.total_uL_per_N.assign(cells, 0.0);
  map.min_detectable_force_N.assign(cells, 0.0);
  map.position_bound_mm.assign(cells, 0.0);
  map.force_bound_percent.assign(cells, 0.0);
  for (int cell = 0; cell < cells; ++cell) {
    const int i = cell % map.nx, j = cell / map.nx, g = (j + 1) * gx + (i + 1);
    map.at_mm[cell] = lattice_point_mm(region, map.nx, map.ny, i, j);
    const Eigen::VectorXd& s = grown[g];
    if (s.size() == 0) continue;
    map.on_body[cell] = 1;
    for (int c = 0; c < n_cav; ++c) map.compression_uL_per_N[c][cell] = -s[c];
    map.total_uL_per_N[cell] = -s.sum();
    map.min_detectable_force_N[cell] = min_detectable_force_N(std::vector<double>(s.data(), s.data() + s.size()), layout.sensor.detection);
    Eigen::MatrixXd jacobian(n_cav, 3);
    const int neighbour[2] = {1, gx};
    for (int k = 0; k < 2; ++k) {
      const Eigen::VectorXd& lo = grown[g - neighbour[k]].size() ? grown[g - neighbour[k]] : s;
      const Eigen::VectorXd& hi = grown[g + neighbour[k]].size() ? grown[g + neighbour[k]] : s;
      const double span = step[k] * ((grown[g - neighbour[k]].size() ? 1 : 0) + (grown[g + neighbour[k]].size() ? 1 : 0));
      jacobian.col(k) = span > 0 ? Eigen::VectorXd(settings.map_force_N * (hi - lo) / span) : Eigen::VectorXd::Zero(n_cav);
    }
    jacobian.col(2) = s;
    const ErrorBound bound = cramer_rao_bound(jacobian, settings.map_force_N * s, layout.sensor.noise);
    map.identifiable[cell] = bound.identifiable;
    map.position_bound_mm[cell] = bound.position_mm;
    map.force_bound_percent[cell] = 100 * bound.force_N / settings.map_force_N;
  }
  data.seconds.maps_s = since(maps_start);
  report(settings, "sweep: maps done (" + std::to_string(cells) + " points)");
  return data;
}

namespace {

// What one position of a finite-strain sweep produced: a point per level (in the order of
// the position's levels) and the Newton iterations along its path; or, when its press
// failed, the failure.
struct PositionResult {
  int position = 0, newton_iterations = 0, nodes = 0;
  std::vector<SweepPoint> points;
  std::string failure;
};

// Worker messages and cache records: plain bytes of ints and doubles (the workers are forks
// of this program; a cache record is read by the build that wrote it, its key says so).
template <class T>
void put(std::string& out, T value) {
  out.append(reinterpret_cast<const char*>(&value), sizeof value);
}
template <class T>
T take(const std::string& in, size_t& at) {
  T value;
  if (at + sizeof value > in.size()) throw NumericalError("sweep: a worker's message is truncated");
  std::memcpy(&value, in.data() + at, sizeof value);
  at += sizeof value;
  return value;
}
void put_string(std::string& out, const std::string& text) {
  put(out, text.size());
  out += text;
}
std::string take_string(const std::string& in, size_t& at) {
  const size_t size = take<size_t>(in, at);
  if (at + size > in.size()) throw NumericalError("sweep: a record is truncated");
  at += size;
  return in.substr(at - size, size);
}

void put_doubles(std::string& out, const std::vector<double>& values) {
  put(out, static_cast<int>(values.size()));
  for (double v : values) put(out, v);
}
std::vector<double> take_doubles(const std::string& in, size_t& at) {
  const int n = take<int>(in, at);
  if (n < 0 || static_cast<size_t>(n) > (in.size() - at) / sizeof(double)) throw NumericalError("sweep: a record is truncated");
  std::vector<double> values(n);
  for (double& v : values) v = take<double>(in, at);
  return values;
}

void put_points(std::string& out, const std::vector<SweepPoint>& points) {
  put(out, static_cast<int>(points.size()));
  for (const SweepPoint& p : points) {
    put(out, p.grid), put(out, p.level), put(out, p.at_mm[0]), put(out, p.at_mm[1]), put(out, p.normalised[0]), put(out, p.normalised[1]);
    put(out, p.depth_mm), put(out, p.force_N), put(out, p.contact_area_mm2);
    put_doubles(out, p.volume_change_uL);
    put_doubles(out, p.linear_uL_per_N);
  }
}
std::vector<SweepPoint> take_points(const std::string& in, size_t& at) {
  const int n = take<int>(in, at);
  if (n < 0 || static_cast<size_t>(n) > in.size() - at) throw NumericalError("sweep: a record is truncated");
  std::vector<SweepPoint> points(n);
  for (SweepPoint& p : points) {
    p.grid = take<int>(in, at), p.level = take<int>(in, at);
    p.at_mm[0] = take<double>(in, at), p.at_mm[1] = take<double>(in, at), p.normalised[0] = take<double>(in, at), p.normalised[1] = take<double>(in, at);
    p.depth_mm = take<double>(in, at), p.force_N = take<double>(in, at), p.contact_area_mm2 = take<double>(in, at);
    p.volume_change_uL = take_doubles(in, at);
    p.linear_uL_per_N = take_doubles(in, at);
  }
  return points;
}

std::string encode(const PositionResult& r) {
  std::string out;
  put(out, r.position), put(out, r.newton_iterations), put(out, r.nodes);
  put_points(out, r.points);
  return out + r.failure;
}

PositionResult decode(const std::string& in) {
  PositionResult r;
  size_t at = 0;
  r.position = take<int>(in, at), r.newton_iterations = take<int>(in, at), r.nodes = take<int>(in, at);
  r.points = take_points(in, at);
  r.failure = in.substr(at);
  return r;
}

constexpr char kPointsMagic[] = "cavsim-fs-points-v3";

// A journal: a header line naming the sweep (its level depths and positions, to 10 digits
// like the sweep cache key: round-off of the linear solve must not orphan a journal), then
// one record per finished position, a 4-byte length and the position's worker message.
// Reads the records of the journal at `path` if its header is `header`, and leaves the file
// holding exactly the header and those records: a record cut short (the run stopped while
// writing it) is cut off. A file of another sweep (another build's level depths, say) is
// renamed to path.set-aside-N, the first N free, and its name returned in set_aside: it
// may hold hours of presses; the journal then starts afresh.
std::vector<PositionResult> read_journal(const std::string& path, const std::string& header, size_t positions, std::string& set_aside) {
  std::string bytes;
  if (std::ifstream in(path, std::ios::binary); in) bytes.assign(std::istreambuf_iterator<char>(in), {});
  std::vector<PositionResult> records;
  if (bytes.compare(0, header.size(), header) != 0) {
    if (!bytes.empty()) {
      int n = 1;
      while (std::filesystem::exists(path + ".set-aside-" + std::to_string(n))) ++n;
      set_aside = path + ".set-aside-" + std::to_string(n);
      std::filesystem::rename(path, set_aside);
    }
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out << header;
    if (!out.flush()) throw NumericalError("sweep: cannot write the journal " + path);
    return records;
  }
  size_t at = header.size();
  while (at + sizeof(std::uint32_t) <= bytes.size()) {
    std::uint32_t length = 0;
    std::memcpy(&length, bytes.data() + at, sizeof length);
    if (at + sizeof length + length > bytes.size()) break;
    try {
      PositionResult r = decode(bytes.substr(at + sizeof length, length));
      if (r.position < 0 || static_cast<size_t>(r.position) >= positions) break;
      records.push_back(std::move(r));
    } catch (const NumericalError&) {
      break;
    }
    at += sizeof length + length;
  }
  if (at != bytes.size()) std::filesystem::resize_file(path, at);
  return records;
}

void append_to_journal(const std::string& path, const std::string& message) {
  std::ofstream out(path, std::ios::binary | std::ios::app);
  const auto length = static_cast<std::uint32_t>(message.size());
  out.write(reinterpret_cast<const char*>(&length), sizeof length);
  out << message;
  if (!out.flush()) throw NumericalError("sweep: cannot append to the journal " + path);
}

// settings.calibrate_level_depths (see run_nonlinear_sweep): sets levels[l].depth_mm of
// every grid from one force-controlled finite-strain press path. levels_of_grid: level
// indices per grid, by ascending depth. Returns the notes of failed calibrations.
std::vector<std::string> calibrate_level_depths(const Layout& layout, Model model, const SweepData& linear, const std::vector<std::vector<int>>& levels_of_grid,
                                                const SweepSettings& settings, bool use_mesh_cache, std::vector<SweepLevel>& levels) {
  const double radius = layout.indenter.diameter_mm / 2;
  std::vector<std::string> notes;
  for (size_t g = 0; g < levels_of_grid.size(); ++g) {
    const std::vector<int>& order = levels_of_grid[g];
    if (order.empty()) continue;
    const SweepLevel& first = linear.levels[order[0]];
    const SweepPoint* chosen = nullptr;
    for (const SweepPoint& p : linear.points)
      if (p.grid == static_cast<int>(g) && p.level == first.level &&
          (!chosen || std::abs(p.force_N - first.mean_force_N) < std::abs(chosen->force_N - first.mean_force_N)))
        chosen = &p;
    if (!chosen) continue;
    char where[120];
    std::snprintf(where, sizeof where, "sweep: calibrating the level depths of grid %zu by the %s press at (%.3f, %.3f) mm: ", g + 1, model_name(model).c_str(),
                  chosen->at_mm[0], chosen->at_mm[1]);
    std::ostringstream summary;
    summary.precision(4);
    double ratio = 1;  // finite-strain over linear depth at the last calibrated level
    size_t calibrated = 0;
    try {
      const MeshResult meshed = mesh_layout(MeshRequest{layout, {Footprint{chosen->at_mm, radius, 0}}}, use_mesh_cache);
      const NonlinearBody body(meshed.mesh, layout.material, parse_volumetric(layout.mesh.volumetric), model);
      NewtonSettings newton;
      newton.max_total_iterations = settings.newton_budget_per_position;
      PressPath path(body, chosen->at_mm, RigidIndenter::flat(radius), newton);
      for (; calibrated < order.size(); ++calibrated) {
        const int l = order[calibrated];
        // The linear model is proportional: this position's force at level l's linear depth.
        const double linear_force_N = chosen->force_N * linear.levels[l].depth_mm / first.depth_mm;
        const double depth_mm = path.press_to({IndentControl::Kind::force, linear_force_N}).depth_mm;
        const double below_mm = calibrated == 0 ? 0.0 : levels[order[calibrated - 1]].depth_mm;
        if (!std::isfinite(depth_mm) || !(depth_mm > below_mm)) throw NumericalError("the press reached no depth beyond the level below");
        levels[l].depth_mm = depth_mm;
        ratio = levels[l].depth_mm / linear.levels[l].depth_mm;
        summary << ' ' << levels[l].nominal_N << " N: " << linear.levels[l].depth_mm << " -> " << levels[l].depth_mm << " mm;";
      }
    } catch (const std::runtime_error& e) {  // NumericalError, or InputError (no node under the punch)
      std::string why = e.what();
      std::replace(why.begin(), why.end(), '\n', ' ');  // one line per note (the calibration file)
      std::ostringstream note;
      note.precision(4);
      note << where << why << "; levels from " << levels[order[calibrated]].nominal_N << " N up keep the depth ratio " << ratio
           << (calibrated == 0 ? " (the linear depths):" : " of the level below:");
      for (size_t k = calibrated; k < order.size(); ++k) {
        levels[order[k]].depth_mm = ratio * linear.levels[order[k]].depth_mm;
        note << ' ' << levels[order[k]].nominal_N << " N: " << levels[order[k]].depth_mm << " mm;";
      }
      notes.push_back(note.str());
      report(settings, note.str());
    }
    if (calibrated > 0) report(settings, std::string(where) + "depths (linear -> " + model_name(model) + ")" + summary.str());
  }
  return notes;
}

// The calibration file: the sweep's header line (its linear level depths), one line per
// level with its calibrated depth, then one line per note. False (levels untouched) when
// the file is absent, of another sweep or incomplete.
bool read_calibration(const std::string& path, const std::string& sweep_header, std::vector<SweepLevel>& levels, std::vector<std::string>& notes) {
  std::ifstream in(path);
  std::string line;
  if (!std::getline(in, line) || line + '\n' != sweep_header) return false;
  std::vector<double> depths_mm;
  for (size_t l = 0; l < levels.size(); ++l) {
    if (!std::getline(in, line)) return false;
    try {
      depths_mm.push_back(std::stod(line));
    } catch (const std::exception&) {
      return false;
    }
    if (!(depths_mm.back() > 0) || !std::isfinite(depths_mm.back())) return false;
  }
  std::vector<std::string> read_notes;
  while (std::getline(in, line)) read_notes.push_back(line);
  for (size_t l = 0; l < levels.size(); ++l) levels[l].depth_mm = depths_mm[l];
  notes = std::move(read_notes);
  return true;
}

void write_calibration(const std::string& path, const std::string& sweep_header, const std::vector<SweepLevel>& levels, const std::vector<std::string>& notes) {
  std::ostringstream out;
  out.precision(17);
  out << sweep_header;
  for (const SweepLevel& l : levels) out << l.depth_mm << '\n';
  for (const std::string& note : notes) out << note << '\n';
  try {
    write_file_atomically(path, out.str());
  } catch (const InputError&) {  // a cache file, not the user's: a failure of the run, not of its input
    throw NumericalError("sweep: cannot write the level calibration " + path);
  }
}

}  // namespace

SweepData run_nonlinear_sweep(const Layout& layout, Model model, const SweepData& linear, const SweepSettings& settings, bool use_mesh_cache) {
  require_sharp_flat_indenter(layout);
  const double radius = layout.indenter.diameter_mm / 2;
  const Volumetric volumetric = parse_volumetric(layout.mesh.volumetric);
  SweepData data;
  data.protocol = linear.protocol;
  data.map = linear.map;
  data.seconds = linear.seconds;
  data.condensed_dofs = linear.condensed_dofs;
  data.levels = linear.levels;
  for (SweepLevel& level : data.levels) level.mean_force_N = 0, level.min_force_N = 1e300, level.max_force_N = 0, level.points = 0;
  struct Position {
    int grid;
    Vec2 at_mm, normalised;
  };
  std::vector<Position> positions;
  std::vector<std::vector<int>> levels_of_grid(data.protocol.grids.size());
  for (size_t l = 0; l < data.levels.size(); ++l) levels_of_grid[data.levels[l].grid].push_back(static_cast<int>(l));
  for (std::vector<int>& order : levels_of_grid)
    std::sort(order.begin(), order.end(), [&](int a, int b) { return data.levels[a].depth_mm < data.levels[b].depth_mm; });
  for (const SweepPoint& p : linear.points)
    if (p.level == 0) positions.push_back({p.grid, p.at_mm, p.normalised});
  const std::string& journal = settings.journal_path;
  // The first line of a journal: the sweep it belongs to (v3: pressed with the punch's
  // side wall; journals of earlier builds are set aside).
  const auto header_of = [&](const std::vector<SweepLevel>& levels) {
    std::ostringstream header;
    header.precision(10);
    header << "cavsim-fs-journal-v3 " << model_name(model) << (settings.linear_reference ? " linear_reference" : "")
           << (settings.calibrate_level_depths ? " calibrated_levels" : "") << " levels";
    for (const SweepLevel& l : levels) header << ' ' << l.grid << ':' << l.level << ':' << l.depth_mm;
    header << " positions";
    for (const Position& p : positions) header << ' ' << p.grid << ':' << p.at_mm[0] << ',' << p.at_mm[1];
    header << '\n';
    return header.str();
  };
  if (settings.calibrate_level_depths) {
    // A journaled sweep keeps its calibration beside the journal: a resumed run reads it
    // instead of pressing it again (it may cost as much as a position).
    const std::string kept = journal.empty() ? "" : journal + ".levels", sweep = header_of(linear.levels);
    if (kept.empty() || !read_calibration(kept, sweep, data.levels, data.calibration_notes)) {
      data.calibration_notes = calibrate_level_depths(layout, model, linear, levels_of_grid, settings, use_mesh_cache, data.levels);
      if (!kept.empty()) write_calibration(kept, sweep, data.levels, data.calibration_notes);
    } else {
      report(settings, "sweep: level depths read from the calibration " + kept);
      for (const std::string& note : data.calibration_notes) report(settings, note);
    }
  }

  // One position: its own rim-conforming mesh and one press path through its levels.
  const auto press_position = [&](int k) {
    const Position& position = positions[k];
    PositionResult result;
    result.position = k;
    MeshResult meshed;
    try {
      meshed = mesh_layout(MeshRequest{layout, {Footprint{position.at_mm, radius, 0}}}, use_mesh_cache);
    } catch (const NumericalError& e) {
      result.failure = "sweep: meshing position (" + format_number(position.at_mm[0]) + ", " + format_number(position.at_mm[1]) + ") mm: " + e.what();
      return result;
    }
    result.nodes = meshed.mesh.node_count();
    std::vector<double> linear_per_N;
    if (settings.linear_reference) {
      try {
        const LinearBody linear_body = make_linear_body(meshed.mesh, layout.material, volumetric);
        const IndentResult unit = indent_flat_punch(linear_body, position.at_mm, radius, {IndentControl::Kind::depth, 1.0});
        for (double v : unit.volume_change_uL) linear_per_N.push_back(v / unit.force_N);
        for (double v : linear_per_N)
          if (!std::isfinite(v)) throw NumericalError("a volume change per newton is not finite");
      } catch (const std::runtime_error& e) {  // NumericalError or InputError (no node under the punch): this position fails
        result.failure = "sweep: the linear press at (" + format_number(position.at_mm[0]) + ", " + format_number(position.at_mm[1]) + ") mm: " + e.what();
        return result;
      }
    }
    const NonlinearBody body(meshed.mesh, layout.material, volumetric, model);
    NewtonSettings newton;
    newton.max_total_iterations = settings.newton_budget_per_position;
    PressPath path(body, position.at_mm, RigidIndenter::flat(radius), newton);
    for (int l : levels_of_grid[position.grid]) {
      const SweepLevel& level = data.levels[l];
      IndentResult r;
      try {
        r = path.press_to({IndentControl::Kind::depth, level.depth_mm});
      } catch (const NumericalError& e) {
        char where[160];
        std::snprintf(where, sizeof where, "sweep: the %s press at (%.3f, %.3f) mm, level %d of grid %d (%.4g mm): ", model_name(model).c_str(),
                      position.at_mm[0], position.at_mm[1], level.level + 1, level.grid + 1, level.depth_mm);
        result.failure = where + std::string(e.what());
        return result;
      }
      result.newton_iterations = r.newton_iterations;  // a total along the path
      result.points.push_back({level.grid, level.level, position.at_mm, position.normalised, r.depth_mm, r.force_N, r.contact_area_mm2, r.volume_change_uL, linear_per_N});
    }
    return result;
  };

  const auto start = Clock::now();
  std::vector<PositionResult> results(positions.size());
  std::vector<bool> finished(positions.size(), false);
  int done = 0;
  if (!journal.empty()) {
    std::string set_aside;
    for (PositionResult& r : read_journal(journal, header_of(data.levels), positions.size(), set_aside)) {
      // Without keep_going a failure stops the sweep: press that position again, and fail there.
      if (finished[r.position] || (!r.failure.empty() && !settings.keep_going)) continue;
      if (!r.failure.empty()) data.failures.push_back(r.failure);
      finished[r.position] = true;
      results[r.position] = std::move(r);
      ++done;
    }
    data.resumed_positions = done;
    if (!set_aside.empty()) report(settings, "sweep: the journal " + journal + " is of another sweep; kept as " + set_aside);
    if (done > 0) report(settings, "sweep: " + std::to_string(done) + " of " + std::to_string(positions.size()) + " positions read from the journal " + journal);
  }
  std::string failure;
  // Keeps a finished position; false (stop) at the first failure.
  const auto collect = [&](PositionResult r) {
    if (!r.failure.empty() && !settings.keep_going) {
      failure = r.failure;
      return false;
    }
    if (!r.failure.empty()) data.failures.push_back(r.failure);
    if (!journal.empty()) append_to_journal(journal, encode(r));
    ++done;
    // The time to go from this run's own rate (positions read from a journal took none of it).
    const double elapsed_s = since(start), to_go_s = elapsed_s / (done - data.resumed_positions) * (positions.size() - done);
    char timing[96];
    if (done == static_cast<int>(positions.size()))
      std::snprintf(timing, sizeof timing, "%.0f s in all", elapsed_s);
    else if (to_go_s < 120)
      std::snprintf(timing, sizeof timing, "%.0f s so far, about %.0f s to go", elapsed_s, to_go_s);
    else
      std::snprintf(timing, sizeof timing, "%.0f s so far, about %.0f min to go", elapsed_s, to_go_s / 60);
    report(settings, "sweep: " + model_name(model) + " position " + std::to_string(done) + "/" + std::to_string(positions.size()) + " done (" +
                         std::to_string(r.nodes) + " nodes, " + timing + ")" + (r.failure.empty() ? "" : "; left out: " + r.failure));
    results[r.position] = std::move(r);
    return true;
  };
  std::vector<int> to_press;
  for (int k = 0; k < static_cast<int>(positions.size()); ++k)
    if (!finished[k]) to_press.push_back(k);
  const int cores = available_cores();
  const int jobs = std::max(1, std::min<int>(settings.jobs > 0 ? settings.jobs : cores, static_cast<int>(to_press.size())));
  data.jobs = jobs;
  if (jobs <= 1) {
    for (int k : to_press)
      if (!collect(press_position(k))) break;
  } else {
    // A worker reports a position in one message: its points must fit (the levels of the
    // largest grid, every cavity's volume), a failure text is cut to what is left.
    size_t most_levels = 0;
    for (const std::vector<int>& order : levels_of_grid) most_levels = std::max(most_levels, order.size());
    PositionResult largest;
    const std::vector<double> per_cavity(layout.cavities.size(), 0.0);
    largest.points.assign(most_levels, SweepPoint{0, 0, {0, 0}, {0, 0}, 0, 0, 0, per_cavity, settings.linear_reference ? per_cavity : std::vector<double>{}});
    const size_t points_bytes = encode(largest).size();
    if (points_bytes > kMaxWorkerMessageBytes)
      throw InputError("sweep: " + std::to_string(most_levels) + " levels per position with " + std::to_string(layout.cavities.size()) +
                       " cavities do not fit in a worker's message (" + std::to_string(points_bytes) + " of at most " + std::to_string(kMaxWorkerMessageBytes) +
                       " bytes): use fewer levels or --jobs 1");
    const std::string failed = run_items_in_worker_processes(
        static_cast<int>(to_press.size()), jobs, std::max(1, cores / jobs),
        [&](int item, const auto& send) {
          PositionResult r = press_position(to_press[item]);
          if (r.failure.size() > kMaxWorkerMessageBytes - points_bytes) r.failure.resize(kMaxWorkerMessageBytes - points_bytes);
          send(encode(r));
          return r.failure.empty() || settings.keep_going;
        },
        [&](const std::string& message) { return collect(decode(message)); });
    if (failure.empty() && !failed.empty()) failure = "sweep: " + failed + " (see the messages above)";
  }
  if (!failure.empty()) throw NumericalError(failure);
  std::sort(data.failures.begin(), data.failures.end());  // arrival order depends on timing

  std::vector<std::vector<SweepPoint>> by_level(data.levels.size());
  for (const PositionResult& r : results) {
    data.newton_iterations += r.newton_iterations;
    const std::vector<int>& order = levels_of_grid[positions[r.position].grid];
    for (size_t i = 0; i < r.points.size(); ++i) {
      SweepLevel& level = data.levels[order[i]];
      level.mean_force_N += r.points[i].force_N;
      level.min_force_N = std::min(level.min_force_N, r.points[i].force_N);
      level.max_force_N = std::max(level.max_force_N, r.points[i].force_N);
      ++level.points;
      by_level[order[i]].push_back(r.points[i]);
    }
  }
  for (size_t l = 0; l < data.levels.size(); ++l) {
    SweepLevel& level = data.levels[l];
    if (level.points > 0) level.mean_force_N /= level.points;
    data.points.insert(data.points.end(), by_level[l].begin(), by_level[l].end());
  }
  data.seconds.points_s = since(start);
  return data;
}

std::string serialize_finite_strain_points(const SweepData& data) {
  std::string out(kPointsMagic, sizeof kPointsMagic);
  put(out, static_cast<int>(data.levels.size()));
  for (const SweepLevel& l : data.levels) put(out, l.depth_mm), put(out, l.mean_force_N), put(out, l.min_force_N), put(out, l.max_force_N), put(out, l.points);
  put_points(out, data.points);
  for (const std::vector<std::string>* texts : {&data.failures, &data.calibration_notes}) {
    put(out, static_cast<int>(texts->size()));
    for (const std::string& text : *texts) put_string(out, text);
  }
  put(out, data.newton_iterations), put(out, data.jobs), put(out, data.seconds.points_s);
  return out;
}

bool deserialize_finite_strain_points(const std::string& in, SweepData& data) {
  if (in.size() < sizeof kPointsMagic || std::memcmp(in.data(), kPointsMagic, sizeof kPointsMagic) != 0) return false;
  try {
    size_t at = sizeof kPointsMagic;
    if (take<int>(in, at) != static_cast<int>(data.levels.size())) return false;
    SweepData read = data;
    for (SweepLevel& l : read.levels)
      l.depth_mm = take<double>(in, at), l.mean_force_N = take<double>(in, at), l.min_force_N = take<double>(in, at), l.max_force_N = take<double>(in, at),
      l.points = take<int>(in, at);
    read.points = take_points(in, at);
    for (std::vector<std::string>* texts : {&read.failures, &read.calibration_notes}) {
      const int count = take<int>(in, at);
      if (count < 0 || static_cast<size_t>(count) > (in.size() - at) / sizeof(size_t)) return false;  // each text has at least its length
      texts->resize(count);
      for (std::string& text : *texts) text = take_string(in, at);
    }
    read.newton_iterations = take<int>(in, at), read.jobs = take<int>(in, at), read.seconds.points_s = take<double>(in, at);
    if (at != in.size()) return false;
    data = std::move(read);
    return true;
  } catch (const std::exception&) {  // truncated, or a count that is not one
    return false;
  }
}

}  // namespace cavsim
