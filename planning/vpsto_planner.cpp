#include "planning/vpsto_planner.hpp"

#include <algorithm>
#include <cstdio>
#include <chrono>
#include <cmath>
#include <limits>

#include "control/crane/hydraulics.hpp"
#include "control/crane/inverse_kinematics.hpp"
#include "planning/cmaes.hpp"
#include "planning/via_point_spline.hpp"

namespace craneassist::planning {

using crane::kActuated;
using crane::kLinks;

const char* toString(PlanError e) {
  switch (e) {
    case PlanError::kNone: return "none";
    case PlanError::kGoalUnreachable: return "goal_unreachable";
    case PlanError::kNoCollisionFreePath: return "no_collision_free_path";
    case PlanError::kCancelled: return "cancelled";
  }
  return "unknown";
}

namespace {

using Clock = std::chrono::steady_clock;

double secondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

constexpr double kLimitSlack = 1e-9;  // rad or m

struct Limits {
  JointVector5 velocity, acceleration, lower, upper;
  explicit Limits(const crane::CraneModel& m) {
    for (int i = 0; i < kActuated; ++i) {
      velocity[i] = m.limits[i].max_velocity;
      acceleration[i] = m.limits[i].max_acceleration;
      lower[i] = m.limits[i].min;
      upper[i] = m.limits[i].max;
    }
  }
};

// Pump flow per unit path speed at one point: Q^ = sum_l A_l(sign d'_l) |d'_l|, d'_l the
// stroke's derivative along the normalised path.
double flowPerPathSpeed(const crane::CraneModel& m, const JointVector5& q, const JointVector5& dq_ds) {
  crane::ActuatedVectorD qa = q, qd = dq_ds;
  return crane::pumpFlow<double>(m, qa, qd);
}

// Cost of one candidate: duration + weighted collision and joint-limit penalties.
class Evaluator {
 public:
  Evaluator(const crane::CraneModel& m, const DistanceSource& d, const ViaPointBasis& basis, const JointVector5& start,
            const JointVector5& goal, const PlannerOptions& o, const std::array<double, kLinks>& threshold)
      : m_(m), d_(d), basis_(basis), start_(start), goal_(goal), o_(o), limits_(m), threshold_(threshold) {
    // A start or goal marginally outside a limit (noise at an end stop) widens it there.
    limits_.lower = limits_.lower.cwiseMin(start).cwiseMin(goal);
    limits_.upper = limits_.upper.cwiseMax(start).cwiseMax(goal);
  }

  struct Result {
    double duration = 0, collision = 0, joint_limits = 0, cost = 0;
    bool feasible() const { return collision == 0 && joint_limits == 0; }
  };

  Result evaluate(const std::vector<JointVector5>& via) const {
    const Eigen::MatrixXd W = basis_.weights(start_, via, goal_);
    const Eigen::MatrixXd P = basis_.position() * W;
    const Eigen::MatrixXd V = basis_.velocity() * W;
    const Eigen::MatrixXd A = basis_.acceleration() * W;
    Result r;
    r.duration = minimumDuration(V, A, limits_.velocity, limits_.acceleration);
    for (int k = 0; k < P.rows(); ++k) {
      const JointVector5 q = P.row(k).transpose();
      r.duration = std::max(r.duration, flowPerPathSpeed(m_, q, V.row(k).transpose()) / m_.pump_max_flow);
      for (int j = 0; j < kActuated; ++j) {
        // Within kLimitSlack of a limit counts as inside: a start or an IK goal exactly on a
        // limit is reproduced by the basis only to rounding, and 1e-17 beyond it must not
        // make every candidate infeasible.
        const double over = std::max(0.0, q[j] - limits_.upper[j] - kLimitSlack) +
                            std::max(0.0, limits_.lower[j] - kLimitSlack - q[j]);
        r.joint_limits += o_.joint_limit_weight * over * over;
      }
      if (k % o_.collision_stride != 0 && k != P.rows() - 1) continue;
      const LinkClearance c = linkClearance(m_, d_, hanging(q));
      for (int link = 0; link < kLinks; ++link) {
        const double short_of = std::max(0.0, threshold_[link] - c[link]);
        r.collision += o_.collision_weights[link] * short_of * short_of;
      }
    }
    r.cost = r.duration + r.collision + r.joint_limits;
    return r;
  }

