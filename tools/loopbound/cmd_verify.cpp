// `loopbound verify IN --eps E [--samples K] [--param exact|uniform] [--bound B]
//   [--max-level N] [--threads N] [--lookahead 0|1|2] [--parametric-bounds] [--tiles] [--report FILE.json]`
// Refines as `refine` does, then checks the result independently against OpenSubdiv
// (verify/verify.h): limit samples -> output and output -> limit distances, the certified
// per-triangle bounds, watertightness and balance. Prints the JSON report on stdout and
// exits 1 on any violation.
#include <cstdio>
#include <memory>
#include <optional>
#include <string>

#include <CLI/CLI.hpp>

#include "cli_common.h"
#include "commands.h"
#include "loopbound/mesh/io.h"
#include "loopbound/refine/adaptive.h"
#include "loopbound/refine/tiles.h"
#include "loopbound/verify/verify.h"
#include "progress.h"

namespace loopbound::cli {
namespace {

struct VerifyCommandOptions {
  std::string input;
  std::string eps;
  int samples = -1;
  std::string param = "exact";
  std::string bound = "signed";
  int maxLevel = 12;
  int threads = 0;
  std::string report;
  int lookahead = 1;
  bool parametricBounds = false;
  bool tiles = false;
};

int runVerify(const VerifyCommandOptions& options) {
  const auto param = parseParametrization(options.param);
  if (!param) return reportInputError({"", "--param", "expected exact or uniform"});
  const auto estimator = parseEstimator(options.bound);
  if (!estimator) return reportInputError({"", "--bound", "expected signed, paper or frame"});
  if (!options.report.empty())
    if (Status usable = checkOutputPath(options.report, options.input, {".json"}); !usable)
      return reportInputError(usable.error());

  Progress progress;
  progress.stage("reading " + options.input);
  Expected<TriangleMesh> input = readValidInput(options.input);
  if (!input) return reportInputError(input.error());

  Expected<Refiners> refiners = buildRefiners(*input, options.tiles, *param);
  if (!refiners) return reportInputError(refiners.error());
  std::optional<refine::AdaptiveRefiner>& refiner = refiners->adaptive;
  std::optional<refine::TileRefiner>& tiler = refiners->tiles;
  const double bboxDiagonal = refiners->bboxDiagonal;
  const std::optional<double> eps = parseEps(options.eps, bboxDiagonal);
  if (!eps) return reportInputError({"", "--eps", "expected a positive number, absolute or a percentage like 0.2%"});

  progress.stage("refining");
  std::vector<refine::NodeInfo> forest;  // empty for tiles: check 4 compares the triangles' levels across edges
  refine::RefineResult result;
  if (tiler) {
    refine::TileOptions tileOptions;
    tileOptions.eps = *eps;
    tileOptions.maxLevel = options.maxLevel;
    tileOptions.threads = options.threads;
    tileOptions.parametricBounds = options.parametricBounds;
    result = tiler->refine(tileOptions);
  } else {
    refine::RefineOptions refineOptions;
    refineOptions.eps = *eps;
    refineOptions.maxLevel = options.maxLevel;
    refineOptions.estimator = *estimator;
    refineOptions.lookahead = options.lookahead;
    refineOptions.parametricBounds = options.parametricBounds;
    refineOptions.threads = options.threads;
    refineOptions.computeDomains = true;
    result = refiner->refine(refineOptions, &forest);
  }
  if (!result.met) {
    progress.clear();
    std::fprintf(stderr, "loopbound: %s: eps %.6g cannot be met: %s\n", options.input.c_str(), *eps,
                 result.reason.c_str());
    return kExitFailure;
  }

  // An explicit --samples level is a uniform refinement of the input (the automatic one stays
  // within VerifyOptions::maxLimitSamples): refused where it would not fit in memory.
  if (options.samples >= 0) {
    if (const auto tooLarge = uniformLevelTooLarge(*input, options.samples, "--samples", 400)) return reportFailure(*tooLarge);
  }
  progress.stage("checking against OpenSubdiv");
  verify::VerifyOptions verifyOptions;
  verifyOptions.eps = *eps;
  verifyOptions.sampleLevel = options.samples;
  verifyOptions.threads = options.threads;
  Expected<verify::VerifyReport> report = verify::verifyRefinement(*input, result, forest, verifyOptions);
  progress.clear();
  if (!report) return reportFailure(report.error());

  const std::string json = report->toJson();
  std::printf("%s\n", json.c_str());
  if (!options.report.empty())
    if (Status written = writeTextFileAtomic(options.report, json + "\n"); !written)
      return reportFailure(written.error());
  std::fprintf(stderr, "loopbound: %s: %s (%zu triangles, max level %d, eps %.6g, limit->output %.3g, output->limit %.3g)\n",
               options.input.c_str(), report->passed ? "verified" : "VERIFICATION FAILED",
               result.mesh.numTriangles(), result.maxLevel, *eps, report->limitToOutputMax,
               report->outputToLimitMax);
  for (const std::string& failure : report->failures) std::fprintf(stderr, "loopbound: %s\n", failure.c_str());
  return report->passed ? kExitOk : kExitFailure;
}

}  // namespace

Command registerVerify(CLI::App& parent) {
  auto options = std::make_shared<VerifyCommandOptions>();
  CLI::App* command = parent.add_subcommand(
      "verify", "Refine, then check the two-sided distance, watertightness and balance against OpenSubdiv");
  command->add_option("IN", options->input, "Input mesh (.obj .gltf .glb .off .ply .stl)")->required();
  command->add_option("--eps", options->eps, "Bound: absolute or percent of the bounding-box diagonal")->required();
  command->add_option("--samples", options->samples,
                      "Dyadic level of the limit samples per input face (-1: automatic, up to 7)")
      ->check(CLI::Range(-1, 9));
  command->add_option("--param", options->param, "exact or uniform")->capture_default_str();
  command->add_option("--bound", options->bound, "signed, paper or frame")->capture_default_str();
  command->add_option("--max-level", options->maxLevel, "Deepest refinement level")
      ->check(CLI::Range(0, refine::kMaxSupportedLevel));
  command->add_option("--threads", options->threads, "Worker threads (0: all cores)")->check(CLI::Range(0, 1024));
  command->add_option("--report", options->report, "Also write the JSON report to this file");
  command->add_option("--lookahead", options->lookahead,
                      "Bound a failing patch from its children (depth 1 or 2) before splitting it, and a face with two or more "
                      "extraordinary corners kept whole from its four; 0: off (the paper's rule)")
      ->check(CLI::Range(0, refine::kMaxLookahead))
      ->capture_default_str();
  command->add_flag("--parametric-bounds", options->parametricBounds,
                   "Bound every triangle at equal parameters, |x(u) - T(u)| (for texture or displacement "
                   "lookups), not only its distance to the limit surface (more triangles)");
  command->add_flag("--tiles", options->tiles, "Check the tiled refinement (refine --tiles) instead");
  return {command, [options] { return runVerify(*options); }};
}

}  // namespace loopbound::cli
