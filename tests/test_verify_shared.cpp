// test_verify.cpp's regression over the real meshes of ../shared/data (see its MANIFEST.md)
// at eps in {0.5%, 0.2%, 0.1%}: refine, verify against OpenSubdiv, compare the triangle
// count with tests/expected_triangle_counts.tsv. The closed, untagged meshes up to
// armadillo's 29k faces (koala and nefertiti, 100k faces, are covered by test_refine_shared),
// and every valid open or tagged one (issue 5): boundaries with boundary vertices of 1 to 8
// faces, OpenSubdiv's crease, corner, dart, semi-sharp and EDGE_AND_CORNER shapes, glTF
// input, up to face.obj's 51k faces. (CesiumMilkTruck, monkey, testplate,
// cycloidal_nonmanifold and loop_nonman_edge100 are non-manifold or degenerate and refused.)
#include <gtest/gtest.h>

#include "verify_test_util.h"

namespace loopbound::verify::testing {
namespace {

const char* const kSharedMeshes[] = {
    "fuze.obj", "koala_600.obj", "bumpy.obj", "icosphere_1280.obj", "spot_low_resolution.obj",
    "torus.obj", "wingnut.obj", "opensubdiv/loop_cube.obj", "opensubdiv/loop_tetrahedron.obj",
    "opensubdiv/loop_icosahedron.obj", "koala_low_resolution.obj", "cheburashka.obj",
    "fandisk.obj", "armadillo.obj",
    // open and tagged (issue 5)
    "alligator.obj", "cube_no_bottom.obj", "demosthenes-low-res.obj", "suzanne.obj", "target.obj",
    "tube.obj", "soup.obj", "polygonfaces.obj", "Cube/Cube.gltf", "opensubdiv/loop_fvar_bound0.obj",
    "opensubdiv/loop_fvar_bound2.obj", "opensubdiv/loop_pole8.obj", "opensubdiv/loop_pole64.obj",
    "opensubdiv/loop_triangle_edgeonly.obj", "opensubdiv/loop_xord_interior.obj",
    "opensubdiv/loop_icos_infsharp.obj", "opensubdiv/loop_icos_semisharp.obj",
    "opensubdiv/loop_cube_creases0.obj", "opensubdiv/loop_cube_creases1.obj",
    "opensubdiv/loop_fvar_bound1.obj", "opensubdiv/loop_fvar_bound3.obj", "BoxTextured.glb",
    "simple_pole.glb", "TestScene/TestScene.gltf", "inspired_mesh_quads_Conjugate.obj", "face.obj",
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
