// loopbound: the command-line tool. Parses the command line with CLI11, registers every
// subcommand of commands.h and runs the selected one. Exit codes: cli_common.h.
#include <cstdio>
#include <exception>
#include <new>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "cli_common.h"
#include "commands.h"
#include "loopbound/core/version.h"

int main(int argc, char** argv) {
  using namespace loopbound::cli;
  CLI::App app{
      "loopbound: adaptive refinement of Loop subdivision surfaces with a certified bound on the\n"
      "distance to the limit surface (Wu & Peters).",
      "loopbound"};
  app.set_version_flag("--version", std::string("loopbound ") + loopbound::versionString(),
                       "Print the version and exit");
  app.require_subcommand(1);
  app.footer(
      "Exit codes: 0 success, 1 failure (e.g. an output could not be written), 2 bad usage or "
      "input.\nRun `loopbound <subcommand> --help` for the options of a subcommand.");

  std::vector<Command> commands;
  for (RegisterFunction registerCommand : kCommandRegistry) commands.push_back(registerCommand(app));

  // CLI11 reports a misspelt subcommand as "A subcommand is required"; name it instead.
  for (int i = 1; i < argc; ++i) {
    const std::string word = argv[i];
    if (word.empty() || word[0] == '-') continue;
    bool known = false;
    for (const Command& command : commands) known = known || command.app->check_name(word);
    if (!known) {
      std::fprintf(stderr, "loopbound: unknown subcommand '%s'\n\n%s", word.c_str(),
                   app.help().c_str());
      return kExitUsage;
    }
    break;
  }

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    // --help and --version are "errors" with exit code 0: CLI11 prints them to stdout.
    if (error.get_exit_code() == static_cast<int>(CLI::ExitCodes::Success)) return app.exit(error);
    // Usage errors: the message and the usage of the (sub)command that failed, on stderr.
    std::fprintf(stderr, "loopbound: %s\n\n%s", error.what(), app.help().c_str());
    return kExitUsage;
  }

  try {
    for (const Command& command : commands)
      if (command.app->parsed()) return command.run();
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "loopbound: out of memory\n");
    return kExitFailure;
  } catch (const std::exception& error) {
    std::fprintf(stderr, "loopbound: internal error: %s\n", error.what());
    return kExitFailure;
  }
  // require_subcommand(1) makes this unreachable; say so rather than exit silently.
  std::fprintf(stderr, "loopbound: no subcommand selected\n");
  return kExitUsage;
}
