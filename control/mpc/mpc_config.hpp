// The MPC's tuning (deploy/config/mpc.json): horizon, the paper's cost weights, the
// collision barrier, the progress rate's range, the time budget and Ipopt's options.
#pragma once

#include <map>
#include <string>
#include <variant>

#include <nlohmann/json_fwd.hpp>

namespace craneassist::mpc {

struct CostWeights {
  double track = 1.0;  // |q_A - q_A,d(tau)|^2
  double damp = 0.1;   // |qd_P|^2
  double vel = 0.0;    // |qd_A|^2
  double accl = 0.1;   // |qdd_A|^2
  double prog = 0.2;   // (taudot - 1)^2
  double input = 0.01; // |u - qd_A|^2: keeps every input's Hessian diagonal positive (see README)
};

struct IpoptSettings {
  double tol = 1e-4;
  double acceptable_tol = 1e-2;
  int acceptable_iter = 2;
  int max_iter = 6;        // per warm-started solve (a real-time iteration cap)
  int max_iter_cold = 30;  // for a cold start (first solve, after a reset or a failure)
  double mu_init_warm = 1e-3;    // barrier parameter when warm started
  double bound_push_warm = 1e-6; // warm_start_bound_push / mult_bound_push
  std::string mu_strategy = "monotone";
  std::string nlp_scaling = "none";
  int print_level = 0;
  // Further Ipopt options by name, passed through as given (numbers with a fraction or
  // exponent as reals, whole numbers as integers, strings as strings).
  std::map<std::string, std::variant<double, int, std::string>> extra;
};

// Observed space (DESIGN.md): a barrier of its own on the distance to unobserved space,
// beside the paper's barrier on occupied space, when the field carries it. Steeper and
// with a smaller margin than the occupied one: a sphere may come close to space no sensor
// has seen, but must not enter it, since the crane's sweep vouches only for space inside
// its spheres (perception/README.md, "Unknown space").
struct UnobservedBarrier {
  bool enabled = false;    // off: unobserved space enters through the effective distance
  double margin = 0.05;   // m, eps_u
  double weight = 2000;   // mu_u, 1/m (slope at contact / margin)
};

struct MpcConfig {
  int steps = 40;             // N
  double step = 0.1;          // Ts, s
  CostWeights weights;
  double margin = 0.2;        // eps of the collision barrier, m
  double barrier_weight = 50; // mu, 1/m (mu = 10 / eps in the paper)
  double softmin_sharpness = 50;  // beta of the soft-min over a link's spheres, 1/m
  UnobservedBarrier unobserved;
  double progress_rate_max = 1.5;  // upper bound of taudot (its lower bound is 0)
  double budget_ms = 70;      // wall-clock budget of one solve, overshoot included
  IpoptSettings ipopt;
};

// Throws crane::ConfigError naming the field.
MpcConfig parseMpcConfig(const nlohmann::json& j);
MpcConfig loadMpcConfig(const std::string& path);

}  // namespace craneassist::mpc
