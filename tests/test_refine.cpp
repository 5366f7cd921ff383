// Adaptive refinement (issue 4) on the bundled closed meshes of data/: the certified bound of
// every output triangle, balance, watertightness, shared vertices at the exact limit points
// (against OpenSubdiv), and the guarantee itself sampled with exact OpenSubdiv limit points.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include "loopbound/refine/adaptive.h"
#include "loopbound/render/closest_point.h"
#include "loopbound/subdiv/uniform.h"
#include "normals_test_util.h"
#include "refine_test_util.h"
#include "result_test_util.h"

namespace loopbound::refine {
namespace {

using loopbound::testing::expectSameResult;
using testing::expectValidRefinement;
using testing::loadMesh;

const std::filesystem::path kData = LOOPBOUND_DATA_DIR;

/// Small meshes: forced splits (tetrahedron, octahedron, icosahedron: every face has
/// three extraordinary corners), single extraordinary vertices of valence 3..12, a pole of
/// valence 32, a regular torus, and the genus-2 demo.
const std::vector<std::string> kSmallMeshes = {
    "tetrahedron.obj", "octahedron.obj", "icosahedron.obj", "valence_3.obj", "valence_4.obj",
    "valence_5.obj",   "valence_7.obj",  "valence_8.obj",   "valence_12.obj", "pole_32.obj",
    "torus.obj",       "demo.obj",
    // Open and creased (issue 5): boundaries with boundary vertices of 1..4 faces, a cube with
    // infinitely sharp edges and corners, one with semi-sharp edges (0.5..3). Far's limit
    // positions are exact on them (no darts; on the semi-sharp cube from ceil(max sharpness)
    // levels on, which the refinement's own levels exceed).
    "open/disc.obj", "open/strip.obj", "open/tube.obj", "open/cube_sharp.obj", "open/cube_semisharp.obj"};

struct Refined {
  TriangleMesh input;
  RefineResult result;
  std::vector<NodeInfo> forest;
  double eps = 0.0;
};

Refined refineFile(const std::string& name, double epsRelative, RefineOptions options = {}) {
  Refined r;
  r.input = loadMesh(kData / name);
  Expected<AdaptiveRefiner> refiner = AdaptiveRefiner::build(r.input);
  EXPECT_TRUE(refiner.ok()) << (refiner.ok() ? "" : refiner.error().what());
  if (!refiner) return r;
  EXPECT_DOUBLE_EQ(refiner->boundingBoxDiagonal(), boundingBoxDiagonal(r.input.positions));
  r.eps = epsRelative * boundingBoxDiagonal(r.input.positions);
  options.eps = r.eps;
  r.result = refiner->refine(options, &r.forest);
  return r;
}

class RefineSmallMesh : public ::testing::TestWithParam<std::string> {};

TEST_P(RefineSmallMesh, MeetsEpsWatertightBalancedSharedVertices) {
  for (double epsRelative : {0.01, 0.002}) {
    SCOPED_TRACE("eps " + std::to_string(epsRelative));
    const Refined r = refineFile(GetParam(), epsRelative);
    expectValidRefinement(r.input, r.result, r.forest, r.eps);
  }
}

TEST_P(RefineSmallMesh, GuaranteeHoldsAtExactLimitSamples) {
  // eps 1% (coarser for meshes with many faces or a high-valence pole): deep enough to
  // exercise pieces and balance, shallow enough for a dense OpenSubdiv reference.
  Refined r;
  for (double epsRelative : {0.01, 0.02, 0.04}) {
    r = refineFile(GetParam(), epsRelative);
    if (r.input.triangles.size() * verify::dyadicGridSize(r.result.maxLevel + 3) <= 3'000'000) break;
  }
  ASSERT_TRUE(r.result.met);
  const double ratio = testing::expectWithinBoundsAgainstOsd(r.input, r.result);
  RecordProperty("max_measured_over_bound", std::to_string(ratio));
  EXPECT_GT(ratio, 0.0);
}

INSTANTIATE_TEST_SUITE_P(Data, RefineSmallMesh, ::testing::ValuesIn(kSmallMeshes),
                         [](const ::testing::TestParamInfo<std::string>& paramInfo) {
                           std::string name = paramInfo.param.substr(0, paramInfo.param.find('.'));
                           for (char& c : name) if (c == '-' || c == '/') c = '_';
                           return name;
                         });

TEST(Refine, UsesPiecesAndBalanceSplits) {
  // A mesh with one extraordinary vertex refines unevenly: there must be leaves with finer
  // neighbours (pieces), and the forest must contain more than one level.
  const Refined r = refineFile("valence_12.obj", 0.002);
  ASSERT_TRUE(r.result.met);
  EXPECT_LT(r.result.wholeTriangles, r.result.leaves);
  EXPECT_GT(r.result.mesh.triangles.size(), r.result.leaves);
  EXPECT_GE(r.result.maxLevel, 2);
}

TEST(Refine, DeterministicAndThreadIndependent) {
  for (const char* name : {"demo.obj", "open/disc.obj", "open/cube_semisharp.obj"}) {
    SCOPED_TRACE(name);
    const TriangleMesh input = loadMesh(kData / name);
    Expected<AdaptiveRefiner> refiner = AdaptiveRefiner::build(input);
    ASSERT_TRUE(refiner.ok());
    RefineOptions options;
    options.eps = 0.002 * refiner->boundingBoxDiagonal();
    options.computeNormals = true;
    options.threads = 1;
    const RefineResult a = refiner->refine(options);
    const RefineResult b = refiner->refine(options);
    options.threads = 2;
    const RefineResult c = refiner->refine(options);
    expectSameResult(a, b);
    expectSameResult(a, c);
  }
}

/// b is a scaled by `scale`, a power of two: the same triangles, and every position and
/// every bound `scale` times a's, bit for bit.
void expectExactlyScaled(const RefineResult& a, const RefineResult& b, double scale) {
  EXPECT_EQ(a.mesh.triangles, b.mesh.triangles);
  ASSERT_EQ(a.mesh.positions.size(), b.mesh.positions.size());
  for (std::size_t v = 0; v < a.mesh.positions.size(); ++v) ASSERT_EQ(scale * a.mesh.positions[v], b.mesh.positions[v]) << v;
  ASSERT_EQ(a.triangleBound.size(), b.triangleBound.size());
  for (std::size_t t = 0; t < a.triangleBound.size(); ++t) ASSERT_EQ(scale * a.triangleBound[t], b.triangleBound[t]) << t;
}

TEST(Refine, ScaledPositionsGiveSameTopology) {
  // Also on an open semi-sharp mesh, whose new positions go through the sharp steps again.
  for (const char* name : {"valence_7.obj", "open/cube_semisharp.obj"}) {
    SCOPED_TRACE(name);
    // Scaling by 2 is exact in floating point and every bound is homogeneous of degree one,
    // so with eps scaled too the decisions, hence the output topology, are identical.
    const TriangleMesh input = loadMesh(kData / name);
    Expected<AdaptiveRefiner> refiner = AdaptiveRefiner::build(input);
    ASSERT_TRUE(refiner.ok());
    RefineOptions options;
    options.eps = 0.003 * refiner->boundingBoxDiagonal();
    const RefineResult a = refiner->refine(options);
    std::vector<Vec3d> scaled = input.positions;
    for (Vec3d& p : scaled) p *= 2.0;
    ASSERT_TRUE(refiner->setPositions(scaled).ok());
    EXPECT_DOUBLE_EQ(refiner->boundingBoxDiagonal(), 2.0 * boundingBoxDiagonal(input.positions));
    options.eps *= 2.0;
    expectExactlyScaled(a, refiner->refine(options), 2.0);
    // New positions that are not a scaling: still valid output.
    std::vector<Vec3d> moved = input.positions;
    for (std::size_t v = 0; v < moved.size(); ++v) moved[v].z += 0.05 * std::sin(static_cast<double>(v));
    ASSERT_TRUE(refiner->setPositions(moved).ok());
    std::vector<NodeInfo> forest;
    TriangleMesh movedMesh = input;
    movedMesh.positions = moved;
    options.eps = 0.003 * refiner->boundingBoxDiagonal();
    const RefineResult c = refiner->refine(options, &forest);
    expectValidRefinement(movedMesh, c, forest, options.eps);
    // Wrong size and non-finite values are input errors.
    EXPECT_FALSE(refiner->setPositions(std::span<const Vec3d>(moved.data(), moved.size() - 1)).ok());
    moved[0].x = std::nan("");
    EXPECT_FALSE(refiner->setPositions(moved).ok());
    moved[0].x = 1e151;  // beyond kMaxCoordinateMagnitude
    EXPECT_FALSE(refiner->setPositions(moved).ok());
  }
}

TEST(Refine, ExtremeScalesScaleTheBoundsExactlyOrWidenThem) {
  // Scaling by 2^k is exact, and so is every operation of the bounds as long as nothing
  // under- or overflows: at 2^+-400 the output is the unscaled one times 2^k, bit for bit,
  // bounds included. At 2^-505 the squares in the norms underflow; the estimators' fallbacks
  // (normUp, the underflow slack) may then only widen the bounds, never narrow them.
  for (const char* name : {"demo.obj", "open/cube_semisharp.obj"}) {
    SCOPED_TRACE(name);
    const TriangleMesh input = loadMesh(kData / name);
    Expected<AdaptiveRefiner> refiner = AdaptiveRefiner::build(input);
    ASSERT_TRUE(refiner.ok());
    RefineOptions options;
    options.eps = 0.001 * refiner->boundingBoxDiagonal();
    const RefineResult unscaled = refiner->refine(options);
    ASSERT_TRUE(unscaled.met);
    for (int k : {-400, 400, -505}) {
      SCOPED_TRACE(k);
      const double scale = std::ldexp(1.0, k);
      TriangleMesh scaledInput = input;
      for (Vec3d& p : scaledInput.positions) p *= scale;
      Expected<AdaptiveRefiner> scaledRefiner = AdaptiveRefiner::build(scaledInput);
      ASSERT_TRUE(scaledRefiner.ok()) << scaledRefiner.error().what();
      RefineOptions scaledOptions = options;
      scaledOptions.eps = options.eps * scale;
      const RefineResult scaled = scaledRefiner->refine(scaledOptions);
      ASSERT_TRUE(scaled.met) << scaled.reason;
      EXPECT_LE(scaled.maxBound, scaledOptions.eps);
      if (k != -505) {
        expectExactlyScaled(unscaled, scaled, scale);
      } else {
        EXPECT_GE(scaled.mesh.numTriangles(), unscaled.mesh.numTriangles());
        EXPECT_GE(scaled.maxBound / scale, 0.9 * unscaled.maxBound);
      }
    }
  }
}

/// `mesh` with unused vertices inserted at the front, in the middle and at the end (faces
/// and tags renumbered), and a corner tag on one of them.
TriangleMesh withUnusedVertices(const TriangleMesh& mesh) {
  TriangleMesh out = mesh;
  const Index middle = static_cast<Index>(mesh.positions.size() / 2);
  auto shifted = [&](Index v) { return v + 1 + (v >= middle ? 1 : 0); };
  out.positions.clear();
  out.positions.push_back(Vec3d(50.0, 50.0, 50.0));
  for (Index v = 0; v < mesh.positions.size(); ++v) {
    if (v == middle) out.positions.push_back(Vec3d(-40.0, 7.0, 3.0));
    out.positions.push_back(mesh.positions[v]);
  }
  out.positions.push_back(Vec3d(1e3, -1e3, 0.0));
  for (Triangle& t : out.triangles)
    for (Index& v : t) v = shifted(v);
  for (EdgeSharpness& e : out.tags.creases) e.v0 = shifted(e.v0), e.v1 = shifted(e.v1);
  for (VertexSharpness& c : out.tags.corners) c.vertex = shifted(c.vertex);
  out.tags.corners.push_back({0, 10.0f});
  return out;
}

TEST(Refine, UnusedVerticesAreLeftOut) {
  // Vertices no face uses are not control points: the output, bounds and box are those of
  // the mesh without them, bit for bit, and setPositions takes the full array.
  for (const char* name : {"demo.obj", "open/cube_semisharp.obj"}) {
    SCOPED_TRACE(name);
    const TriangleMesh plain = loadMesh(kData / name);
    const TriangleMesh padded = withUnusedVertices(plain);
    Expected<AdaptiveRefiner> a = AdaptiveRefiner::build(plain), b = AdaptiveRefiner::build(padded);
    ASSERT_TRUE(a.ok());
    ASSERT_TRUE(b.ok()) << b.error().what();
    EXPECT_EQ(b->numInputVertices(), padded.positions.size());
    EXPECT_EQ(a->boundingBoxDiagonal(), b->boundingBoxDiagonal());
    RefineOptions options;
    options.eps = 0.002 * a->boundingBoxDiagonal();
    const RefineResult ra = a->refine(options), rb = b->refine(options);
    EXPECT_EQ(ra.mesh.triangles, rb.mesh.triangles);
    EXPECT_EQ(ra.mesh.positions, rb.mesh.positions);
    EXPECT_EQ(ra.triangleBound, rb.triangleBound);
    // Animation with the padded numbering: the same as the plain mesh moved alike.
    std::vector<Vec3d> movedPlain = plain.positions, movedPadded = padded.positions;
    for (std::size_t v = 0; v < movedPadded.size(); ++v) movedPadded[v].z += 0.01 * static_cast<double>(v % 7);
    for (std::size_t v = 0, w = 0; w < movedPadded.size(); ++w) {
      const bool unused = w == 0 || w == movedPadded.size() - 1 || w == plain.positions.size() / 2 + 1;
      if (!unused) movedPlain[v++] = movedPadded[w];
    }
    ASSERT_TRUE(a->setPositions(movedPlain).ok());
    ASSERT_TRUE(b->setPositions(movedPadded).ok());
    const RefineResult ma = a->refine(options), mb = b->refine(options);
    EXPECT_EQ(ma.mesh.positions, mb.mesh.positions);
    EXPECT_FALSE(b->setPositions(movedPlain).ok());  // the input's count, unused ones included
  }
}

TEST(Refine, NewPositionsGiveWhatAFreshBuildGives) {
  // Build once, refine many: after setPositions, every cache the refiner keeps of the
  // control points (root nets, the base vertices' limits, the forced faces' midpoints, the
  // sharp steps) must be the new one. The icosahedron's faces all have three extraordinary
  // corners (forced); cube_semisharp is open with semi-sharp creases; normals go through
  // the nets.
  // The icosahedron with one sharp edge takes the tagged path of the level-1 rules
  // (subdiv::StepStencils) for the forced faces away from it.
  for (const char* name : {"icosahedron.obj", "icosahedron.obj+crease", "open/cube_semisharp.obj", "valence_7.obj"}) {
    SCOPED_TRACE(name);
    const std::string file(name);
    const bool crease = file.ends_with("+crease");
    TriangleMesh input = loadMesh(kData / file.substr(0, file.find('+')));
    if (crease) input.tags.creases.push_back({input.triangles[0][0], input.triangles[0][1], 10.0f});
    TriangleMesh moved = input;
    for (std::size_t v = 0; v < moved.positions.size(); ++v) {
      const double t = static_cast<double>(v);
      moved.positions[v] += Vec3d(0.03 * std::cos(1.7 * t), -0.02 * std::sin(t), 0.04 * std::sin(0.3 * t));
    }
    Expected<AdaptiveRefiner> reused = AdaptiveRefiner::build(input);
    Expected<AdaptiveRefiner> fresh = AdaptiveRefiner::build(moved);
    ASSERT_TRUE(reused.ok() && fresh.ok());
    RefineOptions options;
    options.eps = 0.002 * fresh->boundingBoxDiagonal();
    options.computeNormals = true;
    (void)reused->refine(options);  // a refine with the old positions first
    ASSERT_TRUE(reused->setPositions(moved.positions).ok());
    const RefineResult a = reused->refine(options);
    const RefineResult b = fresh->refine(options);
    EXPECT_EQ(a.mesh.triangles, b.mesh.triangles);
    EXPECT_EQ(a.mesh.positions, b.mesh.positions);
    EXPECT_EQ(a.mesh.normals, b.mesh.normals);
    EXPECT_EQ(a.triangleBound, b.triangleBound);
    EXPECT_GT(a.mesh.triangles.size(), input.triangles.size());
  }
}

TEST(Refine, SmallerEpsGivesNoFewerTriangles) {
  for (const char* name : {"valence_5.obj", "pole_32.obj", "demo.obj"}) {
    SCOPED_TRACE(name);
    std::size_t previous = 0;
    for (double epsRelative : {0.02, 0.01, 0.005, 0.002, 0.001}) {
      const Refined r = refineFile(name, epsRelative);
      EXPECT_TRUE(r.result.met);
      EXPECT_GE(r.result.mesh.triangles.size(), previous) << "eps " << epsRelative;
      previous = r.result.mesh.triangles.size();
    }
  }
}

TEST(Refine, TriangleCapIsReported) {
  const Refined full = refineFile("demo.obj", 0.001);
  ASSERT_TRUE(full.result.met);
  RefineOptions options;
  options.maxTriangles = full.result.mesh.triangles.size() / 3;
  const Refined capped = refineFile("demo.obj", 0.001, options);
  EXPECT_FALSE(capped.result.met);
  EXPECT_EQ(capped.result.shortfall, Shortfall::MaxTriangles);
  EXPECT_FALSE(capped.result.reason.empty());
  EXPECT_LE(capped.result.mesh.triangles.size(), options.maxTriangles);
  EXPECT_LT(capped.result.levelCapUsed, full.result.maxLevel);
  // The largest level cap that fits: one level more would not.
  RefineOptions deeper;
  deeper.maxLevel = capped.result.levelCapUsed + 1;
  EXPECT_GT(refineFile("demo.obj", 0.001, deeper).result.mesh.triangles.size(), options.maxTriangles);
  // Still a valid crack-free mesh with honest bounds, some of which exceed eps.
  testing::expectClosedManifold(capped.input, capped.result.mesh);
  testing::expectBalanced(capped.forest);
  EXPECT_GT(capped.result.maxBound, capped.eps);
}

TEST(Refine, TriangleCapIsExactAndStopsEveryRoot) {
  // demo.obj has 624 faces and no forced one: with eps out of reach the refinement at level
  // cap 3 is uniform, 624 * 4^3 = 39,936 triangles. A cap of exactly that fits; one less
  // forces the level cap down to 2 (the count must be exact, not an estimate).
  RefineOptions options;
  options.maxLevel = 3;
  options.maxTriangles = 624 * 64;
  const Refined exact = refineFile("demo.obj", 1e-12, options);
  EXPECT_EQ(exact.result.levelCapUsed, 3);
  EXPECT_EQ(exact.result.mesh.numTriangles(), 624u * 64u);
  EXPECT_EQ(exact.result.shortfall, Shortfall::MaxLevel);
  options.maxTriangles = 624 * 64 - 1;
  const Refined under = refineFile("demo.obj", 1e-12, options);
  EXPECT_EQ(under.result.levelCapUsed, 2);
  EXPECT_EQ(under.result.shortfall, Shortfall::MaxTriangles);
  // At the deepest level cap a single root could make 4^24 leaves: the budget stops the
  // error pass at the split that passes it, not after the root (this would run out of
  // memory otherwise), and the result is the largest cap that fits.
  options.maxLevel = kMaxSupportedLevel;
  options.maxTriangles = 200'000;
  const Refined deep = refineFile("demo.obj", 1e-12, options);
  EXPECT_EQ(deep.result.shortfall, Shortfall::MaxTriangles);
  EXPECT_EQ(deep.result.levelCapUsed, 4);  // 624 * 4^4 = 159,744 <= 200,000 < 624 * 4^5
  EXPECT_EQ(deep.result.mesh.numTriangles(), 624u * 256u);
  // The default cap follows the machine's memory.
  EXPECT_GE(defaultTriangleBudget(), std::size_t{1'000'000});
  EXPECT_LE(defaultTriangleBudget(), std::size_t{1} << 28);
}

TEST(Refine, LevelCapIsReported) {
  RefineOptions options;
  options.maxLevel = 1;
  const Refined r = refineFile("pole_32.obj", 0.0005, options);
  EXPECT_FALSE(r.result.met);
  EXPECT_EQ(r.result.shortfall, Shortfall::MaxLevel);
  EXPECT_LE(r.result.maxLevel, 1);
  EXPECT_GT(r.result.maxBound, r.eps);
  // The reason names the cap and the largest bound to six significant digits, also for a
  // mesh so small that fixed decimals would print it as 0.000000.
  EXPECT_NE(r.result.reason.find("level cap 1"), std::string::npos) << r.result.reason;
  char largest[32];
  std::snprintf(largest, sizeof largest, "%.6g", r.result.maxBound);
  EXPECT_NE(r.result.reason.find(largest), std::string::npos) << r.result.reason;
  TriangleMesh tiny = r.input;
  for (Vec3d& p : tiny.positions) p *= 1e-9;
  Expected<AdaptiveRefiner> tinyRefiner = AdaptiveRefiner::build(tiny);
  ASSERT_TRUE(tinyRefiner.ok());
  RefineOptions tinyOptions = options;
  tinyOptions.eps = r.eps * 1e-9;
  const RefineResult tinyResult = tinyRefiner->refine(tinyOptions);
  ASSERT_FALSE(tinyResult.met);
  std::snprintf(largest, sizeof largest, "%.6g", tinyResult.maxBound);
  EXPECT_NE(tinyResult.reason.find(largest), std::string::npos) << tinyResult.reason;
  EXPECT_EQ(tinyResult.reason.find("0.000000"), std::string::npos) << tinyResult.reason;
  testing::expectClosedManifold(r.input, r.result.mesh);
  testing::expectBalanced(r.forest);
  // The stored bounds are still certified: check them against exact limit samples.
  testing::expectWithinBoundsAgainstOsd(r.input, r.result);
}

// Level cap 0 on a mesh whose faces with two extraordinary corners are split once anyway:
// unmet leaves at the cap next to those forced children still need crack-free pieces (this
// used to crash in the output pass).
TEST(Refine, LevelCapZeroWithUnmetEpsStaysCrackFree) {
  for (const char* name : {"demo.obj", "valence_5.obj", "tetrahedron.obj"}) {
    RefineOptions options;
    options.maxLevel = 0;
    const Refined r = refineFile(name, 1e-9, options);
    EXPECT_FALSE(r.result.met) << name;
    EXPECT_EQ(r.result.shortfall, Shortfall::MaxLevel) << name;
    testing::expectClosedManifold(r.input, r.result.mesh);
    testing::expectBalanced(r.forest);
    testing::expectWithinBoundsAgainstOsd(r.input, r.result);
  }
}

// Faces with two or more extraordinary corners have no table: their four children are
// bounded, and with lookahead the face is output whole where the bound composed from theirs
// meets eps; the paper's rule (lookahead 0) splits every one. The whole faces' bounds must
// hold both ways against OpenSubdiv, also where a neighbour is finer: their crack-free
// pieces come from the children's bounds (or the grandchildren's), without a net of the face.
TEST(Refine, ForcedFacesAreKeptWholeWhereTheirChildrenBoundThem) {
  struct Case {
    const char* name;
    double eps;
    bool parametric;
  };
  bool sawWholeForcedNextToFiner = false;
  for (const Case& c : {Case{"octahedron.obj", 0.05, false}, Case{"icosahedron.obj", 0.05, false},
                        Case{"demo.obj", 0.01, false}, Case{"demo.obj", 0.01, true}}) {
    SCOPED_TRACE(std::string(c.name) + " eps " + std::to_string(c.eps) + (c.parametric ? " parametric" : ""));
    RefineOptions options;
    options.parametricBounds = c.parametric;
    RefineOptions paper = options;
    paper.lookahead = 0;
    const Refined split = refineFile(c.name, c.eps, paper);
    ASSERT_GT(split.result.forcedFaces, 0u);
    EXPECT_EQ(split.result.forcedKeptWhole, 0u);
    const Refined r = refineFile(c.name, c.eps, options);
    ASSERT_TRUE(r.result.met);
    EXPECT_EQ(r.result.forcedFaces, split.result.forcedFaces);
    EXPECT_GT(r.result.forcedKeptWhole, 0u);
    EXPECT_LT(r.result.mesh.triangles.size(), split.result.mesh.triangles.size());
    // Forced faces of these closed untagged meshes: two or more corners of valence != 6.
    std::vector<int> valence(r.input.positions.size(), 0);
    for (const Triangle& t : r.input.triangles)
      for (Index v : t) ++valence[v];
    std::size_t forced = 0, keptWhole = 0;
    for (std::size_t f = 0; f < r.input.triangles.size(); ++f) {
      int extraordinary = 0;
      for (Index v : r.input.triangles[f]) extraordinary += valence[v] != 6 ? 1 : 0;
      const NodeInfo& root = r.forest[f];
      if (extraordinary < 2) continue;
      ++forced;
      if (root.firstChild != kInvalidIndex) continue;
      ++keptWhole;
      for (int k = 0; k < 3; ++k) {
        const Index across = root.linkNode[k];
        if (across != kInvalidIndex && r.forest[across].level == 0 && r.forest[across].firstChild != kInvalidIndex)
          sawWholeForcedNextToFiner = true;
      }
    }
    EXPECT_EQ(forced, r.result.forcedFaces);
    EXPECT_EQ(keptWhole, r.result.forcedKeptWhole);
    expectValidRefinement(r.input, r.result, r.forest, r.eps);
    testing::expectWithinBoundsAgainstOsd(r.input, r.result);
  }
  EXPECT_TRUE(sawWholeForcedNextToFiner);
}

// Lookahead (RefineOptions::lookahead): at a level cap with an unreachable eps every leaf
// fails, so every smooth leaf gets its bound from its children. The forest is the same
// with and without lookahead, so the bounds compare triangle by triangle: never looser,
// clearly tighter on average, and still certified against exact limit samples.
TEST(Refine, LookaheadTightensBoundsAndStaysCertified) {
  for (const char* name : {"demo.obj", "valence_3.obj", "valence_12.obj", "pole_32.obj", "torus.obj"}) {
    SCOPED_TRACE(name);
    std::array<Refined, kMaxLookahead + 1> r;
    for (int depth = 0; depth <= kMaxLookahead; ++depth) {
      RefineOptions options;
      options.maxLevel = 1;
      options.lookahead = depth;
      r[depth] = refineFile(name, 1e-9, options);
      ASSERT_EQ(r[depth].result.shortfall, Shortfall::MaxLevel);
    }
    for (int depth = 1; depth <= kMaxLookahead; ++depth) {
      ASSERT_EQ(r[depth].result.mesh.triangles, r[0].result.mesh.triangles);
      double ratioSum = 0.0, minRatio = 1.0;
      for (std::size_t t = 0; t < r[0].result.triangleBound.size(); ++t) {
        EXPECT_LE(r[depth].result.triangleBound[t], r[depth - 1].result.triangleBound[t]) << "triangle " << t;
        const double ratio = r[depth].result.triangleBound[t] / r[0].result.triangleBound[t];
        ratioSum += ratio;
        minRatio = std::min(minRatio, ratio);
      }
      const double meanRatio = ratioSum / static_cast<double>(r[0].result.triangleBound.size());
      std::printf("  %s lookahead %d: bound ratio to no lookahead mean %.3f, min %.3f\n", name, depth, meanRatio,
                  minRatio);
      EXPECT_LT(meanRatio, 0.95);
      testing::expectWithinBoundsAgainstOsd(r[depth].input, r[depth].result);
    }
  }
}

// The distance form (RefineOptions::parametricBounds false, the default): a whole triangle
// kept by a lookahead may be bounded against T o phi, phi sliding its side midpoints along
// the sides (boundFromChildren). The bound must hold as a two-sided distance, checked
// against OpenSubdiv both ways per triangle (expectWithinBoundsAgainstOsd: exact
// point-triangle distances of limit samples, Bfr searches for the triangle's points); with
// parametricBounds every bound must hold at equal parameters again.
TEST(Refine, DistanceFormBoundsHoldBothWays) {
  for (const char* name : {"demo.obj", "valence_5.obj", "torus.obj"}) {
    SCOPED_TRACE(name);
    const Refined distance = refineFile(name, 0.002);
    RefineOptions strict;
    strict.parametricBounds = true;
    const Refined parametric = refineFile(name, 0.002, strict);
    expectValidRefinement(distance.input, distance.result, distance.forest, distance.eps);
    expectValidRefinement(parametric.input, parametric.result, parametric.forest, parametric.eps);
    EXPECT_FALSE(distance.result.parametricBounds);
    EXPECT_TRUE(parametric.result.parametricBounds);
    EXPECT_GT(distance.result.distanceFormTriangles, 0u);
    EXPECT_LE(distance.result.distanceFormPieces, distance.result.distanceFormTriangles);
    EXPECT_EQ(parametric.result.distanceFormTriangles, 0u);
    EXPECT_LE(distance.result.mesh.numTriangles(), parametric.result.mesh.numTriangles());
    // Lookahead 2 adds the grid of the sixteen grandchildren (gridDistanceBound).
    RefineOptions deeper;
    deeper.lookahead = 2;
    const Refined grid = refineFile(name, 0.002, deeper);
    expectValidRefinement(grid.input, grid.result, grid.forest, grid.eps);
    EXPECT_LE(grid.result.mesh.numTriangles(), distance.result.mesh.numTriangles());
    std::printf("  %s at 0.2%%: %zu triangles (%zu distance form), %zu with parametric bounds, %zu (%zu) with "
                "lookahead 2\n",
                name, distance.result.mesh.numTriangles(), distance.result.distanceFormTriangles,
                parametric.result.mesh.numTriangles(), grid.result.mesh.numTriangles(),
                grid.result.distanceFormTriangles);
    testing::expectWithinBoundsAgainstOsd(distance.input, distance.result);
    testing::expectWithinBoundsAgainstOsd(parametric.input, parametric.result);
    testing::expectWithinBoundsAgainstOsd(grid.input, grid.result);
  }
}

// Crack-free pieces get the distance form too (pieceDistanceBounds): on meshes whose
// refinement mixes levels, some pieces carry it, and every bound holds both ways.
TEST(Refine, PiecesTakeTheDistanceForm) {
  for (const char* name : {"demo.obj", "valence_8.obj"}) {
    SCOPED_TRACE(name);
    const Refined r = refineFile(name, 0.002);
    expectValidRefinement(r.input, r.result, r.forest, r.eps);
    EXPECT_GT(r.result.distanceFormPieces, 0u);
    EXPECT_LT(r.result.wholeTriangles, r.result.mesh.numTriangles());  // there are pieces
    std::printf("  %s at 0.2%%: %zu triangles, %zu pieces of them in distance form\n", name,
                r.result.mesh.numTriangles(), r.result.distanceFormPieces);
    testing::expectWithinBoundsAgainstOsd(r.input, r.result);
  }
}

// Same triangles (the level cap decides), so the bounds compare one by one: the distance
// form is never looser than the parametric bound and tighter for many triangles.
TEST(Refine, DistanceFormIsNeverLooserThanParametric) {
  for (const char* name : {"demo.obj", "valence_7.obj"}) {
    SCOPED_TRACE(name);
    RefineOptions options;
    options.maxLevel = 2;
    const Refined distance = refineFile(name, 1e-9, options);
    options.parametricBounds = true;
    const Refined parametric = refineFile(name, 1e-9, options);
    ASSERT_EQ(distance.result.mesh.triangles, parametric.result.mesh.triangles);
    std::size_t tighter = 0;
    for (std::size_t t = 0; t < distance.result.triangleBound.size(); ++t) {
      EXPECT_LE(distance.result.triangleBound[t], parametric.result.triangleBound[t]) << "triangle " << t;
      if (distance.result.triangleBound[t] < parametric.result.triangleBound[t]) ++tighter;
    }
    EXPECT_EQ(tighter, distance.result.distanceFormTriangles);
    EXPECT_GT(tighter, distance.result.triangleBound.size() / 4);
    std::printf("  %s at level cap 2: %zu of %zu bounds tighter in distance form\n", name, tighter,
                distance.result.triangleBound.size());
    testing::expectWithinBoundsAgainstOsd(distance.input, distance.result);
  }
}

// Lookahead changes which patches are split, never the guarantee: at a reachable eps the
// output meets it, is valid, and has no more triangles than without lookahead.
TEST(Refine, LookaheadMeetsEpsWithFewerTriangles) {
  for (const char* name : {"demo.obj", "valence_5.obj", "torus.obj"}) {
    SCOPED_TRACE(name);
    RefineOptions off;
    off.lookahead = 0;
    const Refined without = refineFile(name, 0.002, off);
    const Refined with = refineFile(name, 0.002);
    ASSERT_TRUE(without.result.met);
    expectValidRefinement(with.input, with.result, with.forest, with.eps);
    EXPECT_LT(with.result.mesh.triangles.size(), without.result.mesh.triangles.size());
  }
}

TEST(Refine, NormalsAreUnitLimitNormals) {
 // Smooth, extraordinary and boundary vertices (OpenSubdiv's crease tangent masks; at
 // interior creases and corners normals[v] is OpenSubdiv's one side, and the corners'
 // split normals are checked by SplitNormalsAreEachSidesLimitNormal), and
 // semi-sharp creases, whose vertices are output before the features decay at a coarse eps
 // (their tangents composed through the configurations' children).
  for (const char* name : {"valence_8.obj", "open/disc.obj", "open/strip.obj", "open/cube_semisharp.obj"}) {
    SCOPED_TRACE(name);
    RefineOptions options;
    options.computeNormals = true;
    const Refined r = refineFile(name, 0.01, options);
    ASSERT_EQ(r.result.mesh.normals.size(), r.result.mesh.positions.size());
    const double worst = normals_testing::worstAgreementWithOpenSubdiv(r.input, r.result);
    EXPECT_GT(worst, 1.0 - 1e-9);
  }
}

TEST(Refine, SplitNormalsAreEachSidesLimitNormal) {
  // On an infinitely sharp crease the limit surface has one normal per side, at a corner one
  // per face: OpenSubdiv's crease and corner tangents give one side's only, which shades the
  // other side wrong along every crease. So each triangle corner takes its own side's normal
  // (mesh.normalIndices), checked against Bfr (normals_testing::expectSplitNormalsOfBfr).
  std::size_t split = 0;
  for (const normals_testing::NamedMesh& c : normals_testing::sharpFeatureMeshes(kData)) {
    SCOPED_TRACE(c.name);
    const RefineResult r = normals_testing::refineWithNormals<AdaptiveRefiner, RefineOptions>(c.mesh, 0.005, /*sameOnThreadsAndKept=*/true);
    split += normals_testing::expectSplitNormalsOfBfr(c, r, /*trueLimitNormals=*/true);
  }
  EXPECT_GT(split, 100u);
}

TEST(Refine, BothEstimatorsAndParametrizationsAreValid) {
  const TriangleMesh input = loadMesh(kData / "valence_5.obj");
  for (auto param : {bounds::Parametrization::Exact, bounds::Parametrization::Uniform}) {
    Expected<AdaptiveRefiner> refiner = AdaptiveRefiner::build(input, BuildOptions{param});
    ASSERT_TRUE(refiner.ok());
    for (auto estimator : {bounds::Estimator::Signed, bounds::Estimator::Paper}) {
      RefineOptions options;
      options.eps = 0.01 * refiner->boundingBoxDiagonal();
      options.estimator = estimator;
      std::vector<NodeInfo> forest;
      const RefineResult r = refiner->refine(options, &forest);
      expectValidRefinement(input, r, forest, options.eps);
      testing::expectWithinBoundsAgainstOsd(input, r);
    }
  }
}

TEST(Refine, CriterionForcesRefinement) {
  // A criterion that asks for more refinement on one half of the model: the output there
  // gets deeper, stays watertight and balanced.
  const TriangleMesh input = loadMesh(kData / "torus.obj");
  Expected<AdaptiveRefiner> refiner = AdaptiveRefiner::build(input);
  ASSERT_TRUE(refiner.ok());
  RefineOptions options;
  options.eps = 0.01 * refiner->boundingBoxDiagonal();
  const RefineResult plain = refiner->refine(options);
  options.criterion = [](const bounds::PatchBound& bound, const std::array<Vec3d, 3>& tri) {
    return tri[0].x > 0.0 && bound.norm > 1e-4;
  };
  options.maxLevel = 6;
  std::vector<NodeInfo> forest;
  const RefineResult r = refiner->refine(options, &forest);
  EXPECT_GT(r.mesh.triangles.size(), plain.mesh.triangles.size());
  EXPECT_GT(r.maxLevel, plain.maxLevel);
  testing::expectClosedManifold(input, r.mesh);
  testing::expectBalanced(forest);
}

// ---- Open and creased meshes (issue 5; the data/open meshes are in kSmallMeshes too) -----

TEST(Refine, SemiSharpFeaturesAreBoundedThroughTheirDecay) {
  // Uniform crease method: a patch at a semi-sharp feature is bounded by the feature walk
  // through its decaying children (refine/feature_patches.h; every rule in play is convex),
  // not split unbounded until the feature has decayed, so at a coarse eps the patches at
  // cube_semisharp's creases (sharpness up to 3) stay whole. Until session 20 every one went
  // to level 3. The output vertices there are the configurations' composed limits; both are
  // checked against exact limits (Bfr, which decays every semi-sharp feature, where Far's
  // level-S masks are not the limit: OsdUniformResult::limitExact).
  const Refined coarse = refineFile("open/cube_semisharp.obj", 0.1);
  ASSERT_TRUE(coarse.result.met);
  EXPECT_EQ(coarse.result.mesh.triangles.size(), 24u);
  expectValidRefinement(coarse.input, coarse.result, coarse.forest, coarse.eps);
  testing::expectWithinBoundsAgainstOsd(coarse.input, coarse.result);
  // Finer: deeper where the walk cannot meet eps, still certified.
  const Refined fine = refineFile("open/cube_semisharp.obj", 0.005);
  ASSERT_TRUE(fine.result.met);
  EXPECT_GT(fine.result.maxLevel, 1);
  expectValidRefinement(fine.input, fine.result, fine.forest, fine.eps);
  testing::expectWithinBoundsAgainstOsd(fine.input, fine.result);

  // Chaikin's method: the whole mesh takes the three steps first (its decay at an edge's
  // far end depends on edges outside a patch's net), so every triangle is at level >= 3.
  TriangleMesh chaikin = loadMesh(kData / "open/cube_semisharp.obj");
  chaikin.tags.creaseMethod = 1;
  Expected<AdaptiveRefiner> refiner = AdaptiveRefiner::build(chaikin);
  ASSERT_TRUE(refiner.ok());
  RefineOptions options;
  options.eps = 0.5 * refiner->boundingBoxDiagonal();
  std::vector<NodeInfo> forest;
  const RefineResult global = refiner->refine(options, &forest);
  ASSERT_TRUE(global.met);
  for (std::uint8_t level : global.triangleLevel) EXPECT_GE(level, 3);
  EXPECT_EQ(global.mesh.triangles.size(), 24u * 64u);
  expectValidRefinement(chaikin, global, forest, options.eps);

  // A level cap the bounds cannot meet eps within: reported, still crack-free.
  RefineOptions capped;
  capped.maxLevel = 1;
  const Refined r = refineFile("open/cube_semisharp.obj", 0.005, capped);
  EXPECT_FALSE(r.result.met);
  EXPECT_EQ(r.result.shortfall, Shortfall::MaxLevel);
  testing::expectCrackFreeClosedOrOpen(r.input, r.result);
}

TEST(Refine, DartVerticesAreAtTheirTrueLimit) {
  // One infinitely sharp edge of the icosahedron: both ends are darts (valence 5). Their
  // limit is the dominant left eigenvector of the dart's ring matrix, not the smooth mask
  // OpenSubdiv's Far uses. Reference: the dart's control point p_L after L uniform steps
  // (no projection) converges to the limit like lambda_2^L, so |ours - p_L| must shrink
  // geometrically while |smooth mask - p_L| settles at the mask's error.
  TriangleMesh input = loadMesh(kData / "icosahedron.obj");
  const Index a = input.triangles[0][0], b = input.triangles[0][1];
  input.tags.creases.push_back({a, b, 10.0f});
  Expected<AdaptiveRefiner> refiner = AdaptiveRefiner::build(input);
  ASSERT_TRUE(refiner.ok()) << refiner.error().what();
  RefineOptions options;
  options.eps = 1e-3 * refiner->boundingBoxDiagonal();
  std::vector<NodeInfo> forest;
  const RefineResult result = refiner->refine(options, &forest);
  expectValidRefinement(input, result, forest, options.eps);
  subdiv::UniformOptions projected;
  projected.levels = 0;
  Expected<TriangleMesh> smoothMask = subdiv::refineUniform(input, projected);
  ASSERT_TRUE(smoothMask.ok());
  for (Index v : {a, b}) {
    std::vector<double> ours, mask;
    for (int level = 4; level <= 8; ++level) {
      subdiv::UniformOptions steps;
      steps.levels = level;
      steps.projectToLimit = false;
      Expected<TriangleMesh> fine = subdiv::refineUniform(input, steps);
      ASSERT_TRUE(fine.ok()) << fine.error().what();
      ours.push_back(glm::length(result.mesh.positions[v] - fine->positions[v]));
      mask.push_back(glm::length(smoothMask->positions[v] - fine->positions[v]));
    }
    for (std::size_t i = 1; i < ours.size(); ++i) EXPECT_LT(ours[i], 0.8 * ours[i - 1]) << "vertex " << v;
    EXPECT_GT(mask.back(), 10.0 * ours.back()) << "vertex " << v << ": the smooth mask is not the dart's limit";
    EXPECT_GT(mask.back(), 0.5 * mask.front()) << "vertex " << v;
  }
}

TEST(Refine, BoundsKeptAboveEpsAreTightOnOpenMeshes) {
  // A leaf at the level cap keeps its bound although it exceeds eps (render --uniform auto
  // certifies uniform levels this way, with a tiny eps). On the disc the certified uniform
  // bound must shrink like the patch size squared (at least 2x per level), hold against
  // OpenSubdiv, and level 1 must already meet 0.5% of the diagonal as adaptive refinement
  // does with at most level 1.
  const TriangleMesh input = loadMesh(kData / "open/disc.obj");
  Expected<AdaptiveRefiner> refiner = AdaptiveRefiner::build(input);
  ASSERT_TRUE(refiner.ok());
  double previous = kInfinity;
  for (int level = 1; level <= 4; ++level) {
    RefineOptions options;
    options.eps = std::numeric_limits<double>::min();
    options.maxLevel = level;
    const RefineResult r = refiner->refine(options);
    EXPECT_FALSE(r.met);
    EXPECT_EQ(r.mesh.triangles.size(), input.triangles.size() << (2 * level));
    EXPECT_LT(r.maxBound, 0.5 * previous) << "level " << level;
    previous = r.maxBound;
    if (level == 1) {
      EXPECT_LE(r.maxBound, 0.005 * refiner->boundingBoxDiagonal());
      testing::expectWithinBoundsAgainstOsd(input, r);
    }
  }
}

TEST(Refine, BoundaryInterpolationNoneIsRefused) {
  TriangleMesh input = loadMesh(kData / "open/disc.obj");
  input.tags.interpolateBoundary = 0;
  Expected<AdaptiveRefiner> refiner = AdaptiveRefiner::build(input);
  ASSERT_FALSE(refiner.ok());
  EXPECT_NE(refiner.error().what().find("interpolateboundary"), std::string::npos) << refiner.error().what();
}

TEST(Refine, RefineMeshFromArrays) {
  // An octahedron from arrays; every face has three valence-4 corners (forced split).
  const std::vector<Vec3d> positions = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  const std::vector<Triangle> triangles = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4},
                                           {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  RefineOptions options;
  options.eps = 0.01;
  Expected<RefineResult> r = refineMesh(positions, triangles, options);
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->met);
  EXPECT_GE(r->mesh.triangles.size(), 32u);
  TriangleMesh input;
  input.positions = positions;
  input.triangles = triangles;
  testing::expectClosedManifold(input, r->mesh);
  // Invalid input is an error value.
  const std::vector<Triangle> broken = {{0, 2, 4}, {2, 2, 4}};
  EXPECT_FALSE(refineMesh(positions, broken, options).ok());
}

}  // namespace
}  // namespace loopbound::refine

