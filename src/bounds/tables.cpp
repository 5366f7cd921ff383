// Lookup and printing of the per-valence tables (bounds/tables.h): the checked-in ones in
// generated/loop_tables.cpp (written by tools/gen_tables), and above kMaxTableValence the
// same computation (table_math.cpp) run on first use and cached.
#include "loopbound/bounds/tables.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <mutex>
#include <ostream>
#include <string>
#include <vector>

#include "bounds/generated/loop_tables.h"
#include "bounds/table_math.h"

namespace loopbound::bounds {
namespace {

std::string number(double x, const char* format = "%.17g") {
  char buffer[40];
  std::snprintf(buffer, sizeof buffer, format, x);
  return buffer;
}

double largestMagnitude(double lo, double hi) { return std::max(std::fabs(lo), std::fabs(hi)); }

/// A table computed on demand, with the arrays it points into.
struct OwnedTable {
  ValenceTable table{};
  std::vector<double> domainU, domainV, s, t, deviationMax, deviationMin;
};

/// computeValenceBounds with the generator's default settings (tools/gen_tables writes the
/// same fields: nearest doubles for the layout, certified enclosures for the rest).
const OwnedTable* computeTable(Parametrization param, int valence) {
  const detail::ValenceBounds b = detail::computeValenceBounds(param, valence);
  auto* owned = new OwnedTable;  // kept for the life of the process, like the stencils
  owned->domainU = b.domainU;
  owned->domainV = b.domainV;
  owned->s = b.s;
  owned->t = b.t;
  for (const Interval& d : b.deviation) {
    owned->deviationMax.push_back(d.hi);
    owned->deviationMin.push_back(d.lo);
  }
  owned->table = ValenceTable{valence,
                              valence + 6,
                              b.kNearest,
                              owned->domainU.data(),
                              owned->domainV.data(),
                              owned->s.data(),
                              owned->t.data(),
                              owned->deviationMax.data(),
                              owned->deviationMin.data(),
                              {b.planar[0].lo, b.planar[1].lo},
                              {b.planar[0].hi, b.planar[1].hi}};
  return owned;
}

std::string onDemandProvenance() {
  const detail::TableSettings settings;
  return "computed on demand by src/bounds/table_math.cpp (the generator's code): ring levels K = " +
         std::to_string(settings.ringLevels) + ", Bezier subdivision depth <= " +
         std::to_string(settings.maxBezierDepth) + ", relative tolerance " + number(settings.relativeTolerance, "%g") +
         " (absolute floor " + number(settings.absoluteTolerance, "%g") + ")";
}

}  // namespace

const ValenceTable* findValenceTable(Parametrization param, int valence) {
  if (valence < kMinValence || valence > kMaxValence) return nullptr;
  if (valence <= kMaxTableValence) {
    const ValenceTable* tables =
        param == Parametrization::Exact ? generated::kExactTables : generated::kUniformTables;
    return &tables[valence - kMinValence];
  }
  // One slot per (param, valence), each filled once under its own flag, so callers of
  // different valences do not wait for each other and nobody sees a partial table.
  constexpr int kSlots = kMaxValence - kMaxTableValence;
  static std::array<std::array<std::once_flag, kSlots>, 2> once;
  static std::array<std::array<const OwnedTable*, kSlots>, 2> cache{};
  const int p = param == Parametrization::Exact ? 0 : 1;
  const int slot = valence - kMaxTableValence - 1;
  std::call_once(once[p][slot], [&] { cache[p][slot] = computeTable(param, valence); });
  return &cache[p][slot]->table;
}

const char* tablesProvenance() { return generated::kProvenance; }

const char* tablesProvenance(int valence) {
  static const std::string onDemand = onDemandProvenance();
  return valence <= kMaxTableValence ? generated::kProvenance : onDemand.c_str();
}

const char* parametrizationName(Parametrization param) {
  return param == Parametrization::Exact ? "exact" : "uniform";
}

bool printValenceTable(std::ostream& os, Parametrization param, int valence) {
  const ValenceTable* table = findValenceTable(param, valence);
  if (table == nullptr) return false;
  os << "valence " << table->valence << ", " << parametrizationName(param)
     << " parametrization, k = " << number(table->k, "%.12g") << ", " << table->numControlPoints
     << " control points\n";
  os << "certified over the whole parameter triangle: min <= b_i - L_i <= max, E = max |b_i - L_i|\n";
  char line[200];
  std::snprintf(line, sizeof line, "%4s %13s %13s %13s %13s %14s %14s %12s\n", "i", "u", "v",
                "s", "t", "min", "max", "E");
  os << line;
  for (int i = 0; i < table->numControlPoints; ++i) {
    std::snprintf(line, sizeof line, "%4d %13.9f %13.9f %13.9f %13.9f %14.6e %14.6e %12.6e\n", i,
                  table->domainU[i], table->domainV[i], table->s[i], table->t[i],
                  table->deviationMin[i], table->deviationMax[i],
                  largestMagnitude(table->deviationMin[i], table->deviationMax[i]));
    os << line;
  }
  std::snprintf(line, sizeof line, "planar term p - P: u in [%.6e, %.6e], v in [%.6e, %.6e]\n",
                table->planarMin[0], table->planarMax[0], table->planarMin[1],
                table->planarMax[1]);
  os << line << "tables: " << tablesProvenance(valence) << "\n";
  return true;
}

bool printValenceTableJson(std::ostream& os, Parametrization param, int valence) {
  const ValenceTable* table = findValenceTable(param, valence);
  if (table == nullptr) return false;
  std::string provenance;
  for (const char* c = tablesProvenance(valence); *c != '\0'; ++c) {
    if (*c == '"' || *c == '\\') provenance += '\\';
    provenance += *c;
  }
  os << "{\"valence\": " << table->valence << ", \"param\": \"" << parametrizationName(param)
     << "\", \"k\": " << number(table->k) << ", \"provenance\": \"" << provenance
     << "\",\n \"points\": [";
  for (int i = 0; i < table->numControlPoints; ++i) {
    os << (i == 0 ? "\n" : ",\n") << "  {\"i\": " << i << ", \"domain\": ["
       << number(table->domainU[i]) << ", " << number(table->domainV[i])
       << "], \"s\": " << number(table->s[i]) << ", \"t\": " << number(table->t[i])
       << ", \"min\": " << number(table->deviationMin[i])
       << ", \"max\": " << number(table->deviationMax[i]) << ", \"E\": "
       << number(largestMagnitude(table->deviationMin[i], table->deviationMax[i])) << "}";
  }
  os << "],\n \"planar_min\": [" << number(table->planarMin[0]) << ", "
     << number(table->planarMin[1]) << "], \"planar_max\": [" << number(table->planarMax[0])
     << ", " << number(table->planarMax[1]) << "]}\n";
  return true;
}

}  // namespace loopbound::bounds
