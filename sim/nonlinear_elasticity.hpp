#pragma once
// Finite-strain element models on 4- and 10-node tets. Both reduce to the linear element
// of sim/elasticity.hpp (with the same volumetric treatment) for small displacements.
//  corotational: linear elasticity in the frame that rotates with the material (the
//                paper's model), at every quadrature point: ψ = μ‖S − I‖² + λ/2 tr(S − I)²,
//                S = RᵀF from the polar decomposition, robust for flat or inverted elements
//                (the SVD-based rotation stays proper); exact gradient and Hessian.
//  neohookean:   compressible neo-Hookean, ψ = μ/2 (J^(-2/3) tr C − 3) + U(θ), with the
//                volumetric part on the element mean dilatation θ = v/V (order 2, "mean";
//                pointwise J otherwise), U(θ) = κ/4 (θ² − 1 − 2 ln θ). Exact gradient and
//                Hessian.
#include <Eigen/Core>
#include <string>

#include "layouts/layout.hpp"
#include "mesher/tet_mesh.hpp"
#include "sim/assembly.hpp"
#include "sim/elasticity.hpp"

namespace cavsim {

enum class Model { linear, corotational, neohookean };
// "linear" | "corotational" | "neohookean"; anything else is an InputError naming `option`.
Model parse_model(const std::string& name, const std::string& option = "--model");
std::string model_name(Model model);

// An elastic body of any model: element kernels for internal forces and tangents at a
// displacement u (3n, mm). With Model::linear the force is K u (the element of
// sim/elasticity.hpp): the contact solver then runs the linear model.
class NonlinearBody {
 public:
  NonlinearBody(const TetMesh& mesh, const Material& material, Volumetric volumetric, Model model);

  // Internal force f(u) (3n, N); when tangent is not null, the tangent ∂f/∂u (3n × 3n,
  // the mesh's block pattern); when energy is not null, the strain energy (N·mm). With
  // psd_tangent every element tangent that is not positive semi-definite is replaced by
  // its projection onto that cone (negative eigenvalues set to zero): the sum is then a
  // positive semi-definite approximation of the tangent, for Newton steps from states
  // where the exact one is indefinite. Throws NumericalError on an inverted element, J not
  // positive at a quadrature point (neo-Hookean only; corotational elements survive
  // inversion). A 10-node element may still fold at a node: folded_elements counts those.
  void evaluate(const Eigen::VectorXd& u_mm, Eigen::VectorXd& force_N, SparseMatrix* tangent, double* energy_Nmm = nullptr, bool psd_tangent = false) const;
  // Element-mean Cauchy stress σ = P Fᵀ / J (MPa) at u (6 × elements; a corotational
  // point with J <= 0: the rotated-frame stress P Rᵀ). NumericalError on an inverted
  // neo-Hookean element.
  StressField element_stress(const Eigen::VectorXd& u_mm) const;
  // Elements folded at u (3n, mm): smallest_node_jacobians(mesh, u) not positive.
  int folded_elements(const Eigen::VectorXd& u_mm) const;

  const TetMesh& mesh() const { return *mesh_; }
  Model model() const { return model_; }

  // Element-level evaluation (exposed for finite-difference tests): element force (3N) and
  // tangent (3N × 3N; each skipped when empty) of tet t at nodal displacements ue (3N);
  // returns the element's strain energy (N·mm).
  double element(int t, const Eigen::VectorXd& ue, Eigen::Ref<Eigen::VectorXd> fe, Eigen::Ref<Eigen::MatrixXd> ke) const;
  double element_energy(int t, const Eigen::VectorXd& ue) const;

 private:
  const TetMesh* mesh_;
  Material material_;
  ElasticConstants constants_;
  Volumetric volumetric_;
  Model model_;
  BlockPattern pattern_;
  // Model::linear: K, assembled once (3n × 3n, N/mm, pattern_): its tangent is constant.
  SparseMatrix linear_stiffness_;
};

// Per element (n_tets), the smallest J = det ∂x/∂X over its nodes at displacement u (3n,
// mm): not positive where the element is folded at a node, which its quadrature points do
// not see (a 10-node element's J is cubic; the neo-Hookean kernel tests those points, the
// corotational one none). A diagnostic of converged states: the sharp punch rim folds the
// elements at its corner as it presses deeper.
Eigen::VectorXd smallest_node_jacobians(const TetMesh& mesh, const Eigen::VectorXd& u_mm);

}  // namespace cavsim
