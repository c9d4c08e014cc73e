#include "sim/nonlinear_static.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <string>

#include "layouts/errors.hpp"
#include "sim/cavity_volume.hpp"

namespace cavsim {

namespace {

// Solves tangent systems whose constrained DOF set changes between calls, on one sparsity
// pattern: constrained rows and columns are replaced by the identity (their entries kept
// as explicit zeros), so the symbolic factorisation is computed once.
class FixedPatternSolver {
 public:
  explicit FixedPatternSolver(const SparseMatrix& pattern) {
    const int n = static_cast<int>(pattern.rows());
    std::vector<int> outer(n + 1, 0), group(n);
    for (int col = 0; col < n; ++col) {
      group[col] = col / 3;
      for (SparseMatrix::InnerIterator it(pattern, col); it; ++it)
        if (it.row() >= col) inner_.push_back(it.row());
      outer[col + 1] = static_cast<int>(inner_.size());
    }
    lower_ = Eigen::Map<const SparseMatrix>(n, n, static_cast<int>(inner_.size()), outer.data(), inner_.data(), std::vector<double>(inner_.size(), 1.0).data());
    solver_.analyze_pattern(lower_, group);
  }

  // Solves (K + shift·diag|K|) du = rhs with du fixed to `prescribed` on DOFs where
  // constrained is true. A positive shift regularises an indefinite tangent.
  Eigen::VectorXd solve(const SparseMatrix& k, const std::vector<bool>& constrained, const Eigen::VectorXd& rhs, const Eigen::VectorXd& prescribed,
                        double shift = 0) {
    const int n = static_cast<int>(k.rows());
    Eigen::VectorXd b = rhs;
    for (int col = 0; col < n; ++col) {
      if (!constrained[col] || prescribed[col] == 0) continue;
      for (SparseMatrix::InnerIterator it(k, col); it; ++it) b[it.row()] -= it.value() * prescribed[col];
    }
    for (int col = 0; col < n; ++col) {
      double* value = lower_.valuePtr() + lower_.outerIndexPtr()[col];
      SparseMatrix::InnerIterator it(k, col);
      while (it && it.row() < col) ++it;
      for (int p = lower_.outerIndexPtr()[col]; p < lower_.outerIndexPtr()[col + 1]; ++p, ++it, ++value) {
        const int row = lower_.innerIndexPtr()[p];
        *value = constrained[row] || constrained[col] ? (row == col ? 1.0 : 0.0) : it.value() * (row == col ? 1 + shift : 1.0);
      }
      if (constrained[col]) b[col] = prescribed[col];
    }
    solver_.factorize(lower_);
    return solver_.solve(b);
  }

