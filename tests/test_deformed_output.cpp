// Reports: stress recovery against a uniform-strain closed form, the deformed-mesh files with their fields, CSV fields, the time-series plot, map statistics.
#include <catch2/catch.hpp>
#include <unistd.h>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include "mesher/tet_shape.hpp"
#include "reports/deformed_output.hpp"
#include "reports/output_files.hpp"
#include "reports/sweep_report.hpp"
#include "reports/trace_plot.hpp"
#include "sim/nonlinear_elasticity.hpp"
#include "test_support.hpp"

using namespace cavsim;

namespace {
std::string read(const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// u = ε x for a symmetric ε: a uniform strain.
Eigen::VectorXd uniform_strain_field(const TetMesh& mesh, const Eigen::Matrix3d& strain) {
  Eigen::VectorXd u(3 * mesh.node_count());
  for (int v = 0; v < mesh.node_count(); ++v) u.segment<3>(3 * v) = strain * mesh.nodes_mm.col(v);
  return u;
}
TetMesh block_mesh() {
  Layout layout = test::block_with_sphere(6, 1, 1.0, 0.45);
  layout.mesh.size_mm = layout.mesh.surface_size_mm = 2;
  layout.mesh.cavity_size_mm = 0.8;
  return test::mesh_of(layout);
}
}  // namespace

TEST_CASE("stress of a uniform strain is Hooke's law in every element", "[sim][stress]") {
  const TetMesh mesh = block_mesh();
  const Material material{1.0, 0.45};
  const ElasticConstants c = elastic_constants(material);
  Eigen::Matrix3d strain;
  strain << 1e-3, 2e-4, -1e-4, 2e-4, -5e-4, 3e-4, -1e-4, 3e-4, 8e-4;
  const Eigen::Matrix3d hooke = 2 * c.mu * strain + c.lambda * strain.trace() * Eigen::Matrix3d::Identity();
  const Eigen::Matrix<double, 6, 1> expected = voigt(hooke);
  const Eigen::VectorXd u = uniform_strain_field(mesh, strain);
  for (Volumetric volumetric : {Volumetric::full, Volumetric::mean}) {
    const StressField linear = linear_element_stress(mesh, material, volumetric, u);
    CHECK((linear.colwise() - expected).cwiseAbs().maxCoeff() < 1e-12 * expected.norm());
    // Finite-strain models agree with Hooke's law to first order in the strain.
    for (Model model : {Model::neohookean, Model::corotational}) {
      const StressField s = NonlinearBody(mesh, material, volumetric, model).element_stress(u);
      INFO(model_name(model));
      CHECK((s.colwise() - expected).cwiseAbs().maxCoeff() < 5e-3 * expected.norm());
    }
  }
}

TEST_CASE("deformed mesh files: VTU and gmsh views with displacement and stress", "[reports]") {
  const TetMesh mesh = block_mesh();
  Eigen::Matrix3d strain = Eigen::Matrix3d::Zero();
  strain(0, 0) = 0.01;
  const Eigen::VectorXd u = uniform_strain_field(mesh, strain);
  const StressField stress = linear_element_stress(mesh, {1.0, 0.45}, Volumetric::mean, u);
  const std::string dir = std::filesystem::temp_directory_path().string() + "/cavsim-deformed-test-" + std::to_string(::getpid());
  std::filesystem::create_directories(dir);
  write_deformed_mesh(dir + "/d.vtu", mesh, u, stress);
  const std::string vtu = read(dir + "/d.vtu");
  CHECK(vtu.find("NumberOfPoints=\"" + std::to_string(mesh.node_count()) + "\"") != std::string::npos);
  CHECK(vtu.find("Name=\"displacement_mm\"") != std::string::npos);
  CHECK(vtu.find("Name=\"von_mises_MPa\"") != std::string::npos);
  // The uniform 1 % stretch along x: J = 1.01 at every node of every element.
  std::istringstream node_j(vtu.substr(vtu.find('>', vtu.find("Name=\"smallest_node_J\"")) + 1));
  int j_values = 0;
  for (double j = 0; j_values < mesh.tet_count() && node_j >> j; ++j_values) CHECK(j == Approx(1.01).epsilon(1e-9));
  CHECK(j_values == mesh.tet_count());
  // The stress tensor in VTK's symmetric order XX YY ZZ XY YZ XZ: a pure xy shear fills the
  // fourth component alone (σxy = 2μ ε_xy).
  Eigen::Matrix3d shear = Eigen::Matrix3d::Zero();
  shear(0, 1) = shear(1, 0) = 0.005;
  const Eigen::VectorXd u_shear = uniform_strain_field(mesh, shear);
  write_deformed_mesh(dir + "/shear.vtu", mesh, u_shear, linear_element_stress(mesh, {1.0, 0.45}, Volumetric::mean, u_shear));
  const std::string sheared = read(dir + "/shear.vtu");
  std::istringstream cells(sheared.substr(sheared.find('>', sheared.find("Name=\"stress_MPa\"")) + 1));
  double component[6];
  for (double& c : component) cells >> c;
  const double shear_modulus = 1.0 / (2 * 1.45);
  for (int k : {0, 1, 2, 4, 5}) CHECK(component[k] == Approx(0).margin(1e-12));
  CHECK(component[3] == Approx(2 * shear_modulus * 0.005).epsilon(1e-9));

  write_deformed_mesh(dir + "/d.msh", mesh, u, stress);
  std::istringstream msh(read(dir + "/d.msh"));
  std::string line;
  while (std::getline(msh, line) && line != "$NodeData") {
  }
  for (int i = 0; i < 8; ++i) std::getline(msh, line);  // view header: up to the entity count
  CHECK(std::stoi(line) == mesh.node_count());
  int id = 0;
  double ux = 0, uy = 0, uz = 0;
  msh >> id >> ux >> uy >> uz;
  CHECK(ux == Approx(0.01 * mesh.nodes_mm(0, id - 1)).margin(1e-9));
  CHECK(uy == 0);

  CHECK_THROWS_AS(write_deformed_mesh(dir + "/d.txt", mesh, u, stress), InputError);
  CHECK(!std::filesystem::exists(dir + "/d.txt"));
  // Uniaxial strain 1 %: σxx = (λ + 2μ) ε, von Mises |σxx − σyy| = 2μ ε.
  const double mu = 1.0 / (2 * 1.45);
  CHECK(von_mises(stress).maxCoeff() == Approx(2 * mu * 0.01).epsilon(1e-9));
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
}

TEST_CASE("deformed mesh files: smallest_node_J is the element's smallest J over its nodes", "[reports]") {
  // Two reference 10-node tets, the second shifted by 2 along x; in the first the mid node of
  // edge 0-1 moves to m = 0.2 along the edge, so its corner 0 has J = 4m - 1 = -0.2 (its
  // other nodes more); the second keeps J = 1.
  TetMesh mesh;
  mesh.order = 2;
  const Eigen::Matrix3Xd tet = tet_reference_nodes(2);
  mesh.nodes_mm.resize(3, 20);
  mesh.nodes_mm << tet, tet;
  mesh.nodes_mm.row(0).tail(10).array() += 2;
  mesh.tets.resize(10, 2);
  for (int a = 0; a < 10; ++a) mesh.tets(a, 0) = a, mesh.tets(a, 1) = 10 + a;
  Eigen::VectorXd u = Eigen::VectorXd::Zero(60);
  u[3 * 4] = 0.2 - 0.5;
  const StressField stress = StressField::Zero(6, 2);
  const std::string dir = std::filesystem::temp_directory_path().string() + "/cavsim-node-j-test-" + std::to_string(::getpid());
  std::filesystem::create_directories(dir);
  write_deformed_mesh(dir + "/j.vtu", mesh, u, stress);
  const std::string vtu = read(dir + "/j.vtu");
  std::istringstream vtu_j(vtu.substr(vtu.find('>', vtu.find("Name=\"smallest_node_J\"")) + 1));
  double first = 0, second = 0;
  vtu_j >> first >> second;
  CHECK(first == Approx(-0.2).epsilon(1e-12));
  CHECK(second == Approx(1.0).epsilon(1e-12));
  write_deformed_mesh(dir + "/j.msh", mesh, u, stress);
  const std::string msh = read(dir + "/j.msh");
  std::istringstream msh_view(msh.substr(msh.find("\"smallest_node_J\"")));
  std::string line;
  for (int i = 0; i < 7; ++i) std::getline(msh_view, line);  // name, tags: up to the entity count
  CHECK(std::stoi(line) == 2);
  int id = 0;
  msh_view >> id >> first;
  CHECK(id == 1);
  CHECK(first == Approx(-0.2).epsilon(1e-12));
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
}

TEST_CASE("csv_field quotes a field with a comma, a quote or a line break (RFC 4180)", "[reports]") {
  CHECK(csv_field("press-1.csv") == "press-1.csv");
  CHECK(csv_field("a,b.csv") == "\"a,b.csv\"");
  CHECK(csv_field("say \"hi\"") == "\"say \"\"hi\"\"\"");
  CHECK(csv_field("two\nlines") == "\"two\nlines\"");
  CHECK(csv_field("") == "");
}

TEST_CASE("a time-series plot of many samples draws a one-sample peak and ends at the last sample", "[reports]") {
  // 10 000 samples, thinned to about 800 buckets: the peak (5 at sample 4321) is the curve's
  // top (y = 30, the plot's top edge) and the last sample is at the plot's right edge (x = 460).
  std::vector<double> t(10000), v(10000, 0.0);
  for (size_t i = 0; i < t.size(); ++i) t[i] = 0.01 * static_cast<double>(i);
  v[4321] = 5;
  v.back() = 1;
  const std::string svg = time_series_svg("peak", "uL", t, {Curve{"a", v}}, -1);
  const size_t begin = svg.find("points=\"") + 8, end = svg.find('"', begin);
  std::istringstream points(svg.substr(begin, end - begin));
  double x = 0, y = 0, top = 1e9, last_x = 0, last_y = 0;
  char comma = 0;
  int count = 0;
  while (points >> x >> comma >> y) top = std::min(top, y), last_x = x, last_y = y, ++count;
  const int buckets = (10000 + 12 - 1) / 12;  // of 10000 / 800 = 12 samples: two points each at most, and the last sample
  CHECK(count <= 2 * buckets + 1);
  CHECK(count >= buckets);
  CHECK(top == Approx(30.0));
  CHECK(last_x == Approx(460.0));
  CHECK(last_y == Approx(30 + (5 - 1) / 5.0 * 190).margin(0.05));
}

TEST_CASE("map statistics leave out and count the points where a map is infinite", "[reports]") {
  // Two points on the body; at the second no cavity responds: the force it takes to be
  // detected, and the bounds, are infinite there.
  const Layout layout = test::block_with_sphere(6, 1, 1.0, 0.45);
  SensingMap map;
  map.nx = 2, map.ny = 1;
  map.on_body = {1, 1}, map.identifiable = {1, 1};
  map.compression_uL_per_N = {{2.0, 0.0}};
  map.total_uL_per_N = {2.0, 0.0};
  const double inf = std::numeric_limits<double>::infinity();
  map.min_detectable_force_N = {0.5, inf};
  map.position_bound_mm = {1.0, inf};
  map.force_bound_percent = {3.0, inf};
  for (const MapLayer& layer : sensing_layers(layout, map)) {
    const nlohmann::json stats = layer_statistics(layer);
    INFO(layer.key);
    const bool infinite_at_second = layer.key == "min_detectable_force_N" || layer.key == "position_bound_mm" || layer.key == "force_bound_percent";
    CHECK(stats["infinite_points"] == (infinite_at_second ? 1 : 0));
    CHECK(stats["valid_points"] == (infinite_at_second ? 1 : 2));
    CHECK(std::isfinite(stats["worst"].get<double>()));
  }
}