namespace loopbound::refine {
namespace {

// A caller that skips validateMesh gets an error naming the vertex, not overflowing bounds:
// a coordinate that is not finite, or beyond +-2^500, as setPositions refuses them.
TEST(Refine, NonFiniteOrHugeCoordinatesAreRefusedByBuild) {
  const TriangleMesh input = testing::loadMesh(kData / "tetrahedron.obj");
  for (double bad : {std::nan(""), std::numeric_limits<double>::infinity(), 0x1p501}) {
    TriangleMesh broken = input;
    broken.positions[2].y = bad;
    Expected<AdaptiveRefiner> refiner = AdaptiveRefiner::build(broken);
    ASSERT_FALSE(refiner.ok()) << bad;
    EXPECT_NE(refiner.error().what().find("vertex 2"), std::string::npos) << refiner.error().what();
  }
  TriangleMesh largest = input;
  largest.positions[2].y = 0x1p500;  // the limit itself is allowed
  EXPECT_TRUE(AdaptiveRefiner::build(largest).ok());
}

TEST(Refine, NonPositiveEpsIsRefused) {
  const TriangleMesh input = testing::loadMesh(kData / "tetrahedron.obj");
  Expected<AdaptiveRefiner> refiner = AdaptiveRefiner::build(input);
  ASSERT_TRUE(refiner.ok());
  for (double eps : {0.0, -1.0, std::nan("")}) {
    RefineOptions options;
    options.eps = eps;
    const RefineResult r = refiner->refine(options);
    EXPECT_FALSE(r.met);
    EXPECT_TRUE(r.mesh.triangles.empty());
    EXPECT_FALSE(r.reason.empty());
  }
}

}  // namespace
}  // namespace loopbound::refine

