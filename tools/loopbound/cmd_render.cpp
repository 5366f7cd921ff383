// `loopbound render IN -o image.png [--eps E] [--view-eps PIXELS] | --uniform L | --control
//   [--camera ex,ey,ez,tx,ty,tz] [--up x,y,z] [--fov DEG] [--size WxH] [--spp N]
//   [--shading flat|smooth] [--wireframe] [--color level|bound|none] [--max-level N]`
// Refines (adaptively to a certified bound, uniformly, or not at all), ray traces the result
// with Embree (render/render.h) and writes a PNG. Prints triangles, maximum level and the
// times to refine, build the BVH and trace. Thin: every algorithm is in the libraries.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "cli_common.h"
#include "commands.h"
#include "loopbound/mesh/io.h"
#include "loopbound/refine/adaptive.h"
#include "loopbound/render/camera.h"
#include "loopbound/render/render.h"
#include "loopbound/render/view_dependent.h"
#include "loopbound/subdiv/uniform.h"
#include "progress.h"

namespace loopbound::cli {
namespace {

struct RenderCommandOptions {
  std::string input;
  std::string output;
  std::string eps;  // absolute ("0.002") or a percentage of the bbox diagonal ("0.2%")
  double viewEps = 0.0;
  std::string uniform;  // "L" or "auto" (the coarsest level whose certified bound meets --eps)
  bool control = false;
  int maxLevel = 12;
  std::vector<double> camera;  // eye x y z, target x y z
  std::vector<double> up{0.0, 1.0, 0.0};
  double fov = 40.0;
  std::string size = "800x600";
  int spp = 4;
  std::string shading = "smooth";
  bool wireframe = false;
  std::string color = "none";
};

bool parseSize(const std::string& text, int& width, int& height) {
  const std::size_t x = text.find('x');
  if (x == std::string::npos) return false;
  try {
    std::size_t usedW = 0, usedH = 0;
    width = std::stoi(text.substr(0, x), &usedW);
    height = std::stoi(text.substr(x + 1), &usedH);
    return usedW == x && usedH == text.size() - x - 1 && width > 0 && height > 0 &&
           width <= 16384 && height <= 16384;
  } catch (const std::exception&) {
    return false;
  }
}

int runRender(const RenderCommandOptions& options) {
  const Stopwatch total;
  if (Status usable = checkOutputPath(options.output, options.input, {".png"}); !usable)
    return reportInputError(usable.error());
  int width = 0, height = 0;
  if (!parseSize(options.size, width, height))
    return reportInputError({"", "--size", "expected WIDTHxHEIGHT, e.g. 800x600 (at most 16384)"});
  const bool uniformAuto = options.uniform == "auto";
  int uniformLevels = -1;
  if (!options.uniform.empty() && !uniformAuto) {
    std::size_t used = 0;
    try {
      uniformLevels = std::stoi(options.uniform, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != options.uniform.size() || uniformLevels < 0 || uniformLevels > 10)
      return reportInputError({"", "--uniform", "expected a level 0..10 or 'auto'"});
  }
  if (uniformAuto && (options.eps.empty() || options.viewEps > 0.0))
    return reportInputError({"", "--uniform auto", "needs --eps (and no --view-eps)"});
  const int modes = (options.control ? 1 : 0) + (uniformLevels >= 0 ? 1 : 0) +
                    (!uniformAuto && (!options.eps.empty() || options.viewEps > 0.0) ? 1 : 0) +
                    (uniformAuto ? 1 : 0);
  if (modes > 1)
    return reportInputError({"", "",
                             "choose one of --eps/--view-eps (adaptive), --uniform L, --uniform "
                             "auto --eps E and --control"});
  const bool adaptive = modes == 0 || (!uniformAuto && (!options.eps.empty() || options.viewEps > 0.0));
  const std::string epsText = modes == 0 ? "0.2%" : options.eps;  // default: adaptive at 0.2%

  render::RenderOptions look;
  look.samplesPerPixel = options.spp;
  look.shading = options.shading == "flat" ? render::Shading::Flat : render::Shading::Smooth;
  look.wireframe = options.wireframe;
  look.colorMode = options.color == "level"   ? render::ColorMode::Level
                   : options.color == "bound" ? render::ColorMode::Bound
                                              : render::ColorMode::None;
  if (look.colorMode == render::ColorMode::Bound && !adaptive && !uniformAuto)
    return reportInputError(
        {"", "--color bound", "needs certified bounds (--eps, --view-eps or --uniform auto)"});

  Progress progress;
  progress.stage("reading " + options.input);
  Expected<TriangleMesh> input = readValidInput(options.input);
  if (!input) return reportInputError(input.error());

  // The camera: given, or framing the control mesh (so that --control, --uniform and --eps
  // pictures of one model line up side by side).
  render::Camera camera;
  if (!options.camera.empty()) {
    camera.eye = {options.camera[0], options.camera[1], options.camera[2]};
    camera.target = {options.camera[3], options.camera[4], options.camera[5]};
    camera.up = {options.up[0], options.up[1], options.up[2]};
    camera.verticalFovDegrees = options.fov;
    camera.width = width;
    camera.height = height;
  } else {
    Vec3d lo(std::numeric_limits<double>::infinity()), hi(-std::numeric_limits<double>::infinity());
    for (const Vec3d& p : input->positions) {
      lo = glm::min(lo, p);
      hi = glm::max(hi, p);
    }
    camera = render::frameBoundingBox(lo, hi, width, height, options.fov,
                                      {options.up[0], options.up[1], options.up[2]});
  }
  if (!camera.valid())
    return reportInputError({"", "--camera",
                             "invalid camera (eye equal to target, up parallel to the view "
                             "direction, or fov outside (0, 180))"});

  const bool smooth = look.shading == render::Shading::Smooth;
  TriangleMesh shown;
  std::vector<int> levels;
  std::vector<double> bounds;
  int maxLevel = 0;
  bool met = true;
  std::string shortfall;
  double epsAbsolute = 0.0;
  double lastRefineSeconds = -1.0;
  const Stopwatch refineTime;
  if (options.control) {
    progress.stage("preparing the control mesh");
    shown = std::move(*input);
    levels.assign(shown.numTriangles(), 0);
  } else if (uniformLevels >= 0) {
    // (The mesh, its normals and Embree's BVH: refused at 400 bytes per triangle, as refine's
    // default cap.)
    if (const auto tooLarge = uniformLevelTooLarge(*input, uniformLevels, "--uniform", 400)) return reportFailure(*tooLarge);
    progress.stage("refining uniformly to level " + std::to_string(uniformLevels));
    subdiv::UniformOptions uniform;
    uniform.levels = uniformLevels;
    uniform.computeNormals = smooth;
    Expected<TriangleMesh> refined = subdiv::refineUniform(*input, uniform);
    if (!refined) return reportInputError(refined.error());
    shown = std::move(*refined);
    levels.assign(shown.numTriangles(), uniformLevels);
    maxLevel = uniformLevels;
  } else if (uniformAuto) {
    // The coarsest uniform level whose *certified* bound meets eps: refining with a tiny
    // positive eps (the refiner refuses eps <= 0) and a level cap L splits every patch to
    // level L, i.e. outputs exactly the uniform level-L mesh at limit positions, with each
    // triangle's certified bound.
    Expected<refine::AdaptiveRefiner> refiner = refine::AdaptiveRefiner::build(*input);
    if (!refiner) return reportInputError(refiner.error());
    const std::optional<double> eps = parseEps(epsText, refiner->boundingBoxDiagonal());
    if (!eps)
      return reportInputError(
          {"", "--eps", "expected a positive number, absolute or a percentage like 0.2%"});
    epsAbsolute = *eps;
    refine::RefineResult result;
    const int levelCap = std::min(options.maxLevel, 8);  // 4^8 triangles per face at most
    // From level 1: the level-0 "uniform" mesh would be the limit-projected control mesh,
    // which never meets a useful eps (and faces with two extraordinary corners are split
    // once anyway).
    for (int level = 1; level <= levelCap; ++level) {
      progress.stage("certifying uniform level " + std::to_string(level));
      refine::RefineOptions uniformOptions;
      uniformOptions.eps = std::numeric_limits<double>::min();
      uniformOptions.maxLevel = level;
      uniformOptions.computeNormals = smooth;
      const Stopwatch levelTime;
      result = refiner->refine(uniformOptions);
      lastRefineSeconds = levelTime.seconds();  // report the chosen level's time only
      uniformLevels = level;
      if (!result.mesh.triangles.empty() && result.maxBound <= epsAbsolute) break;
    }
    met = !result.mesh.triangles.empty() && result.maxBound <= epsAbsolute;
    if (!met) shortfall = "no uniform level up to min(--max-level, 8) meets eps";
    maxLevel = result.maxLevel;
    levels.assign(result.triangleLevel.begin(), result.triangleLevel.end());
    bounds = std::move(result.triangleBound);
    shown = std::move(result.mesh);
    std::fprintf(stderr, "loopbound: uniform level %d has certified max bound %.6g (eps %.6g)\n",
                 uniformLevels, result.maxBound, epsAbsolute);
  } else {
    progress.stage("refining adaptively");
    Expected<refine::AdaptiveRefiner> refiner = refine::AdaptiveRefiner::build(*input);
    if (!refiner) return reportInputError(refiner.error());
    refine::RefineOptions refineOptions;
    refineOptions.maxLevel = options.maxLevel;
    refineOptions.computeNormals = smooth;
    refineOptions.eps = std::numeric_limits<double>::infinity();
    if (!epsText.empty()) {
      const std::optional<double> eps = parseEps(epsText, refiner->boundingBoxDiagonal());
      if (!eps)
        return reportInputError(
            {"", "--eps", "expected a positive number, absolute or a percentage like 0.2%"});
      refineOptions.eps = *eps;
      epsAbsolute = *eps;
    }
    if (options.viewEps > 0.0)
      refineOptions.criterion = render::screenSpaceCriterion(camera, options.viewEps);
    refine::RefineResult result = refiner->refine(refineOptions);
    met = result.met;
    shortfall = result.reason;
    maxLevel = result.maxLevel;
    levels.assign(result.triangleLevel.begin(), result.triangleLevel.end());
    bounds = std::move(result.triangleBound);
    shown = std::move(result.mesh);
  }
  const double refineSeconds = lastRefineSeconds >= 0.0 ? lastRefineSeconds : refineTime.seconds();

  progress.stage("ray tracing " + std::to_string(shown.numTriangles()) + " triangles");
  Expected<render::RenderResult> rendered =
      render::renderMesh(shown, camera, look, {levels, bounds});
  if (!rendered) return reportFailure(rendered.error());
  progress.stage("writing " + options.output);
  if (Status written = render::writePng(options.output, rendered->image); !written)
    return reportFailure(written.error());
  progress.clear();

  std::string what = options.control ? "control mesh"
                     : uniformLevels >= 0 ? "uniform level " + std::to_string(uniformLevels)
                                          : "adaptive";
  if (epsAbsolute > 0.0) what += ", eps " + std::to_string(epsAbsolute);
  if (adaptive && options.viewEps > 0.0) what += ", " + std::to_string(options.viewEps) + " px";
  std::fprintf(stderr,
               "loopbound: %s: %zu triangles, max level %d (%s); %dx%d, %d spp; refine %s, BVH "
               "%s, trace %s, total %s\n",
               options.output.c_str(), shown.numTriangles(), maxLevel, what.c_str(), width,
               height, options.spp, formatSeconds(refineSeconds).c_str(),
               formatSeconds(rendered->stats.bvhBuildSeconds).c_str(),
               formatSeconds(rendered->stats.traceSeconds).c_str(),
               formatSeconds(total.seconds()).c_str());
  if (!met) {
    std::fprintf(stderr, "loopbound: the requested bound was not met: %s\n", shortfall.c_str());
    return kExitFailure;
  }
  return kExitOk;
}

}  // namespace

Command registerRender(CLI::App& parent) {
  auto options = std::make_shared<RenderCommandOptions>();
  CLI::App* command = parent.add_subcommand(
      "render", "Refine (adaptively by default, at --eps 0.2%), ray trace with Embree and write a "
                "PNG; prints triangles, maximum level and the refine / BVH / trace times");
  command->add_option("IN", options->input, "Input mesh (.obj .gltf .glb .off .ply .stl)")->required();
  command->add_option("-o,--output", options->output, "Output image (.png)")->required();
  command->add_option("--eps", options->eps,
                      "Certified bound: absolute, or a percentage of the bounding-box diagonal "
                      "(e.g. 0.2%)");
  command->add_option("--view-eps", options->viewEps,
                      "Screen-space bound in pixels for this camera (Sec. 5.1); with --eps both hold")
      ->check(CLI::PositiveNumber);
  command->add_option("--uniform", options->uniform,
                      "Uniform Loop refinement to level L instead; 'auto' with --eps: the "
                      "coarsest level whose certified bound meets eps");
  command->add_flag("--control", options->control, "Render the control mesh itself");
  command->add_option("--max-level", options->maxLevel, "Deepest adaptive level")
      ->check(CLI::Range(0, refine::kMaxSupportedLevel));
  command->add_option("--camera", options->camera, "Eye and target: ex,ey,ez,tx,ty,tz")
      ->delimiter(',')
      ->expected(6);
  command->add_option("--up", options->up, "Up vector x,y,z (default 0,1,0)")
      ->delimiter(',')
      ->expected(3);
  command->add_option("--fov", options->fov, "Vertical field of view in degrees")
      ->check(CLI::Range(1.0, 179.0));
  command->add_option("--size", options->size, "Image size WIDTHxHEIGHT (default 800x600)");
  command->add_option("--spp", options->spp, "Samples per pixel (stratified, deterministic)")
      ->check(CLI::Range(1, 256));
  command->add_option("--shading", options->shading, "flat or smooth (limit normals)")
      ->check(CLI::IsMember({"flat", "smooth"}));
  command->add_flag("--wireframe", options->wireframe, "Overlay the triangle edges");
  command->add_option("--color", options->color, "Colour by level, bound, or none")
      ->check(CLI::IsMember({"level", "bound", "none"}));
  return {command, [options] { return runRender(*options); }};
}

}  // namespace loopbound::cli
