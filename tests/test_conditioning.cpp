// The spectrum estimate of a constrained stiffness against a dense eigensolver.
#include <catch2/catch.hpp>
#include <Eigen/Eigenvalues>

#include "sim/linear_static.hpp"
#include "test_support.hpp"

using namespace cavsim;

TEST_CASE("extreme eigenvalues of the free stiffness match a dense eigensolver") {
  Layout layout = test::block_with_sphere(10, 2, 1.0, 0.45);
  layout.mesh.order = 1;
  layout.mesh.size_mm = layout.mesh.surface_size_mm = 3;
  layout.mesh.cavity_size_mm = 1.5;
  const TetMesh mesh = test::mesh_of(layout);
  const LinearBody body = make_linear_body(mesh, layout.material, Volumetric::full);
  const std::vector<int> fixed = bottom_dofs(mesh);
  const ConstrainedSystem system(body.stiffness, fixed);
  const ConstrainedSystem::Spectrum estimate = system.spectrum(400);

  std::vector<bool> is_fixed(body.stiffness.rows(), false);
  for (int d : fixed) is_fixed[d] = true;
  std::vector<int> free;
  for (int d = 0; d < body.stiffness.rows(); ++d)
    if (!is_fixed[d]) free.push_back(d);
  const Eigen::MatrixXd full = Eigen::MatrixXd(body.stiffness);
  Eigen::MatrixXd reduced(free.size(), free.size());
  for (size_t j = 0; j < free.size(); ++j)
    for (size_t i = 0; i < free.size(); ++i) reduced(i, j) = full(free[i], free[j]);
  INFO("free DOFs " << free.size());
  const Eigen::VectorXd eigenvalues = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(reduced, Eigen::EigenvaluesOnly).eigenvalues();
  // The two lowest modes (the block sliding along x or y) nearly coincide: the estimate
  // converges to their cluster, [λ1, λ2].
  INFO("lowest " << eigenvalues[0] << ", " << eigenvalues[1] << ", " << eigenvalues[2]);
  CHECK(estimate.lambda_min >= eigenvalues[0] * (1 - 1e-12));
  CHECK(estimate.lambda_min <= eigenvalues[1] * (1 + 1e-9));
  CHECK(estimate.lambda_max == Approx(eigenvalues.maxCoeff()).epsilon(0.02));  // power iteration: a lower bound that converges slowly
  CHECK(estimate.lambda_max <= eigenvalues.maxCoeff() * (1 + 1e-12));
}