namespace loopbound::refine {
namespace {

TEST(Refine, SteepCriterionNeedsBalanceSplits) {
  // Refinement concentrated at one vertex: the error pass alone leaves neighbours several
  // levels apart, so balancing (propagating across input faces) must split; the result is
  // still balanced, watertight and certified, and matches OpenSubdiv.
  const TriangleMesh input = testing::loadMesh(kData / "valence_5.obj");
  Expected<AdaptiveRefiner> refiner = AdaptiveRefiner::build(input);
  ASSERT_TRUE(refiner.ok());
  const double diag = refiner->boundingBoxDiagonal();
  RefineOptions options;
  options.eps = 0.05 * diag;
  const Vec3d focus = refiner->refine(options).mesh.positions[0];  // limit of input vertex 0
  options.maxLevel = 6;
  // Only the triangles at the focus on one side of a plane through it: half of its fan.
  const Vec3d side = glm::normalize(glm::cross(focus, Vec3d(0.3, 0.5, 0.7)));
  options.criterion = [&](const bounds::PatchBound& bound, const std::array<Vec3d, 3>& tri) {
    double nearest = kInfinity;
    for (const Vec3d& p : tri) nearest = std::min(nearest, glm::length(p - focus));
    const Vec3d centroid = (tri[0] + tri[1] + tri[2]) / 3.0;
    return nearest < 1e-9 * diag && glm::dot(centroid - focus, side) > 0.0 && bound.norm > 1e-6 * diag;
  };
  std::vector<NodeInfo> forest;
  const RefineResult r = refiner->refine(options, &forest);
  EXPECT_GT(r.balanceSplits, 0u);
  EXPECT_EQ(r.maxLevel, 6);
  EXPECT_FALSE(r.met);  // the criterion still asks for more at the level cap
  EXPECT_EQ(r.shortfall, Shortfall::MaxLevel);
  testing::expectClosedManifold(input, r.mesh);
  testing::expectBalanced(forest);
  testing::expectDistinctVertices(r.mesh.positions, 1e-9 * diag);
  testing::expectWithinBoundsAgainstOsd(input, r, 1);
}

}  // namespace
}  // namespace loopbound::refine

