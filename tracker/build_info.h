// What the running binary was built as, for reports whose timings depend on it (summary.json of `conetrack eval`
// and `conetrack track`): the CPU target (CMake's CONETRACK_ARCH: "portable" when empty, e.g. "x86-64-v3"), the
// CMake build type and the compiler. Speed figures of two builds compare only when these are known
// (tracker/BENCHMARKS.md, "Session 22").
//
// Thread-safety: constant strings, generated at configure time (tracker/build_info.cc.in).
#pragma once

#include <map>
#include <string>

namespace conetrack::tracker {

struct BuildInfo {
  const char* cpu_target;  // "portable" or the -march= value
  const char* build_type;  // e.g. "RelWithDebInfo" ("" when none was set)
  const char* compiler;    // e.g. "GNU 12.2.0"
};

const BuildInfo& GetBuildInfo();
// The same as fields (cpu_target, build_type, compiler), e.g. for a JSON object.
std::map<std::string, std::string> BuildInfoFields();

}  // namespace conetrack::tracker
