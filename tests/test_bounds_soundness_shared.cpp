// The soundness proof of issue 3 on the real closed meshes of ../shared/data (not the meshes
// the code was developed on): levels 1..3, faces subsampled (every k-th face so that each
// mesh contributes about 1,500 base faces), both parametrizations and every certified
// estimator against OpenSubdiv Bfr limit samples (bounds_soundness_harness.h).
#include <gtest/gtest.h>

#include <filesystem>

#include "bounds_soundness_harness.h"

namespace loopbound::bounds {
namespace {

using namespace testing_soundness;

TEST(BoundsSoundnessShared, ClosedSharedMeshesLevels1To3) {
  const std::filesystem::path dir = LOOPBOUND_SHARED_DATA_DIR;
  if (!std::filesystem::is_directory(dir)) GTEST_SKIP() << "no " << dir;
  const std::vector<Measure> measures = {
      {"exact/signed", Parametrization::Exact, Estimator::Signed},
      {"exact/paper", Parametrization::Exact, Estimator::Paper},
      {"exact/frame", Parametrization::Exact, Estimator::SignedFrame},
      {"uniform/signed", Parametrization::Uniform, Estimator::Signed},
      {"box (hull of net)", Parametrization::Exact, Estimator::Signed, true, false, true},
      {"exact/signed NO planar", Parametrization::Exact, Estimator::Signed, false, true},
  };
  Report report;
  int meshesRun = 0;
  const auto meshes = testing::loadSharedClosedMeshes(dir);
  for (const auto& [name, mesh] : meshes) {
    Options options;
    options.maxLevel = 3;
    options.gridLevel = 5;
    options.faceStride = std::max<int>(1, static_cast<int>(mesh.triangles.size() / 1500));
    Harness harness(measures, findValenceTable, options);
    Report one;
    harness.run(name, mesh, one);
    if (HasFatalFailure()) return;
    ++meshesRun;
    std::printf("%-28s faces %6zu stride %3d patches %7ld  worst exact/signed %.4f  "
                "uniform/signed %.4f  violations %ld\n",
                name.c_str(), mesh.triangles.size(), options.faceStride, one.patches,
                one.stats["exact/signed"].worstRatio, one.stats["uniform/signed"].worstRatio,
                one.stats["exact/signed"].violations + one.stats["uniform/signed"].violations);
    report.merge(one);
  }
  print(report, measures);
  EXPECT_EQ(meshesRun, static_cast<int>(testing::sharedClosedMeshNames().size()));
  EXPECT_EQ(report.skippedFaces, 0);
  for (const Measure& m : measures)
    if (m.certified) {
      EXPECT_EQ(report.stats[m.name].violations, 0) << m.name;
    }
}

}  // namespace
}  // namespace loopbound::bounds
