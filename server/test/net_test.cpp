// The network's pure rules: what HTTP may serve (StaticFiles), who may hold a connection
// (Admission), the token bucket. No sockets: the attacks themselves run in
// tests/security_*_test.cpp.
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "server/net/admission.hpp"
#include "server/net/static_files.hpp"
#include "server/net/token_bucket.hpp"

namespace craneassist::server::net {
namespace {

namespace fs = std::filesystem;

// A web root of its own: pages, an asset, a dot-file, a file of a type not served, links
// in and out, and a secret beside the root.
class WebRoot : public ::testing::Test {
 protected:
  void SetUp() override {
    base_ = fs::temp_directory_path() / ("craneassist_webroot_" + std::to_string(::getpid()));
    fs::remove_all(base_);
    root_ = base_ / "dist";
    fs::create_directories(root_ / "assets");
    write(root_ / "index.html", "<html>cab</html>");
    write(root_ / "dashboard.html", "<html>dashboard</html>");
    write(root_ / "fleet.html", "<html>fleet</html>");
    write(root_ / "assets" / "app.js", "console.log(1)");
    write(root_ / ".env", "SECRET=1");
    write(root_ / "notes.txt", "text");
    write(base_ / "server.json", "{\"tokens\":1}");
    fs::create_symlink(base_ / "server.json", root_ / "config.js");   // out of the root, with a served type
    fs::create_symlink(root_ / "assets" / "app.js", root_ / "alias.js");  // inside the root
    fs::create_directory_symlink(base_, root_ / "up");                 // a directory out of the root
  }
  void TearDown() override { fs::remove_all(base_); }
  static void write(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

  fs::path base_, root_;
};

TEST_F(WebRoot, PagesAndAssetsResolveToTheirFilesWithTheirTypes) {
  const StaticFiles files(root_.string());
  ASSERT_TRUE(files.available());
  const auto index = files.resolve("/");
  ASSERT_TRUE(index);
  EXPECT_EQ(index->file, fs::canonical(root_ / "index.html"));
  EXPECT_EQ(index->mime, "text/html; charset=utf-8");
  ASSERT_TRUE(files.resolve("/dashboard"));
  EXPECT_EQ(files.resolve("/dashboard")->file.filename(), "dashboard.html");
  EXPECT_EQ(files.resolve("/dashboard/")->file.filename(), "dashboard.html");
  ASSERT_TRUE(files.resolve("/fleet"));
  EXPECT_EQ(files.resolve("/fleet")->file.filename(), "fleet.html");
  EXPECT_EQ(files.resolve("/fleet/?broker=ws://h:9001")->file.filename(), "fleet.html");
  const auto js = files.resolve("/assets/app.js?v=3");
  ASSERT_TRUE(js);
  EXPECT_EQ(js->mime, "text/javascript; charset=utf-8");
  ASSERT_TRUE(files.resolve("/alias.js")) << "a link that stays inside the root is served";
}

TEST_F(WebRoot, EveryPathOutOfTheRootOrOffTheListIsNotFound) {
  const StaticFiles files(root_.string());
  const std::string secret = (base_ / "server.json").string();
  const std::vector<std::string> refused = {
      "//etc/passwd",                 // the absolute path that once escaped the root
      "/" + secret,                   // "//<dir>/server.json"
      "//" + secret,
      "/../server.json", "/assets/../index.html", "/./index.html",
      "/%2e%2e/server.json", "/%252e%252e/server.json", "/index.html%00.js",
      "/..\\server.json", "/assets\\app.js",
      std::string("/index.html\0.js", 15),
      "/.env", "/assets/.hidden.js",  // dot-files
      "/notes.txt",                   // a type the pages do not use
      "/config.js",                   // a link out of the root
      "/up/server.json",              // through a directory link out of the root
      "/assets/", "/assets", "/missing.js", "", "index.html", "/index.html/",
      "/ index.html", "/index.html\x7f",
  };
  for (const std::string& target : refused) EXPECT_FALSE(files.resolve(target)) << "served: '" << target << "'";
}

TEST(StaticFilesRoot, AMissingRootServesNothing) {
  EXPECT_FALSE(StaticFiles("").available());
  EXPECT_FALSE(StaticFiles("/no/such/dir").resolve("/"));
}

TEST(IsInside, ComparesWholeComponentsNotPrefixes) {
  EXPECT_TRUE(isInside("/a/b/c.js", "/a/b"));
  EXPECT_TRUE(isInside("/a/b/c.js", "/a/b/"));
  EXPECT_FALSE(isInside("/a/bc/d.js", "/a/b"));
  EXPECT_FALSE(isInside("/a/x.js", "/a/b"));
  EXPECT_TRUE(isInside("/a/b/../b/c", "/a/b"));
  EXPECT_FALSE(isInside("/a/b/../c", "/a/b"));
}

// ---- Admission ---------------------------------------------------------------------------

AdmissionLimits smallLimits() {
  AdmissionLimits l;
  l.max_http_connections = 4;
  l.max_http_per_address = 2;
  l.max_connections_per_address = 3;
  l.max_pending_hello = 3;
  l.max_pending_per_address = 2;
  l.max_sessions = 4;
  l.operator_reserved = 1;
  l.hello_backoff_s = 0.25;
  l.hello_backoff_max_s = 2.0;
  l.hello_failures_forget_s = 60;
  return l;
}

TEST(Admission, AnAddressPastItsHttpShareIsRefusedAndOthersAreNot) {
  Admission a(smallLimits());
  EXPECT_NE(a.admitHttp("10.0.0.1", nullptr), 0u);
  EXPECT_NE(a.admitHttp("10.0.0.1", nullptr), 0u);
  EXPECT_EQ(a.admitHttp("10.0.0.1", nullptr), 0u) << "max_http_per_address is 2";
  EXPECT_NE(a.admitHttp("10.0.0.2", nullptr), 0u);
  EXPECT_EQ(a.counts().http, 3u);
  EXPECT_EQ(a.counts().refused, 1u);
}

TEST(Admission, AtTheHttpCapTheOldestConnectionIsEvictedForTheNewcomer) {
  Admission a(smallLimits());
  std::vector<int> evicted;
  std::vector<Admission::Ticket> t;
  for (int i = 0; i < 4; ++i) {
    t.push_back(a.admitHttp("10.0.1." + std::to_string(i), [&evicted, i] { evicted.push_back(i); }));
  }
  const Admission::Ticket newcomer = a.admitHttp("10.0.9.9", [&evicted] { evicted.push_back(99); });
  ASSERT_NE(newcomer, 0u);
  ASSERT_EQ(evicted, std::vector<int>{0});
  EXPECT_EQ(a.counts().http, 4u);
  EXPECT_EQ(a.counts().evicted, 1u);
  a.leave(t[0]);  // the evicted connection's own leave() is a no-op
  EXPECT_EQ(a.counts().http, 4u);
}

TEST(Admission, PendingHellosArePerAddressCappedAndTheOldestEvictedAtTheGlobalCap) {
  Admission a(smallLimits());
  std::vector<std::string> evicted;
  const auto pending = [&](const std::string& address) {
    Admission::Ticket t = a.admitHttp(address, nullptr);
    EXPECT_NE(t, 0u);
    const Refusal r = a.upgrade(t, [&evicted, address] { evicted.push_back(address); });
    if (r != Refusal::kNone) a.leave(t);
    return std::make_pair(r, t);
  };
  EXPECT_EQ(pending("10.0.0.1").first, Refusal::kNone);
  EXPECT_EQ(pending("10.0.0.1").first, Refusal::kNone);
  EXPECT_EQ(pending("10.0.0.1").first, Refusal::kAddressBusy) << "max_pending_per_address is 2";
  EXPECT_EQ(pending("10.0.0.2").first, Refusal::kNone);
  EXPECT_TRUE(evicted.empty());
  const auto op = pending("10.0.0.3");  // the cap of 3 is full: the oldest pending goes
  EXPECT_EQ(op.first, Refusal::kNone);
  ASSERT_EQ(evicted.size(), 1u);
  EXPECT_EQ(evicted[0], "10.0.0.1");
  EXPECT_EQ(a.counts().pending, 3u);
  EXPECT_EQ(a.authenticate(op.second, true), Refusal::kNone);
  EXPECT_EQ(a.counts().pending, 2u);
  EXPECT_EQ(a.counts().operators, 1u);
}

TEST(Admission, ViewersNeverTakeTheOperatorsReservedSlots) {
  AdmissionLimits l = smallLimits();
  l.max_pending_hello = 100;
  l.max_pending_per_address = 100;
  l.max_http_per_address = 100;
  l.max_connections_per_address = 100;
  l.max_http_connections = 100;
  Admission a(l);
  const auto pending = [&] {
    Admission::Ticket t = a.admitHttp("10.0.0.1", nullptr);
    EXPECT_EQ(a.upgrade(t, nullptr), Refusal::kNone);
    return t;
  };
  for (int i = 0; i < 3; ++i) EXPECT_EQ(a.authenticate(pending(), false), Refusal::kNone) << "viewer " << i;
  EXPECT_EQ(a.authenticate(pending(), false), Refusal::kFull) << "max_sessions 4, one kept for operators";
  EXPECT_EQ(a.authenticate(pending(), true), Refusal::kNone);
  EXPECT_EQ(a.authenticate(pending(), true), Refusal::kFull) << "every slot taken";
  EXPECT_EQ(a.counts().viewers, 3u);
  EXPECT_EQ(a.counts().operators, 1u);
}

TEST(Admission, ConnectionsOfEveryKindCountAgainstTheAddressShare) {
  AdmissionLimits l = smallLimits();  // 3 per address
  l.max_http_per_address = 3;
  Admission a(l);
  Admission::Ticket w = a.admitHttp("10.0.0.1", nullptr);
  ASSERT_EQ(a.upgrade(w, nullptr), Refusal::kNone);
  ASSERT_EQ(a.authenticate(w, false), Refusal::kNone);
  EXPECT_NE(a.admitHttp("10.0.0.1", nullptr), 0u);
  EXPECT_NE(a.admitHttp("10.0.0.1", nullptr), 0u);
  EXPECT_EQ(a.admitHttp("10.0.0.1", nullptr), 0u);
  EXPECT_EQ(a.addressCount("10.0.0.1"), 3u);
  a.leave(w);
  EXPECT_EQ(a.addressCount("10.0.0.1"), 2u);
  EXPECT_NE(a.admitHttp("10.0.0.1", nullptr), 0u);
}

TEST(Admission, FailedHellosWaitTwiceAsLongEachTimeUpToTheMaximumAndAreForgotten) {
  Admission a(smallLimits());  // 0.25 s doubling up to 2 s, forgotten after 60 s
  const std::vector<double> expected = {0.25, 0.5, 1.0, 2.0, 2.0};
  for (std::size_t i = 0; i < expected.size(); ++i) {
    EXPECT_DOUBLE_EQ(a.helloFailed("10.0.0.1", 1.0 + i).delay_s, expected[i]) << "failure " << i + 1;
  }
  EXPECT_DOUBLE_EQ(a.helloDelay("10.0.0.2", 6.0), 0.0) << "another address is not delayed";
  EXPECT_DOUBLE_EQ(a.helloDelay("10.0.0.1", 6.0 + 61.0), 0.0);
  EXPECT_DOUBLE_EQ(a.helloFailed("10.0.0.1", 6.0 + 61.0).delay_s, 0.25) << "forgotten after a quiet minute";
}

TEST(Admission, WrongTokenLogLinesAreOnePerAddressAndTenSecondsWithTheCountOfTheRest) {
  Admission a(smallLimits());
  EXPECT_TRUE(a.helloFailed("10.0.0.1", 0.0).log);
  int logged = 0;
  for (int i = 1; i <= 99; ++i) logged += a.helloFailed("10.0.0.1", i * 0.05).log ? 1 : 0;
  EXPECT_EQ(logged, 0);
  const HelloFailure f = a.helloFailed("10.0.0.1", 10.5);
  EXPECT_TRUE(f.log);
  EXPECT_EQ(f.suppressed, 99u);
  EXPECT_TRUE(a.helloFailed("10.0.0.2", 10.6).log) << "another address has its own line";
}

TEST(TokenBucket, HoldsItsBurstAndRefillsAtItsRate) {
  TokenBucket b(10, 3);
  EXPECT_TRUE(b.take(0));
  EXPECT_TRUE(b.take(0));
  EXPECT_TRUE(b.take(0));
  EXPECT_FALSE(b.take(0));
  EXPECT_NEAR(b.waitFor(0), 0.1, 1e-12);
  EXPECT_NEAR(b.waitFor(0.05), 0.05, 1e-12);
  EXPECT_TRUE(b.take(0.1));
  EXPECT_FALSE(b.take(0.1));
  EXPECT_DOUBLE_EQ(b.waitFor(10), 0.0);
}

}  // namespace
}  // namespace craneassist::server::net
