#include "server/bench/bench_server.hpp"

#include <atomic>
#include <chrono>
#include <algorithm>
#include <cstdio>
#include <deque>
#include <map>
#include <fstream>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/asio/post.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <nlohmann/json.hpp>

#include <filesystem>

#include <sys/socket.h>
#include <unistd.h>

#include "perception/perception_pipeline.hpp"
#include "perception/point_cloud_io.hpp"
#include "perception/scene.hpp"
#include "perception/simulated_lidar.hpp"
#include "perception/stopwatch.hpp"
#include "server/bench/bench_certificate.hpp"
#include "server/bench/valve_peer.hpp"
#include "server/bench/wake_probe.hpp"
#include "server/blackbox.hpp"
#include "server/recording.hpp"
#include "server/configuration.hpp"
#include "server/control_loop.hpp"
#include "server/planner_worker.hpp"
#include "server/realtime.hpp"
#include "server/net/flex_stream.hpp"
#include "server/service.hpp"

namespace craneassist::bench {

namespace beast = boost::beast;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using Clock = std::chrono::steady_clock;

namespace {

double rssMiB() { return residentMiB(); }

// One benchmark client: connects, says hello, subscribes, counts what arrives. The
// operator also sends heartbeats and goals and times each goal's ack.
class Client : public std::enable_shared_from_this<Client> {
 public:
  // `source`: the client's own loopback address (each dashboard is its own machine, and
  // the service limits what one address may hold).
  // `tls`: the client's TLS context (WSS), or null for plain ws://.
  Client(net::io_context& ioc, int port, std::string source, std::string hello, std::string subscribe, bool op,
         net::ssl::context* tls = nullptr)
      : ws_(server::net::FlexStream(tcp::socket(net::make_strand(ioc)), tls)), timer_(ws_.get_executor()), port_(port),
        source_(std::move(source)), hello_(std::move(hello)), subscribe_(std::move(subscribe)), operator_(op) {}

  void start() {
    started_ = Clock::now();
    beast::error_code bind_ec;
    auto& socket = beast::get_lowest_layer(ws_).socket();
    socket.open(tcp::v4(), bind_ec);
    if (!bind_ec) socket.bind(tcp::endpoint(net::ip::make_address(source_), 0), bind_ec);
    if (bind_ec) return fail("bind " + source_, bind_ec);
    beast::get_lowest_layer(ws_).async_connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port_),
                                               [self = shared_from_this()](beast::error_code ec) {
                                                 if (ec) return self->fail("connect", ec);
                                                 // As browsers do: no Nagle on a WebSocket.
                                                 beast::error_code nodelay_ec;
                                                 beast::get_lowest_layer(self->ws_).socket().set_option(
                                                     tcp::no_delay(true), nodelay_ec);
                                                 if (!self->ws_.next_layer().isTls()) return self->upgrade();
                                                 self->ws_.next_layer().tls().async_handshake(
                                                     net::ssl::stream_base::client, [self](beast::error_code ec2) {
                                                       if (ec2) return self->fail("TLS handshake", ec2);
                                                       self->upgrade();
                                                     });
                                               });
  }
  void upgrade() {
    ws_.async_handshake("127.0.0.1", "/ws", [self = shared_from_this()](beast::error_code ec) {
      if (ec) return self->fail("handshake", ec);
      self->connect_ms = perception::msSince(self->started_);
      self->opened();
    });
  }

  void sendGoal(const std::string& id, double x, double y, double z) {
    nlohmann::json g = {{"type", "goal"}, {"id", id}, {"pose", {{"x", x}, {"y", y}, {"z", z}, {"yaw", 0.0}}}};
    pending_[id] = Clock::now();
    send(g.dump());
  }
  // A stop, acked at once; during planning it cancels the running plan.
  void sendStop(const std::string& id) {
    pending_[id] = Clock::now();
    send(nlohmann::json({{"type", "stop"}, {"id", id}}).dump());
  }
  // A cheap command (mode auto, acked at once): the network thread's responsiveness.
  void sendMode(const std::string& id) {
    pending_[id] = Clock::now();
    send(nlohmann::json({{"type", "mode"}, {"id", id}, {"mode", "auto"}}).dump());
  }
  // An attacker: after the hello, `frame` is written again as soon as the last write is
  // done, for as long as the client lives (the server decides how fast it is read).
  void flood(std::string frame) { flood_ = std::move(frame); }
  // Called on the client's own thread: the acks so far belong to the phase before.
  void mark() {
    ack_mark = ack_ms.size();
    mode_ack_mark = mode_ack_ms.size();
  }
  void close() {
    closing_ = true;
    net::post(ws_.get_executor(), [self = shared_from_this()] {
      self->timer_.cancel();
      beast::get_lowest_layer(self->ws_).close();
    });
  }

