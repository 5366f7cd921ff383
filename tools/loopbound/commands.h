// The subcommands of `loopbound`. Each lives in its own cmd_<name>.cpp and exposes one
// register function; main.cpp registers every entry of kCommandRegistry in this order (the
// order of `loopbound --help`). To add a subcommand: write cmd_<name>.cpp (CMake picks up
// every cmd_*.cpp), declare its register function here and add it to the list.
#pragma once

#include <array>
#include <functional>

namespace CLI {
class App;
}

namespace loopbound::cli {

/// What a register function returns: the CLI11 subcommand it added to the parent and the
/// function main runs when that subcommand was selected, after a successful parse. The run
/// function returns the process exit code (cli_common.h: kExitOk, kExitFailure, kExitUsage).
struct Command {
  CLI::App* app = nullptr;
  std::function<int()> run;
};

using RegisterFunction = Command (*)(CLI::App& parent);

Command registerInfo(CLI::App& parent);     // cmd_info.cpp
Command registerUniform(CLI::App& parent);  // cmd_uniform.cpp
Command registerTables(CLI::App& parent);   // cmd_tables.cpp
Command registerRefine(CLI::App& parent);   // cmd_refine.cpp
Command registerVerify(CLI::App& parent);   // cmd_verify.cpp
Command registerRender(CLI::App& parent);   // cmd_render.cpp

inline constexpr std::array kCommandRegistry = {
    &registerInfo,
    &registerUniform,
    &registerRefine,
    &registerVerify,
    &registerTables,
    &registerRender,
};

}  // namespace loopbound::cli
