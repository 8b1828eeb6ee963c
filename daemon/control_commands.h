// The control API's command table (protocol in daemon/README.md, "Control API").
//
//   {"cmd": "status"}                          everything a status line needs, as JSON
//   {"cmd": "record.start", "name": "take1"}   start a named recording session
//   {"cmd": "record.stop"}                     stop it (flushed and closed)
//   {"cmd": "background.relearn"}              learn the empty scene again from the next frame sets
//   {"cmd": "tracker.reinit"}                  forget the track; re-initialise from the silhouettes
//   {"cmd": "config.reload"}                   re-read the configuration file, apply what can change live
//   {"cmd": "help"}                            the list of commands and their fields
// Every request may carry "id" (echoed). Unknown commands, unknown or
// missing fields and wrong types get {"ok": false, "error": "..."}.
// Thread-safety: the handler runs on the control server's thread and calls
// the Pipeline's thread-safe command methods.
#pragma once

#include <functional>
#include <nlohmann/json.hpp>
#include <string>

#include "daemon/control_server.h"
#include "daemon/pipeline.h"

namespace conetrack::daemon {

// reload: re-reads the configuration and returns the Pipeline::Reload() reply
// (or throws ConfigError, reported to the client; the daemon keeps the old one).
ControlServer::Handler MakeControlHandler(Pipeline* pipeline, std::function<nlohmann::json()> reload);

}  // namespace conetrack::daemon
