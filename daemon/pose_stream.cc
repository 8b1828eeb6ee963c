#include "daemon/pose_stream.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>

namespace conetrack::daemon {
namespace {
void SetNonBlocking(int fd) { fcntl(fd, F_SETFL, fcntl(fd, F_GETFL, 0) | O_NONBLOCK); }
}  // namespace

PoseStreamServer::~PoseStreamServer() { Stop(); }

bool PoseStreamServer::Start(const Options& options, std::string* error) {
  options_ = options;
  const std::string where = options.bind_address + ":" + std::to_string(options.port);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(options.port));
  if (inet_pton(AF_INET, options.bind_address.c_str(), &addr.sin_addr) != 1) {
    *error = "outputs.tcp.bind: '" + options.bind_address + "' is not an IPv4 address (e.g. 127.0.0.1 or 0.0.0.0)";
    return false;
  }
  listen_fd_ = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (listen_fd_ < 0) {
    *error = std::string("socket(): ") + std::strerror(errno);
    return false;
  }
  int one = 1;
  setsockopt(listen_fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  if (bind(listen_fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 || listen(listen_fd_, 16) != 0) {
    *error = "cannot listen on " + where + ": " + std::strerror(errno) +
             " (another conetrackd running? choose outputs.tcp.port)";
    close(listen_fd_);
    listen_fd_ = -1;
    return false;
  }
  SetNonBlocking(listen_fd_);
  socklen_t len = sizeof addr;
  getsockname(listen_fd_, reinterpret_cast<sockaddr*>(&addr), &len);
  port_ = ntohs(addr.sin_port);
  if (pipe2(wake_fds_, O_NONBLOCK | O_CLOEXEC) != 0) {
    *error = std::string("pipe2(): ") + std::strerror(errno);
    return false;
  }
  stopping_ = false;
  thread_ = std::thread([this] { Run(); });
  return true;
}

void PoseStreamServer::SetHello(std::string line) {
  std::lock_guard<std::mutex> lock(mutex_);
  hello_ = std::make_shared<const std::string>(std::move(line));
}

void PoseStreamServer::Publish(std::string line) {
  auto msg = std::make_shared<const std::string>(std::move(line));
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++published_;
    for (auto& c : clients_) {
      if (static_cast<int>(c->queue.size()) >= options_.client_queue) {
        ++c->dropped;
        ++c->dropped_unreported;
      } else {
        c->queue.push_back(msg);
      }
    }
  }
  Wake();
}

void PoseStreamServer::Wake() {
  if (wake_fds_[1] >= 0) {
    char b = 1;
    [[maybe_unused]] ssize_t n = write(wake_fds_[1], &b, 1);  // EAGAIN: a wake-up is pending anyway
  }
}

void PoseStreamServer::AcceptClients() {
  for (;;) {
    sockaddr_in peer{};
    socklen_t len = sizeof peer;
    int fd = accept4(listen_fd_, reinterpret_cast<sockaddr*>(&peer), &len, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) return;
    int one = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    // Bound what the kernel buffers for one client (~20 messages; Linux
    // doubles the value): beyond, messages wait in the client's own queue and
    // are dropped and counted there, so a stalled client is noticed in
    // seconds rather than after megabytes of autotuned socket buffer.
    const int sndbuf = 32 * 1024;
    setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &sndbuf, sizeof sndbuf);
    auto c = std::make_unique<Client>();
    c->fd = fd;
    char ip[INET_ADDRSTRLEN] = "?";
    inet_ntop(AF_INET, &peer.sin_addr, ip, sizeof ip);
    c->peer = std::string(ip) + ":" + std::to_string(ntohs(peer.sin_port));
    std::lock_guard<std::mutex> lock(mutex_);
    if (hello_) c->queue.push_back(hello_);
    clients_.push_back(std::move(c));
    ++clients_total_;
  }
}

