#include "reports/deformed_output.hpp"

#include <cmath>
#include <sstream>

#include "layouts/errors.hpp"
#include "reports/output_files.hpp"
#include "sim/nonlinear_elasticity.hpp"

namespace cavsim {

Eigen::VectorXd von_mises(const StressField& s) {
  Eigen::VectorXd out(s.cols());
  for (int t = 0; t < s.cols(); ++t) {
    const auto c = s.col(t);
    const double normal = (c[0] - c[1]) * (c[0] - c[1]) + (c[1] - c[2]) * (c[1] - c[2]) + (c[2] - c[0]) * (c[2] - c[0]);
    out[t] = std::sqrt(0.5 * normal + 3 * (c[3] * c[3] + c[4] * c[4] + c[5] * c[5]));
  }
  return out;
}

namespace {

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::string vtu_text(const TetMesh& mesh, const Eigen::VectorXd& u, const StressField& stress, const Eigen::VectorXd& node_j) {
  // VTK's quadratic tet lists the mid-edge nodes (0-1), (1-2), (2-0), (0-3), (1-3), (2-3):
  // gmsh's last two are swapped.
  static constexpr int kVtkOrder[10] = {0, 1, 2, 3, 4, 5, 6, 7, 9, 8};
  const int per = mesh.nodes_per_tet();
  std::ostringstream out;
  out.precision(10);
  out << "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"0.1\" byte_order=\"LittleEndian\">\n<UnstructuredGrid>\n"
      << "<Piece NumberOfPoints=\"" << mesh.node_count() << "\" NumberOfCells=\"" << mesh.tet_count() << "\">\n"
      << "<Points>\n<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n";
  for (int v = 0; v < mesh.node_count(); ++v) {
    const Eigen::Vector3d x = mesh.nodes_mm.col(v) + u.segment<3>(3 * v);
    out << x[0] << ' ' << x[1] << ' ' << x[2] << '\n';
  }
  out << "</DataArray>\n</Points>\n<Cells>\n<DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n";
  for (int t = 0; t < mesh.tet_count(); ++t) {
    for (int a = 0; a < per; ++a) out << mesh.tets(per == 10 ? kVtkOrder[a] : a, t) << ' ';
    out << '\n';
  }
  out << "</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n";
  for (int t = 1; t <= mesh.tet_count(); ++t) out << per * t << '\n';
  out << "</DataArray>\n<DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n";
  for (int t = 0; t < mesh.tet_count(); ++t) out << (per == 10 ? 24 : 10) << '\n';
  out << "</DataArray>\n</Cells>\n<PointData Vectors=\"displacement_mm\">\n"
      << "<DataArray type=\"Float64\" Name=\"displacement_mm\" NumberOfComponents=\"3\" format=\"ascii\">\n";
  for (int v = 0; v < mesh.node_count(); ++v) out << u[3 * v] << ' ' << u[3 * v + 1] << ' ' << u[3 * v + 2] << '\n';
  out << "</DataArray>\n</PointData>\n<CellData Scalars=\"von_mises_MPa\">\n"
      << "<DataArray type=\"Float64\" Name=\"stress_MPa\" NumberOfComponents=\"6\" format=\"ascii\">\n";
  // VTK reads six components as a symmetric tensor XX YY ZZ XY YZ XZ (cavsim's Voigt order
  // is xx yy zz yz xz xy): written in VTK's, so ParaView's tensor filters see this tensor.
  for (int t = 0; t < mesh.tet_count(); ++t) {
    const auto s = stress.col(t);
    out << s[0] << ' ' << s[1] << ' ' << s[2] << ' ' << s[5] << ' ' << s[3] << ' ' << s[4] << '\n';
  }
  out << "</DataArray>\n<DataArray type=\"Float64\" Name=\"von_mises_MPa\" format=\"ascii\">\n" << von_mises(stress) << "\n</DataArray>\n"
      << "<DataArray type=\"Float64\" Name=\"smallest_node_J\" format=\"ascii\">\n" << node_j << "\n</DataArray>\n"
      << "</CellData>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n";
  return out.str();
}

std::string msh_text(const TetMesh& mesh, const Eigen::VectorXd& u, const StressField& stress, const Eigen::VectorXd& node_j) {
  const int per = mesh.nodes_per_tet();
  std::ostringstream out;
  out.precision(10);
  out << "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n" << mesh.node_count() << '\n';
  for (int v = 0; v < mesh.node_count(); ++v) {
    const Eigen::Vector3d x = mesh.nodes_mm.col(v) + u.segment<3>(3 * v);
    out << v + 1 << ' ' << x[0] << ' ' << x[1] << ' ' << x[2] << '\n';
  }
  out << "$EndNodes\n$Elements\n" << mesh.tet_count() << '\n';
  for (int t = 0; t < mesh.tet_count(); ++t) {
    out << t + 1 << ' ' << (per == 10 ? 11 : 4) << " 2 1 1";
    for (int a = 0; a < per; ++a) out << ' ' << mesh.tets(a, t) + 1;
    out << '\n';
  }
  out << "$EndElements\n";
  // One view per field: header (name, time 0, step 0, components, entity count), then rows.
  auto header = [&](const char* kind, const char* name, int components, int count) {
    out << "$" << kind << "\n1\n\"" << name << "\"\n1\n0.0\n3\n0\n" << components << '\n' << count << '\n';
  };
  header("NodeData", "displacement_mm", 3, mesh.node_count());
  for (int v = 0; v < mesh.node_count(); ++v) out << v + 1 << ' ' << u[3 * v] << ' ' << u[3 * v + 1] << ' ' << u[3 * v + 2] << '\n';
  out << "$EndNodeData\n";
  header("ElementData", "stress_MPa", 9, mesh.tet_count());
  for (int t = 0; t < mesh.tet_count(); ++t) {
    const auto s = stress.col(t);
    out << t + 1 << ' ' << s[0] << ' ' << s[5] << ' ' << s[4] << ' ' << s[5] << ' ' << s[1] << ' ' << s[3] << ' ' << s[4] << ' ' << s[3] << ' ' << s[2] << '\n';
  }
  out << "$EndElementData\n";
  header("ElementData", "von_mises_MPa", 1, mesh.tet_count());
  const Eigen::VectorXd vm = von_mises(stress);
  for (int t = 0; t < mesh.tet_count(); ++t) out << t + 1 << ' ' << vm[t] << '\n';
  out << "$EndElementData\n";
  header("ElementData", "smallest_node_J", 1, mesh.tet_count());
  for (int t = 0; t < mesh.tet_count(); ++t) out << t + 1 << ' ' << node_j[t] << '\n';
  out << "$EndElementData\n";
  return out.str();
}

}  // namespace

void write_deformed_mesh(const std::string& path, const TetMesh& mesh, const Eigen::VectorXd& u, const StressField& stress) {
  // von Mises squares the stress: it can overflow where the stress itself is finite.
  if (!u.allFinite() || !stress.allFinite() || !von_mises(stress).allFinite()) throw NumericalError("the deformation or stress field is not finite");
  // Where an element folds at a node (J <= 0), which ParaView's threshold filter shows.
  const Eigen::VectorXd node_j = smallest_node_jacobians(mesh, u);
  if (!node_j.allFinite()) throw NumericalError("an element's reference Jacobian is not positive at a node: no smallest_node_J");
  if (ends_with(path, ".vtu"))
    write_file_atomically(path, vtu_text(mesh, u, stress, node_j));
  else if (ends_with(path, ".msh"))
    write_file_atomically(path, msh_text(mesh, u, stress, node_j));
  else
    throw InputError("--deformed: " + path + ": expected a .vtu or .msh file name");
}

}  // namespace cavsim