 private:
  std::vector<int> inner_;
  SparseMatrix lower_;
  SparseSpdSolver solver_;
};

struct PunchState {
  double depth_mm = 0;
  Eigen::VectorXd u;
  std::vector<int> contact;  // active touch-surface nodes
  std::map<int, Eigen::Vector2d> stuck_xy_mm;  // bonded contact: each contact node's x, y displacement since it touched
};

std::vector<int> touch_nodes(const TetMesh& mesh) {
  std::vector<int> nodes(mesh.touch_surface.triangles.data(), mesh.touch_surface.triangles.data() + mesh.touch_surface.triangles.size());
  std::sort(nodes.begin(), nodes.end());
  nodes.erase(std::unique(nodes.begin(), nodes.end()), nodes.end());
  return nodes;
}

class PunchSolver {
 public:
  PunchSolver(const NonlinearBody& body, const Vec2& center, const RigidIndenter& indenter, const NewtonSettings& settings)
      : body_(body), mesh_(body.mesh()), center_(center), indenter_(indenter), radius_(indenter.radius_mm), settings_(settings), touch_(touch_nodes(mesh_)) {
    const int n = 3 * mesh_.node_count();
    is_bottom_.assign(n, false);
    for (int dof : bottom_dofs(mesh_)) is_bottom_[dof] = true;
    top_z_ = mesh_.nodes_mm.row(2).maxCoeff();
    size_mm_ = (mesh_.nodes_mm.rowwise().maxCoeff() - mesh_.nodes_mm.rowwise().minCoeff()).maxCoeff();
    spacing_.assign(mesh_.node_count(), size_mm_);
    const auto& tris = mesh_.touch_surface.triangles;
    for (int t = 0; t < tris.cols(); ++t)
      for (int k = 0; k < 3; ++k) {
        const int a = tris(k, t), b = tris((k + 1) % 3, t);
        const double edge = (mesh_.nodes_mm.col(a) - mesh_.nodes_mm.col(b)).norm();
        for (int v : {a, b}) spacing_[v] = std::min(spacing_[v], edge);
        if (tris.rows() == 6) spacing_[tris(3 + k, t)] = std::min(spacing_[tris(3 + k, t)], edge / 2);
      }
    in_footprint_.assign(mesh_.node_count(), false);
    for (int v : nodes_under_punch(mesh_, center_, radius_)) in_footprint_[v] = true;
    ring_.resize(mesh_.node_count());
    for (int t = 0; t < tris.cols(); ++t)
      for (int i = 0; i < tris.rows(); ++i)
        for (int j = 0; j < tris.rows(); ++j) ring_[tris(i, t)].push_back(tris(j, t));
    for (auto& ring : ring_) {
      std::sort(ring.begin(), ring.end());
      ring.erase(std::unique(ring.begin(), ring.end()), ring.end());
    }
    body_.evaluate(Eigen::VectorXd::Zero(n), force_, &tangent_);
    solver_ = std::make_unique<FixedPatternSolver>(tangent_);
  }

  int iterations = 0, steps = 0;
  double residual = 0;

  // Moves the punch from state.depth_mm to `depth`, in adaptive increments.
  void press_to(PunchState& state, double depth) {
    double step = depth - state.depth_mm;
    PunchState previous = state;
    while (std::abs(depth - state.depth_mm) > 1e-14 * std::max(1.0, std::abs(depth))) {
      if (++attempts_ > settings_.max_depth_steps)
        throw NumericalError("nonlinear indent: no convergence within " + std::to_string(settings_.max_depth_steps) + " depth steps (reached " +
                             std::to_string(state.depth_mm) + " of " + std::to_string(depth) + " mm)");
      const double target = std::abs(depth - state.depth_mm) < std::abs(step) ? depth : state.depth_mm + step;
      PunchState trial = state;
      // Predictor: extrapolate the last increment's displacement.
      if (previous.depth_mm != state.depth_mm)
        trial.u += (target - state.depth_mm) / (state.depth_mm - previous.depth_mm) * (state.u - previous.u);
      trial.depth_mm = target;
      int used = 0;
      if (equilibrate_with_contact(trial, used)) {
        previous = state;
        state = trial;
        ++steps;
        if (used <= 4) step *= 1.5;  // easy step: lengthen
      } else {
        step *= 0.5;
      }
    }
  }

  double punch_force(const PunchState& state) {
    body_.evaluate(state.u, force_, nullptr);
    double force = 0;
    for (int v : state.contact) force -= force_[3 * v + 2];
    return force;
  }

  // Where the undeformed surface overlaps the indenter at `depth` (a sharp flat punch: its
  // footprint, whatever the depth).
  std::vector<int> initial_contact(double depth) const {
    if (indenter_.sharp()) return nodes_under_punch(mesh_, center_, radius_);
    std::vector<int> nodes;
    for (int v : touch_) {
      const double r = radial_mm(mesh_.nodes_mm.col(v));
      if (r < radius_ && mesh_.nodes_mm(2, v) > top_z_ - depth + indenter_.height_mm(r)) nodes.push_back(v);
    }
    return nodes;
  }

  // The smallest depth at which the undeformed surface touches the indenter.
  double first_touch_depth() const {
    double depth = indenter_.sharp() ? 0.0 : 1e300;
    if (!indenter_.sharp())
      for (int v : touch_)
        if (const double r = radial_mm(mesh_.nodes_mm.col(v)); r < radius_) depth = std::min(depth, indenter_.height_mm(r) + top_z_ - mesh_.nodes_mm(2, v));
    return depth;
  }

