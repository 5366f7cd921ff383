// The guarantee, end to end (issues 4 and 5): every mesh of data/ (closed, and the open and
// creased ones of data/open) x eps in {0.5%, 0.2%, 0.1%} of the bounding-box diagonal is
// refined and then checked by verify::verifyRefinement against OpenSubdiv (both distance
// directions, the per-triangle certified bounds, crack-free manifold + Euler characteristic,
// balance). Every case must pass.
// The triangle counts are compared with tests/expected_triangle_counts.tsv (tolerance 3%), so
// a change in the tightness of the bounds shows up as a test failure and a diff of that
// table. Set LOOPBOUND_WRITE_EXPECTED=<file> to write the measured counts instead (for a
// deliberate change of the bounds; review the diff).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include <glm/glm.hpp>

#include "loopbound/core/certified.h"
#include "verify_test_util.h"

namespace loopbound::verify::testing {
namespace {

std::vector<RegressionCase> bundledCases() {
  std::vector<RegressionCase> cases;
  for (const std::string& name : bundledMeshes())
    for (const char* eps : {"0.5%", "0.2%", "0.1%"}) cases.push_back({name, std::string(LOOPBOUND_DATA_DIR) + "/" + name, eps});
  return cases;
}

class VerifyBundled : public ::testing::TestWithParam<RegressionCase> {};

TEST_P(VerifyBundled, GuaranteeHoldsAndCountIsStable) { runRegressionCase(GetParam(), /*maxLimitSamples=*/400'000); }

INSTANTIATE_TEST_SUITE_P(Data, VerifyBundled, ::testing::ValuesIn(bundledCases()), caseName);

/// verifyRefinement with at most `maxLimitSamples` limit samples; a report that did not
/// come back is a test failure (and an empty report, which did not pass).
VerifyReport verifyResult(const TriangleMesh& input, const refine::RefineResult& result,
                          const std::vector<refine::NodeInfo>& forest, double eps, std::size_t maxLimitSamples) {
  VerifyOptions options;
  options.eps = eps;
  options.maxLimitSamples = maxLimitSamples;
  Expected<VerifyReport> report = verifyRefinement(input, result, forest, options);
  EXPECT_TRUE(report.ok()) << report.error().what();
  return report.ok() ? *report : VerifyReport{};
}

/// Builds, refines to `relativeEps` of the refiner's box diagonal (which must be met) and
/// verifies with 100,000 limit samples.
struct Verified {
  refine::RefineResult result;
  VerifyReport report;
  double eps = 0.0;
};
Verified refineAndVerify(const TriangleMesh& mesh, double relativeEps) {
  Verified v;
  Expected<refine::AdaptiveRefiner> refiner = refine::AdaptiveRefiner::build(mesh);
  EXPECT_TRUE(refiner.ok()) << refiner.error().what();
  if (!refiner) return v;
  refine::RefineOptions options;
  v.eps = options.eps = relativeEps * refiner->boundingBoxDiagonal();
  std::vector<refine::NodeInfo> forest;
  v.result = refiner->refine(options, &forest);
  EXPECT_TRUE(v.result.met) << v.result.reason;
  v.report = verifyResult(mesh, v.result, forest, v.eps, 100'000);
  return v;
}

/// A bipyramid: two poles of valence n joined by a ring of n vertices (valence 4).
TriangleMesh bipyramid(int n) {
  TriangleMesh mesh;
  mesh.positions = {Vec3d(0.0, 0.0, 1.0), Vec3d(0.0, 0.0, -1.0)};
  for (int k = 0; k < n; ++k) {
    const double angle = 2.0 * std::numbers::pi * k / n;
    mesh.positions.emplace_back(std::cos(angle), std::sin(angle), 0.1 * std::sin(3.0 * angle));
  }
  for (Index k = 0; k < static_cast<Index>(n); ++k) {
    const Index a = 2 + k, b = 2 + (k + 1) % static_cast<Index>(n);
    mesh.triangles.push_back({0, a, b});
    mesh.triangles.push_back({1, b, a});
  }
  return mesh;
}

// Distance-form bounds (the default) are checked as distances: some samples are farther
// than their bound from the limit point at equal parameters (that is what the form saves)
// and are searched, and pass; with parametric bounds nothing is searched.
TEST(VerifyDistanceForm, SearchedSamplesPassAndParametricNeedsNoSearch) {
  Expected<TriangleMesh> demo = readMesh(std::string(LOOPBOUND_DATA_DIR) + "/demo.obj");
  ASSERT_TRUE(demo.ok());
  Expected<refine::AdaptiveRefiner> refiner = refine::AdaptiveRefiner::build(*demo);
  ASSERT_TRUE(refiner.ok());
  refine::RefineOptions options;
  options.eps = 0.0005 * refiner->boundingBoxDiagonal();
  options.maxLevel = 2;  // the level cap keeps many triangles whose bound the midpoints decide
  std::vector<refine::NodeInfo> forest;
  refine::RefineResult result = refiner->refine(options, &forest);
  ASSERT_GT(result.distanceFormTriangles, 0u);
  VerifyOptions verifyOptions;
  verifyOptions.eps = kInfinity;  // the level cap leaves eps unmet; the per-triangle bounds are checked
  verifyOptions.maxLimitSamples = 100'000;
  Expected<VerifyReport> report = verifyRefinement(*demo, result, forest, verifyOptions);
  ASSERT_TRUE(report.ok());
  EXPECT_EQ(report->boundViolations, 0u) << report->toJson();
  EXPECT_GT(report->outputSamplesSearched, 0u);

  // Lookahead 2, at an eps where the grid distance form is tried (within 1.5 eps).
  options.eps = 0.001 * refiner->boundingBoxDiagonal();
  options.maxLevel = 12;
  options.lookahead = 2;
  result = refiner->refine(options, &forest);
  ASSERT_TRUE(result.met);
  verifyOptions.eps = options.eps;
  report = verifyRefinement(*demo, result, forest, verifyOptions);
  ASSERT_TRUE(report.ok());
  EXPECT_TRUE(report->passed) << report->toJson();
  EXPECT_GT(report->outputSamplesSearched, 0u);

  options.parametricBounds = true;
  result = refiner->refine(options, &forest);
  report = verifyRefinement(*demo, result, forest, verifyOptions);
  ASSERT_TRUE(report.ok());
  EXPECT_EQ(report->boundViolations, 0u) << report->toJson();
  EXPECT_EQ(report->outputSamplesSearched, 0u);
}

// Deep at a valence-32 pole (level 8 at 0.07%), the limit point nearest to a sample of a
// distance-form triangle lies inside Bfr's Gregory corner (parameter 6e-4 from the pole);
// verify used to count those samples as violations (128 of them, measured/bound up to
// 1.37), although the limit point is 0.0002 away against a bound of 0.018. The search now
// looks again on a finer mesh (OsdReference::searchNearLimitPoints) and finds it exactly.
// Found by the soundness sweep (seed 92: a jittered, scaled and moved pole_32).
TEST(VerifyHighValence, SamplesNearAValence32PoleFindTheirLimitPoints) {
  Expected<TriangleMesh> mesh = readMesh(std::string(LOOPBOUND_DATA_DIR) + "/pole_32.obj");
  ASSERT_TRUE(mesh.ok());
  for (const bounds::Parametrization parametrization : {bounds::Parametrization::Exact, bounds::Parametrization::Uniform}) {
    refine::BuildOptions build;
    build.parametrization = parametrization;
    Expected<refine::AdaptiveRefiner> refiner = refine::AdaptiveRefiner::build(*mesh, build);
    ASSERT_TRUE(refiner.ok());
    refine::RefineOptions options;
    options.eps = 0.0007 * refiner->boundingBoxDiagonal();
    std::vector<refine::NodeInfo> forest;
    const refine::RefineResult result = refiner->refine(options, &forest);
    ASSERT_TRUE(result.met);
    ASSERT_GE(result.maxLevel, 8);
    VerifyOptions verifyOptions;
    verifyOptions.eps = options.eps;
    verifyOptions.maxLimitSamples = 200'000;
    Expected<VerifyReport> report = verifyRefinement(*mesh, result, forest, verifyOptions);
    ASSERT_TRUE(report.ok());
    EXPECT_TRUE(report->passed) << report->toJson();
    EXPECT_EQ(report->boundViolations, 0u);
    EXPECT_GT(report->outputSamplesSearched, 0u);
  }
}

// An input with vertices no face uses verifies like the mesh without them (they are not
// control points: no limit samples there, and they do not count in the Euler characteristic).
TEST(VerifyUnusedVertices, AreNotPartOfTheSurface) {
  Expected<TriangleMesh> demo = readMesh(std::string(LOOPBOUND_DATA_DIR) + "/demo.obj");
  ASSERT_TRUE(demo.ok());
  TriangleMesh padded = *demo;
  padded.positions.push_back(Vec3d(100.0, 100.0, 100.0));
  const Verified v = refineAndVerify(padded, 0.005);
  EXPECT_TRUE(v.report.passed) << v.report.toJson();
  EXPECT_EQ(v.report.eulerInput, v.report.eulerOutput);
  EXPECT_LE(v.report.limitToOutputMax, v.eps);
}

// Limit samples on a semi-sharp feature that has not decayed by the sample level: Far's
// vertex limit there treats the crease as infinitely sharp, so check 1 takes the exact limit
// (OsdUniformResult::limitExact, exactLimitPosition). The icosahedron with the 12 edges of its
// first six faces at sharpness 5.5, sampled at level 4: with Far's limits check 1 reported a
// sample 0.0203 from an output certified to 0.0056 (3.6 eps), and failed it.
TEST(VerifySemiSharp, LimitSamplesBeforeTheFeaturesDecayAreExact) {
  Expected<TriangleMesh> mesh = readMesh(std::string(LOOPBOUND_DATA_DIR) + "/icosahedron.obj");
  ASSERT_TRUE(mesh.ok());
  for (std::size_t f = 0; f < 6; ++f)
    for (int k = 0; k < 3; ++k) {
      const Index a = mesh->triangles[f][k], b = mesh->triangles[f][(k + 1) % 3];
      const bool seen = std::any_of(mesh->tags.creases.begin(), mesh->tags.creases.end(), [&](const EdgeSharpness& e) {
        return (e.v0 == a && e.v1 == b) || (e.v0 == b && e.v1 == a);
      });
      if (!seen) mesh->tags.creases.push_back({a, b, 5.5f});
    }
  ASSERT_EQ(mesh->tags.creases.size(), 12u);
  Expected<refine::AdaptiveRefiner> refiner = refine::AdaptiveRefiner::build(*mesh);
  ASSERT_TRUE(refiner.ok()) << refiner.error().what();
  refine::RefineOptions options;
  options.eps = 0.001 * refiner->boundingBoxDiagonal();
  std::vector<refine::NodeInfo> forest;
  const refine::RefineResult result = refiner->refine(options, &forest);
  ASSERT_TRUE(result.met) << result.reason;
  const VerifyReport report = verifyResult(*mesh, result, forest, options.eps, 10'000);
  ASSERT_EQ(report.sampleLevel, 4);  // below the sharpness: the feature has not decayed
  EXPECT_TRUE(report.passed) << report.toJson();
  EXPECT_LE(report.limitToOutputMax, options.eps);
  EXPECT_EQ(report.limitSamplesSkipped, 0u);
  EXPECT_EQ(report.boundViolations, 0u);
}

// Valences above the checked-in tables (65..128, computed on demand): refined and verified
// against OpenSubdiv like any other; 129 is refused naming the vertex.
TEST(VerifyHighValence, OnDemandTablesKeepTheGuarantee) {
  for (int n : {100, 128}) {
    SCOPED_TRACE(n);
    const TriangleMesh mesh = bipyramid(n);
    ASSERT_TRUE(validateMesh(mesh).ok());
    const Verified v = refineAndVerify(mesh, 0.005);
    EXPECT_TRUE(v.report.passed) << v.report.toJson();
    EXPECT_EQ(v.report.boundViolations, 0u);
    std::printf("[ measure  ] bipyramid n = %d: %zu triangles, measured/bound max %.3f\n", n,
                v.result.mesh.numTriangles(), v.report.measuredOverBoundMax);
  }
  Expected<refine::AdaptiveRefiner> tooHigh = refine::AdaptiveRefiner::build(bipyramid(129));
  ASSERT_FALSE(tooHigh.ok());
  EXPECT_NE(tooHigh.error().what().find("valence 129"), std::string::npos) << tooHigh.error().what();
}

/// A mesh far from the origin, where float32 storage of the output (glTF) moves vertices by a
/// good part of eps: demo.obj translated by 1e5 along x, refined to 0.5% of its diagonal
/// (about 0.012; float32 spacing at 1e5 is 2^-7, so rounding moves x by up to 0.0039).
struct FarMesh {
  TriangleMesh mesh;
  double eps = 0.0;
};
FarMesh farDemo() {
  FarMesh far;
  Expected<TriangleMesh> mesh = readMesh(std::string(LOOPBOUND_DATA_DIR) + "/demo.obj");
  EXPECT_TRUE(mesh.ok());
  far.mesh = *mesh;
  for (Vec3d& p : far.mesh.positions) p.x += 1e5;
  Vec3d lo(kInfinity), hi(-kInfinity);
  for (const Vec3d& p : far.mesh.positions) lo = glm::min(lo, p), hi = glm::max(hi, p);
  far.eps = 5e-3 * glm::length(hi - lo);
  return far;
}

std::vector<Vec3d> roundedToFloat(std::vector<Vec3d> points) {
  for (Vec3d& p : points) p = Vec3d(glm::vec3(p));
  return points;
}


// Far from the origin the estimator's rounding term (it scales with the coordinates) must
// still cover the arithmetic: the double output verifies.
TEST(VerifyFarFromOrigin, DoubleOutputKeepsTheGuarantee) {
  const FarMesh far = farDemo();
  Expected<refine::AdaptiveRefiner> refiner = refine::AdaptiveRefiner::build(far.mesh);
  ASSERT_TRUE(refiner.ok());
  refine::RefineOptions options;
  options.eps = far.eps;
  std::vector<refine::NodeInfo> forest;
  const refine::RefineResult result = refiner->refine(options, &forest);
  ASSERT_TRUE(result.met) << result.reason;
  const VerifyReport report = verifyResult(far.mesh, result, forest, far.eps, 40'000);
  EXPECT_TRUE(report.passed) << report.toJson();
  EXPECT_EQ(report.boundViolations, 0u);
}

// Float32 storage (glTF): with RefineOptions::outputRounding = float32RoundingBound the
// rounded output verifies against its own bounds; without it the same rounding breaks some
// bounds, so the rounding is not negligible here and the first check means something.
TEST(VerifyFarFromOrigin, Float32OutputNeedsOutputRounding) {
  const FarMesh far = farDemo();
  Expected<refine::AdaptiveRefiner> refiner = refine::AdaptiveRefiner::build(far.mesh);
  ASSERT_TRUE(refiner.ok());
  Vec3d maxAbs(0.0);
  for (const Vec3d& p : far.mesh.positions) maxAbs = glm::max(maxAbs, glm::abs(p));
  const double rho = float32RoundingBound(maxAbs * (1.0 + 0x1p-20));
  ASSERT_GT(rho, 0.25 * far.eps);
  ASSERT_LT(rho, far.eps);

  refine::RefineOptions options;
  options.eps = far.eps;
  options.outputRounding = rho;
  // Parametric bounds, so that verify compares at equal parameters only: a bound that the
  // rounding breaks shows there as a violation (with distance-form bounds verify's search
  // may still find limit points within the bound, which proves nothing about the bound).
  options.parametricBounds = true;
  std::vector<refine::NodeInfo> forest;
  refine::RefineResult result = refiner->refine(options, &forest);
  ASSERT_TRUE(result.met) << result.reason;
  EXPECT_LE(result.maxBound, far.eps);
  for (double b : result.triangleBound) ASSERT_GE(b, rho);
  EXPECT_LE(float32Displacement(result.mesh.positions), rho);
  result.mesh.positions = roundedToFloat(result.mesh.positions);
  VerifyReport report = verifyResult(far.mesh, result, forest, far.eps, 40'000);
  EXPECT_TRUE(report.passed) << report.toJson();
  EXPECT_EQ(report.boundViolations, 0u);

  options.outputRounding = 0.0;
  refine::RefineResult unaware = refiner->refine(options, &forest);
  ASSERT_TRUE(unaware.met);
  EXPECT_LT(unaware.mesh.numTriangles(), result.mesh.numTriangles());
  unaware.mesh.positions = roundedToFloat(unaware.mesh.positions);
  report = verifyResult(far.mesh, unaware, forest, far.eps, 40'000);
  EXPECT_GT(report.boundViolations, 0u) << "float32 rounding should break some bounds at this offset";
  std::printf("[ measure  ] float32 output: %zu triangles with outputRounding %.3g (eps %.3g), %zu without; %zu of %zu samples of the latter break their bounds\n",
              result.mesh.numTriangles(), rho, far.eps, unaware.mesh.numTriangles(), report.boundViolations, report.outputSamples);
}

TEST(VerifyFarFromOrigin, OutputRoundingRaisesTheCriterionsBoundAndRefusesTooMuch) {
  const FarMesh far = farDemo();
  Expected<refine::AdaptiveRefiner> refiner = refine::AdaptiveRefiner::build(far.mesh);
  ASSERT_TRUE(refiner.ok());
  refine::RefineOptions options;
  options.eps = kInfinity;
  options.maxLevel = 1;
  double smallestSeen = kInfinity;
  options.criterion = [&smallestSeen](const bounds::PatchBound& b, const std::array<Vec3d, 3>&) {
    // Not thread-safe on its own: the refinement below runs with one thread.
    smallestSeen = std::min(smallestSeen, b.norm);
    return false;
  };
  options.threads = 1;
  options.outputRounding = 0.5;
  const refine::RefineResult result = refiner->refine(options);
  ASSERT_TRUE(result.met) << result.reason;
  EXPECT_GE(smallestSeen, 0.5);
  EXPECT_GE(result.maxBound, 0.5);

  options.criterion = nullptr;
  options.eps = far.eps;
  options.outputRounding = far.eps;
  const refine::RefineResult refused = refiner->refine(options);
  EXPECT_FALSE(refused.met);
  EXPECT_TRUE(refused.mesh.triangles.empty());
  EXPECT_NE(refused.reason.find("output rounding"), std::string::npos) << refused.reason;
  for (double bad : {-1.0, std::nan(""), kInfinity}) {
    options.outputRounding = bad;
    EXPECT_FALSE(refiner->refine(options).met) << bad;
  }
}

}  // namespace
}  // namespace loopbound::verify::testing
