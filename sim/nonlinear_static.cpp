#include "sim/nonlinear_static.hpp"

#include <Eigen/SparseCholesky>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <map>
#include <optional>
#include <string>

#include "layouts/errors.hpp"
#include "layouts/messages.hpp"
#include "sim/cavity_volume.hpp"
#include "sim/friction.hpp"
#include "sim/punch_wall.hpp"
#include "sim/self_contact.hpp"
#include "sim/tangent_solver.hpp"
#include "sim/triangle_element.hpp"

namespace cavsim {

namespace {

// What a Newton solve remembers across its iterations to decide how to go on. An
// iteration that lowers the residual brings the exact tangent back; one that does not, on
// a regularised tangent, leaves the next to start from the regularisation that worked
// (the failed factorisations before it, two of them, would fail again; the pad's 9.42 N
// presses of the README keep their iterations and answers). On a tangent that is not
// positive definite (past a limit point, or a cavity snapping through) the regularised
// steps descend the potential away from the equilibrium sought, the residual growing at
// every iteration: four such iterations in a row end the solve, which then cuts its load
// step back. So does a solve that has not gained two digits after
// iterations_to_gain_two_digits iterations: it is outside Newton's basin, and a shorter
// load step is cheaper than iterating on. Unless it has just entered the basin: a whole
// step on the exact tangent that halved the residual or better goes on. Depth steps that
// wander on indefinite tangents for a few iterations and then converge were cut by the
// rule and halved, again and again: a corotational press of the collapsing block of
// tests/test_cli.cpp to 1.69 mm ended at a false limit point at 1.556 mm, and converges
// now (README, Model).
struct NewtonProgress {
  int iterations_to_gain_two_digits = 10;
  int regularisation = 0;  // the attempt of solve_regularised the next solve starts from
  int rising = 0;          // iterations in a row that raised the residual on a regularised tangent
  double first_residual = 0;
  // After accepted iteration `it` (from 0) that did not converge, its residual going from
  // before to after (N) by a whole Newton step or a shorter one: true when the solve
  // should stop. An iteration that reached the residual tolerance (at_tolerance) but did
  // not converge (its step was cut, or its correction was not yet small) never stops it:
  // the next iteration decides.
  bool stalled(int it, double before, double after, bool whole_step, bool at_tolerance) {
    const bool exact_tangent = regularisation == 0;
    if (after < before) regularisation = 0;
    rising = regularisation > 0 ? rising + 1 : 0;
    if (rising >= 4) return true;
    if (it == 1) first_residual = before;
    if (at_tolerance) return false;
    const bool converging = whole_step && exact_tangent && after <= 0.5 * before;
    return !converging && it >= iterations_to_gain_two_digits && before > 1e-2 * first_residual;
  }
};

// Per contact node of a curved indenter, the orthonormal frame [t1 t2 n] of the indenter
// surface at the node (n the normal, into the indenter): the node's third DOF in that
// frame is the one its contact fixes, the other two slide freely.
using NodeFrames = std::vector<std::pair<int, Eigen::Matrix3d>>;

// The node blocks of M's rows in the frames (to_frames: Tᵀ M) or back (T M).
void rotate_node_rows(Eigen::Ref<Eigen::MatrixXd> m, const NodeFrames& frames, bool to_frames) {
  for (const auto& [v, t] : frames) {
    const Eigen::MatrixXd block = m.middleRows(3 * v, 3);
    m.middleRows(3 * v, 3) = to_frames ? Eigen::MatrixXd(t.transpose() * block) : Eigen::MatrixXd(t * block);
  }
}

// v with the node blocks in `frames` rotated into them, in `rotated`; v itself, not copied,
// when there are no frames (a sharp flat punch: the hot path).
const Eigen::VectorXd& in_frames(const Eigen::VectorXd& v, const NodeFrames& frames, Eigen::VectorXd& rotated) {
  if (frames.empty()) return v;
  rotated = v;
  rotate_node_rows(rotated, frames, true);
  return rotated;
}

// K ← Tᵀ K T on a matrix of full 3 × 3 node blocks (sim/assembly's pattern, sorted rows):
// the three columns of a node share one row list, and a node's three rows are adjacent in
// every column.
void rotate_node_blocks(SparseMatrix& k, const NodeFrames& frames) {
  if (frames.empty()) return;
  int* outer = k.outerIndexPtr();
  const int* inner = k.innerIndexPtr();
  double* values = k.valuePtr();
  std::vector<const Eigen::Matrix3d*> frame_of_node(k.rows() / 3, nullptr);
  for (const auto& [v, t] : frames) {
    frame_of_node[v] = &t;
    const int length = outer[3 * v + 1] - outer[3 * v];
    double* c[3] = {values + outer[3 * v], values + outer[3 * v + 1], values + outer[3 * v + 2]};
    for (int p = 0; p < length; ++p) {
      const Eigen::RowVector3d row = Eigen::RowVector3d(c[0][p], c[1][p], c[2][p]) * t;
      for (int j = 0; j < 3; ++j) c[j][p] = row[j];
    }
  }
  for (int col = 0; col < k.outerSize(); ++col)
    for (int p = outer[col]; p < outer[col + 1]; ++p) {
      const int row = inner[p];
      if (row % 3 != 0 || !frame_of_node[row / 3]) continue;
      if (p + 2 >= outer[col + 1] || inner[p + 2] != row + 2) throw NumericalError("solver: the tangent's pattern has no full node blocks");
      const Eigen::Vector3d rotated = frame_of_node[row / 3]->transpose() * Eigen::Vector3d(values[p], values[p + 1], values[p + 2]);
      for (int j = 0; j < 3; ++j) values[p + j] = rotated[j];
      p += 2;
    }
}

// Coulomb friction on one contact node in a load step: where its slip counts from, and its
// normal force and tangent plane lagged from the last solve (as in Li et al.'s incremental
// potential contact), fixed while Newton runs.
struct LaggedFriction {
  Eigen::Vector3d reference_u_mm = Eigen::Vector3d::Zero();  // the node's displacement where its slip counts from
  double reference_depth_mm = 0;                             // the depth then
  double normal_N = 0;                                       // compressive normal reaction
  double normal_change_N = 0;                                // its last update in this load step
  Eigen::Matrix<double, 3, 2> tangent_basis = Eigen::Matrix<double, 3, 2>::Identity();  // orthonormal: the indenter's tangent plane at the node
};

struct PunchState {
  double depth_mm = 0;
  double force_N = 0;  // the punch reaction at equilibrium
  Eigen::VectorXd u;
  std::vector<int> contact;  // active touch-surface nodes
  std::map<int, Eigen::Vector2d> stuck_xy_mm;  // bonded contact: each contact node's x, y displacement when it touched
  std::map<int, LaggedFriction> friction;      // Coulomb: each contact node's lagged normal force and tangent plane
};

std::vector<int> touch_nodes(const TetMesh& mesh) {
  std::vector<int> nodes(mesh.touch_surface.triangles.data(), mesh.touch_surface.triangles.data() + mesh.touch_surface.triangles.size());
  std::sort(nodes.begin(), nodes.end());
  nodes.erase(std::unique(nodes.begin(), nodes.end()), nodes.end());
  return nodes;
}

// Per node of the touch surface: itself and its touch-surface neighbours (the nodes of the
// triangles it belongs to), sorted.
std::vector<std::vector<int>> touch_surface_rings(const TetMesh& mesh) {
  const auto& tris = mesh.touch_surface.triangles;
  std::vector<std::vector<int>> rings(mesh.node_count());
  for (int t = 0; t < tris.cols(); ++t)
    for (int i = 0; i < tris.rows(); ++i)
      for (int j = 0; j < tris.rows(); ++j) rings[tris(i, t)].push_back(tris(j, t));
  for (auto& ring : rings) {
    std::sort(ring.begin(), ring.end());
    ring.erase(std::unique(ring.begin(), ring.end()), ring.end());
  }
  return rings;
}

// Per touch-surface triangle, its mass matrix ∫ N_a N_b dA over the undeformed surface (mm²,
// its nodes' order).
std::vector<Eigen::MatrixXd> touch_surface_mass(const TetMesh& mesh) {
  const auto& tris = mesh.touch_surface.triangles;
  const int count = static_cast<int>(tris.rows());
  std::vector<Eigen::MatrixXd> masses;
  masses.reserve(tris.cols());
  double shape[6], dxi[6], deta[6];
  for (int t = 0; t < tris.cols(); ++t) {
    Eigen::MatrixXd mass = Eigen::MatrixXd::Zero(count, count);
    for (const TrianglePoint& q : triangle_rule()) {
      triangle_shape(count, q.xi, q.eta, shape, dxi, deta);
      Eigen::Vector3d x_xi = Eigen::Vector3d::Zero(), x_eta = Eigen::Vector3d::Zero();
      for (int a = 0; a < count; ++a) {
        x_xi += dxi[a] * mesh.nodes_mm.col(tris(a, t));
        x_eta += deta[a] * mesh.nodes_mm.col(tris(a, t));
      }
      const Eigen::Map<const Eigen::VectorXd> n(shape, count);
      mass += q.weight * x_xi.cross(x_eta).norm() * n * n.transpose();
    }
    masses.push_back(std::move(mass));
  }
  return masses;
}

// Throws NumericalError when a cavity has (nearly) vanished or its deformed wall meets
// itself: self-contact is not modelled, so such a state is no answer. `what` names the
// analysis and `where` the load reached.
void check_cavities(const TetMesh& mesh, const Eigen::VectorXd& u, const std::string& what, const std::string& where) {
  for (const SurfacePatch& wall : mesh.cavities) {
    const double reference = cavity_volume_mm3(mesh, wall), deformed = cavity_volume_mm3(mesh, wall, u);
    if (!(deformed > 0.02 * reference))
      throw NumericalError(what + ": cavity " + wall.name + " collapses " + where + " (volume " + std::to_string(deformed) + " of " +
                           std::to_string(reference) + " uL): its walls would touch, and self-contact is not modelled");
  }
  if (const WallSelfContact touch = find_wall_self_contact(mesh, u); touch.cavity >= 0) {
    char text[200];
    std::snprintf(text, sizeof text, " near (%.2f, %.2f, %.2f) mm", touch.at_mm[0], touch.at_mm[1], touch.at_mm[2]);
    throw NumericalError(what + ": the walls of cavity " + mesh.cavities[touch.cavity].name + " meet" + text + " " + where +
                         ": the cavity collapses there, and self-contact is not modelled");
  }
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
        // On 6-node triangles a corner's nearest neighbour is the mid-edge node, half an edge away.
        const double edge = (mesh_.nodes_mm.col(a) - mesh_.nodes_mm.col(b)).norm(), nearest = tris.rows() == 6 ? edge / 2 : edge;
        for (int v : {a, b}) spacing_[v] = std::min(spacing_[v], nearest);
        if (tris.rows() == 6) spacing_[tris(3 + k, t)] = std::min(spacing_[tris(3 + k, t)], nearest);
      }
    in_footprint_.assign(mesh_.node_count(), false);
    for (int v : nodes_under_punch(mesh_, center_, radius_)) in_footprint_[v] = true;
    // What update_contact judges a release on (bonded nodes are never released).
    if (!indenter_.bonded && indenter_.sharp()) ring_ = touch_surface_rings(mesh_);
    if (!indenter_.bonded && !indenter_.sharp()) surface_mass_ = touch_surface_mass(mesh_);
    body_.evaluate(Eigen::VectorXd::Zero(n), force_, &tangent_, &rest_energy_);
    tangent_at_rest_ = true;
    wall_stiffness_.assign(mesh_.node_count(), 0.0);
    for (int v : touch_) wall_stiffness_[v] = 1e2 * std::max(tangent_.coeff(3 * v, 3 * v), tangent_.coeff(3 * v + 1, 3 * v + 1));
    solver_ = std::make_unique<FixedPatternSolver>(tangent_);
  }