  double connect_ms = -1;           // TCP connect + TLS + WebSocket handshakes; -1 until open
  std::atomic<long> status_count{0};
  std::atomic<long> frames{0};
  std::atomic<long> bytes{0};
  std::vector<double> ack_ms;       // goals; io thread only until the run ends
  std::vector<double> mode_ack_ms;  // mode commands
  std::size_t ack_mark = 0, mode_ack_mark = 0;  // where the flood phase's acks begin
  std::vector<double> status_times; // io thread only: arrival times of status frames
  bool failed = false;
  std::string failure;

 private:
  void fail(const std::string& what, beast::error_code ec) {
    if (closing_) return;
    failed = true;
    failure = what + ": " + ec.message();
  }
  void opened() {
    ws_.binary(false);
    send(hello_);
    if (!subscribe_.empty()) send(subscribe_);
    read();
    if (operator_) heartbeat();
    if (!flood_.empty()) send(flood_);
  }
  void heartbeat() {
    send(R"({"type":"heartbeat"})");
    timer_.expires_after(std::chrono::milliseconds(100));
    timer_.async_wait([self = shared_from_this()](beast::error_code ec) {
      if (!ec) self->heartbeat();
    });
  }
  void send(std::string text) {
    out_.push_back(std::move(text));
    if (out_.size() == 1) write();
  }
  void write() {
    ws_.text(true);
    ws_.async_write(net::buffer(out_.front()), [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) return self->fail("write", ec);
      self->out_.pop_front();
      if (self->out_.empty() && !self->flood_.empty() && !self->closing_) self->out_.push_back(self->flood_);
      if (!self->out_.empty()) self->write();
    });
  }
  void read() {
    ws_.async_read(buffer_, [self = shared_from_this()](beast::error_code ec, std::size_t n) {
      if (ec) return self->fail("read", ec);
      self->frames++;
      self->bytes += static_cast<long>(n);
      if (self->ws_.got_text()) {
        const std::string text = beast::buffers_to_string(self->buffer_.data());
        // Cheap type sniffing: the type key comes first in every server message.
        if (text.compare(0, 17, R"({"type":"status",)") == 0) {
          self->status_count++;
          self->status_times.push_back(std::chrono::duration<double>(Clock::now().time_since_epoch()).count());
        } else if (text.compare(0, 14, R"({"type":"ack",)") == 0) {
          const auto j = nlohmann::json::parse(text, nullptr, false);
          if (j.is_object() && j.contains("id")) {
            const auto it = self->pending_.find(j["id"].get<std::string>());
            if (it != self->pending_.end()) {
              (it->first[0] == 'g' ? self->ack_ms : self->mode_ack_ms).push_back(perception::msSince(it->second));
              self->pending_.erase(it);
            }
          }
        }
      }
      self->buffer_.consume(self->buffer_.size());
      self->read();
    });
  }

  websocket::stream<server::net::FlexStream> ws_;
  Clock::time_point started_;
  net::steady_timer timer_;
  beast::flat_buffer buffer_;
  std::deque<std::string> out_;
  int port_;
  std::string source_, hello_, subscribe_, flood_;
  bool operator_;
  bool closing_ = false;
  std::map<std::string, Clock::time_point> pending_;
};

double steadyNow() { return std::chrono::duration<double>(Clock::now().time_since_epoch()).count(); }

struct Phase {
  double jitter_p99 = 0, jitter_max = 0;
  std::uint64_t overruns = 0;
  double t0 = 0, t1 = 0;  // steady clock, s
};

