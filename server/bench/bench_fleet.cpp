#include "server/bench/bench_fleet.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <vector>

#include <unistd.h>

#include "fleet/fleet_config.hpp"
#include "fleet/local/broker.hpp"
#include "fleet/local/subscriber.hpp"
#include "server/blackbox.hpp"
#include "server/clock.hpp"
#include "server/control_loop.hpp"
#include "server/fleet_telemetry.hpp"

namespace craneassist::bench {

namespace {

constexpr double kControlHz = 10;     // the shipped control rate: one snapshot per crane per cycle
constexpr int kEventEveryCycles = 20;  // an event per crane every 2 s
constexpr double kOutageS = 2;         // the broker is away this long, half-way

double steadyS() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

// utime + stime of a process, s (0 when it is gone).
double processCpuS(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string all((std::istreambuf_iterator<char>(in)), {});
  const std::size_t close = all.rfind(')');
  if (close == std::string::npos) return 0;
  std::istringstream rest(all.substr(close + 2));
  std::string field;
  double utime = 0, stime = 0;
  for (int i = 3; i <= 15 && rest >> field; ++i) {
    if (i == 14) utime = std::stod(field);
    if (i == 15) stime = std::stod(field);
  }
  return (utime + stime) / static_cast<double>(::sysconf(_SC_CLK_TCK));
}

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())))];
}

// A moving crane's snapshot: the fields the status payload reads.
server::ControlSnapshot movingSnapshot(int crane, std::uint64_t cycle) {
  server::ControlSnapshot s;
  s.status.seq = cycle;
  s.status.time = server::serviceTime();
  s.status.state = "moving";
  s.status.mode = "auto";
  s.status.gripper = {5.0 + 0.01 * static_cast<double>(cycle % 100), 0.1 * crane, 2.0, 0.0};
  s.status.clearance = {1.2, 0.9, 0.6};
  s.status.map_age = 0.1;
  return s;
}

}  // namespace

