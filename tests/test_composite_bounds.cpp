// The composite bounds (refine/composite_bounds.h), each form on its own against OpenSubdiv.
// The refiner keeps the smallest of several certified bounds per triangle, so a form that
// is too small where another one wins is never seen by the end-to-end tests; here every
// form is checked wherever it can be computed:
//  * the parametric bound of a whole patch from its children (lookahead) and of every
//    crack-free piece (boundPieces' fallback): sup |x - M| at equal parameters, per
//    coordinate and as a norm;
//  * the distance forms of a whole patch (midpoints slid; the sixteen grandchildren) and of
//    every piece configuration (from the children and from the grandchildren): two-sided,
//    each limit sample within the bound of the output triangle (exact point-triangle
//    distance), each output point within the bound of the limit over its region (a limit
//    point exhibited by OsdReference::searchNearLimitPoints).
// Patches: every patch at levels 1 and 2 of the closed meshes of data/ (level 1 from Far,
// deeper by childNet, as in the bounds soundness test), with the refiner's round-off slack.
// Samples: a barycentric grid of 16 intervals per side of each region, limit points from
// OpenSubdiv Bfr. Prints, per form, the regions checked and the largest measured / bound
// (distance forms: the limit -> triangle distance and the searched triangle -> limit ones).
// The check is composite_bounds_harness.h; test_composite_bounds_shared.cpp runs it on the
// meshes of ../shared/data.
#include <gtest/gtest.h>

#include "composite_bounds_harness.h"

namespace loopbound::refine::detail {
namespace {

using namespace testing_composite;

TEST(CompositeBounds, EveryFormEnclosesTheLimitAgainstOsd) {
  const auto meshes = testing::closedMeshesIn(LOOPBOUND_DATA_DIR);
  ASSERT_FALSE(meshes.empty());
  checkMeshes(meshes, /*patchesPerMesh=*/60, /*facesPerMesh=*/100000, /*maxLevel=*/2);
}

}  // namespace
}  // namespace loopbound::refine::detail
