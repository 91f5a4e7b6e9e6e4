// API tests, the session: welcome and status, hello, read-only viewers, command authority,
// malformed input, Origin, the rate limit and a client that never reads; against the
// service on the simulated crane through real sockets on 127.0.0.1 (tests/api_test_support.hpp).
#include <gtest/gtest.h>

#include "tests/api_test_support.hpp"

namespace craneassist::tests {
namespace {

// ---- 1. welcome and status ----------------------------------------------------------------

TEST_F(Api, ViewerIsWelcomedWithTheCraneAndGetsStatusAtTenHertz) {
  // The welcome describes the crane of deploy/config/crane.json in the joint order of
  // DESIGN.md; status then arrives at server.json's status_hz (10 Hz): 20 frames in 2 s,
  // within +-3 for scheduling, with an increasing seq.
  start();
  json welcome;
  auto viewer = join("viewer", &welcome);
  ASSERT_TRUE(viewer->isOpen());
  EXPECT_EQ(welcome.at("role"), "viewer");
  EXPECT_EQ(welcome.at("protocol"), 1);
  EXPECT_EQ(welcome.at("authority"), false);
  EXPECT_EQ(welcome.at("backend"), "sim");
  EXPECT_FALSE(welcome.at("session").get<std::string>().empty());

  const json& joints = welcome.at("crane").at("joints");
  ASSERT_EQ(joints.size(), 7u);
  const std::vector<std::string> order = {"slew", "boom", "arm", "telescope", "rotator", "sway_pitch", "sway_roll"};
  const json crane = readJson(config_.crane_file);
  for (int i = 0; i < 7; ++i) {
    const json& j = joints[i];
    EXPECT_EQ(j.at("name"), order[i]) << "joint " << i;
    EXPECT_EQ(j.at("actuated").get<bool>(), i < 5) << order[i];
    EXPECT_EQ(j.at("unit"), i == 3 ? "m" : "rad") << order[i];
    const json& file = crane.at("joints").at(order[i]);
    EXPECT_DOUBLE_EQ(j.at("min").get<double>(), file.at("min").get<double>()) << order[i];
    EXPECT_DOUBLE_EQ(j.at("max").get<double>(), file.at("max").get<double>()) << order[i];
    if (i < 5) {
      EXPECT_DOUBLE_EQ(j.at("max_velocity").get<double>(), file.at("max_velocity").get<double>()) << order[i];
    }
  }

  // Sync on one status, then count what arrives in 2 s.
  ASSERT_TRUE(viewer->next("status", 2.0).has_value());
  const std::size_t before = viewer->countOf("status");
  viewer->pump(2.0);
  const std::size_t in_window = viewer->countOf("status") - before;
  EXPECT_GE(in_window, 17u);
  EXPECT_LE(in_window, 23u);

  const std::vector<json> all = viewer->allOf("status");
  for (std::size_t k = 1; k < all.size(); ++k) {
    EXPECT_GT(all[k].at("seq").get<std::uint64_t>(), all[k - 1].at("seq").get<std::uint64_t>()) << "frame " << k;
    EXPECT_GT(all[k].at("time").get<double>(), all[k - 1].at("time").get<double>()) << "frame " << k;
  }
  EXPECT_EQ(all.back().at("q").size(), 7u);
  EXPECT_EQ(all.back().at("qd").size(), 7u);
  EXPECT_EQ(all.back().at("clearance").size(), 3u);
  // The sim starts at server.json's start_ee [5.5, 0, 2, 0], hanging at rest.
  EXPECT_LT(distanceToGoal(all.back(), 5.5, 0.0, 2.0), 0.05) << all.back().at("gripper").dump();
}

// ---- 2. hello ------------------------------------------------------------------------------

TEST_F(Api, SilentConnectionGetsHelloTimeoutAfterTheConfiguredTimeAndIsClosed) {
  start();
  WsTestClient c;
  ASSERT_TRUE(c.connect(kHost, port()).ok);
  const Clock::time_point t0 = Clock::now();
  const std::optional<json> e = c.next("error", config_.hello_timeout_s + 2.0);
  const double waited = secondsSince(t0);
  ASSERT_TRUE(e.has_value()) << "no error within hello_timeout_s + 2 s";
  EXPECT_EQ(e->at("code"), "hello_timeout");
  // Not before the configured timeout (server.json: 2 s), not much after it.
  EXPECT_GE(waited, 0.9 * config_.hello_timeout_s);
  EXPECT_LE(waited, config_.hello_timeout_s + 1.0);
  EXPECT_TRUE(c.waitClosed(2.0).has_value()) << "still open after the hello_timeout error";
  EXPECT_EQ(c.countOf("welcome"), 0u);
}

TEST_F(Api, WrongTokenGetsBadTokenAndIsClosed) {
  start();
  {
    WsTestClient c;
    ASSERT_TRUE(c.connect(kHost, port()).ok);
    c.send(msg::hello("operator", "not-the-token-0123456789"));
    const std::optional<json> e = c.next("error", 3.0);
    ASSERT_TRUE(e.has_value());
    EXPECT_EQ(e->at("code"), "bad_token");
    EXPECT_TRUE(c.waitClosed(2.0).has_value());
    EXPECT_EQ(c.countOf("welcome"), 0u);
    EXPECT_EQ(c.countOf("status"), 0u);
  }
  {
    // The viewer's token does not open the operator role.
    WsTestClient c;
    ASSERT_TRUE(c.connect(kHost, port()).ok);
    c.send(msg::hello("operator", viewerToken()));
    const std::optional<json> e = c.next("error", 3.0);
    ASSERT_TRUE(e.has_value());
    EXPECT_EQ(e->at("code"), "bad_token");
    EXPECT_TRUE(c.waitClosed(2.0).has_value());
    EXPECT_EQ(c.countOf("welcome"), 0u);
  }
}

TEST_F(Api, HashedTokensOpenTheirRoleOnlyAndTheConfigurationHoldsNoneInClearText) {
  // As `craneassist token add` leaves a real crane's file: every token stored as a salted
  // hash. The holder's token opens its role; the other role's, a near miss, and the hash
  // itself (what someone who read the file would try) open nothing.
  const std::string op_token = server::newToken(), viewer_token = server::newToken();
  server::StoredToken op_hash = server::hashedToken(op_token, "cab tablet");
  start([&](ServerConfig& c) {
    c.operator_tokens = {op_hash};
    c.viewer_tokens = {server::hashedToken(viewer_token, "office")};
  });
  EXPECT_EQ(server::plainTokenCount(config_.operator_tokens) + server::plainTokenCount(config_.viewer_tokens), 0u);
  auto hello = [&](const std::string& role, const std::string& token) {
    WsTestClient c;
    EXPECT_TRUE(c.connect(kHost, port()).ok);
    c.send(msg::hello(role, token));
    const std::optional<json> reply = c.waitFor(
        [](const json& m) { return m.at("type") == "welcome" || m.at("type") == "error"; }, 3.0);
    return reply ? reply->at("type").get<std::string>() + (reply->contains("code") ? ":" + reply->at("code").get<std::string>() : "")
                 : std::string("nothing");
  };
  EXPECT_EQ(hello("operator", op_token), "welcome");
  EXPECT_EQ(hello("viewer", viewer_token), "welcome");
  EXPECT_EQ(hello("operator", viewer_token), "error:bad_token");
  EXPECT_EQ(hello("viewer", op_token), "error:bad_token");
  std::string near_miss = op_token;
  near_miss.back() = near_miss.back() == 'A' ? 'B' : 'A';
  EXPECT_EQ(hello("operator", near_miss), "error:bad_token");
  EXPECT_EQ(hello("operator", server::storedTokenJson(op_hash).at("sha256").get<std::string>()), "error:bad_token");
}

TEST_F(Api, OverTlsTheRolesWorkAsOverPlainTcpAndPlainTextGetsNothing) {
  // HTTPS and WSS with the certificate deploy/make-cert.sh makes: a viewer is welcomed and
  // gets status, the operator's goal is acked and the crane moves; /health answers over
  // HTTPS only. A plain WebSocket or a client that does not trust the certificate gets no
  // upgrade, and their failed handshakes are counted.
  start(useTls);
  connect_.tls_ca = testCertificate().certificate;
  json welcome;
  auto viewer = join("viewer", &welcome);
  ASSERT_TRUE(viewer->isOpen());
  EXPECT_EQ(welcome.at("role"), "viewer");
  ASSERT_TRUE(viewer->next("status", 2.0).has_value()) << "no status over TLS";
  auto op = join("operator");
  ASSERT_TRUE(op->isOpen());
  waitForMap(*op);
  op->send(msg::goal("tls1", 4.0, 2.5, 1.5, 0.0));
  const std::optional<json> ack = op->ack("tls1", 3.0);
  ASSERT_TRUE(ack.has_value());
  EXPECT_TRUE(ack->at("ok").get<bool>()) << ack->dump();
  EXPECT_TRUE(readStatusesUntil(*op, [](const json& s) { return s.at("state") == "moving"; }, 10.0).matched);
  op->send(msg::stop("tls2"));
  EXPECT_TRUE(op->ack("tls2", 3.0).has_value());

  WsTestClient plain;
  const ConnectResult p = plain.connect(kHost, port());
  EXPECT_FALSE(p.ok) << "a plain WebSocket was upgraded on the TLS port";
  ConnectOptions untrusting;
  untrusting.tls_ca = kRoot + "/tests/data/untrusted_ca.pem";
  WsTestClient stranger;
  const ConnectResult u = stranger.connect(kHost, port(), untrusting);
  EXPECT_FALSE(u.ok) << "a certificate nobody signed for this client was accepted";
  EXPECT_NE(u.error.find("TLS handshake"), std::string::npos) << u.error;
  // The service went on serving both sessions throughout.
  EXPECT_TRUE(viewer->next("status", 2.0).has_value());
  EXPECT_TRUE(op->isOpen());
  // The counters reach the stats with the next control cycle.
  const Clock::time_point t0 = Clock::now();
  while (service_->network().tls_failures < 2 && secondsSince(t0) < 2.0) viewer->pump(0.05);
  EXPECT_GE(service_->network().tls_failures, 2u);
}

TEST_F(Api, CommandBeforeHelloGetsHelloRequiredAndIsClosed) {
  start();
  WsTestClient c;
  ASSERT_TRUE(c.connect(kHost, port()).ok);
  c.send(msg::goal("g1", kGoalX, kGoalY, kGoalZ, 0));
  const std::optional<json> e = c.next("error", 3.0);
  ASSERT_TRUE(e.has_value());
  EXPECT_EQ(e->at("code"), "hello_required");
  EXPECT_TRUE(c.waitClosed(2.0).has_value());
  EXPECT_EQ(c.countOf("ack"), 0u) << "a goal before hello must not be acked";
}

TEST_F(Api, HelloWithAnotherProtocolVersionGetsUnsupportedProtocolAndIsClosed) {
  start();
  WsTestClient c;
  ASSERT_TRUE(c.connect(kHost, port()).ok);
  json hello = msg::hello("viewer", viewerToken());
  hello["protocol"] = 2;
  c.send(hello);
  const std::optional<json> e = c.next("error", 3.0);
  ASSERT_TRUE(e.has_value());
  EXPECT_EQ(e->at("code"), "unsupported_protocol");
  EXPECT_TRUE(c.waitClosed(2.0).has_value());
  EXPECT_EQ(c.countOf("welcome"), 0u);
}

// ---- 3. viewers are read-only ------------------------------------------------------------

TEST_F(Api, ViewerGoalIsForbiddenAndTheConnectionStays) {
  start();
  auto viewer = join("viewer");
  ASSERT_TRUE(viewer->send(msg::goal("v1", kGoalX, kGoalY, kGoalZ, 0)));
  const std::optional<json> a = viewer->ack("v1", 3.0);
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(a->at("ok"), false);
  EXPECT_EQ(a->at("error").at("code"), "forbidden");

  // Still connected, still streaming, and the crane took no goal.
  const std::size_t before = viewer->countOf("status");
  viewer->pump(1.0);
  EXPECT_FALSE(viewer->closed().has_value()) << viewer->closed()->reason;
  EXPECT_GE(viewer->countOf("status") - before, 8u);
  const std::vector<json> all = viewer->allOf("status");
  EXPECT_TRUE(all.back().at("goal").is_null()) << all.back().at("goal").dump();
  EXPECT_EQ(all.back().at("state"), "idle");
}

// ---- 6. command authority ---------------------------------------------------------------

TEST_F(Api, SecondOperatorIsToldWhoHoldsAuthorityAndItsGoalIsRefused) {
  start();
  json first_welcome, second_welcome;
  auto first = join("operator", &first_welcome);
  ASSERT_EQ(first_welcome.at("authority"), true);
  const std::string holder = first_welcome.at("session").get<std::string>();

  auto second = join("operator", &second_welcome);
  EXPECT_EQ(second_welcome.at("authority"), false);
  const std::string named = second_welcome.at("authority_holder").get<std::string>();
  EXPECT_NE(named.find(holder), std::string::npos) << "authority_holder '" << named << "' does not name " << holder;
  EXPECT_NE(second_welcome.at("session"), first_welcome.at("session"));

  first->pump(0.2);  // the holder's heartbeats keep its lease
  ASSERT_TRUE(second->send(msg::goal("g2", kGoalX, kGoalY, kGoalZ, 0)));
  const std::optional<json> a = second->ack("g2", 3.0);
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(a->at("ok"), false);
  EXPECT_EQ(a->at("error").at("code"), "authority_held");
  const std::string message = a->at("error").at("message").get<std::string>();
  EXPECT_NE(message.find(holder), std::string::npos) << "'" << message << "' does not name " << holder;

  // The holder still commands.
  ASSERT_NO_FATAL_FAILURE(waitForMap(*first));
  ASSERT_TRUE(first->send(msg::goal("g1", kGoalX, kGoalY, kGoalZ, 0)));
  const std::optional<json> b = first->ack("g1", 3.0);
  ASSERT_TRUE(b.has_value());
  EXPECT_EQ(b->at("ok"), true) << b->dump();
}

// ---- 8. malformed input -----------------------------------------------------------------------

TEST_F(Api, MalformedInputIsRefusedAndNeverDisturbsOtherClients) {
  start();
  BackgroundViewer watcher(kHost, port(), viewerToken());
  ASSERT_TRUE(watcher.started()) << watcher.failure();
  const Clock::time_point watching = Clock::now();

  auto bad = join("viewer");
  // Not JSON: error bad_json, and the connection stays.
  ASSERT_TRUE(bad->send("{\"type\": \"goal\", "));
  std::optional<json> r = bad->nextRefusal("bad_json", 2.0);
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->at("type"), "error");
  // A readable id with a wrong type inside: a failed ack naming the field.
  ASSERT_TRUE(bad->send(R"({"type":"goal","id":"b1","pose":{"x":"far","y":0,"z":1,"yaw":0}})"));
  r = bad->ack("b1", 2.0);
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->at("ok"), false);
  EXPECT_EQ(r->at("error").at("code"), "bad_message");
  EXPECT_NE(r->at("error").at("message").get<std::string>().find("pose.x"), std::string::npos) << r->dump();
  // No id: an error frame.
  ASSERT_TRUE(bad->send(R"({"type":"goal","pose":5})"));
  r = bad->nextRefusal("bad_message", 2.0);
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->at("type"), "error");
  ASSERT_TRUE(bad->send(R"([1,2,3])"));
  r = bad->nextRefusal("bad_message", 2.0);
  ASSERT_TRUE(r.has_value()) << "a JSON array";
  ASSERT_TRUE(bad->send(R"({"type":5})"));
  r = bad->nextRefusal("bad_message", 2.0);
  ASSERT_TRUE(r.has_value()) << "a numeric type";
  // Unknown types, without and with an id.
  ASSERT_TRUE(bad->send(R"({"type":"dance"})"));
  r = bad->nextRefusal("unknown_type", 2.0);
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->at("type"), "error");
  ASSERT_TRUE(bad->send(R"({"type":"dance","id":"d1"})"));
  r = bad->nextRefusal("unknown_type", 2.0);
  ASSERT_TRUE(r.has_value());
  if (r->at("type") == "ack") {
    EXPECT_EQ(r->at("id"), "d1");
  }
  // After all that, the connection is open and still streaming.
  const std::size_t before = bad->countOf("status");
  bad->pump(0.5);
  EXPECT_FALSE(bad->closed().has_value()) << bad->closed()->reason;
  EXPECT_GE(bad->countOf("status") - before, 3u);

  // A 1 MiB text frame (limit: server.json's message_bytes, 64 KiB): closed.
  {
    auto big = join("viewer");
    big->queue(std::string(1 << 20, 'x'));
    const std::optional<CloseInfo> closed = big->waitClosed(5.0);
    ASSERT_TRUE(closed.has_value()) << "a 1 MiB frame did not close the connection";
    std::cout << "[ info ] 1 MiB frame: closed with code " << closed->code << " (" << closed->reason << ")\n";
    if (closed->code != 0) {
      EXPECT_EQ(closed->code, 1009) << closed->reason;  // RFC 6455: message too big
    }
  }
  // Binary garbage: refused with an error, or closed.
  {
    auto bin = join("viewer");
    std::string garbage(512, '\0');
    for (std::size_t i = 0; i < garbage.size(); ++i) garbage[i] = static_cast<char>((i * 131 + 7) & 0xff);
    bin->sendBinary(garbage);
    const std::optional<json> e = bin->waitFor([](const json& j) { return j.at("type") == "error"; }, 2.0);
    EXPECT_TRUE(e.has_value() || bin->closed().has_value()) << "binary garbage neither refused nor closed";
    std::cout << "[ info ] binary garbage: " << (e ? e->dump() : std::string("no error frame"))
              << (bin->closed() ? ", closed" : ", open") << "\n";
  }
  // Binary before hello: not a hello, so closed.
  {
    WsTestClient raw;
    ASSERT_TRUE(raw.connect(kHost, port()).ok);
    raw.sendBinary(std::string("\x01\x02\x03\x04", 4));
    EXPECT_TRUE(raw.waitClosed(3.0).has_value());
    EXPECT_EQ(raw.countOf("welcome"), 0u);
  }

  // The watcher saw status at 10 Hz throughout (4 s at least, so that +-15 % is more
  // than a frame or two), and new clients still get in.
  bad->pump(std::max(0.5, 4.0 - secondsSince(watching)));
  watcher.stop();
  EXPECT_LE(watcher.longestStatusGap(), 0.5);
  EXPECT_NEAR(watcher.statusRate(), config_.status_hz, 0.15 * config_.status_hz);
  EXPECT_FALSE(watcher.client().closed().has_value());
  auto late = join("viewer");
  EXPECT_TRUE(late->next("status", 1.0).has_value());
}

