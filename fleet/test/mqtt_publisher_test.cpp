// MqttPublisher against a real mosquitto: the online state, the last will, telemetry kept
// latest-only, events in order, a broker restart, the hold's bound, a cellular gap and the
// callers' push time. Every broker runs on a free port of 127.0.0.1 in a folder of its own.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cstdio>

#include "fleet/mqtt_publisher.hpp"
#include "fleet/local/broker.hpp"
#include "fleet/test/tcp_proxy.hpp"
#include "fleet/test/test_support.hpp"

namespace craneassist::fleet::test {
namespace {

#define SKIP_WITHOUT_MOSQUITTO() \
  if (!mosquittoInstalled()) GTEST_SKIP() << kMosquitto << " is not installed (apt-get install mosquitto)"

const std::string kEvents = "craneassist/c1/events";

// The crane's latest online message among `all` says `online` (for `reason`).
bool lastOnlineIs(const std::vector<Received>& all, bool online, const std::string& reason) {
  for (auto it = all.rbegin(); it != all.rend(); ++it) {
    if (it->topic != "craneassist/c1/online") continue;
    return it->payload.value("online", !online) == online && it->payload.value("reason", "") == reason;
  }
  return false;
}

TEST(MqttPublisher, OnlineIsRetainedOnConnectAndOfflineAfterACleanStop) {
  SKIP_WITHOUT_MOSQUITTO();
  TempDir dir;
  Broker broker(dir.path());
  ASSERT_TRUE(broker.start()) << broker.log();
  auto pub = std::make_unique<MqttPublisher>(craneConfig(broker.port()), testIdentity());
  pub->start();
  ASSERT_TRUE(eventually([&] { return pub->stats().connected; }, 5));
  {
    // A subscriber that comes later is told by the retained message.
    Subscriber late({.port = broker.port(), .topics = {"craneassist/c1/online"}});
    ASSERT_TRUE(late.waitUntil([](const auto& all) { return onlineIs(all, "c1", true); }, 5));
    const Received r = late.on("craneassist/c1/online").front();
    EXPECT_TRUE(r.retained);
    EXPECT_EQ(r.payload["crane_id"], "c1");
    EXPECT_EQ(r.payload["version"], "9.9.9");
    EXPECT_EQ(r.payload["dashboard"], "http://127.0.0.1:8080/dashboard");
    EXPECT_GT(r.payload["utc"].get<double>(), 1.7e9);
  }
  pub->stop();
  EXPECT_FALSE(pub->stats().connected);
  Subscriber after({.port = broker.port(), .topics = {"craneassist/c1/online"}});
  ASSERT_TRUE(after.waitUntil([](const auto& all) { return onlineIs(all, "c1", false, "shutdown"); }, 5));
  const Received r = after.on("craneassist/c1/online").back();
  EXPECT_TRUE(r.retained);
  EXPECT_GT(r.payload["utc"].get<double>(), 1.7e9);
}

TEST(MqttPublisher, TheLastWillSaysConnectionLostWhenTheLinkIsCutThenTheCraneComesBack) {
  SKIP_WITHOUT_MOSQUITTO();
  TempDir dir;
  Broker broker(dir.path());
  ASSERT_TRUE(broker.start()) << broker.log();
  TcpProxy link(broker.port());
  MqttPublisher pub(craneConfig(link.port()), testIdentity());
  Subscriber sub({.port = broker.port(), .topics = {"craneassist/c1/online"}});
  ASSERT_TRUE(sub.waitConnected(5));
  pub.start();
  ASSERT_TRUE(sub.waitUntil([](const auto& all) { return onlineIs(all, "c1", true); }, 5));
  link.cut();  // the broker sees the socket reset: it publishes the will at once
  ASSERT_TRUE(sub.waitUntil([](const auto& all) { return lastOnlineIs(all, false, "connection_lost"); }, 5)) << broker.log();
  const Received will = sub.on("craneassist/c1/online").back();
  EXPECT_EQ(will.payload["crane_id"], "c1");
  // The crane reconnects through the same link and says so.
  ASSERT_TRUE(sub.waitUntil([](const auto& all) { return lastOnlineIs(all, true, ""); }, 5));
  EXPECT_EQ(pub.stats().reconnects, 1u);
  // The will is retained: a newcomer after another cut reads it.
  link.cut();
  ASSERT_TRUE(sub.waitUntil([](const auto& all) { return lastOnlineIs(all, false, "connection_lost"); }, 5));
}

TEST(MqttPublisher, TelemetryKeepsOnlyTheLatestWhileTheBrokerIsAwayAndCountsTheRest) {
  SKIP_WITHOUT_MOSQUITTO();
  TempDir dir;
  Broker broker(dir.path());  // not started yet
  MqttPublisher pub(craneConfig(broker.port()), testIdentity());
  pub.start();
  for (int i = 0; i < 10; ++i) pub.status(nlohmann::json({{"n", i}}).dump());
  for (int i = 0; i < 3; ++i) pub.health(nlohmann::json({{"h", i}}).dump());
  EXPECT_EQ(pub.stats().telemetry_dropped, 9u + 2u);
  ASSERT_TRUE(broker.start()) << broker.log();
  ASSERT_TRUE(eventually([&] { return pub.stats().connected; }, 5));
  Subscriber sub({.port = broker.port(), .topics = {"craneassist/c1/status", "craneassist/c1/health"}});
  ASSERT_TRUE(sub.waitUntil([](const auto& all) { return all.size() >= 2; }, 5));
  ASSERT_EQ(sub.on("craneassist/c1/status").size(), 1u);
  EXPECT_EQ(sub.on("craneassist/c1/status").front().payload["n"], 9);
  EXPECT_TRUE(sub.on("craneassist/c1/status").front().retained);
  EXPECT_EQ(sub.on("craneassist/c1/health").front().payload["h"], 2);
}

TEST(MqttPublisher, EventsArriveInOrderWithGaplessSeq) {
  SKIP_WITHOUT_MOSQUITTO();
  TempDir dir;
  Broker broker(dir.path());
  ASSERT_TRUE(broker.start()) << broker.log();
  Subscriber sub({.port = broker.port(), .topics = {kEvents}});
  ASSERT_TRUE(sub.waitConnected(5));
  MqttPublisher pub(craneConfig(broker.port()), testIdentity());
  pub.start();
  ASSERT_TRUE(eventually([&] { return pub.stats().connected; }, 5));
  for (std::uint64_t seq = 1; seq <= 1000; ++seq) {
    pub.event(eventPayload("c1", seq));
    if (seq % 100 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(sub.waitUntil([](const auto& all) { return seqsOn(all, kEvents).size() >= 1000; }, 10));
  EXPECT_EQ(seqsOn(sub.messages(), kEvents), range(1, 1000));
  ASSERT_TRUE(eventually([&] { return pub.stats().events_held == 0; }, 5));
  EXPECT_EQ(pub.stats().events_lost, 0u);
  EXPECT_EQ(pub.stats().events_acked, 1000u);
  EXPECT_FALSE(sub.on(kEvents).front().retained);
}

TEST(MqttPublisher, ABrokerRestartIsRecoveredWithin5sAndNoEventOfTheOutageIsLost) {
  SKIP_WITHOUT_MOSQUITTO();
  TempDir dir;
  Broker broker(dir.path());
  ASSERT_TRUE(broker.start()) << broker.log();
  FleetConfig config = craneConfig(broker.port());
  config.reconnect_min_s = 0.25;  // the shipped backoff
  config.reconnect_max_s = 2.0;
  MqttPublisher pub(config, testIdentity());
  // The fleet page's way: a persistent session, QoS 1 on events.
  Subscriber page({.port = broker.port(), .client_id = "fleet-page-test", .clean_session = false, .topics = {kEvents}});
  ASSERT_TRUE(page.waitConnected(5));
  pub.start();
  ASSERT_TRUE(eventually([&] { return pub.stats().connected; }, 5));
  std::uint64_t seq = 0;
  auto feed = [&](double seconds) {  // 20 events a second
    const double until = steadyNow() + seconds;
    while (steadyNow() < until) {
      pub.event(eventPayload("c1", ++seq));
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  };
  feed(1.0);
  ASSERT_TRUE(eventually([&] { return pub.stats().events_held == 0; }, 5));  // all acked before the restart
  const std::uint64_t before = seq;
  broker.stop();
  feed(2.0);  // the outage
  const std::uint64_t outage_last = seq;
  ASSERT_TRUE(broker.start()) << broker.log();
  const double restarted = steadyNow();
  std::thread feeder([&] { feed(2.0); });  // events go on during the recovery
  const bool recovered = eventually([&] { return pub.stats().connected; }, 10);
  const double recovery_s = steadyNow() - restarted;
  feeder.join();
  std::printf("[ figures  ] broker restart: crane connected again %.3f s after the broker accepted; %llu events before, "
              "%llu during the outage, %llu after\n",
              recovery_s, static_cast<unsigned long long>(before), static_cast<unsigned long long>(outage_last - before),
              static_cast<unsigned long long>(seq - outage_last));
  ASSERT_TRUE(recovered);
  EXPECT_LE(recovery_s, 5.0);
  ASSERT_TRUE(page.waitUntil([&](const auto& all) { return seqsOn(all, kEvents).size() >= seq; }, 10))
      << seqsOn(page.messages(), kEvents).size() << " of " << seq;
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // a duplicate would come now
  EXPECT_EQ(seqsOn(page.messages(), kEvents), range(1, seq));  // each once, in order
  EXPECT_EQ(pub.stats().events_lost, 0u);
  EXPECT_EQ(pub.stats().reconnects, 1u);
}

TEST(MqttPublisher, PastTheHoldsBoundTheNewestEventsArriveAndTheDroppedAreCounted) {
  SKIP_WITHOUT_MOSQUITTO();
  TempDir dir;
  Broker broker(dir.path());
  ASSERT_TRUE(broker.start()) << broker.log();
  TcpProxy link(broker.port());
  link.blackhole(true);  // the crane cannot reach the broker
  FleetConfig config = craneConfig(link.port());
  config.event_hold = 50;
  MqttPublisher pub(config, testIdentity());
  Subscriber sub({.port = broker.port(), .topics = {kEvents}});
  ASSERT_TRUE(sub.waitConnected(5));
  pub.start();
  for (std::uint64_t seq = 1; seq <= 120; ++seq) pub.event(eventPayload("c1", seq));
  EXPECT_EQ(pub.stats().events_lost, 70u);
  EXPECT_EQ(pub.stats().events_held, 50u);
  link.blackhole(false);
  ASSERT_TRUE(sub.waitUntil([](const auto& all) { return seqsOn(all, kEvents).size() >= 50; }, 10));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  EXPECT_EQ(seqsOn(sub.messages(), kEvents), range(71, 120));
  EXPECT_TRUE(eventually([&] { return pub.stats().events_held == 0; }, 5));
}

TEST(MqttPublisher, ACellularGapIsFoundByTheKeepaliveAndItsEventsArriveAfterIt) {
  SKIP_WITHOUT_MOSQUITTO();
  TempDir dir;
  Broker broker(dir.path());
  ASSERT_TRUE(broker.start()) << broker.log();
  TcpProxy link(broker.port());
  MqttPublisher pub(craneConfig(link.port()), testIdentity());  // keepalive 5 s
  Subscriber sub({.port = broker.port(), .topics = {kEvents, "craneassist/c1/online"}});
  ASSERT_TRUE(sub.waitConnected(5));
  pub.start();
  ASSERT_TRUE(eventually([&] { return pub.stats().connected; }, 5));
  std::atomic<std::uint64_t> seq{0};
  std::atomic<bool> feeding{true};
  std::thread feeder([&] {
    while (feeding) {
      pub.event(eventPayload("c1", ++seq));
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  });
  std::this_thread::sleep_for(std::chrono::seconds(1));
  link.blackhole(true);
  const double gap = steadyNow();
  // The crane gives the silent link up within two keepalives; the broker publishes the will.
  const bool noticed = eventually([&] { return !pub.stats().connected; }, 12);
  const double noticed_s = steadyNow() - gap;
  const bool will = sub.waitUntil([](const auto& all) { return lastOnlineIs(all, false, "connection_lost"); }, 10);
  link.blackhole(false);
  const double back = steadyNow();
  const bool reconnected = eventually([&] { return pub.stats().connected; }, 5);
  const double reconnect_s = steadyNow() - back;
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  feeding = false;
  feeder.join();
  std::printf("[ figures  ] cellular gap: the crane gave the link up after %.2f s (keepalive 5 s), connected again %.2f s "
              "after the link came back\n",
              noticed_s, reconnect_s);
  ASSERT_TRUE(noticed);
  EXPECT_TRUE(will);
  ASSERT_TRUE(reconnected);
  auto distinct = [](std::vector<std::uint64_t> v) {
    v.erase(std::unique(v.begin(), v.end()), v.end());
    return v;
  };
  ASSERT_TRUE(sub.waitUntil([&](const auto& all) { return distinct(seqsOn(all, kEvents)).size() >= seq; }, 10));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  // In order and none missing. QoS 1 is at least once: an event the broker took just before
  // the hole, whose PUBACK the hole swallowed, is sent again with its seq (the contract's
  // duplicate); nothing that first arrived after the link came back is repeated.
  const std::vector<std::uint64_t> seqs = seqsOn(sub.messages(), kEvents);
  EXPECT_TRUE(std::is_sorted(seqs.begin(), seqs.end()));
  EXPECT_EQ(distinct(seqs), range(1, seq));
  std::size_t repeated = 0;
  for (std::size_t i = 1; i < seqs.size(); ++i) repeated += seqs[i] == seqs[i - 1];
  std::uint64_t last_before_back = 0;
  for (const Received& r : sub.on(kEvents)) {
    if (r.at_s < back) last_before_back = std::max(last_before_back, r.payload["seq"].get<std::uint64_t>());
  }
  for (std::size_t i = 1; i < seqs.size(); ++i) {
    if (seqs[i] == seqs[i - 1]) {
      EXPECT_LE(seqs[i], last_before_back) << "a repeat of an event first delivered after the link came back";
    }
  }
  std::printf("[ figures  ] cellular gap: %llu events, %zu sent again (taken by the broker before the gap, their PUBACK lost)\n",
              static_cast<unsigned long long>(seq.load()), repeated);
  EXPECT_EQ(pub.stats().events_lost, 0u);
}

TEST(MqttPublisher, ACallersPushNeverWaitsForTheBroker) {
  SKIP_WITHOUT_MOSQUITTO();
  // Broker down: the publisher's thread retries connecting while 10 000 pushes go on.
  TempDir dir;
  Broker broker(dir.path());
  MqttPublisher pub(craneConfig(broker.port()), testIdentity());
  pub.start();
  const std::string status(600, 's');
  auto timePushes = [&](const char* what) {
    std::vector<double> us;
    for (std::uint64_t i = 1; i <= 10000; ++i) {
      std::string e = eventPayload("c1", i), s = status;
      const auto t0 = std::chrono::steady_clock::now();
      pub.event(std::move(e));
      pub.status(std::move(s));
      us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
      if (i % 100 == 0) std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
    std::sort(us.begin(), us.end());
    std::printf("[ figures  ] push (an event and a status) with the broker %s: median %.2f us, p99 %.2f us, max %.1f us of 10000\n",
                what, us[us.size() / 2], us[us.size() * 99 / 100], us.back());
    return us.back();
  };
  const double down_max_us = timePushes("down");
  EXPECT_LT(down_max_us, 20000.0);  // generous: a loaded 2-core machine may preempt the caller
  EXPECT_EQ(pub.stats().events_held, 1000u);
  EXPECT_EQ(pub.stats().events_lost, 9000u);
  ASSERT_TRUE(broker.start()) << broker.log();
  ASSERT_TRUE(eventually([&] { return pub.stats().connected; }, 5));
  const double up_max_us = timePushes("up");
  EXPECT_LT(up_max_us, 20000.0);
}

}  // namespace
}  // namespace craneassist::fleet::test
