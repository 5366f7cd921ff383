// THE proof of issue 3 ("Proof that it is sound and tight"): every patch of every closed
// mesh in data/ at levels 1..4, both parametrizations, every certified estimator, checked
// against dense OpenSubdiv Bfr limit samples (bounds_soundness_harness.h). Also: the
// PAPER.md claim that without the planar term the bound fails for n != 6, and a check of
// the conventions against the independent reference samples of ../shared/reference.
#include <gtest/gtest.h>

#include <fstream>

#include <nlohmann/json.hpp>

#include "bounds_soundness_harness.h"

namespace loopbound::bounds {
namespace {

using namespace testing_soundness;

std::vector<Measure> allMeasures() {
  return {
      {"exact/signed", Parametrization::Exact, Estimator::Signed},
      {"exact/paper", Parametrization::Exact, Estimator::Paper},
      {"exact/frame", Parametrization::Exact, Estimator::SignedFrame},
      {"uniform/signed", Parametrization::Uniform, Estimator::Signed},
      {"uniform/paper", Parametrization::Uniform, Estimator::Paper},
      {"box (hull of net)", Parametrization::Exact, Estimator::Signed, true, false, true},
      {"exact/signed NO planar", Parametrization::Exact, Estimator::Signed, false, true},
      {"uniform/signed NO planar", Parametrization::Uniform, Estimator::Signed, false, true},
  };
}

TEST(BoundsSoundness, EveryPatchOfEveryDataMeshLevels1To4) {
  const auto meshes = testing::closedMeshesIn(LOOPBOUND_DATA_DIR);
  if (meshes.empty()) GTEST_SKIP() << "no meshes in " << LOOPBOUND_DATA_DIR;
  const std::vector<Measure> measures = allMeasures();
  Harness harness(measures, findValenceTable, Options{});
  Report report;
  for (const auto& [name, mesh] : meshes) {
    Report one;
    harness.run(name, mesh, one);
    if (HasFatalFailure()) return;
    std::printf("%-12s patches %6ld  worst ratio exact/signed %.4f  uniform/signed %.4f\n",
                name.c_str(), one.patches, one.stats["exact/signed"].worstRatio,
                one.stats["uniform/signed"].worstRatio);
    report.merge(one);
  }
  print(report, measures);
  EXPECT_EQ(report.skippedFaces, 0);
  EXPECT_GT(report.patches, 100000);
  // 100% of samples of 100% of patches, for every certified measure.
  for (const Measure& m : measures)
    if (m.certified) {
      EXPECT_EQ(report.stats[m.name].violations, 0) << m.name;
    }
  // PAPER.md: the tabulated sum alone is not a bound on the output triangle for n != 6.
  const MeasureStats& noPlanar = report.stats["exact/signed NO planar"];
  double worstIrregular = 0.0;
  for (const auto& [n, w] : noPlanar.worstByValence)
    if (n != 6) worstIrregular = std::max(worstIrregular, w);
  std::printf("without the planar term: %ld violating samples, worst measured/bound %.3f (n != 6), "
              "%.4f (n = 6)\n", noPlanar.violations, worstIrregular,
              noPlanar.worstByValence.count(6) ? noPlanar.worstByValence.at(6) : 0.0);
  EXPECT_GT(worstIrregular, 1.0) << "the planar term was expected to be necessary for n != 6";
  EXPECT_LE(noPlanar.worstByValence.at(6), 1.0) << "for n = 6 the planar term is zero";
}

// The reference samples (an independent implementation, ../shared/reference) give, per
// valence, sampled extrema of b_i - L_i and of p - P at the level-7 dyadic points of the
// patch. Every sample of the harness lies on those points, so a table made of them must
// hold at every sample (up to the 12-digit rounding of the stored layout): this checks the
// net order, layout and parameter conventions of extraction, stencils and the harness
// against that implementation and OpenSubdiv, independently of our own tables.
TEST(BoundsSoundness, ReferenceSampledTablesHoldOnTheirSamplePoints) {
  const std::string path = std::string(LOOPBOUND_SHARED_DATA_DIR) + "/../reference/loop_patch_samples.json";
  std::ifstream in(path);
  if (!in) GTEST_SKIP() << "no " << path;
  const auto meshes = testing::closedMeshesIn(LOOPBOUND_DATA_DIR);
  if (meshes.empty()) GTEST_SKIP() << "no meshes in " << LOOPBOUND_DATA_DIR;
  const nlohmann::json json = nlohmann::json::parse(in);
  struct Stored {
    std::vector<double> u, v, s, t, mx, mn;
    ValenceTable table{};
  };
  std::map<int, Stored> stored;
  for (const auto& entry : json) {
    const int n = entry["valence"];
    Stored& st = stored[n];
    for (const auto& b : entry["basis"]) {
      st.u.push_back(b["domain"][0]);
      st.v.push_back(b["domain"][1]);
      st.s.push_back(b["s"]);
      st.t.push_back(b["t"]);
      st.mx.push_back(b["max"]);
      st.mn.push_back(b["min"]);
    }
    ValenceTable& t = st.table;
    t.valence = n;
    t.numControlPoints = n + 6;
    t.k = entry["k_n"];
    t.domainU = st.u.data();
    t.domainV = st.v.data();
    t.s = st.s.data();
    t.t = st.t.data();
    t.deviationMax = st.mx.data();
    t.deviationMin = st.mn.data();
    for (int c = 0; c < 2; ++c) {
      const double delta = entry["delta_p_minus_P"][c];
      t.planarMin[c] = -delta;
      t.planarMax[c] = delta;
    }
  }
  const std::vector<Measure> measures = {
      {"reference/signed", Parametrization::Exact, Estimator::Signed},
      {"reference/frame", Parametrization::Exact, Estimator::SignedFrame}};
  Options options;
  options.relativeSlack = 1e-9;
  Harness harness(measures,
                  [&stored](Parametrization, int n) -> const ValenceTable* {
                    const auto it = stored.find(n);
                    return it == stored.end() ? nullptr : &it->second.table;
                  },
                  options);
  Report report;
  for (const auto& [name, mesh] : meshes) {
    if (mesh.triangles.size() > 300) continue;  // the valence meshes cover 3..12, 32
    harness.run(name, mesh, report);
    if (HasFatalFailure()) return;
  }
  print(report, measures);
  for (const Measure& m : measures) EXPECT_EQ(report.stats[m.name].violations, 0) << m.name;
  // Sampled tables are tight by construction: some patch nearly reaches its bound.
  EXPECT_GT(report.stats["reference/signed"].worstRatio, 0.5);
}

}  // namespace
}  // namespace loopbound::bounds
