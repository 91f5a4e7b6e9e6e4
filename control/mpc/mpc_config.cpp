#include "control/mpc/mpc_config.hpp"

#include <cmath>

#include "control/crane/json_reader.hpp"

namespace craneassist::mpc {

using config::Reader;

MpcConfig parseMpcConfig(const nlohmann::json& j) {
  MpcConfig c;
  Reader r(j, "mpc");
  {
    Reader h(r.at("horizon"), r.pathOf("horizon"));
    const double steps = h.positive("steps");
    if (steps != std::floor(steps) || steps < 2 || steps > 200) {
      config::fail(h.pathOf("steps"), "must be a whole number in [2, 200]");
    }
    c.steps = static_cast<int>(steps);
    c.step = h.positive("step");
  }
  {
    Reader w(r.at("weights"), r.pathOf("weights"));
    c.weights.track = w.positive("track");
    c.weights.damp = w.nonNegative("damp");
    c.weights.vel = w.nonNegative("vel");
    c.weights.accl = w.positive("accl");
    c.weights.prog = w.positive("prog");
    c.weights.input = w.nonNegative("input");
  }
  {
    Reader b(r.at("collision"), r.pathOf("collision"));
    c.margin = b.positive("margin");
    // The paper ties the weight to the margin, mu = k / eps: the barrier's slope at contact
    // (mu * eps) is then k whatever the margin.
    c.barrier_weight = b.positive("slope_at_contact") / c.margin;
    c.softmin_sharpness = b.positive("softmin_sharpness");
    if (b.has("unobserved")) {
      Reader u(b.at("unobserved"), b.pathOf("unobserved"));
      c.unobserved.enabled = u.boolean("enabled");
      c.unobserved.margin = u.positive("margin");
      c.unobserved.weight = u.positive("slope_at_contact") / c.unobserved.margin;
    } else {
      c.unobserved.enabled = false;  // unobserved space then enters through the effective distance
    }
  }
  c.progress_rate_max = r.positive("progress_rate_max");
  if (c.progress_rate_max < 1) config::fail(r.pathOf("progress_rate_max"), "must be >= 1 (1 follows the plan's timing)");
  c.budget_ms = r.positive("budget_ms");
  {
    Reader o(r.at("ipopt"), r.pathOf("ipopt"));
    c.ipopt.tol = o.positive("tol");
    c.ipopt.acceptable_tol = o.positive("acceptable_tol");
    c.ipopt.acceptable_iter = static_cast<int>(o.positive("acceptable_iter"));
    c.ipopt.max_iter = static_cast<int>(o.positive("max_iter"));
    c.ipopt.max_iter_cold = static_cast<int>(o.positive("max_iter_cold"));
    c.ipopt.mu_init_warm = o.positive("mu_init_warm");
    c.ipopt.bound_push_warm = o.positive("bound_push_warm");
    c.ipopt.mu_strategy = o.string("mu_strategy");
    if (c.ipopt.mu_strategy != "monotone" && c.ipopt.mu_strategy != "adaptive") {
      config::fail(o.pathOf("mu_strategy"), "must be \"monotone\" or \"adaptive\"");
    }
    c.ipopt.nlp_scaling = o.string("nlp_scaling_method");
    if (c.ipopt.nlp_scaling != "none" && c.ipopt.nlp_scaling != "gradient-based") {
      config::fail(o.pathOf("nlp_scaling_method"), "must be \"none\" or \"gradient-based\"");
    }
    c.ipopt.print_level = static_cast<int>(o.nonNegative("print_level"));
    if (o.has("options")) {
      const nlohmann::json& extra = o.at("options");
      if (!extra.is_object()) config::fail(o.pathOf("options"), "must be an object of Ipopt option names to values");
      for (const auto& [name, value] : extra.items()) {
        if (value.is_number_integer()) c.ipopt.extra[name] = value.get<int>();
        else if (value.is_number()) c.ipopt.extra[name] = value.get<double>();
        else if (value.is_string()) c.ipopt.extra[name] = value.get<std::string>();
        else config::fail(o.pathOf("options") + "." + name, "must be a number or a string");
      }
    }
  }
  r.finish();
  return c;
}

MpcConfig loadMpcConfig(const std::string& path) {
  const nlohmann::json j = config::readJsonFile(path, "MPC configuration");
  try {
    return parseMpcConfig(j);
  } catch (const crane::ConfigError& e) {
    throw crane::ConfigError(path + ": " + e.what());
  }
}

}  // namespace craneassist::mpc
