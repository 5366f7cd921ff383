// The composite bounds (refine/composite_bounds.h), each form on its own against OpenSubdiv
// (composite_bounds_harness.h, described in test_composite_bounds.cpp), on the real closed
// meshes of ../shared/data: their valences, curvature and proportions are not the ones the
// code was developed on. Levels 1-2, about 40 patches per mesh spread over at most about
// 2,000 of its faces.
#include <gtest/gtest.h>

#include <filesystem>

#include "composite_bounds_harness.h"

namespace loopbound::refine::detail {
namespace {

using namespace testing_composite;

TEST(CompositeBoundsShared, EveryFormEnclosesTheLimitOnSharedMeshes) {
  const std::filesystem::path dir = LOOPBOUND_SHARED_DATA_DIR;
  if (!std::filesystem::is_directory(dir)) GTEST_SKIP() << "no " << dir;
  const auto meshes = testing::loadSharedClosedMeshes(dir);
  EXPECT_EQ(meshes.size(), testing::sharedClosedMeshNames().size());
  checkMeshes(meshes, /*patchesPerMesh=*/40, /*facesPerMesh=*/2000, /*maxLevel=*/2);
}

}  // namespace
}  // namespace loopbound::refine::detail
