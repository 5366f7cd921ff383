// test_verify.cpp's regression over the real closed meshes of ../shared/data (see its
// MANIFEST.md) at eps in {0.5%, 0.2%, 0.1%}: refine, verify against OpenSubdiv, compare the
// triangle count with tests/expected_triangle_counts.tsv. The meshes are the closed,
// untagged ones up to armadillo's 29k faces (koala and nefertiti, 100k faces, are covered by
// test_refine_shared).
#include <gtest/gtest.h>

#include "verify_test_util.h"

namespace loopbound::verify::testing {
namespace {

const char* const kSharedMeshes[] = {
    "fuze.obj", "koala_600.obj", "bumpy.obj", "icosphere_1280.obj", "spot_low_resolution.obj",
    "torus.obj", "wingnut.obj", "opensubdiv/loop_cube.obj", "opensubdiv/loop_tetrahedron.obj",
    "opensubdiv/loop_icosahedron.obj", "koala_low_resolution.obj", "cheburashka.obj",
    "fandisk.obj", "armadillo.obj",
};

std::vector<RegressionCase> sharedCases() {
  std::vector<RegressionCase> cases;
  for (const char* name : kSharedMeshes)
    for (const char* eps : {"0.5%", "0.2%", "0.1%"})
      cases.push_back({std::string("shared/") + name, std::string(LOOPBOUND_SHARED_DATA_DIR) + "/" + name, eps});
  return cases;
}

class VerifyShared : public ::testing::TestWithParam<RegressionCase> {};

TEST_P(VerifyShared, GuaranteeHoldsAndCountIsStable) {
  if (!std::filesystem::exists(GetParam().path)) GTEST_SKIP() << GetParam().path << " not present";
  runRegressionCase(GetParam(), /*maxLimitSamples=*/400'000);
}

INSTANTIATE_TEST_SUITE_P(SharedData, VerifyShared, ::testing::ValuesIn(sharedCases()), caseName);

}  // namespace
}  // namespace loopbound::verify::testing