  int iterations = 0, steps = 0;
  double residual = 0;
  // Accepted load steps that ended on a contact set held as cycling, and what the contact
  // rule would still change in those sets: the deepest free node inside the indenter (mm)
  // and the most contact nodes it would release (under tension or slid past the rim).
  HeldContact held;
  int factorizations() const { return solver_->factorizations; }
  bool curved_indenter() const { return !indenter_.sharp(); }
  // The path starts again from rest: what a failure message says was reached is the rest state.
  void back_at_rest() { committed_depth_mm_ = committed_force_N_ = 0; }

  // Moves the load from its current value to `goal` in adaptive increments: the depth
  // (mm) or, when force_controlled, the punch force (N), the depth then being an unknown.
  void advance(PunchState& state, bool force_controlled, double goal) {
    double reached = force_controlled ? state.force_N : state.depth_mm, previous_reached = reached;
    const double span = std::abs(goal - reached);
    // Bonded contact on a curved indenter depends on the path: a node sticks where it was
    // when its load step began, so a long step sticks the nodes that touch late where they
    // were long before (a 6 mm sphere pressed 1.2 mm into the test block of
    // tests/test_nonlinear_indent.cpp in one step: 13 to 15 % below the answer of 80
    // steps; 10 steps: within 0.15 %, 20: within 0.1 %). So does Coulomb friction there: a
    // step measures each node's slip from where the step found it (or where the node first
    // touched in it) and so lumps the slips of a long stretch of the path. Steps of at most
    // a twentieth of the load.
    const bool path_dependent = (indenter_.bonded || indenter_.friction > 0) && !indenter_.sharp();
    const double longest_step = path_dependent ? std::max(std::abs(goal), span) / 20 : span;
    double step = std::copysign(std::min(span, longest_step), goal - reached);
    PunchState previous = state;
    std::vector<double> reached_at_attempt;
    int attempts = 0;  // this move's; attempts_ numbers the log lines along the whole path
    while (std::abs(goal - reached) > 1e-14 * std::max(1.0, std::abs(goal))) {
      ++attempts_;
      if (++attempts > settings_.max_depth_steps)
        throw NumericalError("nonlinear indent: no convergence within " + std::to_string(settings_.max_depth_steps) + " load steps (reached " +
                             std::to_string(reached) + " of " + std::to_string(goal) + (force_controlled ? " N)" : " mm)"));
      // Steps that alternately fail and creep on by a sliver approach a limit point (or a
      // state Newton cannot pass) without reaching it: stop once the last kStallWindow
      // attempts gained under 1 % of the load to go.
      constexpr int kStallWindow = 12;
      reached_at_attempt.push_back(reached);
      if (reached_at_attempt.size() > kStallWindow &&
          std::abs(reached - reached_at_attempt[reached_at_attempt.size() - 1 - kStallWindow]) < 1e-2 * span)
        throw NumericalError(limit_point_message(state, force_controlled, goal, "the last 12 load steps gained under 1 % of the load to go"));
      const double target = std::abs(goal - reached) < std::abs(step) ? goal : reached + step;
      PunchState trial = state;
      // Predictor: extrapolate the last increment.
      if (previous_reached != reached) {
        const double ratio = (target - reached) / (reached - previous_reached);
        trial.u += ratio * (state.u - previous.u);
        trial.depth_mm += ratio * (state.depth_mm - previous.depth_mm);
      } else if (force_controlled) {
        seed_force_step(trial, target);
      }
      if (!force_controlled) trial.depth_mm = target;
      int used = 0;
      const int factorizations_before = factorizations();
      const bool converged = equilibrate_with_contact(trial, used, force_controlled ? &target : nullptr, state);
      last_attempt_failed_ = !converged;
      if (settings_.log) {
        char line[200];
        std::snprintf(line, sizeof line, "load step %d: %s %.6g -> %.6g %s, %d Newton iterations, %d factorisations, %s", attempts_,
                      force_controlled ? "force" : "depth", reached, target, force_controlled ? "N" : "mm", used, factorizations() - factorizations_before,
                      converged ? "converged" : "failed: the step is halved");
        settings_.log(line);
      }
      if (converged) {
        previous = state;
        previous_reached = reached;
        state = trial;
        reached = target;
        committed_depth_mm_ = state.depth_mm;
        committed_force_N_ = state.force_N;
        ++steps;
        if (step_held_) {
          ++held.load_steps;
          held.max_penetration_mm = std::max(held.max_penetration_mm, step_held_->max_penetration_mm);
          held.max_nodes_to_release = std::max(held.max_nodes_to_release, step_held_->max_nodes_to_release);
        }
        char where[80];
        std::snprintf(where, sizeof where, "at depth %.4g mm, force %.4g N", state.depth_mm, state.force_N);
        check_cavities(mesh_, state.u, "nonlinear indent", where);
        if (used <= 4) step = std::copysign(std::min(1.5 * std::abs(step), longest_step), step);  // easy step: lengthen
      } else {
        // Half the increment tried: `step` may have grown past what was left of the move, and
        // halving it alone would try the same target again.
        step = 0.5 * (target - reached);
        // Steps that keep failing however short they get: the equilibrium path ends here
        // (a limit point), and force or depth cannot be raised along it.
        if (std::abs(step) < 1e-4 * std::max(std::abs(goal), span))
          throw NumericalError(limit_point_message(state, force_controlled, goal, "load steps down to 1e-4 of the load failed to converge"));
      }
    }
  }

  // A force step without a predictor (the first of a move) would start at the depth it
  // starts from, with the contact set of the depth pre-press. Both are poor starts: with
  // the few nodes a sphere's pre-press touched, the first Newton step overshoots in depth
  // and the contact set needs many updates to come back (a 10 mm sphere on the pad at 3 N:
  // 910 nodes after the first solve, 232 at the end, 8 updates); and Coulomb friction,
  // whose stick ε is sized by the step's depth increment, sticks hard from the start of a
  // long step, so that the press stalls at a hundredth of its force. The step starts from
  // the power law of its contact instead: the depth grows as F^(2/3) under a sphere
  // (Hertz) and as F under a flat face (its rim rounded or not), and a sphere's contact
  // set starts where the undeformed surface overlaps it lowered by half that depth (the
  // Hertz contact radius sqrt(R d)). An unloading step keeps its own set. A frictionless
  // flat face starts where it stands: its contact set is its face from the start, and the
  // first Newton iteration's tangent predicts the depth better than a secant.
  void seed_force_step(PunchState& trial, double force_N) const {
    const bool sphere = indenter_.shape == RigidIndenter::Shape::sphere;
    if (!(trial.force_N > 0) || !(trial.depth_mm > 0) || (!sphere && indenter_.friction == 0)) return;
    const double depth_mm = trial.depth_mm * std::pow(force_N / trial.force_N, sphere ? 2.0 / 3.0 : 1.0);
    trial.depth_mm = depth_mm;
    if (!sphere || indenter_.bonded) return;
    std::vector<int> contact = initial_contact(0.5 * depth_mm);
    if (contact.size() > trial.contact.size()) trial.contact = std::move(contact);
  }

