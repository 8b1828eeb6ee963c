// ControlServer: the local control API of conetrackd (a Unix stream socket).
//
// Purpose: accepts connections on a filesystem socket whose file mode limits
// who may control the daemon (default 0660), reads newline-delimited JSON
// requests ({"cmd": "status"} ...) and writes one JSON reply line per
// request. Requests are dispatched to a handler (the daemon's command table,
// control_commands.h). The server itself answers what the handler never sees:
// malformed JSON, a request that is not an object, a missing "cmd", an
// over-long line. Every error reply is {"ok": false, "error": "..."}; the
// daemon goes on. The protocol is documented in daemon/README.md.
//
// Thread-safety: one server thread calls the handler, one request at a time;
// the handler must be safe against the pipeline's threads. Start/Stop from
// the owner thread.
#pragma once

#include <atomic>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

namespace conetrack::daemon {

class ControlServer {
 public:
  using Handler = std::function<nlohmann::json(const nlohmann::json& request)>;

  ControlServer() = default;
  ~ControlServer();
  ControlServer(const ControlServer&) = delete;
  ControlServer& operator=(const ControlServer&) = delete;

  // Creates the socket at `path` (replacing a stale socket file, refusing to
  // replace anything else), chmods it to `mode` and starts the thread.
  bool Start(const std::string& path, int mode, Handler handler, std::string* error);
  void Stop();
  const std::string& path() const { return path_; }

  // Replies the server builds itself (exposed for tests and the handler).
  static nlohmann::json Error(const std::string& message);
  // Parses and dispatches one request line: what a connection's line gets back.
  static nlohmann::json HandleLine(const std::string& line, const Handler& handler);

 private:
  void Run();
  std::string path_;
  Handler handler_;
  int listen_fd_ = -1;
  int wake_fds_[2] = {-1, -1};
  std::atomic<bool> stopping_{false};
  std::thread thread_;
};

// Client side (used by `conetrack ctl` and the tests): connects, sends one
// request, returns the reply. False with *error when the daemon is not there.
bool ControlRequest(const std::string& socket_path, const std::string& request_line, std::string* reply_line,
                    std::string* error, int timeout_ms = 5000);

}  // namespace conetrack::daemon
