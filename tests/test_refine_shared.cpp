// Adaptive refinement on the real closed meshes of ../shared/data at eps 0.5% and 0.2% of the
// input bounding-box diagonal: certified bounds <= eps, watertight 2-manifold with the
// input's Euler characteristic, balanced forest, distinct vertices; on the smaller meshes
// also the exact-limit checks against OpenSubdiv.
#include <gtest/gtest.h>

#include <filesystem>
#include <ostream>
#include <string>
#include <vector>

#include "loopbound/refine/adaptive.h"
#include "loopbound/refine/tiles.h"
#include "normals_test_util.h"
#include "refine_test_util.h"

namespace loopbound::refine {
namespace {

const std::filesystem::path kSharedData = LOOPBOUND_SHARED_DATA_DIR;

struct SharedCase {
  std::string file;
  bool checkAgainstOsd;  ///< small enough for a dense OpenSubdiv reference
};
/// GoogleTest's name for a case (instead of a byte dump in the CTest listing).
void PrintTo(const SharedCase& c, std::ostream* os) { *os << c.file; }

// The closed manifold meshes of MANIFEST.md that are small enough for a fast suite.
const std::vector<SharedCase> kCases = {
    {"fuze.obj", true},          {"koala_600.obj", true},   {"icosphere_1280.obj", true},
    {"bumpy.obj", false},        {"negative_indices.obj", true}, {"opensubdiv/loop_cube.obj", true},
    {"koala_low_resolution.obj", false},
};

class RefineShared : public ::testing::TestWithParam<SharedCase> {};

TEST_P(RefineShared, CertifiedWatertightBalanced) {
  if (!std::filesystem::is_directory(kSharedData)) GTEST_SKIP() << "no shared data at " << kSharedData;
  const std::filesystem::path path = kSharedData / GetParam().file;
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "missing " << path;
  const TriangleMesh input = testing::loadMesh(path);
  Expected<AdaptiveRefiner> refiner = AdaptiveRefiner::build(input);
  ASSERT_TRUE(refiner.ok()) << refiner.error().what();
  for (double epsRelative : {0.005, 0.002}) {
    SCOPED_TRACE("eps " + std::to_string(epsRelative));
    RefineOptions options;
    options.eps = epsRelative * refiner->boundingBoxDiagonal();
    std::vector<NodeInfo> forest;
    const RefineResult result = refiner->refine(options, &forest);
    testing::expectValidRefinement(input, result, forest, options.eps);
    RecordProperty("triangles_" + std::to_string(epsRelative), std::to_string(result.mesh.triangles.size()));
    if (GetParam().checkAgainstOsd && epsRelative == 0.005 && result.maxLevel <= 5) {
      testing::expectWithinBoundsAgainstOsd(input, result, 1);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Shared, RefineShared, ::testing::ValuesIn(kCases),
                         [](const ::testing::TestParamInfo<SharedCase>& paramInfo) {
                           std::string name = paramInfo.param.file.substr(0, paramInfo.param.file.rfind('.'));
                           for (char& c : name)
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           return name;
                         });

}  // namespace
}  // namespace loopbound::refine

namespace loopbound::refine {
namespace {

TEST(RefineShared, NormalsAtBoundariesAndCreasesAreTheLimits) {
  // Both refiners' normals on real open and creased meshes against Bfr's one-sided
  // derivatives at every triangle corner: to rounding away from the input's feature vertices,
  // within 1e-6 at its boundary and crease vertices (OpenSubdiv's crease masks, which the
  // refiners used until session 23, were 8.8 degrees off on target's boundary), 0.8 degrees
  // at darts (loop_icos_infsharp has some).
  if (!std::filesystem::is_directory(kSharedData)) GTEST_SKIP() << "no shared data at " << kSharedData;
  std::size_t checked = 0;
  for (const char* file : {"suzanne.obj", "target.obj", "opensubdiv/loop_icos_infsharp.obj", "opensubdiv/loop_cube_creases0.obj"}) {
    const std::filesystem::path path = kSharedData / file;
    if (!std::filesystem::exists(path)) continue;
    SCOPED_TRACE(file);
    const TriangleMesh input = testing::loadMesh(path);
    const std::vector<int> category = normals_testing::featureVertexCategories(input);
    for (const RefineResult& r : {normals_testing::refineWithNormals<AdaptiveRefiner, RefineOptions>(input, 0.005),
                                  normals_testing::refineWithNormals<TileRefiner, TileOptions>(input, 0.005)}) {
      const std::array<double, 4> worst = normals_testing::worstCornerAgreementWithBfr(input, r, category);
      EXPECT_GT(worst[0], 1.0 - 1e-9);  // away from feature vertices
      EXPECT_GT(worst[1], 1.0 - 1e-6);  // boundary and crease vertices
      EXPECT_GT(worst[3], 0.9999);      // darts
      ++checked;
    }
  }
  EXPECT_EQ(checked, 8u);
}

}  // namespace
}  // namespace loopbound::refine
