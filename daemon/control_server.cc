#include "daemon/control_server.h"

#include <fcntl.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <map>
#include <vector>

namespace conetrack::daemon {
namespace {
constexpr std::size_t kMaxLine = 64 * 1024;

bool MakeAddress(const std::string& path, sockaddr_un* addr, std::string* error) {
  std::memset(addr, 0, sizeof *addr);
  addr->sun_family = AF_UNIX;
  if (path.size() >= sizeof addr->sun_path) {
    *error = "control socket path too long (max " + std::to_string(sizeof addr->sun_path - 1) + " bytes): " + path;
    return false;
  }
  std::memcpy(addr->sun_path, path.c_str(), path.size() + 1);
  return true;
}
}  // namespace

ControlServer::~ControlServer() { Stop(); }

nlohmann::json ControlServer::Error(const std::string& message) {
  return nlohmann::json{{"ok", false}, {"error", message}};
}

nlohmann::json ControlServer::HandleLine(const std::string& line, const Handler& handler) {
  nlohmann::json request;
  try {
    request = nlohmann::json::parse(line);
  } catch (const nlohmann::json::exception& e) {
    return Error(std::string("malformed JSON request (") + e.what() +
                 "); send one object per line, e.g. {\"cmd\":\"status\"}");
  }
  if (!request.is_object()) return Error("a request must be a JSON object, e.g. {\"cmd\":\"status\"}");
  if (!request.contains("cmd") || !request["cmd"].is_string())
    return Error("missing string field 'cmd' (one of: status, record.start, record.stop, background.relearn, "
                 "tracker.reinit, config.reload)");
  try {
    nlohmann::json reply = handler(request);
    if (!reply.contains("ok")) reply["ok"] = true;
    if (request.contains("id")) reply["id"] = request["id"];
    return reply;
  } catch (const std::exception& e) {
    return Error(std::string("command '") + request["cmd"].get<std::string>() + "' failed: " + e.what());
  }
}

bool ControlServer::Start(const std::string& path, int mode, Handler handler, std::string* error) {
  path_ = path;
  handler_ = std::move(handler);
  sockaddr_un addr;
  if (!MakeAddress(path, &addr, error)) return false;
  struct stat st;
  if (lstat(path.c_str(), &st) == 0) {
    if (!S_ISSOCK(st.st_mode)) {
      *error = path + " exists and is not a socket; refusing to replace it (outputs.control.socket)";
      return false;
    }
    std::string ignored;
    std::string probe;
    if (ControlRequest(path, "{\"cmd\":\"status\"}", &probe, &ignored, 300)) {
      *error = path + ": another conetrackd answers on this control socket";
      return false;
    }
    unlink(path.c_str());  // stale socket of a dead daemon
  }
  listen_fd_ = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (listen_fd_ < 0 || bind(listen_fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 ||
      listen(listen_fd_, 8) != 0) {
    *error = "cannot create control socket " + path + ": " + std::strerror(errno) +
             " (does its folder exist and is it writable?)";
    if (listen_fd_ >= 0) close(listen_fd_);
    listen_fd_ = -1;
    return false;
  }
  chmod(path.c_str(), static_cast<mode_t>(mode));
  fcntl(listen_fd_, F_SETFL, O_NONBLOCK);
  if (pipe2(wake_fds_, O_NONBLOCK | O_CLOEXEC) != 0) {
    *error = std::string("pipe2(): ") + std::strerror(errno);
    return false;
  }
  stopping_ = false;
  thread_ = std::thread([this] { Run(); });
  return true;
}

void ControlServer::Run() {
  struct Conn {
    std::string in, out;
  };
  std::map<int, Conn> conns;
  std::vector<pollfd> fds;
  char buf[4096];
  while (!stopping_) {
    fds.clear();
    fds.push_back({wake_fds_[0], POLLIN, 0});
    fds.push_back({listen_fd_, POLLIN, 0});
    for (auto& [fd, c] : conns) fds.push_back({fd, static_cast<short>(POLLIN | (c.out.empty() ? 0 : POLLOUT)), 0});
    if (poll(fds.data(), fds.size(), 500) < 0 && errno != EINTR) break;
    if (fds[1].revents & POLLIN) {
      int fd;
      while ((fd = accept4(listen_fd_, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC)) >= 0) conns[fd] = Conn{};
    }
    for (std::size_t i = 2; i < fds.size(); ++i) {
      const int fd = fds[i].fd;
      Conn& c = conns[fd];
      bool keep = true;
      if (fds[i].revents & POLLIN) {
        ssize_t n = recv(fd, buf, sizeof buf, 0);
        if (n > 0) {
          c.in.append(buf, static_cast<std::size_t>(n));
          std::size_t nl;
          while ((nl = c.in.find('\n')) != std::string::npos) {
            std::string line = c.in.substr(0, nl);
            c.in.erase(0, nl + 1);
            if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
            c.out += HandleLine(line, handler_).dump() + "\n";
          }
          if (c.in.size() > kMaxLine) {
            c.out += Error("request line longer than 64 KiB").dump() + "\n";
            c.in.clear();
          }
        } else if (n == 0 || (errno != EAGAIN && errno != EINTR)) {
          keep = !c.out.empty() && n == 0;  // half-closed: still send the replies
          if (!c.in.empty() && n == 0) {  // last request without newline
            c.out += HandleLine(c.in, handler_).dump() + "\n";
            c.in.clear();
            keep = true;
          }
          if (n == 0) shutdown(fd, SHUT_RD);
        }
      } else if (fds[i].revents & (POLLERR | POLLNVAL)) {
        keep = false;
      }
      if (keep && !c.out.empty()) {
        ssize_t n = send(fd, c.out.data(), c.out.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
        if (n > 0) c.out.erase(0, static_cast<std::size_t>(n));
        else if (n < 0 && errno != EAGAIN) keep = false;
        if (c.out.empty() && (fds[i].revents & POLLHUP)) keep = false;
      } else if (c.out.empty() && (fds[i].revents & POLLHUP)) {
        keep = false;
      }
      if (!keep) {
        close(fd);
        conns.erase(fd);
      }
    }
  }
  for (auto& [fd, c] : conns) close(fd);
}

void ControlServer::Stop() {
  if (!thread_.joinable()) return;
  stopping_ = true;
  char b = 1;
  [[maybe_unused]] ssize_t n = write(wake_fds_[1], &b, 1);
  thread_.join();
  close(listen_fd_);
  close(wake_fds_[0]);
  close(wake_fds_[1]);
  listen_fd_ = -1;
  unlink(path_.c_str());
}

bool ControlRequest(const std::string& socket_path, const std::string& request_line, std::string* reply_line,
                    std::string* error, int timeout_ms) {
  sockaddr_un addr;
  if (!MakeAddress(socket_path, &addr, error)) return false;
  int fd = socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0 || connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    *error = "cannot connect to " + socket_path + ": " + std::strerror(errno) +
             " (is conetrackd running? is --socket right? do you have permission?)";
    if (fd >= 0) close(fd);
    return false;
  }
  std::string req = request_line;
  if (req.empty() || req.back() != '\n') req.push_back('\n');
  if (send(fd, req.data(), req.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(req.size())) {
    *error = std::string("send: ") + std::strerror(errno);
    close(fd);
    return false;
  }
  reply_line->clear();
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  char buf[4096];
  while (reply_line->find('\n') == std::string::npos) {
    const int left = static_cast<int>(
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now()).count());
    pollfd p{fd, POLLIN, 0};
    if (left <= 0 || poll(&p, 1, left) <= 0) {
      *error = "no reply from " + socket_path + " within " + std::to_string(timeout_ms) + " ms";
      close(fd);
      return false;
    }
    ssize_t n = recv(fd, buf, sizeof buf, 0);
    if (n <= 0) {
      *error = "connection closed by conetrackd before a reply";
      close(fd);
      return false;
    }
    reply_line->append(buf, static_cast<std::size_t>(n));
  }
  reply_line->resize(reply_line->find('\n'));
  close(fd);
  return true;
}

}  // namespace conetrack::daemon
