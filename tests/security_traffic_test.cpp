// The security suite, traffic: fan-out under floods, an operator that stops reading, a
// hundred STOPs, cheap refusal of floods, /health and the Origin check
// (tests/security_test_support.hpp).
#include <gtest/gtest.h>

#include "tests/security_test_support.hpp"

namespace craneassist::tests {
namespace {

// ---- 5. fan-out ---------------------------------------------------------------------------

TEST_F(Security, ViewersFloodingStopsNeitherDisconnectTheOperatorNorStopTheCrane) {
  // Before: 60 viewers flooding stop had each refusal broadcast as an event with the
  // attacker's id, the operator was closed as "slow" within a second and the crane
  // stopped with operator_link_lost. Now a viewer's frames are read at its own rate, its
  // refusals go to it alone, and client events are coalesced.
  start();
  auto op = join("operator");
  ASSERT_TRUE(op);
  ASSERT_NO_FATAL_FAILURE(waitForMap(*op));
  ASSERT_TRUE(op->send(msg::goal("g1", 4.0, 2.5, 1.5, 0.0)));
  ASSERT_TRUE(op->ack("g1", 3.0));

  std::atomic<bool> stop{false};
  std::atomic<int> refusals{0};
  std::thread flood([&] {
    std::vector<std::unique_ptr<WsTestClient>> viewers;
    for (int i = 0; i < 60; ++i) {
      auto v = std::make_unique<WsTestClient>();
      ConnectOptions o;
      o.source = sourceAddress(8, i);
      if (!v->connect(kHost, port(), o).ok) continue;
      v->send(msg::hello("viewer", server::firstPlainToken(config_.viewer_tokens)));
      if (v->next("welcome", 2.0)) viewers.push_back(std::move(v));
    }
    int n = 0;
    while (!stop) {
      for (auto& v : viewers) {
        for (int k = 0; k < 20; ++k) v->queue(msg::stop(idOf("attack-", n++)).dump());
        v->pump(0.002);
      }
    }
    for (auto& v : viewers) refusals += static_cast<int>(v->countOf("ack"));
  });
  const std::size_t events_before = op->countOf("event");
  op->pump(8.0);
  stop = true;
  flood.join();

  EXPECT_FALSE(op->closed().has_value()) << "the operator was closed: " << op->closed()->reason;
  EXPECT_GT(refusals.load(), 60) << "the flood did not reach the service";
  const std::vector<json> statuses = op->allOf("status");
  ASSERT_GT(statuses.size(), 60u);
  for (const json& s : statuses) {
    ASSERT_TRUE(s.at("stop_reason").is_null()) << "the crane stopped: " << s.at("stop_reason").dump();
  }
  EXPECT_NE(statuses.back().at("authority_holder").get<std::string>(), "") << "the operator lost authority";
  std::size_t attacker_events = 0;
  for (const json& e : op->allOf("event")) {
    if (e.dump().find("attack-") != std::string::npos) ++attacker_events;
  }
  EXPECT_EQ(attacker_events, 0u) << "a viewer's refusal reached the operator";
  EXPECT_LT(op->countOf("event") - events_before, 40u);
}

// A client that logs in as operator, sends a goal and heartbeats, and never reads.
class NonReadingOperator {
 public:
  NonReadingOperator(int port, const std::string& token, std::optional<json> goal) {
    thread_ = std::thread([this, port, token, goal] {
      RawWs ws("127.0.0.1", port);
      int small = 4096;
      ::setsockopt(ws.fd, SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
      if (!ws.upgraded) return;
      ws.send(json({{"type", "hello"}, {"role", "operator"}, {"token", token}}).dump());
      hello_at_ = Clock::now();
      started_ = true;
      if (goal) ws.send(goal->dump());
      while (!stop_) {
        if (!ws.send(R"({"type":"heartbeat"})")) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
    });
  }
  ~NonReadingOperator() {
    stop_ = true;
    thread_.join();
  }
  bool started() const { return started_; }
  Clock::time_point helloAt() const { return hello_at_; }

 private:
  std::thread thread_;
  std::atomic<bool> stop_{false}, started_{false};
  Clock::time_point hello_at_{};
};

TEST_F(Security, AnOperatorThatStopsReadingLosesAuthorityWithinTheLeaseAndTheCraneStops) {
  // Before: an operator that kept sending heartbeats but never read kept authority for
  // minutes. Now the holder answers pings (every 0.5 s) or loses authority after
  // authority_lease_s (2 s), and the crane stops with operator_link_lost.
  start();
  auto viewer = join("viewer");
  ASSERT_TRUE(viewer);
  ASSERT_NO_FATAL_FAILURE(waitForMap(*viewer));
  NonReadingOperator silent(port(), server::firstPlainToken(config_.operator_tokens), msg::goal("g1", 4.0, 2.5, 1.5, 0.0));
  const auto holding = viewer->waitFor(
      [](const json& m) { return m.at("type") == "status" && !m.at("authority_holder").get<std::string>().empty(); },
      3.0);
  ASSERT_TRUE(holding) << "the silent operator never held authority";
  const auto moving = viewer->waitFor([](const json& m) { return m.at("type") == "status" && m.at("state") == "moving"; }, 10.0);
  ASSERT_TRUE(moving) << "the goal of the silent operator never moved the crane";
  const auto released = viewer->waitFor(
      [](const json& m) { return m.at("type") == "status" && m.at("authority_holder").get<std::string>().empty(); },
      6.0);
  ASSERT_TRUE(released) << "authority was never released";
  const double after_hello = secondsSince(silent.helloAt()) - 0.0;
  EXPECT_LT(after_hello, config_.authority_lease_s + 1.5) << "released " << after_hello << " s after the hello";
  const auto stopped = viewer->waitFor(
      [](const json& m) {
        return m.at("type") == "status" && m.at("stop_reason").is_object() &&
               m.at("stop_reason").at("code") == "operator_link_lost";
      },
      3.0);
  EXPECT_TRUE(stopped) << "the crane did not stop with operator_link_lost";
  // A reading operator may take authority at once.
  auto op = join("operator");
  ASSERT_TRUE(op);
  op->send(msg::claim("c1"));
  const auto a = op->ack("c1", 2.0);
  ASSERT_TRUE(a);
  EXPECT_TRUE(a->at("ok").get<bool>()) << a->dump();
}

// ---- 6. STOP ----------------------------------------------------------------------------------

TEST_F(Security, AHundredStopsAtOnceAreEveryOneActedOnAndAcked) {
  // Before: of 100 STOPs sent at once, 85 were refused or dropped by the rate limits.
  start();
  auto op = join("operator");
  auto other = join("operator");  // a second cab without authority: STOP is taken from any operator
  ASSERT_TRUE(op && other);
  ASSERT_NO_FATAL_FAILURE(waitForMap(*op));
  ASSERT_TRUE(op->send(msg::goal("g1", 4.0, 2.5, 1.5, 0.0)));
  ASSERT_TRUE(op->ack("g1", 3.0));
  ASSERT_TRUE(op->waitFor([](const json& m) { return m.at("type") == "status" && m.at("state") == "moving"; }, 10.0));
  for (int i = 0; i < 100; ++i) op->queue(msg::stop(idOf("s", i)).dump());
  for (int i = 0; i < 100; ++i) other->queue(msg::stop(idOf("o", i)).dump());
  for (const auto& [c, prefix] : {std::pair{op.get(), 's'}, std::pair{other.get(), 'o'}}) {
    const auto stopAcks = [c = c, prefix = prefix] {
      std::vector<json> out;
      for (const json& a : c->allOf("ack")) {
        if (a.at("id").get<std::string>()[0] == prefix) out.push_back(a);
      }
      return out;
    };
    c->waitFor([&](const json&) { return stopAcks().size() >= 100; }, 5.0);
    c->pump(0.3);
    int ok = 0;
    for (const json& a : stopAcks()) ok += a.at("ok").get<bool>() ? 1 : 0;
    EXPECT_EQ(stopAcks().size(), 100u) << prefix;
    EXPECT_EQ(ok, 100) << prefix;
    EXPECT_FALSE(c->closed().has_value());
  }
  const auto stopped = op->waitFor(
      [](const json& m) {
        return m.at("type") == "status" && m.at("stop_reason").is_object() &&
               m.at("stop_reason").at("code") == "operator_stop";
      },
      2.0);
  EXPECT_TRUE(stopped);
}

// ---- 7. cheap refusal ----------------------------------------------------------------------------

TEST_F(Security, APingFloodIsClosedAndNeverAnsweredBeyondTheFrameLimit) {
  // Before: pings bypassed the frame limit (2.4-2.9 M pongs in 10 s, 1.3 cores). Now each
  // ping takes a token of the frame bucket, and a ping beyond it closes the connection.
  start();
  RawWs ws(sourceAddress(9, 0), port());
  ASSERT_TRUE(ws.upgraded);
  ws.send(json({{"type", "hello"}, {"role", "viewer"}, {"token", server::firstPlainToken(config_.viewer_tokens)}}).dump());
  readUntil(ws.fd, "welcome", 2.0);
  std::string pings;
  for (int i = 0; i < 5000; ++i) pings += wsFrame("p", 0x9);
  sendAll(ws.fd, pings);
  bool closed = false;
  const std::string answer = readUntilClosed(ws.fd, 3.0, &closed);
  EXPECT_TRUE(closed) << "the ping flood was served";
  std::size_t pongs = 0;  // a pong from the server: 0x8A, length 1, 'p'
  for (std::size_t at = answer.find("\x8a\x01p"); at != std::string::npos; at = answer.find("\x8a\x01p", at + 1)) ++pongs;
  std::cout << "[ info ] ping flood of 5000: " << pongs << " pongs before the close\n";
  EXPECT_LE(pongs, static_cast<std::size_t>(config_.viewer_frame_burst) + 5);
}

// 40 claims from the operator, 0.1 s apart: each one's time to its ack, ms, sorted; empty
// (and the test failed) when one had no ack within 2 s.
std::vector<double> claimAckTimes(WsTestClient& op, const char* prefix) {
  std::vector<double> ack_ms;
  for (int i = 0; i < 40; ++i) {
    const std::string id = idOf(prefix, i);
    const auto t = Clock::now();
    op.send(msg::claim(id));
    if (!op.ack(id, 2.0)) {
      ADD_FAILURE() << "no ack for " << id;
      return {};
    }
    ack_ms.push_back(1000 * secondsSince(t));
    op.pump(0.1);
  }
  std::sort(ack_ms.begin(), ack_ms.end());
  return ack_ms;
}

TEST_F(Security, ThirtyViewersFloodingTheWorstFramesDoNotDelayTheOperatorsAcks) {
  // Before: 64 KiB nested frames from 30 viewers took goal acks from 1-3 ms to 305-453 ms.
  // Now a viewer's frames are at most 4 KiB, read at its frame rate, and nesting is cut
  // off as it is read. (bench server measures the figure; this test guards the order.)
  start();
  auto op = join("operator");
  ASSERT_TRUE(op);
  // A jthread: an assertion that ends the test early still stops and joins the flood.
  std::jthread flood([&](std::stop_token stop) {
    std::vector<std::unique_ptr<RawWs>> viewers;
    for (int i = 0; i < 30; ++i) {
      auto v = std::make_unique<RawWs>(sourceAddress(10, i), port());
      if (!v->upgraded) continue;
      v->send(json({{"type", "hello"}, {"role", "viewer"}, {"token", server::firstPlainToken(config_.viewer_tokens)}}).dump());
      int nonblocking = 1;
      ::ioctl(v->fd, FIONBIO, &nonblocking);
      viewers.push_back(std::move(v));
    }
    const std::size_t depth = (config_.viewer_message_bytes - 64) / 2;
    const std::string nested = R"({"type":"stop","id":"x","a":)" + std::string(depth, '[') + std::string(depth, ']') + "}";
    const std::string frame = wsFrame(nested.substr(0, config_.viewer_message_bytes - 8));
    std::string drain(65536, '\0');
    while (!stop.stop_requested()) {
      for (auto& v : viewers) {
        ::send(v->fd, frame.data(), frame.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
        while (::recv(v->fd, drain.data(), drain.size(), MSG_DONTWAIT) > 0) {
        }
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  });
  op->pump(1.0);
  const std::vector<double> ack_ms = claimAckTimes(*op, "c");
  flood.request_stop();
  flood.join();
  ASSERT_FALSE(ack_ms.empty());
  const double p99 = ack_ms[static_cast<std::size_t>(0.99 * (ack_ms.size() - 1))];
  std::cout << "[ info ] command ack under the flood: median " << ack_ms[ack_ms.size() / 2] << " ms, p99 " << p99
            << " ms, max " << ack_ms.back() << " ms\n";
  EXPECT_LT(p99, 20.0) << "command ack p99 " << p99 << " ms under the flood";
}

TEST_F(Security, ThirtyViewersFloodingHistoryRequestsDoNotDelayTheOperatorsAcks) {
  // Each history request reads the black box (on the history reader, at nice 10) and
  // answers with up to 500 events; 30 viewers asking as fast as their command budget
  // allows get `busy` or `rate_limited` beyond it, and the operator's acks keep their time.
  start();
  auto op = join("operator");
  ASSERT_TRUE(op);
  std::atomic<long> answered{0}, busy{0};
  std::jthread flood([&](std::stop_token stop) {
    std::vector<std::unique_ptr<RawWs>> viewers;
    for (int i = 0; i < 30; ++i) {
      auto v = std::make_unique<RawWs>(sourceAddress(11, i), port());
      if (!v->upgraded) continue;
      v->send(json({{"type", "hello"}, {"role", "viewer"}, {"token", server::firstPlainToken(config_.viewer_tokens)}}).dump());
      int nonblocking = 1;
      ::ioctl(v->fd, FIONBIO, &nonblocking);
      viewers.push_back(std::move(v));
    }
    const std::string frame = wsFrame(R"({"type":"history","id":"h","limit":500})");
    std::string drain(1 << 20, '\0');
    while (!stop.stop_requested()) {
      for (auto& v : viewers) {
        ::send(v->fd, frame.data(), frame.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
        for (ssize_t n; (n = ::recv(v->fd, drain.data(), drain.size(), MSG_DONTWAIT)) > 0;) {
          const std::string_view got(drain.data(), static_cast<std::size_t>(n));
          for (std::size_t at = 0; (at = got.find("event_history", at)) != std::string_view::npos; ++at) ++answered;
          for (std::size_t at = 0; (at = got.find("\"busy\"", at)) != std::string_view::npos; ++at) ++busy;
        }
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  });
  op->pump(1.0);
  const std::vector<double> ack_ms = claimAckTimes(*op, "h");
  flood.request_stop();
  flood.join();
  ASSERT_FALSE(ack_ms.empty());
  const double p99 = ack_ms[static_cast<std::size_t>(0.99 * (ack_ms.size() - 1))];
  std::cout << "[ info ] command ack under a history flood: median " << ack_ms[ack_ms.size() / 2] << " ms, p99 " << p99
            << " ms; " << answered.load() << " histories answered, " << busy.load() << " busy\n";
  EXPECT_GT(answered.load(), 10) << "the flood's requests were not answered at all";
  EXPECT_LT(p99, 20.0) << "command ack p99 " << p99 << " ms under the history flood";
  EXPECT_TRUE(op->isOpen());
}

// ---- 8. small fixes --------------------------------------------------------------------------------

TEST_F(Security, HealthTellsNamesAndAddressesOnlyToAValidToken) {
  start();
  auto op = join("operator");
  ASSERT_TRUE(op);
  op->pump(0.3);
  const HttpAnswer anonymous = httpRequest(port(), "GET /health HTTP/1.1");
  ASSERT_EQ(anonymous.status, 200);
  const json a = json::parse(anonymous.body);
  EXPECT_TRUE(a.contains("state"));
  EXPECT_FALSE(a.contains("authority_holder")) << anonymous.body;
  EXPECT_FALSE(a.contains("sessions")) << anonymous.body;
  EXPECT_FALSE(a.contains("connections")) << anonymous.body;
  EXPECT_EQ(anonymous.body.find("127.0.0.1"), std::string::npos) << anonymous.body;

  const HttpAnswer known =
      httpRequest(port(), "GET /health HTTP/1.1", "Authorization: Bearer " + server::firstPlainToken(config_.viewer_tokens) + "\r\n");
  ASSERT_EQ(known.status, 200);
  const json k = json::parse(known.body);
  EXPECT_NE(k.at("authority_holder").get<std::string>().find("127.0.0.1"), std::string::npos) << known.body;
  EXPECT_GE(k.at("sessions").get<int>(), 1);
  // The counters `bench soak` reads: the control loop's events (each to every session) and
  // the connections taken and closed.
  EXPECT_TRUE(k.at("events").at("control").is_number_unsigned()) << known.body;
  EXPECT_GE(k.at("connections").at("accepted").get<long>(), 1) << known.body;
  EXPECT_TRUE(k.at("connections").contains("closed_slow")) << known.body;

  const HttpAnswer wrong = httpRequest(port(), "GET /health HTTP/1.1", "Authorization: Bearer not-a-token-at-all\r\n",
                                       sourceAddress(11, 0));
  EXPECT_EQ(wrong.status, 401);
}

TEST_F(Security, TheServicesOwnOriginFollowsThePortItRunsOn) {
  // Before: --port left allowed_origins at 8080, so the service's own page was refused on
  // any other port.
  start();
  ASSERT_NE(port(), 8080);
  WsTestClient own;
  EXPECT_TRUE(own.connect(kHost, port(), "/ws", "http://127.0.0.1:" + std::to_string(port())).ok);
  WsTestClient old;
  const ConnectResult r = old.connect(kHost, port(), "/ws", std::string("http://127.0.0.1:8080"));
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.http_status, 403);
}

}  // namespace
}  // namespace craneassist::tests