// ---- 12. Origin ------------------------------------------------------------------------------------

TEST_F(Api, HandshakeFromAForeignOriginIsRefusedWith403) {
  // The service's own origin is derived from bind_address and the port actually bound
  // (here a free one), so a page it serves on any --port may connect; another port's is
  // foreign.
  start();
  const std::string own = "http://127.0.0.1:" + std::to_string(port());
  const std::string other_port = "http://127.0.0.1:" + std::to_string(port() == 8080 ? 8081 : 8080);
  for (const std::string& foreign : {std::string("http://evil.example"), other_port}) {
    WsTestClient c;
    const ConnectResult r = c.connect(kHost, port(), "/ws", foreign);
    EXPECT_FALSE(r.ok) << foreign;
    EXPECT_EQ(r.http_status, 403) << foreign << ": " << r.error;
  }
  for (const std::string& origin : {own, "http://localhost:" + std::to_string(port())}) {
    WsTestClient c;
    const ConnectResult r = c.connect(kHost, port(), "/ws", origin);
    ASSERT_TRUE(r.ok) << origin << ": " << r.error;
    c.send(msg::hello("viewer", viewerToken()));
    EXPECT_TRUE(c.next("welcome", 3.0).has_value()) << origin;
  }
  {
    WsTestClient c;  // no Origin: a non-browser client
    const ConnectResult r = c.connect(kHost, port(), "/ws");
    ASSERT_TRUE(r.ok) << r.error;
    c.send(msg::hello("viewer", viewerToken()));
    EXPECT_TRUE(c.next("welcome", 3.0).has_value());
  }
}