  // Names the load where the path ends and why. A cavity that has lost a quarter of its
  // volume or more there is the likely cause: its wall snaps through as it folds shut (on
  // some meshes the walls are caught meeting first, on others Newton stops at the snap).
  std::string limit_point_message(const PunchState& state, bool force_controlled, double goal, const char* why) const {
    int collapsing = -1;
    double kept = 0.75;
    for (size_t c = 0; c < mesh_.cavities.size(); ++c) {
      const double ratio = cavity_volume_mm3(mesh_, mesh_.cavities[c], state.u) / cavity_volume_mm3(mesh_, mesh_.cavities[c]);
      if (ratio < kept) kept = ratio, collapsing = static_cast<int>(c);
    }
    char text[800];
    const int length = std::snprintf(text, sizeof text,
                                     "nonlinear indent: no equilibrium beyond depth %.4g mm, force %.4g N (asked: %.4g %s); %s: the body buckles or "
                                     "its surface folds %s there",
                                     state.depth_mm, state.force_N, goal, force_controlled ? "N" : "mm", why,
                                     indenter_.sharp()            ? "at the punch's sharp rim (a rim rounded by [indenter] edge_radius_mm goes further)"
                                     : indenter_.friction > 0 ? "under the indenter, or Coulomb friction's stick and slip under the curved indenter do not settle "
                                                                "(a smaller friction coefficient, or contact = \"bonded\" for a surface that does not slip, goes further)"
                                                              : "under the indenter");
    if (collapsing >= 0 && length > 0 && length < static_cast<int>(sizeof text))
      std::snprintf(text + length, sizeof text - length, ", or cavity %s, which has lost %.0f %% of its volume, folds shut (self-contact is not modelled)",
                    mesh_.cavities[collapsing].name.c_str(), 100 * (1 - kept));
    return text;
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

  // The DOFs a contact set fixes: the bottom, each contact node's z (and x, y when bonded).
  struct Constraints {
    std::vector<bool> constrained;
    Eigen::VectorXd target;           // prescribed values at zero depth (mm)
    Eigen::VectorXd depth_direction;  // −1 on contact z DOFs: they move by −depth
    std::vector<int> contact_z;
    NodeFrames frames;  // curved indenter: the contact nodes' DOFs 3v..3v+2 are in these frames
  };
  Constraints constraints_of(const PunchState& state) const {
    const int n = 3 * mesh_.node_count();
    Constraints c{is_bottom_, Eigen::VectorXd::Zero(n), Eigen::VectorXd::Zero(n), {}, {}};
    for (int v : state.contact) {
      if (is_bottom_[3 * v + 2]) continue;
      c.constrained[3 * v + 2] = true;
      c.contact_z.push_back(3 * v + 2);
      c.depth_direction[3 * v + 2] = -1;
      if (!indenter_.sharp() && !indenter_.bonded) {
        // Frictionless on a curved surface: the node keeps to the indenter's tangent plane
        // at its nearest surface point, where this Newton solve began, and slides freely in
        // it, so that the reaction is normal to the surface; equilibrate_with_contact
        // repeats the solve until the nodes lie on the surface itself.
        const SurfaceContact near = nearest_surface_point(v, state);
        const Eigen::Vector3d normal = near.frame.col(2);
        c.frames.emplace_back(v, near.frame);
        c.target[3 * v + 2] = normal.dot(near.point_mm - mesh_.nodes_mm.col(v)) + state.depth_mm * normal[2];
        c.depth_direction[3 * v + 2] = -normal[2];
        continue;
      }
      // The flat face (height 0), or a bonded curved indenter: the node stays at the
      // surface's height where it stuck.
      c.target[3 * v + 2] = top_z_ + stuck_height_mm(v, state) - mesh_.nodes_mm(2, v);
      if (!indenter_.bonded) continue;
      for (int k = 0; k < 2; ++k) {
        c.constrained[3 * v + k] = true;
        c.target[3 * v + k] = state.stuck_xy_mm.at(v)[k];
      }
    }
    return c;
  }

  // At an equilibrium `state`: the displacement rate du/d(depth) (3n, mm/mm) with the
  // contact set held, and the punch stiffness dF/d(depth) (N/mm) along it.
  std::pair<Eigen::VectorXd, double> depth_rate(const PunchState& state) {
    const Constraints c = constraints_of(state);
    body_.evaluate(state.u, force_, &tangent_);
    tangent_at_rest_ = false;
    // No slip yet: friction holds the contact nodes to the indenter (a stiff stick: ε far
    // below a load step's, 1.6e-5 of the depth, since a derivative has no increment).
    PunchState from_here = state;
    for (auto& [v, lagged] : from_here.friction) count_slip_from(lagged, state, v);
    friction_slip_mm_ = 0.016 * std::max(1e-3 * state.depth_mm, 1e-6 * size_mm_);
    friction_lift_N_ = add_contact_potentials(from_here, state.u, nullptr, force_, &tangent_);
    // A derivative, not a Newton step: solved exactly (conjugate gradients stop at 1e-4).
    solver_->retire_preconditioner();
    Eigen::MatrixXd solution;
    const Eigen::MatrixXd prescribed = c.depth_direction;
    int regularisation = 0;
    const FrictionHessians hessians = friction_hessians(from_here);
    // Only the exact tangent gives the derivative: a shifted or projected one is another
    // matrix's (an equilibrium whose tangent is not positive definite is not stable).
    if (!solve_tangent(from_here, c.frames, friction_depth_load(hessians), prescribed, c.constrained, solution, regularisation, 0.0) ||
        regularisation != 0)
      throw NumericalError("nonlinear indent: the tangent at the converged press at " + format_number(state.depth_mm) +
                           " mm is not positive definite: no volume rate per force");
    const Eigen::MatrixXd k_du = body_stiffness_times(hessians, solution);
    double stiffness = 0;
    for (int dof : c.contact_z) stiffness -= k_du(dof, 0);
    return {solution.col(0), stiffness};
  }

 private:
  double radial_mm(const Eigen::Vector3d& x) const { return std::hypot(x[0] - center_[0], x[1] - center_[1]); }

  // The indenter surface point nearest to node v in `state` (mm, at the state's depth), and
  // the frame [t1 t2 n] there: n the normal into the indenter, t1 along the meridian, t2
  // along the circle about the axis.
  struct SurfaceContact {
    Eigen::Vector3d point_mm;
    Eigen::Matrix3d frame;
  };
  SurfaceContact nearest_surface_point(int v, const PunchState& state) const {
    const Eigen::Vector3d x = mesh_.nodes_mm.col(v) + state.u.segment<3>(3 * v);
    const double lowest_z = top_z_ - state.depth_mm;
    Eigen::Vector2d radial(x[0] - center_[0], x[1] - center_[1]);
    const double rho = radial.norm();
    radial = rho > 0 ? Eigen::Vector2d(radial / rho) : Eigen::Vector2d(1, 0);
    const RigidIndenter::ProfilePoint p = indenter_.closest_point(rho, x[2] - lowest_z);
    SurfaceContact out;
    out.point_mm << center_[0] + p.rho_mm * radial[0], center_[1] + p.rho_mm * radial[1], lowest_z + p.zeta_mm;
    out.frame.col(0) << p.normal_zeta * radial[0], p.normal_zeta * radial[1], -p.normal_rho;
    out.frame.col(1) << -radial[1], radial[0], 0;
    out.frame.col(2) << p.normal_rho * radial[0], p.normal_rho * radial[1], p.normal_zeta;
    return out;
  }

  // Whether the contact nodes of the last evaluated state (force_ at state.u) are off the
  // curved indenter's surface, or their reactions not normal to it, by more than Newton's
  // tolerances: a solve keeps each node on the tangent plane where it began.
  bool off_curved_surface(const PunchState& state) const {
    double tangential = 0, normal = 0, gap = 0;
    for (int v : state.contact) {
      if (is_bottom_[3 * v + 2]) continue;
      const SurfaceContact near = nearest_surface_point(v, state);
      const Eigen::Vector3d x = mesh_.nodes_mm.col(v) + state.u.segment<3>(3 * v);
      const Eigen::Vector3d f = near.frame.transpose() * force_.segment<3>(3 * v);
      tangential += f.head<2>().squaredNorm();
      normal += f[2] * f[2];
      gap = std::max(gap, (x - near.point_mm).norm());
    }
    return gap > settings_.increment_tolerance * size_mm_ ||
           std::sqrt(tangential) > settings_.residual_tolerance * std::max(std::sqrt(normal), 1e-12 * body_scale_force());
  }

  // Height of the indenter surface over its lowest point where bonded contact node v stuck
  // (0 on a sharp flat face).
  double stuck_height_mm(int v, const PunchState& state) const {
    if (indenter_.sharp()) return 0.0;
    const Eigen::Vector2d& stuck = state.stuck_xy_mm.at(v);
    const Eigen::Vector3d x = mesh_.nodes_mm.col(v) + Eigen::Vector3d(stuck[0], stuck[1], 0);
    return indenter_.height_mm(std::min(radial_mm(x), radius_));
  }

  // Newton for a fixed contact set, then contact (and friction) updates; false when Newton
  // fails or the updates do not settle. force_N: the punch force to reach (the depth is
  // then solved for), or null. committed: the state the load step started from (the
  // reference of a slip).
  bool equilibrate_with_contact(PunchState& state, int& used, const double* force_N, const PunchState& committed) {
    step_held_.reset();
    if (state.contact.empty()) {
      state.contact = initial_contact(state.depth_mm);
      for (int v : state.contact) state.stuck_xy_mm[v] = state.u.segment<2>(3 * v);
    }
    committed_ = &committed;
    // Friction belongs to contact nodes only (a seeded contact set may have left some).
    for (auto it = state.friction.begin(); it != state.friction.end();)
      it = std::binary_search(state.contact.begin(), state.contact.end(), it->first) ? std::next(it) : state.friction.erase(it);
    for (auto& [v, lagged] : state.friction) {
      count_slip_from(lagged, committed, v);
      lagged.normal_change_N = 0;
    }
    normals_relaxation_ = 1;
    // Friction sticks below a slip ε of 2 % of the step's depth increment (the predicted
    // one under force control). Newton cannot jump from the frictionless answer, slipped by
    // many ε, into that stick: ε starts at the increment and shrinks fourfold, to 2 % at
    // the last, whenever the normal forces have settled (a homotopy), so a long step is as
    // easy as a short one. A step from a state with friction starts from its normal forces
    // and predicted slips, and at the final ε, unless the last attempt failed (a 64th of
    // the increment failed a rounded rim's press by force on the test block at 0.039 of
    // 0.05 mm).
    constexpr double kFinalSlipShare = 0.02;
    double increment = std::max({std::abs(state.depth_mm - committed.depth_mm), 1e-3 * state.depth_mm, 1e-6 * size_mm_});
    const auto first_slip_mm = [&] { return committed.friction.empty() || last_attempt_failed_ ? increment : kFinalSlipShare * increment; };
    friction_slip_mm_ = first_slip_mm();
    // One more for the strict solve that follows the loose ones (equilibrate's loop below).
    const int updates = settings_.max_contact_updates + 1 + (indenter_.friction > 0 ? 30 : 0);
    // Contact sets this load step has solved, to catch a set that comes back: on a sharp
    // rim a node can be released under tension and re-added as penetrating by turns, for
    // ever: the release and penetration rules have no common fixed point there. The cycle
    // is settled by holding every node of the sets in it on the indenter.
    std::vector<std::vector<int>> solved_sets;
    // A set that swings between a larger and a smaller one without repeating itself exactly
    // is held the same way once it has swung three times in a row, as the union of its last
    // three sets: at the edge of a curved contact a node whose pressure is slightly negative
    // is released and penetrates once free (the 6 mm sphere pressed 1 mm into the test
    // block: 318, 303, 318, 304, 317, 304, 317 nodes before the set repeated itself).
    constexpr int kSwingsToHold = 3;
    int swings = 0, last_change = 0;
    // The first solve of a load step factorises afresh; later ones keep the last factor as
    // conjugate gradients' preconditioner unless the contact set changed: a change of the
    // lagged normal forces, of the friction's ε or of the tangent planes moves the tangent
    // by the friction Hessians of the contact nodes alone.
    bool contact_held = false, keep_factor = false;
    // The solves are loose (residual_tolerance, and with friction the normal forces'
    // settling in update_friction_normals) until the contact set, the normal forces and ε
    // have settled at those tolerances: solves between updates are undone by the next
    // update, and those at an ε above the final one only lead into the next one's basin.
    // Then the solves are strict, and every update is checked again at the strict
    // tolerances, but for a contact set held as cycling, which stays held. The CLI test
    // layout's mu = 0.5 press: 41 -> 18 Newton iterations, the force 1.3e-9 apart, within
    // what the normal forces' settling to 1e-6 allows; frictionless, the pad's corotational
    // press over its bottom cavity to 1.824 mm 26 -> 20 (two contact updates), and its
    // 3 x 3 sweep at 3 N 86 -> 78, the same points to nine digits.
    loose_solve_ = true;
    const struct LooseReset {
      bool& loose;
      ~LooseReset() { loose = false; }
    } loose_reset{loose_solve_};
    for (int update = 0; update <= updates; ++update) {
      if (!newton(state, used, force_N, keep_factor)) return false;
      if (update == 0 && force_N && std::abs(state.depth_mm - committed.depth_mm) > increment) {
        // Under force control the step's depth increment is known once Newton has found it
        // (a press from rest has no estimate before: its first solve is frictionless, no
        // normal force being known yet).
        increment = std::abs(state.depth_mm - committed.depth_mm);
        friction_slip_mm_ = first_slip_mm();
      }
      solved_sets.push_back(state.contact);
      bool contact_changed = !contact_held && update_contact(state);
      if (contact_changed) {
        const int change = static_cast<int>(state.contact.size()) - static_cast<int>(solved_sets.back().size());
        swings = (change > 0 && last_change < 0) || (change < 0 && last_change > 0) ? swings + 1 : 0;
        if (change != 0) last_change = change;
        auto first_held = std::find(solved_sets.begin(), solved_sets.end(), state.contact);
        if (first_held == solved_sets.end() && swings >= kSwingsToHold) first_held = solved_sets.end() - 2;
        if (first_held != solved_sets.end()) {
          std::vector<int> held = state.contact;
          for (auto set = first_held; set != solved_sets.end(); ++set) held.insert(held.end(), set->begin(), set->end());
          std::sort(held.begin(), held.end());
          held.erase(std::unique(held.begin(), held.end()), held.end());
          contact_held = true;
          contact_changed = held != solved_sets.back();
          state.contact = std::move(held);
          if (settings_.log) settings_.log("  contact set cycles: holding the " + std::to_string(state.contact.size()) + " nodes of its sets");
        }
      }
      keep_factor = !contact_changed;
      if (contact_changed || update_friction_normals(state)) {
        if (settings_.log) {
          char moved[120] = "";
          if (!contact_changed)
            std::snprintf(moved, sizeof moved, ", friction normals moved by up to %.3g N (settled below %.3g N)", normals_moved_N_, normals_tolerance_N_);
          settings_.log("  contact update " + std::to_string(update + 1) + ": " + std::to_string(state.contact.size()) + " contact nodes" + moved);
        }
        continue;
      }
      // The homotopy ends at 2 % of the increment exactly, where a continued step starts:
      // the same step from the same state then converges with the same ε whether or not
      // the attempt before it failed.
      if (indenter_.friction > 0 && friction_slip_mm_ > kFinalSlipShare * increment) {
        friction_slip_mm_ = std::max(0.25 * friction_slip_mm_, kFinalSlipShare * increment);
        continue;
      }
      if (loose_solve_) {
        // A contact set held during the loose solves stays held: judging its cycles afresh
        // at the strict tolerance took the rounded-rim press of the README's friction
        // paragraph from 496 to 897 Newton iterations.
        loose_solve_ = false;
        if (settings_.log) settings_.log("  contact update " + std::to_string(update + 1) + ": settled at the loose tolerances, solved again strictly");
        continue;
      }
      // The nodes slid along tangent planes of a curved indenter: solve again about where
      // they are now, until they lie on its surface. Each repeat cuts the tangential
      // reaction by about the normal force times the surface's curvature over the node's
      // tangential stiffness (a half per repeat on the test block under a rim rounded by
      // 1 mm); the last factorisation preconditions it.
      if (!indenter_.sharp() && !indenter_.bonded && off_curved_surface(state)) {
        if (settings_.log) settings_.log("  contact update " + std::to_string(update + 1) + ": the contact nodes' tangent planes follow them");
        continue;
      }
      state.force_N = punch_reaction(state.contact);
      if (contact_held) step_held_ = judge_held_set(state);
      return true;
    }
    return false;
  }

  // What the contact rule would make of a held set: the free nodes it would add, with how
  // deep they are inside the indenter, and the held nodes it would release.
  HeldContact judge_held_set(const PunchState& state) {
    PunchState probe = state;
    update_contact(probe);
    HeldContact judged;
    judged.load_steps = 1;
    const double plane = top_z_ - state.depth_mm;
    std::vector<bool> held(mesh_.node_count(), false), kept(mesh_.node_count(), false);
    for (int v : state.contact) held[v] = true;
    for (int v : probe.contact) kept[v] = true;
    for (int v : probe.contact) {
      if (held[v]) continue;
      const Eigen::Vector3d x = mesh_.nodes_mm.col(v) + state.u.segment<3>(3 * v);
      const double surface_z = plane + (indenter_.sharp() ? 0.0 : indenter_.height_mm(radial_mm(x)));
      judged.max_penetration_mm = std::max(judged.max_penetration_mm, x[2] - surface_z);
    }
    for (int v : state.contact) judged.max_nodes_to_release += !kept[v];
    return judged;
  }

  // The potentials besides the strain energy: friction on the contact nodes and the
  // punch's side wall on the others. Adds value, gradient and (tangent not null) Hessian;
  // returns the friction's derivative in the depth (N: the friction's share of the punch
  // force, Σ of its gradient's z components).
  double add_contact_potentials(const PunchState& state, const Eigen::VectorXd& u, double* energy, Eigen::VectorXd& force, SparseMatrix* tangent) const {
    const double lift = add_friction(state, u, energy, force, tangent);
    add_side_wall(state, u, energy, force, tangent);
    return lift;
  }

  // The side wall of a flat punch (the cylinder r = a above its rim): at large depth the
  // free surface beside the punch wraps around the rim, and without the wall it would
  // flow into the punch and fold there (the test block of tests/test_nonlinear_indent.cpp
  // at 1.25 mm depth: nodes 0.146 mm inside the punch above its face). Every touch-surface
  // node off the face's contact set pays the penalty of sim/punch_wall.hpp: the wall's
  // force is radial and leaves the punch force unchanged; a node nearer to the rim's plane
  // (a sharp punch's face, the top of a rounded rim) is pushed down, and the contact update
  // then makes it a contact node. That vertical force is left out of the punch force and
  // of its depth derivative: no node of a converged contact set pays it (the update takes
  // every such node into the set), only a trial state on the way there.
  // k is 100 × the node's own stiffness, so a node enters by 1 % of what the same force
  // would move it when free (1e3 × changed the answer by 1e-7 mm on the pad, and slowed
  // Newton).
  void add_side_wall(const PunchState& state, const Eigen::VectorXd& u, double* energy, Eigen::VectorXd& force, SparseMatrix* tangent) const {
    if (indenter_.shape != RigidIndenter::Shape::flat) return;
    const double rim_z = top_z_ - state.depth_mm + indenter_.height_mm(radius_);
    const Eigen::Vector2d axis(center_[0], center_[1]);
    std::vector<bool> on_face(mesh_.node_count(), false);
    for (int v : state.contact) on_face[v] = true;
    for (int v : touch_) {
      if (on_face[v] || is_bottom_[3 * v + 2]) continue;
      const Eigen::Vector3d x = mesh_.nodes_mm.col(v) + u.segment<3>(3 * v);
      const PunchWallPenalty p = punch_wall_penalty(x, axis, radius_, rim_z, wall_stiffness_[v]);
      if (p.value == 0) continue;
      if (energy) *energy += p.value;
      force.segment<3>(3 * v) += p.gradient;
      if (!tangent) continue;
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b)
          if (p.hessian(a, b) != 0) tangent->coeffRef(3 * v + a, 3 * v + b) += p.hessian(a, b);
    }
  }

