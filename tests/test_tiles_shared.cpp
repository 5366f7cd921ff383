// Tiled refinement (refine/tiles.h) on the real meshes of ../shared/data (skipped without
// them), closed, open and tagged (general faces): every result meets eps and passes
// verify::verifyRefinement against OpenSubdiv (both distances, a 2-manifold closed or open
// as the input with its Euler characteristic, neighbours within one level).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>

#include "bounds_test_util.h"
#include "expected_counts.h"
#include "verify_test_util.h"
#include "loopbound/mesh/io.h"
#include "loopbound/refine/tiles.h"
#include "loopbound/verify/verify.h"

#include <glm/geometric.hpp>

namespace loopbound::refine {
namespace {

using verify::testing::expectVerified;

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
    const verify::VerifyReport report = expectVerified(mesh, result, options.eps, 100'000, name + " " + std::to_string(relative), 1);
    testing::expectTileTriangleCount("shared/" + name, relative, result.mesh.triangles.size());
    std::printf("%-34s eps %.1f%%: %8zu triangles, max level %d, measured/bound max %.3f\n", name.c_str(), 100 * relative,
                result.mesh.triangles.size(), result.maxLevel, report.measuredOverBoundMax);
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

// Animation near a rest pose (FormsAtNewPositions::CarryFromRestPose): the forms made at the
// rest pose at 0.2% and 0.1% carried to a twist (the part beyond the middle turned about the
// long axis by up to 0.3 rad, as skinning turns a limb) and to a rigid motion with noise of
// 1e-4 of the diagonal. Every result meets eps and verifies against OpenSubdiv at the moved
// mesh, and forms are carried.
TEST(TilesShared, CarriedFormsVerifyAtMovedPositions) {
  const std::filesystem::path dir = LOOPBOUND_SHARED_DATA_DIR;
  if (!std::filesystem::exists(dir / "fuze.obj")) GTEST_SKIP() << "no shared data at " << dir;
  std::size_t runs = 0, carriedFaces = 0;
  for (const char* name : {"fuze", "bumpy", "koala_600", "suzanne"}) {
    Expected<TriangleMesh> mesh = readMesh(dir / (std::string(name) + ".obj"));
    ASSERT_TRUE(mesh.ok()) << name << ": " << mesh.error().what();
    Expected<TileRefiner> tiles = TileRefiner::build(*mesh);
    ASSERT_TRUE(tiles.ok()) << name;
    const double diagonal = tiles->boundingBoxDiagonal();
    for (double relative : {0.002, 0.001}) {
      TileOptions rest;
      rest.eps = relative * diagonal;
      ASSERT_TRUE(tiles->refine(rest).met) << name;
    }
    tiles->setRestPose();
    Vec3d lo(kInfinity), hi(-kInfinity);
    for (const Vec3d& p : mesh->positions) lo = glm::min(lo, p), hi = glm::max(hi, p);
    const double middle = 0.5 * (lo.x + hi.x), half = 0.5 * (hi.x - lo.x);
    for (int motion = 0; motion < 2; ++motion) {
      TriangleMesh moved = *mesh;
      for (std::size_t v = 0; v < moved.positions.size(); ++v) {
        Vec3d& p = moved.positions[v];
        if (motion == 0) {
          const double angle = 0.3 * std::max(0.0, (p.x - middle) / half), c = std::cos(angle), s = std::sin(angle);
          p = Vec3d(p.x, c * p.y - s * p.z, s * p.y + c * p.z);
        } else {
          const double wiggle = 1e-4 * diagonal;
          p = Vec3d(p.z + 0.1 * diagonal, p.x, p.y) + wiggle * Vec3d(std::sin(3.0 * v), std::cos(5.0 * v), std::sin(7.0 * v));
        }
      }
      ASSERT_TRUE(tiles->setPositions(moved.positions, FormsAtNewPositions::CarryFromRestPose).ok());
      for (double relative : {0.002, 0.001}) {
        TileOptions options;
        options.eps = relative * diagonal;
        const RefineResult result = tiles->refine(options);
        const std::string label = std::string(name) + (motion == 0 ? " twist " : " rigid+noise ") + std::to_string(relative);
        EXPECT_TRUE(result.met) << label << ": " << result.reason;
        EXPECT_LE(result.maxBound, options.eps) << label;
        const verify::VerifyReport report = expectVerified(moved, result, options.eps, 100'000, label, 1);
        std::printf("%-34s %8zu triangles, faces carried %5zu, made %5zu, measured/bound max %.3f\n", label.c_str(),
                    result.mesh.triangles.size(), result.formFacesCarried, result.formFacesMade, report.measuredOverBoundMax);
        carriedFaces += result.formFacesCarried;
        ++runs;
      }
    }
  }
  EXPECT_EQ(runs, 16u);
  EXPECT_GT(carriedFaces, 0u);
}

// Found by a random sweep of carried forms (seed 212, run 2): target at 0.0368% of its
// diagonal, the rest pose refined at 0.57 of that eps, a rotation by 1.92 rad, a translation
// and a bend of 0.0018 of the diagonal. The rest's snapshot, carried to the coarser eps, had
// depth-1 cells whose value was the largest of the children made before one failed, no bound
// of the others; it passed there and 6 output samples exceeded their bounds (by up to 23%).
TEST(TilesShared, FormsCarriedFromAFinerEpsAreBounds) {
  const std::filesystem::path file = std::filesystem::path(LOOPBOUND_SHARED_DATA_DIR) / "target.obj";
  if (!std::filesystem::exists(file)) GTEST_SKIP() << "no " << file;
  Expected<TriangleMesh> mesh = readMesh(file);
  ASSERT_TRUE(mesh.ok()) << mesh.error().what();
  Expected<TileRefiner> tiles = TileRefiner::build(*mesh);
  ASSERT_TRUE(tiles.ok());
  const double diagonal = tiles->boundingBoxDiagonal();
  TileOptions options;
  options.eps = 0.0021361696227580186;  // (0.0368% of the diagonal)
  TileOptions rest = options;
  rest.eps *= 0.57260621323215832;
  ASSERT_TRUE(tiles->refine(rest).met);
  tiles->setRestPose();
  const Vec3d axis(0.90539177924121206, -0.38769378627888901, -0.1730874176916723);
  const double angle = 1.9222397376707256, c = std::cos(angle), s = std::sin(angle), bend = 0.0018057075766604554;
  TriangleMesh moved = *mesh;
  for (Vec3d& p : moved.positions) {
    Vec3d q = p;
    q.y += bend * diagonal * std::sin(4.0 * q.x / diagonal);
    q = q * c + glm::cross(axis, q) * s + axis * glm::dot(axis, q) * (1 - c);  // (Rodrigues)
    p = q + Vec3d(0.3 * diagonal);
  }
  ASSERT_TRUE(tiles->setPositions(moved.positions, FormsAtNewPositions::CarryFromRestPose).ok());
  const RefineResult result = tiles->refine(options);
  EXPECT_TRUE(result.met) << result.reason;
  EXPECT_GT(result.formFacesCarried, 0u);
  expectVerified(moved, result, options.eps, 60'000, "target carried to 0.0368%");  // (no bound violations among its checks)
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
