// Tiled refinement (refine/tiles.h): over the closed meshes of data/ (valences 3..12 and 32,
// demo, torus, the Platonic solids) and jittered copies, at several eps: every certified bound
// meets eps, and verify::verifyRefinement checks the result against OpenSubdiv (limit ->
// output and output -> limit at equal parameters, closed 2-manifold with the input's Euler
// characteristic, neighbours within one level); results are identical for any thread count;
// open and tagged meshes (general faces) verify the same way; the level cap is reported.
#include <gtest/gtest.h>

#include <cmath>
#include <algorithm>
#include <cstdio>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <thread>

#include <glm/gtc/matrix_transform.hpp>
#include <tbb/parallel_for.h>

#include "bounds_test_util.h"
#include "expected_counts.h"
#include "normals_test_util.h"
#include "result_test_util.h"
#include "verify_test_util.h"
#include "loopbound/mesh/io.h"
#include "loopbound/mesh/validate.h"
#include "loopbound/refine/adaptive.h"
#include "loopbound/refine/tiles.h"
#include "loopbound/verify/verify.h"

namespace loopbound::refine {
namespace {

using verify::testing::expectVerified;

/// Appends to `meshes` a copy of each that `take` accepts, its control points moved by up to
/// 1% of its diagonal per coordinate (uniform, from `seed`), named "<name>+jitter".
template <class Take>
void addJitteredCopies(std::vector<std::pair<std::string, TriangleMesh>>& meshes, std::uint64_t seed, Take&& take) {
  std::mt19937_64 random(seed);
  const std::size_t count = meshes.size();
  for (std::size_t i = 0; i < count; ++i) {
    if (!take(meshes[i].first, meshes[i].second)) continue;
    TriangleMesh jittered = meshes[i].second;
    const double diagonal = boundingBoxDiagonal(jittered.positions);
    std::uniform_real_distribution<double> noise(-0.01 * diagonal, 0.01 * diagonal);
    for (Vec3d& p : jittered.positions) p += Vec3d(noise(random), noise(random), noise(random));
    meshes.emplace_back(meshes[i].first + "+jitter", std::move(jittered));
  }
}

std::vector<std::pair<std::string, TriangleMesh>> tileMeshes() {
  auto meshes = testing::closedMeshesIn(LOOPBOUND_DATA_DIR);
  addJitteredCopies(meshes, 23, [](const std::string&, const TriangleMesh& mesh) { return mesh.triangles.size() <= 2000; });
  return meshes;
}


/// `mesh` refined at relative * its diagonal with both kinds of bound (the default: distance
/// forms on whole level-1 faces, which verify checks as distances; and every bound
/// parametric): met, every bound within eps, verified against OpenSubdiv (expectVerified),
/// the count as in the checked-in table, and printed against the adaptive refiner's. Returns
/// the runs made (2).
std::size_t expectBothBoundsVerify(const std::string& name, const TriangleMesh& mesh, double relative) {
  Expected<TileRefiner> tiles = TileRefiner::build(mesh);
  EXPECT_TRUE(tiles.ok()) << name << ": " << tiles.error().what();
  Expected<AdaptiveRefiner> adaptive = AdaptiveRefiner::build(mesh);
  EXPECT_TRUE(adaptive.ok()) << name;
  if (!tiles || !adaptive) return 0;
  std::size_t runs = 0;
  for (bool parametric : {false, true}) {
    TileOptions options;
    options.eps = relative * tiles->boundingBoxDiagonal();
    options.parametricBounds = parametric;
    const RefineResult result = tiles->refine(options);
    const std::string label = name + " " + std::to_string(relative) + (parametric ? " parametric" : "");
    EXPECT_TRUE(result.met) << label << ": " << result.reason;
    EXPECT_EQ(result.triangleBound.size(), result.mesh.triangles.size());
    for (double b : result.triangleBound)
      if (!(b <= options.eps)) {
        ADD_FAILURE() << label << ": bound " << b << " above eps " << options.eps;
        break;
      }
    EXPECT_EQ(result.parametricBounds, parametric) << label;
    if (parametric) {
      EXPECT_EQ(result.distanceFormTriangles, 0u) << label;
    }
    const verify::VerifyReport report = expectVerified(mesh, result, options.eps, 100'000, label);
    testing::expectTileTriangleCount(name + (parametric ? " parametric" : ""), relative, result.mesh.triangles.size());
    RefineOptions adaptiveOptions;
    adaptiveOptions.eps = options.eps;
    adaptiveOptions.parametricBounds = parametric;
    adaptiveOptions.computeDomains = false;
    const RefineResult reference = adaptive->refine(adaptiveOptions);
    std::printf("%-26s eps %.1f%% %-10s: tiles %8zu triangles (max level %d, %zu of the distance form), adaptive %8zu; "
                "measured/bound max %.3f\n",
                name.c_str(), 100 * relative, parametric ? "parametric" : "distance", result.mesh.triangles.size(),
                result.maxLevel, result.distanceFormTriangles, reference.mesh.triangles.size(), report.measuredOverBoundMax);
    ++runs;
  }
  return runs;
}

TEST(Tiles, EveryBoundMeetsEpsAndVerifiesAgainstOpenSubdiv) {
  std::size_t runs = 0;
  for (const auto& [name, mesh] : tileMeshes())
    for (double relative : {0.005, 0.002}) runs += expectBothBoundsVerify(name, mesh, relative);
  EXPECT_GE(runs, 40u);
}

/// Meshes with general faces (refine/general_faces.h): the open and creased meshes of
/// data/open (boundary vertices of 1 to 4 faces, infinitely sharp edges and corners,
/// semi-sharp edges of 0.5 to 3), three of them with EDGE_AND_CORNER (boundary vertices of one
/// face are corners), closed meshes with tags (a single sharp edge: two darts; the sharp
/// sides of a face: crease vertices; corner tags; semi-sharp creases on demo, decayed by the
/// feature configurations), and jittered copies.
std::vector<std::pair<std::string, TriangleMesh>> featureMeshes() {
  std::vector<std::pair<std::string, TriangleMesh>> meshes;
  auto load = [](const std::string& name) {
    Expected<TriangleMesh> mesh = readMesh(std::string(LOOPBOUND_DATA_DIR) + "/" + name);
    EXPECT_TRUE(mesh.ok()) << name;
    return mesh.ok() ? *mesh : TriangleMesh{};
  };
  for (const char* name : {"open/disc.obj", "open/strip.obj", "open/tube.obj", "open/cube_sharp.obj", "open/cube_semisharp.obj"})
    meshes.emplace_back(name, load(name));
  for (const char* name : {"open/disc.obj", "open/strip.obj", "open/tube.obj"}) {
    TriangleMesh mesh = load(name);
    mesh.tags.interpolateBoundary = 1;
    meshes.emplace_back(std::string(name) + "+corners", std::move(mesh));
  }
  TriangleMesh dart = load("icosahedron.obj");
  dart.tags.creases.push_back({dart.triangles[0][0], dart.triangles[0][1], 10.0f});
  meshes.emplace_back("icosahedron+dart", std::move(dart));
  TriangleMesh crease = load("valence_7.obj");
  for (int k = 0; k < 3; ++k) crease.tags.creases.push_back({crease.triangles[3][k], crease.triangles[3][(k + 1) % 3], 10.0f});
  meshes.emplace_back("valence_7+crease", std::move(crease));
  TriangleMesh corners = load("valence_5.obj");
  corners.tags.corners = {{0, 10.0f}, {3, 10.0f}};
  meshes.emplace_back("valence_5+corners", std::move(corners));
  TriangleMesh semi = load("demo.obj");
  const std::array<float, 3> sharpness{0.5f, 1.5f, 2.5f};
  for (std::size_t t = 0; t < 3; ++t)
    for (int k = 0; k < 3; ++k) semi.tags.creases.push_back({semi.triangles[40 * t][k], semi.triangles[40 * t][(k + 1) % 3], sharpness[t]});
  meshes.emplace_back("demo+semisharp", std::move(semi));
  addJitteredCopies(meshes, 29, [](const std::string& name, const TriangleMesh&) { return name.find('+') == std::string::npos; });
  return meshes;
}

// General faces: every bound meets eps, and the result verifies against OpenSubdiv (its
// boundary and crease rules) both ways, open or closed as the input, balanced, at coarse and
// fine eps and with both kinds of bound; the counts are in the checked-in table, and printed
// against the adaptive refiner's.
TEST(Tiles, OpenAndTaggedMeshesVerifyAgainstOpenSubdiv) {
  std::size_t runs = 0;
  for (const auto& [name, mesh] : featureMeshes())
    for (double relative : {0.005, 0.001}) runs += expectBothBoundsVerify(name, mesh, relative);
  EXPECT_GE(runs, 60u);
}

// A general face's evaluation: limit normals at every output vertex (its grid's corner
// normals, and the feature rows' at level-1 vertices on a boundary; OpenSubdiv's on the
// meshes without sharp tags, unit elsewhere), the same
// triangles with them, every thread count the same result, refining again, concurrent calls
// and new positions as a fresh refiner, and the level cap reported with the output closed as
// the input.
TEST(Tiles, GeneralFacesNormalsThreadsRepeatsAndCap) {
  for (const auto& [name, mesh] : featureMeshes()) {
    if (name.find("jitter") != std::string::npos || name == "demo+semisharp") continue;
    SCOPED_TRACE(name);
    Expected<TileRefiner> tiles = TileRefiner::build(mesh);
    ASSERT_TRUE(tiles.ok());
    TileOptions options;
    options.eps = 0.002 * tiles->boundingBoxDiagonal();
    options.threads = 1;
    const RefineResult plain = tiles->refine(options);
    options.computeNormals = true;
    const RefineResult withNormals = tiles->refine(options);
    EXPECT_EQ(withNormals.mesh.triangles, plain.mesh.triangles);
    EXPECT_EQ(withNormals.triangleBound, plain.triangleBound);
    // (Positions to rounding: with normals a fan face evaluates from its chain's nets.)
    ASSERT_EQ(withNormals.mesh.positions.size(), plain.mesh.positions.size());
    for (std::size_t v = 0; v < plain.mesh.positions.size(); ++v)
      ASSERT_LE(glm::length(withNormals.mesh.positions[v] - plain.mesh.positions[v]), 1e-14 * tiles->boundingBoxDiagonal()) << v;
    // (OpenSubdiv's, where the normal is one: along a sharp crease or at a sharp corner each
    // side has its own, and a shared vertex can match only one.)
    if (!normals_testing::hasInfinitelySharpTags(mesh)) {
      EXPECT_GT(normals_testing::worstAgreementWithOpenSubdiv(mesh, withNormals), 1.0 - 1e-9);
    } else {
      for (const Vec3d& n : withNormals.mesh.normals) ASSERT_NEAR(glm::length(n), 1.0, 1e-12);
    }
    options.computeNormals = false;
    options.threads = 2;
    testing::expectSameResult(tiles->refine(options), plain);
    // A fresh refiner at another eps first, then this one: the same result; and new
    // positions give a fresh build's.
    Expected<TileRefiner> other = TileRefiner::build(mesh);
    ASSERT_TRUE(other.ok());
    TileOptions first = options;
    first.eps = 0.0005 * tiles->boundingBoxDiagonal();
    (void)other->refine(first);
    testing::expectSameResult(other->refine(options), plain);
    TriangleMesh moved = mesh;
    for (std::size_t v = 0; v < moved.positions.size(); ++v) {
      const double t = static_cast<double>(v);
      moved.positions[v] += 0.01 * tiles->boundingBoxDiagonal() * Vec3d(std::cos(1.7 * t), -std::sin(t), std::sin(0.3 * t));
    }
    ASSERT_TRUE(other->setPositions(moved.positions).ok());
    Expected<TileRefiner> fresh = TileRefiner::build(moved);
    ASSERT_TRUE(fresh.ok());
    TileOptions at = options;
    at.eps = 0.002 * fresh->boundingBoxDiagonal();
    testing::expectSameResult(other->refine(at), fresh->refine(at));
    // Concurrent calls at two eps on one refiner (its general faces' bounds made and published
    // by whichever call comes first), from TBB tasks that refine in parallel themselves.
    {
      Expected<TileRefiner> shared = TileRefiner::build(mesh);
      ASSERT_TRUE(shared.ok());
      std::vector<RefineResult> results(6);
      tbb::parallel_for(std::size_t{0}, results.size(), [&](std::size_t i) {
        TileOptions concurrent = options;
        concurrent.eps = (i % 2 ? 0.0005 : 0.002) * shared->boundingBoxDiagonal();
        results[i] = shared->refine(concurrent);
      });
      for (std::size_t i = 0; i < results.size(); ++i) {
        TileOptions alone = options;
        alone.eps = (i % 2 ? 0.0005 : 0.002) * shared->boundingBoxDiagonal();
        Expected<TileRefiner> single = TileRefiner::build(mesh);
        ASSERT_TRUE(single.ok());
        testing::expectSameResult(results[i], single->refine(alone));
      }
    }
    // The level cap: not met, said so, and the output still closed as the input, balanced
    // and within its reported bounds.
    TileOptions cap;
    cap.eps = 1e-6 * tiles->boundingBoxDiagonal();
    cap.maxLevel = 3;
    const RefineResult capped = tiles->refine(cap);
    EXPECT_FALSE(capped.met);
    EXPECT_EQ(capped.shortfall, Shortfall::MaxLevel);
    verify::VerifyOptions verifyOptions;
    verifyOptions.eps = cap.eps;
    verifyOptions.maxLimitSamples = 20'000;
    Expected<verify::VerifyReport> report = verify::verifyRefinement(mesh, capped, {}, verifyOptions);
    ASSERT_TRUE(report.ok()) << report.error().what();
    EXPECT_TRUE(report->watertight) << report->topologyProblem;
    EXPECT_EQ(report->eulerInput, report->eulerOutput);
    EXPECT_TRUE(report->balanced) << report->balanceProblem;
    EXPECT_EQ(report->boundViolations, 0u);
    // An eps below the round-off slack (nothing can pass): every face at the cap, bounded there
    // only, the same closed-as-the-input output within its bounds.
    cap.eps = 1e-300;
    const RefineResult hopeless = tiles->refine(cap);
    EXPECT_FALSE(hopeless.met);
    EXPECT_EQ(hopeless.maxLevel, 3);
    Expected<verify::VerifyReport> hopelessReport = verify::verifyRefinement(mesh, hopeless, {}, verifyOptions);
    ASSERT_TRUE(hopelessReport.ok()) << hopelessReport.error().what();
    EXPECT_TRUE(hopelessReport->watertight) << hopelessReport->topologyProblem;
    EXPECT_EQ(hopelessReport->boundViolations, 0u);
  }
}

// The triangle cap (TileOptions::maxTriangles) is known before the output is made: over it
// the result is empty and says so; at or under it, the same result as without a cap.
TEST(Tiles, TriangleCapIsReported) {
  TriangleMesh mesh;
  ASSERT_TRUE(testing::readSimpleObj(std::string(LOOPBOUND_DATA_DIR) + "/demo.obj", mesh));
  Expected<TileRefiner> tiles = TileRefiner::build(mesh);
  ASSERT_TRUE(tiles.ok());
  TileOptions options;
  options.eps = 0.002 * tiles->boundingBoxDiagonal();
  const RefineResult free = tiles->refine(options);
  ASSERT_TRUE(free.met);
  options.maxTriangles = free.mesh.triangles.size();
  testing::expectSameResult(tiles->refine(options), free);
  options.maxTriangles = free.mesh.triangles.size() - 1;
  RefineResult capped = free;  // (into a used result: its arrays are emptied)
  tiles->refine(options, capped);
  EXPECT_FALSE(capped.met);
  EXPECT_EQ(capped.shortfall, Shortfall::MaxTriangles);
  EXPECT_TRUE(capped.mesh.triangles.empty() && capped.mesh.positions.empty() && capped.triangleBound.empty());
  EXPECT_NE(capped.reason.find(std::to_string(free.mesh.triangles.size()) + " triangles"), std::string::npos) << capped.reason;
  // An eps far out of reach: refused at once by the default cap, not allocated.
  TileOptions hopeless;
  hopeless.eps = 1e-14 * tiles->boundingBoxDiagonal();
  const RefineResult refused = tiles->refine(hopeless);
  EXPECT_FALSE(refused.met);
  EXPECT_EQ(refused.shortfall, Shortfall::MaxTriangles);
  EXPECT_TRUE(refused.mesh.triangles.empty());
}

// The distance forms (TileBuildOptions::distanceForms) bound whole level-1 faces and their
// pieces as the adaptive refiner bounds a leaf: fewer triangles where level-1 faces nearly
// pass (demo at 0.5%: 5,402 -> 2,496), each triangle they bound counted, and the parametric
// bounds of a refiner built with them are exactly a refiner's built without them. (Whether
// the output verifies is EveryBoundMeetsEpsAndVerifiesAgainstOpenSubdiv's.)
TEST(Tiles, DistanceFormsKeepMoreFacesWholeAndParametricBoundsIgnoreThem) {
  std::size_t fewer = 0, runs = 0;
  for (const auto& [name, mesh] : tileMeshes()) {
    Expected<TileRefiner> withForms = TileRefiner::build(mesh);
    TileBuildOptions plainBuild;
    plainBuild.distanceForms = false;
    Expected<TileRefiner> without = TileRefiner::build(mesh, plainBuild);
    ASSERT_TRUE(withForms.ok() && without.ok()) << name;
    for (double relative : {0.005, 0.002, 0.001}) {
      TileOptions options;
      options.eps = relative * withForms->boundingBoxDiagonal();
      const RefineResult tight = withForms->refine(options);
      const RefineResult plain = without->refine(options);
      ASSERT_TRUE(tight.met && plain.met) << name << " " << relative;
      EXPECT_TRUE(plain.parametricBounds);
      EXPECT_EQ(plain.distanceFormTriangles, 0u);
      EXPECT_LE(tight.distanceFormPieces, tight.distanceFormTriangles);
      EXPECT_LE(tight.distanceFormTriangles, tight.mesh.triangles.size());
      if (tight.mesh.triangles.size() < plain.mesh.triangles.size()) {
        ++fewer;
        EXPECT_GT(tight.distanceFormTriangles, 0u) << name << " " << relative;
      }
      options.parametricBounds = true;
      const RefineResult parametric = withForms->refine(options);
      testing::expectSameResult(parametric, plain);
      EXPECT_EQ(parametric.parametricBounds, plain.parametricBounds);
      ++runs;
    }
  }
  EXPECT_GE(runs, 20u);
  // (Measured: 11 of the 96 runs; most of these small meshes reach depth 1 or more
  // everywhere, where the forms do not apply.)
  EXPECT_GE(fewer, 8u) << "the distance forms should keep faces whole on demo and the jittered meshes";
}

// The distance forms are computed per eps, per unit (a regular face, a fan) that eps needs,
// each only as far as that eps can tell, and kept for later calls (the last four eps; the
// lower bounds for every eps). A refiner that has met every eps from 0.01% to 1% (refined
// once at each, at a low level cap) must give at each eps exactly what a fresh refiner gives:
// the same decisions (a unit it leaves out passes with its a-priori bounds, or cannot pass at
// depths 0 and 1 by its lower bounds; a form left loose passes anyway) and the same reported
// bounds (a snapshot depends on the positions and the eps only). So must a refiner that met
// the eps in another order, finest first. One that computes every form, complete, at
// setPositions (TileBuildOptions::formsAtSetPositions; built at other positions first) must
// give the same triangles with bounds no larger (it reports every form).
TEST(Tiles, FormsComputedForOtherEpsChangeNothing) {
  std::size_t runs = 0, withForms = 0, reportedTighter = 0;
  for (const auto& [name, mesh] : tileMeshes()) {
    Expected<TileRefiner> everyEps = TileRefiner::build(mesh), finestFirst = TileRefiner::build(mesh);
    TriangleMesh moved = mesh;
    for (Vec3d& p : moved.positions) p = Vec3d(p.x, 1.25 * p.y, p.z);
    TileBuildOptions upFront;
    upFront.formsAtSetPositions = true;
    Expected<TileRefiner> atSetPositions = TileRefiner::build(moved, upFront);
    ASSERT_TRUE(everyEps.ok() && finestFirst.ok() && atSetPositions.ok()) << name;
    ASSERT_TRUE(atSetPositions->setPositions(mesh.positions).ok());
    const double diagonal = everyEps->boundingBoxDiagonal();
    for (double relative : {0.0001, 0.0002, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.0003, 0.0015, 0.003}) {
      TileOptions options;
      options.eps = relative * diagonal;
      options.maxLevel = 2;
      (void)everyEps->refine(options);
    }
    for (double relative : {0.0005, 0.005, 0.002, 0.001}) {
      TileOptions options;
      options.eps = relative * diagonal;
      const RefineResult afterAll = everyEps->refine(options), afterOthers = finestFirst->refine(options);
      const RefineResult upFrontResult = atSetPositions->refine(options);
      Expected<TileRefiner> fresh = TileRefiner::build(mesh);
      ASSERT_TRUE(fresh.ok()) << name;
      const RefineResult first = fresh->refine(options);
      SCOPED_TRACE(name + " at " + std::to_string(relative));
      ASSERT_TRUE(first.met);
      testing::expectSameResult(afterAll, first);
      testing::expectSameResult(afterOthers, first);
      // Every form computed and reported: the same triangles, bounds no larger.
      EXPECT_EQ(upFrontResult.mesh.positions, first.mesh.positions);
      EXPECT_EQ(upFrontResult.mesh.triangles, first.mesh.triangles);
      EXPECT_EQ(upFrontResult.triangleLevel, first.triangleLevel);
      EXPECT_EQ(upFrontResult.met, first.met);
      ASSERT_EQ(upFrontResult.triangleBound.size(), first.triangleBound.size());
      std::size_t tighter = 0;
      for (std::size_t t = 0; t < first.triangleBound.size(); ++t) {
        EXPECT_LE(upFrontResult.triangleBound[t], first.triangleBound[t]) << t;
        tighter += upFrontResult.triangleBound[t] < first.triangleBound[t] ? 1 : 0;
      }
      EXPECT_LE(upFrontResult.maxBound, first.maxBound);
      EXPECT_GE(upFrontResult.distanceFormTriangles, first.distanceFormTriangles);
      reportedTighter += tighter > 0 ? 1 : 0;
      withForms += first.distanceFormTriangles > 0 ? 1 : 0;
      ++runs;
    }
  }
  EXPECT_GE(runs, 40u);
  EXPECT_GE(withForms, runs / 4) << "the runs should use the distance forms";
  EXPECT_GT(reportedTighter, 0u) << "formsAtSetPositions should report tighter bounds somewhere";
}

// A fan face evaluates its points from its own net when they are all on its grid of depth 3
// (coarse eps) and from its chain's nets otherwise; its triangles come from a template
// shared by the fans of the same chain. High valences at a coarse and a fine eps take both
// paths (at the fine one the chains reach level 6 and beyond).
TEST(Tiles, FansVerifyAtCoarseAndFineEps) {
  for (const char* name : {"valence_12.obj", "pole_32.obj", "valence_3.obj"}) {
    TriangleMesh mesh;
    ASSERT_TRUE(testing::readSimpleObj(std::string(LOOPBOUND_DATA_DIR) + "/" + name, mesh));
    Expected<TileRefiner> tiles = TileRefiner::build(mesh);
    ASSERT_TRUE(tiles.ok());
    for (double relative : {0.005, 0.0003}) {
      TileOptions options;
      options.eps = relative * tiles->boundingBoxDiagonal();
      const RefineResult result = tiles->refine(options);
      ASSERT_TRUE(result.met) << name << " " << relative << ": " << result.reason;
      if (relative < 0.001) {
        EXPECT_GE(result.maxLevel, 6) << name;
      }
      expectVerified(mesh, result, options.eps, 60'000, std::string(name) + " " + std::to_string(relative));
    }
  }
}

// Limit normals: unit, and OpenSubdiv's limit normals (at the uniform level holding every
// output vertex, matched through the triangles' dyadic parameters) at every output vertex:
// level-1 vertices (tangent masks), regular tiles, and the chains' tiles around
// extraordinary vertices of valence 3 to 12.
TEST(Tiles, SplitNormalsAreEachSidesLimitNormal) {
  // As the adaptive refiner's (test_refine.cpp): each triangle corner on an infinitely sharp
  // crease or at a corner takes its own side's normal (mesh.normalIndices; tiles.cpp's split
  // normals pass over the general faces), checked against Bfr, at a coarse and a fine eps.
  std::size_t split = 0;
  for (const normals_testing::NamedMesh& c : normals_testing::sharpFeatureMeshes(LOOPBOUND_DATA_DIR))
    for (double relative : {0.005, 0.001}) {
      SCOPED_TRACE(c.name + " at " + std::to_string(relative));
      const RefineResult r = normals_testing::refineWithNormals<TileRefiner, TileOptions>(c.mesh, relative, /*sameOnThreadsAndKept=*/true);
      split += normals_testing::expectSplitNormalsOfBfr(c, r, /*trueLimitNormals=*/true);
    }
  EXPECT_GT(split, 100u);
}

TEST(Tiles, NormalsAreUnitLimitNormals) {
  for (const char* name : {"valence_3.obj", "valence_8.obj", "valence_12.obj", "demo.obj"}) {
    SCOPED_TRACE(name);
    TriangleMesh mesh;
    ASSERT_TRUE(testing::readSimpleObj(std::string(LOOPBOUND_DATA_DIR) + "/" + name, mesh));
    Expected<TileRefiner> tiles = TileRefiner::build(mesh);
    ASSERT_TRUE(tiles.ok());
    TileOptions options;
    options.eps = 0.002 * tiles->boundingBoxDiagonal();
    const RefineResult plain = tiles->refine(options);
    options.computeNormals = true;
    const RefineResult r = tiles->refine(options);
    EXPECT_TRUE(plain.mesh.normals.empty());
    // The same triangles and bounds; positions to rounding (with normals a fan face always
    // evaluates from its chain's nets, which rounds differently from its own net).
    EXPECT_EQ(r.mesh.triangles, plain.mesh.triangles);
    EXPECT_EQ(r.triangleBound, plain.triangleBound);
    ASSERT_EQ(r.mesh.positions.size(), plain.mesh.positions.size());
    double moved = 0.0;
    for (std::size_t v = 0; v < r.mesh.positions.size(); ++v) moved = std::max(moved, glm::length(r.mesh.positions[v] - plain.mesh.positions[v]));
    EXPECT_LE(moved, 1e-14 * tiles->boundingBoxDiagonal());
    ASSERT_EQ(r.mesh.normals.size(), r.mesh.positions.size());
    ASSERT_LE(r.maxLevel, 8);
    const double worst = normals_testing::worstAgreementWithOpenSubdiv(mesh, r);
    EXPECT_GT(worst, 1.0 - 1e-9);
  }
}

// At coarse eps input faces are output whole (level 0), cut into Fig. 6's pieces towards
// neighbours that are not: their bounds come from their children's, the output stays
// closed, balanced and within eps, and there are fewer triangles than four per input face.
TEST(Tiles, WholeInputFacesAtCoarseEps) {
  std::size_t wholeFaces = 0, pieces = 0, runs = 0;
  for (const auto& [name, mesh] : testing::closedMeshesIn(LOOPBOUND_DATA_DIR)) {
    Expected<TileRefiner> tiles = TileRefiner::build(mesh);
    ASSERT_TRUE(tiles.ok()) << name;
    for (double relative : {0.05, 0.02, 0.01}) {
      TileOptions options;
      options.eps = relative * tiles->boundingBoxDiagonal();
      const RefineResult r = tiles->refine(options);
      ASSERT_TRUE(r.met) << name;
      const auto level0 = static_cast<std::size_t>(std::count(r.triangleLevel.begin(), r.triangleLevel.end(), std::uint8_t{0}));
      EXPECT_GE(level0, r.wholeTriangles) << name;
      wholeFaces += r.wholeTriangles;
      pieces += level0 - r.wholeTriangles;
      if (r.wholeTriangles == 0) continue;
      EXPECT_LT(r.mesh.triangles.size(), 4 * mesh.triangles.size()) << name;
      expectVerified(mesh, r, options.eps, 50'000, name + " " + std::to_string(relative));
      ++runs;
    }
  }
  EXPECT_GE(runs, 4u);
  EXPECT_GT(wholeFaces, 500u);
  EXPECT_GT(pieces, 10u);  // both kinds: whole faces with and without cut sides
  std::printf("whole input faces %zu, their extra pieces %zu, in %zu runs\n", wholeFaces, pieces, runs);
}

TEST(Tiles, ResultIsIdenticalForAnyThreadCount) {
  TriangleMesh mesh;
  ASSERT_TRUE(testing::readSimpleObj(std::string(LOOPBOUND_DATA_DIR) + "/demo.obj", mesh));
  Expected<TileRefiner> tiles = TileRefiner::build(mesh);
  ASSERT_TRUE(tiles.ok());
  TileOptions options;
  options.eps = 0.001 * tiles->boundingBoxDiagonal();
  options.threads = 1;
  const RefineResult serial = tiles->refine(options);
  options.threads = 0;
  const RefineResult parallel = tiles->refine(options);
  EXPECT_EQ(serial.mesh.positions, parallel.mesh.positions);
  EXPECT_EQ(serial.mesh.triangles, parallel.mesh.triangles);
  EXPECT_EQ(serial.triangleBound, parallel.triangleBound);

  // Into a reused result: the same output, replaced entirely, in the arrays it had.
  RefineResult reused = tiles->refine(options);
  options.eps = 0.005 * tiles->boundingBoxDiagonal();
  const RefineResult coarser = tiles->refine(options);
  const Vec3d* storage = reused.mesh.positions.data();
  tiles->refine(options, reused);
  EXPECT_EQ(reused.mesh.positions.data(), storage);  // smaller: no reallocation
  EXPECT_EQ(reused.mesh.positions, coarser.mesh.positions);
  EXPECT_EQ(reused.mesh.triangles, coarser.mesh.triangles);
  EXPECT_EQ(reused.triangleBound, coarser.triangleBound);
  EXPECT_EQ(reused.triangleLevel, coarser.triangleLevel);
  ASSERT_EQ(reused.triangleDomain.size(), coarser.triangleDomain.size());
  EXPECT_EQ(reused.maxBound, coarser.maxBound);
  EXPECT_EQ(reused.met, coarser.met);

  // The reused arrays keep their contents until written: every element must be, also
  // growing from a coarser result and with normals and domains.
  options.eps = 0.0005 * tiles->boundingBoxDiagonal();
  options.computeNormals = true;
  const RefineResult finer = tiles->refine(options);
  tiles->refine(options, reused);
  testing::expectSameResult(reused, finer);
  // Without domains (the triangle passes' fast paths), growing from the coarser result again.
  options.computeNormals = false;
  options.computeDomains = false;
  options.eps = 0.005 * tiles->boundingBoxDiagonal();
  tiles->refine(options, reused);
  options.eps = 0.0005 * tiles->boundingBoxDiagonal();
  const RefineResult plain = tiles->refine(options);
  tiles->refine(options, reused);
  testing::expectSameResult(reused, plain);
  EXPECT_TRUE(reused.mesh.normals.empty() && reused.triangleDomain.empty());
  // And a refused eps leaves nothing of the previous output.
  options.eps = -1.0;
  tiles->refine(options, reused);
  EXPECT_TRUE(reused.mesh.positions.empty() && reused.mesh.normals.empty() && reused.mesh.triangles.empty() &&
              reused.triangleBound.empty() && reused.triangleLevel.empty() && reused.triangleDomain.empty());
  EXPECT_FALSE(reused.reason.empty());
}

// refine() bounds the chains around extraordinary vertices beyond the build's levels when an
// eps needs them and keeps them for the next calls: any sequence of calls gives each call the
// result of a fresh refiner, also from several threads at once.
TEST(Tiles, RefiningAgainGivesWhatAFreshRefinerGives) {
  // A finer eps after a coarser one continues the fans' chains from the levels the earlier
  // call bounded (and from its corner nets); the result must be a fresh refiner's bit for
  // bit. Fans of valence 3, 5, 8 and 32, and demo's mix.
  for (const char* name : {"valence_3.obj", "valence_5.obj", "valence_8.obj", "demo.obj"}) {
    TriangleMesh mesh;
    ASSERT_TRUE(testing::readSimpleObj(std::string(LOOPBOUND_DATA_DIR) + "/" + name, mesh));
    Expected<TileRefiner> tiles = TileRefiner::build(mesh);
    ASSERT_TRUE(tiles.ok());
    for (double relative : {0.005, 0.001, 0.0002, 0.00005, 0.001}) {
      TileOptions options;
      options.eps = relative * tiles->boundingBoxDiagonal();
      const RefineResult again = tiles->refine(options), first = TileRefiner::build(mesh)->refine(options);
      EXPECT_EQ(again.mesh.positions, first.mesh.positions) << name << " " << relative;
      EXPECT_EQ(again.mesh.triangles, first.mesh.triangles) << name << " " << relative;
      EXPECT_EQ(again.triangleBound, first.triangleBound) << name << " " << relative;
    }
  }
  TriangleMesh mesh;
  ASSERT_TRUE(testing::readSimpleObj(std::string(LOOPBOUND_DATA_DIR) + "/pole_32.obj", mesh));
  Expected<TileRefiner> tiles = TileRefiner::build(mesh);
  ASSERT_TRUE(tiles.ok());
  const double diagonal = tiles->boundingBoxDiagonal();
  for (double relative : {0.001, 0.001, 0.01, 0.0003, 0.001}) {
    Expected<TileRefiner> fresh = TileRefiner::build(mesh);
    ASSERT_TRUE(fresh.ok());
    TileOptions options;
    options.eps = relative * diagonal;
    const RefineResult again = tiles->refine(options), first = fresh->refine(options);
    EXPECT_GE(first.maxLevel, relative < 0.005 ? 5 : 1);  // chains beyond the build's levels
    EXPECT_EQ(again.mesh.positions, first.mesh.positions) << relative;
    EXPECT_EQ(again.mesh.triangles, first.mesh.triangles) << relative;
    EXPECT_EQ(again.triangleBound, first.triangleBound) << relative;
  }
  Expected<TileRefiner> shared = TileRefiner::build(mesh);
  ASSERT_TRUE(shared.ok());
  std::vector<RefineResult> results(4);
  std::vector<std::thread> threads;
  for (std::size_t i = 0; i < results.size(); ++i)
    threads.emplace_back([&, i] {
      TileOptions options;
      options.eps = (i % 2 ? 0.0003 : 0.001) * diagonal;
      options.threads = 1;
      results[i] = shared->refine(options);
    });
  for (std::thread& thread : threads) thread.join();
  // And from TBB tasks, each refining in parallel itself (a thread waiting inside one call
  // may run another task's call: refine holds no lock across its parallel work).
  Expected<TileRefiner> nestedRefiner = TileRefiner::build(mesh);
  ASSERT_TRUE(nestedRefiner.ok());
  std::vector<RefineResult> nested(8);
  tbb::parallel_for(std::size_t{0}, nested.size(), [&](std::size_t i) {
    TileOptions options;
    options.eps = (i % 2 ? 0.0003 : 0.001) * diagonal / double(1 + i / 2);
    nested[i] = nestedRefiner->refine(options);
  });
  for (std::size_t i = 0; i < results.size(); ++i) {
    TileOptions options;
    options.eps = (i % 2 ? 0.0003 : 0.001) * diagonal;
    const RefineResult fresh = TileRefiner::build(mesh)->refine(options);
    EXPECT_EQ(results[i].mesh.triangles, fresh.mesh.triangles) << i;
    EXPECT_EQ(results[i].triangleBound, fresh.triangleBound) << i;
  }
  for (std::size_t i = 0; i < nested.size(); ++i) {
    TileOptions options;
    options.eps = (i % 2 ? 0.0003 : 0.001) * diagonal / double(1 + i / 2);
    const RefineResult fresh = TileRefiner::build(mesh)->refine(options);
    EXPECT_EQ(nested[i].mesh.triangles, fresh.mesh.triangles) << i;
    EXPECT_EQ(nested[i].triangleBound, fresh.triangleBound) << i;
  }
}

TEST(Tiles, NewPositionsGiveTheRefinementOfTheMovedMesh) {
  TriangleMesh mesh;
  ASSERT_TRUE(testing::readSimpleObj(std::string(LOOPBOUND_DATA_DIR) + "/demo.obj", mesh));
  Expected<TileRefiner> tiles = TileRefiner::build(mesh);
  ASSERT_TRUE(tiles.ok());
  TriangleMesh moved = mesh;
  for (Vec3d& p : moved.positions) p = Vec3d(1.5 * p.x, p.y + 0.1 * p.x * p.x, p.z - 0.2);
  // A fine refinement first: its chains, bounded beyond the build's levels and kept for the
  // next calls, are of the old positions and must not outlive them.
  TileOptions options;
  options.eps = 0.0002 * tiles->boundingBoxDiagonal();
  ASSERT_TRUE(tiles->refine(options).met);
  ASSERT_TRUE(tiles->setPositions(moved.positions).ok());
  Expected<TileRefiner> fresh = TileRefiner::build(moved);
  ASSERT_TRUE(fresh.ok());
  for (double relative : {0.002, 0.0002}) {
    options.eps = relative * fresh->boundingBoxDiagonal();
    const RefineResult a = tiles->refine(options), b = fresh->refine(options);
    EXPECT_TRUE(a.met);
    EXPECT_EQ(a.mesh.positions, b.mesh.positions);
    EXPECT_EQ(a.mesh.triangles, b.mesh.triangles);
    EXPECT_EQ(a.triangleBound, b.triangleBound);
  }
  std::vector<Vec3d> wrong(moved.positions.size() - 1);
  EXPECT_FALSE(tiles->setPositions(wrong).ok());
  std::vector<Vec3d> infinite = moved.positions;
  infinite[3].y = kInfinity;
  Status refused = tiles->setPositions(infinite);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.error().what().find("vertex 3"), std::string::npos) << refused.error().what();
}

/// The motions of the bound-transport tests, relative to the mesh's diagonal: rigid (a
/// rotation and a translation: every carried bound is the rest's), a gentle bend (most carry),
/// a deformation far from any affine map (most are made again), a scaled mirror image and a
/// flattening.
struct PoseChange {
  const char* name;
  std::function<Vec3d(const Vec3d&)> move;
};
std::vector<PoseChange> poseChanges(double diagonal) {
  const glm::dmat4 rotation = glm::rotate(glm::dmat4(1.0), 0.9, glm::normalize(Vec3d(1, 2, -1)));
  auto rigid = [rotation, diagonal](const Vec3d& p) { return Vec3d(rotation * glm::dvec4(p, 1.0)) + Vec3d(0.4 * diagonal, 0.0, -0.2 * diagonal); };
  return {
      {"rigid", rigid},
      {"bend", [rigid, diagonal](const Vec3d& p) { return rigid(p + Vec3d(0.0, 0.02 * diagonal * std::sin(3.0 * p.x / diagonal), 0.0)); }},
      {"deformation", [diagonal](const Vec3d& p) {
         return Vec3d(1.7 * p.x, p.y + 0.3 * diagonal * std::sin(6.0 * p.z / diagonal), 0.6 * p.z + 0.2 * p.x * p.x / diagonal);
       }},
      // A mirror image scaled threefold (an affine map: the bounds scale, the forms stay), and
      // a flattening to near a plane (A nearly singular).
      {"mirror x3", [](const Vec3d& p) { return Vec3d(-3.0 * p.x, 3.0 * p.y, 3.0 * p.z); }},
      {"flattened", [diagonal](const Vec3d& p) { return Vec3d(p.x, p.y, 1e-4 * p.z + 0.001 * diagonal * std::sin(p.x / diagonal)); }},
  };
}

TEST(Tiles, ReusedFormsArraysKeepNothingOfEarlierPoses) {
  // setPositions keeps the forms and lower bounds that nothing holds any more, and the next
  // poses reuse their arrays (TileRefiner's FormsCache spares). A refiner that refined at
  // other poses and eps first must then give what a fresh refiner gives: at a new pose, and
  // carried from a rest pose made there, every counter included.
  std::size_t compared = 0;
  for (const char* name : {"demo.obj", "valence_5.obj", "pole_32.obj", "open/disc.obj"}) {
    TriangleMesh mesh;
    ASSERT_TRUE(testing::readSimpleObj(std::string(LOOPBOUND_DATA_DIR) + "/" + name, mesh));
    Expected<TileRefiner> used = TileRefiner::build(mesh);
    ASSERT_TRUE(used.ok()) << name;
    const double diagonal = used->boundingBoxDiagonal();
    const std::vector<PoseChange> changes = poseChanges(diagonal);
    auto posed = [&](const PoseChange& change, const std::vector<Vec3d>& from) {
      std::vector<Vec3d> out = from;
      for (Vec3d& p : out) p = change.move(p);
      return out;
    };
    auto refineAt = [&](TileRefiner& refiner, double relative) {
      TileOptions options;
      options.eps = relative * diagonal;
      return refiner.refine(options);
    };
    // Earlier poses: the rest of the mesh at three eps, then the deformation at two.
    for (double relative : {0.005, 0.001, 0.0003}) (void)refineAt(*used, relative);
    ASSERT_TRUE(used->setPositions(posed(changes[2], mesh.positions)).ok());
    for (double relative : {0.002, 0.0005}) (void)refineAt(*used, relative);
    // The bend: a new pose, then the rest pose of a rigid motion carried from it.
    TriangleMesh bent = mesh;
    bent.positions = posed(changes[1], mesh.positions);
    ASSERT_TRUE(used->setPositions(bent.positions).ok());
    Expected<TileRefiner> fresh = TileRefiner::build(bent);
    ASSERT_TRUE(fresh.ok()) << name;
    auto expectSame = [&](const RefineResult& a, const RefineResult& b, const char* what) {
      SCOPED_TRACE(std::string(name) + ": " + what);
      testing::expectSameResult(a, b);
      EXPECT_EQ(a.formFacesMade, b.formFacesMade);
      EXPECT_EQ(a.formFacesCarried, b.formFacesCarried);
      EXPECT_EQ(a.generalFacesCarried, b.generalFacesCarried);
      ++compared;
    };
    for (double relative : {0.001, 0.005}) expectSame(refineAt(*used, relative), refineAt(*fresh, relative), "new pose");
    used->setRestPose();
    fresh->setRestPose();
    const std::vector<Vec3d> frame = posed(changes[0], bent.positions);
    ASSERT_TRUE(used->setPositions(frame, FormsAtNewPositions::CarryFromRestPose).ok());
    ASSERT_TRUE(fresh->setPositions(frame, FormsAtNewPositions::CarryFromRestPose).ok());
    for (double relative : {0.001, 0.005, 0.0005}) expectSame(refineAt(*used, relative), refineAt(*fresh, relative), "carried");
  }
  EXPECT_EQ(compared, 4u * 5u);
}

TEST(Tiles, FormsCarriedFromTheRestPoseVerifyAtTheMovedPositions) {
  // Per mesh and eps: build and refine at the rest pose (making its forms), setRestPose, then
  // per motion setPositions(moved, CarryFromRestPose) and refine: every bound within eps and
  // verified against OpenSubdiv at the moved mesh. Rigid motion carries (nearly) every face's
  // forms and keeps the triangles of a fresh refiner of the moved mesh to 1%; the
  // deformation sends most faces back to be made at the new positions. Both ways of making
  // the rest's forms: per eps in refine(), and every form at setPositions.
  std::vector<std::pair<std::string, TriangleMesh>> meshes;
  for (const char* name : {"demo.obj", "valence_3.obj", "valence_9.obj", "pole_32.obj", "torus.obj"}) {
    TriangleMesh mesh;
    ASSERT_TRUE(testing::readSimpleObj(std::string(LOOPBOUND_DATA_DIR) + "/" + name, mesh));
    meshes.emplace_back(name, std::move(mesh));
  }
  std::size_t runs = 0;
  for (const auto& [name, mesh] : meshes) {
    for (bool atSetPositions : {false, true}) {
      TileBuildOptions buildOptions;
      buildOptions.formsAtSetPositions = atSetPositions;
      Expected<TileRefiner> tiles = TileRefiner::build(mesh, buildOptions);
      ASSERT_TRUE(tiles.ok()) << name;
      const double diagonal = tiles->boundingBoxDiagonal();
      const std::array<double, 2> relative{0.005, 0.001};
      for (double r : relative) {
        TileOptions rest;
        rest.eps = r * diagonal;
        ASSERT_TRUE(tiles->refine(rest).met) << name;
      }
      tiles->setRestPose();
      for (const PoseChange& change : poseChanges(diagonal)) {
        TriangleMesh moved = mesh;
        for (Vec3d& p : moved.positions) p = change.move(p);
        ASSERT_TRUE(tiles->setPositions(moved.positions, FormsAtNewPositions::CarryFromRestPose).ok());
        Expected<TileRefiner> fresh = TileRefiner::build(moved);
        ASSERT_TRUE(fresh.ok());
        for (double r : relative) {
          // (The rest pose's eps: a rotation changes the axis-aligned box, hence a relative
          // eps, and a snapshot made at another eps decides differently.)
          TileOptions options;
          options.eps = r * diagonal;
          const RefineResult carried = tiles->refine(options);
          const RefineResult reference = fresh->refine(options);
          const std::string label = name + std::string(atSetPositions ? " (forms at setPositions) " : " ") + change.name + " " + std::to_string(r);
          EXPECT_TRUE(carried.met) << label << ": " << carried.reason;
          for (double b : carried.triangleBound)
            if (!(b <= options.eps)) {
              ADD_FAILURE() << label << ": bound " << b << " above eps " << options.eps;
              break;
            }
          expectVerified(moved, carried, options.eps, 60'000, label);
          const double ratio = static_cast<double>(carried.mesh.triangles.size()) / static_cast<double>(reference.mesh.triangles.size());
          std::printf("%-44s %-12s eps %.1f%%: %6zu triangles (fresh %6zu, %.3f); faces carried %5zu, made %5zu (fresh %5zu)\n",
                      (name + (atSetPositions ? " at setPositions" : "")).c_str(), change.name, 100 * r,
                      carried.mesh.triangles.size(), reference.mesh.triangles.size(), ratio, carried.formFacesCarried,
                      carried.formFacesMade, reference.formFacesMade);
          if (std::string(change.name) == "rigid") {
            EXPECT_LE(ratio, 1.01) << label;
            EXPECT_EQ(carried.formFacesMade, 0u) << label;  // (nothing is made again: the bounds are the rest's)
            if (reference.formFacesMade > 0) {
              EXPECT_GT(carried.formFacesCarried, 0u) << label;
            }
          }
          if (std::string(change.name) == "deformation" && !atSetPositions && reference.formFacesMade > 0) {
            EXPECT_GT(carried.formFacesMade, carried.formFacesCarried) << label;
          }
          ++runs;
        }
      }
    }
  }
  EXPECT_EQ(runs, meshes.size() * 2 * 5 * 2);
}

TEST(Tiles, ARestPoseRefinedBelowTheFramesEpsKeepsAMarginForTheMotion) {
  // A frame carries the rest's finest snapshot at or below its eps (down to half): refined at
  // the rest also at 0.9 eps, its forms were tightened further, and a motion that stretches
  // (a bend: ||A|| above 1) makes fewer of them fail, so fewer are made again; under a rigid
  // motion no more than without it. Every result verified at the moved mesh.
  std::size_t fewer = 0, checked = 0;
  for (const char* name : {"torus.obj", "valence_9.obj", "demo.obj"}) {
    TriangleMesh mesh;
    ASSERT_TRUE(testing::readSimpleObj(std::string(LOOPBOUND_DATA_DIR) + "/" + name, mesh));
    const double diagonal = boundingBoxDiagonal(mesh.positions);
    std::array<std::size_t, 2> made{}, madeRigid{};
    for (int margin = 0; margin < 2; ++margin) {
      Expected<TileRefiner> tiles = TileRefiner::build(mesh);
      ASSERT_TRUE(tiles.ok()) << name;
      TileOptions options;
      options.eps = 0.002 * diagonal;
      ASSERT_TRUE(tiles->refine(options).met) << name;
      if (margin) {
        TileOptions finer = options;
        finer.eps *= 0.9;
        ASSERT_TRUE(tiles->refine(finer).met) << name;
      }
      tiles->setRestPose();
      TriangleMesh moved = mesh;
      for (const PoseChange& change : poseChanges(diagonal))
        if (std::string(change.name) == "bend")
          for (Vec3d& p : moved.positions) p = change.move(p);
      {
        // Under a rigid motion nothing is made again: where the finer snapshot lacks a part
        // (a lower bound ruled it out there) or stopped its depth-1 cells at one that failed,
        // the unit carries the snapshot at the frame's eps.
        TriangleMesh turned = mesh;
        for (const PoseChange& change : poseChanges(diagonal))
          if (std::string(change.name) == "rigid")
            for (Vec3d& p : turned.positions) p = change.move(p);
        ASSERT_TRUE(tiles->setPositions(turned.positions, FormsAtNewPositions::CarryFromRestPose).ok());
        const RefineResult rigid = tiles->refine(options);
        EXPECT_TRUE(rigid.met) << name;
        madeRigid[static_cast<std::size_t>(margin)] = rigid.formFacesMade;
        expectVerified(turned, rigid, options.eps, 60'000, std::string(name) + " rigid");
      }
      ASSERT_TRUE(tiles->setPositions(moved.positions, FormsAtNewPositions::CarryFromRestPose).ok());
      const RefineResult carried = tiles->refine(options);
      const std::string label = std::string(name) + (margin ? " (rest also at 0.9 eps)" : "");
      EXPECT_TRUE(carried.met) << label;
      expectVerified(moved, carried, options.eps, 60'000, label);
      made[static_cast<std::size_t>(margin)] = carried.formFacesMade;
      std::printf("%-34s bend at 0.2%%: %6zu triangles; faces carried %5zu, made %5zu\n", label.c_str(), carried.mesh.triangles.size(),
                  carried.formFacesCarried, carried.formFacesMade);
    }
    fewer += made[1] < made[0] ? 1 : 0;
    // Under a rigid motion nothing is made again, with the margin or without (where the
    // rest's depth-1 cells stopped at one that failed, it fails here too).
    EXPECT_EQ(madeRigid[0], 0u) << name << ": faces made again under a rigid motion";
    EXPECT_EQ(madeRigid[1], 0u) << name << ": faces made again under a rigid motion, with the margin";
    ++checked;
  }
  EXPECT_EQ(fewer, checked);
}

TEST(Tiles, GeneralFacesBoundsCarriedFromTheRestPoseVerify) {
  // The general faces (boundaries, creases, darts, corner tags, semi-sharp features) carry
  // their cells' and pieces' bounds from the rest pose by the fit of each face's net: every
  // carried result verifies against OpenSubdiv at the moved mesh; under rigid motion every
  // general face's bounds are carried and the triangles are a fresh refiner's (to 1%).
  std::size_t runs = 0;
  for (const auto& [name, mesh] : featureMeshes()) {
    if (name.find("jitter") != std::string::npos) continue;
    Expected<TileRefiner> tiles = TileRefiner::build(mesh);
    ASSERT_TRUE(tiles.ok()) << name;
    const double diagonal = tiles->boundingBoxDiagonal();
    const std::array<double, 2> relative{0.005, 0.001};
    std::array<std::size_t, 2> restTriangles{};
    for (std::size_t k = 0; k < 2; ++k) {
      TileOptions rest;
      rest.eps = relative[k] * diagonal;
      const RefineResult at = tiles->refine(rest);
      ASSERT_TRUE(at.met) << name;
      restTriangles[k] = at.mesh.triangles.size();
    }
    tiles->setRestPose();
    for (const PoseChange& change : poseChanges(diagonal)) {
      const std::string motion = change.name;
      if (motion == "mirror x3") continue;  // (the forms' test covers it; general bounds carry as any)
      TriangleMesh moved = mesh;
      for (Vec3d& p : moved.positions) p = change.move(p);
      ASSERT_TRUE(tiles->setPositions(moved.positions, FormsAtNewPositions::CarryFromRestPose).ok());
      for (std::size_t k = 0; k < 2; ++k) {
        TileOptions options;
        options.eps = relative[k] * diagonal;
        const RefineResult carried = tiles->refine(options);
        const std::string label = name + " " + motion + " " + std::to_string(relative[k]);
        EXPECT_TRUE(carried.met) << label << ": " << carried.reason;
        expectVerified(moved, carried, options.eps, 60'000, label);
        std::printf("%-26s %-12s eps %.1f%%: %6zu triangles (rest %6zu); general faces carried %4zu\n", name.c_str(), motion.c_str(),
                    100 * relative[k], carried.mesh.triangles.size(), restTriangles[k], carried.generalFacesCarried);
        if (motion == "rigid") {
          EXPECT_GT(carried.generalFacesCarried, 0u) << label;
          EXPECT_LE(static_cast<double>(carried.mesh.triangles.size()), 1.01 * static_cast<double>(restTriangles[k])) << label;
        }
        ++runs;
      }
    }
  }
  EXPECT_EQ(runs, 12u * 4 * 2);
}

TEST(Tiles, FormsCarriedFromAnotherEpsVerify) {
  // The rest pose refined at other eps than the frames' (a renderer changing its eps, a
  // camera): the snapshot nearest below or above is carried. Its bounds were made only as
  // far as its own eps could tell; where a face's depth-1 cells stopped at one that failed,
  // the cells' value had been the largest of those made, no bound of the others: carried to
  // a coarser eps it passed and was output (target at 0.037%: bounds exceeded by up to 23%).
  std::size_t runs = 0;
  for (const char* name : {"demo.obj", "pole_32.obj", "valence_5.obj", "open/disc.obj", "open/tube.obj"}) {
    TriangleMesh mesh;
    ASSERT_TRUE(testing::readSimpleObj(std::string(LOOPBOUND_DATA_DIR) + "/" + name, mesh));
    const double diagonal = boundingBoxDiagonal(mesh.positions);
    for (double restScale : {0.55, 0.8, 1.6}) {
      Expected<TileRefiner> tiles = TileRefiner::build(mesh);
      ASSERT_TRUE(tiles.ok()) << name;
      for (double relative : {0.003, 0.0004}) {
        TileOptions rest;
        rest.eps = restScale * relative * diagonal;
        ASSERT_TRUE(tiles->refine(rest).met) << name;
      }
      tiles->setRestPose();
      // The bend, shrunk by 15%: the carried bounds shrink too (||A|| = 0.85).
      TriangleMesh moved = mesh;
      for (Vec3d& p : moved.positions) p = 0.85 * poseChanges(diagonal)[1].move(p);
      ASSERT_TRUE(tiles->setPositions(moved.positions, FormsAtNewPositions::CarryFromRestPose).ok());
      for (double relative : {0.003, 0.0004}) {
        TileOptions options;
        options.eps = relative * diagonal;
        const RefineResult carried = tiles->refine(options);
        const std::string label = std::string(name) + " rest x" + std::to_string(restScale) + " " + std::to_string(relative);
        EXPECT_TRUE(carried.met) << label << ": " << carried.reason;
        EXPECT_LE(carried.maxBound, options.eps) << label;
        expectVerified(moved, carried, options.eps, 60'000, label);
        ++runs;
      }
    }
  }
  EXPECT_EQ(runs, 30u);
}

TEST(Tiles, CarriedFormsAreTheSameForAnyThreadCountAndWithoutARestPoseRecomputed) {
  TriangleMesh mesh;
  ASSERT_TRUE(testing::readSimpleObj(std::string(LOOPBOUND_DATA_DIR) + "/demo.obj", mesh));
  const double diagonal = boundingBoxDiagonal(mesh.positions);
  TriangleMesh moved = mesh;
  for (Vec3d& p : moved.positions) p = poseChanges(diagonal)[1].move(p);  // (the bend)
  std::array<RefineResult, 2> carried;
  for (int threads : {1, 2}) {
    Expected<TileRefiner> tiles = TileRefiner::build(mesh);
    ASSERT_TRUE(tiles.ok());
    TileOptions options;
    options.eps = 0.001 * diagonal;
    options.threads = threads;
    ASSERT_TRUE(tiles->refine(options).met);
    tiles->setRestPose();
    ASSERT_TRUE(tiles->setPositions(moved.positions, FormsAtNewPositions::CarryFromRestPose).ok());
    carried[static_cast<std::size_t>(threads - 1)] = tiles->refine(options);
  }
  EXPECT_GT(carried[0].formFacesCarried, 0u);
  EXPECT_EQ(carried[0].mesh.triangles, carried[1].mesh.triangles);
  EXPECT_EQ(carried[0].triangleBound, carried[1].triangleBound);
  EXPECT_EQ(carried[0].formFacesCarried, carried[1].formFacesCarried);
  // Without a rest pose CarryFromRestPose recomputes: the result of a fresh refiner.
  Expected<TileRefiner> tiles = TileRefiner::build(mesh);
  ASSERT_TRUE(tiles.ok());
  ASSERT_TRUE(tiles->setPositions(moved.positions, FormsAtNewPositions::CarryFromRestPose).ok());
  TileOptions options;
  options.eps = 0.001 * diagonal;
  const RefineResult recomputed = tiles->refine(options), fresh = TileRefiner::build(moved)->refine(options);
  EXPECT_EQ(recomputed.formFacesCarried, 0u);
  EXPECT_EQ(recomputed.mesh.triangles, fresh.mesh.triangles);
  EXPECT_EQ(recomputed.triangleBound, fresh.triangleBound);
}

TEST(Tiles, UnsupportedInputsAreRefused) {
  // Boundary interpolation "none" (OpenSubdiv makes the boundary faces holes), and
  // semi-sharp features with Chaikin's method (decayed over the whole mesh, not per patch):
  // errors naming the tag, as the adaptive refiner's.
  TriangleMesh open;
  ASSERT_TRUE(testing::readSimpleObj(std::string(LOOPBOUND_DATA_DIR) + "/open/disc.obj", open));
  open.tags.interpolateBoundary = 0;
  Expected<TileRefiner> refused = TileRefiner::build(open);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.error().what().find("interpolateboundary"), std::string::npos) << refused.error().what();
  TriangleMesh chaikin;
  ASSERT_TRUE(testing::readSimpleObj(std::string(LOOPBOUND_DATA_DIR) + "/tetrahedron.obj", chaikin));
  chaikin.tags.creases.push_back({0, 1, 2.5f});
  chaikin.tags.creaseMethod = 1;
  refused = TileRefiner::build(chaikin);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.error().what().find("Chaikin"), std::string::npos) << refused.error().what();
  chaikin.tags.creases.back().sharpness = 10.0f;  // infinitely sharp: no decay, accepted
  EXPECT_TRUE(TileRefiner::build(chaikin).ok());

  // Coordinates that validateMesh refuses (not finite, beyond +-2^500): an error naming the
  // vertex, as setPositions gives, not overflowing bounds (such a mesh had made refine
  // throw std::bad_alloc).
  TriangleMesh closed;
  ASSERT_TRUE(testing::readSimpleObj(std::string(LOOPBOUND_DATA_DIR) + "/tetrahedron.obj", closed));
  for (double bad : {std::nan(""), std::numeric_limits<double>::infinity(), 0x1p501}) {
    TriangleMesh broken = closed;
    broken.positions[1].z = bad;
    refused = TileRefiner::build(broken);
    ASSERT_FALSE(refused.ok()) << bad;
    EXPECT_NE(refused.error().what().find("vertex 1"), std::string::npos) << refused.error().what();
  }
}

TEST(Tiles, LevelCapIsReported) {
  TriangleMesh mesh;
  ASSERT_TRUE(testing::readSimpleObj(std::string(LOOPBOUND_DATA_DIR) + "/torus.obj", mesh));
  Expected<TileRefiner> tiles = TileRefiner::build(mesh);
  ASSERT_TRUE(tiles.ok());
  TileOptions options;
  options.eps = 1e-7 * tiles->boundingBoxDiagonal();
  options.maxLevel = 3;
  const RefineResult result = tiles->refine(options);
  EXPECT_FALSE(result.met);
  EXPECT_EQ(result.shortfall, Shortfall::MaxLevel);
  EXPECT_EQ(result.maxLevel, 3);
  EXPECT_NE(result.reason.find("level 3"), std::string::npos) << result.reason;
  EXPECT_EQ(result.mesh.triangles.size(), tiles->numInputFaces() * 4 * 16);  // uniform at the cap
  options.eps = 0.0;
  EXPECT_TRUE(tiles->refine(options).mesh.triangles.empty());

  // At the cap the chains around extraordinary vertices stop there too: the output stays
  // closed, crack-free and balanced, every bound holds, and the shortfall is reported.
  for (const char* name : {"pole_32.obj", "valence_3.obj", "demo.obj"}) {
    TriangleMesh capped;
    ASSERT_TRUE(testing::readSimpleObj(std::string(LOOPBOUND_DATA_DIR) + "/" + name, capped));
    Expected<TileRefiner> cappedTiles = TileRefiner::build(capped);
    ASSERT_TRUE(cappedTiles.ok());
    for (int maxLevel : {2, 4}) {
      TileOptions cap;
      cap.eps = 1e-6 * cappedTiles->boundingBoxDiagonal();
      cap.maxLevel = maxLevel;
      const RefineResult r = cappedTiles->refine(cap);
      EXPECT_FALSE(r.met) << name;
      EXPECT_EQ(r.maxLevel, maxLevel) << name;
      verify::VerifyOptions verifyOptions;
      verifyOptions.eps = cap.eps;
      verifyOptions.maxLimitSamples = 20'000;
      Expected<verify::VerifyReport> report = verify::verifyRefinement(capped, r, {}, verifyOptions);
      ASSERT_TRUE(report.ok()) << report.error().what();
      EXPECT_TRUE(report->watertight) << name << " " << maxLevel << ": " << report->topologyProblem;
      EXPECT_EQ(report->eulerInput, report->eulerOutput) << name;
      EXPECT_TRUE(report->balanced) << name << " " << maxLevel << ": " << report->balanceProblem;
      EXPECT_EQ(report->boundViolations, 0u) << name << " " << maxLevel;  // the bounds hold, above eps
    }
  }
}

}  // namespace
}  // namespace loopbound::refine
