#include <toml++/toml.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <initializer_list>
#include <limits>
#include <optional>
#include <sstream>
#include <string_view>
#include <vector>

#include "layouts/design_space.hpp"
#include "layouts/files.hpp"
#include "layouts/geometry2d.hpp"
#include "layouts/layouts.hpp"
#include "layouts/messages.hpp"

namespace cavsim {
namespace {

struct Section;

// One key's value (possibly absent) with the full key path that names it in messages,
// e.g. "cavity[2].radius_mm". The readers throw InputError on a missing key or wrong type.
struct Field {
  const toml::node* node;  // null when the key is absent
  std::string key;
  const std::string& source;

  bool present() const { return node != nullptr; }
  [[noreturn]] void fail(const std::string& reason) const { throw input_error(source, key, reason); }
  const toml::node& get() const {
    if (!node) fail("missing required key");
    return *node;
  }
  Field element(std::size_t index, const toml::array& array) const {
    return {array.get(index), key + "[" + std::to_string(index) + "]", source};
  }

  double number() const {
    const toml::node& value = get();
    double result = 0;
    if (const auto* integer = value.as_integer())
      result = double(integer->get());
    else if (const auto* floating = value.as_floating_point())
      result = floating->get();
    else
      fail("expected a number");
    if (!std::isfinite(result)) fail("expected a finite number");
    return result;
  }
  double number_or(double fallback) const { return present() ? number() : fallback; }

  template <std::size_t N>
  std::array<double, N> numbers() const {
    const toml::array* array = get().as_array();
    if (!array || array->size() != N) fail("expected an array of " + std::to_string(N) + " numbers");
    std::array<double, N> result;
    for (std::size_t i = 0; i < N; ++i) result[i] = element(i, *array).number();
    return result;
  }

  int integer() const {
    const auto* value = get().as_integer();
    if (!value) fail("expected an integer");
    if (value->get() < std::numeric_limits<int>::min() || value->get() > std::numeric_limits<int>::max())
      fail("integer out of range");
    return int(value->get());
  }
  int integer_or(int fallback) const { return present() ? integer() : fallback; }

  std::string string() const {
    const auto* value = get().as_string();
    if (!value) fail("expected a string");
    return value->get();
  }
  std::string string_or(const std::string& fallback) const { return present() ? string() : fallback; }

  // A string that must be one of `options`.
  std::string choice(std::initializer_list<std::string_view> options) const {
    const std::string value = string();
    std::string listed;
    for (std::string_view option : options) {
      if (value == option) return value;
      listed += (listed.empty() ? "\"" : ", \"") + std::string(option) + "\"";
    }
    fail("must be one of " + listed + ", got \"" + value + "\"");
  }
  std::string choice_or(std::initializer_list<std::string_view> options, const std::string& fallback) const {
    return present() ? choice(options) : fallback;
  }

  const toml::array& array(const std::string& expected) const {
    const toml::array* value = get().as_array();
    if (!value) fail("expected " + expected);
    return *value;
  }
  Section table() const;
};

// One TOML table; `path` is its key path ("" at the top level).
struct Section {
  const toml::table& table;
  std::string path;
  const std::string& source;

