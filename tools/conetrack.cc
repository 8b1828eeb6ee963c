// `conetrack`: the command-line entry point. Dispatches to the sub-commands
// registered by tools/cmd_*.cc (see command.h).
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "command.h"

namespace conetrack::tools {
std::map<std::string, CommandInfo>& CommandRegistry() {
  static std::map<std::string, CommandInfo> registry;
  return registry;
}
}  // namespace conetrack::tools

static void PrintUsage(FILE* out) {
  std::fprintf(out, "usage: conetrack <command> [options]\n\ncommands:\n");
  for (const auto& [name, info] : conetrack::tools::CommandRegistry()) {
    std::fprintf(out, "  %-12s %s\n", name.c_str(), info.summary.c_str());
  }
  std::fprintf(out, "\n`conetrack <command> --help` describes one command.\n");
}

int main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "help") || !std::strcmp(argv[1], "--help") ||
      !std::strcmp(argv[1], "-h")) {
    PrintUsage(argc < 2 ? stderr : stdout);
    return argc < 2 ? 2 : 0;
  }
  auto& registry = conetrack::tools::CommandRegistry();
  auto it = registry.find(argv[1]);
  if (it == registry.end()) {
    std::fprintf(stderr, "conetrack: unknown command '%s'\n\n", argv[1]);
    PrintUsage(stderr);
    return 2;
  }
  std::string name = std::string("conetrack ") + argv[1];
  std::vector<char*> args;
  args.push_back(name.data());
  for (int i = 2; i < argc; ++i) args.push_back(argv[i]);
  args.push_back(nullptr);
  return it->second.run(static_cast<int>(args.size()) - 1, args.data());
}
