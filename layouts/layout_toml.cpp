#include <toml++/toml.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <sstream>
#include <string_view>
#include <vector>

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

// Keys the file leaves out take the geometry-derived defaults.
MeshSettings read_mesh(const Field& field, const MeshSettings& defaults) {
  if (!field.present()) return defaults;
  const Section section = field.table();
  section.allow_only({"size_mm", "cavity_size_mm", "surface_size_mm", "order", "volumetric"});
  MeshSettings mesh;
  mesh.size_mm = section["size_mm"].number_or(defaults.size_mm);
  mesh.cavity_size_mm = section["cavity_size_mm"].number_or(defaults.cavity_size_mm);
  mesh.surface_size_mm = section["surface_size_mm"].number_or(defaults.surface_size_mm);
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
      {"name", "min_wall_mm", "generator", "body", "material", "cavity", "indenter", "mesh", "sampling"});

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
    indenter.allow_only({"shape", "diameter_mm"});
    indenter["shape"].choice_or({"flat"}, "flat");  // checked only: flat is the one shape so far
    layout.indenter.diameter_mm = indenter["diameter_mm"].number_or(layout.indenter.diameter_mm);
  }
  // An explicit [sampling] also overrides the region a generator sets.
  if (top["sampling"].present()) {
    const Section sampling = top["sampling"].table();
    sampling.allow_only({"origin_mm", "size_mm"});
    layout.sampling = {sampling["origin_mm"].numbers<2>(), sampling["size_mm"].numbers<2>()};
  }
  layout.mesh = read_mesh(top["mesh"], default_mesh_settings(layout));
  validate_layout(layout);
  return layout;
}

Layout load_layout(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) throw InputError(path + ": cannot open file");
  std::ostringstream text;
  text << file.rdbuf();
  return parse_layout(text.str(), path);
}

}  // namespace cavsim
