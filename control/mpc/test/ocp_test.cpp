// The OCP's derivatives against central finite differences of its own values, its
// layout and bounds.
#include "control/mpc/ocp.hpp"

#include <fstream>
#include <random>

#include <nlohmann/json.hpp>

#include <gtest/gtest.h>

#include "control/crane/collision_spheres.hpp"
#include "control/crane/kinematics.hpp"
#include "control/mpc/test/mpc_test_support.hpp"
#include "perception/distance_field.hpp"
#include "perception/distance_field_snapshot.hpp"

namespace craneassist::mpc {
namespace {

using namespace craneassist::crane;
using crane::test::defaultCrane;
using mpc::test::defaultConfig;
using mpc::test::fieldOf;

MpcConfig shortHorizon() {
  MpcConfig c = defaultConfig();
  c.steps = 5;
  return c;
}

// A spline from q0 to q1 over 4 s, rest to rest.
std::shared_ptr<const planning::CubicSpline> lineSpline(const ActuatedVectorD& q0, const ActuatedVectorD& q1) {
  std::vector<double> times = {0.0, 4.0};
  planning::CubicSpline::Coefficients c;
  const ActuatedVectorD d = q1 - q0;
  const double T = 4.0;
  c.col(0) = q0;
  c.col(1).setZero();
  c.col(2) = 3.0 * d / (T * T);
  c.col(3) = -2.0 * d / (T * T * T);
  return std::make_shared<planning::CubicSpline>(planning::CubicSpline::fromPieces(times, {c}));
}

// A point of the OCP with the gripper 0.25 m beside a box (barrier active), the crane
// moving, sway non-zero: every term of the objective and every constraint contributes.
// With `unobserved`, the field also knows what has been seen: unobserved space is a box on
// the gripper's other side, so both barriers act.
MpcConfig withUnobservedBarrier(bool on) {
  MpcConfig c = shortHorizon();
  c.unobserved.enabled = on;
  c.unobserved.margin = 0.3;  // wide, so the barrier is active at the test point
  c.unobserved.weight = 30 / 0.3;
  return c;
}

struct Fixture {
  OcpEvaluator ocp;
  std::vector<double> w;

