// conetrack command registry.
//
// Purpose: the `conetrack` binary is one program with sub-commands
// (`conetrack eval`, `conetrack calib ...`, `conetrack fake-rig`, ...). Each
// sub-command lives in its own file tools/cmd_<name>.cc and registers itself
// with CONETRACK_COMMAND, so that modules can add commands without editing a
// shared dispatch table.
//
// Thread-safety: registration happens during static initialisation, before
// main(); lookups happen afterwards from the main thread only.
#pragma once

#include <functional>
#include <map>
#include <string>

namespace conetrack::tools {

// A sub-command receives argv with argv[0] set to "conetrack <name>".
using CommandFn = std::function<int(int argc, char** argv)>;

struct CommandInfo {
  CommandFn run;
  std::string summary;  // one line, shown by `conetrack help`
};

std::map<std::string, CommandInfo>& CommandRegistry();

struct CommandRegistrar {
  CommandRegistrar(const std::string& name, const std::string& summary, CommandFn fn) {
    CommandRegistry()[name] = CommandInfo{std::move(fn), summary};
  }
};

}  // namespace conetrack::tools

#define CONETRACK_COMMAND_CAT2(a, b) a##b
#define CONETRACK_COMMAND_CAT(a, b) CONETRACK_COMMAND_CAT2(a, b)
// CONETRACK_COMMAND("eval", "synthesise a motion, track it, report accuracy", RunEval);
#define CONETRACK_COMMAND(name, summary, fn)                                          \
  static ::conetrack::tools::CommandRegistrar CONETRACK_COMMAND_CAT(kRegistrar_, __LINE__)( \
      name, summary, fn)
