#include "control/mpc/ocp.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>

#include <unsupported/Eigen/AutoDiff>

#include "control/crane/hydraulics.hpp"
#include "control/crane/kinematics.hpp"
#include "perception/distance_field_snapshot.hpp"
#include "perception/stopwatch.hpp"

namespace craneassist::mpc {

using namespace craneassist::crane;

namespace {

constexpr double kInfinity = 2e19;  // beyond Ipopt's nlp_{lower,upper}_bound_inf (1e19)
constexpr int kQa = 0;              // q_A within x
constexpr int kQp = kActuated;      // q_P
constexpr int kQdA = kJoints;       // qd_A
constexpr int kQdP = kJoints + kActuated;
constexpr int kQddA = 2 * kJoints;  // qdd_A

// (q_A, tau) -> local index 0..7 of the dense Hessian block; the global order is monotone.
constexpr std::array<int, 8> kBlockIndex = {0, 1, 2, 3, 4, 5, 6, kTauOffset};

// The structural non-zeros of d f / d [x, u] for one RK4 step: each actuator is its own
// second-order system (rows q_j, qd_j, qdd_j depend on that joint's qd, qdd and u, and
// q_j on itself), and the pendulum rows depend on everything but the slew angle (gravity
// is symmetric about the slew axis). The Jacobian test checks the pattern against
// differences of the model.
std::vector<std::pair<int, int>> dynamicsPattern() {
  std::vector<std::pair<int, int>> p;
  const auto passive_row = [](int i) {
    return (i >= kQp && i < kQp + kPassive) || (i >= kQdP && i < kQdP + kPassive);
  };
  for (int i = 0; i < kNx; ++i) {
    for (int j = 0; j < kNx + kNu; ++j) {
      bool nz;
      if (passive_row(i)) {
        nz = j != kSlew;
      } else {
        const int joint = i < kJoints ? i : (i < 2 * kJoints ? i - kJoints : i - 2 * kJoints);
        const bool own = j == kQdA + joint || j == kQddA + joint || j == kNx + joint;
        nz = own || (i < kJoints && j == joint);
      }
      if (nz) p.emplace_back(i, j);
    }
  }
  return p;
}

}  // namespace

void Reference::evaluate(double tau, ActuatedVectorD& position, ActuatedVectorD& rate) const {
  if (!follows()) {
    position = hold;
    rate.setZero();
    return;
  }
  const planning::SplineSample s = spline->evaluate(tau);
  position = s.position;
  rate = s.velocity;
}

OcpEvaluator::OcpEvaluator(const CraneModel& model, const MpcConfig& config)
    : model_(model), config_(config), n_steps_(config.steps), stages_(config.steps + 1),
      dynamics_pattern_(dynamicsPattern()) {
  values_at_.assign(variables(), std::numeric_limits<double>::quiet_NaN());
  derivatives_at_ = values_at_;
}

int OcpEvaluator::jacobianNonZeros() const {
  return n_steps_ * (static_cast<int>(dynamics_pattern_.size()) + kNx + 3) + n_steps_ * 2 * kActuated;
}

int OcpEvaluator::hessianNonZeros() const {
  return n_steps_ * (36 + kJoints + kActuated) + n_steps_ * (1 + 2 * kActuated) + kActuated;
}

void OcpEvaluator::setData(const OcpData& data) {
  data_ = data;
  values_valid_ = derivatives_valid_ = false;
}

void OcpEvaluator::bounds(double* wl, double* wu, double* gl, double* gu) const {
  const int n = variables();
  std::fill(wl, wl + n, -kInfinity);
  std::fill(wu, wu + n, kInfinity);
  const StateVectorD& x0 = data_.x_init;
  for (int i = 0; i < kNx; ++i) wl[i] = wu[i] = x0[i];
  wl[kTauOffset] = wu[kTauOffset] = data_.tau_init;
  for (int k = 0; k <= n_steps_; ++k) {
    const int s = stage(k);
    if (k >= 1) {
      for (int j = 0; j < kActuated; ++j) {
        const JointLimits& lim = model_.limits[j];
        wl[s + kQa + j] = std::min(lim.min, x0[kQa + j]);
        wu[s + kQa + j] = std::max(lim.max, x0[kQa + j]);
        wl[s + kQddA + j] = std::min(-lim.max_acceleration, x0[kQddA + j]);
        wu[s + kQddA + j] = std::max(lim.max_acceleration, x0[kQddA + j]);
      }
    }
    if (k < n_steps_) {
      for (int j = 0; j < kActuated; ++j) {
        wl[s + kInputOffset + j] = -model_.limits[j].max_velocity;
        wu[s + kInputOffset + j] = model_.limits[j].max_velocity;
      }
      wl[s + kRateOffset] = 0.0;
      wu[s + kRateOffset] = config_.progress_rate_max;
    }
  }
  const int m = constraints();
  std::fill(gl, gl + m, 0.0);
  std::fill(gu, gu + m, 0.0);
  const double flow0 = pumpFlowSmooth<double>(model_, x0.segment<kActuated>(kQa), x0.segment<kActuated>(kQdA));
  for (int k = 1; k <= n_steps_; ++k) {
    gl[pumpRow(k)] = -kInfinity;
    // The first predicted stage may keep the flow the crane already has (its velocities
    // cannot change instantly); from the second on, the pump's limit holds.
    gu[pumpRow(k)] = k == 1 ? std::max(model_.pump_max_flow, flow0) : model_.pump_max_flow;
  }
}

bool OcpEvaluator::sameAs(const double* w, const std::vector<double>& cached) const {
  return std::memcmp(w, cached.data(), sizeof(double) * cached.size()) == 0;
}

std::array<double, kLinks> OcpEvaluator::linkDistances(const JointVectorD& q) const {
  std::array<double, kLinks> out;
  out.fill(std::numeric_limits<double>::infinity());
  if (!data_.field) return out;
  const SphereSet<double> spheres = collisionSpheres(model_, q);
  std::array<double, kMaxSpheresPerLink> d;
  for (int link = 0; link < kLinks; ++link) {
    data_.field->distances(spheres.center[link].data(), spheres.count[link], d.data(), nullptr);
    for (int j = 0; j < spheres.count[link]; ++j) out[link] = std::min(out[link], d[j] - spheres.radius[link][j]);
  }
  return out;
}

bool OcpEvaluator::unobservedTerm() const {
  return data_.collision && data_.field && config_.unobserved.enabled && data_.field->tracksObservedSpace();
}

double OcpEvaluator::softMinDistance(const SphereSet<double>& spheres, int link, Source source,
                                     SphereWeights& sw) const {
  using Field = perception::DistanceFieldSnapshot::Field;
  const Field field = source == Source::kOccupied     ? Field::kOccupied
                      : source == Source::kUnobserved ? Field::kUnobserved
                                                      : Field::kEffective;
  std::array<double, kMaxSpheresPerLink> d;
  std::array<Eigen::Vector3d, kMaxSpheresPerLink> grad;
  data_.field->distances(field, spheres.center[link].data(), spheres.count[link], d.data(), grad.data());
  // sd = soft-min over the spheres: m - ln(sum_j exp(-beta (s_j - m))) / beta, m the hard
  // minimum; never above it, smooth, and the spheres' weights are its gradient.
  const int n = spheres.count[link];
  double m = std::numeric_limits<double>::infinity();
  for (int j = 0; j < n; ++j) m = std::min(m, d[j] - spheres.radius[link][j]);
  const double beta = config_.softmin_sharpness;
  double sum = 0;
  for (int j = 0; j < n; ++j) {
    d[j] = std::exp(-beta * (d[j] - spheres.radius[link][j] - m));  // now the weight, unnormalised
    sum += d[j];
  }
  sw.count = 0;
  for (int j = 0; j < n; ++j) {
    const double weight = d[j] / sum;
    if (weight < 1e-6) continue;
    sw.index[sw.count] = j;
    sw.weight[sw.count] = weight;
    sw.gradient[sw.count] = grad[j];
    ++sw.count;
  }
  return m - std::log(sum) / beta;
}

JointVectorD OcpEvaluator::softMinGradient(const JointVectorD& q, int link, const SphereWeights& sw) const {
  JointVectorD g = JointVectorD::Zero();
  for (int i = 0; i < sw.count; ++i) {
    const SphereAnchor a = sphereAnchor(model_, link, sw.index[i]);
    const Eigen::Matrix<double, 6, kJoints> J = pointJacobian(model_, q, a.body, a.point);
    g += sw.weight[i] * (J.topRows<3>().transpose() * sw.gradient[i]);
  }
  return g;
}

void OcpEvaluator::evaluateValues(const double* w) {
  if (values_valid_ && sameAs(w, values_at_)) return;
  const auto t0 = std::chrono::steady_clock::now();
  const CostWeights& wt = config_.weights;
  const double track_w = wt.track * data_.track_scale;
  const double ts = config_.step;
  const bool collision = data_.collision && data_.field;
  const bool unobserved = unobservedTerm();
  // With a barrier of its own for unobserved space, the paper's barrier reads occupied space.
  const Source occupied_source = unobserved ? Source::kOccupied : Source::kEffective;
  rate_cost_ = 0;
  for (int k = 0; k <= n_steps_; ++k) {
    StageTerms& st = stages_[k];
    const Eigen::Map<const StateVectorD> x(w + stage(k));
    if (k < n_steps_) {
      const Eigen::Map<const InputVectorD> u(w + stage(k) + kInputOffset);
      st.x_next = discreteStep(model_, x, u, ts);
      const double r = w[stage(k) + kRateOffset] - 1.0;
      rate_cost_ += wt.prog * r * r + wt.input * (u - x.segment<kActuated>(kQdA)).squaredNorm();
    }
    if (k == 0) continue;
    const double tau = w[stage(k) + kTauOffset];
    ActuatedVectorD q_ref;
    data_.reference.evaluate(tau, q_ref, st.reference_rate);
    st.error = x.segment<kActuated>(kQa) - q_ref;
    st.cost = track_w * st.error.squaredNorm() + wt.damp * x.segment<kPassive>(kQdP).squaredNorm() +
              wt.vel * x.segment<kActuated>(kQdA).squaredNorm() + wt.accl * x.segment<kActuated>(kQddA).squaredNorm();
    st.pump_flow = pumpFlowSmooth<double>(model_, x.segment<kActuated>(kQa), x.segment<kActuated>(kQdA));
    st.sd.fill(std::numeric_limits<double>::infinity());
    st.sd_unobserved.fill(std::numeric_limits<double>::infinity());
    if (collision) {
      const SphereSet<double> spheres = collisionSpheres(model_, x.head<kJoints>().eval());
      for (int link = 0; link < kLinks; ++link) {
        st.sd[link] = softMinDistance(spheres, link, occupied_source, st.weights[link]);
        const double violation = st.sd[link] - config_.margin;
        if (violation < 0) st.cost += 0.5 * config_.barrier_weight * violation * violation;
        if (!unobserved) continue;
        st.sd_unobserved[link] = softMinDistance(spheres, link, Source::kUnobserved, st.weights_unobserved[link]);
        const double v = st.sd_unobserved[link] - config_.unobserved.margin;
        if (v < 0) st.cost += 0.5 * config_.unobserved.weight * v * v;
      }
    }
  }
  std::memcpy(values_at_.data(), w, sizeof(double) * values_at_.size());
  values_valid_ = true;
  derivatives_valid_ = derivatives_valid_ && sameAs(w, derivatives_at_);
  timing_.values_ms += perception::msSince(t0);
  ++timing_.value_evaluations;
}

void OcpEvaluator::evaluateDerivatives(const double* w) {
  evaluateValues(w);
  if (derivatives_valid_ && sameAs(w, derivatives_at_)) return;
  const auto t0 = std::chrono::steady_clock::now();
  using Pump = Eigen::AutoDiffScalar<Eigen::Matrix<double, 2 * kActuated, 1>>;
  for (int k = 0; k <= n_steps_; ++k) {
    StageTerms& st = stages_[k];
    const Eigen::Map<const StateVectorD> x(w + stage(k));
    if (k < n_steps_) {
      const Eigen::Map<const InputVectorD> u(w + stage(k) + kInputOffset);
      const StepLinearisation lin = linearisedStep(model_, x, u, config_.step);
      st.A = lin.A;
      st.B = lin.B;
    }
    if (k == 0) continue;
    ActuatedVector<Pump> qa, qda;
    for (int j = 0; j < kActuated; ++j) {
      qa[j] = Pump(x[kQa + j], 2 * kActuated, j);
      qda[j] = Pump(x[kQdA + j], 2 * kActuated, kActuated + j);
    }
    st.pump_gradient = pumpFlowSmooth<Pump>(model_, qa, qda).derivatives().transpose();
    const JointVectorD q = x.head<kJoints>();
    for (int link = 0; link < kLinks; ++link) {
      if (st.sd[link] < config_.margin) st.sd_gradient[link] = softMinGradient(q, link, st.weights[link]);
      if (st.sd_unobserved[link] < config_.unobserved.margin) {
        st.sd_unobserved_gradient[link] = softMinGradient(q, link, st.weights_unobserved[link]);
      }
    }
  }
  std::memcpy(derivatives_at_.data(), w, sizeof(double) * derivatives_at_.size());
  derivatives_valid_ = true;
  timing_.derivatives_ms += perception::msSince(t0);
  ++timing_.derivative_evaluations;
}

double OcpEvaluator::objective(const double* w) {
  evaluateValues(w);
  double f = rate_cost_;
  for (int k = 1; k <= n_steps_; ++k) f += stages_[k].cost;
  return f;
}

void OcpEvaluator::gradient(const double* w, double* grad) {
  evaluateDerivatives(w);
  const CostWeights& wt = config_.weights;
  const double track_w = wt.track * data_.track_scale;
  std::fill(grad, grad + variables(), 0.0);
  for (int k = 0; k <= n_steps_; ++k) {
    const int s = stage(k);
    if (k < n_steps_) {
      grad[s + kRateOffset] = 2 * wt.prog * (w[s + kRateOffset] - 1.0);
      for (int j = 0; j < kActuated; ++j) {
        const double d = w[s + kInputOffset + j] - w[s + kQdA + j];
        grad[s + kInputOffset + j] += 2 * wt.input * d;
        grad[s + kQdA + j] -= 2 * wt.input * d;
      }
    }
    if (k == 0) continue;
    const StageTerms& st = stages_[k];
    for (int j = 0; j < kActuated; ++j) {
      grad[s + kQa + j] += 2 * track_w * st.error[j];
      grad[s + kQdA + j] += 2 * wt.vel * w[s + kQdA + j];
      grad[s + kQddA + j] += 2 * wt.accl * w[s + kQddA + j];
    }
    grad[s + kTauOffset] = -2 * track_w * st.error.dot(st.reference_rate);
    for (int j = 0; j < kPassive; ++j) grad[s + kQdP + j] += 2 * wt.damp * w[s + kQdP + j];
    for (int link = 0; link < kLinks; ++link) {
      const double violation = st.sd[link] - config_.margin;
      if (!(violation < 0)) continue;
      for (int j = 0; j < kJoints; ++j) grad[s + j] += config_.barrier_weight * violation * st.sd_gradient[link][j];
    }
    for (int link = 0; link < kLinks; ++link) {
      const double violation = st.sd_unobserved[link] - config_.unobserved.margin;
      if (!(violation < 0)) continue;
      for (int j = 0; j < kJoints; ++j) {
        grad[s + j] += config_.unobserved.weight * violation * st.sd_unobserved_gradient[link][j];
      }
    }
  }
}

void OcpEvaluator::constraintValues(const double* w, double* g) {
  evaluateValues(w);
  for (int k = 0; k < n_steps_; ++k) {
    const int row = dynamicsRow(k), s = stage(k), s1 = stage(k + 1);
    for (int i = 0; i < kNx; ++i) g[row + i] = w[s1 + i] - stages_[k].x_next[i];
    g[row + kNx] = w[s1 + kTauOffset] - w[s + kTauOffset] - config_.step * w[s + kRateOffset];
  }
  for (int k = 1; k <= n_steps_; ++k) g[pumpRow(k)] = stages_[k].pump_flow;
}

void OcpEvaluator::jacobianStructure(int* rows, int* cols) const {
  int e = 0;
  for (int k = 0; k < n_steps_; ++k) {
    const int row = dynamicsRow(k), s = stage(k), s1 = stage(k + 1);
    for (const auto& [i, j] : dynamics_pattern_) rows[e] = row + i, cols[e++] = s + (j < kNx ? j : kInputOffset + j - kNx);
    for (int i = 0; i < kNx; ++i) rows[e] = row + i, cols[e++] = s1 + i;
    rows[e] = row + kNx, cols[e++] = s + kTauOffset;
    rows[e] = row + kNx, cols[e++] = s + kRateOffset;
    rows[e] = row + kNx, cols[e++] = s1 + kTauOffset;
  }
  for (int k = 1; k <= n_steps_; ++k) {
    const int s = stage(k);
    for (int j = 0; j < kActuated; ++j) rows[e] = pumpRow(k), cols[e++] = s + kQa + j;
    for (int j = 0; j < kActuated; ++j) rows[e] = pumpRow(k), cols[e++] = s + kQdA + j;
  }
}

void OcpEvaluator::jacobianValues(const double* w, double* v) {
  evaluateDerivatives(w);
  int e = 0;
  for (int k = 0; k < n_steps_; ++k) {
    const StageTerms& st = stages_[k];
    for (const auto& [i, j] : dynamics_pattern_) v[e++] = j < kNx ? -st.A(i, j) : -st.B(i, j - kNx);
    for (int i = 0; i < kNx; ++i) v[e++] = 1.0;
    v[e++] = -1.0;
    v[e++] = -config_.step;
    v[e++] = 1.0;
  }
  for (int k = 1; k <= n_steps_; ++k) {
    for (int j = 0; j < 2 * kActuated; ++j) v[e++] = stages_[k].pump_gradient[j];
  }
}

void OcpEvaluator::hessianStructure(int* rows, int* cols) const {
  int e = 0;
  for (int k = 1; k <= n_steps_; ++k) {
    const int s = stage(k);
    for (int a = 0; a < 8; ++a) {
      for (int b = 0; b <= a; ++b) rows[e] = s + kBlockIndex[a], cols[e++] = s + kBlockIndex[b];
    }
    for (int j = 0; j < kJoints; ++j) rows[e] = cols[e] = s + kQdA + j, ++e;
    for (int j = 0; j < kActuated; ++j) rows[e] = cols[e] = s + kQddA + j, ++e;
  }
  for (int k = 0; k < n_steps_; ++k) {
    const int s = stage(k);
    rows[e] = cols[e] = s + kRateOffset, ++e;
    for (int j = 0; j < kActuated; ++j) rows[e] = cols[e] = s + kInputOffset + j, ++e;
    for (int j = 0; j < kActuated; ++j) rows[e] = s + kInputOffset + j, cols[e] = s + kQdA + j, ++e;
    if (k == 0) {
      for (int j = 0; j < kActuated; ++j) rows[e] = cols[e] = s + kQdA + j, ++e;
    }
  }
}

void OcpEvaluator::hessianValues(const double* w, double factor, double* v) {
  evaluateDerivatives(w);
  const CostWeights& wt = config_.weights;
  const double track_w = wt.track * data_.track_scale;
  int e = 0;
  for (int k = 1; k <= n_steps_; ++k) {
    const StageTerms& st = stages_[k];
    Eigen::Matrix<double, 8, 8> H = Eigen::Matrix<double, 8, 8>::Zero();
    for (int j = 0; j < kActuated; ++j) {
      H(j, j) = 2 * track_w;
      H(7, j) = H(j, 7) = -2 * track_w * st.reference_rate[j];
    }
    H(7, 7) = 2 * track_w * st.reference_rate.squaredNorm();
    for (int link = 0; link < kLinks; ++link) {
      if (!(st.sd[link] < config_.margin)) continue;
      H.topLeftCorner<kJoints, kJoints>() += config_.barrier_weight * st.sd_gradient[link] * st.sd_gradient[link].transpose();
    }
    for (int link = 0; link < kLinks; ++link) {
      if (!(st.sd_unobserved[link] < config_.unobserved.margin)) continue;
      const JointVectorD& g = st.sd_unobserved_gradient[link];
      H.topLeftCorner<kJoints, kJoints>() += config_.unobserved.weight * g * g.transpose();
    }
    for (int a = 0; a < 8; ++a) {
      for (int b = 0; b <= a; ++b) v[e++] = factor * H(a, b);
    }
    // qd_A: the velocity term, and the input term of stage k (k < N) that couples it to u_k.
    for (int j = 0; j < kActuated; ++j) v[e++] = factor * 2 * (wt.vel + (k < n_steps_ ? wt.input : 0.0));
    for (int j = 0; j < kPassive; ++j) v[e++] = factor * 2 * wt.damp;
    for (int j = 0; j < kActuated; ++j) v[e++] = factor * 2 * wt.accl;
  }
  for (int k = 0; k < n_steps_; ++k) {
    v[e++] = factor * 2 * wt.prog;
    for (int j = 0; j < kActuated; ++j) v[e++] = factor * 2 * wt.input;
    for (int j = 0; j < kActuated; ++j) v[e++] = -factor * 2 * wt.input;
    if (k == 0) {
      for (int j = 0; j < kActuated; ++j) v[e++] = factor * 2 * wt.input;  // on the fixed x_0 (dropped by the solver)
    }
  }
}

}  // namespace craneassist::mpc
