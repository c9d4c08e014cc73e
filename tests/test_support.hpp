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

inline TetMesh mesh_of(const Layout& layout, std::vector<Footprint> footprints = {}) {
  return mesh_layout(MeshRequest{layout, std::move(footprints)}).mesh;
}

inline std::string source_path(const std::string& relative) { return std::string(CAVSIM_SOURCE_DIR) + "/" + relative; }

}  // namespace cavsim::test
