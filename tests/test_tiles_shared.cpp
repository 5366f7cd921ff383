// Tiled refinement (refine/tiles.h) on the real meshes of ../shared/data (skipped without
// them), closed, open and tagged (general faces): every result meets eps and passes
// verify::verifyRefinement against OpenSubdiv (both distances, a 2-manifold closed or open
// as the input with its Euler characteristic, neighbours within one level).
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

#include "bounds_test_util.h"
#include "expected_counts.h"
#include "loopbound/mesh/io.h"
#include "loopbound/refine/tiles.h"
#include "loopbound/verify/verify.h"

namespace loopbound::refine {
namespace {

/// `mesh` refined at 0.5% and 0.1% of its diagonal: met, verified against OpenSubdiv (100,000
/// limit samples), the count as in the checked-in table (as shared/<name>). Returns the runs.
std::size_t expectVerifiesAtTwoEps(const std::string& name, const TriangleMesh& mesh) {
  Expected<TileRefiner> tiles = TileRefiner::build(mesh);
  EXPECT_TRUE(tiles.ok()) << name << ": " << tiles.error().what();
  if (!tiles) return 0;
  std::size_t runs = 0;
  for (double relative : {0.005, 0.001}) {
    TileOptions options;
    options.eps = relative * tiles->boundingBoxDiagonal();
    const RefineResult result = tiles->refine(options);
    EXPECT_TRUE(result.met) << name << ": " << result.reason;
    verify::VerifyOptions verifyOptions;
    verifyOptions.eps = options.eps;
    verifyOptions.maxLimitSamples = 100'000;
    verifyOptions.triangleSampleLevel = 1;
    Expected<verify::VerifyReport> report = verify::verifyRefinement(mesh, result, {}, verifyOptions);
    EXPECT_TRUE(report.ok()) << name << ": " << report.error().what();
    if (!report) continue;
    EXPECT_TRUE(report->passed) << name << " " << relative << ": "
                                << (report->failures.empty() ? std::string() : report->failures.front());
    testing::expectTileTriangleCount("shared/" + name, relative, result.mesh.triangles.size());
    std::printf("%-34s eps %.1f%%: %8zu triangles, max level %d, measured/bound max %.3f\n", name.c_str(), 100 * relative,
                result.mesh.triangles.size(), result.maxLevel, report->measuredOverBoundMax);
    ++runs;
  }
  return runs;
}

TEST(TilesShared, RealMeshesVerifyAgainstOpenSubdiv) {
  const std::filesystem::path dir = LOOPBOUND_SHARED_DATA_DIR;
  if (!std::filesystem::exists(dir / "bumpy.obj")) GTEST_SKIP() << "no shared data at " << dir;
  std::size_t runs = 0;
  for (const auto& [name, mesh] : testing::loadSharedClosedMeshes(dir)) runs += expectVerifiesAtTwoEps(name, mesh);
  EXPECT_GE(runs, 20u);
}

// Open and tagged meshes: scanned ones with boundaries (suzanne, target, alligator,
// cube_no_bottom, demosthenes) and OpenSubdiv's shapes with their boundary, crease, corner
// and semi-sharp tags (a boundary pole of valence 64, EDGE_AND_CORNER corners, several
// components).
TEST(TilesShared, OpenAndTaggedMeshesVerifyAgainstOpenSubdiv) {
  const std::filesystem::path dir = LOOPBOUND_SHARED_DATA_DIR;
  if (!std::filesystem::exists(dir / "suzanne.obj")) GTEST_SKIP() << "no shared data at " << dir;
  std::size_t runs = 0;
  for (const char* name : {"suzanne", "target", "alligator", "cube_no_bottom", "demosthenes-low-res", "opensubdiv/loop_fvar_bound2",
                           "opensubdiv/loop_pole8", "opensubdiv/loop_pole64", "opensubdiv/loop_triangle_edgeonly",
                           "opensubdiv/loop_xord_interior", "opensubdiv/loop_icos_infsharp", "opensubdiv/loop_icos_semisharp",
                           "opensubdiv/loop_cube_creases0", "opensubdiv/loop_cube_creases1"}) {
    Expected<TriangleMesh> mesh = readMesh(dir / (std::string(name) + ".obj"));
    ASSERT_TRUE(mesh.ok()) << name << ": " << mesh.error().what();
    runs += expectVerifiesAtTwoEps(name, *mesh);
  }
  EXPECT_EQ(runs, 28u);
}

// A face whose whole patch passes at depth 0 by its table bound (or a distance form) can fail
// at depth 1, where the a-priori constant bounds its cells: a neighbour that raises it must
// raise it on until its cells pass. Before that was tested, fandisk at 0.01% was refused as
// not meetable at level 12 (a depth-1 cell above eps) although its deepest tile is level 6.
TEST(TilesShared, RaisedFacesStillMeetEps) {
  const std::filesystem::path file = std::filesystem::path(LOOPBOUND_SHARED_DATA_DIR) / "fandisk.obj";
  if (!std::filesystem::exists(file)) GTEST_SKIP() << "no " << file;
  TriangleMesh mesh;
  ASSERT_TRUE(testing::readSimpleObj(file.string(), mesh));
  Expected<TileRefiner> tiles = TileRefiner::build(mesh);
  ASSERT_TRUE(tiles.ok());
  for (bool parametric : {true, false}) {
    TileOptions options;
    options.eps = 0.0001 * tiles->boundingBoxDiagonal();
    options.parametricBounds = parametric;
    options.computeDomains = false;
    const RefineResult result = tiles->refine(options);
    EXPECT_TRUE(result.met) << result.reason;
    EXPECT_LE(result.maxBound, options.eps);
    EXPECT_LE(result.maxLevel, 8);
  }
}

}  // namespace
}  // namespace loopbound::refine