// ---- 13. rate limit ---------------------------------------------------------------------------------

TEST_F(Api, CommandBurstBeyondTheBucketIsRateLimitedAndEveryCommandIsAckedOnce) {
  start();
  auto op = join("operator");
  constexpr int kBurst = 50;
  // (ids built by append: GCC 12 gives a false -Wrestrict for "r" + std::to_string(i))
  const auto burstId = [](int i) {
    std::string id = "r";
    id += std::to_string(i);
    return id;
  };
  // claim: a command like any other (stop is exempt from every limit, see security_test).
  for (int i = 0; i < kBurst; ++i) op->queue(msg::claim(burstId(i)).dump());
  op->waitFor([&](const json&) { return op->countOf("ack") >= static_cast<std::size_t>(kBurst); }, 5.0);
  op->pump(0.5);  // anything extra would arrive now

  std::map<std::string, int> acks;
  int ok = 0, limited = 0;
  for (const json& a : op->allOf("ack")) {
    ++acks[a.at("id").get<std::string>()];
    if (a.at("ok") == true) {
      ++ok;
    } else {
      EXPECT_EQ(a.at("error").at("code"), "rate_limited") << a.dump();
      if (a.at("error").at("code") == "rate_limited") ++limited;
    }
  }
  for (int i = 0; i < kBurst; ++i) EXPECT_EQ(acks[burstId(i)], 1) << "acks of r" << i;
  EXPECT_EQ(acks.size(), static_cast<std::size_t>(kBurst));
  // server.json: a bucket of command_burst (20) refilled at commands_per_s (10/s); the
  // burst is written within milliseconds, so about the bucket passes.
  EXPECT_GE(ok, static_cast<int>(config_.command_burst));
  EXPECT_LE(ok, static_cast<int>(config_.command_burst) + 3);
  EXPECT_EQ(ok + limited, kBurst);
  EXPECT_FALSE(op->closed().has_value());
}

