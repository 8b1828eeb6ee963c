// `conetrack ctl`: the client of conetrackd's control API and pose stream.
//   conetrack ctl [--socket PATH] status|record-start NAME|record-stop|relearn|reinit|reload|help|raw JSON
//   conetrack ctl stream [--host H] [--port P] [--count N] [--raw]
#include <arpa/inet.h>
#include <netdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "command.h"
#include "daemon/config.h"
#include "daemon/console.h"
#include "daemon/control_server.h"
#include "daemon/pose_message.h"

namespace {

const char kUsage[] =
    "usage: conetrack ctl [--socket PATH] COMMAND\n"
    "  status                 daemon status (JSON; --line for one status line)\n"
    "  record-start NAME      start recording session NAME (--poses-only: no raw frames)\n"
    "  record-stop            stop the recording\n"
    "  relearn                learn the background again (empty the scene first; video cameras: from their\n"
    "                         background files)\n"
    "  reinit                 re-initialise the tracker\n"
    "  reload                 re-read the configuration file\n"
    "  help                   the daemon's command list\n"
    "  raw JSON               send one JSON request as is, e.g. '{\"cmd\":\"status\"}'\n"
    "  stream [--host H] [--port P] [--count N] [--raw]\n"
    "                         read the TCP pose stream (default 127.0.0.1:7400); prints one summary\n"
    "                         line per pose (--raw: the JSON lines as received)\n"
    "--socket: the control socket (default: as conetrackd computes it: $RUNTIME_DIRECTORY/control.sock,\n"
    "          $XDG_RUNTIME_DIR/conetrackd.sock, /tmp/conetrackd-UID.sock; /run/conetrackd/control.sock under systemd)\n";

int Stream(int argc, char** argv, int i) {
  std::string host = "127.0.0.1";
  int port = 7400;
  long count = -1;
  bool raw = false;
  for (; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--host" && i + 1 < argc) host = argv[++i];
    else if (a == "--port" && i + 1 < argc) port = std::atoi(argv[++i]);
    else if (a == "--count" && i + 1 < argc) count = std::atol(argv[++i]);
    else if (a == "--raw") raw = true;
    else { std::fprintf(stderr, "conetrack ctl stream: unknown option '%s'\n%s", a.c_str(), kUsage); return 2; }
  }
  addrinfo hints{}, *res = nullptr;
  hints.ai_family = AF_INET;
  hints.ai_socktype = SOCK_STREAM;
  if (getaddrinfo(host.c_str(), std::to_string(port).c_str(), &hints, &res) != 0 || !res) {
    std::fprintf(stderr, "conetrack ctl stream: cannot resolve '%s'\n", host.c_str());
    return 1;
  }
  int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (connect(fd, res->ai_addr, res->ai_addrlen) != 0) {
    std::fprintf(stderr, "conetrack ctl stream: cannot connect to %s:%d: %s (is conetrackd running? outputs.tcp.port?)\n",
                 host.c_str(), port, std::strerror(errno));
    freeaddrinfo(res);
    return 1;
  }
  freeaddrinfo(res);
  std::string buf;
  char tmp[65536];
  long poses = 0;
  uint64_t last_frame = 0;
  bool have_last = false;
  for (;;) {
    ssize_t n = recv(fd, tmp, sizeof tmp, 0);
    if (n <= 0) { std::fprintf(stderr, "conetrack ctl stream: connection closed by conetrackd\n"); break; }
    buf.append(tmp, static_cast<std::size_t>(n));
    std::size_t nl;
    while ((nl = buf.find('\n')) != std::string::npos) {
      const std::string line = buf.substr(0, nl);
      buf.erase(0, nl + 1);
      if (raw) { std::printf("%s\n", line.c_str()); }
      nlohmann::json j = nlohmann::json::parse(line, nullptr, false);
      if (j.is_discarded()) { std::fprintf(stderr, "conetrack ctl stream: malformed line: %.80s\n", line.c_str()); continue; }
      const std::string type = j.value("type", "");
      if (type == "pose") {
        conetrack::daemon::PoseSample s;
        std::string err;
        if (!conetrack::daemon::DecodePose(line, &s, &err)) { std::fprintf(stderr, "bad pose message: %s\n", err.c_str()); continue; }
        const long gap = have_last ? static_cast<long>(s.frame - last_frame) - 1 : 0;
        last_frame = s.frame;
        have_last = true;
        if (!raw) {
          std::printf("frame %6llu  %-14s rms %5.2f px  it %2d  cams %d/%d  root (%.3f %.3f %.3f) m",
                      static_cast<unsigned long long>(s.frame), conetrack::daemon::TrackStatusName(s.status), s.rms_px,
                      s.iterations, s.cameras_used, s.cameras_total, s.params.size() > 5 ? s.params[3] : 0.0,
                      s.params.size() > 5 ? s.params[4] : 0.0, s.params.size() > 5 ? s.params[5] : 0.0);
          if (s.ground_truth_error_mm >= 0) std::printf("  vs truth %.1f mm", s.ground_truth_error_mm);
          if (gap > 0) std::printf("  (%ld frame sets not seen)", gap);
          std::printf("\n");
        }
        if (count > 0 && ++poses >= count) { close(fd); return 0; }
      } else if (!raw) {
        const std::string what = type == "hello" ? "connected (protocol " + j["protocol"].dump() + ")" : line;
        std::printf("%s: %s\n", type.c_str(), what.c_str());
      }
      std::fflush(stdout);
      if (type == "bye") { close(fd); return 0; }
    }
  }
  close(fd);
  return count > 0 ? 1 : 0;
}

int RunCtl(int argc, char** argv) {
  std::string socket_path;
  int i = 1;
  for (; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") { std::fputs(kUsage, stdout); return 0; }
    if (a == "--socket" && i + 1 < argc) { socket_path = argv[++i]; continue; }
    break;
  }
  if (i >= argc) { std::fputs(kUsage, stderr); return 2; }
  const std::string cmd = argv[i++];
  if (cmd == "stream") return Stream(argc, argv, i);
  if (socket_path.empty()) socket_path = conetrack::daemon::LoadDefaultConfig().ControlSocketPath();
  nlohmann::json req;
  bool line = false;
  if (cmd == "status") { req = {{"cmd", "status"}}; line = i < argc && std::string(argv[i]) == "--line"; }
  else if (cmd == "record-start") {
    if (i >= argc) { std::fprintf(stderr, "conetrack ctl record-start: needs a session name\n"); return 2; }
    req = {{"cmd", "record.start"}, {"name", argv[i++]}};
    if (i < argc && std::string(argv[i]) == "--poses-only") req["raw_frames"] = false;
  } else if (cmd == "record-stop") req = {{"cmd", "record.stop"}};
  else if (cmd == "relearn") req = {{"cmd", "background.relearn"}};
  else if (cmd == "reinit") req = {{"cmd", "tracker.reinit"}};
  else if (cmd == "reload") req = {{"cmd", "config.reload"}};
  else if (cmd == "help") req = {{"cmd", "help"}};
  else if (cmd == "raw") {
    if (i >= argc) { std::fprintf(stderr, "conetrack ctl raw: needs a JSON request\n"); return 2; }
    std::string reply, error;
    if (!conetrack::daemon::ControlRequest(socket_path, argv[i], &reply, &error)) {
      std::fprintf(stderr, "conetrack ctl: %s\n", error.c_str());
      return 1;
    }
    std::printf("%s\n", reply.c_str());
    return nlohmann::json::parse(reply, nullptr, false).value("ok", false) ? 0 : 1;
  } else { std::fprintf(stderr, "conetrack ctl: unknown command '%s'\n%s", cmd.c_str(), kUsage); return 2; }
  std::string reply, error;
  if (!conetrack::daemon::ControlRequest(socket_path, req.dump(), &reply, &error)) {
    std::fprintf(stderr, "conetrack ctl: %s\n", error.c_str());
    return 1;
  }
  nlohmann::json j = nlohmann::json::parse(reply, nullptr, false);
  if (j.is_discarded()) { std::fprintf(stderr, "conetrack ctl: malformed reply: %s\n", reply.c_str()); return 1; }
  if (!j.value("ok", false)) { std::fprintf(stderr, "conetrack ctl: error: %s\n", j.value("error", reply).c_str()); return 1; }
  if (line) std::printf("%s\n", conetrack::daemon::FormatStatusLine(j).c_str());
  else std::printf("%s\n", j.dump(2).c_str());
  return 0;
}

}  // namespace

CONETRACK_COMMAND("ctl", "control a running conetrackd (status, recording, relearn, reinit, reload) or read its pose stream", RunCtl);
