#include "daemon/pose_stream.h"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <thread>

#include "daemon/control_server.h"

namespace conetrack::daemon {
namespace {

int Connect(int port, int rcvbuf = 0) {
  int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (rcvbuf) setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  EXPECT_EQ(connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  return fd;
}

// Reads lines until `want` lines or timeout.
std::vector<std::string> ReadLines(int fd, std::size_t want, int timeout_ms) {
  std::vector<std::string> lines;
  std::string buf;
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  char tmp[65536];
  while (lines.size() < want && std::chrono::steady_clock::now() < end) {
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, 50) <= 0) continue;
    ssize_t n = recv(fd, tmp, sizeof tmp, 0);
    if (n <= 0) break;
    buf.append(tmp, static_cast<std::size_t>(n));
    std::size_t nl;
    while ((nl = buf.find('\n')) != std::string::npos) {
      lines.push_back(buf.substr(0, nl));
      buf.erase(0, nl + 1);
    }
  }
  return lines;
}

void WaitClients(const PoseStreamServer& s, std::size_t n) {
  for (int i = 0; i < 200 && s.GetStats().clients.size() < n; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  ASSERT_EQ(s.GetStats().clients.size(), n);
}

TEST(PoseStream, HelloThenMessagesInOrderToSeveralClients) {
  PoseStreamServer s;
  std::string err;
  ASSERT_TRUE(s.Start({"127.0.0.1", 0, 64}, &err)) << err;
  ASSERT_GT(s.port(), 0);
  s.SetHello("{\"type\":\"hello\"}\n");
  int a = Connect(s.port()), b = Connect(s.port());
  WaitClients(s, 2);
  for (int i = 0; i < 50; ++i) s.Publish("{\"frame\":" + std::to_string(i) + "}\n");
  for (int fd : {a, b}) {
    auto lines = ReadLines(fd, 51, 3000);
    ASSERT_EQ(lines.size(), 51u);
    EXPECT_EQ(lines[0], "{\"type\":\"hello\"}");
    for (int i = 0; i < 50; ++i) EXPECT_EQ(lines[i + 1], "{\"frame\":" + std::to_string(i) + "}");
    close(fd);
  }
  s.Stop();
}

TEST(PoseStream, SlowClientIsDroppedAloneAndPublishNeverBlocks) {
  PoseStreamServer s;
  std::string err;
  ASSERT_TRUE(s.Start({"127.0.0.1", 0, 64}, &err)) << err;
  int slow = Connect(s.port(), 4096);  // never reads
  int fast = Connect(s.port());
  WaitClients(s, 2);
  const std::string big(16000, 'x');
  std::thread reader([&] {
    auto lines = ReadLines(fast, 1000, 20000);
    EXPECT_EQ(lines.size(), 1000u);
  });
  const auto t0 = std::chrono::steady_clock::now();
  double worst_ms = 0;
  for (int i = 0; i < 1000; ++i) {
    const auto a = std::chrono::steady_clock::now();
    s.Publish("{\"frame\":" + std::to_string(i) + ",\"pad\":\"" + big + "\"}\n");
    worst_ms = std::max(worst_ms, std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - a).count());
    std::this_thread::sleep_for(std::chrono::milliseconds(1));  // ~30 MB/s, a fast reader keeps up
  }
  const double total_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  reader.join();
  auto st = s.GetStats();
  ASSERT_EQ(st.clients.size(), 2u);
  uint64_t slow_dropped = 0, fast_dropped = 0;
  for (const auto& c : st.clients) {
    if (c.dropped > 0) slow_dropped += c.dropped; else fast_dropped += c.dropped;
  }
  EXPECT_GT(slow_dropped, 300u);  // 16 MB cannot fit in the socket buffers + 64 messages
  EXPECT_EQ(fast_dropped, 0u);
  EXPECT_LT(worst_ms, 50.0);  // generous: Publish takes microseconds; a blocking send would take forever
  EXPECT_LT(total_ms, 15000.0);
  close(slow);
  close(fast);
  s.Stop();
}

TEST(PoseStream, DeadClientIsRemovedAndByeIsSent) {
  PoseStreamServer s;
  std::string err;
  ASSERT_TRUE(s.Start({"127.0.0.1", 0, 16}, &err)) << err;
  int dead = Connect(s.port());
  int live = Connect(s.port());
  WaitClients(s, 2);
  close(dead);
  for (int i = 0; i < 100; ++i) {
    s.Publish("{\"frame\":" + std::to_string(i) + "}\n");
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  auto lines = ReadLines(live, 100, 3000);
  EXPECT_EQ(lines.size(), 100u);
  WaitClients(s, 1);
  std::thread stopper([&] { s.Stop("{\"type\":\"bye\"}\n"); });
  auto rest = ReadLines(live, 1, 3000);
  stopper.join();
  ASSERT_EQ(rest.size(), 1u);
  EXPECT_EQ(rest[0], "{\"type\":\"bye\"}");
  close(live);
}

TEST(PoseStream, BindErrorIsClear) {
  PoseStreamServer a, b;
  std::string err;
  ASSERT_TRUE(a.Start({"127.0.0.1", 0, 16}, &err)) << err;
  EXPECT_FALSE(b.Start({"127.0.0.1", a.port(), 16}, &err));
  EXPECT_NE(err.find("cannot listen on 127.0.0.1:" + std::to_string(a.port())), std::string::npos) << err;
  EXPECT_FALSE(b.Start({"localhost-ish", 7400, 16}, &err));
  EXPECT_NE(err.find("outputs.tcp.bind"), std::string::npos) << err;
  a.Stop();
}

TEST(ControlServer, RepliesAndSurvivesBadRequests) {
  const std::string path = "/tmp/ctrk_ctl_test_" + std::to_string(getpid()) + ".sock";
  ControlServer server;
  std::string err;
  int calls = 0;
  ASSERT_TRUE(server.Start(path, 0600, [&](const nlohmann::json& r) {
    ++calls;
    if (r["cmd"] == "boom") throw std::runtime_error("kaboom");
    return nlohmann::json{{"echo", r["cmd"]}};
  }, &err)) << err;
  std::string reply;
  ASSERT_TRUE(ControlRequest(path, "{\"cmd\":\"status\",\"id\":7}", &reply, &err)) << err;
  auto j = nlohmann::json::parse(reply);
  EXPECT_EQ(j["ok"], true);
  EXPECT_EQ(j["echo"], "status");
  EXPECT_EQ(j["id"], 7);
  for (const char* bad : {"{\"cmd\":", "[1,2]", "{\"command\":\"status\"}", "{\"cmd\":5}"}) {
    ASSERT_TRUE(ControlRequest(path, bad, &reply, &err)) << err;
    j = nlohmann::json::parse(reply);
    EXPECT_EQ(j["ok"], false) << bad;
    EXPECT_FALSE(j["error"].get<std::string>().empty());
  }
  ASSERT_TRUE(ControlRequest(path, "{\"cmd\":\"boom\"}", &reply, &err)) << err;
  j = nlohmann::json::parse(reply);
  EXPECT_EQ(j["ok"], false);
  EXPECT_NE(j["error"].get<std::string>().find("kaboom"), std::string::npos);
  ASSERT_TRUE(ControlRequest(path, "{\"cmd\":\"again\"}", &reply, &err)) << err;  // still alive
  EXPECT_EQ(nlohmann::json::parse(reply)["ok"], true);
  EXPECT_EQ(calls, 3);
  // A second server on the same live socket refuses to steal it.
  ControlServer other;
  EXPECT_FALSE(other.Start(path, 0600, [](const nlohmann::json&) { return nlohmann::json{}; }, &err));
  EXPECT_NE(err.find("another conetrackd"), std::string::npos) << err;
  server.Stop();
  EXPECT_FALSE(ControlRequest(path, "{\"cmd\":\"status\"}", &reply, &err));
  EXPECT_NE(err.find("is conetrackd running"), std::string::npos) << err;
}

}  // namespace
}  // namespace conetrack::daemon
