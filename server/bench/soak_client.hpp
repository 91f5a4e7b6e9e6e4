// The clients of `bench soak` (bench_soak.hpp): WebSocket connections to a running service,
// each on its own strand, that keep only counters (a soak of hours must not grow in the
// benchmark). Four kinds:
//   viewer     hello, subscribes to every stream, reads everything;
//   slow       hello, subscribes to every stream, then never reads (the service must close it);
//   flooder    hello, then malformed and forbidden frames as fast as they are taken;
//   operator   hello, status at 10 Hz, heartbeats at 5 Hz, the commands it is told to send;
//              it checks what the operator must never miss: every status period, the acks
//              of its commands, the control loop's events.
#pragma once

#include <atomic>
#include <chrono>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <boost/asio/io_context.hpp>

namespace craneassist::bench {

class SoakClient {
 public:
  enum class Kind { kViewer, kSlow, kFlooder, kOperator };
  // `source`: the client's own loopback address (the service limits what one address holds).
  static std::shared_ptr<SoakClient> start(boost::asio::io_context& ioc, Kind kind, int port, std::string source,
                                           std::string token);
  virtual ~SoakClient() = default;

  // Operator: a command frame with an id; its ack is awaited (stop ids start with 's').
  virtual void command(const std::string& id, const std::string& frame) = 0;
  // Closes the connection: gracefully (a WebSocket close) or by dropping the socket.
  virtual void close(bool graceful) = 0;

  struct Counters {
    long frames = 0, statuses = 0;
    long control_events = 0;           // events of kind state, stop, mode, plan
    long commands_sent = 0, acks = 0, acks_refused = 0;
    long stops_sent = 0, stop_acks = 0;
    double status_gap_max_s = 0;       // the longest time between two statuses (after the first)
    long status_gaps_over_limit = 0;   // gaps longer than 3 status periods
    double loop_jitter_ms_max = 0;     // the largest status.loop_jitter_ms seen
    std::vector<double> loop_jitter_ms;  // operator: every status's loop_jitter_ms
    long loop_overruns_first = -1, loop_overruns_last = -1;
    long sent = 0;                     // frames written (flooder)
    bool open = false;                 // welcomed and not yet closed
    bool closed_by_server = false;
    std::string failure;
  };
  virtual Counters counters() const = 0;
};

}  // namespace craneassist::bench