  // Coulomb friction (sim/friction.hpp) with each contact node's normal force and tangent
  // plane lagged from the last solve: with both fixed the potential is convex with a
  // symmetric positive semi-definite Hessian, so Newton stays as it is; they are then
  // updated until they settle. The slip is the node's motion relative to the indenter
  // (node_friction) projected on the tangent plane, so the friction force lies in that
  // plane: on the slope of a curved indenter a slipping node carries μ times its normal
  // force along the surface (measured in x and y, the slip and force were short by the
  // cosine of the slope, and the force's normal part leaked into the normal reaction).
  // Adds the potential's value, gradient and (when tangent is not null) Hessian at u;
  // returns the friction's share of the punch force (N: the gradient's z components, the
  // potential's derivative in the depth).
  double add_friction(const PunchState& state, const Eigen::VectorXd& u, double* energy, Eigen::VectorXd& force, SparseMatrix* tangent) const {
    double lift = 0;
    if (indenter_.friction == 0) return lift;
    for (const auto& [v, lagged] : state.friction) {
      if (lagged.normal_N <= 0) continue;
      const NodeFriction f = node_friction(v, lagged, u, state.depth_mm);
      if (energy) *energy += f.value;
      force.segment<3>(3 * v) += f.gradient;
      lift += f.gradient[2];
      if (!tangent) continue;
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) tangent->coeffRef(3 * v + a, 3 * v + b) += f.hessian(a, b);
    }
    return lift;
  }

  // One contact node's friction potential at displacement u and depth (global axes: value
  // N·mm, gradient N, Hessian N/mm). The slip is relative to the indenter, which has moved
  // down since the slip's reference (count_slip_from): a node carried along with it does
  // not slip, also on a slope, where the indenter's motion has a tangential part.
  struct NodeFriction {
    double value;
    Eigen::Vector3d gradient;
    Eigen::Matrix3d hessian;
  };
  NodeFriction node_friction(int v, const LaggedFriction& lagged, const Eigen::VectorXd& u, double depth_mm) const {
    const Eigen::Matrix<double, 3, 2>& t = lagged.tangent_basis;
    Eigen::Vector3d relative = u.segment<3>(3 * v) - lagged.reference_u_mm;
    relative[2] += depth_mm - lagged.reference_depth_mm;
    const SmoothedFriction f = smoothed_friction(t.transpose() * relative, indenter_.friction * lagged.normal_N, friction_slip_mm_);
    if (friction_majorized_) return {f.value, t * f.gradient, f.majorizer_stiffness * t * t.transpose()};
    return {f.value, t * f.gradient, t * f.hessian * t.transpose()};
  }

  // tangent_'s 3 × 3 block of node v += block.
  void add_node_block(int v, const Eigen::Matrix3d& block) {
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) tangent_.coeffRef(3 * v + a, 3 * v + b) += block(a, b);
  }

  // Each friction node's Hessian (global axes, N/mm) at the state's u and depth: what the
  // force-control coupling below needs, computed once per use.
  using FrictionHessians = std::vector<std::pair<int, Eigen::Matrix3d>>;
  FrictionHessians friction_hessians(const PunchState& state) const {
    FrictionHessians hessians;
    if (indenter_.friction == 0) return hessians;
    for (const auto& [v, lagged] : state.friction)
      if (lagged.normal_N > 0) hessians.emplace_back(v, node_friction(v, lagged, state.u, state.depth_mm).hessian);
    return hessians;
  }

  // The load (global axes, 3n × 1) that a unit depth increment puts on the friction nodes
  // with u held: −∂(friction gradient)/∂depth. Zero under a flat face, whose motion is normal.
  Eigen::MatrixXd friction_depth_load(const FrictionHessians& hessians) const {
    Eigen::MatrixXd load = Eigen::MatrixXd::Zero(3 * mesh_.node_count(), 1);
    for (const auto& [v, h] : hessians) load.block<3, 1>(3 * v, 0) = -h.col(2);
    return load;
  }

  // tangent_ less the friction's Hessian, times x (3n × k): the change of the body's
  // internal force, which at the contact nodes is the indenter's force on them.
  Eigen::MatrixXd body_stiffness_times(const FrictionHessians& hessians, const Eigen::MatrixXd& x) const {
    Eigen::MatrixXd product = tangent_ * x;
    for (const auto& [v, h] : hessians) product.middleRows<3>(3 * v) -= h * x.middleRows<3>(3 * v);
    return product;
  }

  // A slip counts from where the node was in `from`: relative to the indenter, which has
  // moved down by the depth since.
  static void count_slip_from(LaggedFriction& lagged, const PunchState& from, int v) {
    lagged.reference_u_mm = from.u.segment<3>(3 * v);
    lagged.reference_depth_mm = from.depth_mm;
  }

  // Whether contact node v lay on the indenter when the load step began: in its contact
  // set, or, from rest, under the flat part of the face (on an imprinted rim up to gmsh's
  // tolerance, as nodes_under_punch). A node that touches during the step slips from where
  // its normal force was first taken (after its first, frictionless, solves in contact;
  // once the contact set has stopped changing): counted from the step's
  // start, its approach before it touched would count as slip, and under a curved indenter,
  // whose surface it meets at a slope, that made Coulomb friction stiffer than bonded
  // contact (the 6 mm sphere 1.2 mm into the linear-tet test block in 20 steps: μ = 1 1 %
  // above bonded).
  bool on_indenter_at_step_start(int v) const {
    if (std::binary_search(committed_->contact.begin(), committed_->contact.end(), v)) return true;
    const double r = radial_mm(mesh_.nodes_mm.col(v));
    return committed_->depth_mm == 0 && committed_->contact.empty() && r <= radius_ * (1 + 1e-7) && indenter_.height_mm(std::min(r, radius_)) == 0;
  }

  // Sets each contact node's lagged normal force to its compressive reaction and its tangent
  // plane to the indenter's at its nearest surface point; true when either moved the
  // friction force by more than 1e-6 of the punch force (1e-4 in a loose solve). At a large
  // μ the normal forces may settle into a cycle of period two, where each update undoes the
  // last (the pad's rounded rim at μ = 10: 15 nodes alternating between two values at every
  // update until the cap): whenever the update turns back on the one before it (their dot
  // product negative) without being half as large, the normal forces move by half as large
  // a share of it from then on, and by twice the share (up to all of it) after an update
  // that goes on in the same direction: a cycle becomes a converging sequence, and a
  // monotone one keeps its pace.
  bool update_friction_normals(PunchState& state) {
    if (indenter_.friction == 0) return false;
    const double tolerance = (loose_solve_ ? 1e-4 : 1e-6) * std::max(std::abs(punch_reaction(state.contact)), 1e-12 * body_scale_force()) / indenter_.friction;
    std::vector<std::pair<int, double>> reactions;  // node, compressive reaction
    double turned = 0, now_squared = 0, before_squared = 0;
    for (int v : state.contact) {
      if (is_bottom_[3 * v + 2]) continue;
      reactions.emplace_back(v, std::max(0.0, normal_reaction_N(v, state)));
      if (const auto known = state.friction.find(v); known != state.friction.end()) {
        const double change = normals_relaxation_ * (reactions.back().second - known->second.normal_N);
        turned += change * known->second.normal_change_N;
        now_squared += change * change;
        before_squared += known->second.normal_change_N * known->second.normal_change_N;
      }
    }
    // An oscillation that halves at each update converges alone: left as it is. An update
    // in the direction of the last one takes back twice the share, up to all of it.
    if (turned < 0 && now_squared > 0.25 * before_squared) normals_relaxation_ *= 0.5;
    if (turned > 0) normals_relaxation_ = std::min(1.0, 2 * normals_relaxation_);
    bool changed = false;
    normals_tolerance_N_ = tolerance;
    normals_moved_N_ = 0;
    for (const auto& [v, normal_N] : reactions) {
      const Eigen::Matrix<double, 3, 2> basis =
          indenter_.sharp() ? Eigen::Matrix<double, 3, 2>(Eigen::Matrix<double, 3, 2>::Identity()) : Eigen::Matrix<double, 3, 2>(nearest_surface_point(v, state).frame.leftCols<2>());
      const bool joined = state.friction.count(v) == 0;
      LaggedFriction& lagged = state.friction[v];
      if (joined) count_slip_from(lagged, on_indenter_at_step_start(v) ? *committed_ : state, v);
      // A node that joins takes its reaction whole: it has no update to turn back on.
      const double change = (joined ? 1.0 : normals_relaxation_) * (normal_N - lagged.normal_N);
      // The potential depends on the plane, not on its basis (which turns with the radial
      // direction, undefined on the axis): compared as projectors.
      const Eigen::Matrix3d plane_moved = basis * basis.transpose() - lagged.tangent_basis * lagged.tangent_basis.transpose();
      const double moved = std::max(std::abs(change), normal_N * plane_moved.cwiseAbs().maxCoeff());
      normals_moved_N_ = std::max(normals_moved_N_, moved);
      if (moved > tolerance) changed = true;
      lagged.normal_N += change;
      lagged.normal_change_N = change;
      lagged.tangent_basis = basis;
    }
    return changed;
  }

  // The compressive reaction (N) of contact node v in the last evaluated state, along the
  // indenter's normal at the node's nearest surface point (the flat face's: z). On the
  // steep part of a rounded rim the vertical reaction alone is near zero however hard the
  // node presses.
  double normal_reaction_N(int v, const PunchState& state) const {
    if (indenter_.sharp()) return -force_[3 * v + 2];
    return -force_.segment<3>(3 * v).dot(nearest_surface_point(v, state).frame.col(2));
  }

  // The punch force (N) of the last evaluated state: the reactions on the contact nodes and
  // the friction forces' vertical part.
  double punch_reaction(const std::vector<int>& contact) const {
    double force = 0;
    for (int v : contact) force -= force_[3 * v + 2];
    return force + friction_lift_N_;
  }

  // The contact pressure (MPa, compressive positive) at each contact node: the nodal values
  // p of the pressure field Σ p_w N_w over the touch surface (zero at the free nodes) whose
  // consistent nodal loads ∫ p N_v dA are the contact reactions (N): M p = reaction, with M
  // the surface mass matrix of the contact nodes. Under a uniform pressure a quadratic
  // triangle's corner nodes carry no load at all, and with a gradient a small one of either
  // sign, while the pressure field is positive at them; at the edge of a curved contact,
  // where the pressure falls to zero, a node that pulls on the indenter gives a negative
  // one. (Judging the sum of the reactions over each node's patch instead kept such edge
  // nodes, held by their pressed neighbours: a ring of nodes pulling on a 6 mm sphere
  // pressed 0.3 mm into the test block lowered its force by 1.4 %.)
  std::vector<double> contact_pressure_MPa(const std::vector<int>& contact, const std::vector<double>& reaction_N) const {
    std::vector<double> pressure(mesh_.node_count(), 0.0);
    if (contact.empty()) return pressure;
    std::vector<int> slot(mesh_.node_count(), -1);
    for (size_t k = 0; k < contact.size(); ++k) slot[contact[k]] = static_cast<int>(k);
    const auto& tris = mesh_.touch_surface.triangles;
    std::vector<Eigen::Triplet<double>> entries;
    for (int t = 0; t < tris.cols(); ++t)
      for (int i = 0; i < tris.rows(); ++i) {
        if (slot[tris(i, t)] < 0) continue;
        for (int j = 0; j < tris.rows(); ++j)
          if (slot[tris(j, t)] >= 0) entries.emplace_back(slot[tris(i, t)], slot[tris(j, t)], surface_mass_[t](i, j));
      }
    SparseMatrix mass(static_cast<int>(contact.size()), static_cast<int>(contact.size()));
    mass.setFromTriplets(entries.begin(), entries.end());
    Eigen::VectorXd load(static_cast<int>(contact.size()));
    for (size_t k = 0; k < contact.size(); ++k) load[k] = reaction_N[contact[k]];
    const Eigen::SimplicialLDLT<SparseMatrix> factor(mass);
    if (factor.info() != Eigen::Success) throw NumericalError("nonlinear indent: the contact surface's mass matrix does not factorise (degenerate touch-surface triangles)");
    const Eigen::VectorXd values = factor.solve(load);
    for (size_t k = 0; k < contact.size(); ++k) pressure[contact[k]] = values[k];
    return pressure;
  }

  // Per node, what a contact node's release is judged on (negative: it pulls on the
  // indenter): under a sharp punch the sum of the normal reactions (N) over its patch,
  // under a curved indenter the contact pressure (MPa). See update_contact.
  std::vector<double> release_measure(const std::vector<int>& contact, const std::vector<double>& reaction_N) const {
    if (!indenter_.sharp()) return contact_pressure_MPa(contact, reaction_N);
    std::vector<double> patch_N(mesh_.node_count(), 0.0);
    for (int v : contact)
      for (int w : ring_[v]) patch_N[v] += reaction_N[w];
    return patch_N;
  }

  // Releases contact nodes under tension or slid past the rim, adds free nodes that
  // penetrate the punch. Returns true when the set changed.
  //  - Tension is not judged on a node's own reaction (along the indenter's normal): a
  //    quadratic triangle gives corner nodes reactions of either sign even under a uniform
  //    compressive pressure. Under a curved indenter it is judged on the contact pressure
  //    the reactions stand for (contact_pressure_MPa); under a sharp flat punch, on the
  //    sum of the reactions over the node's patch (itself and its touch-surface
  //    neighbours): the pressure recovered from the rim's singular reactions oscillates,
  //    negative a ring inside the rim (on linear triangles 16 of 171 footprint nodes
  //    released at once, and Newton failed), while the face's pressure is compressive
  //    everywhere.
  //  - Nodes from outside the undeformed footprint touch the face only from below (see
  //    below).
  //  - A contact node may slide up to a quarter of its node spacing beyond the rim before
  //    it is released: without this band the node on a sharp rim alternates forever.
  bool update_contact(PunchState& state) {
    std::vector<bool> active(mesh_.node_count(), false);
    std::vector<double> reaction_N(mesh_.node_count(), 0.0);
    for (int v : state.contact) {
      active[v] = true;
      if (!indenter_.bonded) reaction_N[v] = normal_reaction_N(v, state);  // bonded nodes are never released
    }
    const std::vector<double> compression = indenter_.bonded ? reaction_N : release_measure(state.contact, reaction_N);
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
        const double reach = indenter_.sharp() ? radius_ + 0.25 * spacing_[v] : radius_;
        keep = r <= reach && compression[v] >= 0;
      } else if (indenter_.sharp()) {
        // A footprint node back above the punch face penetrates it. A node from outside the
        // footprint inside the punch touches the face only when the face is nearer than
        // the side wall (add_side_wall): the nodes that wrap around the rim at large depth
        // meet the wall.
        keep = r <= radius_ && x[2] > plane + tolerance && (in_footprint_[v] || x[2] - plane < radius_ - r);
      } else {
        keep = r < radius_ && x[2] > plane + indenter_.height_mm(r) + tolerance;
      }
      if (keep) next.push_back(v);
      if (keep && !active[v] && indenter_.bonded) state.stuck_xy_mm[v] = state.u.segment<2>(3 * v);
      if (!keep && active[v]) state.friction.erase(v);
      changed |= keep != active[v];
    }
    state.contact = next;
    return changed;
  }

  // Newton on a fixed contact set. Depth control: the contact nodes follow the indenter at
  // state.depth_mm. Force control (force_N not null): the depth is one more unknown, and
  // each iteration solves the tangent system for two right-hand sides, the residual and a
  // unit depth increment, combined so that the linearised punch force equals force_N.
  // keep_factor: the last factorisation may precondition this solve's first tangent (the
  // contact set is the same and the state has moved little: only the contact frames, the
  // lagged friction normals or the friction's ε did).
  bool newton(PunchState& state, int& used, const double* force_N, bool keep_factor) {
    const int n = 3 * mesh_.node_count();
    const Constraints c = constraints_of(state);
    const std::vector<bool>& constrained = c.constrained;
    // Residual and constraints are judged in the contact frames (global axes elsewhere).
    Eigen::VectorXd rotated_force, rotated_u;
    const auto free_residual = [&] { return free_norm(in_frames(force_, c.frames, rotated_force), constrained); };
    const Eigen::VectorXd &target = c.target, &depth_direction = c.depth_direction;
    const std::vector<int>& contact_z = c.contact_z;
    const bool force_controlled = force_N != nullptr;
    if (force_controlled && contact_z.empty()) return false;  // nothing carries the force
    const auto force_mismatch = [&] { return force_controlled ? punch_reaction(state.contact) - *force_N : 0.0; };
    // The total potential: strain and friction energy less the work of the force on the punch.
    const auto potential = [&](double energy, double depth) { return energy - (force_controlled ? *force_N * depth : 0.0); };
    double energy = 0;
    friction_majorized_ = false;
    // The first solve of a press from rest starts where the constructor evaluated the body:
    // its force, tangent and energy are still in place (one assembly of the tangent less per
    // press path: 0.14 s of the 5.7 s corotational 0.5 N press at the pad's centre).
    const bool at_rest = tangent_at_rest_ && state.u.isZero(0);
    tangent_at_rest_ = false;
    if (at_rest) {
      energy = rest_energy_;
    } else {
      try {
        body_.evaluate(state.u, force_, &tangent_, &energy);
      } catch (const NumericalError&) {
        return false;
      }
    }
    friction_lift_N_ = add_contact_potentials(state, state.u, &energy, force_, &tangent_);
    if (!keep_factor) solver_->retire_preconditioner();
    int cut_steps_in_a_row = 0;
    // Friction's stick-slip transitions leave Newton in its linear phase for longer (up to
    // 24 iterations in a solve of the Coulomb sphere press of tests/test_nonlinear_indent.cpp).
    const bool frictional = indenter_.friction > 0;
    const int iteration_limit = frictional ? std::max(settings_.max_iterations, 60) : settings_.max_iterations;
    NewtonProgress progress;
    progress.iterations_to_gain_two_digits = frictional ? 40 : 10;
    for (int it = 0; it < iteration_limit; ++it) {
      if (settings_.max_total_iterations > 0 && iterations >= settings_.max_total_iterations) {
        char text[200];
        std::snprintf(text, sizeof text, "nonlinear indent: no equilibrium within the budget of %d Newton iterations (reached depth %.4g mm, force %.4g N)",
                      settings_.max_total_iterations, committed_depth_mm_, committed_force_N_);
        throw NumericalError(text);
      }
      ++iterations;
      ++used;
      Eigen::MatrixXd prescribed = Eigen::MatrixXd::Zero(n, force_controlled ? 2 : 1), rhs = Eigen::MatrixXd::Zero(n, prescribed.cols());
      const Eigen::VectorXd& u_in_frames = in_frames(state.u, c.frames, rotated_u);
      for (int dof = 0; dof < n; ++dof)
        if (constrained[dof]) prescribed(dof, 0) = target[dof] + state.depth_mm * depth_direction[dof] - u_in_frames[dof];
      const bool on_constraints = prescribed.col(0).cwiseAbs().maxCoeff() <= 1e-12 * size_mm_;
      rhs.col(0) = -force_;
      const FrictionHessians hessians = force_controlled ? friction_hessians(state) : FrictionHessians{};
      if (force_controlled) {
        prescribed.col(1) = depth_direction;
        rhs.col(1) = friction_depth_load(hessians);
      }
      Eigen::MatrixXd solution;
      // Conjugate gradients aim at the strict target in a loose solve too: a loose solve
      // that needs no update is followed by a strict one, which then starts where a strict
      // solve would have been (a tenth of the loose target cost the pad's corotational
      // 3 N press at its centre one more iteration, 5 -> 6).
      const double newton_target = settings_.residual_tolerance * reaction_scale(c.frames, constrained);
      if (!solve_tangent(state, c.frames, rhs, prescribed, constrained, solution, progress.regularisation, newton_target)) return false;
      Eigen::VectorXd du = solution.col(0);
      double depth_step = 0;
      if (force_controlled) {
        // Linearised reaction after the step: P − Σ_contact (K du)_z, K the body's stiffness
        // (the friction forces are the indenter's: they move with the slip and the depth
        // alike and leave the reaction's linearisation).
        const Eigen::MatrixXd k_du = body_stiffness_times(hessians, solution);
        double from_residual = 0, per_depth = 0;
        for (int dof : contact_z) {
          from_residual -= k_du(dof, 0);
          per_depth -= k_du(dof, 1);
        }
        // A punch force that does not grow with depth: the body snaps through under force
        // control; no step along this path reaches the force.
        if (!(per_depth > 0)) return false;
        depth_step = -(force_mismatch() + from_residual) / per_depth;
        du += depth_step * solution.col(1);
      }
      const double before = std::hypot(free_residual(), force_mismatch());
      const double potential_before = potential(energy, state.depth_mm);
      const double slope = force_.dot(du) + (force_controlled ? (friction_lift_N_ - *force_N) * depth_step : 0.0);
      // Backtracking line search; a trial with an element whose J is not positive at a
      // quadrature point is rejected (the neo-Hookean kernel's test; a 10-node element
      // folded at a node between its points, and a corotational element, pass it: the
      // presses count such elements in the state they converge to). Once the constraints
      // hold, a trial is accepted when it lowers the potential enough (Armijo) or the
      // residual: far from equilibrium the energy is the better guide, near it the energy
      // differences drown in round-off. Off the constraints (the first iteration of a step
      // moves them) the step is taken whole. A trial at the converged level is accepted
      // too: halving a step there only stalls Newton.
      const double depth_before = state.depth_mm;
      double alpha = 1;
      Eigen::VectorXd trial;
      bool accepted = false;
      for (int cut = 0; cut < 10; ++cut) {
        trial = state.u + alpha * du;
        state.depth_mm = depth_before + alpha * depth_step;
        bool evaluated = true;
        // The tangent too: most trials are accepted, and the next iteration needs it.
        try {
          body_.evaluate(trial, force_, &tangent_, &energy);
          friction_lift_N_ = add_contact_potentials(state, trial, &energy, force_, &tangent_);
        } catch (const NumericalError&) {
          evaluated = false;
        }
        if (evaluated) {
          const double after = std::hypot(free_residual(), force_mismatch());
          const bool descent = on_constraints && slope < 0 && potential(energy, state.depth_mm) <= potential_before + 1e-4 * alpha * slope;
          if (!on_constraints || descent || after < before || after <= residual_tolerance() * reaction_scale(c.frames, constrained)) {
            accepted = true;
            break;
          }
        }
        alpha *= 0.5;
      }
      const double trial_residual = free_residual();
      if (settings_.log) {
        char line[320], steps[32] = "";
        if (last_solve_ == kPreconditionedCg) std::snprintf(steps, sizeof steps, " (%d steps)", solver_->cg_steps);
        std::snprintf(line, sizeof line, "  iteration %d: residual %.3e -> %.3e N, step %.3g x |du| %.3e mm, %s%s, contact nodes %zu%s", it + 1, before,
                      std::hypot(trial_residual, force_mismatch()), accepted ? alpha : 2 * alpha, du.cwiseAbs().maxCoeff(), last_solve_, steps, state.contact.size(),
                      accepted ? "" : ", line search failed");
        settings_.log(line);
      }
      if (!accepted) return false;
      state.u = trial;
      residual = trial_residual;
      const double scale = reaction_scale(c.frames, constrained);
      // A step that moved the constraints but was cut (a trial inverted an element) left
      // the contact nodes (1 − α) of the way off the indenter: not converged, whatever the
      // free residual says. The increment test takes the whole Newton correction: after a
      // cut to α = 2⁻⁹ the step taken can be tiny while Newton still points far away.
      const bool at_tolerance = residual <= residual_tolerance() * scale && std::abs(force_mismatch()) <= residual_tolerance() * scale;
      const bool converged = at_tolerance && (on_constraints || alpha == 1) &&
                             (loose_solve_ || du.cwiseAbs().maxCoeff() <= settings_.increment_tolerance * size_mm_);
      if (converged) return true;
      if (progress.stalled(it, before, std::hypot(trial_residual, force_mismatch()), alpha == 1, at_tolerance)) return false;
      // With friction, line searches that keep cutting are a node flipping between stick,
      // whose Hessian is 2μN/ε along the slip, and slip, where it is zero: each Newton
      // step throws it across. The majoriser's Hessian (sim/friction.hpp) lowers the
      // potential at every whole step instead, at a linear rate; the exact Hessians come
      // back with the first whole step. A 6 mm sphere pressed 1.2 mm into the linear-tet
      // test block stalled at 1.09 mm with μ = 1 and at 0.389 mm with μ = 10 (load steps
      // below 1e-4 of the depth); now both reach it, in 592 and 566 Newton iterations,
      // and μ = 0.3 in 622 instead of 638, to the same force (2026-12-21, ε then ending at
      // a 64th of the increment).
      cut_steps_in_a_row = alpha < 1 ? cut_steps_in_a_row + 1 : 0;
      const bool majorize = friction_majorized_ ? alpha < 1 : cut_steps_in_a_row >= 3;
      if (frictional && majorize != friction_majorized_) {
        if (settings_.log) settings_.log(majorize ? "  line search cut three steps in a row: friction Hessians majorised" : "  a whole step: exact friction Hessians");
        // The accepted trial was evaluated at state.u; the majoriser shares the potential's
        // value and gradient, so only the friction Hessians in the tangent change.
        for (const auto& [v, h] : friction_hessians(state)) add_node_block(v, -h);
        friction_majorized_ = majorize;
        for (const auto& [v, h] : friction_hessians(state)) add_node_block(v, h);
      }
    }
    return false;
  }

  // Solves the tangent system. The rows of rhs and prescribed and the constraints of the
  // nodes in `frames` are in those frames; the solution is returned in global axes.
  bool solve_tangent(const PunchState& state, const NodeFrames& frames, const Eigen::MatrixXd& rhs, const Eigen::MatrixXd& prescribed,
                     const std::vector<bool>& constrained, Eigen::MatrixXd& solution, int& regularisation, double newton_target) {
    // A projected tangent replaces tangent_ itself, with or without frames: the force
    // control's linearised punch reaction (body_stiffness_times) then uses the matrix
    // the step was solved with, less any diagonal shift (which leaves the constrained rows,
    // and so the reaction, as they are).
    const auto project = [&](SparseMatrix& k) {
      Eigen::VectorXd unused;
      body_.evaluate(state.u, unused, &tangent_, nullptr, true);
      add_contact_potentials(state, state.u, nullptr, unused, &tangent_);
      if (&k == &tangent_) return;
      k = tangent_;
      rotate_node_blocks(k, frames);
    };
    if (frames.empty())
      return solve_regularised(*solver_, tangent_, project, rhs, prescribed, constrained, settings_.reuse_factorization, solution, &last_solve_, &regularisation, newton_target);
    rotated_tangent_ = tangent_;
    rotate_node_blocks(rotated_tangent_, frames);
    Eigen::MatrixXd rhs_in_frames = rhs;
    rotate_node_rows(rhs_in_frames, frames, true);
    if (!solve_regularised(*solver_, rotated_tangent_, project, rhs_in_frames, prescribed, constrained, settings_.reuse_factorization, solution, &last_solve_,
                           &regularisation, newton_target))
      return false;
    rotate_node_rows(solution, frames, false);
    return true;
  }

  double free_norm(const Eigen::VectorXd& r, const std::vector<bool>& constrained) const {
    double sum = 0;
    for (int dof = 0; dof < r.size(); ++dof)
      if (!constrained[dof]) sum += r[dof] * r[dof];
    return std::sqrt(sum);
  }

  // The force scale of the residual test: the reaction on the constrained DOFs (N).
  double reaction_scale(const NodeFrames& frames, const std::vector<bool>& constrained) const {
    Eigen::VectorXd rotated;
    const Eigen::VectorXd& reactions = in_frames(force_, frames, rotated);
    double reaction = 0;
    for (int dof = 0; dof < reactions.size(); ++dof)
      if (constrained[dof]) reaction += reactions[dof] * reactions[dof];
    // The floor: at (nearly) no load the reactions vanish, while the internal force keeps a
    // round-off of about 1e-16 of the stiffness scale (F = I + ∇u loses the digits of a tiny
    // ∇u): 1e-6 of the body's force scale leaves a residual target of 1e-14 of it.
    return std::max(std::sqrt(reaction), 1e-6 * body_scale_force());
  }

  double body_scale_force() const { return tangent_.diagonal().cwiseAbs().maxCoeff() * size_mm_; }

  // Newton's residual tolerance (of the punch reaction): 1e4 times looser (1e-4 by
  // default) for the solves before the contact updates have settled
  // (equilibrate_with_contact).
  double residual_tolerance() const { return loose_solve_ ? 1e4 * settings_.residual_tolerance : settings_.residual_tolerance; }

  const NonlinearBody& body_;
  const TetMesh& mesh_;
  Vec2 center_;
  RigidIndenter indenter_;
  double radius_;
  NewtonSettings settings_;
  std::vector<int> touch_;
  std::vector<bool> is_bottom_;
  std::vector<bool> in_footprint_;       // per node: under the punch in the reference configuration
  std::vector<std::vector<int>> ring_;         // sharp, not bonded: touch_surface_rings
  std::vector<Eigen::MatrixXd> surface_mass_;  // curved, not bonded: touch_surface_mass
  std::vector<double> spacing_;  // per node: distance to its nearest touch-surface neighbour (mm)
  std::vector<double> wall_stiffness_;  // per touch node: the side wall's penalty stiffness (N/mm)
  double top_z_ = 0, size_mm_ = 1;
  int attempts_ = 0;
  double committed_depth_mm_ = 0, committed_force_N_ = 0;  // the last accepted load step
  Eigen::VectorXd force_;
  const PunchState* committed_ = nullptr;        // the state the current load step began from
  double friction_lift_N_ = 0;                   // the friction's share of the punch force in the last evaluation of force_
  double friction_slip_mm_ = 0;                  // ε of the friction mollifier in this load step
  bool loose_solve_ = false;                     // a solve before the contact updates have settled
  bool friction_majorized_ = false;              // friction Hessians replaced by their majorisers (newton)
  bool last_attempt_failed_ = false;             // the last load step attempted did not converge
  std::optional<HeldContact> step_held_;         // the last load step attempted ended on a held set, so judged
  double normals_moved_N_ = 0, normals_tolerance_N_ = 0;  // the last update of the friction normals, for the log
  double normals_relaxation_ = 1;                          // the share of a normal-force update taken (update_friction_normals)
  const char* last_solve_ = "";                  // how the last tangent system was solved, for the log
  SparseMatrix tangent_;
  bool tangent_at_rest_ = false;                 // force_ and tangent_ are the body's at u = 0, as the constructor left them
  double rest_energy_ = 0;                       // the body's strain energy at u = 0
  SparseMatrix rotated_tangent_;                 // tangent_ in the contact frames (the factor refers to it)
  std::unique_ptr<FixedPatternSolver> solver_;
};

}  // namespace