Phase measurePhase(server::Service& service, double seconds) {
  const server::LoopStats before = service.control().stats();
  const double t0 = steadyNow();
  std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
  const server::LoopStats after = service.control().stats();
  const std::size_t n = static_cast<std::size_t>(after.cycles - before.cycles);
  std::vector<double> jitter(after.jitter_ms.end() - static_cast<long>(std::min(n, after.jitter_ms.size())),
                             after.jitter_ms.end());
  Phase p;
  p.jitter_p99 = perception::percentile(jitter, 0.99);
  p.jitter_max = perception::percentile(jitter, 1.0);
  p.overruns = after.overruns - before.overruns;
  p.t0 = t0;
  p.t1 = steadyNow();
  return p;
}

// The crane backend's replay directory: `frames` scans of the scene by the first LiDAR
// mount at q, written as the backend reads them.
std::string writeReplay(const server::Configuration& all, const crane::JointVectorD& q, int frames) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / ("craneassist_bench_replay_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const crane::SensorMount& mount = all.crane.lidar_mounts.at(0);
  perception::SimulatedLidar lidar(all.crane, perception::lidarMount(mount), perception::lidarConfig(all.perception, mount, 0));
  for (int k = 0; k < frames; ++k) {
    perception::writePointCloud((dir / ("scan_" + std::to_string(k) + ".pcd")).string(), lidar.scan(all.scene, q, 0.1 * k));
  }
  return dir.string();
}

// The machine's floor before the service starts (WakeProbe).
Phase bareThreadJitter(int priority, double period, double seconds) {
  WakeProbe probe(priority, period);
  std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
  probe.stop();
  const std::vector<double> late = probe.lateness();
  Phase p;
  p.jitter_p99 = perception::percentile(late, 0.99);
  p.jitter_max = perception::percentile(late, 1.0);
  return p;
}

}  // namespace

