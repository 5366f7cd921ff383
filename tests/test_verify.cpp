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

#include <cmath>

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

VerifyReport verifyFar(const TriangleMesh& input, const refine::RefineResult& result,
                       const std::vector<refine::NodeInfo>& forest, double eps) {
  VerifyOptions options;
  options.eps = eps;
  options.maxLimitSamples = 40'000;
  Expected<VerifyReport> report = verifyRefinement(input, result, forest, options);
  EXPECT_TRUE(report.ok()) << report.error().what();
  return report.ok() ? *report : VerifyReport{};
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
  const VerifyReport report = verifyFar(far.mesh, result, forest, far.eps);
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
  std::vector<refine::NodeInfo> forest;
  refine::RefineResult result = refiner->refine(options, &forest);
  ASSERT_TRUE(result.met) << result.reason;
  EXPECT_LE(result.maxBound, far.eps);
  for (double b : result.triangleBound) ASSERT_GE(b, rho);
  EXPECT_LE(float32Displacement(result.mesh.positions), rho);
  result.mesh.positions = roundedToFloat(result.mesh.positions);
  VerifyReport report = verifyFar(far.mesh, result, forest, far.eps);
  EXPECT_TRUE(report.passed) << report.toJson();
  EXPECT_EQ(report.boundViolations, 0u);

  options.outputRounding = 0.0;
  refine::RefineResult unaware = refiner->refine(options, &forest);
  ASSERT_TRUE(unaware.met);
  EXPECT_LT(unaware.mesh.numTriangles(), result.mesh.numTriangles());
  unaware.mesh.positions = roundedToFloat(unaware.mesh.positions);
  report = verifyFar(far.mesh, unaware, forest, far.eps);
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
