#include "server/bench/bench_soak.hpp"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <sys/wait.h>
#include <unistd.h>

#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>
#include <filesystem>

#include <nlohmann/json.hpp>

#include "server/blackbox.hpp"

#include "perception/stopwatch.hpp"
#include "server/bench/soak_client.hpp"
#include "server/server_config.hpp"

namespace craneassist::bench {

namespace {

using Clock = std::chrono::steady_clock;
using Kind = SoakClient::Kind;

// ---- the service as a process ---------------------------------------------------------

int freeLoopbackPort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof a;
  if (fd < 0 || ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
    if (fd >= 0) ::close(fd);
    throw std::runtime_error(std::string("bench soak: no free loopback port: ") + std::strerror(errno));
  }
  ::close(fd);
  return ntohs(a.sin_port);
}

pid_t spawnService(const SoakOptions& o, int port, const std::string& log_path, const std::string& blackbox) {
  const std::string port_text = std::to_string(port);
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error(std::string("bench soak: fork failed: ") + std::strerror(errno));
  if (pid == 0) {
    const int log = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (log >= 0) {
      ::dup2(log, 1);
      ::dup2(log, 2);
    }
    ::execl(o.binary.c_str(), "craneassist", "serve", "--sim", "--config", o.config_file.c_str(), "--port",
            port_text.c_str(), "--blackbox", blackbox.c_str(), "--log-level", "warning", static_cast<char*>(nullptr));
    _exit(127);
  }
  return pid;
}

double rssMiBOf(pid_t pid) { return residentMiB("/proc/" + std::to_string(pid) + "/status"); }

// One TCP exchange from `source`: sends `bytes`, reads until the service closes or
// `timeout_s` passes. Returns what came back (empty: nothing).
std::string exchange(int port, const std::string& source, const std::string& bytes, double timeout_s) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return {};
  sockaddr_in from{};
  from.sin_family = AF_INET;
  ::inet_pton(AF_INET, source.c_str(), &from.sin_addr);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(static_cast<std::uint16_t>(port));
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  timeval tv{};
  tv.tv_sec = static_cast<long>(timeout_s);
  tv.tv_usec = static_cast<long>((timeout_s - static_cast<double>(tv.tv_sec)) * 1e6);
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  ::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
  std::string got;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&from), sizeof from) == 0 &&
      ::connect(fd, reinterpret_cast<sockaddr*>(&to), sizeof to) == 0) {
    (void)::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL);
    const auto deadline = Clock::now() + std::chrono::duration<double>(timeout_s);
    char buf[4096];
    while (Clock::now() < deadline) {
      const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
      if (n <= 0) break;
      got.append(buf, static_cast<std::size_t>(n));
    }
  }
  ::close(fd);
  return got;
}

// /health with a token: the service's own counters (null when it does not answer).
nlohmann::json health(int port, const std::string& token) {
  const std::string answer =
      exchange(port, "127.0.0.1", "GET /health HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer " + token +
                                      "\r\nConnection: close\r\n\r\n", 2.0);
  const auto body = answer.find("\r\n\r\n");
  if (body == std::string::npos) return nullptr;
  return nlohmann::json::parse(answer.substr(body + 4), nullptr, false);
}

// What a network scanner sends to an open port: paths it hopes for, other protocols,
// broken and endless requests.
std::vector<std::string> scannerProbes() {
  return {"GET / HTTP/1.1\r\nHost: crane\r\n\r\n",
          "GET /.env HTTP/1.1\r\nHost: crane\r\n\r\n",
          "GET /../../../etc/passwd HTTP/1.1\r\nHost: crane\r\n\r\n",
          "GET /%2e%2e/config/server.json HTTP/1.1\r\nHost: crane\r\n\r\n",
          "OPTIONS * HTTP/1.1\r\nHost: crane\r\n\r\n",
          "HEAD /health HTTP/1.0\r\n\r\n",
          "POST /ws HTTP/1.1\r\nHost: crane\r\nContent-Length: 100000000\r\n\r\nabc",
          "GET /ws HTTP/1.1\r\nHost: crane\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\r\n",
          "PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n",
          std::string("\x16\x03\x01\x00\xa5\x01\x00\x00\xa1\x03\x03", 11) + std::string(160, '\x42'),
          "SSH-2.0-OpenSSH_9.2\r\n",
          "GET / HTTP/1.1\r\nHost: crane\r\n",  // never ends
          std::string(512, '\xff'),
          "GET /" + std::string(9000, 'A') + " HTTP/1.1\r\nHost: crane\r\n\r\n"};
}