  explicit Fixture(bool unobserved = false, bool barrier_on = true)
      : ocp(defaultCrane(), unobserved ? withUnobservedBarrier(barrier_on) : shortHorizon()) {
    const CraneModel& m = defaultCrane();
    JointVectorD q;
    q << 0.2, 0.5, -1.4, 0.6, 0.3, 0.05, -0.04;
    const Eigen::Vector3d tcp = tcpPosition(m, q);
    perception::Scene scene;
    scene.ground_z = -5;
    scene.boxes.push_back({tcp + Eigen::Vector3d(0.0, 0.75, 0.0), Eigen::Vector3d(0.5, 0.5, 0.5), 0.0, 0.0});
    OcpData d;
    d.x_init.head<kJoints>() = q;
    d.x_init.segment<kJoints>(kJoints) << 0.1, 0.05, -0.1, 0.05, 0.2, 0.1, -0.05;
    d.x_init.tail<kActuated>() << 0.1, -0.1, 0.2, 0.0, 0.1;
    d.tau_init = 1.0;
    ActuatedVectorD q1 = q.head<kActuated>();
    q1 += ActuatedVectorD(0.4, 0.1, 0.2, 0.3, 0.5);
    d.reference.spline = lineSpline(q.head<kActuated>(), q1);
    d.field = fieldOf(scene);
    if (unobserved) {
      perception::Scene unseen;
      unseen.ground_z = -5;
      unseen.boxes.push_back({tcp + Eigen::Vector3d(0.0, -0.8, 0.0), Eigen::Vector3d(0.5, 0.5, 0.5), 0.0, 0.0});
      perception::DistanceField occupied(mpc::test::testGrid(), 3.0), unobserved_field(mpc::test::testGrid(), 1.0);
      for (std::int64_t i : perception::rasterizeScene(scene, mpc::test::testGrid(), 0.0)) occupied.setOccupiedIndex(i, true);
      for (std::int64_t i : perception::rasterizeScene(unseen, mpc::test::testGrid(), 0.0)) unobserved_field.setOccupiedIndex(i, true);
      occupied.update();
      unobserved_field.update();
      d.field = std::make_shared<const perception::DistanceFieldSnapshot>(occupied, &unobserved_field, 0.05, 1, 0.0);
    }
    ocp.setData(d);
    // A trajectory with small random perturbations around the rollout.
    std::mt19937 rng(3);
    std::normal_distribution<double> noise(0.0, 0.01);
    w.assign(ocp.variables(), 0.0);
    StateVectorD x = d.x_init;
    for (int k = 0; k <= ocp.steps(); ++k) {
      const int s = OcpEvaluator::stage(k);
      for (int i = 0; i < kNx; ++i) w[s + i] = x[i] + (k > 0 ? noise(rng) : 0.0);
      w[s + kTauOffset] = d.tau_init + 0.1 * k * 0.9;
      if (k == ocp.steps()) break;
      InputVectorD u(0.1, 0.05, 0.1, 0.05, 0.2);
      for (int j = 0; j < kNu; ++j) w[s + kInputOffset + j] = u[j] + noise(rng);
      w[s + kRateOffset] = 0.9;
      x = discreteStep(defaultCrane(), x, u, 0.1);
    }
  }
};

TEST(Ocp, BarrierIsActiveAtTheTestPoint) {
  Fixture f;
  const auto d = f.ocp.linkDistances(Eigen::Map<const JointVectorD>(&f.w[OcpEvaluator::stage(1)]));
  EXPECT_LT(d[kGripperLink], defaultConfig().margin);
  EXPECT_GT(d[kGripperLink], 0.0);
}

// The objective's gradient against central differences over every free variable.
void expectGradientMatchesDifferences(Fixture& f) {
  std::vector<double> g(f.ocp.variables());
  f.ocp.gradient(f.w.data(), g.data());
  const double h = 1e-6;
  int checked = 0;
  for (int i = OcpEvaluator::stage(1); i < f.ocp.variables(); ++i) {
    std::vector<double> wp = f.w, wm = f.w;
    wp[i] += h;
    wm[i] -= h;
    const double fd = (f.ocp.objective(wp.data()) - f.ocp.objective(wm.data())) / (2 * h);
    // The field is trilinear in cells: its gradient jumps at cell-centre planes, so allow
    // for a kink crossed by the +-h step.
    EXPECT_NEAR(g[i], fd, 1e-4 * (1 + std::abs(fd))) << "variable " << i;
    ++checked;
  }
  EXPECT_EQ(checked, f.ocp.variables() - OcpEvaluator::stage(1));
}

TEST(Ocp, GradientMatchesCentralDifferences) {
  Fixture f;
  expectGradientMatchesDifferences(f);
}

// The unobserved barrier (MpcConfig::unobserved): it adds to the objective where the field
// knows unobserved space nearby, and its gradient is exact.
TEST(Ocp, UnobservedBarrierActsAndItsGradientMatchesCentralDifferences) {
  Fixture with(true, true), without(true, false);
  EXPECT_GT(with.ocp.objective(with.w.data()), without.ocp.objective(without.w.data()) + 1e-6)
      << "the unobserved barrier is not active at the test point";
  expectGradientMatchesDifferences(with);
}

// mpc.json's collision.unobserved: off as shipped, its weight from the slope at contact, a
// misspelt field named.
TEST(MpcConfigUnobserved, ShippedOffWeightFromTheSlopeAndAnUnknownFieldNamed) {
  const std::string path = std::string(CRANEASSIST_SOURCE_DIR) + "/deploy/config/mpc.json";
  nlohmann::json j = nlohmann::json::parse(std::ifstream(path));
  EXPECT_FALSE(parseMpcConfig(j).unobserved.enabled);
  j["collision"]["unobserved"] = {{"enabled", true}, {"margin", 0.05}, {"slope_at_contact", 100.0}};
  const MpcConfig on = parseMpcConfig(j);
  EXPECT_TRUE(on.unobserved.enabled);
  EXPECT_DOUBLE_EQ(on.unobserved.weight, 2000.0);
  j["collision"]["unobserved"]["slope"] = 1.0;
  try {
    parseMpcConfig(j);
    FAIL();
  } catch (const crane::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("unobserved.slope"), std::string::npos) << e.what();
  }
  j["collision"].erase("unobserved");
  EXPECT_FALSE(parseMpcConfig(j).unobserved.enabled) << "without the block the barrier is off";
}

TEST(Ocp, ConstraintJacobianMatchesCentralDifferences) {
  Fixture f;
  const int n = f.ocp.variables(), m = f.ocp.constraints(), nnz = f.ocp.jacobianNonZeros();
  std::vector<int> rows(nnz), cols(nnz);
  std::vector<double> values(nnz);
  f.ocp.jacobianStructure(rows.data(), cols.data());
  f.ocp.jacobianValues(f.w.data(), values.data());
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(m, n);
  for (int e = 0; e < nnz; ++e) {
    ASSERT_GE(rows[e], 0);
    ASSERT_LT(rows[e], m);
    ASSERT_GE(cols[e], 0);
    ASSERT_LT(cols[e], n);
    J(rows[e], cols[e]) += values[e];
  }
  const double h = 1e-6;
  std::vector<double> gp(m), gm(m);
  for (int i = 0; i < n; ++i) {
    std::vector<double> wp = f.w, wm = f.w;
    wp[i] += h;
    wm[i] -= h;
    f.ocp.constraintValues(wp.data(), gp.data());
    f.ocp.constraintValues(wm.data(), gm.data());
    for (int r = 0; r < m; ++r) {
      const double fd = (gp[r] - gm[r]) / (2 * h);
      ASSERT_NEAR(J(r, i), fd, 1e-5 * (1 + std::abs(fd))) << "row " << r << " variable " << i;
    }
  }
}

TEST(Ocp, GaussNewtonHessianIsExactWithoutCollisionOnAHoldReference) {
  // All terms are then quadratic in w: the Gauss-Newton matrix is the exact Hessian,
  // checked against differences of the gradient.
  const CraneModel& m = defaultCrane();
  OcpEvaluator ocp(m, shortHorizon());
  Fixture f;
  OcpData d = f.ocp.data();
  d.field = nullptr;
  d.reference.spline = nullptr;
  d.reference.hold = ActuatedVectorD(0.1, 0.4, -1.2, 0.5, 0.0);
  ocp.setData(d);
  const int n = ocp.variables(), nnz = ocp.hessianNonZeros();
  std::vector<int> rows(nnz), cols(nnz);
  std::vector<double> values(nnz);
  ocp.hessianStructure(rows.data(), cols.data());
  ocp.hessianValues(f.w.data(), 1.0, values.data());
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(n, n);
  for (int e = 0; e < nnz; ++e) {
    ASSERT_GE(rows[e], cols[e]) << "entry " << e << " is above the diagonal";
    H(rows[e], cols[e]) += values[e];
    if (rows[e] != cols[e]) H(cols[e], rows[e]) += values[e];
  }
  const double h = 1e-5;
  std::vector<double> gp(n), gm(n);
  for (int i = OcpEvaluator::stage(1); i < n; ++i) {
    std::vector<double> wp = f.w, wm = f.w;
    wp[i] += h;
    wm[i] -= h;
    ocp.gradient(wp.data(), gp.data());
    ocp.gradient(wm.data(), gm.data());
    for (int r = OcpEvaluator::stage(1); r < n; ++r) {
      ASSERT_NEAR(H(r, i), (gp[r] - gm[r]) / (2 * h), 1e-6) << "row " << r << " column " << i;
    }
  }
}

TEST(Ocp, InitialStateIsFixedAndProgressNeverRunsBackwards) {
  Fixture f;
  const int n = f.ocp.variables(), m = f.ocp.constraints();
  std::vector<double> wl(n), wu(n), gl(m), gu(m);
  f.ocp.bounds(wl.data(), wu.data(), gl.data(), gu.data());
  for (int i = 0; i <= kTauOffset; ++i) EXPECT_EQ(wl[i], wu[i]);
  for (int k = 0; k < f.ocp.steps(); ++k) {
    EXPECT_EQ(wl[OcpEvaluator::stage(k) + kRateOffset], 0.0);
    EXPECT_EQ(wu[OcpEvaluator::stage(k) + kRateOffset], defaultConfig().progress_rate_max);
  }
  for (int k = 2; k <= f.ocp.steps(); ++k) EXPECT_EQ(gu[f.ocp.pumpRow(k)], defaultCrane().pump_max_flow);
  for (int r = 0; r < f.ocp.dynamicsRow(f.ocp.steps()); ++r) {
    EXPECT_EQ(gl[r], 0.0);
    EXPECT_EQ(gu[r], 0.0);
  }
}

TEST(Ocp, JointLimitBoundsWidenToAStateThatLiesBeyondThem) {
  Fixture f;
  OcpData d = f.ocp.data();
  d.x_init[kBoom] = defaultCrane().limits[kBoom].max + 0.01;  // pushed past the stop
  f.ocp.setData(d);
  const int n = f.ocp.variables(), m = f.ocp.constraints();
  std::vector<double> wl(n), wu(n), gl(m), gu(m);
  f.ocp.bounds(wl.data(), wu.data(), gl.data(), gu.data());
  EXPECT_EQ(wu[OcpEvaluator::stage(3) + kBoom], d.x_init[kBoom]);
  EXPECT_EQ(wl[OcpEvaluator::stage(3) + kBoom], defaultCrane().limits[kBoom].min);
}

}  // namespace
}  // namespace craneassist::mpc
