#include "tests/daemon_harness.h"

#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "daemon/control_server.h"

namespace conetrack::tests {

namespace {
std::string PathFromEnv(const char* var, const char* compiled) {
  const char* v = std::getenv(var);
  return v && *v ? v : compiled;
}
struct stat StatOf(const std::string& path) {
  struct stat st{};
  if (stat(path.c_str(), &st) != 0) st = {};
  return st;
}
// Written by a forked child whose execv failed (the parent sees exit code 127).
void ExecFailed(const char* path) {
  const std::string msg = std::string("daemon test harness: cannot execute ") + path + ": " + std::strerror(errno) +
                          " (was the binary being relinked by a build in the same build directory?)\n";
  if (write(2, msg.data(), msg.size()) < 0) {}
}
}  // namespace

std::string ConetrackdPath() { return PathFromEnv("CONETRACK_TEST_CONETRACKD", CONETRACKD_PATH); }
std::string ConetrackPath() { return PathFromEnv("CONETRACK_TEST_CONETRACK", CONETRACK_PATH); }

BinaryStamp::BinaryStamp() {
  for (const std::string& p : {ConetrackdPath(), ConetrackPath()}) {
    const struct stat st = StatOf(p);
    paths_.push_back(p);
    stamps_.push_back(std::to_string(st.st_ino) + ":" + std::to_string(st.st_size) + ":" +
                      std::to_string(st.st_mtim.tv_sec) + "." + std::to_string(st.st_mtim.tv_nsec));
  }
}

std::string BinaryStamp::Changes() const {
  std::string out;
  const BinaryStamp now;
  // A binary older than a library it links was not relinked after a change
  // (a build of only the other binary): conetrackd and conetrack then run
  // different tracker code and a replay need not reproduce the live poses.
  const bool overridden = std::getenv("CONETRACK_TEST_CONETRACKD") || std::getenv("CONETRACK_TEST_CONETRACK");
  std::string libs = overridden ? "" : CONETRACK_LIBS;
  for (std::size_t b = 0; b <= libs.size();) {
    const std::size_t e = std::min(libs.find(':', b), libs.size());
    const std::string lib = libs.substr(b, e - b);
    b = e + 1;
    const struct stat ls = StatOf(lib);
    for (const std::string& p : paths_) {
      const struct stat ps = StatOf(p);
      if (lib.empty() || ls.st_mtime == 0 || ps.st_mtime == 0) continue;
      if (ls.st_mtim.tv_sec > ps.st_mtim.tv_sec ||
          (ls.st_mtim.tv_sec == ps.st_mtim.tv_sec && ls.st_mtim.tv_nsec > ps.st_mtim.tv_nsec))
        out += "NOTE: " + lib + " is newer than " + p + " (a stale binary: rebuild both conetrackd and conetrack). ";
    }
  }
  for (std::size_t i = 0; i < paths_.size(); ++i) {
    if (now.stamps_[i] != stamps_[i])
      out += "NOTE: " + paths_[i] + " was rebuilt or replaced while the test ran (inode:size:mtime " + stamps_[i] +
             " -> " + now.stamps_[i] + "); the recording and the replay may come from different builds. ";
  }
  return out;
}

double NowS() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<double>(ts.tv_sec) + ts.tv_nsec * 1e-9;
}

bool WaitFor(const std::function<bool()>& pred, double timeout_s) {
  const double end = NowS() + timeout_s;
  while (NowS() < end) {
    if (pred()) return true;
    usleep(50000);
  }
  return pred();
}

TempDir::TempDir(const std::string& tag) {
  const char* t = std::getenv("TMPDIR");
  std::string tmpl = std::string(t && *t ? t : "/tmp") + "/conetrack-" + tag + "-XXXXXX";
  std::vector<char> buf(tmpl.begin(), tmpl.end());
  buf.push_back('\0');
  if (!mkdtemp(buf.data())) std::abort();
  path_ = buf.data();
}

TempDir::~TempDir() {
  if (std::getenv("CONETRACK_KEEP_TEST_DIRS")) return;
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
}

std::string TestRigYaml(const std::string& dir, const TestRig& r) {
  std::ostringstream y;
  y << "rig:\n  simulation:\n    width: " << r.width << "\n    height: " << r.height << "\n"
    << "trigger:\n  fps: " << r.fps << "\n  realtime: " << (r.realtime ? "true" : "false") << "\n"
    << "tracker:\n  max_iterations: " << r.max_iterations << "\n  init: " << r.init << "\n"
    << "pipeline:\n  queue_depth: " << r.queue_depth << "\n"
    << "outputs:\n  tcp:\n    port: 0\n    client_queue: " << r.client_queue << "\n"
    << "  control:\n    socket: " << dir << "/control.sock\n"
    << "recording:\n  directory: " << (r.recording_dir.empty() ? dir + "/sessions" : r.recording_dir) << "\n"
    << "  chunk_frames: " << r.chunk_frames << "\n  min_free_mb: " << r.min_free_mb << "\n";
  return y.str();
}

