// Test harness of the daemon integration tests: runs the real conetrackd and
// conetrack binaries as child processes and talks to them the way a user's
// program would (control socket, TCP pose stream, sd_notify socket).
//
// Purpose: keeps each integration test short and readable. Nothing here
// asserts; the tests do.
//   TempDir        a fresh directory under $TMPDIR (removed at destruction)
//   TestRigYaml    a small simulated-rig configuration for a test directory
//   DaemonProcess  conetrackd with stdout+stderr captured in a log file
//   LineClient     a TCP client reading newline-delimited messages
//   NotifyListener an AF_UNIX datagram socket standing in for systemd
//   RunProgram     runs a program to completion, captures its output
//   WaitFor        polls a condition until it holds or a timeout passes
//   CollectedPoses the poses of an in-process Pipeline's pose callback
//   BinaryStamp    notices binaries relinked while a test runs
//
// Units: seconds for timeouts unless the name says _ms.
// Thread-safety: none; one test thread.
#pragma once

#include <sys/types.h>
#include <time.h>

#include <functional>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "daemon/pose_message.h"

namespace conetrack::tests {

// Paths of the binaries under test: the compile definitions from
// tests/CMakeLists.txt, unless CONETRACK_TEST_CONETRACKD / CONETRACK_TEST_CONETRACK
// name other files (e.g. copies that a concurrent build cannot relink mid-test).
std::string ConetrackdPath();
std::string ConetrackPath();

// Identity (inode, size, mtime) of both binaries when constructed. Changes()
// names the binaries that differ now ("" when none): a failure message can say
// that the build directory relinked them during the test (a live session and
// its replay from different builds need not agree; a relink in progress makes
// exec fail with exit code 127).
class BinaryStamp {
 public:
  BinaryStamp();
  std::string Changes() const;

 private:
  std::vector<std::string> paths_, stamps_;
};

class TempDir {
 public:
  explicit TempDir(const std::string& tag);
  ~TempDir();
  const std::string& path() const { return path_; }
  std::string operator/(const std::string& name) const { return path_ + "/" + name; }

 private:
  std::string path_;
};

struct TestRig {
  int width = 320, height = 240;
  double fps = 30;
  bool realtime = true;
  int queue_depth = 3;
  int client_queue = 32;
  int chunk_frames = 15;
  double min_free_mb = 0;
  std::string recording_dir;  // empty: <dir>/sessions
  int max_iterations = 20;
  // Tracks start from the simulation's true pose: these tests are about the
  // daemon, not about the tracker's automatic initialisation.
  std::string init = "ground_truth";
};
// The YAML of a test configuration whose sockets and recordings live in `dir`
// (control socket <dir>/control.sock, TCP port 0 = ephemeral).
std::string TestRigYaml(const std::string& dir, const TestRig& rig = {});
void WriteFile(const std::string& path, const std::string& text);
std::string ReadFile(const std::string& path);

class DaemonProcess {
 public:
  DaemonProcess() = default;
  ~DaemonProcess();  // kill -9 if still running
  // Starts conetrackd with `args`; extra environment variables in `env`.
  bool Start(const std::string& dir, const std::vector<std::string>& args,
             const std::map<std::string, std::string>& env = {});
  // Polls `status` until the control socket answers (true) or the process dies / times out.
  bool WaitControl(double timeout_s);
  // Polls `status` until pred(status) or timeout; returns the last status.
  template <class Pred>
  bool WaitStatus(Pred pred, double timeout_s, nlohmann::json* last = nullptr);
  nlohmann::json Command(const nlohmann::json& request);       // {"ok":false,"error":"transport: ..."} on failure
  nlohmann::json CommandLine(const std::string& line);         // raw request line
  nlohmann::json Status() { return Command({{"cmd", "status"}}); }
  int stream_port();
  void Signal(int sig);
  // Waits for exit; the exit code, 128+signal when killed, -1 on timeout.
  int Wait(double timeout_s);
  bool running();
  std::string Log() const;
  pid_t pid() const { return pid_; }
  const std::string& socket_path() const { return socket_; }

 private:
  pid_t pid_ = -1;
  int exit_code_ = -1;
  std::string log_, socket_;
};

class LineClient {
 public:
  ~LineClient();
  // rcvbuf > 0: SO_RCVBUF before connecting (a small window makes a slow client slow quickly).
  bool Connect(int port, int rcvbuf = 0);
  // One line without '\n'; false on timeout or closed connection.
  bool ReadLine(std::string* line, int timeout_ms);
  void Close();
  int fd() const { return fd_; }

 private:
  int fd_ = -1;
  std::string buffer_;
};

class NotifyListener {
 public:
  explicit NotifyListener(const std::string& path);
  ~NotifyListener();
  // The next datagram, "" on timeout.
  std::string Receive(int timeout_ms);
  const std::string& path() const { return path_; }

 private:
  int fd_ = -1;
  std::string path_;
};

// Runs argv to completion (stdout+stderr into *output); exit code, -1 on timeout (killed).
int RunProgram(const std::vector<std::string>& argv, std::string* output, double timeout_s);

double NowS();

// Polls pred every 50 ms until it holds or timeout_s have passed; returns its last value.
bool WaitFor(const std::function<bool()>& pred, double timeout_s);

// The poses a Pipeline hands to its pose callback (output thread), read by the test thread: Add from the
// callback, size() any time, `poses` under `mutex` (or after the pipeline stopped).
struct CollectedPoses {
  std::mutex mutex;
  std::vector<daemon::PoseSample> poses;
  void Add(const daemon::PoseSample& s) {
    std::lock_guard<std::mutex> lock(mutex);
    poses.push_back(s);
  }
  std::size_t size() {
    std::lock_guard<std::mutex> lock(mutex);
    return poses.size();
  }
};

template <class Pred>
bool DaemonProcess::WaitStatus(Pred pred, double timeout_s, nlohmann::json* last) {
  const double end = NowS() + timeout_s;
  nlohmann::json s;
  while (NowS() < end) {
    s = Status();
    if (s.value("ok", false) && pred(s)) {
      if (last) *last = s;
      return true;
    }
    if (!running()) break;
    struct timespec ts{0, 100 * 1000 * 1000};
    nanosleep(&ts, nullptr);
  }
  if (last) *last = s;
  return false;
}

}  // namespace conetrack::tests
