// The checked-in tables against an independent implementation's samples
// (../shared/reference/loop_patch_samples.json: exact k_n layout, extrema of b_i - L_i at the
// 8,385 level-7 dyadic points, max |p - P| per component). Sampled extrema are inside the true
// range, so a certified table must enclose them, and be tight: width within 2%.
//
// For high valences the level-7 grid misses extrema that sit within 1/128 of v0 (n = 48, 64,
// ring functions i = 11, 50 / 66: the true width exceeds the level-7 sampled width by more
// than 2%, so no sound table can be within 2% of it). There the sampled range is the union of
// the reference's and our own independent sampler's at level 9 (tests/table_sampler.h, plain
// subdivision + limit masks): still exact limit values, still a lower bound of the truth.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <optional>

#include <nlohmann/json.hpp>

#include "loopbound/bounds/tables.h"
#include "table_sampler.h"

namespace {

using loopbound::bounds::findValenceTable;
using loopbound::bounds::Parametrization;

std::filesystem::path referencePath() {
  return std::filesystem::path(LOOPBOUND_SHARED_DATA_DIR) / ".." / "reference" /
         "loop_patch_samples.json";
}

TEST(TablesShared, EncloseTheReferenceSamplesTightly) {
  if (!std::filesystem::exists(LOOPBOUND_SHARED_DATA_DIR) ||
      !std::filesystem::exists(referencePath()))
    GTEST_SKIP() << "no " << referencePath();
  std::ifstream in(referencePath());
  const nlohmann::json reference = nlohmann::json::parse(in);
  ASSERT_TRUE(reference.is_array());
  ASSERT_FALSE(reference.empty());
  for (const auto& entry : reference) {
    const int n = entry.at("valence").get<int>();
    const auto* table = findValenceTable(Parametrization::Exact, n);
    ASSERT_NE(table, nullptr) << n;
    EXPECT_NEAR(table->k, entry.at("k_n").get<double>(), 1e-9) << n;
    const auto& basis = entry.at("basis");
    ASSERT_EQ(static_cast<int>(basis.size()), n + 6) << n;
    double worst = 0.0;
    std::optional<loopbound::testing::PatchSamples> deeper;
    for (const auto& b : basis) {
      const int i = b.at("i").get<int>();
      ASSERT_TRUE(i >= 0 && i < n + 6);
      EXPECT_NEAR(table->domainU[i], b.at("domain")[0].get<double>(), 1e-9) << n << " " << i;
      EXPECT_NEAR(table->domainV[i], b.at("domain")[1].get<double>(), 1e-9) << n << " " << i;
      EXPECT_NEAR(table->s[i], b.at("s").get<double>(), 1e-9) << n << " " << i;
      EXPECT_NEAR(table->t[i], b.at("t").get<double>(), 1e-9) << n << " " << i;
      double sampledMax = b.at("max").get<double>(), sampledMin = b.at("min").get<double>();
      EXPECT_GE(table->deviationMax[i], sampledMax) << n << " " << i;
      EXPECT_LE(table->deviationMin[i], sampledMin) << n << " " << i;
      const double width = table->deviationMax[i] - table->deviationMin[i];
      if (width > 1.02 * (sampledMax - sampledMin)) {
        if (!deeper) deeper = loopbound::testing::samplePatch(*table, 9);
        const auto [lo, hi] = loopbound::testing::sampledRange(*deeper, i);
        EXPECT_GE(table->deviationMax[i], hi) << n << " " << i;
        EXPECT_LE(table->deviationMin[i], lo) << n << " " << i;
        std::printf("n = %2d, i = %2d: reference width %.6g, level-9 sampled width %.6g\n", n, i,
                    sampledMax - sampledMin, hi - lo);
        sampledMax = std::max(sampledMax, hi);
        sampledMin = std::min(sampledMin, lo);
      }
      const double ratio = width / (sampledMax - sampledMin);
      EXPECT_LE(ratio, 1.02) << n << " " << i;
      worst = std::max(worst, ratio);
    }
    const auto& delta = entry.at("delta_p_minus_P");
    double planarRatio = 0.0;
    for (int c = 0; c < 2; ++c) {
      const double certified = std::max(-table->planarMin[c], table->planarMax[c]);
      const double sampled = delta[c].get<double>();
      if (n != 6) {
        EXPECT_GE(certified, sampled) << n << " component " << c;
        EXPECT_LE(certified, 1.02 * sampled) << n << " component " << c;
        planarRatio = std::max(planarRatio, certified / sampled);
      } else {
        // Exactly 0: p is affine (test_tables, RegularPlanarTermIsExactlyZeroByLinearPrecision);
        // the reference's sampled value is the rounding of its double evaluation.
        EXPECT_EQ(certified, 0.0);
        EXPECT_LT(sampled, 1e-14) << "the reference's p - P for n = 6 is not rounding noise";
      }
    }
    std::printf("n = %2d: worst certified/sampled width %.5f, planar %.5f\n", n, worst,
                planarRatio);
  }
}

}  // namespace