RigidIndenter::ProfilePoint RigidIndenter::closest_point(double rho, double zeta) const {
  // Both curved profiles are circular arcs in the meridian plane: the sphere about (0, R),
  // a rounded rim about (a − ρ, ρ); the flat face and the side wall are straight.
  const bool on_arc = shape == Shape::sphere || rho > radius_mm - edge_radius_mm;
  if (!on_arc) return {rho, 0.0, 0.0, 1.0};
  const double arc_radius = shape == Shape::sphere ? radius_mm : edge_radius_mm;
  const double center_rho = shape == Shape::sphere ? 0.0 : radius_mm - edge_radius_mm;
  const double d_rho = rho - center_rho, d_zeta = zeta - arc_radius;
  if (shape == Shape::flat && d_zeta >= 0) return {radius_mm, zeta, -1.0, 0.0};
  const double length = std::hypot(d_rho, d_zeta);
  if (!(length > 0)) return {center_rho, 0.0, 0.0, 1.0};
  return {center_rho + arc_radius * d_rho / length, arc_radius + arc_radius * d_zeta / length, -d_rho / length, -d_zeta / length};
}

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

struct PressPath::Impl {
  Impl(const NonlinearBody& body, const Vec2& center, const RigidIndenter& indenter, const NewtonSettings& settings)
      : body(body), mesh(body.mesh()), solver(body, center, indenter, settings) {
    state.u = Eigen::VectorXd::Zero(3 * mesh.node_count());
    for (const SurfacePatch& wall : mesh.cavities) reference_volumes.push_back(cavity_volume_mm3(mesh, wall));
  }
  const NonlinearBody& body;
  const TetMesh& mesh;
  PunchSolver solver;
  PunchState state;
  bool touched = false;  // a curved indenter has been pressed until a few nodes touch
  std::vector<double> reference_volumes;
};

