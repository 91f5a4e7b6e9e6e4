// TLS, per-crane passwords and the ACL of deploy/mosquitto/acl against a real mosquitto:
// a CA, the broker's and a crane's certificates made with openssl in the test's folder,
// the password file with mosquitto_passwd.
#include <gtest/gtest.h>

#include <fstream>

#include "fleet/mqtt_publisher.hpp"
#include "fleet/local/broker.hpp"
#include "fleet/test/test_support.hpp"

namespace craneassist::fleet::test {
namespace {

#define SKIP_WITHOUT_TOOLS()                                                                      \
  if (!mosquittoInstalled() || shell("command -v openssl mosquitto_passwd >/dev/null") != 0)      \
  GTEST_SKIP() << "mosquitto, mosquitto_passwd or openssl is missing"

// The CA, the broker's certificate (for 127.0.0.1), crane c1's client certificate, the
// password file (c1, c2, fleet) and the shipped ACL.
struct Credentials {
  explicit Credentials(const TempDir& dir) : d(dir.path()) {
    const std::string cd = "cd '" + d + "' && ";
    const std::string ec = "-newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes";
    std::ofstream(d + "/broker.ext") << "subjectAltName=IP:127.0.0.1,DNS:localhost\n";
    ok = shell(cd + "openssl req -x509 " + ec + " -keyout ca.key -out ca.pem -days 2 -subj /CN=fleet-test-ca 2>/dev/null") == 0 &&
         shell(cd + "openssl req " + ec + " -keyout broker.key -out broker.csr -subj /CN=127.0.0.1 2>/dev/null") == 0 &&
         shell(cd + "openssl x509 -req -in broker.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out broker.pem -days 2 "
                    "-extfile broker.ext 2>/dev/null") == 0 &&
         shell(cd + "openssl req " + ec + " -keyout c1.key -out c1.csr -subj /CN=c1 2>/dev/null") == 0 &&
         shell(cd + "openssl x509 -req -in c1.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out c1.pem -days 2 2>/dev/null") == 0 &&
         shell(cd + "mosquitto_passwd -c -b passwd c1 pw-c1 && mosquitto_passwd -b passwd c2 pw-c2 && "
                    "mosquitto_passwd -b passwd fleet pw-fleet") == 0 &&
         shell(cd + "cp '" CRANEASSIST_SOURCE_DIR "/deploy/mosquitto/acl' acl && chmod 600 passwd acl *.key") == 0;
    std::ofstream(d + "/c1.password") << "pw-c1\n";
    std::ofstream(d + "/c2.password") << "pw-c2\n";
    std::ofstream(d + "/wrong.password") << "not-the-password\n";
  }
  std::string listener() const {
    return "listener {port} 127.0.0.1\ncafile " + d + "/ca.pem\ncertfile " + d + "/broker.pem\nkeyfile " + d +
           "/broker.key\ntls_version tlsv1.2\nrequire_certificate false\nallow_anonymous false\npassword_file " + d +
           "/passwd\nacl_file " + d + "/acl\n";
  }
  FleetConfig crane(int port, const std::string& id, const std::string& password_file) const {
    FleetConfig c = craneConfig(port, id);
    c.password_file = d + "/" + password_file;
    c.tls.enabled = true;
    c.tls.ca_file = d + "/ca.pem";
    return c;
  }
  SubscriberOptions fleetPage(int port) const {
    return {.port = port, .username = "fleet", .password = "pw-fleet", .ca_file = d + "/ca.pem", .topics = {"craneassist/#"}};
  }
  std::string d;
  bool ok = false;
};

TEST(MqttSecurity, ACraneWithItsPasswordOverTlsReachesTheFleetUser) {
  SKIP_WITHOUT_TOOLS();
  TempDir dir;
  Credentials cred(dir);
  ASSERT_TRUE(cred.ok);
  Broker broker(dir.path(), 0, cred.listener());
  ASSERT_TRUE(broker.start()) << broker.log();
  Subscriber page(cred.fleetPage(broker.port()));
  ASSERT_TRUE(page.waitConnected(5)) << broker.log();
  FleetConfig config = cred.crane(broker.port(), "c1", "c1.password");
  config.tls.cert_file = dir.file("c1.pem");  // a client certificate too (the broker does not require one)
  config.tls.key_file = dir.file("c1.key");
  MqttPublisher pub(config, testIdentity());
  pub.start();
  ASSERT_TRUE(eventually([&] { return pub.stats().connected; }, 5)) << broker.log();
  for (std::uint64_t seq = 1; seq <= 5; ++seq) pub.event(eventPayload("c1", seq));
  pub.status(R"({"crane_id":"c1","seq":1})");
  ASSERT_TRUE(page.waitUntil([](const auto& all) { return seqsOn(all, "craneassist/c1/events").size() >= 5; }, 5));
  EXPECT_EQ(seqsOn(page.messages(), "craneassist/c1/events"), range(1, 5));
  EXPECT_TRUE(onlineIs(page.messages(), "c1", true));
  EXPECT_TRUE(page.waitUntil([](const auto& all) { return seqsOn(all, "craneassist/c1/status").size() == 1; }, 5));
}

TEST(MqttSecurity, AWrongPasswordIsRefusedAndPlainMqttIsNotAnswered) {
  SKIP_WITHOUT_TOOLS();
  TempDir dir;
  Credentials cred(dir);
  ASSERT_TRUE(cred.ok);
  Broker broker(dir.path(), 0, cred.listener());
  ASSERT_TRUE(broker.start()) << broker.log();
  MqttPublisher wrong(cred.crane(broker.port(), "c1", "wrong.password"), testIdentity());
  FleetConfig plain = cred.crane(broker.port(), "c2", "c2.password");
  plain.tls.enabled = false;
  MqttPublisher clear(plain, testIdentity());
  wrong.start();
  clear.start();
  std::this_thread::sleep_for(std::chrono::seconds(3));  // several attempts each
  EXPECT_EQ(wrong.stats().connects, 0u);
  EXPECT_EQ(clear.stats().connects, 0u);
  EXPECT_NE(broker.log().find("not authorised"), std::string::npos) << broker.log();
}

TEST(MqttSecurity, TheAclKeepsACraneOffAnotherCranesTopics) {
  SKIP_WITHOUT_TOOLS();
  TempDir dir;
  Credentials cred(dir);
  ASSERT_TRUE(cred.ok);
  Broker broker(dir.path(), 0, cred.listener());
  ASSERT_TRUE(broker.start()) << broker.log();
  Subscriber page(cred.fleetPage(broker.port()));
  ASSERT_TRUE(page.waitConnected(5));
  // c2 logs in with its own password but writes as crane c1; the real c2 beside it.
  FleetConfig impostor = cred.crane(broker.port(), "c1", "c2.password");
  impostor.username = "c2";
  MqttPublisher fake(impostor, testIdentity());
  MqttPublisher real(cred.crane(broker.port(), "c2", "c2.password"), testIdentity());
  fake.start();
  real.start();
  ASSERT_TRUE(eventually([&] { return fake.stats().connected && real.stats().connected; }, 5));
  for (std::uint64_t seq = 1; seq <= 5; ++seq) {
    fake.event(eventPayload("c1", seq));
    real.event(eventPayload("c2", seq));
  }
  // Both are acknowledged (MQTT 3.1.1 has no refusal for a publish); only c2's own arrive.
  ASSERT_TRUE(eventually([&] { return fake.stats().events_held == 0 && real.stats().events_held == 0; }, 5));
  ASSERT_TRUE(page.waitUntil([](const auto& all) { return seqsOn(all, "craneassist/c2/events").size() >= 5; }, 5));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(seqsOn(page.messages(), "craneassist/c2/events"), range(1, 5));
  EXPECT_TRUE(page.on("craneassist/c1/events").empty());
  EXPECT_TRUE(page.on("craneassist/c1/online").empty());
  EXPECT_TRUE(onlineIs(page.messages(), "c2", true));
}

// The shipped example (deploy/mosquitto/mosquitto.conf with passwd.example and acl), its
// folders moved into the test's: crane-01 with its example password over TLS on the
// MQTT listener reaches the fleet user, and the WebSocket listener accepts connections.
TEST(MqttSecurity, TheShippedExampleConfigurationServesACraneOverTls) {
  SKIP_WITHOUT_TOOLS();
  TempDir dir;
  Credentials cred(dir);
  ASSERT_TRUE(cred.ok);
  const std::string d = dir.path();
  ASSERT_EQ(shell("cp '" CRANEASSIST_SOURCE_DIR "/deploy/mosquitto/passwd.example' '" + d + "/passwd' && chmod 600 '" + d + "/passwd'"), 0);
  std::ifstream in(CRANEASSIST_SOURCE_DIR "/deploy/mosquitto/mosquitto.conf");
  ASSERT_TRUE(in) << "deploy/mosquitto/mosquitto.conf missing";
  const int ws_port = freePort();
  std::string listeners, line;
  const auto replaceAll = [](std::string s, const std::string& from, const std::string& to) {
    for (std::size_t at = s.find(from); at != std::string::npos; at = s.find(from, at + to.size())) s.replace(at, from.size(), to);
    return s;
  };
  while (std::getline(in, line)) {
    // What the test's broker sets itself (its persistence and log into the test's folder).
    if (line.rfind("per_listener_settings", 0) == 0 || line.rfind("persistence", 0) == 0 || line.rfind("autosave", 0) == 0) continue;
    line = replaceAll(line, "/etc/mosquitto/craneassist", d);
    if (line == "listener 8883") line = "listener {port} 127.0.0.1";
    if (line == "listener 8884") line = "listener " + std::to_string(ws_port) + " 127.0.0.1";
    listeners += line + "\n";
  }
  ASSERT_NE(listeners.find("{port}"), std::string::npos) << "no listener 8883 in the example";
  ASSERT_NE(listeners.find("protocol websockets"), std::string::npos);
  Broker broker(d, 0, listeners);
  ASSERT_TRUE(broker.start()) << broker.log();
  const std::string probe = "bash -c '</dev/tcp/127.0.0.1/" + std::to_string(ws_port) + "' 2>/dev/null";
  EXPECT_TRUE(eventually([&] { return shell(probe) == 0; }, 5)) << "the WebSocket listener\n" << broker.log();
  std::ofstream(d + "/crane-01.password") << "change-me-crane-01\n";
  Subscriber page({.port = broker.port(), .username = "fleet", .password = "change-me-fleet", .ca_file = d + "/ca.pem",
                   .topics = {"craneassist/#"}});
  ASSERT_TRUE(page.waitConnected(5)) << broker.log();
  MqttPublisher pub(cred.crane(broker.port(), "crane-01", "crane-01.password"), testIdentity());
  pub.start();
  ASSERT_TRUE(eventually([&] { return pub.stats().connected; }, 5)) << broker.log();
  pub.event(eventPayload("crane-01", 1));
  ASSERT_TRUE(page.waitUntil([](const auto& all) { return seqsOn(all, "craneassist/crane-01/events").size() == 1; }, 5));
  EXPECT_TRUE(onlineIs(page.messages(), "crane-01", true));
}

}  // namespace
}  // namespace craneassist::fleet::test
