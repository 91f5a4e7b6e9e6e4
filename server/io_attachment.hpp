// Something whose I/O runs on the network thread's Asio loop (the crane backend's CAN
// socket). The network server hands its io_context over at start and takes it back at
// stop, so the process keeps one network thread and one event loop. Only a forward
// declaration of the io_context here: Boost stays in the .cpp files that drive it.
#pragma once

namespace boost::asio {
class io_context;
}

namespace craneassist::server {

class IoAttachment {
 public:
  virtual ~IoAttachment() = default;
  // Before the loop runs (or on its thread): set up the I/O objects and the first waits.
  // May throw; nothing stays attached then.
  virtual void attach(boost::asio::io_context& io) = 0;
  // After the loop's thread has ended, while the io_context still exists: drop every I/O
  // object (pending handlers are then destroyed with the io_context, never run).
  virtual void detach() = 0;
};

}  // namespace craneassist::server