void WriteFile(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

DaemonProcess::~DaemonProcess() {
  if (pid_ > 0 && running()) {
    kill(pid_, SIGKILL);
    Wait(5);
  }
}

bool DaemonProcess::Start(const std::string& dir, const std::vector<std::string>& args,
                          const std::map<std::string, std::string>& env) {
  log_ = dir + "/conetrackd.log";
  socket_ = dir + "/control.sock";
  pid_ = fork();
  if (pid_ < 0) return false;
  if (pid_ == 0) {
    int fd = open(log_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(fd, 1);
    dup2(fd, 2);
    for (const auto& [k, v] : env) setenv(k.c_str(), v.c_str(), 1);
    if (chdir(dir.c_str()) != 0) _exit(126);
    std::vector<std::string> a = {ConetrackdPath()};
    a.insert(a.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& s : a) argv.push_back(s.data());
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    ExecFailed(argv[0]);
    _exit(127);
  }
  exit_code_ = -1;
  return true;
}

bool DaemonProcess::running() {
  if (pid_ <= 0 || exit_code_ >= 0) return false;
  int st = 0;
  const pid_t r = waitpid(pid_, &st, WNOHANG);
  if (r == pid_) {
    exit_code_ = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
    return false;
  }
  return true;
}

int DaemonProcess::Wait(double timeout_s) {
  const double end = NowS() + timeout_s;
  while (running()) {
    if (NowS() > end) return -1;
    usleep(20000);
  }
  return exit_code_;
}

void DaemonProcess::Signal(int sig) {
  if (running()) kill(pid_, sig);
}

bool DaemonProcess::WaitControl(double timeout_s) {
  const double end = NowS() + timeout_s;
  while (NowS() < end && running()) {
    if (Status().value("ok", false)) return true;
    usleep(100000);
  }
  return false;
}

nlohmann::json DaemonProcess::CommandLine(const std::string& line) {
  std::string reply, error;
  if (!daemon::ControlRequest(socket_, line, &reply, &error, 10000))
    return {{"ok", false}, {"error", "transport: " + error}};
  nlohmann::json j = nlohmann::json::parse(reply, nullptr, false);
  if (j.is_discarded()) return {{"ok", false}, {"error", "transport: malformed reply: " + reply}};
  return j;
}

nlohmann::json DaemonProcess::Command(const nlohmann::json& request) { return CommandLine(request.dump()); }

int DaemonProcess::stream_port() {
  const nlohmann::json s = Status();
  if (!s.value("ok", false) || !s.contains("stream")) return -1;
  return s["stream"].value("port", -1);
}

std::string DaemonProcess::Log() const { return ReadFile(log_); }

LineClient::~LineClient() { Close(); }

void LineClient::Close() {
  if (fd_ >= 0) close(fd_);
  fd_ = -1;
}

bool LineClient::Connect(int port, int rcvbuf) {
  fd_ = socket(AF_INET, SOCK_STREAM, 0);
  if (rcvbuf > 0) setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    Close();
    return false;
  }
  return true;
}

bool LineClient::ReadLine(std::string* line, int timeout_ms) {
  const double end = NowS() + timeout_ms * 1e-3;
  for (;;) {
    const std::size_t nl = buffer_.find('\n');
    if (nl != std::string::npos) {
      *line = buffer_.substr(0, nl);
      buffer_.erase(0, nl + 1);
      return true;
    }
    const int left = static_cast<int>((end - NowS()) * 1000);
    if (left <= 0 || fd_ < 0) return false;
    pollfd p{fd_, POLLIN, 0};
    if (poll(&p, 1, left) <= 0) return false;
    char buf[65536];
    const ssize_t n = recv(fd_, buf, sizeof buf, 0);
    if (n <= 0) return false;
    buffer_.append(buf, static_cast<std::size_t>(n));
  }
}

NotifyListener::NotifyListener(const std::string& path) : path_(path) {
  fd_ = socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::strncpy(a.sun_path, path.c_str(), sizeof a.sun_path - 1);
  unlink(path.c_str());
  if (bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    close(fd_);
    fd_ = -1;
  }
}

NotifyListener::~NotifyListener() {
  if (fd_ >= 0) close(fd_);
  unlink(path_.c_str());
}

std::string NotifyListener::Receive(int timeout_ms) {
  if (fd_ < 0) return "";
  pollfd p{fd_, POLLIN, 0};
  if (poll(&p, 1, timeout_ms) <= 0) return "";
  char buf[4096];
  const ssize_t n = recv(fd_, buf, sizeof buf, 0);
  return n > 0 ? std::string(buf, static_cast<std::size_t>(n)) : "";
}

int RunProgram(const std::vector<std::string>& argv_in, std::string* output, double timeout_s) {
  int pipefd[2];
  if (pipe(pipefd) != 0) return -1;
  const pid_t pid = fork();
  if (pid == 0) {
    dup2(pipefd[1], 1);
    dup2(pipefd[1], 2);
    close(pipefd[0]);
    std::vector<std::string> a = argv_in;
    std::vector<char*> argv;
    for (auto& s : a) argv.push_back(s.data());
    argv.push_back(nullptr);
    execvp(argv[0], argv.data());
    ExecFailed(argv[0]);
    _exit(127);
  }
  close(pipefd[1]);
  output->clear();
  const double end = NowS() + timeout_s;
  bool timed_out = false;
  for (;;) {
    const int left = static_cast<int>((end - NowS()) * 1000);
    if (left <= 0) {
      timed_out = true;
      kill(pid, SIGKILL);
      break;
    }
    pollfd p{pipefd[0], POLLIN, 0};
    if (poll(&p, 1, left) <= 0) continue;
    char buf[8192];
    const ssize_t n = read(pipefd[0], buf, sizeof buf);
    if (n <= 0) break;
    output->append(buf, static_cast<std::size_t>(n));
  }
  close(pipefd[0]);
  int st = 0;
  waitpid(pid, &st, 0);
  if (timed_out) return -1;
  return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
}

}  // namespace conetrack::tests