namespace loopbound::refine {
namespace {

TEST(Refine, TwoSidedDistanceByClosestPoints) {
  // Hausdorff in both directions, independent of the parametrization: every exact limit
  // sample (Far, dyadic level maxLevel + 2) is within eps of the output (exact closest
  // points, render/closest_point.h); every output vertex, edge midpoint and centroid is
  // within eps of the dense limit mesh's samples plus that mesh's own sampled deviation.
  for (const char* name : {"tetrahedron.obj", "valence_5.obj", "valence_12.obj", "demo.obj"}) {
    SCOPED_TRACE(name);
    const Refined r = refineFile(name, 0.005);
    ASSERT_TRUE(r.result.met);
    Expected<verify::OsdReference> reference = verify::OsdReference::build(r.input);
    ASSERT_TRUE(reference.ok());
    verify::OsdUniformOptions uniform;
    uniform.levels = std::min(r.result.maxLevel + 2, r.input.triangles.size() > 200 ? 4 : 6);
    uniform.limit = true;
    const verify::OsdUniformResult dense = reference->refineUniform(uniform);
    // Limit -> output.
    Expected<render::ClosestPointQuery> toOutput = render::ClosestPointQuery::build(r.result.mesh);
    ASSERT_TRUE(toOutput.ok());
    std::vector<render::ClosestPoint> nearest(dense.limitPositions.size());
    toOutput->closest(dense.limitPositions, nearest);
    double limitToOutput = 0.0;
    for (const auto& c : nearest) limitToOutput = std::max(limitToOutput, c.distance);
    EXPECT_LE(limitToOutput, r.eps);
    // Output -> limit, against the dense limit mesh (its triangles lie within their own
    // small error of the surface, so this is a sampled check, not a proof).
    TriangleMesh limitMesh = dense.levels.back().mesh;
    limitMesh.positions = dense.limitPositions;
    Expected<render::ClosestPointQuery> toLimit = render::ClosestPointQuery::build(limitMesh);
    ASSERT_TRUE(toLimit.ok());
    std::vector<Vec3d> probes;
    for (const Triangle& t : r.result.mesh.triangles) {
      const Vec3d& a = r.result.mesh.positions[t[0]];
      const Vec3d& b = r.result.mesh.positions[t[1]];
      const Vec3d& c = r.result.mesh.positions[t[2]];
      probes.insert(probes.end(), {(a + b + c) / 3.0, 0.5 * (a + b), 0.5 * (b + c), 0.5 * (c + a)});
    }
    std::vector<render::ClosestPoint> back(probes.size());
    toLimit->closest(probes, back);
    double outputToLimit = 0.0;
    for (const auto& c : back) outputToLimit = std::max(outputToLimit, c.distance);
    EXPECT_LE(outputToLimit, r.eps);
    std::printf("  %s: limit->output %.3f eps, output->dense limit mesh %.3f eps\n", name, limitToOutput / r.eps,
                outputToLimit / r.eps);
  }
}

}  // namespace
}  // namespace loopbound::refine

