// systemd notify protocol (sd_notify(3)), implemented directly.
//
// Purpose: tells the service manager that conetrackd is ready (READY=1), what
// it is doing (STATUS=...), that it is alive (WATCHDOG=1) and that it is
// stopping (STOPPING=1). Messages are datagrams on the AF_UNIX socket named by
// $NOTIFY_SOCKET (a path, or '@' for the abstract namespace). Without
// NOTIFY_SOCKET every call is a no-op returning false, so the daemon runs the
// same outside systemd. WatchdogInterval() reads $WATCHDOG_USEC (and checks
// $WATCHDOG_PID when set) and returns half of it: the ping period to use.
//
// Thread-safety: Notify() may be called from any thread (one sendto each).
#pragma once

#include <cstdint>
#include <string>

namespace conetrack::daemon {

class Notifier {
 public:
  Notifier();  // reads NOTIFY_SOCKET
  ~Notifier();
  bool enabled() const { return fd_ >= 0; }
  // Sends one datagram ("READY=1\nSTATUS=..."). False when disabled or on error.
  bool Notify(const std::string& message) const;
  bool Ready(const std::string& status) const { return Notify("READY=1\nSTATUS=" + status); }
  bool Status(const std::string& status) const { return Notify("STATUS=" + status); }
  bool Watchdog() const { return Notify("WATCHDOG=1"); }
  bool Stopping(const std::string& status) const { return Notify("STOPPING=1\nSTATUS=" + status); }
  // Ping period in microseconds (half of WATCHDOG_USEC), 0 when no watchdog.
  static uint64_t WatchdogIntervalUs();

 private:
  int fd_ = -1;
  std::string address_;
};

}  // namespace conetrack::daemon
