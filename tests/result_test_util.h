// Comparing two refinement results field by field, shared by test_refine.cpp (the adaptive
// refiner: deterministic, thread-independent, refining again) and test_tiles.cpp (the tiled
// refiner into a kept result).
#pragma once

#include <gtest/gtest.h>

#include <cstddef>

#include "loopbound/refine/adaptive.h"

namespace loopbound::testing {

/// Every field of two results, exactly (bounds and positions bit for bit): the adaptive
/// refiner's and the tiled refiner's (test_tiles).
inline void expectSameResult(const refine::RefineResult& a, const refine::RefineResult& b) {
  EXPECT_EQ(a.mesh.triangles, b.mesh.triangles);
  EXPECT_EQ(a.mesh.positions, b.mesh.positions);
  EXPECT_EQ(a.mesh.normals, b.mesh.normals);
  EXPECT_EQ(a.mesh.normalIndices, b.mesh.normalIndices);
  EXPECT_EQ(a.triangleLevel, b.triangleLevel);
  EXPECT_EQ(a.triangleBound, b.triangleBound);
  ASSERT_EQ(a.triangleDomain.size(), b.triangleDomain.size());
  for (std::size_t t = 0; t < a.triangleDomain.size(); ++t) {
    EXPECT_EQ(a.triangleDomain[t].face, b.triangleDomain[t].face) << t;
    EXPECT_EQ(a.triangleDomain[t].uv, b.triangleDomain[t].uv) << t;
  }
  EXPECT_EQ(a.maxLevel, b.maxLevel);
  EXPECT_EQ(a.maxBound, b.maxBound);
  EXPECT_EQ(a.met, b.met);
  EXPECT_EQ(a.shortfall, b.shortfall);
  EXPECT_EQ(a.reason, b.reason);
  EXPECT_EQ(a.levelCapUsed, b.levelCapUsed);
  EXPECT_EQ(a.leaves, b.leaves);
  EXPECT_EQ(a.nodes, b.nodes);
  EXPECT_EQ(a.balanceSplits, b.balanceSplits);
  EXPECT_EQ(a.pieceSplits, b.pieceSplits);
  EXPECT_EQ(a.wholeTriangles, b.wholeTriangles);
  EXPECT_EQ(a.distanceFormTriangles, b.distanceFormTriangles);
  EXPECT_EQ(a.distanceFormPieces, b.distanceFormPieces);
  EXPECT_EQ(a.forcedFaces, b.forcedFaces);
  EXPECT_EQ(a.forcedKeptWhole, b.forcedKeptWhole);
}

}  // namespace loopbound::testing