PressPath::PressPath(const NonlinearBody& body, const Vec2& center, const RigidIndenter& indenter, const NewtonSettings& settings) {
  if (nodes_under_punch(body.mesh(), center, indenter.radius_mm).empty()) throw InputError("indent: no touch-surface node lies under the indenter");
  impl_ = std::make_unique<Impl>(body, center, indenter, settings);
}

PressPath::~PressPath() = default;

IndentResult PressPath::press_to(const IndentControl& control) {
  Impl& p = *impl_;
  PunchState& state = p.state;
  if (control.kind == IndentControl::Kind::force && control.value == 0) {
    // No force: the body at rest, the indenter just touching it (the contact set would
    // empty on the way, and with it what carries a force). The path starts again from here.
    state = PunchState{};
    state.u = Eigen::VectorXd::Zero(3 * p.mesh.node_count());
    p.touched = false;
    p.solver.back_at_rest();
  } else if (control.kind == IndentControl::Kind::depth) {
    p.solver.advance(state, false, control.value);
  } else {
    // A curved indenter first touches one node: press by depth until a few nodes touch,
    // then let the force lead. A sharp punch carries the force on its footprint at once.
    if (!p.touched && p.solver.curved_indenter()) p.solver.advance(state, false, std::max(1e-3 * p.mesh.nodes_mm.row(2).maxCoeff(), 1.5 * p.solver.first_touch_depth()));
    p.solver.advance(state, true, control.value);
  }
  // Depth or force 0: back at rest, the indenter just touching; a curved indenter pressed
  // by depth short of its first touch has not touched either.
  p.touched = control.value > 0 && !state.contact.empty();
  const TetMesh& mesh = p.mesh;
  IndentResult result;
  result.depth_mm = state.depth_mm;
  result.force_N = state.force_N;
  result.displacement_mm = state.u;
  for (size_t c = 0; c < mesh.cavities.size(); ++c) result.volume_change_uL.push_back(cavity_volume_mm3(mesh, mesh.cavities[c], state.u) - p.reference_volumes[c]);
  result.contact_nodes = static_cast<int>(state.contact.size());
  std::vector<bool> active(mesh.node_count(), false);
  for (int v : state.contact) active[v] = true;
  // The deformed contact area projected on the xy plane. A sharp punch's contact ends at
  // its rim, an edge of the rim-conforming mesh: the triangles whose corners all touch. A
  // curved contact ends between its last contact node and the first free one: each contact
  // node's share of the touch surface, a third of each triangle to its corners (a
  // quadratic triangle split into its four corner and mid-edge triangles first); counting
  // whole triangles would give no area to a contact narrower than a triangle.
  const auto& tris = mesh.touch_surface.triangles;
  const bool whole_triangles = !p.solver.curved_indenter();
  const auto add_area = [&](int a, int b, int c) {
    const int nodes[3] = {a, b, c};
    if (whole_triangles && !(active[a] && active[b] && active[c])) return;
    Eigen::Vector3d x[3];
    for (int k = 0; k < 3; ++k) x[k] = mesh.nodes_mm.col(nodes[k]) + state.u.segment<3>(3 * nodes[k]);
    const double area = 0.5 * std::abs((x[1] - x[0]).cross(x[2] - x[0]).z());
    for (int v : nodes)
      if (active[v]) result.contact_area_mm2 += area / 3;
  };
  for (int t = 0; t < tris.cols(); ++t) {
    if (tris.rows() == 3 || whole_triangles) {
      add_area(tris(0, t), tris(1, t), tris(2, t));
      continue;
    }
    add_area(tris(0, t), tris(3, t), tris(5, t));
    add_area(tris(3, t), tris(1, t), tris(4, t));
    add_area(tris(5, t), tris(4, t), tris(2, t));
    add_area(tris(3, t), tris(4, t), tris(5, t));
  }
  result.newton_iterations = p.solver.iterations;
  result.factorizations = p.solver.factorizations();
  result.depth_steps = p.solver.steps;
  result.residual_N = p.solver.residual;
  result.folded_elements = p.body.folded_elements(state.u);
  result.held_contact = p.solver.held;
  return result;
}

