// PoseStreamServer: the TCP pose stream of conetrackd.
//
// Purpose: sends one newline-delimited JSON message per frame set to every
// connected client (protocol: daemon/README.md, "Pose stream protocol";
// messages built by pose_message.h). Several clients at once.
//
// A slow or dead client never stalls the pipeline: Publish() only appends a
// shared message to each client's bounded queue (no system call, no wait);
// one server thread writes to non-blocking sockets under poll(). When a
// client's queue is full, that client's messages are dropped and counted, and
// once it drains the client receives a {"type":"dropped",...} notice. A client
// that closes or errors is removed. Each client socket's kernel send buffer is
// limited to 32 KiB (SO_SNDBUF) so that a stalled client's drops start within
// seconds.
//
// Bound to 127.0.0.1:7400 by default; port 0 picks an ephemeral port (port()).
// Thread-safety: Publish(), SetHello(), GetStats() may be called from any
// thread concurrently; Start()/Stop() from the owner thread.
#pragma once

#include <atomic>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace conetrack::daemon {

class PoseStreamServer {
 public:
  struct Options {
    std::string bind_address = "127.0.0.1";
    int port = 7400;
    int client_queue = 256;  // messages per client before dropping
  };
  struct ClientStats {
    std::string peer;        // "127.0.0.1:53122"
    uint64_t sent = 0;       // messages written completely
    uint64_t dropped = 0;    // messages dropped for this client
    int queued = 0;          // messages waiting now
  };
  struct Stats {
    int port = 0;
    uint64_t published = 0;      // messages given to Publish()
    uint64_t clients_total = 0;  // connections accepted since start
    uint64_t dropped_total = 0;  // over all clients, including gone ones
    std::vector<ClientStats> clients;
  };

  PoseStreamServer() = default;
  ~PoseStreamServer();
  PoseStreamServer(const PoseStreamServer&) = delete;
  PoseStreamServer& operator=(const PoseStreamServer&) = delete;

  // Binds, listens and starts the server thread. False with *error on failure
  // (e.g. "cannot bind 127.0.0.1:7400: Address already in use").
  bool Start(const Options& options, std::string* error);
  // The bound port (useful with port 0).
  int port() const { return port_; }
  // The first line every new client receives (a "hello" message).
  void SetHello(std::string line);
  // Queues one line (must end with '\n') for every client. Never blocks.
  void Publish(std::string line);
  // Queues `bye_line` for every client, gives them up to `linger_ms` to
  // receive it, then closes every socket and joins the thread.
  void Stop(const std::string& bye_line = "", int linger_ms = 300);
  Stats GetStats() const;

 private:
  struct Client {
    int fd = -1;
    std::string peer;
    std::deque<std::shared_ptr<const std::string>> queue;
    std::size_t offset = 0;  // bytes of queue.front() already written
    uint64_t sent = 0, dropped = 0, dropped_unreported = 0;
  };
  void Run();
  void Wake();
  void AcceptClients();
  // Writes as much as possible; false when the client must be closed.
  bool Flush(Client* client);

  Options options_;
  int listen_fd_ = -1;
  int wake_fds_[2] = {-1, -1};
  int port_ = 0;
  std::atomic<bool> stopping_{false};
  std::thread thread_;
  mutable std::mutex mutex_;  // guards everything below
  std::vector<std::unique_ptr<Client>> clients_;
  std::shared_ptr<const std::string> hello_;
  uint64_t published_ = 0, clients_total_ = 0, dropped_gone_ = 0;
};

}  // namespace conetrack::daemon
