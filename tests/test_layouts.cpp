#include <catch2/catch.hpp>
#include <cmath>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "layouts/design_space.hpp"
#include "layouts/geometry2d.hpp"
#include "layouts/layouts.hpp"

using namespace cavsim;
using Catch::Matchers::Contains;

namespace {

const std::string source_dir = CAVSIM_SOURCE_DIR;

// A valid box layout with a capsule and a sphere; the error cases edit it.
const std::string box_toml = R"(name = "box"

[body]
shape = "box"
size_mm = [40, 30, 12]

[material]
youngs_modulus_MPa = 0.3
poisson_ratio = 0.48

[[cavity]]
name = "left"
shape = "cylinder"
from_mm = [10, 8, 6]
to_mm = [10, 22, 6]
radius_mm = 2

[[cavity]]
name = "ball"
shape = "sphere"
center_mm = [28, 15, 6]
radius_mm = 3
)";

const std::string pad_generator_toml = R"(name = "pad"
[generator]
type = "pad"
[material]
youngs_modulus_MPa = 0.3
poisson_ratio = 0.48
)";

// `text` with its only occurrence of `from` replaced by `to`.
std::string replaced(std::string text, const std::string& from, const std::string& to) {
  const auto at = text.find(from);
  REQUIRE(at != std::string::npos);
  REQUIRE(text.find(from, at + 1) == std::string::npos);
  return text.replace(at, from.size(), to);
}

// The message of the InputError that parse_layout throws for `text`.
std::string error_of(const std::string& text) {
  try {
    parse_layout(text, "case.toml");
  } catch (const InputError& error) {
    return error.what();
  }
  FAIL("parse_layout accepted:\n" << text);
  return "";
}

}  // namespace

TEST_CASE("the shipped layouts load and validate", "[layouts]") {
  const Layout pad = load_layout(source_dir + "/layouts/pad.toml");
  CHECK(pad.name == "pad");
  CHECK(pad.cavities.size() == 4);
  CHECK(pad.indenter.diameter_mm == 12.5);
  CHECK(pad.material.poisson_ratio == 0.48);

  const Layout kidney = load_layout(source_dir + "/layouts/kidney.toml");
  CHECK(kidney.body.shape == Body::Shape::outline);
  CHECK(kidney.body.curve == Body::Curve::spline);
  REQUIRE(kidney.cavities.size() == 6);
  for (int k = 0; k < 6; ++k) CHECK(kidney.cavities[k].name == "c" + std::to_string(k + 1));
  CHECK(signed_area_mm2(kidney.body.points_mm) > 0);
  CHECK_NOTHROW(validate_layout(kidney));
}

TEST_CASE("the pad's cavities lie on the sides of the array, origin at the left-bottom corner", "[layouts]") {
  const PadParams p;
  const Layout pad = load_layout(source_dir + "/layouts/pad.toml");
  const double m = p.margin_mm, a = p.array_size_mm, z = p.thickness_mm - p.cavity_depth_mm;
  const double axis_half = p.cavity_length_mm / 2 - p.cavity_radius_mm;

  CHECK(pad.body.size_mm == Vec3{a + 2 * m, a + 2 * m, p.thickness_mm});
  CHECK(pad.sampling.origin_mm == Vec2{m, m});
  CHECK(pad.sampling.size_mm == Vec2{a, a});

  struct Expected {
    std::string name;
    Vec3 from, to;
  };
  const Expected expected[] = {
      {"left", {m, m + a / 2 - axis_half, z}, {m, m + a / 2 + axis_half, z}},
      {"bottom", {m + a / 2 - axis_half, m, z}, {m + a / 2 + axis_half, m, z}},
      {"right", {m + a, m + a / 2 - axis_half, z}, {m + a, m + a / 2 + axis_half, z}},
      {"top", {m + a / 2 - axis_half, m + a, z}, {m + a / 2 + axis_half, m + a, z}},
  };
  REQUIRE(pad.cavities.size() == 4);
  for (int i = 0; i < 4; ++i) {
    const Cavity& cavity = pad.cavities[i];
    CHECK(cavity.name == expected[i].name);
    CHECK(cavity.shape == Cavity::Shape::cylinder);
    CHECK(cavity.round_ends);
    CHECK(cavity.radius_mm == p.cavity_radius_mm);
    for (int c = 0; c < 3; ++c) {
      CHECK(cavity.from_mm[c] == Approx(expected[i].from[c]));
      CHECK(cavity.to_mm[c] == Approx(expected[i].to[c]));
    }
  }
  // The paper's point (0, 0.5) lies directly above the middle of the left cavity.
  const Cavity& left = pad.cavities[0];
  CHECK((left.from_mm[1] + left.to_mm[1]) / 2 ==
        Approx(pad.sampling.origin_mm[1] + 0.5 * pad.sampling.size_mm[1]));
  CHECK(left.from_mm[0] == Approx(pad.sampling.origin_mm[0]));
}

