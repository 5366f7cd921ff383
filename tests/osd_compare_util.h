// The uniform-refinement regression against OpenSubdiv Far shared by test_uniform*.cpp and
// test_creases*.cpp: refined positions, limit positions and limit normals of levels 1..L equal
// Far's (verify::compareUniformWithOsd, vertices matched exactly through Far's parent/child
// relations) to 1e-12 of the bounding-box diagonal.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>

#include "loopbound/mesh/mesh.h"
#include "loopbound/verify/osd_reference.h"

namespace loopbound::testing {

inline constexpr double kOsdRelativeTolerance = 1e-12;

/// The most levels (<= 4, >= 1) whose finest level has at most `cap` triangles.
inline int levelsFor(std::size_t triangles, std::size_t cap) {
  int levels = 4;
  while (levels > 1 && (triangles << (2 * levels)) > cap) --levels;
  return levels;
}

/// Compares levels 1..levels with Far and prints the worst relative errors. With
/// `checkUnitNormals` the unit normals must agree to the tolerance too (only well conditioned
/// meshes: on real meshes their rounding grows as triangles shrink against the diagonal, which
/// is why the normal error scaled by the local edge length is what is always checked).
inline void expectMatchesOpenSubdiv(const TriangleMesh& mesh, int levels, const std::string& name,
                                    bool checkUnitNormals = false) {
  SCOPED_TRACE(name);
  const auto start = std::chrono::steady_clock::now();
  const double diag = boundingBoxDiagonal(mesh.positions);
  auto comparison = verify::compareUniformWithOsd(mesh, levels);
  ASSERT_TRUE(comparison.ok()) << comparison.error().what();
  ASSERT_EQ(comparison->size(), static_cast<std::size_t>(levels));
  double refined = 0.0, limit = 0.0, normal = 0.0, scaledNormal = 0.0;
  for (const verify::UniformLevelComparison& c : *comparison) {
    SCOPED_TRACE("level " + std::to_string(c.level));
    EXPECT_EQ(c.topologyProblem, "");
    EXPECT_EQ(c.triangles, mesh.triangles.size() << (2 * c.level));
    EXPECT_LE(c.maxRefinedError, kOsdRelativeTolerance * diag);
    EXPECT_LE(c.maxLimitError, kOsdRelativeTolerance * diag);
    EXPECT_LE(c.maxScaledNormalError, kOsdRelativeTolerance * diag);  // see UniformLevelComparison
    if (checkUnitNormals) {
      EXPECT_LE(c.maxNormalError, kOsdRelativeTolerance);
    }
    refined = std::max(refined, c.maxRefinedError / diag);
    limit = std::max(limit, c.maxLimitError / diag);
    normal = std::max(normal, c.maxNormalError);
    scaledNormal = std::max(scaledNormal, c.maxScaledNormalError / diag);
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("  %-44s %6zu tris, levels 1..%d: rel. error refined %.1e limit %.1e, normal %.1e (scaled %.1e) (%.2f s)\n",
              name.c_str(), mesh.triangles.size(), levels, refined, limit, normal, scaledNormal, seconds);
}

}  // namespace loopbound::testing
