// Checked-in tables of expected triangle counts (tests/expected_*.tsv): a change in the
// tightness of the bounds shows up as a test failure and, regenerated, as a diff of the table.
// Lines "name<TAB>eps<TAB>count"; '#' starts a comment line.
#pragma once

#include <gtest/gtest.h>

#include <cstddef>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <string>

namespace loopbound::testing {

/// key "name eps" -> triangles, from the table at `path` (empty if it cannot be read).
inline std::map<std::string, long> readExpectedCounts(const std::filesystem::path& path) {
  std::map<std::string, long> table;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    std::string name, eps;
    long count = 0;
    if (std::getline(fields, name, '\t') && std::getline(fields, eps, '\t') && fields >> count) table[name + " " + eps] = count;
  }
  return table;
}

/// `triangles` against the entry of `table` (read from `path`) for name at eps, within 3%; or,
/// when the environment variable `writeVariable` names a file, the measured count appended
/// there instead (to regenerate the table deliberately).
inline void expectTriangleCount(const std::map<std::string, long>& table, const std::filesystem::path& path,
                                const char* writeVariable, const std::string& name, const std::string& eps,
                                std::size_t triangles) {
  if (const char* write = std::getenv(writeVariable)) {
    static std::mutex mutex;
    const std::lock_guard lock(mutex);
    std::ofstream(write, std::ios::app) << name << '\t' << eps << '\t' << triangles << '\n';
    return;
  }
  const auto it = table.find(name + " " + eps);
  ASSERT_NE(it, table.end()) << "no expected triangle count for " << name << " at " << eps << " in " << path;
  EXPECT_NEAR(static_cast<double>(triangles), static_cast<double>(it->second), 0.03 * static_cast<double>(it->second))
      << name << " at " << eps << ": the triangle count moved by more than 3% (tightness changed?)";
}

/// expectTriangleCount against the tiled refinement's table,
/// tests/expected_tile_triangle_counts.tsv (test_tiles, test_tiles_shared; regenerate with
/// LOOPBOUND_WRITE_EXPECTED_TILES=<file>), for `name` at eps = relative * the diagonal.
inline void expectTileTriangleCount(const std::string& name, double relative, std::size_t triangles) {
  static const std::filesystem::path path =
      std::filesystem::path(LOOPBOUND_SOURCE_DIR) / "tests" / "expected_tile_triangle_counts.tsv";
  static const std::map<std::string, long> table = readExpectedCounts(path);
  char eps[32];
  std::snprintf(eps, sizeof eps, "%g%%", 100 * relative);
  expectTriangleCount(table, path, "LOOPBOUND_WRITE_EXPECTED_TILES", name, eps, triangles);
}

}  // namespace loopbound::testing