TEST_CASE("layout files accept integers for numbers, fill defaults and store outlines counter-clockwise",
          "[layouts]") {
  const Layout box = parse_layout(box_toml, "case.toml");
  CHECK(box.source == "case.toml");
  CHECK(box.min_wall_mm == 1.0);
  CHECK(box.cavities[1].from_mm == Vec3{28, 15, 6});
  CHECK(box.cavities[1].to_mm == Vec3{28, 15, 6});
  CHECK(box.sampling.origin_mm == Vec2{0, 0});
  CHECK(box.sampling.size_mm == Vec2{40, 30});
  CHECK(box.mesh.size_mm == 4);                   // clamp(12 / 3, 2, 4)
  CHECK(box.mesh.cavity_size_mm == Approx(0.6));  // 0.3 * smallest radius
  CHECK(box.mesh.surface_size_mm == Approx(1.5625));
  CHECK(box.mesh.order == 2);
  CHECK(box.mesh.volumetric == "mean");

  const Layout meshed = parse_layout(box_toml + "[mesh]\nsize_mm = 2.5\norder = 1\n", "case.toml");
  CHECK(meshed.mesh.size_mm == 2.5);
  CHECK(meshed.mesh.order == 1);
  CHECK(meshed.mesh.cavity_size_mm == Approx(0.6));
  // A far-field size finer than the geometry's cavity and surface defaults caps them.
  const Layout fine = parse_layout(box_toml + "[mesh]\nsize_mm = 0.5\n", "case.toml");
  CHECK(fine.mesh.cavity_size_mm == 0.5);
  CHECK(fine.mesh.surface_size_mm == 0.5);
  // The rim size: 0 (the mesher's third of the surface size) unless given; --size scales it.
  CHECK(box.mesh.rim_size_mm == 0);
  const Layout rim = parse_layout(box_toml + "[mesh]\nrim_size_mm = 0.3\n", "case.toml");
  CHECK(rim.mesh.rim_size_mm == 0.3);
  CHECK(scaled_element_sizes(rim.mesh, 0.5).rim_size_mm == Approx(0.15));
  // Press meshes keep every cavity wall at cavity_size_mm unless told otherwise; --size
  // leaves the factor.
  CHECK(box.mesh.far_cavity_size_factor == 1);
  const Layout graded = parse_layout(box_toml + "[mesh]\nfar_cavity_size_factor = 2\n", "case.toml");
  CHECK(graded.mesh.far_cavity_size_factor == 2);
  CHECK(scaled_element_sizes(graded.mesh, 0.5).far_cavity_size_factor == 2);

  // No [sensor]: the paper's read-out (0.5 % of the reading, 5 µL/s) and the assumed floor.
  CHECK(box.sensor.noise.relative == 0.005);
  CHECK(box.sensor.noise.floor_uL == 0.05);
  CHECK(box.sensor.detection.threshold_uL_per_s == 5);
  const Layout sensed = parse_layout(box_toml + "[sensor]\nrepeatability = 0.003\nnoise_floor_uL = 0.2\ncontact_threshold_uL_per_s = 8\n", "case.toml");
  CHECK(sensed.sensor.noise.relative == 0.003);
  CHECK(sensed.sensor.noise.floor_uL == 0.2);
  CHECK(sensed.sensor.detection.threshold_uL_per_s == 8);
  CHECK(sensed.sensor.detection.response_time_s == box.sensor.detection.response_time_s);

  const std::string clockwise =
      replaced(box_toml, "shape = \"box\"\nsize_mm = [40, 30, 12]",
               "shape = \"outline\"\npoints_mm = [[0, 0], [0, 30], [40, 30], [40, 0]]\n"
               "thickness_mm = 12");
  const Layout outline = parse_layout(clockwise, "case.toml");
  CHECK(signed_area_mm2(outline.body.points_mm) > 0);
  CHECK(outline.sampling.size_mm == Vec2{40, 30});

  const std::string spline =
      replaced(clockwise, "thickness_mm = 12", "thickness_mm = 12\ncurve = \"spline\"");
  CHECK(parse_layout(spline, "case.toml").body.curve == Body::Curve::spline);
}