 private:
  double radial_mm(const Eigen::Vector3d& x) const { return std::hypot(x[0] - center_[0], x[1] - center_[1]); }

  // Height of the indenter surface over its lowest point where contact node v now is.
  double surface_height_mm(int v, const Eigen::VectorXd& u) const {
    if (indenter_.sharp()) return 0.0;
    const Eigen::Vector3d x = mesh_.nodes_mm.col(v) + u.segment<3>(3 * v);
    return indenter_.height_mm(std::min(radial_mm(x), radius_));
  }

  // Newton for a fixed contact set, then contact updates; false when Newton fails.
  bool equilibrate_with_contact(PunchState& state, int& used) {
    if (state.contact.empty()) {
      state.contact = initial_contact(state.depth_mm);
      for (int v : state.contact) state.stuck_xy_mm[v] = state.u.segment<2>(3 * v);
    }
    for (int update = 0; update <= settings_.max_contact_updates; ++update) {
      if (!newton(state, used)) return false;
      if (!update_contact(state)) return true;
    }
    return false;
  }

  // Releases contact nodes under tension or slid past the rim, adds free nodes that
  // penetrate the punch. Returns true when the set changed.
  //  - Tension is judged on a node's patch (itself and its touch-surface neighbours): a
  //    quadratic triangle gives corner nodes reactions of either sign even under a uniform
  //    compressive pressure, so a single node's reaction cannot decide.
  //  - Only nodes of the undeformed footprint touch the face (see below).
  //  - A contact node may slide up to a quarter of its node spacing beyond the rim before
  //    it is released: without this band the node on a sharp rim alternates forever.
  bool update_contact(PunchState& state) {
    std::vector<bool> active(mesh_.node_count(), false);
    for (int v : state.contact) active[v] = true;
    const double plane = top_z_ - state.depth_mm, tolerance = 1e-9 * size_mm_;
    std::vector<int> next;
    bool changed = false;
    for (int v : touch_) {
      const Eigen::Vector3d x = mesh_.nodes_mm.col(v) + state.u.segment<3>(3 * v);
      const double r = std::hypot(x[0] - center_[0], x[1] - center_[1]);
      bool keep = false;
      if (active[v] && indenter_.bonded) {
        keep = true;  // bonded: a node that touched stays, and stays where it touched
      } else if (active[v]) {
        double patch_compression = 0;
        for (int w : ring_[v])
          if (active[w]) patch_compression -= force_[3 * w + 2];
        const double reach = indenter_.sharp() ? radius_ + 0.25 * spacing_[v] : radius_;
        keep = r <= reach && patch_compression >= 0;
      } else if (indenter_.sharp()) {
        // A footprint node back above the punch face penetrates it. Nodes from outside the
        // footprint that wrap around the rim at large depth meet the punch's side wall,
        // which is not a contact surface here: pressing them onto the face would be wrong.
        keep = in_footprint_[v] && r <= radius_ && x[2] > plane + tolerance;
      } else {
        keep = r < radius_ && x[2] > plane + indenter_.height_mm(r) + tolerance;
      }
      if (keep) next.push_back(v);
      if (keep && !active[v] && indenter_.bonded) state.stuck_xy_mm[v] = state.u.segment<2>(3 * v);
      changed |= keep != active[v];
    }
    state.contact = next;
    return changed;
  }

