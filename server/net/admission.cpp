#include "server/net/admission.hpp"

#include <algorithm>
#include <cmath>
#include <utility>

namespace craneassist::server::net {

namespace {
constexpr std::size_t kFailureRecordsMax = 4096;  // addresses remembered for the backoff
constexpr double kFailureLogPeriod_s = 10.0;
}  // namespace

std::size_t& Admission::countOf(ConnectionKind kind) {
  switch (kind) {
    case ConnectionKind::kHttp: return counts_.http;
    case ConnectionKind::kPending: return counts_.pending;
    case ConnectionKind::kViewer: return counts_.viewers;
    case ConnectionKind::kOperator: break;
  }
  return counts_.operators;
}

Admission::Ticket Admission::insert(const std::string& address, ConnectionKind kind, Evict evict) {
  const Ticket t = next_++;
  entries_.emplace(t, Entry{address, kind, std::move(evict)});
  PerAddress& a = addresses_[address];
  ++a.all;
  if (kind == ConnectionKind::kHttp) ++a.http;
  if (kind == ConnectionKind::kPending) ++a.pending;
  ++countOf(kind);
  return t;
}

void Admission::erase(std::map<Ticket, Entry>::iterator it) {
  const auto a = addresses_.find(it->second.address);
  if (a != addresses_.end()) {
    --a->second.all;
    if (it->second.kind == ConnectionKind::kHttp) --a->second.http;
    if (it->second.kind == ConnectionKind::kPending) --a->second.pending;
    if (a->second.all == 0) addresses_.erase(a);
  }
  --countOf(it->second.kind);
  entries_.erase(it);
}

void Admission::evictOldest(ConnectionKind kind) {
  for (auto it = entries_.begin(); it != entries_.end(); ++it) {
    if (it->second.kind != kind) continue;
    Evict evict = std::move(it->second.evict);
    erase(it);
    ++counts_.evicted;
    if (evict) evict();  // may call leave(): the entry is gone already
    return;
  }
}

Admission::Ticket Admission::admitHttp(const std::string& address, Evict evict) {
  if (const auto a = addresses_.find(address); a != addresses_.end()) {
    if (a->second.all >= limits_.max_connections_per_address || a->second.http >= limits_.max_http_per_address) {
      ++counts_.refused;
      return 0;
    }
  }
  while (counts_.http >= limits_.max_http_connections && counts_.http > 0) evictOldest(ConnectionKind::kHttp);
  return insert(address, ConnectionKind::kHttp, std::move(evict));
}

Refusal Admission::upgrade(Ticket& ticket, Evict evict) {
  const auto it = entries_.find(ticket);
  if (it == entries_.end() || it->second.kind != ConnectionKind::kHttp) return Refusal::kFull;
  const std::string address = it->second.address;
  if (const auto a = addresses_.find(address); a != addresses_.end() && a->second.pending >= limits_.max_pending_per_address) {
    ++counts_.refused;
    return Refusal::kAddressBusy;
  }
  erase(it);
  while (counts_.pending >= limits_.max_pending_hello && counts_.pending > 0) evictOldest(ConnectionKind::kPending);
  ticket = insert(address, ConnectionKind::kPending, std::move(evict));
  return Refusal::kNone;
}

Refusal Admission::authenticate(Ticket ticket, bool operator_role) {
  const auto it = entries_.find(ticket);
  if (it == entries_.end() || it->second.kind != ConnectionKind::kPending) return Refusal::kFull;
  // Viewers may fill all but the operators' reserve; operators every slot.
  const std::size_t sessions = counts_.viewers + counts_.operators;
  const std::size_t reserve = operator_role ? 0 : std::min(limits_.operator_reserved, limits_.max_sessions);
  if (sessions + reserve >= limits_.max_sessions) {
    ++counts_.refused;
    return Refusal::kFull;
  }
  PerAddress& a = addresses_[it->second.address];
  --a.pending;
  --counts_.pending;
  it->second.kind = operator_role ? ConnectionKind::kOperator : ConnectionKind::kViewer;
  it->second.evict = nullptr;  // authenticated sessions are never evicted
  ++countOf(it->second.kind);
  return Refusal::kNone;
}

void Admission::leave(Ticket ticket) {
  const auto it = entries_.find(ticket);
  if (it != entries_.end()) erase(it);
}

std::size_t Admission::addressCount(const std::string& address) const {
  const auto a = addresses_.find(address);
  return a == addresses_.end() ? 0 : a->second.all;
}

double Admission::helloDelay(const std::string& address, double now) const {
  const auto f = failures_.find(address);
  if (f == failures_.end() || now - f->second.last > limits_.hello_failures_forget_s || f->second.count == 0) return 0;
  const double d = limits_.hello_backoff_s * std::pow(2.0, std::min(f->second.count - 1, 30));
  return std::min(d, limits_.hello_backoff_max_s);
}

HelloFailure Admission::helloFailed(const std::string& address, double now) {
  ++counts_.hello_failures;
  auto f = failures_.find(address);
  if (f == failures_.end()) {
    if (failures_.size() >= kFailureRecordsMax) {
      auto oldest = std::min_element(failures_.begin(), failures_.end(),
                                     [](const auto& a, const auto& b) { return a.second.last < b.second.last; });
      failures_.erase(oldest);
    }
    f = failures_.emplace(address, Failures{}).first;
  }
  Failures& rec = f->second;
  if (now - rec.last > limits_.hello_failures_forget_s) rec.count = 0;
  ++rec.count;
  rec.last = now;
  HelloFailure out;
  out.delay_s = helloDelay(address, now);
  if (now - rec.last_log >= kFailureLogPeriod_s) {
    out.log = true;
    out.suppressed = rec.suppressed;
    rec.suppressed = 0;
    rec.last_log = now;
  } else {
    ++rec.suppressed;
  }
  return out;
}

}  // namespace craneassist::server::net
