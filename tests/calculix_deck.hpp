#pragma once
// A minimal CalculiX (ccx) linear static run of a TetMesh, for cross-checking cavsim's
// stiffness against an independent solver: same mesh, same nodal forces, bottom fixed.
// Units as in cavsim: mm, N, MPa. Test-only code, header-only so the test glob picks it up.
#include <sys/wait.h>

#include <Eigen/Core>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "layouts/layout.hpp"
#include "mesher/tet_mesh.hpp"

namespace cavsim::test {

inline const char* const kCalculix = "/usr/bin/ccx";

// ccx local node k (0-based) -> gmsh local node. Corners agree; CalculiX/Abaqus orders
// the mid-edge nodes (0-1), (1-2), (2-0), (0-3), (1-3), (2-3), gmsh (see kTet10Edges)
// (0-1), (1-2), (0-2), (0-3), (2-3), (1-3): derived here from the edge pairs, not typed in.
inline std::array<int, 10> calculix_tet10_node_order() {
  static constexpr int ccx_edges[6][2] = {{0, 1}, {1, 2}, {2, 0}, {0, 3}, {1, 3}, {2, 3}};
  std::array<int, 10> order{0, 1, 2, 3};
  for (int k = 0; k < 6; ++k)
    for (int e = 0; e < 6; ++e) {
      const int a = kTet10Edges[e][0], b = kTet10Edges[e][1];
      if ((a == ccx_edges[k][0] && b == ccx_edges[k][1]) || (a == ccx_edges[k][1] && b == ccx_edges[k][0])) order[4 + k] = 4 + e;
    }
  return order;
}

// ccx reads every number of a data line from a 20-character field (read(...(1:20),
// '(f20.0)') in its input routines): print as many digits as fit, never more.
inline std::string ccx_number(double v) {
  if (!std::isfinite(v)) throw std::runtime_error("calculix deck: non-finite number");
  char buffer[40];
  for (int digits = 17; digits > 0; --digits) {
    const int length = std::snprintf(buffer, sizeof buffer, "%.*g", digits, v);
    if (length <= 20) return buffer;
  }
  throw std::runtime_error("calculix deck: cannot print a number in 20 characters");
}

// The deck: nodes (1-based ids = cavsim index + 1), C3D4 or C3D10 elements, isotropic
// elasticity, bottom nodes fixed in x, y, z, and the nodal forces f_N (3n) as *CLOAD in one
// linear *STATIC step; displacements of all nodes printed to the .dat file.
inline std::string calculix_deck(const TetMesh& mesh, const Material& material, const Eigen::VectorXd& f_N) {
  if (f_N.size() != 3 * mesh.node_count()) throw std::runtime_error("calculix deck: force vector size is not 3 n_nodes");
  std::ostringstream deck;
  deck << "** cavsim TetMesh: " << mesh.node_count() << " nodes, " << mesh.tet_count() << " tets of order " << mesh.order << "\n";
  deck << "*NODE, NSET=NALL\n";
  for (int v = 0; v < mesh.node_count(); ++v)
    deck << v + 1 << ", " << ccx_number(mesh.nodes_mm(0, v)) << ", " << ccx_number(mesh.nodes_mm(1, v)) << ", " << ccx_number(mesh.nodes_mm(2, v)) << "\n";
  const std::array<int, 10> node_order = mesh.order == 1 ? std::array<int, 10>{0, 1, 2, 3} : calculix_tet10_node_order();
  deck << "*ELEMENT, TYPE=" << (mesh.order == 1 ? "C3D4" : "C3D10") << ", ELSET=EALL\n";
  for (int t = 0; t < mesh.tet_count(); ++t) {
    deck << t + 1;
    for (int k = 0; k < mesh.nodes_per_tet(); ++k) deck << ", " << mesh.tets(node_order[k], t) + 1;
    deck << "\n";
  }
  deck << "*MATERIAL, NAME=SILICONE\n*ELASTIC\n"
       << ccx_number(material.youngs_modulus_MPa) << ", " << ccx_number(material.poisson_ratio) << "\n";
  deck << "*SOLID SECTION, ELSET=EALL, MATERIAL=SILICONE\n";
  deck << "*BOUNDARY\n";
  for (int v : mesh.bottom_nodes) deck << v + 1 << ", 1, 3\n";
  deck << "*STEP\n*STATIC\n*CLOAD\n";
  for (int dof = 0; dof < f_N.size(); ++dof)
    if (f_N[dof] != 0) deck << dof / 3 + 1 << ", " << dof % 3 + 1 << ", " << ccx_number(f_N[dof]) << "\n";
  deck << "*NODE PRINT, NSET=NALL\nU\n*END STEP\n";
  return deck.str();
}

// A Fortran E-format number; with a three-digit exponent Fortran drops the 'E'
// ("0.123457-100"), which strtod alone would misread.
inline double parse_fortran_real(const std::string& token) {
  const char* begin = token.c_str();
  char* end = nullptr;
  double value = std::strtod(begin, &end);
  if (end == begin) throw std::runtime_error("calculix .dat: not a number: '" + token + "'");
  if (*end == '+' || *end == '-') {
    char* exponent_end = nullptr;
    const long exponent = std::strtol(end, &exponent_end, 10);
    if (exponent_end == end + 1) throw std::runtime_error("calculix .dat: bad exponent: '" + token + "'");
    value *= std::pow(10.0, static_cast<double>(exponent));
    end = exponent_end;
  }
  if (*end != '\0') throw std::runtime_error("calculix .dat: trailing characters in '" + token + "'");
  return value;
}

// Displacements (3n, mm) from the last "displacements (vx,vy,vz)" block of a .dat file:
// lines "node ux uy uz", every node exactly once.
inline Eigen::VectorXd parse_calculix_displacements(const std::string& dat_text, int n_nodes) {
  const std::string header = "displacements (vx,vy,vz)";
  const size_t at = dat_text.rfind(header);
  if (at == std::string::npos) throw std::runtime_error("calculix .dat: no displacement block");
  std::istringstream lines(dat_text.substr(dat_text.find('\n', at) + 1));
  Eigen::VectorXd u(3 * n_nodes);
  std::vector<bool> seen(n_nodes, false);
  int rows = 0;
  for (std::string line; std::getline(lines, line);) {
    std::istringstream fields(line);
    std::string id_text, x, y, z, extra;
    if (!(fields >> id_text)) {
      if (rows > 0) break;  // the blank line after the block ends it
      continue;
    }
    if (!(fields >> x >> y >> z) || (fields >> extra)) throw std::runtime_error("calculix .dat: bad line '" + line + "'");
    const int node = std::stoi(id_text) - 1;
    if (node < 0 || node >= n_nodes || seen[node]) throw std::runtime_error("calculix .dat: unexpected node " + id_text);
    seen[node] = true;
    u.segment<3>(3 * node) << parse_fortran_real(x), parse_fortran_real(y), parse_fortran_real(z);
    ++rows;
  }
  if (rows != n_nodes) throw std::runtime_error("calculix .dat: " + std::to_string(rows) + " of " + std::to_string(n_nodes) + " nodes printed");
  return u;
}

struct CalculixResult {
  Eigen::VectorXd displacement_mm;  // 3n
  double seconds = 0;               // wall time of the ccx run
};

// Runs ccx on the deck in a fresh temporary directory (removed afterwards) and returns the
// nodal displacements. Throws std::runtime_error when ccx is missing, fails, or reports any
// *ERROR or *WARNING (a warning means part of the deck was ignored).
inline CalculixResult run_calculix(const std::string& deck, int n_nodes) {
  namespace fs = std::filesystem;
  if (!fs::exists(kCalculix)) throw std::runtime_error(std::string("CalculiX not found at ") + kCalculix + " (install the calculix-ccx package)");
  std::string pattern = (fs::temp_directory_path() / "cavsim-ccx-XXXXXX").string();
  if (!mkdtemp(pattern.data())) throw std::runtime_error("cannot create a temporary directory for CalculiX");
  struct RemoveOnExit {
    fs::path dir;
    ~RemoveOnExit() {
      std::error_code ignored;
      fs::remove_all(dir, ignored);
    }
  } const cleanup{pattern};
  const fs::path dir = cleanup.dir;
  if (pattern.find('\'') != std::string::npos) throw std::runtime_error("temporary directory name contains a quote: " + pattern);
  {
    std::ofstream inp(dir / "job.inp");
    inp << deck;
    if (!inp.flush()) throw std::runtime_error("cannot write " + (dir / "job.inp").string());
  }
  const std::string command = "cd '" + pattern + "' && OMP_NUM_THREADS=2 " + kCalculix + " -i job > ccx.log 2>&1";
  const auto start = std::chrono::steady_clock::now();
  const int status = std::system(command.c_str());
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  auto slurp = [&](const char* name) {
    std::ifstream file(dir / name);
    std::ostringstream text;
    text << file.rdbuf();
    return text.str();
  };
  const std::string log = slurp("ccx.log");
  if (status == -1 || !WIFEXITED(status) || WEXITSTATUS(status) != 0)
    throw std::runtime_error("ccx failed (status " + std::to_string(status) + "); its output:\n" + log);
  std::string complaints;
  std::istringstream log_lines(log);
  for (std::string line; std::getline(log_lines, line);)
    if (line.find("*ERROR") != std::string::npos || line.find("*WARNING") != std::string::npos) complaints += line + "\n";
  if (!complaints.empty()) throw std::runtime_error("ccx reported:\n" + complaints);
  return {parse_calculix_displacements(slurp("job.dat"), n_nodes), seconds};
}

}  // namespace cavsim::test