TEST_CASE("bad layout files name the file, the key and the reason", "[layouts]") {
  SECTION("unknown keys") {
    CHECK_THAT(error_of("colour = \"red\"\n" + box_toml), Contains("case.toml: colour: unknown key"));
    CHECK_THAT(error_of(box_toml + "[mesh]\nsise_mm = 3\n"),
               Contains("case.toml: mesh.sise_mm: unknown key"));
    CHECK_THAT(error_of(replaced(box_toml, "radius_mm = 3", "radius_mm = 3\ncolour = 1")),
               Contains("case.toml: cavity[1].colour: unknown key"));
    CHECK_THAT(error_of(replaced(pad_generator_toml, "type = \"pad\"", "type = \"pad\"\ncavity_radius = 2")),
               Contains("case.toml: generator.cavity_radius: unknown key"));
  }
  SECTION("missing keys") {
    CHECK_THAT(error_of(replaced(box_toml, "radius_mm = 3", "")),
               Contains("case.toml: cavity[1].radius_mm: missing required key"));
    CHECK_THAT(error_of(replaced(box_toml, "name = \"box\"", "")),
               Contains("case.toml: name: missing required key"));
    CHECK_THAT(error_of(replaced(box_toml, "poisson_ratio = 0.48", "")),
               Contains("case.toml: material.poisson_ratio: missing required key"));
  }
  SECTION("wrong types") {
    CHECK_THAT(error_of(replaced(box_toml, "poisson_ratio = 0.48", "poisson_ratio = \"0.48\"")),
               Contains("case.toml: material.poisson_ratio: expected a number"));
    CHECK_THAT(error_of(replaced(box_toml, "[40, 30, 12]", "[40, true, 12]")),
               Contains("case.toml: body.size_mm[1]: expected a number"));
    CHECK_THAT(error_of(replaced(box_toml, "[40, 30, 12]", "[40, 30]")),
               Contains("case.toml: body.size_mm: expected an array of 3 numbers"));
    CHECK_THAT(error_of(box_toml + "[mesh]\norder = 2.0\n"),
               Contains("case.toml: mesh.order: expected an integer"));
    CHECK_THAT(
        error_of(replaced(pad_generator_toml, "type = \"pad\"", "type = \"kidney\"\ncavity_count = 6.0")),
        Contains("case.toml: generator.cavity_count: expected an integer"));
  }
  SECTION("rim size out of range") {
    CHECK_THAT(error_of(box_toml + "[mesh]\nrim_size_mm = 0\n"), Contains("case.toml: mesh.rim_size_mm: must be > 0"));
    CHECK_THAT(error_of(box_toml + "[mesh]\nrim_size_mm = -0.2\n"), Contains("case.toml: mesh.rim_size_mm: must be > 0"));
    CHECK_THAT(error_of(box_toml + "[mesh]\nrim_size_mm = \"fine\"\n"), Contains("case.toml: mesh.rim_size_mm: expected a number"));
  }
  SECTION("far cavity size factor out of range") {
    CHECK_THAT(error_of(box_toml + "[mesh]\nfar_cavity_size_factor = 0.5\n"), Contains("case.toml: mesh.far_cavity_size_factor: must lie in [1, 4]"));
    CHECK_THAT(error_of(box_toml + "[mesh]\nfar_cavity_size_factor = 5\n"), Contains("case.toml: mesh.far_cavity_size_factor: must lie in [1, 4]"));
    CHECK_THAT(error_of(box_toml + "[mesh]\nfar_cavity_size_factor = nan\n"), Contains("case.toml: mesh.far_cavity_size_factor"));
  }
  SECTION("sensor out of range") {
    CHECK_THAT(error_of(box_toml + "[sensor]\nrepeatability = -0.01\n"), Contains("case.toml: sensor.repeatability: must lie in [0, 1)"));
    CHECK_THAT(error_of(box_toml + "[sensor]\nnoise_floor_uL = -1\n"), Contains("case.toml: sensor.noise_floor_uL: must be positive, got -1"));
    CHECK_THAT(error_of(box_toml + "[sensor]\ncontact_threshold_uL_per_s = 0\n"), Contains("case.toml: sensor.contact_threshold_uL_per_s: must be positive"));
    CHECK_THAT(error_of(box_toml + "[sensor]\nresponse_time_s = 0\n"), Contains("case.toml: sensor.response_time_s: must be positive"));
    CHECK_THAT(error_of(box_toml + "[sensor]\nfloor = 1\n"), Contains("case.toml: sensor.floor: unknown key"));
  }
  SECTION("material out of range") {
    CHECK_THAT(error_of(replaced(box_toml, "youngs_modulus_MPa = 0.3", "youngs_modulus_MPa = 0")),
               Contains("case.toml: material.youngs_modulus_MPa: must be positive, got 0"));
    CHECK_THAT(error_of(replaced(box_toml, "youngs_modulus_MPa = 0.3", "youngs_modulus_MPa = 1e308")),
               Contains("case.toml: material.youngs_modulus_MPa: must be at most 1e6 MPa"));
    CHECK_THAT(error_of(replaced(box_toml, "youngs_modulus_MPa = 0.3", "youngs_modulus_MPa = -2")),
               Contains("case.toml: material.youngs_modulus_MPa: must be positive"));
    CHECK_THAT(error_of(replaced(box_toml, "poisson_ratio = 0.48", "poisson_ratio = 0.5")),
               Contains("case.toml: material.poisson_ratio: must lie in (-1, 0.5), got 0.5"));
    CHECK_THAT(error_of(replaced(box_toml, "poisson_ratio = 0.48", "poisson_ratio = -1")),
               Contains("case.toml: material.poisson_ratio: must lie in (-1, 0.5), got -1"));
  }
  SECTION("cavities outside the body") {
    CHECK_THAT(error_of(replaced(box_toml, "[28, 15, 6]", "[39, 15, 6]")),
               Contains("case.toml: cavity[1] (ball): not fully inside the body"));
    CHECK_THAT(error_of(replaced(box_toml, "[28, 15, 6]", "[28, 15, 2]")),
               Contains("case.toml: cavity[1] (ball): not fully inside the body"));
    CHECK_THAT(error_of(replaced(box_toml, "to_mm = [10, 22, 6]", "to_mm = [10, 31, 6]")),
               Contains("case.toml: cavity[0] (left): not fully inside the body"));
    CHECK_THAT(error_of(replaced(box_toml, "from_mm = [10, 8, 6]\nto_mm = [10, 22, 6]",
                                 "from_mm = [10, 8, 11]\nto_mm = [10, 22, 11]")),
               Contains("case.toml: cavity[0] (left): breaks the touch surface (top of cavity at z = 13 mm, "
                        "surface at z = 12 mm)"));
  }
  SECTION("overlapping cavities and thin walls") {
    CHECK_THAT(error_of(replaced(box_toml, "[28, 15, 6]", "[12, 15, 6]")),
               Contains("case.toml: cavity[1] (ball): overlaps cavity[0] (left)"));
    CHECK_THAT(error_of(replaced(box_toml, "[28, 15, 6]", "[15.5, 15, 6]")),
               Contains("case.toml: cavity[1] (ball): wall to cavity[0] (left) is 0.5 mm, thinner than "
                        "min_wall_mm = 1 mm"));
    CHECK_THAT(error_of(replaced(box_toml, "[28, 15, 6]", "[36.5, 15, 6]")),
               Contains("case.toml: cavity[1] (ball): wall to the side of the body is 0.5 mm, thinner than "
                        "min_wall_mm = 1 mm"));
    CHECK_THAT(error_of(replaced(box_toml, "from_mm = [10, 8, 6]\nto_mm = [10, 22, 6]",
                                 "from_mm = [10, 8, 9.6]\nto_mm = [10, 22, 9.6]")),
               Contains("case.toml: cavity[0] (left): wall to the touch surface is 0.4 mm, thinner than "
                        "min_wall_mm = 1 mm"));
    CHECK_NOTHROW(parse_layout("min_wall_mm = 0.5\n" + replaced(box_toml, "[28, 15, 6]", "[15.5, 15, 6]"),
                               "case.toml"));
  }
  SECTION("duplicate names, bad mesh order, bad combinations") {
    CHECK_THAT(error_of(replaced(box_toml, "name = \"ball\"", "name = \"left\"")),
               Contains("case.toml: cavity[1].name: duplicate name \"left\""));
    CHECK_THAT(error_of(box_toml + "[mesh]\norder = 3\n"),
               Contains("case.toml: mesh.order: must be 1 or 2, got 3"));
    CHECK_THAT(error_of(box_toml + "[mesh]\nsurface_size_mm = 0.01\n"),
               Contains("case.toml: mesh.surface_size_mm: must be at least a thousandth of the body's largest dimension (0.04 mm), got 0.01"));
    CHECK_THAT(error_of(pad_generator_toml + "[body]\nshape = \"box\"\nsize_mm = [1, 1, 1]\n"),
               Contains("case.toml: body: not allowed together with [generator]"));
    CHECK_THAT(error_of(box_toml + "[sampling]\norigin_mm = [5, 5]\nsize_mm = [40, 10]\n"),
               Contains("case.toml: sampling: the region must lie within the body's xy bounding box"));
    CHECK_THAT(error_of(replaced(box_toml, "shape = \"box\"\nsize_mm = [40, 30, 12]",
                                 "shape = \"outline\"\npoints_mm = [[0, 0], [40, 30], [40, 0], [0, 30]]\n"
                                 "thickness_mm = 12")),
               Contains("case.toml: body.points_mm: the outline intersects itself near (20, 15) mm"));
    const auto outline = [&](const std::string& points) {
      return error_of(replaced(box_toml, "shape = \"box\"\nsize_mm = [40, 30, 12]", "shape = \"outline\"\npoints_mm = " + points + "\nthickness_mm = 12"));
    };
    CHECK_THAT(outline("[[0, 0], [40, 0], [40, 30], [0, 30], [0, 0]]"), Contains("body.points_mm: the last point repeats the first"));
    CHECK_THAT(outline("[[0, 0], [40, 0], [40, 0], [40, 30], [0, 30]]"), Contains("body.points_mm: point 2 repeats point 1"));
    std::string many = "[";  // 10 001 points on a circle
    for (int k = 0; k <= 10000; ++k)
      many += (k ? ", [" : "[") + std::to_string(20 + 15 * std::cos(k * 2 * M_PI / 10001)) + ", " + std::to_string(15 + 15 * std::sin(k * 2 * M_PI / 10001)) + "]";
    CHECK_THAT(outline(many + "]"), Contains("body.points_mm: at most 10000 points, got 10001"));
  }
  SECTION("TOML syntax errors give the line") {
    CHECK_THAT(error_of(replaced(box_toml, "poisson_ratio = 0.48", "poisson_ratio = = 0.48")),
               Contains("case.toml: line 9: "));
  }
  SECTION("impossible generator parameters") {
    CHECK_THAT(
        error_of(replaced(pad_generator_toml, "type = \"pad\"", "type = \"pad\"\ncavity_length_mm = 4")),
        Contains(
            "case.toml: generator.cavity_length_mm: must be at least 2 * cavity_radius_mm = 5 mm, got 4"));
    CHECK_THAT(
        error_of(replaced(pad_generator_toml, "type = \"pad\"", "type = \"pad\"\ncavity_length_mm = 40")),
        Contains("case.toml: cavity[1] (bottom): overlaps cavity[0] (left)"));
    CHECK_THAT(error_of(replaced(pad_generator_toml, "type = \"pad\"", "type = \"kidney\"\ninset_mm = 30")),
               Contains("case.toml: generator.inset_mm: "));
    CHECK_THAT(
        error_of(replaced(pad_generator_toml, "type = \"pad\"", "type = \"kidney\"\ncavity_count = 40")),
        Contains("case.toml: generator.cavity_count: "));
  }
  SECTION("a missing file") {
    CHECK_THROWS_WITH(load_layout("/nonexistent/pad.toml"), "/nonexistent/pad.toml: cannot open file (No such file or directory)");
    CHECK_THROWS_WITH(load_layout(CAVSIM_SOURCE_DIR), std::string(CAVSIM_SOURCE_DIR) + ": not a file");
  }
}

