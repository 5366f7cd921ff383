// Shared by test_verify.cpp and test_verify_shared.cpp: one regression case = refine a mesh
// to eps, verify it against OpenSubdiv, compare the triangle count with the checked-in table;
// and by test_tiles.cpp and test_tiles_shared.cpp: expectVerified.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <map>
#include <ostream>
#include <string>
#include <vector>

#include "loopbound/mesh/io.h"
#include "loopbound/mesh/validate.h"
#include "loopbound/refine/adaptive.h"
#include "expected_counts.h"
#include "loopbound/verify/verify.h"

namespace loopbound::verify::testing {

struct RegressionCase {
  std::string name;  ///< table key, e.g. "demo.obj" or "shared/fuze.obj"
  std::string path;
  std::string eps;   ///< "0.2%"
};

/// How GoogleTest (and so the CTest listing) shows a case: "demo.obj at 0.2%", not a byte dump.
inline void PrintTo(const RegressionCase& c, std::ostream* os) { *os << c.name << " at " << c.eps; }

inline std::string caseName(const ::testing::TestParamInfo<RegressionCase>& info) {
  std::string s = info.param.name + "_" + info.param.eps;
  for (char& c : s)
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  return s;
}

/// The meshes of data/: the closed ones and data/open (boundaries and creases, issue 5),
/// as "name.obj" and "open/name.obj".
inline std::vector<std::string> bundledMeshes() {
  std::vector<std::string> names;
  for (const char* folder : {"", "open"}) {
    const std::filesystem::path dir = std::filesystem::path(LOOPBOUND_DATA_DIR) / folder;
    for (const auto& entry : std::filesystem::directory_iterator(dir))
      if (entry.is_regular_file() && entry.path().extension() == ".obj")
        names.push_back((std::filesystem::path(folder) / entry.path().filename()).string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

inline const std::filesystem::path& expectedTablePath() {
  static const std::filesystem::path path = std::filesystem::path(LOOPBOUND_SOURCE_DIR) / "tests" / "expected_triangle_counts.tsv";
  return path;
}

/// key "name eps" -> triangles, from the checked-in table.
inline const std::map<std::string, long>& expectedCounts() {
  static const std::map<std::string, long> table = loopbound::testing::readExpectedCounts(expectedTablePath());
  return table;
}

/// verify::verifyRefinement of a result (without its forest) against OpenSubdiv at eps, with
/// `samples` limit samples and output samples at `triangleSampleLevel`: the two-sided
/// distance within every triangle's bound, watertight with the input's boundary and Euler
/// characteristic, balanced, no bound above eps. Returns the report (for its figures; empty
/// if verify could not run, which fails the test).
inline VerifyReport expectVerified(const TriangleMesh& mesh, const refine::RefineResult& result, double eps, std::size_t samples,
                                   const std::string& label, int triangleSampleLevel = 2) {
  VerifyOptions verifyOptions;
  verifyOptions.eps = eps;
  verifyOptions.maxLimitSamples = samples;
  verifyOptions.triangleSampleLevel = triangleSampleLevel;
  Expected<VerifyReport> report = verifyRefinement(mesh, result, {}, verifyOptions);
  if (!report.ok()) {
    ADD_FAILURE() << label << ": " << report.error().what();
    return {};
  }
  EXPECT_TRUE(report->passed) << label << ": " << (report->failures.empty() ? std::string() : report->failures.front());
  EXPECT_TRUE(report->watertight) << label << ": " << report->topologyProblem;
  EXPECT_EQ(report->eulerInput, report->eulerOutput) << label;
  EXPECT_TRUE(report->balanced) << label << ": " << report->balanceProblem;
  EXPECT_EQ(report->boundViolations, 0u) << label;
  return *report;
}

inline void runRegressionCase(const RegressionCase& c, std::size_t maxLimitSamples) {
  Expected<TriangleMesh> mesh = readMesh(c.path);
  ASSERT_TRUE(mesh.ok()) << mesh.error().what();
  ASSERT_TRUE(validateMesh(*mesh).ok());
  Expected<refine::AdaptiveRefiner> refiner = refine::AdaptiveRefiner::build(*mesh);
  ASSERT_TRUE(refiner.ok()) << refiner.error().what();
  const double percent = std::stod(c.eps.substr(0, c.eps.size() - 1));
  refine::RefineOptions options;
  options.eps = percent / 100.0 * refiner->boundingBoxDiagonal();
  std::vector<refine::NodeInfo> forest;
  const refine::RefineResult result = refiner->refine(options, &forest);
  ASSERT_TRUE(result.met) << result.reason;

  VerifyOptions verifyOptions;
  verifyOptions.eps = options.eps;
  verifyOptions.maxLimitSamples = maxLimitSamples;
  Expected<VerifyReport> report = verifyRefinement(*mesh, result, forest, verifyOptions);
  ASSERT_TRUE(report.ok()) << report.error().what();
  EXPECT_TRUE(report->passed) << report->toJson();
  EXPECT_LE(report->limitToOutputMax, options.eps);
  EXPECT_LE(report->outputToLimitMax, options.eps);
  EXPECT_EQ(report->boundViolations, 0u);
  EXPECT_GT(report->limitSamples, 0u);
  EXPECT_GT(report->outputSamples, 0u);
  std::printf("[ measure  ] %-28s eps %-5s triangles %8zu  max level %2d  limit->output/eps %.3f  output->limit/eps %.3f  "
              "measured/bound max %.3f median %.3f\n",
              c.name.c_str(), c.eps.c_str(), result.mesh.numTriangles(), result.maxLevel,
              report->limitToOutputMax / options.eps, report->outputToLimitMax / options.eps,
              report->measuredOverBoundMax, report->measuredOverBoundMedian);

  loopbound::testing::expectTriangleCount(expectedCounts(), expectedTablePath(), "LOOPBOUND_WRITE_EXPECTED", c.name, c.eps,
                                          result.mesh.numTriangles());
}

}  // namespace loopbound::verify::testing