double slopePerHour(const std::vector<std::pair<double, double>>& samples) {  // (s, MiB)
  if (samples.size() < 3) return 0;
  double st = 0, sv = 0, stt = 0, stv = 0;
  for (const auto& [t, v] : samples) st += t, sv += v, stt += t * t, stv += t * v;
  const double n = static_cast<double>(samples.size());
  const double den = n * stt - st * st;
  return den > 0 ? (n * stv - st * sv) / den * 3600.0 : 0;
}

}  // namespace

Report benchSoak(const SoakOptions& o) {
  const server::ServerConfig config = server::loadServerConfig(o.config_file);
  const std::string viewer_token = server::firstPlainToken(config.viewer_tokens), operator_token = server::firstPlainToken(config.operator_tokens);
  const int port = freeLoopbackPort();
  const std::string log_path = "/tmp/craneassist_soak_" + std::to_string(::getpid()) + ".log";
  // The black box on, as on the crane, in a folder of the run's own.
  const std::string blackbox_dir = "/tmp/craneassist_soak_blackbox_" + std::to_string(::getpid());
  const pid_t pid = spawnService(o, port, log_path, blackbox_dir + "/blackbox.db");
  std::fprintf(stderr, "  the service: pid %d on port %d (its log: %s)\n", static_cast<int>(pid), port, log_path.c_str());

  nlohmann::json h0;
  for (int i = 0; i < 300 && !(h0.is_object() && h0.value("ok", false)); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    int status = 0;
    if (::waitpid(pid, &status, WNOHANG) == pid) throw std::runtime_error("bench soak: the service ended at start; see " + log_path);
    h0 = health(port, viewer_token);
  }
  if (!(h0.is_object() && h0.value("ok", false))) {
    ::kill(pid, SIGKILL);
    ::waitpid(pid, nullptr, 0);
    throw std::runtime_error("bench soak: the service did not answer /health within 30 s; see " + log_path);
  }

  boost::asio::io_context ioc(1), op_ioc(1);
  auto work = boost::asio::make_work_guard(ioc);
  auto op_work = boost::asio::make_work_guard(op_ioc);
  std::thread io([&] { ioc.run(); });
  std::thread op_io([&] { op_ioc.run(); });
  auto op = SoakClient::start(op_ioc, Kind::kOperator, port, "127.0.0.1", operator_token);
  std::vector<std::shared_ptr<SoakClient>> viewers, retired, slow, flooders(3);
  auto viewerAddress = [](int i) { return "127.0.1." + std::to_string(i % 250 + 1); };
  for (int i = 0; i < o.viewers; ++i) viewers.push_back(SoakClient::start(ioc, Kind::kViewer, port, viewerAddress(i), viewer_token));
  std::this_thread::sleep_for(std::chrono::seconds(3));  // everyone in, the crane idle
  const nlohmann::json h_start = health(port, viewer_token);
  const long events_start = h_start.is_object() ? h_start["events"].value("control", 0L) : 0;
  const long slow_start = h_start.is_object() ? h_start["connections"].value("closed_slow", 0L) : 0;
  const long flood_start = h_start.is_object() ? h_start["connections"].value("closed_flooding", 0L) : 0;
  const long events_seen_start = op->counters().control_events;

  std::atomic<bool> done{false};
  std::atomic<long> probes{0}, probes_answered{0};
  std::thread prober([&] {
    const std::vector<std::string> list = scannerProbes();
    for (long k = 0; !done.load(); ++k) {
      const auto next = Clock::now() + std::chrono::seconds(1);
      const std::string got = exchange(port, "127.0.3." + std::to_string(k % 200 + 1), list[k % list.size()], 0.8);
      ++probes;
      if (!got.empty()) ++probes_answered;
      std::this_thread::sleep_until(next);
    }
  });

  const int seconds = static_cast<int>(o.minutes * 60);
  std::vector<std::pair<double, double>> rss;  // (s, MiB)
  long reconnects = 0, goals = 0;
  std::fprintf(stderr, "  %d viewers, an operator, storms, slow readers, flooders, probes (%.1f min) ...\n", o.viewers,
               o.minutes);
  const auto t0 = Clock::now();
  for (int t = 0; t < seconds; ++t) {
    if (t % 20 == 0) {
      const bool a = (goals++ % 2) == 0;
      op->command("g" + std::to_string(t), nlohmann::json({{"type", "goal"}, {"id", "g" + std::to_string(t)},
                                                           {"pose", {{"x", a ? 4.0 : 5.5}, {"y", a ? 2.5 : -1.0},
                                                                     {"z", 1.5}, {"yaw", 0.0}}}}).dump());
    }
    if (t % 20 == 5) op->command("m" + std::to_string(t), R"({"type":"mode","id":"m)" + std::to_string(t) + R"(","mode":"auto"})");
    if (t % 60 == 12) op->command("s" + std::to_string(t), R"({"type":"stop","id":"s)" + std::to_string(t) + R"("})");
    if (t % 60 == 14) op->command("r" + std::to_string(t), R"({"type":"resume","id":"r)" + std::to_string(t) + R"("})");
    if (t % 30 == 15) {  // a storm: 30 viewers gone at once (half without a close), and back
      for (int k = 0; k < 30 && !viewers.empty(); ++k) {
        const int i = static_cast<int>((reconnects + k) % viewers.size());
        viewers[static_cast<std::size_t>(i)]->close(k % 2 == 0);
        retired.push_back(viewers[static_cast<std::size_t>(i)]);
        viewers[static_cast<std::size_t>(i)] = SoakClient::start(ioc, Kind::kViewer, port, viewerAddress(i), viewer_token);
      }
      reconnects += 30;
      if (retired.size() > 120) retired.erase(retired.begin(), retired.begin() + 60);
    }
    if (t % 30 == 5) {
      for (int k = 0; k < 4; ++k) slow.push_back(SoakClient::start(ioc, Kind::kSlow, port, "127.0.4." + std::to_string(slow.size() % 200 + 1), viewer_token));
    }
    if (t % 10 == 0) {
      for (std::size_t k = 0; k < flooders.size(); ++k) {
        if (!flooders[k] || !flooders[k]->counters().open) {
          if (flooders[k]) retired.push_back(flooders[k]);
          flooders[k] = SoakClient::start(ioc, Kind::kFlooder, port, "127.0.2." + std::to_string(k + 1), viewer_token);
        }
      }
      rss.emplace_back(static_cast<double>(t), rssMiBOf(pid));
    }
    if (t % 60 == 59) {
      const auto c = op->counters();
      std::fprintf(stderr, "  %5.1f min: service RSS %.1f MiB, operator statuses %ld (longest gap %.2f s), probes %ld\n",
                   (t + 1) / 60.0, rssMiBOf(pid), c.statuses, c.status_gap_max_s, probes.load());
    }
    std::this_thread::sleep_until(t0 + std::chrono::seconds(t + 1));
  }
  std::this_thread::sleep_for(std::chrono::seconds(2));  // the last events through
  const nlohmann::json h_end = health(port, viewer_token);
  const SoakClient::Counters oc = op->counters();
  done = true;
  prober.join();

  long viewer_failures = 0, viewer_statuses_min = -1;
  for (const auto& v : viewers) {
    const auto c = v->counters();
    if (c.closed_by_server || !c.failure.empty()) ++viewer_failures;
    viewer_statuses_min = viewer_statuses_min < 0 ? c.statuses : std::min(viewer_statuses_min, c.statuses);
  }
  long flood_frames = 0;
  for (const auto& f : flooders) flood_frames += f ? f->counters().sent : 0;
  for (const auto& f : retired) flood_frames += f->counters().sent;

  for (auto& v : viewers) v->close(true);
  for (auto& s : slow) s->close(false);
  for (auto& f : flooders) if (f) f->close(false);
  op->close(true);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  work.reset();
  op_work.reset();
  ioc.stop();
  op_ioc.stop();
  io.join();
  op_io.join();

  // The end an operator's Ctrl-C or systemd's stop gives: SIGTERM, the crane brought to
  // rest, exit 0, within 15 s.
  ::kill(pid, SIGTERM);
  int status = 0, exit_code = -1;
  for (int i = 0; i < 150; ++i) {
    if (::waitpid(pid, &status, WNOHANG) == pid) {
      exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  if (exit_code < 0) {
    ::kill(pid, SIGKILL);
    ::waitpid(pid, nullptr, 0);
  }

  const long events_end = h_end.is_object() ? h_end["events"].value("control", 0L) : -1;
  const long events_seen = oc.control_events - events_seen_start;
  const long events_lost = std::max(0L, (events_end - events_start) - events_seen);
  const long stop_acks_missing = std::max(0L, oc.stops_sent - oc.stop_acks);
  // The slope after the first quarter (the map and the caches fill at the start).
  std::vector<std::pair<double, double>> settled;
  for (const auto& s : rss) {
    if (s.first >= seconds / 4.0) settled.push_back(s);
  }
  double rss_max = 0;
  for (const auto& s : rss) rss_max = std::max(rss_max, s.second);
  // The black box after the run: its records (commands answered, events) and its size.
  double blackbox_records = -1, blackbox_mib = 0;
  try {
    blackbox_records = static_cast<double>(server::readBlackBox(blackbox_dir + "/blackbox.db", 0, 1e300, "").size());
    std::error_code ec;
    for (const auto& f : std::filesystem::directory_iterator(blackbox_dir, ec)) blackbox_mib += f.file_size(ec) / 1048576.0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "  the black box could not be read: %s\n", e.what());
  }
  std::filesystem::remove_all(blackbox_dir);
  Report r;
  r.add("soak_minutes", o.minutes, "length of the loaded run");
  r.add("soak_blackbox_records", blackbox_records, "records in the service's black box after the run");
  r.add("soak_blackbox_mib", blackbox_mib, "its files' size");
  r.add("soak_rss_mib_start", rss.empty() ? 0 : rss.front().second, "the service's resident memory at the start of the load");
  r.add("soak_rss_mib_end", rss.empty() ? 0 : rss.back().second, "... at its end");
  r.add("soak_rss_mib_max", rss_max, "... its largest sample (every 10 s)");
  r.add("soak_rss_slope_mib_per_h", slopePerHour(settled), "least-squares slope of the memory after the first quarter");
  r.add("soak_control_overruns", static_cast<double>(oc.loop_overruns_last - std::max(0L, oc.loop_overruns_first)),
        "control cycles that ran into the next (status.loop_overruns over the run)");
  r.add("soak_control_jitter_ms_p99", perception::percentile(oc.loop_jitter_ms, 0.99), "status.loop_jitter_ms over the run");
  r.add("soak_control_jitter_ms_max", oc.loop_jitter_ms_max, "");
  r.add("soak_operator_statuses", static_cast<double>(oc.statuses), "statuses the operator received");
  r.add("soak_operator_status_gap_s_max", oc.status_gap_max_s, "the longest time between two of them");
  r.add("soak_safety_messages_dropped", static_cast<double>(stop_acks_missing + oc.status_gaps_over_limit),
        "stops without their ack + operator status gaps over 0.3 s (target 0)");
  r.add("soak_operator_stops", static_cast<double>(oc.stops_sent), "stops the operator sent");
  r.add("soak_operator_commands", static_cast<double>(oc.commands_sent), "goals, modes, stops, resumes sent");
  r.add("soak_operator_acks", static_cast<double>(oc.acks), "their acks (refusals included)");
  r.add("soak_control_events", static_cast<double>(events_end - events_start), "the control loop's events, as the service counted them");
  r.add("soak_operator_events_lost", static_cast<double>(events_lost), "... of which the operator did not receive (target 0)");
  r.add("soak_viewer_failures", static_cast<double>(viewer_failures), "well-behaved viewers the service closed (target 0)");
  r.add("soak_viewer_statuses_min", static_cast<double>(viewer_statuses_min), "statuses of the viewer that got the fewest");
  r.add("soak_viewer_reconnects", static_cast<double>(reconnects), "viewers dropped and reconnected in storms");
  r.add("soak_slow_readers", static_cast<double>(slow.size()), "connections that stopped reading");
  r.add("soak_slow_closed", static_cast<double>(h_end.is_object() ? h_end["connections"].value("closed_slow", 0L) - slow_start : -1),
        "sessions the service closed for not reading");
  r.add("soak_flood_frames", static_cast<double>(flood_frames), "malformed or forbidden frames sent");
  r.add("soak_flooders_closed", static_cast<double>(h_end.is_object() ? h_end["connections"].value("closed_flooding", 0L) - flood_start : -1),
        "sessions the service closed for flooding");
  r.add("soak_http_probes", static_cast<double>(probes.load()), "scanner probes sent");
  r.add("soak_http_probes_answered", static_cast<double>(probes_answered.load()), "... that got any answer");
  r.add("soak_service_exit_code", exit_code, "the service's exit code after SIGTERM (target 0)");
  return r;
}

}  // namespace craneassist::bench