Report benchServer(const std::string& config_file, const std::string& scene_file, int viewers, double seconds,
                   int realtime_priority, const std::string& backend, bool tls, bool record) {
  server::ServeOptions o;
  o.config_file = config_file;
  o.sim = true;
  o.scene_file = scene_file;
  o.port = 0;
  o.log_level = "warning";
  server::ServerConfig config = server::resolveServeConfig(o);
  config.realtime_priority = realtime_priority;
  config.max_sessions = std::max<std::size_t>(config.max_sessions, static_cast<std::size_t>(viewers) + 8);
  std::fprintf(stderr, "  the machine's own wake-up jitter (bare thread, 10 s) ...\n");
  const Phase bare = bareThreadJitter(config.realtime_priority, 1.0 / config.control_hz, 10.0);
  // The real crane's backend: the replayed scans of the same yard, the CAN bus a socketpair
  // whose far end is the valve controller, the joint sensors and the joysticks (ValvePeer).
  std::unique_ptr<ValvePeer> peer;
  server::ServiceSeams seams;
  std::string replay_dir;
  double valve_period_s = 0;
  if (backend == "crane") {
    const server::Configuration sim_all = server::loadConfiguration(config);
    std::fprintf(stderr, "  the crane backend: 20 replay scans of the yard, the CAN bus a socketpair ...\n");
    replay_dir = writeReplay(sim_all, sim_all.sim_start, 20);
    config.backend = "crane";
    config.replay_dir = replay_dir;
    const server::Configuration all = server::loadConfiguration(config);
    valve_period_s = all.can->valve_period_s;
    int bus[2];
    if (::socketpair(AF_UNIX, SOCK_SEQPACKET, 0, bus) != 0) throw std::runtime_error("socketpair failed");
    seams.can_fd = bus[0];
    // The instrument above everything of the service's: it stands for other hardware.
    peer = std::make_unique<ValvePeer>(all.crane, *all.can, bus[1], sim_all.sim_start,
                                       std::max({config.can_realtime_priority, config.realtime_priority, 1}) + 1);
  }
  // The black box on, as on the crane, in a folder of the run's own.
  const std::string blackbox_dir = "/tmp/craneassist_bench_blackbox_" + std::to_string(::getpid());
  if (!config.blackbox) config.blackbox = server::BlackBoxConfig{};
  config.blackbox->path = blackbox_dir + "/blackbox.db";
  // --record: the recording on, as `serve --record` makes it, into a folder of the run's own.
  const std::string record_dir = "/tmp/craneassist_bench_recording_" + std::to_string(::getpid());
  if (record) config.record_dir = record_dir;
  const auto recorded_from = std::chrono::steady_clock::now();
  std::optional<BenchCertificate> certificate;
  std::unique_ptr<net::ssl::context> client_tls;
  if (tls) {
    certificate = writeBenchCertificate();
    config.tls_certificate = certificate->certificate;
    config.tls_private_key = certificate->private_key;
    client_tls = std::make_unique<net::ssl::context>(net::ssl::context::tls_client);
    client_tls->load_verify_file(certificate->certificate);
    client_tls->set_verify_mode(net::ssl::verify_peer);
  }
  server::Service service(config, seams);
  service.start();
  std::unique_ptr<WakeProbe> can_probe;
  if (peer) can_probe = std::make_unique<WakeProbe>(config.can_realtime_priority, valve_period_s);
  const int port = service.port();

  std::fprintf(stderr, "  warm-up and mapping (3 s) ...\n");
  std::this_thread::sleep_for(std::chrono::seconds(3));
  if (peer) peer->pressEnable();
  const double rss_idle = rssMiB();
  std::fprintf(stderr, "  without clients (%.0f s) ...\n", seconds / 2);
  const Phase quiet = measurePhase(service, seconds / 2);

  net::io_context ioc(1);
  const std::string viewer_hello =
      nlohmann::json({{"type", "hello"}, {"role", "viewer"}, {"token", server::firstPlainToken(config.viewer_tokens)}}).dump();
  const std::string operator_hello =
      nlohmann::json({{"type", "hello"}, {"role", "operator"}, {"token", server::firstPlainToken(config.operator_tokens)}}).dump();
  const std::string subscribe_all =
      R"({"type":"subscribe","id":"sub","streams":{"status":{"rate_hz":10},"horizon":{"rate_hz":5},)"
      R"("reference":{"rate_hz":1},"map":{"rate_hz":1,"radius":12},"edf_slice":{"rate_hz":1,"z":1.0}}})";
  std::vector<std::shared_ptr<Client>> clients;
  for (int i = 0; i < viewers; ++i) {
    const std::string source = "127.0.1." + std::to_string(i % 250 + 1);
    clients.push_back(std::make_shared<Client>(ioc, port, source, viewer_hello, subscribe_all, false, client_tls.get()));
    clients.back()->start();
  }
  // The operator is its own machine (the cab's tablet): its own client thread, so that its
  // acks are not read behind the 100 viewers' traffic in the benchmark's client.
  net::io_context op_ioc(1);
  auto op = std::make_shared<Client>(op_ioc, port, "127.0.0.1", operator_hello, R"({"type":"subscribe","id":"sub","streams":{"status":{"rate_hz":10}}})", true,
                                     client_tls.get());
  op->start();
  std::thread io([&] { ioc.run(); });
  std::thread op_io([&] { op_ioc.run(); });

  std::fprintf(stderr, "  %d viewers subscribed to everything, one operator sending goals (%.0f s) ...\n", viewers,
               seconds);
  std::this_thread::sleep_for(std::chrono::seconds(1));  // connections up
  const auto loaded_start = Clock::now();
  const double t_start = std::chrono::duration<double>(loaded_start.time_since_epoch()).count();
  // Goals alternate between two reachable poses of the open yard every 2 s (each one
  // re-plans, so the planner thread works under the load too), and a mode command every
  // 125 ms between them, at moments unrelated to the control cycle. Every other goal is
  // followed by a stop one tick later, while it is being planned: the plan's cancellation.
  std::atomic<bool> done{false};
  std::thread goals([&] {
    int k = 0;
    for (int tick = 0; !done.load(); ++tick) {
      if (tick % 16 == 0) {
        const bool a = (k % 2) == 0;
        net::post(op_ioc, [op, k, a] { op->sendGoal("g" + std::to_string(k), a ? 4.0 : 5.5, a ? 2.5 : -1.0, 1.5); });
        ++k;
      } else if (tick % 16 == 1 && k % 2 == 0) {
        net::post(op_ioc, [op, tick] { op->sendStop("s" + std::to_string(tick)); });
      } else {
        net::post(op_ioc, [op, tick] { op->sendMode("m" + std::to_string(tick)); });
      }
      std::this_thread::sleep_for(std::chrono::microseconds(125000 + 7919 * (tick % 5)));
    }
  });
  const Phase loaded = measurePhase(service, seconds);
  const double t_end = std::chrono::duration<double>(Clock::now().time_since_epoch()).count();
  const double rss_loaded = rssMiB();

  // The same, while 30 more viewers (each its own address) flood the worst frames a
  // viewer may send: 4 KiB of nested brackets inside a command, as fast as they are read.
  const int attackers = 30;
  const double flood_seconds = std::max(10.0, seconds / 2);
  std::fprintf(stderr, "  and %d viewers flooding nested 4 KiB frames (%.0f s) ...\n", attackers, flood_seconds);
  const std::size_t depth = (config.viewer_message_bytes - 64) / 2;
  const std::string nested =
      R"({"type":"stop","id":"x","a":)" + std::string(depth, '[') + std::string(depth, ']') + "}";
  net::io_context flood_ioc(1);
  std::vector<std::shared_ptr<Client>> flooders;
  for (int i = 0; i < attackers; ++i) {
    flooders.push_back(
        std::make_shared<Client>(flood_ioc, port, "127.0.2." + std::to_string(i + 1), viewer_hello, "", false, client_tls.get()));
    flooders.back()->flood(nested);
    flooders.back()->start();
  }
  net::post(op_ioc, [op] { op->mark(); });
  std::thread flood_io([&] { flood_ioc.run(); });
  const Phase flooded = measurePhase(service, flood_seconds);
  done = true;
  goals.join();
  for (auto& c : flooders) c->close();
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  flood_ioc.stop();
  flood_io.join();
  for (auto& c : clients) c->close();
  op->close();
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  ioc.stop();
  op_ioc.stop();
  io.join();
  op_io.join();
  const server::NetworkStats net_stats = service.network();
  const std::optional<server::BlackBoxStats> bb = service.blackbox();
  const server::PlannerWorker::Stats plans = service.planner().stats();
  const std::optional<server::RecordingCosts> recording_costs = service.recordingCosts();
  service.shutdown();
  const double recorded_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - recorded_from).count();
  const std::optional<record::RecorderStats> recording = service.recording();
  if (record) std::filesystem::remove_all(record_dir);
  if (peer) peer->stop();
  if (can_probe) can_probe->stop();
  if (!replay_dir.empty()) std::filesystem::remove_all(replay_dir);
  if (certificate) std::filesystem::remove_all(certificate->dir);
  std::size_t blackbox_records = 0;
  try {
    blackbox_records = server::readBlackBox(config.blackbox->path, 0, 1e300, "").size();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "  the black box could not be read: %s\n", e.what());
  }
  std::filesystem::remove_all(blackbox_dir);
  std::vector<double> connects;

  // Status delivery per viewer over the loaded window (1 s margins at both ends).
  double rate_min = 1e9, rate_sum = 0;
  int failed = 0;
  long bytes = 0;
  for (const auto& c : clients) {
    if (c->failed && failed++ == 0) std::fprintf(stderr, "  a viewer failed: %s\n", c->failure.c_str());
    const long n = std::count_if(c->status_times.begin(), c->status_times.end(),
                                 [&](double t) { return t >= t_start + 1 && t <= t_end - 1; });
    const double rate = static_cast<double>(n) / (t_end - t_start - 2);
    rate_min = std::min(rate_min, rate);
    rate_sum += rate;
    bytes += c->bytes.load();
    if (c->connect_ms >= 0) connects.push_back(c->connect_ms);
  }
  if (clients.empty()) rate_min = 0;

  const auto split = [](const std::vector<double>& v, std::size_t at, bool after) {
    at = std::min(at, v.size());
    return after ? std::vector<double>(v.begin() + static_cast<long>(at), v.end())
                 : std::vector<double>(v.begin(), v.begin() + static_cast<long>(at));
  };
  const std::vector<double> goal_acks = split(op->ack_ms, op->ack_mark, false);
  const std::vector<double> mode_acks = split(op->mode_ack_ms, op->mode_ack_mark, false);
  const std::vector<double> flood_goal_acks = split(op->ack_ms, op->ack_mark, true);
  const std::vector<double> flood_mode_acks = split(op->mode_ack_ms, op->mode_ack_mark, true);
  Report r;
  r.add("blackbox_records", static_cast<double>(blackbox_records),
        "records in the black box (every command answered, every event), all phases");
  if (bb) {
    r.add("blackbox_append_us_mean", bb->appends ? bb->append_us_total / static_cast<double>(bb->appends) : 0,
          "what recording one command or event costs the network thread (the control thread records nothing)");
    r.add("blackbox_append_us_max", bb->append_us_max, "");
    r.add("blackbox_commit_ms_max", bb->commit_ms_max, "the writer thread's longest batch (inserts + commit, WAL)");
    r.add("blackbox_late_acks", static_cast<double>(bb->late_acks), "acks sent before their record was committed");
    r.add("blackbox_dropped", static_cast<double>(bb->dropped), "records dropped for a full queue");
  }
  if (recording && recording_costs) {
    r.add("recording_messages", static_cast<double>(recording->messages), "serve --record: messages in the MCAP files, all phases");
    r.add("recording_dropped", static_cast<double>(recording->dropped), "messages dropped for a full queue or a failed file");
    r.add("recording_mib_per_hour", static_cast<double>(recording->bytes) / (1024.0 * 1024.0) / recorded_s * 3600.0,
          "the files' growth at the shipped rates");
    r.add("recording_cycle_us_mean", recording_costs->status.meanUs() + recording_costs->message.meanUs(),
          "network thread, per control cycle: status, joint state, horizon (encode + queue)");
    r.add("recording_status_us_mean", recording_costs->status.meanUs(), "network thread, per cycle: status and joint state");
    r.add("recording_status_us_max", recording_costs->status.us_max, "");
    r.add("recording_message_us_mean", recording_costs->message.meanUs(), "network thread, per event, horizon or reference");
    r.add("recording_slice_us_mean", recording_costs->slice.meanUs(), "network thread, per edf slice (build + encode + queue)");
    r.add("recording_slice_us_max", recording_costs->slice.us_max, "");
    r.add("recording_clouds_us_mean", recording_costs->clouds.meanUs(), "perception thread, per recorded step (thin + encode + queue)");
    r.add("recording_clouds_us_max", recording_costs->clouds.us_max, "");
    r.add("recording_command_us_mean", recording_costs->command.meanUs(), "network thread, per command answered");
    r.add("recording_encode_us_mean", recording_costs->encode.meanUs(), "the recording's encoder thread, per slice or cloud");
    r.add("recording_encode_us_max", recording_costs->encode.us_max, "");
    r.add("recording_encode_dropped", static_cast<double>(recording_costs->encode_dropped), "slices and clouds dropped, the encoder behind");
  }
  r.add("tls", tls ? 1 : 0, "1: every connection over TLS (HTTPS/WSS, ECDSA P-256), 0: plain loopback");
  r.add("connect_ms_p50", perception::percentile(connects, 0.5),
        "a viewer's TCP connect + TLS + WebSocket handshakes, all viewers connecting at once");
  r.add("connect_ms_p99", perception::percentile(connects, 0.99), "");
  r.add("ack_ms_p50", perception::percentile(goal_acks, 0.5), "goal sent -> its ack, under load (loopback)");
  r.add("ack_ms_p99", perception::percentile(goal_acks, 0.99), "target <= 20 ms");
  r.add("ack_count", static_cast<double>(goal_acks.size()), "goals acknowledged during the loaded phase");
  r.add("command_ack_ms_p50", perception::percentile(mode_acks, 0.5), "mode command -> its ack, under load");
  r.add("command_ack_ms_p99", perception::percentile(mode_acks, 0.99), "");
  r.add("command_ack_count", static_cast<double>(mode_acks.size()), "");
  r.add("flood_ack_ms_p99", perception::percentile(flood_goal_acks, 0.99),
        "goal -> ack while 30 more viewers flood nested 4 KiB frames (target <= 20 ms)");
  r.add("flood_ack_count", static_cast<double>(flood_goal_acks.size()), "");
  r.add("flood_command_ack_ms_p99", perception::percentile(flood_mode_acks, 0.99), "mode command -> ack under the flood");
  r.add("flood_command_ack_count", static_cast<double>(flood_mode_acks.size()), "");
  r.add("flood_control_jitter_ms_p99", flooded.jitter_p99, "control-cycle start lateness under the flood");
  r.add("flood_control_overruns", static_cast<double>(flooded.overruns), "");
  r.add("machine_wake_jitter_ms_p99", bare.jitter_p99,
        "a bare thread (same priority, period, no work) on this machine before the service starts: the floor");
  r.add("machine_wake_jitter_ms_max", bare.jitter_max, "");
  r.add("status_rate_hz_min", rate_min, "slowest viewer's status rate (target 10 Hz)");
  r.add("status_rate_hz_mean", clients.empty() ? 0 : rate_sum / static_cast<double>(clients.size()), "mean over viewers");
  r.add("viewers", viewers, "viewer connections subscribed to status 10 Hz, horizon 5 Hz, map, edf_slice, reference");
  r.add("viewer_failures", failed, "viewer connections that failed");
  r.add("control_jitter_ms_p99", loaded.jitter_p99, "control-cycle start lateness with the clients (target <= 5 ms)");
  r.add("control_jitter_ms_max", loaded.jitter_max, "... its maximum");
  r.add("control_overruns", static_cast<double>(loaded.overruns), "cycles that ran into the next slot, with clients");
  r.add("control_jitter_ms_p99_no_clients", quiet.jitter_p99, "the same without clients");
  r.add("control_overruns_no_clients", static_cast<double>(quiet.overruns), "overruns without clients");
  r.add("rss_mib_idle", rss_idle, "process memory before the clients (server only)");
  r.add("rss_mib_loaded", rss_loaded, "process memory with the clients (server and the benchmark's clients)");
  r.add("client_mib_per_s", static_cast<double>(bytes) / (1024.0 * 1024.0) / (t_end - t_start),
        "bytes delivered to all viewers per second");
  r.add("slow_clients_closed", static_cast<double>(net_stats.closed_slow), "sessions closed for not reading");
  r.add("load_plans_cancelled", static_cast<double>(plans.cancelled), "running plans ended by a stop or a newer goal, all phases");
  r.add("load_plan_cancel_ms_max", plans.cancel_ms_max,
        "cancellation -> planner thread free, the longest, under the load (target <= 50 ms)");
  if (peer) {
    const ValvePeer::Timing vq = peer->timing(quiet.t0, quiet.t1, valve_period_s);
    const ValvePeer::Timing vl = peer->timing(loaded.t0, loaded.t1, valve_period_s);
    const ValvePeer::Timing vf = peer->timing(flooded.t0, flooded.t1, valve_period_s);
    r.add("valve_period_ms", 1e3 * valve_period_s, "the frame map's valve period (crane backend)");
    r.add("valve_period_ms_p50", vl.period_ms_p50, "valve frame 0's period on the bus, with the clients");
    r.add("valve_jitter_ms_p99", vl.jitter_ms_p99, "|period - valve period| with the clients (target <= 2 ms)");
    r.add("valve_jitter_ms_max", vl.jitter_ms_max, "");
    r.add("valve_frames", static_cast<double>(vl.frames), "valve frame 0 seen with the clients");
    const std::vector<double> floor = can_probe->lateness(loaded.t0, loaded.t1);
    r.add("can_priority_wake_ms_p99", perception::percentile(floor, 0.99),
          "a bare thread at the CAN thread's priority and period beside the loaded service: this machine's floor");
    r.add("can_priority_wake_ms_max", perception::percentile(floor, 1.0), "");
    r.add("valve_jitter_ms_p99_no_clients", vq.jitter_ms_p99, "the same without clients");
    r.add("valve_jitter_ms_p99_flood", vf.jitter_ms_p99, "the same under the flood");
    r.add("valve_jitter_ms_max_flood", vf.jitter_ms_max, "");
    r.add("valve_frames_moving", static_cast<double>(peer->framesMoving()), "valve frames with a spool open (the goals driven)");
    r.add("valve_peer_realtime", peer->realtime() ? 1 : 0, "1: the bus peer ran at SCHED_FIFO");
  }
  return r;
}

}  // namespace craneassist::bench
