// `loopbound tables [--valence N] [--param exact|uniform] [--json]`: prints the per-valence
// bound tables (bounds/tables.h) of one valence (3..128; above 64 computed on demand), or of
// every checked-in valence.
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
                               "outside the supported valences " +
                                   std::to_string(bounds::kMinValence) + ".." +
                                   std::to_string(bounds::kMaxValence) + " (checked-in tables up to " +
                                   std::to_string(bounds::kMaxTableValence) + ", above computed on demand)"});
    std::cout << table.str();
    if (options.json) std::cout << "\n";
    return kExitOk;
  }
  // Every checked-in valence (those above are computed on demand; ask for one with
  // --valence): a JSON array, or the text tables one after the other.
  if (options.json) std::cout << "[\n";
  for (int valence = bounds::kMinValence; valence <= bounds::kMaxTableValence; ++valence) {
    std::ostringstream table;
    // The checked-in range is fixed by kMinValence..kMaxTableValence: a gap is a broken invariant.
    LOOPBOUND_CHECK(printOne(table, param, valence, options.json));
    std::cout << table.str();
    if (options.json) std::cout << (valence < bounds::kMaxTableValence ? ",\n" : "\n]\n");
    else if (valence < bounds::kMaxTableValence) std::cout << "\n";
  }
  return kExitOk;
}

}  // namespace

Command registerTables(CLI::App& parent) {
  auto options = std::make_shared<TablesOptions>();
  CLI::App* command = parent.add_subcommand(
      "tables", "Print the certified per-valence bound tables (k_n, s_i, t_i, E_i, planar term)");
  command->add_option("--valence", options->valence,
                      "Valence to print, 3..128 (default: every checked-in valence, 3..64; above 64 the table is computed on demand)");
  command->add_option("--param", options->param, "Domain parametrization")
      ->check(CLI::IsMember({"exact", "uniform"}))
      ->capture_default_str();
  command->add_flag("--json", options->json, "Print JSON (an array when no --valence is given)");
  return {command, [options] { return runTables(*options); }};
}

}  // namespace loopbound::cli
