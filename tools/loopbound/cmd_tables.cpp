// `loopbound tables [--valence N] [--param exact|uniform] [--json]`: prints the checked-in
// per-valence bound tables (bounds/tables.h) of one valence, or of every tabulated valence.
#include <iostream>
#include <memory>
#include <optional>
#include <sstream>
#include <string>

#include <CLI/CLI.hpp>

#include "cli_common.h"
#include "commands.h"
#include "loopbound/bounds/tables.h"

namespace loopbound::cli {
namespace {

struct TablesOptions {
  std::optional<int> valence;
  std::string param = "exact";
  bool json = false;
};

bool printOne(std::ostream& os, bounds::Parametrization param, int valence, bool json) {
  return json ? bounds::printValenceTableJson(os, param, valence)
              : bounds::printValenceTable(os, param, valence);
}

int runTables(const TablesOptions& options) {
  const bounds::Parametrization param = options.param == "uniform"
                                            ? bounds::Parametrization::Uniform
                                            : bounds::Parametrization::Exact;
  if (options.valence) {
    // Printed into a buffer first so that an out-of-range valence leaves stdout empty.
    std::ostringstream table;
    if (!printOne(table, param, *options.valence, options.json))
      return reportInputError({"", "--valence " + std::to_string(*options.valence),
                               "outside the tabulated valences " +
                                   std::to_string(bounds::kMinValence) + ".." +
                                   std::to_string(bounds::kMaxValence)});
    std::cout << table.str();
    if (options.json) std::cout << "\n";
    return kExitOk;
  }
  // Every valence: a JSON array, or the text tables one after the other.
  if (options.json) std::cout << "[\n";
  for (int valence = bounds::kMinValence; valence <= bounds::kMaxValence; ++valence) {
    std::ostringstream table;
    // The table range is fixed by kMinValence..kMaxValence: a gap is a broken invariant.
    LOOPBOUND_CHECK(printOne(table, param, valence, options.json));
    std::cout << table.str();
    if (options.json) std::cout << (valence < bounds::kMaxValence ? ",\n" : "\n]\n");
    else if (valence < bounds::kMaxValence) std::cout << "\n";
  }
  return kExitOk;
}

}  // namespace

Command registerTables(CLI::App& parent) {
  auto options = std::make_shared<TablesOptions>();
  CLI::App* command = parent.add_subcommand(
      "tables", "Print the certified per-valence bound tables (k_n, s_i, t_i, E_i, planar term)");
  command->add_option("--valence", options->valence,
                      "Valence to print (default: every tabulated valence)");
  command->add_option("--param", options->param, "Domain parametrization")
      ->check(CLI::IsMember({"exact", "uniform"}))
      ->capture_default_str();
  command->add_flag("--json", options->json, "Print JSON (an array when no --valence is given)");
  return {command, [options] { return runTables(*options); }};
}

}  // namespace loopbound::cli
