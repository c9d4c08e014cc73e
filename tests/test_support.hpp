#pragma once
// Small builders shared by the tests: layouts made in code, meshed through the real mesher.
#include <cmath>
#include <string>

#include "layouts/layouts.hpp"
#include "mesher/mesher.hpp"

namespace cavsim::test {

constexpr double kPi = 3.14159265358979323846;

// A cube of side l_mm with one spherical cavity of radius a_mm at its centre.
inline Layout block_with_sphere(double l_mm, double a_mm, double e_MPa, double nu) {
  Layout layout;
  layout.name = "sphere-block";
  layout.body.shape = Body::Shape::box;
  layout.body.size_mm = {l_mm, l_mm, l_mm};
  layout.material = {e_MPa, nu};
  Cavity cavity;
  cavity.name = "sphere";
  cavity.shape = Cavity::Shape::sphere;
  cavity.from_mm = cavity.to_mm = {l_mm / 2, l_mm / 2, l_mm / 2};
  cavity.radius_mm = a_mm;
  layout.cavities.push_back(cavity);
  layout.sampling = {{0, 0}, {l_mm, l_mm}};
  layout.mesh = default_mesh_settings(layout);
  validate_layout(layout);
  return layout;
}

// A 16 × 16 × 6 mm block (E MPa, ν) whose 1.5 mm sphere lies wall_mm under the touch
// surface, a 6 mm punch, element sizes 3, 1.5 and 0.6 mm times size_scale.
inline Layout shallow_cavity_block(double e, double nu, double wall_mm, double size_scale = 1) {
  Layout layout = test::block_with_sphere(16, 1.5, e, nu);
  layout.body.size_mm[2] = 6;
  layout.cavities[0].from_mm = layout.cavities[0].to_mm = {8, 8, 6 - wall_mm - 1.5};
  layout.indenter.diameter_mm = 6;
  layout.min_wall_mm = std::min(layout.min_wall_mm, wall_mm);
  layout.mesh = default_mesh_settings(layout);
  layout.mesh.size_mm = 3 * size_scale;
  layout.mesh.surface_size_mm = 1.5 * size_scale;
  layout.mesh.cavity_size_mm = 0.6 * size_scale;
  validate_layout(layout);
  return layout;
}

inline TetMesh mesh_of(const Layout& layout, std::vector<Footprint> footprints = {}) {
  return mesh_layout(MeshRequest{layout, std::move(footprints)}).mesh;
}

inline std::string source_path(const std::string& relative) { return std::string(CAVSIM_SOURCE_DIR) + "/" + relative; }

}  // namespace cavsim::test