 private:
  const crane::CraneModel& m_;
  const DistanceSource& d_;
  const ViaPointBasis& basis_;
  JointVector5 start_, goal_;
  const PlannerOptions& o_;
  Limits limits_;
  std::array<double, kLinks> threshold_;
};

// The via-points of a whitened CMA-ES sample: mean + L x per joint.
std::vector<JointVector5> viaOf(const Eigen::VectorXd& x, const std::vector<JointVector5>& mean,
                                const Eigen::MatrixXd& L) {
  const int n = static_cast<int>(mean.size());
  std::vector<JointVector5> via = mean;
  for (int j = 0; j < kActuated; ++j) {
    const Eigen::VectorXd offset = L * x.segment(j * n, n);
    for (int i = 0; i < n; ++i) via[i][j] += offset[i];
  }
  return via;
}

// Where each CMA-ES run starts, in whitened coordinates: the straight joint-space move,
// then the same move folded in mid-way (boom up, arm folded, telescope in: the crane
// pulls in to pass a tall obstacle in its way), then the straight move again with other
// samples.
Eigen::VectorXd initialSample(int run, const ViaPointBasis& basis, const Eigen::MatrixXd& L,
                              const crane::CraneModel& m) {
  const int n = basis.viaCount();
  Eigen::VectorXd x = Eigen::VectorXd::Zero(n * kActuated);
  if (run % 3 != 1) return x;
  const JointVector5 lift(0.0, 0.35, -0.6, -0.5 * (m.limits[crane::kTelescope].max - m.limits[crane::kTelescope].min),
                          0.0);
  for (int j = 0; j < kActuated; ++j) {
    Eigen::VectorXd bump(n);
    for (int i = 0; i < n; ++i) bump[i] = lift[j] * std::sin(M_PI * basis.knotPoints()[i + 1]);
    x.segment(j * n, n) = L.triangularView<Eigen::Lower>().solve(bump);
  }
  return x;
}

bool cancelled(const PlannerOptions& o) { return o.cancel && o.cancel->load(std::memory_order_relaxed); }

PlanResult failure(PlanError e, std::string message, Clock::time_point start);

// A cancelled plan, with the work done so far counted.
PlanResult cancelledAfter(const PlanResult& counts, Clock::time_point start) {
  PlanResult r = failure(PlanError::kCancelled, "cancelled", start);
  r.iterations = counts.iterations;
  r.evaluations = counts.evaluations;
  return r;
}

PlanResult failure(PlanError e, std::string message, Clock::time_point start) {
  PlanResult r;
  r.error = e;
  r.message = std::move(message);
  r.planning_time = secondsSince(start);
  return r;
}

double minRadius(const crane::CraneModel& m) {
  double r = std::min({m.collision.boom_radius, m.collision.arm_radius, m.collision.telescope_radius});
  for (const auto& s : m.collision.gripper) r = std::min(r, s.radius);
  return r;
}

// The best via-points CMA-ES finds for `evaluator` within `budget` seconds from `t0`: first
// the straight joint-space move (`mean`), or the plan to repair (`repair`, non-null), then
// CMA-ES runs (see initialSample; a repair's first run starts at it); a run ends when it
// converges or stalls and the next one starts elsewhere with another seed: restarts
// against local minima such as the long way round an obstacle, while the budget lasts.
struct Search {
  std::vector<JointVector5> best_via;  // empty: nothing feasible
  double best_duration = std::numeric_limits<double>::infinity();
  Evaluator::Result best_infeasible;
};

Search search(const Evaluator& evaluator, const ViaPointBasis& basis, const std::vector<JointVector5>& mean,
              const Eigen::MatrixXd& L, const crane::CraneModel& m, const PlannerOptions& o,
              const std::vector<JointVector5>* repair, Clock::time_point t0, double budget, PlanResult& counts) {
  const std::vector<JointVector5>& first = repair ? *repair : mean;
  Search out;
  double best_cost = std::numeric_limits<double>::infinity();
  {
    const Evaluator::Result e = evaluator.evaluate(first);
    ++counts.evaluations;
    best_cost = e.cost;
    out.best_infeasible = e;
    if (e.feasible()) {
      out.best_duration = e.duration;
      out.best_via = first;
    }
  }
  // `first` in whitened coordinates: via = mean + L x per joint.
  Eigen::VectorXd x_first;
  if (repair) {
    const int n = basis.viaCount();
    x_first.resize(n * kActuated);
    for (int j = 0; j < kActuated; ++j) {
      Eigen::VectorXd offset(n);
      for (int i = 0; i < n; ++i) offset[i] = first[i][j] - mean[i][j];
      x_first.segment(j * n, n) = L.triangularView<Eigen::Lower>().solve(offset);
    }
  }
  std::vector<double> costs(o.population);
  for (int run = 0; run <= o.restarts && secondsSince(t0) < budget && !cancelled(o); ++run) {
    CmaesOptions cma;
    cma.population = o.population;
    cma.sigma = o.sigma * (run < 2 ? 1.0 : 1.5) * (repair && run == 0 ? 0.5 : 1.0);
    cma.seed = o.seed + 7919 * run;
    cma.max_iterations = o.max_iterations;
    Cmaes cmaes(repair && run == 0 ? x_first : initialSample(run, basis, L, m), cma);
    double run_best_duration = std::numeric_limits<double>::infinity();
    double run_best_cost = run_best_duration;
    int stalled = 0;
    while (secondsSince(t0) < budget && !cmaes.converged()) {
      const std::vector<Eigen::VectorXd>& samples = cmaes.ask();
      const double before = run_best_duration, cost_before = run_best_cost;
      for (std::size_t i = 0; i < samples.size(); ++i) {
        if (cancelled(o)) return out;
        const std::vector<JointVector5> via = viaOf(samples[i], mean, L);
        const Evaluator::Result e = evaluator.evaluate(via);
        ++counts.evaluations;
        costs[i] = e.cost;
        if (e.feasible()) {
          run_best_duration = std::min(run_best_duration, e.duration);
          if (e.duration < out.best_duration) {
            out.best_duration = e.duration;
            out.best_via = via;
          }
        }
        run_best_cost = std::min(run_best_cost, e.cost);
        if (e.cost < best_cost) {
          best_cost = e.cost;
          out.best_infeasible = e;
        }
      }
      cmaes.tell(costs);
      ++counts.iterations;
      // Once this run has a collision-free plan, it ends when neither that nor its best
      // cost (penalties included: it may still be crossing an obstacle towards a faster
      // corridor) improves by `stall_gain` for `stall_iterations` iterations.
      const bool improved =
          run_best_duration < before * (1 - o.stall_gain) || run_best_cost < cost_before * (1 - o.stall_gain);
      stalled = improved ? 0 : stalled + 1;
      if (std::isfinite(run_best_duration) && stalled >= o.stall_iterations) break;
    }
  }
  return out;
}

}  // namespace

TrajectoryCheck checkTrajectory(const crane::CraneModel& m, const DistanceSource& d, const CubicSpline& reference,
                                double sample_fraction) {
  const Limits limits(m);
  const double step_limit = sample_fraction * minRadius(m);
  // Sampling: refine until no sphere moves more than the allowed step between samples.
  int n = std::max(50, static_cast<int>(std::ceil(reference.duration() / 0.02)));
  for (int attempt = 0; attempt < 4; ++attempt) {
    double worst_step = 0;
    crane::SphereSet<double> previous = crane::collisionSpheres(m, hanging(reference.position(0)));
    for (int k = 1; k <= n; ++k) {
      const crane::SphereSet<double> s = crane::collisionSpheres(m, hanging(reference.position(reference.duration() * k / n)));
      for (int link = 0; link < kLinks; ++link) {
        for (int i = 0; i < std::min(s.count[link], previous.count[link]); ++i) {
          worst_step = std::max(worst_step, (s.center[link][i] - previous.center[link][i]).norm());
        }
      }
      previous = s;
    }
    if (worst_step <= step_limit) break;
    n = static_cast<int>(std::ceil(n * worst_step / step_limit)) + 1;
  }
  TrajectoryCheck c;
  c.samples = n + 1;
  for (int k = 0; k <= n; ++k) {
    const SplineSample s = reference.evaluate(reference.duration() * k / n);
    for (int j = 0; j < kActuated; ++j) {
      c.velocity_ratio = std::max(c.velocity_ratio, std::abs(s.velocity[j]) / limits.velocity[j]);
      c.acceleration_ratio = std::max(c.acceleration_ratio, std::abs(s.acceleration[j]) / limits.acceleration[j]);
    }
    c.flow_ratio = std::max(c.flow_ratio, flowPerPathSpeed(m, s.position, s.velocity) / m.pump_max_flow);
    const LinkClearance cl = linkClearance(m, d, hanging(s.position));
    for (int link = 0; link < kLinks; ++link) c.link_clearance[link] = std::min(c.link_clearance[link], cl[link]);
    c.min_clearance = std::min(c.min_clearance, *std::min_element(cl.begin(), cl.end()));
  }
  return c;
}

PlanResult planToPose(const crane::CraneModel& m, const DistanceSource& d, const crane::JointVectorD& start,
                      const crane::GripperPose& goal, const PlannerOptions& o) {
  const Clock::time_point t0 = Clock::now();
  crane::IkOptions ik;
  ik.ground_z = o.ground_z;
  const crane::IkResult target = crane::solveInverseKinematics(m, goal, start, ik);
  if (!target.ok) {
    return failure(PlanError::kGoalUnreachable,
                   std::string("no configuration reaches the pose (") + crane::toString(target.failure) + "): " +
                       target.message,
                   t0);
  }
  // The IK answer nearest to the start may put the boom or arm into an obstacle while
  // another member of the redundant family (another telescope extension) is clear:
  // try the family before giving up on the pose.
  crane::JointVectorD goal_q = target.q;
  const auto collides = [&](const crane::JointVectorD& q) {
    const LinkClearance c = linkClearance(m, d, hanging(q.head<kActuated>()));
    return *std::min_element(c.begin(), c.end()) < 0;
  };
  if (collides(goal_q)) {
    double best_distance = std::numeric_limits<double>::infinity();
    const crane::JointLimits& tele = m.limits[crane::kTelescope];
    for (int k = 0; k <= 8; ++k) {
      crane::JointVectorD seed = start;
      seed[crane::kTelescope] = tele.min + (tele.max - tele.min) * k / 8.0;
      const crane::IkResult alt = crane::solveInverseKinematics(m, goal, seed, ik);
      if (!alt.ok || collides(alt.q)) continue;
      const double distance = (alt.q - start).head<kActuated>().norm();
      if (distance < best_distance) {
        best_distance = distance;
        goal_q = alt.q;
      }
    }
  }
  PlanResult r = planToConfiguration(m, d, start, goal_q, o);
  r.planning_time = secondsSince(t0);
  return r;
}

PlanResult planToConfiguration(const crane::CraneModel& m, const DistanceSource& d, const crane::JointVectorD& start,
                               const crane::JointVectorD& goal, const PlannerOptions& o) {
  const Clock::time_point t0 = Clock::now();
  const JointVector5 qs = start.head<kActuated>(), qg = goal.head<kActuated>();
  const LinkClearance at_start = linkClearance(m, d, hanging(qs));
  const LinkClearance at_goal = linkClearance(m, d, hanging(qg));
  for (int link = 0; link < kLinks; ++link) {
    if (at_goal[link] < 0) {
      PlanResult r = failure(PlanError::kNoCollisionFreePath,
                             std::string("the goal configuration is in collision: the ") + crane::kLinkNames[link] +
                                 " would be " + std::to_string(-at_goal[link]) + " m inside an obstacle",
                             t0);
      r.goal = goal;  // the caller may say what holds it (the navigator: unobserved space there)
      return r;
    }
  }
  const LinkClearance threshold = relaxedThresholds(o.clearance, at_start, at_goal);

  if ((qg - qs).cwiseAbs().maxCoeff() < 1e-6) {  // already there: a reference that holds
    PlanResult hold;
    hold.ok = true;
    hold.goal = goal;
    hold.duration = 0.1;
    hold.reference = CubicSpline::interpolate({0.0, hold.duration}, {qs, qs}, JointVector5::Zero(), JointVector5::Zero());
    hold.min_clearance = *std::min_element(at_start.begin(), at_start.end());
    hold.planning_time = secondsSince(t0);
    return hold;
  }
  const ViaPointBasis basis(o.via_points, o.evaluation_points);
  const std::vector<JointVector5> mean = basis.minimumAccelerationVia(qs, qg);
  const Eigen::MatrixXd L = basis.viaPriorCholesky();
  const Evaluator evaluator(m, d, basis, qs, qg, o, threshold);

  PlanResult r;
  Search found = search(evaluator, basis, mean, L, m, o, nullptr, t0, o.time_budget, r);
  r.goal = goal;
  if (cancelled(o)) return cancelledAfter(r, t0);
  if (found.best_via.empty()) {
    r.error = PlanError::kNoCollisionFreePath;
    r.message = "no collision-free path found within " + std::to_string(o.time_budget) +
                " s (best candidate: collision penalty " + std::to_string(found.best_infeasible.collision) +
                ", joint-limit penalty " + std::to_string(found.best_infeasible.joint_limits) + ", " +
                std::to_string(r.evaluations) + " candidates evaluated)";
    r.planning_time = secondsSince(t0);
    return r;
  }
  // The spline between evaluation points may exceed a limit slightly: check densely and
  // stretch the duration (velocity scales with 1/T, acceleration with 1/T^2).
  const auto finish = [&](const ViaPointBasis& b, const std::vector<JointVector5>& via, double duration,
                          CubicSpline& reference) {
    reference = b.toSpline(qs, via, qg, duration);
    TrajectoryCheck check = checkTrajectory(m, d, reference, o.sample_fraction);
    const double stretch =
        std::max({1.0, check.velocity_ratio, std::sqrt(check.acceleration_ratio), check.flow_ratio});
    if (stretch > 1.0) {
      duration *= stretch * (1 + 1e-9);
      reference = b.toSpline(qs, via, qg, duration);
      check = checkTrajectory(m, d, reference, o.sample_fraction);
    }
    return std::make_pair(duration, check);
  };
  CubicSpline reference;
  auto [duration, check] = finish(basis, found.best_via, found.best_duration, reference);
  if (touchesObstacle(check.link_clearance, threshold)) {
    // The search saw the clearance at its collision samples only, and the best plan dips
    // into an obstacle between two of them (a long slew moves the gripper 0.5-0.8 m from
    // one to the next, enough to cut the corner of a trunk). Search once more from that
    // plan with the clearance at every one of three times as many points, in what is left
    // of the budget (at least a quarter of it). Plans that pass the dense check at once,
    // nearly all of them, never come here.
    PlannerOptions dense_options = o;
    dense_options.evaluation_points = 3 * o.evaluation_points;
    dense_options.collision_stride = 1;
    const ViaPointBasis dense_basis(o.via_points, dense_options.evaluation_points);
    const Evaluator dense(m, d, dense_basis, qs, qg, dense_options, threshold);
    const double budget = std::max(o.time_budget - secondsSince(t0), 0.25 * o.time_budget);
    const Clock::time_point t1 = Clock::now();
    r.dense_search = true;
    Search repaired = search(dense, dense_basis, mean, L, m, dense_options, &found.best_via, t1, budget, r);
    if (cancelled(o)) return cancelledAfter(r, t0);
    if (!repaired.best_via.empty()) {
      CubicSpline again;
      auto [d2, c2] = finish(dense_basis, repaired.best_via, repaired.best_duration, again);
      if (!touchesObstacle(c2.link_clearance, threshold)) {
        duration = d2;
        check = c2;
        reference = std::move(again);
      }
    }
  }
  r.min_clearance = check.min_clearance;
  if (touchesObstacle(check.link_clearance, threshold)) {
    r.error = PlanError::kNoCollisionFreePath;
    r.message = "the best plan touches an obstacle between its samples (clearance " +
                std::to_string(check.min_clearance) + " m), also after a search with dense samples";
    r.planning_time = secondsSince(t0);
    return r;
  }
  r.ok = true;
  r.reference = std::move(reference);
  r.duration = duration;
  r.planning_time = secondsSince(t0);
  return r;
}

PlannerOptions budgetBoundSearch(double budget_s) {
  PlannerOptions o;
  o.time_budget = budget_s;
  o.restarts = 1000;
  o.max_iterations = 100000;
  o.stall_iterations = 1000000;
  return o;
}

PlanResult planObserved(const crane::CraneModel& m, std::shared_ptr<const perception::DistanceFieldSnapshot> snapshot,
                        const crane::JointVectorD& start, const crane::GripperPose& goal, const PlannerOptions& o) {
  PlanResult seen = planToPose(m, SnapshotDistance(snapshot), start, goal, o);
  if (seen.ok || seen.error != PlanError::kNoCollisionFreePath || !snapshot->tracksObservedSpace() || cancelled(o)) {
    return seen;
  }
  PlanResult looking = planToPose(m, OccupiedSnapshotDistance(snapshot), start, goal, o);
  looking.planning_time += seen.planning_time;
  if (!looking.ok) {
    seen.planning_time = looking.planning_time;
    return seen;
  }
  looking.provisional = true;
  return looking;
}

}  // namespace craneassist::planning
