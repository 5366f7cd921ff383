// loopbound_gen_tables: writes src/bounds/generated/loop_tables.cpp, the certified per-valence
// tables of bounds/tables.h, for both parametrizations and valences kMinValence..kMaxTableValence
// (above that, up to kMaxValence, the library runs the same computation on first use).
// Thin (STYLE.md #11): the math is src/bounds/table_math.cpp; this file formats its results.
//
//   loopbound_gen_tables --output FILE [--report] [--valence N] [--ring-levels K]
//
// --report prints per valence: k_n, the worst ratio of certified to sampled width (sampled =
// exact limit values found during the enclosure, a lower bound of the true range), the
// planar-term magnitudes, the widest interval met and the time.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "bounds/table_math.h"

namespace {

using loopbound::bounds::Parametrization;
namespace detail = loopbound::bounds::detail;

std::string hex(double x) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%a", x);
  return buffer;
}

const char* paramName(Parametrization p) { return p == Parametrization::Exact ? "Exact" : "Uniform"; }

void writeArray(std::ostream& os, const std::string& name, const std::vector<double>& values) {
  os << "constexpr double " << name << "[" << values.size() << "] = {";
  for (std::size_t i = 0; i < values.size(); ++i)
    os << (i % 4 == 0 ? "\n    " : " ") << hex(values[i]) << ",";
  os << "\n};\n";
}

std::string today() {
  const std::time_t now = std::time(nullptr);
  char buffer[32];
  std::strftime(buffer, sizeof buffer, "%Y-%m-%d", std::gmtime(&now));
  return buffer;
}

int usage() {
  std::cerr << "usage: loopbound_gen_tables --output FILE [--report] [--valence N] "
               "[--ring-levels K]\n";
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  std::string output;
  bool report = false;
  int onlyValence = 0;
  detail::TableSettings settings;
  for (int a = 1; a < argc; ++a) {
    const std::string arg = argv[a];
    if (arg == "--output" && a + 1 < argc) {
      output = argv[++a];
    } else if (arg == "--report") {
      report = true;
    } else if (arg == "--valence" && a + 1 < argc) {
      onlyValence = std::atoi(argv[++a]);
    } else if (arg == "--ring-levels" && a + 1 < argc) {
      settings.ringLevels = std::atoi(argv[++a]);
    } else {
      return usage();
    }
  }
  if (output.empty() && !report) return usage();

  std::ostringstream settingsText;
  settingsText << "ring levels K = " << settings.ringLevels
               << ", Bezier subdivision depth <= " << settings.maxBezierDepth
               << ", relative tolerance " << settings.relativeTolerance << " (absolute floor "
               << settings.absoluteTolerance << ")";
  const std::string provenance = "loopbound_gen_tables (tools/gen_tables, src/bounds/table_math.cpp) "
                                 "on " + today() + ": " + settingsText.str();

  std::ostringstream data, tables;
  const auto start = std::chrono::steady_clock::now();
  if (report)
    std::printf("%-7s %3s %10s %10s %4s %11s %11s %11s %9s %9s %7s\n", "param", "n", "k_n",
                "worst", "i", "|p-P|_u", "|p-P|_v", "|p-P| smp", "maxwidth", "tail", "ms");
  for (Parametrization param : {Parametrization::Exact, Parametrization::Uniform}) {
    tables << "const ValenceTable k" << paramName(param) << "Tables[kNumTableValences] = {\n";
    const int last = onlyValence > loopbound::bounds::kMaxTableValence ? onlyValence : loopbound::bounds::kMaxTableValence;
    for (int n = loopbound::bounds::kMinValence; n <= last; ++n) {
      if (onlyValence != 0 && n != onlyValence) continue;
      const auto t0 = std::chrono::steady_clock::now();
      const detail::ValenceBounds b = detail::computeValenceBounds(param, n, settings);
      const double ms =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      const std::string prefix = "k" + std::string(paramName(param)) + std::to_string(n);
      std::vector<double> maxima, minima;
      for (const auto& d : b.deviation) {
        maxima.push_back(d.hi);
        minima.push_back(d.lo);
      }
      const double k = b.kNearest;
      data << "// n = " << n << ", " << paramName(param) << " (k = " << k << ")\n";
      writeArray(data, prefix + "DomainU", b.domainU);
      writeArray(data, prefix + "DomainV", b.domainV);
      writeArray(data, prefix + "S", b.s);
      writeArray(data, prefix + "T", b.t);
      writeArray(data, prefix + "DeviationMax", maxima);
      writeArray(data, prefix + "DeviationMin", minima);
      tables << "    {" << n << ", " << n + 6 << ", " << hex(k) << ", " << prefix << "DomainU, "
             << prefix << "DomainV, " << prefix << "S, " << prefix << "T, " << prefix
             << "DeviationMax, " << prefix << "DeviationMin,\n     {" << hex(b.planar[0].lo)
             << ", " << hex(b.planar[1].lo) << "}, {" << hex(b.planar[0].hi) << ", "
             << hex(b.planar[1].hi) << "}},\n";
      if (report) {
        double worst = 0.0;
        int worstIndex = -1;
        for (int i = 0; i < n + 6; ++i) {
          const double ratio = (b.deviation[i].hi - b.deviation[i].lo) /
                               (b.sampled[i].hi - b.sampled[i].lo);
          if (ratio > worst) {
            worst = ratio;
            worstIndex = i;
          }
        }
        std::printf("%-7s %3d %10.6f %10.6f %4d %11.3e %11.3e %11.3e %9.1e %9.1e %7.1f\n",
                    paramName(param), n, k, worst, worstIndex, b.planar[0].magnitude(),
                    b.planar[1].magnitude(),
                    std::max(b.planarSampled[0].magnitude(), b.planarSampled[1].magnitude()),
                    b.maxCoefficientWidth, b.tailSpread, ms);
        std::fflush(stdout);
      }
    }
    tables << "};\n\n";
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::fprintf(stderr, "loopbound_gen_tables: %.1f s\n", seconds);
  if (output.empty()) return 0;
  if (onlyValence != 0) {
    std::cerr << "--valence is for reports only; not writing a partial table\n";
    return 2;
  }

  std::ostringstream file;
  file << "// Generated by " << provenance << ".\n"
       << "// DO NOT EDIT. Regenerate with `loopbound_gen_tables --output "
          "src/bounds/generated/loop_tables.cpp`\n"
       << "// or configure with -DLOOPBOUND_REGENERATE_TABLES=ON (then the build dir's copy is "
          "compiled).\n"
       << "// Deviation and planar values are certified enclosures over the whole parameter "
          "triangle (see\n"
       << "// src/bounds/table_math.h), outward rounded; domain, s, t and k are the nearest "
          "doubles. Hexfloat\n"
       << "// literals round-trip exactly.\n"
       << "#include \"bounds/generated/loop_tables.h\"\n\n"
       << "namespace loopbound::bounds::generated {\nnamespace {\n\n"
       << data.str() << "\n}  // namespace\n\n"
       << tables.str() << "const char kProvenance[] =\n    \"" << provenance << "\";\n\n"
       << "}  // namespace loopbound::bounds::generated\n";
  const std::string temporary = output + ".tmp";
  {
    std::ofstream os(temporary);
    os << file.str();
    if (!os) {
      std::cerr << "loopbound_gen_tables: cannot write " << temporary << "\n";
      return 1;
    }
  }
  if (std::rename(temporary.c_str(), output.c_str()) != 0) {
    std::cerr << "loopbound_gen_tables: cannot rename to " << output << "\n";
    return 1;
  }
  return 0;
}
