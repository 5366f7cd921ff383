// Lookup and printing of the generated per-valence tables (bounds/tables.h). The data is in
// generated/loop_tables.cpp, written by tools/gen_tables (math: table_math.cpp).
#include "loopbound/bounds/tables.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ostream>
#include <string>

#include "bounds/generated/loop_tables.h"

namespace loopbound::bounds {
namespace {

std::string number(double x, const char* format = "%.17g") {
  char buffer[40];
  std::snprintf(buffer, sizeof buffer, format, x);
  return buffer;
}

double largestMagnitude(double lo, double hi) { return std::max(std::fabs(lo), std::fabs(hi)); }

}  // namespace

const ValenceTable* findValenceTable(Parametrization param, int valence) {
  if (valence < kMinValence || valence > kMaxValence) return nullptr;
  const ValenceTable* tables =
      param == Parametrization::Exact ? generated::kExactTables : generated::kUniformTables;
  return &tables[valence - kMinValence];
}

const char* tablesProvenance() { return generated::kProvenance; }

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
  os << line << "tables: " << tablesProvenance() << "\n";
  return true;
}

bool printValenceTableJson(std::ostream& os, Parametrization param, int valence) {
  const ValenceTable* table = findValenceTable(param, valence);
  if (table == nullptr) return false;
  std::string provenance;
  for (const char* c = tablesProvenance(); *c != '\0'; ++c) {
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
