#pragma once
// The layout vocabulary: a sensor design as plain, validated data. Units: mm, MPa.
// Frame: the body's bottom face lies on z = 0 (fixed), the touch surface faces +z.
#include <array>
#include <optional>
#include <string>
#include <vector>

namespace cavsim {

using Vec2 = std::array<double, 2>;
using Vec3 = std::array<double, 3>;

// The solid body. A box spans [0,x]×[0,y]×[0,z]; an outline is a closed curve in the
// xy-plane (points in order, not repeated at the end) extruded from z = 0 to thickness_mm.
struct Body {
  enum class Shape { box, outline };
  enum class Curve { polygon, spline };
  Shape shape = Shape::box;
  Vec3 size_mm{0, 0, 0};           // box only
  std::vector<Vec2> points_mm;     // outline only, counter-clockwise after parsing
  Curve curve = Curve::polygon;    // outline only: straight edges or a closed spline
  double thickness_mm = 0;         // outline only
  double top_z_mm() const { return shape == Shape::box ? size_mm[2] : thickness_mm; }
};

// Linear-elastic isotropic material (small-strain constants; nonlinear models use them too).
struct Material {
  double youngs_modulus_MPa = 0;
  double poisson_ratio = 0;
};

// An air cavity. A sphere has from_mm == to_mm == center; a cylinder runs along the
// segment from_mm -> to_mm with hemispherical (round) or flat ends.
struct Cavity {
  enum class Shape { sphere, cylinder };
  std::string name;
  Shape shape = Shape::sphere;
  Vec3 from_mm{0, 0, 0};
  Vec3 to_mm{0, 0, 0};
  double radius_mm = 0;
  bool round_ends = true;  // cylinder only: capsule (true) or flat-ended cylinder
};

// The rigid indenter. A flat cylinder of diameter_mm (the paper's load button, 12.5 mm),
// optionally with its rim rounded by edge_radius_mm, or a sphere of radius_mm.
struct Indenter {
  enum class Shape { flat, sphere };
  Shape shape = Shape::flat;
  double diameter_mm = 12.5;   // flat
  double edge_radius_mm = 0;   // flat: 0 is a sharp rim
  double radius_mm = 0;        // sphere
  bool bonded = false;         // contact: frictionless (false) or bonded (no slip, no separation)
  double friction = 0;         // contact = "coulomb": the friction coefficient (> 0); 0 otherwise
};

// Mesh settings; every size is an element edge length target in mm.
struct MeshSettings {
  double size_mm = 0;          // far from cavities and the touch surface
  double cavity_size_mm = 0;   // on cavity walls
  double surface_size_mm = 0;  // on the touch surface
  double rim_size_mm = 0;      // on the rim of an indenter's footprint (0: surface_size_mm / 3)
  // Meshes of one press (a footprint): cavity walls keep cavity_size_mm out to the body's
  // thickness beyond the footprint's rim (horizontally) and coarsen linearly to this
  // multiple of it one thickness further out. 1 (default): every wall at cavity_size_mm.
  // In [1, 4]; README, Benchmarks, for what 2 saves and costs on the pad.
  double far_cavity_size_factor = 1;
  int order = 2;               // 1: 4-node tets, 2: 10-node tets
  // Volumetric treatment: "mean" (element mean dilatation, locking-free enough for
  // ν → 0.5, the default for order 2) or "full" (standard displacement element).
  std::string volumetric = "mean";
};

// The element size (mm) these settings ask for on a footprint's rim: rim_size_mm, or a
// third of surface_size_mm when it is 0.
inline double rim_element_size_mm(const MeshSettings& mesh) { return mesh.rim_size_mm > 0 ? mesh.rim_size_mm : mesh.surface_size_mm / 3; }

// The same settings with every element size multiplied by `scale` (> 0; < 1 is finer).
inline MeshSettings scaled_element_sizes(MeshSettings mesh, double scale) {
  mesh.size_mm *= scale;
  mesh.cavity_size_mm *= scale;
  mesh.surface_size_mm *= scale;
  mesh.rim_size_mm *= scale;
  return mesh;
}

// The rectangle of the touch surface that sweeps cover (layout frame, mm). Normalised
// coordinates (0..1, 0..1) refer to it.
struct Sampling {
  Vec2 origin_mm{0, 0};
  Vec2 size_mm{0, 0};
};

// The cavity sensors' read-out, the [sensor] table: what the inversion, the error maps and
// trace ingestion assume about one reading. Defaults: the paper's figures and one assumption.
// Volume noise of one cavity reading: sigma = relative·|ΔV| + floor_uL.
struct VolumeNoise {
  double relative = 0.005;  // paper Table I: repeatability 0.3-0.5 % of the reading
  double floor_uL = 0.05;   // ASSUMPTION: offset drift (2.5 µL/s, paper Sec. III-C) over a short hold
};
// Contact detection by a flow threshold (paper Sec. III-C). A bench step delivers its volume
// change over the sensor's response time, so the peak flow of a force step ΔF is about
// |dΔV/dF|·ΔF / response_time_s.
struct ContactDetection {
  double threshold_uL_per_s = 5.0;              // paper: contact threshold
  double response_time_s = 0.05 + 5.0 / 230.0;  // paper: ~0.05 s thermal lag + 5-frame mean filter at 230 FPS
};
struct Sensor {
  VolumeNoise noise;
  ContactDetection detection;
};

// One complete, validated design.
struct Layout {
  std::string name;
  std::string source;          // file it came from (for messages), "" if built in code
  Body body;
  Material material;
  std::vector<Cavity> cavities;
  Indenter indenter;
  MeshSettings mesh;
  Sampling sampling;
  Sensor sensor;               // the read-out's noise and contact detection ([sensor])
  double min_wall_mm = 1.0;    // thinnest wall accepted between cavities and body faces
};

}  // namespace cavsim