  bool newton(PunchState& state, int& used) {
    const int n = 3 * mesh_.node_count();
    std::vector<bool> constrained = is_bottom_;
    Eigen::VectorXd target = Eigen::VectorXd::Zero(n);
    const double plane = top_z_ - state.depth_mm;
    for (int v : state.contact) {
      if (is_bottom_[3 * v + 2]) continue;
      constrained[3 * v + 2] = true;
      // A curved indenter: the node follows the surface at the radius it had when this
      // Newton solve began; the contact update repeats until that is consistent.
      target[3 * v + 2] = plane + surface_height_mm(v, state.u) - mesh_.nodes_mm(2, v);
      if (!indenter_.bonded) continue;
      for (int k = 0; k < 2; ++k) {
        constrained[3 * v + k] = true;
        target[3 * v + k] = state.stuck_xy_mm.at(v)[k];
      }
    }
    try {
      body_.evaluate(state.u, force_, &tangent_);
    } catch (const NumericalError&) {
      return false;
    }
    for (int it = 0; it < settings_.max_iterations; ++it) {
      ++iterations;
      ++used;
      Eigen::VectorXd prescribed = Eigen::VectorXd::Zero(n);
      for (int dof = 0; dof < n; ++dof)
        if (constrained[dof]) prescribed[dof] = target[dof] - state.u[dof];
      // An indefinite tangent (large compression near the rim) is regularised by a growing
      // diagonal shift; Newton then converges more slowly but to the same equilibrium.
      Eigen::VectorXd du;
      for (double shift : {0.0, 1e-6, 1e-4, 1e-2, 1.0}) {
        try {
          du = solver_->solve(tangent_, constrained, -force_, prescribed, shift);
          break;
        } catch (const NumericalError&) {
          du.resize(0);
        }
      }
      if (du.size() == 0) return false;
      const double before = free_norm(force_, constrained);
      // Backtracking on the free-DOF residual; elements that invert reject a trial. The
      // first iteration moves the constraints and may raise the residual: accept it.
      // A trial at the converged level is accepted too: near round-off a full step need not
      // lower the residual, and halving it then only stalls Newton.
      double alpha = 1;
      Eigen::VectorXd trial;
      bool accepted = false;
      for (int cut = 0; cut < 6; ++cut) {
        trial = state.u + alpha * du;
        bool evaluated = true;
        try {
          body_.evaluate(trial, force_, nullptr);
        } catch (const NumericalError&) {
          evaluated = false;
        }
        if (evaluated) {
          const double after = free_norm(force_, constrained);
          if (after < before || after <= settings_.residual_tolerance * reaction_scale(constrained) || cut == 5 || it == 0) {
            accepted = true;
            break;
          }
        }
        alpha *= 0.5;
      }
      if (!accepted) return false;
      state.u = trial;
      try {
        body_.evaluate(state.u, force_, &tangent_);
      } catch (const NumericalError&) {
        return false;
      }
      residual = free_norm(force_, constrained);
      const bool converged = residual <= settings_.residual_tolerance * reaction_scale(constrained) &&
                             alpha * du.cwiseAbs().maxCoeff() <= settings_.increment_tolerance * size_mm_;
      if (converged) return true;
    }
    return false;
  }

  double free_norm(const Eigen::VectorXd& r, const std::vector<bool>& constrained) const {
    double sum = 0;
    for (int dof = 0; dof < r.size(); ++dof)
      if (!constrained[dof]) sum += r[dof] * r[dof];
    return std::sqrt(sum);
  }

  // The force scale of the residual test: the reaction on the constrained DOFs (N).
  double reaction_scale(const std::vector<bool>& constrained) const {
    double reaction = 0;
    for (int dof = 0; dof < force_.size(); ++dof)
      if (constrained[dof]) reaction += force_[dof] * force_[dof];
    return std::max(std::sqrt(reaction), 1e-12 * body_scale_force());
  }

  double body_scale_force() const { return tangent_.diagonal().cwiseAbs().maxCoeff() * size_mm_; }

