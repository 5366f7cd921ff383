// `loopbound refine IN -o OUT --eps E [--param exact|uniform] [--bound signed|paper|frame]
//   [--max-level N] [--max-triangles N] [--threads N] [--normals] [--lookahead 0|1|2]
//   [--parametric-bounds] [--tiles] [--stats FILE.json]
//   [--view-eps P --camera ex,ey,ez,tx,ty,tz [--up x,y,z] [--fov DEG] [--size WxH]]`
// Adaptive refinement with a certified two-sided distance bound (refine/adaptive.h; with
// --tiles the tiled refinement of refine/tiles.h, for throughput). When
// eps cannot be met within the caps the command says so, writes no mesh and exits 1: an
// output file always satisfies the bound it was asked for, as written: for glTF/GLB
// (float32 positions) the rounding is part of the bound (RefineOptions::outputRounding).
#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "cli_common.h"
#include "commands.h"
#include "loopbound/mesh/io.h"
#include "loopbound/refine/adaptive.h"
#include "loopbound/refine/tiles.h"
#include "loopbound/render/camera.h"
#include "loopbound/render/view_dependent.h"
#include "progress.h"

namespace loopbound::cli {
namespace {

struct RefineCommandOptions {
  std::string input;
  std::string output;
  std::string eps;
  std::string param = "exact";
  std::string bound = "signed";
  int maxLevel = 12;
  std::size_t maxTriangles = 0;
  int threads = 0;
  bool normals = false;
  int lookahead = 1;
  bool parametricBounds = false;
  bool tiles = false;
  std::string stats;
  double viewEps = 0.0;
  std::vector<double> camera;
  std::vector<double> up{0.0, 1.0, 0.0};
  double fov = 40.0;
  std::string size = "800x600";
};

int runRefine(const RefineCommandOptions& options) {
  const Stopwatch total;
  if (Status usable = checkOutputPath(options.output, options.input); !usable)
    return reportInputError(usable.error());
  if (!options.stats.empty())
    if (Status usable = checkOutputPath(options.stats, options.input, {".json"}); !usable)
      return reportInputError(usable.error());
  const auto param = parseParametrization(options.param);
  if (!param) return reportInputError({"", "--param", "expected exact or uniform"});
  const auto estimator = parseEstimator(options.bound);
  if (!estimator) return reportInputError({"", "--bound", "expected signed, paper or frame"});
  if (options.eps.empty() && options.viewEps <= 0.0)
    return reportInputError({"", "--eps", "give --eps (absolute or a percentage like 0.2%) and/or --view-eps"});
  if (options.viewEps > 0.0 && options.camera.size() != 6)
    return reportInputError({"", "--view-eps", "needs --camera ex,ey,ez,tx,ty,tz"});

  Progress progress;
  progress.stage("reading " + options.input);
  const Stopwatch readTime;
  Expected<TriangleMesh> input = readValidInput(options.input);
  if (!input) return reportInputError(input.error());
  const double readSeconds = readTime.seconds();

  if (options.tiles && options.viewEps > 0.0)
    return reportInputError({"", "--view-eps", "is not available with --tiles (no view-dependent criterion yet)"});

  progress.stage("building patches");
  const Stopwatch refineTime;
  Expected<Refiners> refiners = buildRefiners(*input, options.tiles, *param);
  if (!refiners) return reportInputError(refiners.error());
  std::optional<refine::AdaptiveRefiner>& refiner = refiners->adaptive;
  std::optional<refine::TileRefiner>& tiler = refiners->tiles;
  const double bboxDiagonal = refiners->bboxDiagonal;

  refine::RefineOptions refineOptions;
  refineOptions.eps = kInfinity;
  if (!options.eps.empty()) {
    const std::optional<double> eps = parseEps(options.eps, bboxDiagonal);
    if (!eps) return reportInputError({"", "--eps", "expected a positive number, absolute or a percentage like 0.2%"});
    refineOptions.eps = *eps;
  }
  // glTF/GLB store float32 positions: writing moves each vertex by up to rho, so the
  // refinement must leave rho of eps free (RefineOptions::outputRounding). Every output
  // vertex is a limit point, a convex combination of control points (the vertices the
  // faces use; unused ones are left out), so its coordinates are bounded by theirs (the
  // 2^-20 margin covers the rounding of the limit stencils many times over; the result is
  // checked below).
  if (storesFloat32Positions(options.output)) {
    Vec3d maxAbs(0.0);
    for (const Triangle& t : input->triangles)
      for (Index v : t) maxAbs = glm::max(maxAbs, glm::abs(input->positions[v]));
    refineOptions.outputRounding = float32RoundingBound(maxAbs * (1.0 + 0x1p-20));
    if (!(refineOptions.outputRounding < kInfinity))
      return reportInputError({options.input, "",
                               "coordinates beyond the float32 range cannot be written as glTF (" + options.output +
                                   "); write .obj or .ply, which keep doubles"});
  }
  refineOptions.maxLevel = options.maxLevel;
  refineOptions.maxTriangles = options.maxTriangles;
  refineOptions.estimator = *estimator;
  refineOptions.lookahead = options.lookahead;
  refineOptions.parametricBounds = options.parametricBounds;
  refineOptions.threads = options.threads;
  refineOptions.computeNormals = options.normals;
  refineOptions.computeDomains = false;
  if (options.viewEps > 0.0) {
    render::Camera camera;
    camera.eye = {options.camera[0], options.camera[1], options.camera[2]};
    camera.target = {options.camera[3], options.camera[4], options.camera[5]};
    if (options.up.size() != 3) return reportInputError({"", "--up", "expected x,y,z"});
    camera.up = {options.up[0], options.up[1], options.up[2]};
    camera.verticalFovDegrees = options.fov;
    if (std::sscanf(options.size.c_str(), "%dx%d", &camera.width, &camera.height) != 2 || !camera.valid())
      return reportInputError({"", "--camera", "invalid camera or --size (expected WxH)"});
    refineOptions.criterion = render::screenSpaceCriterion(camera, options.viewEps);
  }
  progress.stage("refining");
  refine::RefineResult result;
  if (tiler) {
    refine::TileOptions tileOptions;
    tileOptions.eps = refineOptions.eps;
    tileOptions.maxLevel = refineOptions.maxLevel;
    tileOptions.maxTriangles = refineOptions.maxTriangles;
    tileOptions.threads = refineOptions.threads;
    tileOptions.computeDomains = false;
    tileOptions.outputRounding = refineOptions.outputRounding;
    tileOptions.computeNormals = options.normals;
    tileOptions.parametricBounds = options.parametricBounds;
    result = tiler->refine(tileOptions);
  } else {
    result = refiner->refine(refineOptions);
    refiner->releaseBuffers();  // refined once: the output, not the forest, needs the memory now
  }
  const double refineSeconds = refineTime.seconds();

  // The a-priori rounding bound must cover what float32 storage really does.
  if (result.met && refineOptions.outputRounding > 0.0 &&
      !(float32Displacement(result.mesh.positions) <= refineOptions.outputRounding))
    return reportFailure({options.output, "", "internal error: float32 rounding of the output exceeds its bound"});

  double writeSeconds = 0.0;
  if (result.met) {
    progress.stage("writing " + options.output);
    const Stopwatch writeTime;
    WriteOptions write;
    write.writeNormals = options.normals;
    if (Status written = writeMesh(options.output, result.mesh, write); !written)
      return reportFailure(written.error());
    writeSeconds = writeTime.seconds();
  }
  progress.clear();

  if (!options.stats.empty()) {
    nlohmann::json stats;
    stats["input"] = options.input;
    stats["input_faces"] = input->numTriangles();
    stats["input_vertices"] = input->numVertices();
    stats["output_triangles"] = result.mesh.numTriangles();
    stats["output_vertices"] = result.mesh.numVertices();
    stats["max_level"] = result.maxLevel;
    stats["eps_abs"] = refineOptions.eps;
    stats["view_eps_pixels"] = options.viewEps;
    stats["bbox_diag"] = bboxDiagonal;
    stats["max_bound"] = result.maxBound;
    stats["output_rounding"] = refineOptions.outputRounding;
    stats["met"] = result.met;
    stats["reason"] = result.reason;
    stats["param"] = parametrizationName(*param);
    stats["bound"] = estimatorName(*estimator);
    stats["lookahead"] = refineOptions.lookahead;
    stats["parametric_bounds"] = result.parametricBounds;
    stats["tiles"] = options.tiles;
    stats["distance_form_triangles"] = result.distanceFormTriangles;
    stats["distance_form_pieces"] = result.distanceFormPieces;
    stats["balance_splits"] = result.balanceSplits;
    stats["piece_splits"] = result.pieceSplits;
    stats["forced_faces"] = result.forcedFaces;
    stats["forced_kept_whole"] = result.forcedKeptWhole;
    stats["seconds"] = {{"total", total.seconds()}, {"read", readSeconds}, {"refine", refineSeconds}, {"write", writeSeconds}};
    if (Status written = writeTextFileAtomic(options.stats, stats.dump(2) + "\n"); !written)
      return reportFailure(written.error());
  }

  if (!result.met) {
    std::fprintf(stderr, "loopbound: %s: eps %.6g cannot be met: %s; no output written\n", options.input.c_str(),
                 refineOptions.eps, result.reason.c_str());
    return kExitFailure;
  }
  std::fprintf(stderr,
               "loopbound: %s: %zu triangles, %zu vertices, max level %d, certified bound %.6g <= eps %.6g "
               "in %s (read %s, refine %s, write %s)\n",
               options.output.c_str(), result.mesh.numTriangles(), result.mesh.numVertices(), result.maxLevel,
               result.maxBound, refineOptions.eps, formatSeconds(total.seconds()).c_str(),
               formatSeconds(readSeconds).c_str(), formatSeconds(refineSeconds).c_str(),
               formatSeconds(writeSeconds).c_str());
  return kExitOk;
}

}  // namespace

Command registerRefine(CLI::App& parent) {
  auto options = std::make_shared<RefineCommandOptions>();
  CLI::App* command = parent.add_subcommand(
      "refine", "Adaptive refinement with a certified two-sided distance bound to the limit surface");
  command->add_option("IN", options->input, "Input mesh (.obj .gltf .glb .off .ply .stl)")->required();
  command->add_option("-o,--output", options->output, "Output mesh (.obj .ply .gltf .glb)")->required();
  command->add_option("--eps", options->eps,
                      "Bound on the distance: absolute (0.002) or percent of the bounding-box diagonal (0.1%)");
  command->add_option("--param", options->param, "Patch parametrization: exact (Sec. 3.1) or uniform (Sec. 3.2)")
      ->capture_default_str();
  command->add_option("--bound", options->bound, "Estimator: signed (default), paper, frame")->capture_default_str();
  command->add_option("--max-level", options->maxLevel, "Deepest refinement level")
      ->check(CLI::Range(0, refine::kMaxSupportedLevel))
      ->capture_default_str();
  command->add_option("--max-triangles", options->maxTriangles, "Cap on output triangles (0: what fits in about the machine's memory, at most 2^28)");
  command->add_option("--threads", options->threads, "Worker threads (0: all cores)")->check(CLI::Range(0, 1024));
  command->add_flag("--normals", options->normals, "Write unit limit-surface normals");
  command->add_option("--lookahead", options->lookahead,
                      "Bound a failing patch from its children (depth 1 or 2) before splitting it, and a face with two or more "
                      "extraordinary corners kept whole from its four; 0: off (the paper's rule)")
      ->check(CLI::Range(0, refine::kMaxLookahead))
      ->capture_default_str();
  command->add_flag("--parametric-bounds", options->parametricBounds,
                   "Bound every triangle at equal parameters, |x(u) - T(u)| (for texture or displacement "
                   "lookups), not only its distance to the limit surface (more triangles)");
  command->add_flag("--tiles", options->tiles,
                    "Tiled refinement for throughput: every face of one Loop step a uniform grid at its own depth, "
                    "chains around extraordinary vertices (closed untagged meshes; max level 21; "
                    "more triangles, less time)");
  command->add_option("--stats", options->stats, "Write statistics as JSON to this file");
  command->add_option("--view-eps", options->viewEps, "Screen-space bound in pixels (needs --camera; Sec. 5.1)")
      ->check(CLI::PositiveNumber);
  command->add_option("--camera", options->camera, "eye_x,eye_y,eye_z,target_x,target_y,target_z")
      ->delimiter(',')
      ->expected(6);
  command->add_option("--up", options->up, "Camera up vector x,y,z")->delimiter(',')->expected(3);
  command->add_option("--fov", options->fov, "Vertical field of view in degrees")->capture_default_str();
  command->add_option("--size", options->size, "Image size WxH for --view-eps")->capture_default_str();
  return {command, [options] { return runRefine(*options); }};
}

}  // namespace loopbound::cli
