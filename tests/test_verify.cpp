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

}  // namespace
}  // namespace loopbound::verify::testing