  const NonlinearBody& body_;
  const TetMesh& mesh_;
  Vec2 center_;
  RigidIndenter indenter_;
  double radius_;
  NewtonSettings settings_;
  std::vector<int> touch_;
  std::vector<bool> is_bottom_;
  std::vector<bool> in_footprint_;       // per node: under the punch in the reference configuration
  std::vector<std::vector<int>> ring_;  // per touch node: itself and its touch-surface neighbours
  std::vector<double> spacing_;  // per node: distance to its nearest touch-surface neighbour (mm)
  double top_z_ = 0, size_mm_ = 1;
  int attempts_ = 0;
  Eigen::VectorXd force_;
  SparseMatrix tangent_;
  std::unique_ptr<FixedPatternSolver> solver_;
};

void check_cavities(const TetMesh& mesh, const std::vector<double>& reference, const std::vector<double>& deformed) {
  for (size_t c = 0; c < reference.size(); ++c)
    if (!(deformed[c] > 0.02 * reference[c]))
      throw NumericalError("nonlinear indent: cavity " + mesh.cavities[c].name + " collapses (volume " + std::to_string(deformed[c]) + " of " +
                           std::to_string(reference[c]) + " uL): its walls would touch, and self-contact is not modelled");
}

}  // namespace

double RigidIndenter::height_mm(double r) const {
  if (shape == Shape::sphere) return radius_mm - std::sqrt(std::max(0.0, radius_mm * radius_mm - r * r));
  const double flat_end = radius_mm - edge_radius_mm;
  if (r <= flat_end) return 0.0;
  const double s = std::min(r - flat_end, edge_radius_mm);
  return edge_radius_mm - std::sqrt(edge_radius_mm * edge_radius_mm - s * s);
}

IndentResult indent_flat_punch_nonlinear(const NonlinearBody& body, const Vec2& center, double radius, const IndentControl& control,
                                         const NewtonSettings& settings) {
  return indent_rigid_nonlinear(body, center, RigidIndenter::flat(radius), control, settings);
}

IndentResult indent_rigid_nonlinear(const NonlinearBody& body, const Vec2& center, const RigidIndenter& indenter, const IndentControl& control,
                                    const NewtonSettings& settings) {
  const TetMesh& mesh = body.mesh();
  if (nodes_under_punch(mesh, center, indenter.radius_mm).empty()) throw InputError("indent: no touch-surface node lies under the indenter");
  PunchSolver solver(body, center, indenter, settings);
  PunchState state;
  state.u = Eigen::VectorXd::Zero(3 * mesh.node_count());
  double force = 0;
  if (control.kind == IndentControl::Kind::depth) {
    solver.press_to(state, control.value);
    force = solver.punch_force(state);
  } else {
    // Secant iteration on the depth; every solve continues from the last equilibrium.
    // The first trial depth must already press: a curved indenter first touches one node.
    double d0 = 0, f0 = 0, d1 = std::max(1e-3 * mesh.nodes_mm.row(2).maxCoeff(), 1.5 * solver.first_touch_depth());
    solver.press_to(state, d1);
    double f1 = solver.punch_force(state);
    for (int it = 0; it < 50 && std::abs(f1 - control.value) > 1e-9 * std::max(control.value, 1e-9); ++it) {
      if (!(f1 > f0)) throw NumericalError("nonlinear indent: the punch force does not grow with depth");
      const double next = d1 + (control.value - f1) * (d1 - d0) / (f1 - f0);
      d0 = d1;
      f0 = f1;
      d1 = std::max(0.0, next);
      solver.press_to(state, d1);
      f1 = solver.punch_force(state);
    }
    force = f1;
  }
  IndentResult result;
  result.depth_mm = state.depth_mm;
  result.force_N = force;
  result.displacement_mm = state.u;
  std::vector<double> v0, v1;
  for (const SurfacePatch& wall : mesh.cavities) {
    v0.push_back(cavity_volume_mm3(mesh, wall));
    v1.push_back(cavity_volume_mm3(mesh, wall, state.u));
    result.volume_change_uL.push_back(v1.back() - v0.back());
  }
  check_cavities(mesh, v0, v1);
  result.contact_nodes = static_cast<int>(state.contact.size());
  std::vector<bool> active(mesh.node_count(), false);
  for (int v : state.contact) active[v] = true;
  const auto& tris = mesh.touch_surface.triangles;
  for (int t = 0; t < tris.cols(); ++t) {
    if (!active[tris(0, t)] || !active[tris(1, t)] || !active[tris(2, t)]) continue;
    Eigen::Vector3d x[3];
    for (int k = 0; k < 3; ++k) x[k] = mesh.nodes_mm.col(tris(k, t)) + state.u.segment<3>(3 * tris(k, t));
    result.contact_area_mm2 += 0.5 * std::abs((x[1] - x[0]).cross(x[2] - x[0]).z());
  }
  result.newton_iterations = solver.iterations;
  result.depth_steps = solver.steps;
  result.residual_N = solver.residual;
  return result;
}

}  // namespace cavsim