// ---- 14. slow client ------------------------------------------------------------------------------

TEST_F(Api, ClientThatNeverReadsIsClosedWhileMemoryAndOtherClientsStayFine) {
  // Status and previews are latest-only, so a client that does not read is found by its
  // write that waits: closed once the socket buffers are full and one write has waited
  // write_stall_s (5 s shipped).
  start();
  const double hz = config_.max_stream_hz;
  const json everything = {{"status", {{"rate_hz", hz}}},
                           {"horizon", {{"rate_hz", hz}}},
                           {"reference", {{"rate_hz", hz}}},
                           {"map", {{"rate_hz", hz}, {"radius", 12}}},
                           {"edf_slice", {{"rate_hz", hz}, {"z", 1.0}}}};
  // A reading viewer subscribed to everything, and the operator driving, so that every
  // stream has something to send; memory is measured from once all of that runs.
  BackgroundViewer watcher(kHost, port(), viewerToken(), msg::subscribe("all", everything));
  ASSERT_TRUE(watcher.started()) << watcher.failure();
  auto op = join("operator");
  ASSERT_NO_FATAL_FAILURE(driveTo(*op, "g1", kGoalX, kGoalY, kGoalZ));
  op->pump(2.0);
  const double rss0 = vmRssMiB();

  // Handshake, hello and the same subscription, then it never reads again (its
  // io_context is never run), with a 4 KiB receive window.
  WsTestClient slow;
  ConnectOptions o;
  o.receive_buffer_bytes = 4096;
  ASSERT_TRUE(slow.connect(kHost, port(), o).ok);
  ASSERT_TRUE(slow.send(msg::hello("viewer", viewerToken())));
  ASSERT_TRUE(slow.send(msg::subscribe("all", everything)));

  const Clock::time_point t0 = Clock::now();
  double rss_max = rss0;
  double closed_after = -1;
  std::ostringstream rss_track;
  while (secondsSince(t0) < 20.0) {
    op->pump(0.25);
    const double rss = vmRssMiB();
    rss_max = std::max(rss_max, rss);
    rss_track << " " << static_cast<int>(rss);
    if (closed_after < 0 && service_->network().closed_slow >= 1) closed_after = secondsSince(t0);
    if (closed_after >= 0 && secondsSince(t0) >= 10.0) break;
  }
  watcher.stop();
  std::cout << "[ info ] slow client closed after " << closed_after << " s; VmRSS " << rss0 << " -> max " << rss_max
            << " MiB; every 0.25 s:" << rss_track.str() << "\n";
  EXPECT_GE(closed_after, 0.0) << "the slow client was not closed in 20 s";
  EXPECT_LT(rss_max - rss0, 50.0);
  EXPECT_LE(watcher.longestStatusGap(), 0.5);
  EXPECT_FALSE(watcher.client().closed().has_value()) << "the reading viewer was closed too";
  EXPECT_NEAR(watcher.statusRate(), config_.status_hz, 0.15 * config_.status_hz);
  auto late = join("viewer");
  EXPECT_TRUE(late->next("status", 1.0).has_value());
}

}  // namespace
}  // namespace craneassist::tests