TEST_CASE("indentation points must lie on the touch surface", "[layouts]") {
  const std::string path = source_dir + "/layouts/kidney.toml";
  const Layout kidney = load_layout(path);
  const auto box = bounding_box(outline_polygon(kidney.body));
  const double middle_x = (box[0][0] + box[1][0]) / 2;

  // Inside the bean's bounding box, but in the dent of its upper side.
  const Vec2 in_the_dent{middle_x, box[1][1] - 1};
  CHECK_FALSE(on_touch_surface(kidney, in_the_dent));
  CHECK_THROWS_WITH(check_indent_point(kidney, in_the_dent, "--at"),
                    Contains("--at: point (") && Contains(") mm is off the touch surface of " + path));
  CHECK_THROWS_AS(check_indent_point(kidney, {-5, 10}, "--at"), InputError);

  const Vec2 centre{kidney.sampling.origin_mm[0] + kidney.sampling.size_mm[0] / 2,
                    kidney.sampling.origin_mm[1] + kidney.sampling.size_mm[1] / 2};
  CHECK(on_touch_surface(kidney, centre));
  CHECK_NOTHROW(check_indent_point(kidney, centre, "--at"));
  CHECK_NOTHROW(check_indent_point(kidney, kidney.body.points_mm[0], "--at"));  // the boundary counts

  const Layout pad = load_layout(source_dir + "/layouts/pad.toml");
  CHECK_NOTHROW(check_indent_point(pad, {0, 0}, "--at"));
  CHECK_THROWS_WITH(
      check_indent_point(pad, {60, 10}, "--at"),
      "--at: point (60, 10) mm is off the touch surface of " + source_dir + "/layouts/pad.toml");
}

