#pragma once
// Helpers shared by the mesher's translation units (not part of the public interface).
#include <string>
#include <string_view>

#include "mesher/mesher.hpp"

namespace cavsim {

// The mesh worker's input on stdin: the request text, this separator, then the cache base
// path (the worker writes base + ".msh" and base + ".bin").
constexpr std::string_view kWorkerSeparator = "\n--cache-base--\n";

// Euclidean distance (mm) from p to the segment a-b.
double distance_to_segment_mm(const Vec3& p, const Vec3& a, const Vec3& b);

// Unsigned distance (mm) from p to the wall of a cavity (sphere, capsule or flat cylinder).
double distance_to_cavity_wall_mm(const Cavity& cavity, const Vec3& p);

// Rim element size (mm) of a footprint, its default resolved.
double footprint_edge_size_mm(const MeshRequest& request, const Footprint& footprint);

// Canonical text of everything that determines the mesh (input of the cache key).
std::string mesh_request_text(const MeshRequest& request);

// The request back from its canonical text (the mesh worker's input); layout fields that
// do not affect the mesh keep their defaults. Throws NumericalError on a malformed text.
MeshRequest parse_mesh_request_text(const std::string& text);

// Reads / writes the binary cache file, which stores the request text as a guard. Both
// return false when the file cannot be read (or does not match) / written.
bool read_cached_mesh(const std::string& path, const std::string& request_text, TetMesh& mesh);
bool write_cached_mesh(const std::string& path, const std::string& request_text, const TetMesh& mesh);

}  // namespace cavsim
