#include "sim/nonlinear_elasticity.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>

#include "layouts/errors.hpp"
#include "sim/parallel_for.hpp"
#include "sim/tet_element.hpp"

namespace cavsim {

Model parse_model(const std::string& name, const std::string& option) {
  if (name == "linear") return Model::linear;
  if (name == "corotational") return Model::corotational;
  if (name == "neohookean") return Model::neohookean;
  throw InputError(option + ": expected linear, corotational or neohookean, got \"" + name + "\"");
}

std::string model_name(Model model) {
  switch (model) {
    case Model::linear: return "linear";
    case Model::corotational: return "corotational";
    case Model::neohookean: return "neohookean";
  }
  return "";
}

namespace {

// Volumetric energy U(θ) = κ/4 (θ² − 1 − 2 ln θ) and its derivatives; U ~ κ/2 (θ−1)² near
// θ = 1 and → ∞ as θ → 0, which keeps elements from collapsing.
struct Volumetric3 {
  double u, du, ddu;
};
Volumetric3 volumetric_energy(double kappa, double theta) {
  return {kappa / 4 * (theta * theta - 1 - 2 * std::log(theta)), kappa / 2 * (theta - 1 / theta), kappa / 2 * (1 + 1 / (theta * theta))};
}

// Neo-Hookean element: energy, force fe (3N) and tangent ke (3N × 3N; skipped when empty).
// The volumetric term acts on groups of quadrature points: all of them (mean dilatation)
// or each one alone (pointwise J).
template <int N>
double neohookean_element(const TetMesh& mesh, int t, const ElasticConstants& c, bool mean, const Eigen::VectorXd& ue,
                          Eigen::Ref<Eigen::VectorXd> fe, Eigen::Ref<Eigen::MatrixXd> ke) {
  const ElementGeometry<N> geo = element_geometry<N>(mesh, t);
  const Eigen::Map<const Eigen::Matrix<double, 3, N>> u(ue.data());
  const bool want_force = fe.size() > 0, want_tangent = ke.size() > 0;
  if (want_force) fe.setZero();
  if (want_tangent) ke.setZero();
  double energy = 0;
  // Per volumetric group: reference volume V, current volume v, dv/du, d²v/du².
  double group_volume = 0, current_volume = 0;
  Eigen::Matrix<double, 3 * N, 1> dv = Eigen::Matrix<double, 3 * N, 1>::Zero();
  Eigen::Matrix<double, 3 * N, 3 * N> d2v = Eigen::Matrix<double, 3 * N, 3 * N>::Zero();
  const int points = static_cast<int>(geo.g.size());
  for (int p = 0; p < points; ++p) {
    const Eigen::Matrix<double, N, 3>& g = geo.g[p];
    const double w = geo.w[p];
    const Eigen::Matrix3d f = Eigen::Matrix3d::Identity() + u * g;
    const double j = f.determinant();
    if (!(j > 0)) throw NumericalError("element " + std::to_string(t) + " inverted (J = " + std::to_string(j) + ")");
    const Eigen::Matrix3d f_inv_t = f.inverse().transpose();
    const double i1 = f.squaredNorm(), jm23 = std::pow(j, -2.0 / 3.0);
    energy += w * c.mu / 2 * (jm23 * i1 - 3);
    // q_a = F⁻ᵀ g_a (current-configuration gradients), p_a = F g_a.
    const Eigen::Matrix<double, 3, N> q = f_inv_t * g.transpose(), pf = f * g.transpose();
    if (want_force) {
      const Eigen::Matrix3d stress = c.mu * jm23 * (f - i1 / 3 * f_inv_t);  // first Piola–Kirchhoff, isochoric
      const Eigen::Matrix<double, 3, N> forces = w * stress * g.transpose();
      fe += Eigen::Map<const Eigen::Matrix<double, 3 * N, 1>>(forces.data());
    }
    if (want_tangent) {
      const double s = w * c.mu * jm23;
      const Eigen::Matrix<double, N, N> gg = g * g.transpose();
      for (int b = 0; b < N; ++b)
        for (int a = 0; a < N; ++a)
          ke.template block<3, 3>(3 * a, 3 * b) +=
              s * (gg(a, b) * Eigen::Matrix3d::Identity() - 2.0 / 3.0 * (pf.col(a) * q.col(b).transpose() + q.col(a) * pf.col(b).transpose()) +
                   2.0 / 9.0 * i1 * q.col(a) * q.col(b).transpose() + i1 / 3 * q.col(b) * q.col(a).transpose());
    }
    group_volume += w;
    current_volume += w * j;
    const Eigen::Matrix<double, 3 * N, 1> qa = w * j * Eigen::Map<const Eigen::Matrix<double, 3 * N, 1>>(q.data());
    dv += qa;
    if (want_tangent)
      for (int b = 0; b < N; ++b)
        for (int a = 0; a < N; ++a)
          d2v.template block<3, 3>(3 * a, 3 * b) += w * j * (q.col(a) * q.col(b).transpose() - q.col(b) * q.col(a).transpose());
    if (mean && p + 1 < points) continue;
    const Volumetric3 vol = volumetric_energy(c.kappa, current_volume / group_volume);
    energy += group_volume * vol.u;
    if (want_force) fe += vol.du * dv;
    if (want_tangent) ke += vol.ddu / group_volume * dv * dv.transpose() + vol.du * d2v;
    group_volume = current_volume = 0;
    dv.setZero();
    d2v.setZero();
  }
  return energy;
}

// Rotation closest to F (polar factor), proper even when F is flat or inverted.
Eigen::Matrix3d polar_rotation(const Eigen::Matrix3d& f) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(f, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d u = svd.matrixU();
  const Eigen::Matrix3d v = svd.matrixV();
  if ((u * v.transpose()).determinant() < 0) u.col(2) = -u.col(2);
  return u * v.transpose();
}

Eigen::Vector3d axial(const Eigen::Matrix3d& a) { return {a(2, 1), a(0, 2), a(1, 0)}; }
Eigen::Matrix3d skew(const Eigen::Vector3d& w) {
  Eigen::Matrix3d m;
  m << 0, -w[2], w[1], w[2], 0, -w[0], -w[1], w[0], 0;
  return m;
}

// Corotated linear elasticity at each quadrature point: ψ = μ‖S − I‖² + λ'/2 tr(S − I)²
// with S = RᵀF the stretch of the polar decomposition F = R S, i.e. linear elasticity in
// the frame that rotates with the material. It has an exact potential, so the tangent is
// the symmetric Hessian: dR = R [w]×, (tr S·I − S) w = axial(RᵀdF − dFᵀR). With the
// mean-dilatation treatment λ' = −2μ/3 and the element carries κ/(2V) (Σ w tr(S − I))².
template <int N>
double corotational_element(const TetMesh& mesh, int t, const ElasticConstants& c, bool mean, const Eigen::VectorXd& ue,
                            Eigen::Ref<Eigen::VectorXd> fe, Eigen::Ref<Eigen::MatrixXd> ke) {
  const ElementGeometry<N> geo = element_geometry<N>(mesh, t);
  const Eigen::Map<const Eigen::Matrix<double, 3, N>> u(ue.data());
  const bool want_force = fe.size() > 0, want_tangent = ke.size() > 0;
  if (want_force) fe.setZero();
  if (want_tangent) ke.setZero();
  const double lambda_point = mean ? -2.0 * c.mu / 3.0 : c.lambda;
  double energy = 0, trace_sum = 0;
  Eigen::Matrix<double, 3 * N, 1> dtrace = Eigen::Matrix<double, 3 * N, 1>::Zero();      // ∂(Σ w tr(S−I))/∂u
  Eigen::Matrix<double, 3 * N, 3 * N> d2trace = Eigen::Matrix<double, 3 * N, 3 * N>::Zero();
  for (size_t p = 0; p < geo.g.size(); ++p) {
    const Eigen::Matrix<double, N, 3>& g = geo.g[p];
    const double w = geo.w[p];
    const Eigen::Matrix3d f = Eigen::Matrix3d::Identity() + u * g;
    const Eigen::Matrix3d r = polar_rotation(f);
    const Eigen::Matrix3d s = r.transpose() * f;
    const double tr = s.trace() - 3;
    energy += w * (c.mu * (f - r).squaredNorm() + lambda_point / 2 * tr * tr);
    const Eigen::Matrix3d stress = 2 * c.mu * (f - r) + lambda_point * tr * r;
    const Eigen::Matrix<double, 3, N> rg = r * g.transpose();  // ∂tr(S)/∂u_a = R g_a
    if (want_force) {
      const Eigen::Matrix<double, 3, N> forces = w * stress * g.transpose();
      fe += Eigen::Map<const Eigen::Matrix<double, 3 * N, 1>>(forces.data());
    }
    trace_sum += w * tr;
    dtrace += w * Eigen::Map<const Eigen::Matrix<double, 3 * N, 1>>(rg.data());
    if (!want_tangent) continue;
    // dR for each unit variation dF = e_j ⊗ e_l. A singular (tr S·I − S) only occurs for
    // inverted elements; drop the rotation variation there (a Gauss–Newton tangent).
    const Eigen::Matrix3d gmat = s.trace() * Eigen::Matrix3d::Identity() - 0.5 * (s + s.transpose());
    const bool invertible = std::abs(gmat.determinant()) > 1e-12;
    const Eigen::Matrix3d g_inv = invertible ? Eigen::Matrix3d(gmat.inverse()) : Eigen::Matrix3d::Zero();
    std::array<Eigen::Matrix3d, 9> dr, dp;  // index 3 j + l
    for (int j = 0; j < 3; ++j)
      for (int l = 0; l < 3; ++l) {
        Eigen::Matrix3d df = Eigen::Matrix3d::Zero();
        df(j, l) = 1;
        const Eigen::Matrix3d rdf = r.transpose() * df;
        dr[3 * j + l] = r * skew(g_inv * axial(rdf - rdf.transpose()));
        dp[3 * j + l] = 2 * c.mu * (df - dr[3 * j + l]) + lambda_point * (r(j, l) * r + tr * dr[3 * j + l]);
      }
    for (int b = 0; b < N; ++b)
      for (int j = 0; j < 3; ++j) {
        // Variation of P and of R for δu_b = e_j: Σ_l g_bl dP[j,l], Σ_l g_bl dR[j,l].
        Eigen::Matrix3d dp_b = Eigen::Matrix3d::Zero(), dr_b = Eigen::Matrix3d::Zero();
        for (int l = 0; l < 3; ++l) {
          dp_b += g(b, l) * dp[3 * j + l];
          dr_b += g(b, l) * dr[3 * j + l];
        }
        const Eigen::Matrix<double, 3, N> column = w * dp_b * g.transpose(), trace_column = w * dr_b * g.transpose();
        ke.col(3 * b + j) += Eigen::Map<const Eigen::Matrix<double, 3 * N, 1>>(column.data());
        d2trace.col(3 * b + j) += Eigen::Map<const Eigen::Matrix<double, 3 * N, 1>>(trace_column.data());
      }
  }
  if (mean) {
    const double k_over_v = c.kappa / geo.volume;
    energy += k_over_v / 2 * trace_sum * trace_sum;
    if (want_force) fe += k_over_v * trace_sum * dtrace;
    if (want_tangent) ke += k_over_v * (dtrace * dtrace.transpose() + trace_sum * d2trace);
  }
  return energy;
}

Eigen::VectorXd gather(const TetMesh& mesh, int t, const Eigen::VectorXd& u) {
  const int n = mesh.nodes_per_tet();
  Eigen::VectorXd ue(3 * n);
  for (int a = 0; a < n; ++a) ue.segment<3>(3 * a) = u.segment<3>(3 * mesh.tets(a, t));
  return ue;
}

// Element-mean Cauchy stress of either model: first Piola–Kirchhoff P at each point (its
// volumetric part from the element mean when `mean`), then σ = P Fᵀ / J, volume-averaged.
// A corotational point may be inverted (J <= 0), where P Fᵀ / J is no stress: there the
// stress of the rotated frame, P Rᵀ = R σ_lin(S) Rᵀ, which stays finite.
template <int N>
Eigen::Matrix3d finite_strain_mean_stress(const TetMesh& mesh, int t, const ElasticConstants& c, bool mean, Model model, const Eigen::VectorXd& ue) {
  const ElementGeometry<N> geo = element_geometry<N>(mesh, t);
  const Eigen::Map<const Eigen::Matrix<double, 3, N>> u(ue.data());
  const int points = static_cast<int>(geo.g.size());
  std::array<Eigen::Matrix3d, 4> f;
  double volume_measure = 0;  // Σ w J (neo-Hookean) or Σ w tr(S − I) (corotational)
  for (int p = 0; p < points; ++p) {
    f[p] = Eigen::Matrix3d::Identity() + u * geo.g[p];
    volume_measure += geo.w[p] * (model == Model::neohookean ? f[p].determinant() : (polar_rotation(f[p]).transpose() * f[p]).trace() - 3);
  }
  const double element_measure = volume_measure / geo.volume;
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  for (int p = 0; p < points; ++p) {
    const double j = f[p].determinant();
    if (model == Model::neohookean) {
      if (!(j > 0) || !(element_measure > 0)) throw NumericalError("element " + std::to_string(t) + " inverted (J = " + std::to_string(j) + "): no stress");
      const Eigen::Matrix3d f_inv_t = f[p].inverse().transpose();
      const double theta = mean ? element_measure : j;
      const Eigen::Matrix3d piola =
          c.mu * std::pow(j, -2.0 / 3.0) * (f[p] - f[p].squaredNorm() / 3 * f_inv_t) + volumetric_energy(c.kappa, theta).du * j * f_inv_t;
      sum += geo.w[p] * piola * f[p].transpose() / j;
      continue;
    }
    const Eigen::Matrix3d r = polar_rotation(f[p]);
    const double tr = (r.transpose() * f[p]).trace() - 3;
    const Eigen::Matrix3d piola = 2 * c.mu * (f[p] - r) + (mean ? -2.0 * c.mu / 3.0 * tr + c.kappa * element_measure : c.lambda * tr) * r;
    sum += geo.w[p] * (j > 0 ? Eigen::Matrix3d(piola * f[p].transpose() / j) : Eigen::Matrix3d(piola * r.transpose()));
  }
  return sum / geo.volume;
}

}  // namespace

StressField NonlinearBody::element_stress(const Eigen::VectorXd& u) const {
  if (model_ == Model::linear) return linear_element_stress(*mesh_, material_, volumetric_, u);
  const bool mean = volumetric_ == Volumetric::mean && mesh_->order == 2;
  StressField stress(6, mesh_->tet_count());
  parallel_for(mesh_->tet_count(), [&](int t) {
    const Eigen::VectorXd ue = gather(*mesh_, t, u);
    stress.col(t) = voigt(mesh_->order == 1 ? finite_strain_mean_stress<4>(*mesh_, t, constants_, false, model_, ue)
                                            : finite_strain_mean_stress<10>(*mesh_, t, constants_, mean, model_, ue));
  });
  return stress;
}

Eigen::VectorXd smallest_node_jacobians(const TetMesh& mesh, const Eigen::VectorXd& u) {
  Eigen::VectorXd smallest(mesh.tet_count());
  parallel_for(mesh.tet_count(), [&](int t) {
    const Eigen::VectorXd ue = gather(mesh, t, u);
    smallest[t] = mesh.order == 1 ? smallest_node_jacobian<4>(mesh, t, ue) : smallest_node_jacobian<10>(mesh, t, ue);
  });
  return smallest;
}

int NonlinearBody::folded_elements(const Eigen::VectorXd& u) const {
  const Eigen::VectorXd j = smallest_node_jacobians(*mesh_, u);
  return static_cast<int>(std::count_if(j.begin(), j.end(), [](double value) { return !(value > 0); }));
}

NonlinearBody::NonlinearBody(const TetMesh& mesh, const Material& material, Volumetric volumetric, Model model)
    : mesh_(&mesh), material_(material), constants_(elastic_constants(material)), volumetric_(volumetric), model_(model), pattern_(block_pattern(mesh)) {
  if (model != Model::linear) return;
  SparseMatrix stiffness = assemble_stiffness(mesh, pattern_, material, volumetric);
  linear_stiffness_.swap(stiffness);  // not assigned: Eigen 3.4 would copy the returned matrix
}

double NonlinearBody::element(int t, const Eigen::VectorXd& ue, Eigen::Ref<Eigen::VectorXd> fe, Eigen::Ref<Eigen::MatrixXd> ke) const {
  const bool mean = volumetric_ == Volumetric::mean;
  if (model_ == Model::linear) {
    const Eigen::MatrixXd k = element_stiffness(*mesh_, t, constants_, volumetric_);
    const Eigen::VectorXd f = k * ue;
    if (fe.size()) fe = f;
    if (ke.size()) ke = k;
    return 0.5 * ue.dot(f);
  }
  if (model_ == Model::neohookean)
    return mesh_->order == 1 ? neohookean_element<4>(*mesh_, t, constants_, mean, ue, fe, ke) : neohookean_element<10>(*mesh_, t, constants_, mean, ue, fe, ke);
  return mesh_->order == 1 ? corotational_element<4>(*mesh_, t, constants_, mean, ue, fe, ke) : corotational_element<10>(*mesh_, t, constants_, mean, ue, fe, ke);
}

double NonlinearBody::element_energy(int t, const Eigen::VectorXd& ue) const {
  Eigen::VectorXd no_force;
  Eigen::MatrixXd no_tangent;
  return element(t, ue, no_force, no_tangent);
}

namespace {
// Replaces a symmetric matrix by its nearest positive semi-definite one. The LDLᵀ
// inertia test is cheap; the eigen-decomposition runs only on indefinite elements.
void project_to_psd(Eigen::Ref<Eigen::MatrixXd> k) {
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(k);
  const Eigen::VectorXd d = ldlt.vectorD();
  if (d.minCoeff() >= -1e-12 * d.cwiseAbs().maxCoeff()) return;
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(k);
  k = eigen.eigenvectors() * eigen.eigenvalues().cwiseMax(0.0).asDiagonal() * eigen.eigenvectors().transpose();
}
}  // namespace

void NonlinearBody::evaluate(const Eigen::VectorXd& u, Eigen::VectorXd& force, SparseMatrix* tangent, double* energy, bool psd_tangent) const {
  if (model_ == Model::linear) {
    // Every element stiffness is positive semi-definite: the projection leaves K as it is.
    force = linear_stiffness_ * u;
    if (tangent) *tangent = linear_stiffness_;
    if (energy) *energy = 0.5 * u.dot(force);
    return;
  }
  std::vector<double> element_energies(energy ? mesh_->tet_count() : 0);
  const ElementKernel kernel = [&](int t, Eigen::Ref<Eigen::MatrixXd> ke, Eigen::Ref<Eigen::VectorXd> fe) {
    const double e = element(t, gather(*mesh_, t, u), fe, ke);
    if (energy) element_energies[t] = e;
    if (psd_tangent && ke.size()) project_to_psd(ke);
  };
  assemble(*mesh_, pattern_, kernel, tangent, &force);
  // Summed in element order, whatever the thread schedule: the line search compares
  // energies that differ in their last digits.
  if (energy) *energy = std::accumulate(element_energies.begin(), element_energies.end(), 0.0);
}

}  // namespace cavsim