namespace loopbound::refine {
namespace {

TEST(Refine, ReusedBuffersAndResultsGiveWhatAFreshRefinerGives) {
  // One refiner refines a sequence of different requests, each into the same result object
  // (refine(options, result)) and so on the buffers the previous call left (RunBuffers);
  // every result must be exactly what a refiner that never refined before returns. The
  // sequence mixes eps, normals and domains on and off, no lookahead with parametric bounds
  // and a triangle cap that makes refine() retry at lower level caps.
  for (const char* name : {"demo.obj", "tetrahedron.obj", "pole_32.obj", "open/disc.obj", "open/cube_semisharp.obj"}) {
    SCOPED_TRACE(name);
    const TriangleMesh input = loadMesh(kData / name);
    Expected<AdaptiveRefiner> reused = AdaptiveRefiner::build(input);
    ASSERT_TRUE(reused.ok());
    const double diagonal = reused->boundingBoxDiagonal();
    std::vector<RefineOptions> sequence(6);
    sequence[0].eps = 0.001 * diagonal;
    sequence[0].computeNormals = true;
    sequence[0].computeDomains = true;
    sequence[1].eps = 0.01 * diagonal;
    sequence[2].eps = 0.002 * diagonal;
    sequence[2].lookahead = 0;
    sequence[2].parametricBounds = true;
    sequence[2].computeDomains = false;
    sequence[3].eps = 0.0005 * diagonal;
    sequence[3].maxTriangles = 3000;
    sequence[4].eps = 0.005 * diagonal;
    sequence[4].computeDomains = false;
    sequence[4].estimator = bounds::Estimator::Paper;
    sequence[5] = sequence[0];
    RefineResult result;
    for (std::size_t i = 0; i < sequence.size(); ++i) {
      SCOPED_TRACE(i);
      Expected<AdaptiveRefiner> fresh = AdaptiveRefiner::build(input);
      ASSERT_TRUE(fresh.ok());
      const RefineResult expected = fresh->refine(sequence[i]);
      if (i == 4) reused->releaseBuffers();  // and once from empty again
      reused->refine(sequence[i], result);
      expectSameResult(expected, result);
      expectSameResult(expected, reused->refine(sequence[i]));
    }
  }
}

TEST(Refine, LargeRunsKeptForTheNextCallGiveWhatAFreshRefinerGives) {
  // A refinement whose error pass outgrows what a first call keeps (RunBuffers, 16 MB of
  // chunks: demo.obj to 0.005% makes about 200k triangles) frees its buffers on the first
  // call and keeps them on later ones (repeated use); the kept, larger buffers must not leak
  // into the next results, large or small.
  const TriangleMesh input = loadMesh(kData / "demo.obj");
  Expected<AdaptiveRefiner> reused = AdaptiveRefiner::build(input);
  Expected<AdaptiveRefiner> fresh = AdaptiveRefiner::build(input);
  ASSERT_TRUE(reused.ok() && fresh.ok());
  RefineOptions large, small;
  large.eps = 0.00005 * reused->boundingBoxDiagonal();
  large.computeDomains = false;
  small.eps = 0.002 * reused->boundingBoxDiagonal();
  const RefineResult expectedLarge = fresh->refine(large);
  ASSERT_GT(expectedLarge.mesh.triangles.size(), 150000u);
  const RefineResult expectedSmall = AdaptiveRefiner::build(input)->refine(small);
  RefineResult result;
  for (const RefineOptions* options : {&large, &large, &small, &large}) {
    reused->refine(*options, result);
    expectSameResult(options == &large ? expectedLarge : expectedSmall, result);
  }
}

TEST(Refine, ConcurrentRefineCallsAgree) {
  // refine() is const and keeps no global state: two threads refining the same refiner
  // with different options get exactly what each gets alone.
  const TriangleMesh input = testing::loadMesh(kData / "valence_8.obj");
  Expected<AdaptiveRefiner> refiner = AdaptiveRefiner::build(input);
  ASSERT_TRUE(refiner.ok());
  RefineOptions coarse, fine;
  coarse.eps = 0.01 * refiner->boundingBoxDiagonal();
  fine.eps = 0.002 * refiner->boundingBoxDiagonal();
  const RefineResult aloneCoarse = refiner->refine(coarse);
  const RefineResult aloneFine = refiner->refine(fine);
  // Several rounds, so that the calls also run at once on the buffers that earlier calls
  // left to the refiner (RunBufferPool: never one set for two calls).
  for (int round = 0; round < 3; ++round) {
    SCOPED_TRACE(round);
    RefineResult concurrentCoarse, concurrentFine;
    std::thread t1([&] { concurrentCoarse = refiner->refine(coarse); });
    std::thread t2([&] { refiner->refine(fine, concurrentFine); });
    t1.join();
    t2.join();
    expectSameResult(aloneCoarse, concurrentCoarse);
    expectSameResult(aloneFine, concurrentFine);
  }
}

}  // namespace
}  // namespace loopbound::refine