bool PoseStreamServer::Flush(Client* c) {
  while (!c->queue.empty()) {
    const std::string& m = *c->queue.front();
    ssize_t n = send(c->fd, m.data() + c->offset, m.size() - c->offset, MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n < 0) {
      if (errno == EAGAIN || errno == EWOULDBLOCK) return true;
      if (errno == EINTR) continue;
      return false;  // EPIPE, ECONNRESET: the client is gone
    }
    c->offset += static_cast<std::size_t>(n);
    if (c->offset == m.size()) {
      c->queue.pop_front();
      c->offset = 0;
      ++c->sent;
      if (c->dropped_unreported > 0 && c->queue.empty()) {
        c->queue.push_back(std::make_shared<const std::string>(
            "{\"type\":\"dropped\",\"protocol\":1,\"count\":" + std::to_string(c->dropped_unreported) +
            ",\"total\":" + std::to_string(c->dropped) + "}\n"));
        c->dropped_unreported = 0;
      }
    }
  }
  return true;
}

void PoseStreamServer::Run() {
  std::vector<pollfd> fds;
  char buf[4096];
  while (!stopping_) {
    fds.clear();
    fds.push_back({wake_fds_[0], POLLIN, 0});
    fds.push_back({listen_fd_, POLLIN, 0});
    {
      std::lock_guard<std::mutex> lock(mutex_);
      for (auto& c : clients_) {
        fds.push_back({c->fd, static_cast<short>(POLLIN | (c->queue.empty() ? 0 : POLLOUT)), 0});
      }
    }
    int r = poll(fds.data(), fds.size(), 200);
    if (r < 0 && errno != EINTR) break;
    if (fds[0].revents & POLLIN) {
      while (read(wake_fds_[0], buf, sizeof buf) > 0) {
      }
    }
    if (fds[1].revents & POLLIN) AcceptClients();
    std::lock_guard<std::mutex> lock(mutex_);
    for (std::size_t i = 2; i < fds.size(); ++i) {
      Client* c = nullptr;
      for (auto& cc : clients_) {
        if (cc->fd == fds[i].fd) c = cc.get();
      }
      if (!c) continue;
      bool keep = true;
      if (fds[i].revents & (POLLERR | POLLHUP | POLLNVAL)) keep = false;
      if (keep && (fds[i].revents & POLLIN)) {
        ssize_t n = recv(c->fd, buf, sizeof buf, MSG_DONTWAIT);  // clients send nothing we need
        if (n == 0 || (n < 0 && errno != EAGAIN && errno != EINTR)) keep = false;
      }
      if (keep) keep = Flush(c);
      if (!keep) c->fd = -c->fd - 1;  // mark for removal
    }
    for (auto it = clients_.begin(); it != clients_.end();) {
      if ((*it)->fd < 0) {
        close(-(*it)->fd - 1);
        dropped_gone_ += (*it)->dropped;
        it = clients_.erase(it);
      } else {
        ++it;
      }
    }
  }
}

void PoseStreamServer::Stop(const std::string& bye_line, int linger_ms) {
  if (!thread_.joinable()) return;
  if (!bye_line.empty()) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      auto msg = std::make_shared<const std::string>(bye_line);
      for (auto& c : clients_) c->queue.push_back(msg);  // past the bound: the last word
    }
    Wake();
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(linger_ms);
    while (std::chrono::steady_clock::now() < deadline) {
      bool pending = false;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        for (auto& c : clients_) pending |= !c->queue.empty();
      }
      if (!pending) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  }
  stopping_ = true;
  Wake();
  thread_.join();
  std::lock_guard<std::mutex> lock(mutex_);
  for (auto& c : clients_) {
    shutdown(c->fd, SHUT_RDWR);
    close(c->fd);
  }
  clients_.clear();
  close(listen_fd_);
  close(wake_fds_[0]);
  close(wake_fds_[1]);
  listen_fd_ = wake_fds_[0] = wake_fds_[1] = -1;
}

PoseStreamServer::Stats PoseStreamServer::GetStats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  Stats s;
  s.port = port_;
  s.published = published_;
  s.clients_total = clients_total_;
  s.dropped_total = dropped_gone_;
  for (const auto& c : clients_) {
    s.clients.push_back({c->peer, c->sent, c->dropped, static_cast<int>(c->queue.size())});
    s.dropped_total += c->dropped;
  }
  return s;
}

}  // namespace conetrack::daemon
