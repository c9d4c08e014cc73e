// The graded size field and the cache key: pure functions of a MeshRequest.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "layouts/errors.hpp"
#include "layouts/layouts.hpp"

#include "mesher/mesher.hpp"
#include "mesher/mesher_internal.hpp"

namespace cavsim {

double distance_to_segment_mm(const Vec3& p, const Vec3& a, const Vec3& b) {
  double ab[3], ap[3], len2 = 0, t = 0;
  for (int k = 0; k < 3; ++k) {
    ab[k] = b[k] - a[k];
    ap[k] = p[k] - a[k];
    len2 += ab[k] * ab[k];
    t += ab[k] * ap[k];
  }
  t = len2 > 0 ? std::clamp(t / len2, 0.0, 1.0) : 0.0;
  double d2 = 0;
  for (int k = 0; k < 3; ++k) d2 += (ap[k] - t * ab[k]) * (ap[k] - t * ab[k]);
  return std::sqrt(d2);
}

double distance_to_cavity_wall_mm(const Cavity& cavity, const Vec3& p) {
  const double axial = distance_to_segment_mm(p, cavity.from_mm, cavity.to_mm);
  if (cavity.shape == Cavity::Shape::sphere || cavity.round_ends) return std::abs(axial - cavity.radius_mm);
  // Flat-ended cylinder: split p into axial coordinate s along the axis and radial distance.
  double axis[3], len = 0;
  for (int k = 0; k < 3; ++k) {
    axis[k] = cavity.to_mm[k] - cavity.from_mm[k];
    len += axis[k] * axis[k];
  }
  len = std::sqrt(len);
  double s = 0;
  for (int k = 0; k < 3; ++k) s += (p[k] - cavity.from_mm[k]) * axis[k] / len;
  double radial2 = 0;
  for (int k = 0; k < 3; ++k) {
    const double r = p[k] - cavity.from_mm[k] - s * axis[k] / len;
    radial2 += r * r;
  }
  const double radial = std::sqrt(radial2);
  const double ds = s < 0 ? -s : (s > len ? s - len : 0.0);  // beyond an end face
  const double dr = radial - cavity.radius_mm;
  if (ds > 0) return dr > 0 ? std::hypot(ds, dr) : ds;
  if (dr > 0) return dr;
  return std::min(-dr, std::min(s, len - s));  // inside: nearest of mantle and end faces
}

// A press's field decays over a few thicknesses of the body beyond its footprint; cavity
// walls farther out may take coarser elements (the pad, factor 2: 31 % fewer nodes for the
// press over its left cavity at the same error there, its neighbours' 0.2-0.3 % becoming
// 0.4-0.5 %; 12 % fewer for the press at its centre, whose four cavities then lie 0.4 to
// 1.2 % low instead of 0.1 to 0.7 %; README).
double far_cavity_size_scale(const MeshRequest& request, const Vec3& p) {
  const double factor = request.layout.mesh.far_cavity_size_factor;
  if (request.footprints.empty() || factor == 1) return 1;
  const double thickness = request.layout.body.top_z_mm();
  double beyond_rim = 1e300;
  for (const Footprint& f : request.footprints)
    beyond_rim = std::min(beyond_rim, std::hypot(p[0] - f.center_mm[0], p[1] - f.center_mm[1]) - f.radius_mm);
  return 1 + (factor - 1) * std::clamp((beyond_rim - thickness) / thickness, 0.0, 1.0);
}

double mesh_size_at(const MeshRequest& request, const Vec3& p) {
  const Layout& layout = request.layout;
  const MeshSettings& settings = layout.mesh;
  const double g = request.growth;
  const double top = layout.body.top_z_mm();
  double size = settings.size_mm;
  const double wall_size = settings.cavity_size_mm * far_cavity_size_scale(request, p);
  for (const Cavity& cavity : layout.cavities)
    size = std::min(size, wall_size + g * distance_to_cavity_wall_mm(cavity, p));
  size = std::min(size, settings.surface_size_mm + g * std::max(0.0, top - p[2]));
  for (const Footprint& footprint : request.footprints) {
    const double rho = std::hypot(p[0] - footprint.center_mm[0], p[1] - footprint.center_mm[1]);
    const double rim = std::hypot(rho - footprint.radius_mm, p[2] - top);
    size = std::min(size, footprint_edge_size_mm(request, footprint) + g * rim);
  }
  return size;
}

double footprint_edge_size_mm(const MeshRequest& request, const Footprint& footprint) {
  if (footprint.edge_size_mm > 0) return footprint.edge_size_mm;
  return rim_element_size_mm(request.layout.mesh);
}

std::string mesh_request_text(const MeshRequest& request) {
  const Layout& l = request.layout;
  std::ostringstream out;
  out.precision(17);
  auto vec = [&](const auto& v) {
    for (double x : v) out << ' ' << x;
  };
  out << "cavsim-mesh-v2 gmsh-4.8\nbody " << static_cast<int>(l.body.shape);
  vec(l.body.size_mm);
  out << " curve " << static_cast<int>(l.body.curve) << " thickness " << l.body.thickness_mm << " points";
  for (const Vec2& p : l.body.points_mm) vec(p);
  for (const Cavity& c : l.cavities) {
    out << "\ncavity " << c.name << ' ' << static_cast<int>(c.shape) << ' ' << c.round_ends << ' ' << c.radius_mm;
    vec(c.from_mm);
    vec(c.to_mm);
  }
  const MeshSettings& m = l.mesh;
  out << "\nmesh " << m.size_mm << ' ' << m.cavity_size_mm << ' ' << m.surface_size_mm << ' ' << m.order
      << " growth " << request.growth;
  // Written whenever it is not 1, though only press meshes use it: keys derived from a
  // layout's mesh without footprints (the finite-strain sweep's cache) then tell the factors
  // apart. Left out at 1, so that such requests keep their text and gmsh, whose meshes
  // follow its heap and so the request's text, the meshes it made before the key existed.
  if (m.far_cavity_size_factor != 1) out << "\ngrading " << m.far_cavity_size_factor;
  for (const Footprint& f : request.footprints) {
    out << "\nfootprint " << f.radius_mm << ' ' << footprint_edge_size_mm(request, f);
    vec(f.center_mm);
  }
  out << '\n';
  return out.str();
}

MeshRequest parse_mesh_request_text(const std::string& text) {
  MeshRequest request;
  Layout& l = request.layout;
  std::istringstream lines(text);
  std::string line, word;
  const auto fail = [&] { throw NumericalError("mesher: malformed mesh request line \"" + line + "\""); };
  if (!std::getline(lines, line) || line.rfind("cavsim-mesh-v2 ", 0) != 0) fail();
  while (std::getline(lines, line)) {
    std::istringstream in(line);
    in >> word;
    int shape = 0, curve = 0, round_ends = 0;
    if (word == "body") {
      if (!(in >> shape >> l.body.size_mm[0] >> l.body.size_mm[1] >> l.body.size_mm[2] >> word >> curve >> word >> l.body.thickness_mm >> word)) fail();
      l.body.shape = static_cast<Body::Shape>(shape);
      l.body.curve = static_cast<Body::Curve>(curve);
      for (Vec2 p; in >> p[0] >> p[1];) l.body.points_mm.push_back(p);
    } else if (word == "cavity") {
      Cavity c;
      if (!(in >> c.name >> shape >> round_ends >> c.radius_mm >> c.from_mm[0] >> c.from_mm[1] >> c.from_mm[2] >> c.to_mm[0] >> c.to_mm[1] >> c.to_mm[2])) fail();
      c.shape = static_cast<Cavity::Shape>(shape);
      c.round_ends = round_ends != 0;
      l.cavities.push_back(c);
    } else if (word == "mesh") {
      if (!(in >> l.mesh.size_mm >> l.mesh.cavity_size_mm >> l.mesh.surface_size_mm >> l.mesh.order >> word >> request.growth)) fail();
    } else if (word == "grading") {
      if (!(in >> l.mesh.far_cavity_size_factor)) fail();
    } else if (word == "footprint") {
      Footprint f;
      if (!(in >> f.radius_mm >> f.edge_size_mm >> f.center_mm[0] >> f.center_mm[1])) fail();
      request.footprints.push_back(f);
    } else if (!word.empty()) {
      fail();
    }
  }
  return request;
}

}  // namespace cavsim