Eigen::VectorXd PressPath::volume_rate_uL_per_N() {
  Impl& p = *impl_;
  if (!p.touched) throw NumericalError("nonlinear indent: no press yet, so no volume rate");
  const auto [du_per_mm, stiffness_N_per_mm] = p.solver.depth_rate(p.state);
  if (!(stiffness_N_per_mm > 0))
    throw NumericalError("nonlinear indent: the punch force does not grow with depth at " + format_number(p.state.depth_mm) + " mm: no volume rate per force");
  Eigen::VectorXd rate(p.mesh.cavities.size());
  for (size_t c = 0; c < p.mesh.cavities.size(); ++c)
    rate[c] = cavity_volume_gradient(p.mesh, p.mesh.cavities[c], p.state.u).dot(du_per_mm) / stiffness_N_per_mm;
  return rate;
}

PressurizeResult pressurize_nonlinear(const NonlinearBody& body, int cavity, double pressure_MPa, const NewtonSettings& settings) {
  const TetMesh& mesh = body.mesh();
  const SurfacePatch& wall = mesh.cavities.at(cavity);
  const int n = 3 * mesh.node_count();
  std::vector<bool> fixed(n, false);
  for (int dof : bottom_dofs(mesh)) fixed[dof] = true;
  const double size_mm = (mesh.nodes_mm.rowwise().maxCoeff() - mesh.nodes_mm.rowwise().minCoeff()).maxCoeff();
  Eigen::VectorXd force;
  SparseMatrix tangent;
  body.evaluate(Eigen::VectorXd::Zero(n), force, &tangent);
  FixedPatternSolver solver(tangent);
  PressurizeResult result;
  const auto free_norm = [&](const Eigen::VectorXd& r) {
    double sum = 0;
    for (int dof = 0; dof < n; ++dof)
      if (!fixed[dof]) sum += r[dof] * r[dof];
    return std::sqrt(sum);
  };
  // Newton at pressure p from u on the potential W(u) − p·V(u); false when it fails.
  const auto newton = [&](Eigen::VectorXd& u, double p, int& used) {
    double energy = 0;
    try {
      body.evaluate(u, force, &tangent, &energy);
    } catch (const NumericalError&) {
      return false;
    }
    Eigen::VectorXd load = p * cavity_volume_gradient(mesh, wall, u);
    double volume = cavity_volume_mm3(mesh, wall, u);
    solver.retire_preconditioner();
    const double scale = std::max(free_norm(load), 1e-300);
    NewtonProgress progress;
    for (int it = 0; it < settings.max_iterations; ++it) {
      ++result.newton_iterations;
      ++used;
      Eigen::VectorXd residual = force - load;
      for (int dof = 0; dof < n; ++dof)
        if (fixed[dof]) residual[dof] = 0;
      SparseMatrix k = tangent - p * cavity_volume_hessian(mesh, wall, u);
      const auto project = [&](SparseMatrix& target) {
        Eigen::VectorXd unused;
        body.evaluate(u, unused, &target, nullptr, true);
      };
      Eigen::MatrixXd solution;
      if (!solve_regularised(solver, k, project, -residual, Eigen::MatrixXd::Zero(n, 1), fixed, settings.reuse_factorization, solution, nullptr,
                             &progress.regularisation, settings.residual_tolerance * scale))
        return false;
      const Eigen::VectorXd du = solution.col(0);
      const double before = residual.norm(), potential_before = energy - p * volume, slope = residual.dot(du);
      // Backtracking as for the punch: Armijo on the potential, or a lower residual.
      double alpha = 1;
      bool accepted = false;
      Eigen::VectorXd trial;
      for (int cut = 0; cut < 10 && !accepted; ++cut, alpha *= 0.5) {
        trial = u + alpha * du;
        try {
          body.evaluate(trial, force, &tangent, &energy);
        } catch (const NumericalError&) {
          continue;
        }
        load = p * cavity_volume_gradient(mesh, wall, trial);
        volume = cavity_volume_mm3(mesh, wall, trial);
        const double after = free_norm(force - load);
        accepted = (slope < 0 && energy - p * volume <= potential_before + 1e-4 * alpha * slope) || after < before ||
                   after <= settings.residual_tolerance * scale;
        if (accepted) break;
      }
      if (!accepted) return false;
      u = trial;
      result.residual_N = free_norm(force - load);
      const bool at_tolerance = result.residual_N <= settings.residual_tolerance * scale;
      if (at_tolerance && du.cwiseAbs().maxCoeff() <= settings.increment_tolerance * size_mm) return true;
      if (progress.stalled(it, before, result.residual_N, alpha == 1, at_tolerance)) return false;
    }
    return false;
  };
  // Adaptive pressure steps with a linear predictor from the last increment.
  Eigen::VectorXd u = Eigen::VectorXd::Zero(n), previous_u = u;
  double reached = 0, previous_reached = 0, step = pressure_MPa;
  int attempts = 0;
  while (std::abs(pressure_MPa - reached) > 1e-14 * std::abs(pressure_MPa)) {
    if (++attempts > settings.max_depth_steps)
      throw NumericalError("nonlinear pressurize: no convergence within " + std::to_string(settings.max_depth_steps) + " pressure steps");
    const double target = std::abs(pressure_MPa - reached) < std::abs(step) ? pressure_MPa : reached + step;
    Eigen::VectorXd trial = u;
    if (reached != previous_reached) trial += (target - reached) / (reached - previous_reached) * (u - previous_u);
    int used = 0;
    if (newton(trial, target, used)) {
      previous_u = u, previous_reached = reached;
      u = trial, reached = target;
      ++result.load_steps;
      char where[60];
      std::snprintf(where, sizeof where, "at %.4g kPa", reached * 1e3);
      check_cavities(mesh, u, "nonlinear pressurize", where);
      if (used <= 4) step *= 1.5;
    } else {
      step = 0.5 * (target - reached);  // the increment tried, which may be shorter than step
      if (std::abs(step) < 1e-4 * std::abs(pressure_MPa)) {
        char text[300];
        std::snprintf(text, sizeof text,
                      "nonlinear pressurize: no equilibrium beyond %.4g kPa (asked: %.4g kPa); pressure steps down to 1e-4 of the load failed to "
                      "converge: the cavity wall snaps or elements fold there",
                      reached * 1e3, pressure_MPa * 1e3);
        throw NumericalError(text);
      }
    }
  }
  for (const SurfacePatch& w : mesh.cavities) result.volume_change_uL.push_back(cavity_volume_mm3(mesh, w, u) - cavity_volume_mm3(mesh, w));
  result.folded_elements = body.folded_elements(u);
  result.displacement_mm = std::move(u);
  result.factorizations = solver.factorizations;
  return result;
}

IndentResult indent_rigid_nonlinear(const NonlinearBody& body, const Vec2& center, const RigidIndenter& indenter, const IndentControl& control,
                                    const NewtonSettings& settings) {
  return PressPath(body, center, indenter, settings).press_to(control);
}

}  // namespace cavsim
