// Mesh quality and cavsim's binary mesh cache.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <limits>
#include <unistd.h>

#include "layouts/errors.hpp"
#include "mesher/mesher_internal.hpp"
#include "mesher/tet_shape.hpp"

namespace cavsim {

MeshQuality measure_quality(const TetMesh& mesh) {
  MeshQuality q;
  q.min_shape = q.min_jacobian_ratio = std::numeric_limits<double>::infinity();
  const int order = mesh.order, n = mesh.nodes_per_tet();
  // The P2 Jacobian is a cubic polynomial; sampling it at the nodes and the quadrature
  // points is the usual practical validity check.
  const Eigen::Matrix3Xd samples_ref = [&] {
    const Eigen::Matrix3Xd nodes = tet_reference_nodes(order);
    const TetQuadrature quad = tet_quadrature(2);
    Eigen::Matrix3Xd s(3, nodes.cols() + quad.points.cols());
    s << nodes, quad.points;
    return s;
  }();
  std::vector<Eigen::MatrixXd> sample_gradients;
  for (int s = 0; s < samples_ref.cols(); ++s) sample_gradients.push_back(tet_shape_gradients(order, samples_ref.col(s)));

  double shape_sum = 0;
  for (int t = 0; t < mesh.tet_count(); ++t) {
    Eigen::Matrix3Xd x(3, n);
    for (int a = 0; a < n; ++a) x.col(a) = mesh.nodes_mm.col(mesh.tets(a, t));
    Eigen::Matrix3d straight;
    straight << x.col(1) - x.col(0), x.col(2) - x.col(0), x.col(3) - x.col(0);
    const double det_straight = straight.determinant();
    double edge2 = 0;
    for (int i = 0; i < 4; ++i)
      for (int j = i + 1; j < 4; ++j) edge2 += (x.col(i) - x.col(j)).squaredNorm();
    const double l_rms = std::sqrt(edge2 / 6);
    const double shape = 6 * std::sqrt(2.0) * (det_straight / 6) / (l_rms * l_rms * l_rms);
    q.min_shape = std::min(q.min_shape, shape);
    shape_sum += shape;

    double ratio = 1;
    if (order == 2) {
      ratio = std::numeric_limits<double>::infinity();
      for (const Eigen::MatrixXd& g : sample_gradients) ratio = std::min(ratio, (x * g).determinant() / det_straight);
    }
    if (det_straight <= 0) ratio = -std::abs(ratio);
    q.min_jacobian_ratio = std::min(q.min_jacobian_ratio, ratio);
    if (ratio <= 0) ++q.inverted_elements;
  }
  q.mean_shape = mesh.tet_count() > 0 ? shape_sum / mesh.tet_count() : 0;
  return q;
}

namespace {
constexpr char kMagic[8] = {'C', 'V', 'S', 'M', 'S', 'H', '0', '1'};

template <typename T>
void put(std::ofstream& out, const T& value) {
  out.write(reinterpret_cast<const char*>(&value), sizeof value);
}
template <typename T>
bool get(std::ifstream& in, T& value) {
  return static_cast<bool>(in.read(reinterpret_cast<char*>(&value), sizeof value));
}
template <typename Matrix>
void put_matrix(std::ofstream& out, const Matrix& m) {
  put(out, static_cast<std::int64_t>(m.rows()));
  put(out, static_cast<std::int64_t>(m.cols()));
  out.write(reinterpret_cast<const char*>(m.data()), sizeof(typename Matrix::Scalar) * m.size());
}
template <typename Matrix>
bool get_matrix(std::ifstream& in, Matrix& m) {
  std::int64_t rows = 0, cols = 0;
  if (!get(in, rows) || !get(in, cols) || rows < 0 || cols < 0 || rows > (1 << 20) || cols > (1ll << 34)) return false;
  if (Matrix::RowsAtCompileTime != Eigen::Dynamic && rows != Matrix::RowsAtCompileTime) return false;
  m.resize(rows, cols);
  return static_cast<bool>(in.read(reinterpret_cast<char*>(m.data()), sizeof(typename Matrix::Scalar) * m.size()));
}
void put_string(std::ofstream& out, const std::string& s) {
  put(out, static_cast<std::int64_t>(s.size()));
  out.write(s.data(), static_cast<std::streamsize>(s.size()));
}
bool get_string(std::ifstream& in, std::string& s) {
  std::int64_t size = 0;
  if (!get(in, size) || size < 0 || size > (1 << 26)) return false;
  s.resize(static_cast<size_t>(size));
  return static_cast<bool>(in.read(s.data(), size));
}
void put_patch(std::ofstream& out, const SurfacePatch& p) {
  put_string(out, p.name);
  put_matrix(out, p.triangles);
}
bool get_patch(std::ifstream& in, SurfacePatch& p) { return get_string(in, p.name) && get_matrix(in, p.triangles); }
}  // namespace

bool write_cached_mesh(const std::string& path, const std::string& request_text, const TetMesh& mesh) {
  // Write to a temporary name, then rename: a reader never sees a half-written file.
  const std::string tmp = path + ".tmp" + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) return false;
    out.write(kMagic, sizeof kMagic);
    put_string(out, request_text);
    put(out, static_cast<std::int32_t>(mesh.order));
    put_matrix(out, mesh.nodes_mm);
    put_matrix(out, mesh.tets);
    put(out, static_cast<std::int64_t>(mesh.cavities.size()));
    for (const SurfacePatch& c : mesh.cavities) put_patch(out, c);
    put_patch(out, mesh.touch_surface);
    const Eigen::VectorXi bottom = Eigen::Map<const Eigen::VectorXi>(mesh.bottom_nodes.data(), mesh.bottom_nodes.size());
    put_matrix(out, bottom);
    put(out, mesh.quality);
    out.close();
    if (!out) {
      std::remove(tmp.c_str());
      return false;
    }
  }
  if (std::rename(tmp.c_str(), path.c_str()) == 0) return true;
  std::remove(tmp.c_str());
  return false;
}

bool read_cached_mesh(const std::string& path, const std::string& request_text, TetMesh& mesh) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  char magic[sizeof kMagic];
  std::string text;
  if (!in.read(magic, sizeof magic) || !std::equal(magic, magic + sizeof magic, kMagic)) return false;
  if (!get_string(in, text) || text != request_text) return false;
  std::int32_t order = 0;
  std::int64_t cavity_count = 0;
  TetMesh m;
  if (!get(in, order) || !get_matrix(in, m.nodes_mm) || !get_matrix(in, m.tets) || !get(in, cavity_count)) return false;
  m.order = order;
  m.cavities.resize(static_cast<size_t>(std::clamp<std::int64_t>(cavity_count, 0, 1 << 16)));
  for (SurfacePatch& c : m.cavities)
    if (!get_patch(in, c)) return false;
  Eigen::VectorXi bottom;
  if (!get_patch(in, m.touch_surface) || !get_matrix(in, bottom) || !get(in, m.quality)) return false;
  m.bottom_nodes.assign(bottom.data(), bottom.data() + bottom.size());
  mesh = std::move(m);
  return true;
}

}  // namespace cavsim