  Field operator[](std::string_view key) const {
    return {table.get(key), path.empty() ? std::string(key) : path + "." + std::string(key), source};
  }
  // Misspelt keys would otherwise be silently replaced by defaults.
  void allow_only(const std::vector<std::string_view>& allowed) const {
    for (const auto& [key, value] : table)
      if (std::find(allowed.begin(), allowed.end(), key.str()) == allowed.end())
        (*this)[key.str()].fail("unknown key");
  }
};

Section Field::table() const {
  const toml::table* value = get().as_table();
  if (!value) fail("expected a table");
  return {*value, key, source};
}

struct NumberParam {
  std::string_view key;
  double* value;
};
struct IntegerParam {
  std::string_view key;
  int* value;
};

// Reads generator parameters named exactly like the struct fields; absent ones keep their defaults.
void read_params(const Section& generator, std::initializer_list<NumberParam> numbers,
                 std::initializer_list<IntegerParam> integers) {
  std::vector<std::string_view> allowed{"type"};
  for (const NumberParam& param : numbers) allowed.push_back(param.key);
  for (const IntegerParam& param : integers) allowed.push_back(param.key);
  generator.allow_only(allowed);
  for (const NumberParam& param : numbers) *param.value = generator[param.key].number_or(*param.value);
  for (const IntegerParam& param : integers) *param.value = generator[param.key].integer_or(*param.value);
}

void apply_generator(const Section& generator, Layout& layout) {
  if (generator["type"].choice({"pad", "kidney"}) == "pad") {
    PadParams p;
    read_params(generator,
                {{"array_size_mm", &p.array_size_mm},
                 {"margin_mm", &p.margin_mm},
                 {"thickness_mm", &p.thickness_mm},
                 {"cavity_radius_mm", &p.cavity_radius_mm},
                 {"cavity_depth_mm", &p.cavity_depth_mm},
                 {"cavity_length_mm", &p.cavity_length_mm}},
                {});
    generate_pad(p, layout);
  } else {
    KidneyParams p;
    read_params(generator,
                {{"length_mm", &p.length_mm},
                 {"width_mm", &p.width_mm},
                 {"hilum_depth_mm", &p.hilum_depth_mm},
                 {"thickness_mm", &p.thickness_mm},
                 {"margin_mm", &p.margin_mm},
                 {"cavity_radius_mm", &p.cavity_radius_mm},
                 {"cavity_depth_mm", &p.cavity_depth_mm},
                 {"inset_mm", &p.inset_mm},
                 {"gap_mm", &p.gap_mm}},
                {{"cavity_count", &p.cavity_count}, {"outline_points", &p.outline_points}});
    generate_kidney(p, layout);
  }
}

Body read_body(const Section& section) {
  Body body;
  if (section["shape"].choice({"box", "outline"}) == "box") {
    section.allow_only({"shape", "size_mm"});
    body.size_mm = section["size_mm"].numbers<3>();
    return body;
  }
  section.allow_only({"shape", "points_mm", "curve", "thickness_mm"});
  body.shape = Body::Shape::outline;
  const Field points = section["points_mm"];
  const toml::array& list = points.array("an array of [x, y] points");
  for (std::size_t i = 0; i < list.size(); ++i)
    body.points_mm.push_back(points.element(i, list).numbers<2>());
  if (signed_area_mm2(body.points_mm) < 0) std::reverse(body.points_mm.begin(), body.points_mm.end());
  body.curve = section["curve"].choice_or({"polygon", "spline"}, "polygon") == "spline"
                   ? Body::Curve::spline
                   : Body::Curve::polygon;
  body.thickness_mm = section["thickness_mm"].number();
  return body;
}

std::vector<Cavity> read_cavities(const Field& field) {
  const toml::array& list = field.array("an array of tables ([[cavity]])");
  std::vector<Cavity> cavities;
  for (std::size_t i = 0; i < list.size(); ++i) {
    const Section section = field.element(i, list).table();
    Cavity cavity;
    if (section["shape"].choice({"sphere", "cylinder"}) == "sphere") {
      section.allow_only({"name", "shape", "center_mm", "radius_mm"});
      cavity.from_mm = cavity.to_mm = section["center_mm"].numbers<3>();
    } else {
      section.allow_only({"name", "shape", "from_mm", "to_mm", "radius_mm", "ends"});
      cavity.shape = Cavity::Shape::cylinder;
      cavity.from_mm = section["from_mm"].numbers<3>();
      cavity.to_mm = section["to_mm"].numbers<3>();
      cavity.round_ends = section["ends"].choice_or({"round", "flat"}, "round") == "round";
    }
    cavity.name = section["name"].string();
    cavity.radius_mm = section["radius_mm"].number();
    cavities.push_back(cavity);
  }
  return cavities;
}

// Keys the file leaves out take the geometry-derived defaults, those of the cavity and
// surface sizes for the far-field size the file gives.
MeshSettings read_mesh(const Field& field, const Layout& layout) {
  if (!field.present()) return default_mesh_settings(layout);
  const Section section = field.table();
  section.allow_only({"size_mm", "cavity_size_mm", "surface_size_mm", "rim_size_mm", "far_cavity_size_factor", "order", "volumetric"});
  const MeshSettings defaults = default_mesh_settings(layout, section["size_mm"].number_or(0.0));
  MeshSettings mesh;
  mesh.size_mm = section["size_mm"].number_or(defaults.size_mm);
  mesh.cavity_size_mm = section["cavity_size_mm"].number_or(defaults.cavity_size_mm);
  mesh.surface_size_mm = section["surface_size_mm"].number_or(defaults.surface_size_mm);
  if (section["rim_size_mm"].present()) {
    mesh.rim_size_mm = section["rim_size_mm"].number();
    if (!(mesh.rim_size_mm > 0)) section["rim_size_mm"].fail("must be > 0 (leave it out for a third of surface_size_mm)");
  }
  mesh.far_cavity_size_factor = section["far_cavity_size_factor"].number_or(defaults.far_cavity_size_factor);
  mesh.order = section["order"].integer_or(defaults.order);
  mesh.volumetric = section["volumetric"].string_or(defaults.volumetric);
  return mesh;
}

}  // namespace

Layout parse_layout(const std::string& toml_text, const std::string& source) {
  toml::table root;
  try {
    root = toml::parse(toml_text, source);
  } catch (const toml::parse_error& error) {
    throw InputError(source + ": line " + std::to_string(error.source().begin.line) + ": " +
                     std::string(error.description()));
  }
  const Section top{root, "", source};
  top.allow_only(
      {"name", "min_wall_mm", "generator", "body", "material", "cavity", "indenter", "mesh", "sampling", "sensor"});

  Layout layout;
  layout.source = source;
  layout.name = top["name"].string();
  layout.min_wall_mm = top["min_wall_mm"].number_or(layout.min_wall_mm);
  if (top["generator"].present()) {
    for (std::string_view built : {"body", "cavity"})
      if (top[built].present()) top[built].fail("not allowed together with [generator], which builds it");
    apply_generator(top["generator"].table(), layout);
  } else {
    layout.body = read_body(top["body"].table());
    if (!top["cavity"].present())
      top["cavity"].fail("missing required key (give [[cavity]] tables or a [generator])");
    layout.cavities = read_cavities(top["cavity"]);
    layout.sampling = bounding_region(outline_polygon(layout.body));
  }

  const Section material = top["material"].table();
  material.allow_only({"youngs_modulus_MPa", "poisson_ratio"});
  layout.material.youngs_modulus_MPa = material["youngs_modulus_MPa"].number();
  layout.material.poisson_ratio = material["poisson_ratio"].number();

  if (top["indenter"].present()) {
    const Section indenter = top["indenter"].table();
    indenter.allow_only({"shape", "diameter_mm", "edge_radius_mm", "radius_mm", "contact", "friction"});
    const std::string contact = indenter["contact"].choice_or({"frictionless", "bonded", "coulomb"}, "frictionless");
    layout.indenter.bonded = contact == "bonded";
    if (contact == "coulomb") {
      layout.indenter.friction = indenter["friction"].number();
      if (!(layout.indenter.friction > 0)) indenter["friction"].fail("must be a friction coefficient in (0, 10]");
    } else if (indenter["friction"].present()) {
      indenter["friction"].fail("a friction coefficient needs contact = \"coulomb\"");
    }
    if (indenter["shape"].choice_or({"flat", "sphere"}, "flat") == "sphere") {
      layout.indenter.shape = Indenter::Shape::sphere;
      if (indenter["diameter_mm"].present()) indenter["diameter_mm"].fail("a sphere has radius_mm, not diameter_mm");
      if (indenter["edge_radius_mm"].present()) indenter["edge_radius_mm"].fail("only a flat indenter has an edge radius");
      layout.indenter.radius_mm = indenter["radius_mm"].number();
    } else {
      if (indenter["radius_mm"].present()) indenter["radius_mm"].fail("a flat indenter has diameter_mm (and edge_radius_mm), not radius_mm");
      layout.indenter.diameter_mm = indenter["diameter_mm"].number_or(layout.indenter.diameter_mm);
      layout.indenter.edge_radius_mm = indenter["edge_radius_mm"].number_or(0.0);
    }
  }
  // An explicit [sampling] also overrides the region a generator sets.
  if (top["sampling"].present()) {
    const Section sampling = top["sampling"].table();
    sampling.allow_only({"origin_mm", "size_mm"});
    layout.sampling = {sampling["origin_mm"].numbers<2>(), sampling["size_mm"].numbers<2>()};
  }
  if (top["sensor"].present()) {
    const Section sensor = top["sensor"].table();
    sensor.allow_only({"repeatability", "noise_floor_uL", "contact_threshold_uL_per_s", "response_time_s"});
    Sensor& read = layout.sensor;
    read.noise.relative = sensor["repeatability"].number_or(read.noise.relative);
    read.noise.floor_uL = sensor["noise_floor_uL"].number_or(read.noise.floor_uL);
    read.detection.threshold_uL_per_s = sensor["contact_threshold_uL_per_s"].number_or(read.detection.threshold_uL_per_s);
    read.detection.response_time_s = sensor["response_time_s"].number_or(read.detection.response_time_s);
  }
  layout.mesh = read_mesh(top["mesh"], layout);
  validate_layout(layout);
  return layout;
}

Layout load_layout(const std::string& path) { return parse_layout(read_file_text(path), path); }

DesignSpace load_design_space(const std::string& path) {
  const std::string text = read_file_text(path);
  toml::table root;
  try {
    root = toml::parse(text, path);
  } catch (const toml::parse_error& error) {
    throw InputError(path + ": line " + std::to_string(error.source().begin.line) + ": " + std::string(error.description()));
  }
  const Section top{root, "", path};
  top.allow_only({"name", "base", "parameter", "sampling", "sweep", "objective", "refine"});
  DesignSpace space;
  space.source = path;
  space.name = top["name"].string();
  space.base_path = (std::filesystem::path(path).parent_path() / top["base"].string()).lexically_normal().string();
  const toml::array& parameters = top["parameter"].array("an array of [[parameter]] tables");
  for (std::size_t i = 0; i < parameters.size(); ++i) {
    const Section p = top["parameter"].element(i, parameters).table();
    p.allow_only({"key", "values", "range", "steps"});
    DesignParameter parameter;
    parameter.key = p["key"].string();
    if (parameter.key.rfind("generator.", 0) != 0 && parameter.key.rfind("material.", 0) != 0 && parameter.key.rfind("sensor.", 0) != 0)
      p["key"].fail("must name a generator, material or sensor key, e.g. \"generator.cavity_radius_mm\"");
    if (p["values"].present() == p["range"].present()) p["key"].fail("give exactly one of values = [...] and range = [low, high]");
    if (p["values"].present()) {
      const toml::array& values = p["values"].array("an array of numbers");
      for (std::size_t k = 0; k < values.size(); ++k) parameter.values.push_back(p["values"].element(k, values).number());
      if (parameter.values.empty()) p["values"].fail("needs at least one value");
      parameter.low = *std::min_element(parameter.values.begin(), parameter.values.end());
      parameter.high = *std::max_element(parameter.values.begin(), parameter.values.end());
    } else {
      const auto range = p["range"].numbers<2>();
      if (!(range[0] < range[1])) p["range"].fail("expected [low, high] with low < high");
      parameter.low = range[0];
      parameter.high = range[1];
      parameter.continuous = true;
      const int steps = p["steps"].integer_or(3);
      if (steps < 2 || steps > 1000) p["steps"].fail("expected an integer from 2 to 1000");
      for (int k = 0; k < steps; ++k) parameter.values.push_back(range[0] + (range[1] - range[0]) * k / (steps - 1));
    }
    space.parameters.push_back(parameter);
  }
  if (space.parameters.empty()) top["parameter"].fail("needs at least one [[parameter]]");
  if (top["sampling"].present()) {
    const Section sampling = top["sampling"].table();
    sampling.allow_only({"method", "count", "seed"});
    space.sampling = sampling["method"].choice_or({"grid", "lhs", "list"}, "grid");
    space.count = sampling["count"].integer_or(0);
    space.seed = static_cast<unsigned>(sampling["seed"].integer_or(1));
    if (space.sampling == "lhs" && (space.count < 1 || space.count > 100000)) sampling["count"].fail("lhs needs a count from 1 to 100000");
    if (space.sampling == "list")
      for (const DesignParameter& p : space.parameters)
        if (p.values.size() != space.parameters.front().values.size())
          sampling["method"].fail("list needs the same number of values for every parameter");
  }
  if (top["sweep"].present()) {
    const Section sweep = top["sweep"].table();
    sweep.allow_only({"grid", "levels_N", "map_grid"});
    space.sweep_grid = sweep["grid"].string_or(space.sweep_grid);
    space.map_grid = sweep["map_grid"].string_or(space.map_grid);
    if (sweep["levels_N"].present()) {
      space.levels_N.clear();
      const toml::array& levels = sweep["levels_N"].array("an array of forces in N");
      for (std::size_t k = 0; k < levels.size(); ++k) space.levels_N.push_back(sweep["levels_N"].element(k, levels).number());
    }
  }
  const toml::array& objectives = top["objective"].array("an array of [[objective]] tables");
  for (std::size_t i = 0; i < objectives.size(); ++i) {
    const Section o = top["objective"].element(i, objectives).table();
    o.allow_only({"metric", "direction"});
    space.objectives.push_back({o["metric"].string(), o["direction"].choice({"minimize", "maximize"}) == "minimize"});
  }
  if (space.objectives.empty()) top["objective"].fail("needs at least one [[objective]]");
  if (top["refine"].present()) {
    const Section refine = top["refine"].table();
    refine.allow_only({"evaluations"});
    space.refine_evaluations = refine["evaluations"].integer_or(0);
    if (space.refine_evaluations < 0) refine["evaluations"].fail("expected an integer >= 0");
    if (space.refine_evaluations > 0 && std::none_of(space.parameters.begin(), space.parameters.end(), [](const DesignParameter& p) { return p.continuous; }))
      refine["evaluations"].fail("refinement needs at least one parameter given as a range");
  }
  space.digest = hex_digest(text + "\n" + read_file_text(space.base_path));
  // The base must load, and every parameter must name a key the base can take: some design
  // of the space must be a valid layout. A design that breaks a layout rule is the
  // exploration's to record as infeasible, so the first valid one is enough; when none is,
  // the first design's error says why.
  std::optional<InputError> first_error;
  for (const std::vector<double>& values : sample_designs(space)) {
    try {
      design_layout(space, values);
      return space;
    } catch (const InputError& error) {
      if (!first_error) first_error = error;
    }
  }
  throw InputError(space.source + ": no design of the space is a valid layout; the first: " + first_error->what());
}

std::vector<std::vector<double>> sample_designs(const DesignSpace& space) {
  const size_t n = space.parameters.size();
  std::vector<std::vector<double>> designs;
  if (space.sampling == "list") {
    for (size_t k = 0; k < space.parameters.front().values.size(); ++k) {
      std::vector<double> d;
      for (const DesignParameter& p : space.parameters) d.push_back(p.values[k]);
      designs.push_back(d);
    }
  } else if (space.sampling == "lhs") {
    // Latin hypercube: every parameter's range cut into `count` strata, one draw in each,
    // strata shuffled independently per parameter; one seed for all.
    std::mt19937 random(space.seed);
    std::uniform_real_distribution<double> unit(0, 1);
    std::vector<std::vector<double>> columns(n);
    for (size_t j = 0; j < n; ++j) {
      std::vector<int> strata(space.count);
      for (int k = 0; k < space.count; ++k) strata[k] = k;
      std::shuffle(strata.begin(), strata.end(), random);
      for (int k = 0; k < space.count; ++k)
        columns[j].push_back(space.parameters[j].low + (space.parameters[j].high - space.parameters[j].low) * (strata[k] + unit(random)) / space.count);
    }
    for (int k = 0; k < space.count; ++k) {
      std::vector<double> d;
      for (size_t j = 0; j < n; ++j) d.push_back(columns[j][k]);
      designs.push_back(d);
    }
  } else {
    std::vector<size_t> index(n, 0);
    while (true) {
      std::vector<double> d;
      for (size_t j = 0; j < n; ++j) d.push_back(space.parameters[j].values[index[j]]);
      designs.push_back(d);
      size_t j = 0;
      while (j < n && ++index[j] == space.parameters[j].values.size()) index[j++] = 0;
      if (j == n) break;
    }
  }
  return designs;
}

Layout design_layout(const DesignSpace& space, const std::vector<double>& values) {
  toml::table base;
  try {
    base = toml::parse(read_file_text(space.base_path), space.base_path);
  } catch (const toml::parse_error& error) {
    throw InputError(space.base_path + ": line " + std::to_string(error.source().begin.line) + ": " + std::string(error.description()));
  }
  std::ostringstream label;
  for (size_t j = 0; j < space.parameters.size(); ++j) {
    const std::string& key = space.parameters[j].key;
    const size_t dot = key.find('.');
    // [sensor] is optional: a base without one reads with the defaults, which a parameter
    // then overrides.
    if (key.substr(0, dot) == "sensor" && !base.contains("sensor")) base.insert("sensor", toml::table{});
    toml::table* section = base[key.substr(0, dot)].as_table();
    if (!section) throw InputError(space.source + ": parameter " + key + ": the base layout " + space.base_path + " has no [" + key.substr(0, dot) + "] table");
    // An integral value is written as an integer where the base has one (a cavity count,
    // which must stay an integer; a number key accepts either). A fractional value on an
    // integer key then fails as the layout's own "expected an integer".
    const toml::node* current = section->get(key.substr(dot + 1));
    if (current && current->is_integer() && values[j] == std::round(values[j]))
      section->insert_or_assign(key.substr(dot + 1), static_cast<std::int64_t>(std::llround(values[j])));
    else
      section->insert_or_assign(key.substr(dot + 1), values[j]);
    label << (j ? ", " : "") << key << " = " << values[j];
  }
  std::ostringstream text;
  text << base;
  return parse_layout(text.str(), space.base_path + " (" + label.str() + ")");
}

std::string hex_digest(const std::string& text) {
  std::uint64_t hash = 1469598103934665603ull;  // FNV-1a
  for (unsigned char c : text) {
    hash ^= c;
    hash *= 1099511628211ull;
  }
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(hash));
  return hex;
}

}  // namespace cavsim
