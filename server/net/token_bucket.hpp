// A token bucket: `rate` tokens a second, at most `burst` stored. Times are the caller's
// (seconds on one monotonic clock), so the bucket is deterministic under test.
#pragma once

#include <algorithm>

namespace craneassist::server::net {

class TokenBucket {
 public:
  TokenBucket() = default;
  TokenBucket(double rate_per_s, double burst) : rate_(rate_per_s), burst_(burst), tokens_(burst) {}

  // Takes one token if there is one.
  bool take(double now) {
    refill(now);
    if (tokens_ < 1) return false;
    tokens_ -= 1;
    return true;
  }
  // Seconds until a token will be there (0 when there is one now).
  double waitFor(double now) {
    refill(now);
    return tokens_ >= 1 ? 0.0 : (1 - tokens_) / rate_;
  }

 private:
  void refill(double now) {
    if (last_ >= 0 && now > last_) tokens_ = std::min(burst_, tokens_ + (now - last_) * rate_);
    if (now > last_) last_ = now;
  }

  double rate_ = 1, burst_ = 1, tokens_ = 1, last_ = -1;
};

}  // namespace craneassist::server::net