TEST_CASE("segment distances in 2D and 3D", "[layouts]") {
  CHECK(segment_distance<3>({0, 0, 0}, {1, 0, 0}, {0.5, -1, 2}, {0.5, 1, 2}) == Approx(2));  // skew, interior
  CHECK(segment_distance<3>({0, 0, 0}, {1, 0, 0}, {3, 0, 0}, {4, 0, 0}) == Approx(2));       // collinear
  CHECK(segment_distance<2>({0, 0}, {2, 2}, {0, 2}, {2, 0}) == Approx(0).margin(1e-12));     // crossing
  CHECK(segment_distance<2>({1, 1}, {1, 1}, {0, 0}, {4, 0}) == Approx(1));                   // a point
}

TEST_CASE("a design parameter on an integer generator key stays an integer", "[layouts]") {
  DesignSpace space;
  space.source = "space.toml";
  space.base_path = std::string(CAVSIM_SOURCE_DIR) + "/layouts/kidney.toml";
  space.parameters = {{"generator.cavity_count", {7}}};
  CHECK(design_layout(space, {7.0}).cavities.size() == 7);
  CHECK_THROWS_WITH(design_layout(space, {7.5}), Catch::Contains("cavity_count") && Catch::Contains("expected an integer"));
  // A number key the base spells as an integer still takes fractional values.
  std::ifstream kidney(space.base_path);
  std::string text((std::istreambuf_iterator<char>(kidney)), {});
  text.replace(text.find("thickness_mm = 14.0"), 19, "thickness_mm = 14");
  space.base_path = std::filesystem::temp_directory_path().string() + "/cavsim-integer-base-" + std::to_string(::getpid()) + ".toml";
  std::ofstream(space.base_path) << text;
  space.parameters = {{"generator.thickness_mm", {14}}};
  CHECK(design_layout(space, {14.5}).body.top_z_mm() == 14.5);
  std::filesystem::remove(space.base_path);
}