Report benchFleet(int cranes, double seconds) {
  if (!fleet::local::mosquittoInstalled()) {
    throw std::runtime_error(std::string("bench fleet: needs ") + fleet::local::kMosquitto + " (apt-get install mosquitto)");
  }
  cranes = std::max(1, cranes);
  seconds = std::max(4.0 * kOutageS, seconds);
  fleet::local::TempDir dir;
  fleet::local::Broker broker(dir.path());
  if (!broker.start()) throw std::runtime_error("bench fleet: mosquitto did not start: " + broker.log());
  std::fprintf(stderr, "  mosquitto on 127.0.0.1:%d; %d cranes, %.0f s, the broker away for %.0f s half-way\n", broker.port(),
               cranes, seconds, kOutageS);
  // The fleet page's view: a persistent session, so the broker keeps its QoS 1 events across
  // its own restart (persistence on).
  fleet::local::Subscriber page({.port = broker.port(), .client_id = "bench-fleet-page", .clean_session = false,
                                 .username = {}, .password = {}, .ca_file = {}, .topics = {"craneassist/#"}, .qos = 1});
  if (!page.waitConnected(5)) throw std::runtime_error("bench fleet: the subscriber did not connect");

  std::vector<std::unique_ptr<server::FleetTelemetry>> fleet;
  std::vector<std::string> ids;
  for (int i = 0; i < cranes; ++i) {
    fleet::FleetConfig c;
    c.enabled = true;
    char id[24];
    std::snprintf(id, sizeof id, "bench-%02d", i + 1);
    c.crane_id = id;
    c.port = broker.port();
    ids.push_back(id);
    fleet.push_back(std::make_unique<server::FleetTelemetry>(c, "bench", "http://127.0.0.1/dashboard"));
  }
  const double offset = server::utcNow() - fleet::local::steadyNow();  // steady → UTC for the delays
  const double t0 = steadyS();
  for (auto& f : fleet) f->start();
  const auto allConnected = [&](std::uint64_t connects) {
    return std::all_of(fleet.begin(), fleet.end(), [&](const auto& f) {
      const fleet::PublisherStats s = f->stats();
      return s.connected && s.connects >= connects;
    });
  };
  while (!allConnected(1) && steadyS() - t0 < 10) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  const double connect_s = steadyS() - t0;

  // The control loops: every crane's snapshot at 10 Hz on one thread, each hand-over timed.
  std::atomic<bool> feeding{true};
  std::vector<std::uint64_t> fed(static_cast<std::size_t>(cranes), 0);
  std::vector<double> handover_us;
  std::thread feeder([&] {
    auto next = std::chrono::steady_clock::now();
    for (std::uint64_t cycle = 0; feeding; ++cycle) {
      for (int i = 0; i < cranes; ++i) {
        server::ControlSnapshot s = movingSnapshot(i, cycle);
        if ((cycle + static_cast<std::uint64_t>(i)) % kEventEveryCycles == 0) {
          protocol::Event e;
          e.time = server::serviceTime();
          e.kind = "plan";
          e.text = "Plan " + std::to_string(cycle) + " accepted.";
          s.events.push_back(std::move(e));
          ++fed[static_cast<std::size_t>(i)];
        }
        auto snap = std::make_shared<const server::ControlSnapshot>(std::move(s));
        const auto a = std::chrono::steady_clock::now();
        fleet[static_cast<std::size_t>(i)]->snapshot(snap);
        handover_us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - a).count());
      }
      next += std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(1 / kControlHz));
      std::this_thread::sleep_until(next);
    }
  });

  const double half = (seconds - kOutageS) / 2;
  std::this_thread::sleep_for(std::chrono::duration<double>(half));
  double broker_cpu_s = processCpuS(broker.pid());
  const double outage_from = fleet::local::steadyNow();
  broker.stop();
  std::fprintf(stderr, "  broker stopped at %.1f s ...\n", steadyS() - t0);
  std::this_thread::sleep_for(std::chrono::duration<double>(kOutageS));
  if (!broker.start()) throw std::runtime_error("bench fleet: mosquitto did not start again: " + broker.log());
  const double restarted = steadyS();
  while (!allConnected(2) && steadyS() - restarted < 15) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  const double recovery_s = steadyS() - restarted;
  const double outage_until = fleet::local::steadyNow() + 1;  // the statuses held meanwhile arrive just after
  std::fprintf(stderr, "  ... started again; every crane connected after %.2f s\n", recovery_s);
  std::this_thread::sleep_for(std::chrono::duration<double>(std::max(0.0, half - recovery_s)));
  feeding = false;
  feeder.join();

  // Everything fed has gone out: the holds empty, the subscriber has them.
  std::uint64_t fed_total = 0;
  for (const std::uint64_t n : fed) fed_total += n;
  const double drain = steadyS();
  while (steadyS() - drain < 10 &&
         std::any_of(fleet.begin(), fleet.end(), [](const auto& f) { return f->stats().events_held > 0; })) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const auto distinctEvents = [&](const std::vector<fleet::local::Received>& all) {
    std::set<std::pair<std::string, std::uint64_t>> seen;
    for (const auto& r : all) {
      if (r.topic.size() > 7 && r.topic.compare(r.topic.size() - 7, 7, "/events") == 0 && r.payload.contains("seq")) {
        seen.emplace(r.topic, r.payload["seq"].get<std::uint64_t>());
      }
    }
    return seen;
  };
  page.waitUntil([&](const auto& all) { return distinctEvents(all).size() >= fed_total; }, 10);
  const double wall = steadyS() - t0;
  broker_cpu_s += processCpuS(broker.pid());

  std::vector<double> cpu_percent;
  std::uint64_t lost = 0, dropped = 0;
  for (auto& f : fleet) {
    f->stop();
    const fleet::PublisherStats s = f->stats();
    cpu_percent.push_back(100.0 * s.publisher_cpu_s / wall);
    lost += s.events_lost;
    dropped += s.telemetry_dropped;
  }
  const std::vector<fleet::local::Received> all = page.messages();
  std::uint64_t received_events = 0;
  std::vector<double> delay_ms;
  for (const auto& r : all) {
    if (r.topic.size() > 7 && r.topic.compare(r.topic.size() - 7, 7, "/events") == 0) ++received_events;
    const bool outage = r.at_s >= outage_from && r.at_s <= outage_until;
    if (!r.retained && !outage && r.topic.size() > 7 && r.topic.compare(r.topic.size() - 7, 7, "/status") == 0 && r.payload.contains("utc")) {
      delay_ms.push_back(1e3 * (r.at_s + offset - r.payload["utc"].get<double>()));
    }
  }
  const std::size_t distinct = distinctEvents(all).size();
  double cpu_mean = 0;
  for (const double c : cpu_percent) cpu_mean += c / static_cast<double>(cpu_percent.size());

  Report r;
  r.add("fleet_cranes", cranes, "cranes publishing to one local mosquitto (in this process, a publisher thread each)");
  r.add("fleet_connect_s", connect_s, "from start to every crane connected, s");
  r.add("fleet_publisher_cpu_percent_mean", cpu_mean, "a crane's publisher thread (encoding + sending), % of one core, mean");
  r.add("fleet_publisher_cpu_percent_max", *std::max_element(cpu_percent.begin(), cpu_percent.end()),
        "a crane's publisher thread, % of one core, the busiest");
  r.add("fleet_broker_cpu_percent", 100.0 * broker_cpu_s / wall, "mosquitto for all of them, % of one core");
  r.add("fleet_handover_us_p50", quantile(handover_us, 0.5), "the control thread's hand-over of a snapshot, us, median");
  r.add("fleet_handover_us_p99", quantile(handover_us, 0.99), "the hand-over, us, p99");
  r.add("fleet_handover_us_max", quantile(handover_us, 1.0), "the hand-over, us, max");
  r.add("fleet_status_delay_ms_p50", quantile(delay_ms, 0.5), "a status from its encoding to the subscriber (outside the outage), ms, median");
  r.add("fleet_status_delay_ms_p99", quantile(delay_ms, 0.99), "a status to the subscriber, ms, p99");
  r.add("fleet_telemetry_dropped", static_cast<double>(dropped), "status or health payloads replaced before they were sent");
  r.add("fleet_recovery_s_max", recovery_s, "broker restarted: until every crane is connected again, s");
  r.add("fleet_events_fed", static_cast<double>(fed_total), "events made by the cranes (the outage's included)");
  r.add("fleet_events_missing", static_cast<double>(fed_total > distinct ? fed_total - distinct : 0),
        "events the subscriber never received");
  r.add("fleet_events_repeated", static_cast<double>(received_events - std::min<std::uint64_t>(received_events, distinct)),
        "events received twice (QoS 1: sent again after a PUBACK lost to the restart)");
  r.add("fleet_events_lost", static_cast<double>(lost), "events dropped from a full hold (event_hold)");
  return r;
}

}  // namespace craneassist::bench