TEST_CASE("a design parameter may set the sensor's read-out, also where the base has no [sensor]", "[layouts]") {
  DesignSpace space;
  space.source = "space.toml";
  space.base_path = std::string(CAVSIM_SOURCE_DIR) + "/layouts/pad.toml";
  space.parameters = {{"sensor.noise_floor_uL", {0.01}}, {"sensor.repeatability", {0.002}}};
  const Layout design = design_layout(space, {0.01, 0.002});
  CHECK(design.sensor.noise.floor_uL == 0.01);
  CHECK(design.sensor.noise.relative == 0.002);
  CHECK(design.sensor.detection.threshold_uL_per_s == ContactDetection{}.threshold_uL_per_s);
  CHECK_THROWS_WITH(design_layout(space, {0.0, 0.002}), Catch::Contains("sensor.noise_floor_uL") && Catch::Contains("must be positive"));
}

TEST_CASE("a design space may start with an infeasible design, not be all infeasible", "[layouts]") {
  const std::string dir = std::filesystem::temp_directory_path().string() + "/cavsim-space-" + std::to_string(::getpid());
  std::filesystem::create_directories(dir);
  const auto space_with = [&](const std::string& values) {
    std::ofstream(dir + "/space.toml") << "name = \"s\"\nbase = \"" << CAVSIM_SOURCE_DIR << "/layouts/pad.toml\"\n"
                                       << "[[parameter]]\nkey = \"material.poisson_ratio\"\nvalues = " << values << "\n"
                                       << "[sweep]\ngrid = \"3x3\"\nlevels_N = [1.0]\n[[objective]]\nmetric = \"position_bound_mm.mean\"\n"
                                       << "direction = \"minimize\"\n";
    return dir + "/space.toml";
  };
  // ν = 0.5 breaks a layout rule: the exploration records that design, the space loads.
  CHECK(load_design_space(space_with("[0.5, 0.45]")).parameters[0].values.size() == 2);
  CHECK_THROWS_WITH(load_design_space(space_with("[0.5, 0.6]")),
                    Catch::Contains("no design of the space is a valid layout") && Catch::Contains("poisson_ratio"));
  std::filesystem::remove_all(dir);
}
