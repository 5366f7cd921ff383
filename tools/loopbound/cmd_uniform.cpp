// `loopbound uniform IN -o OUT --levels L [--no-limit] [--normals] [--boundary B]
// [--crease-method M]`: read, validate, refine uniformly with Loop's rules (subdiv/uniform.h,
// identical to OpenSubdiv, with boundaries, creases and corners), write. Prints
// the triangle count and the times to stderr. No error bound is claimed for the output.
#include <cstdio>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>

#include "cli_common.h"
#include "commands.h"
#include "loopbound/mesh/io.h"
#include "loopbound/subdiv/uniform.h"
#include "progress.h"

namespace loopbound::cli {
namespace {

struct UniformCommandOptions {
  std::string input;
  std::string output;
  int levels = 1;
  bool noLimit = false;
  bool normals = false;
  std::string boundary = "tags";  ///< tags | edge-only | edge-and-corner
  std::string creaseMethod = "tags";  ///< tags | uniform | chaikin
};

int runUniform(const UniformCommandOptions& options) {
  const Stopwatch total;
  if (Status usable = checkOutputPath(options.output, options.input); !usable)
    return reportInputError(usable.error());

  Progress progress;
  progress.stage("reading " + options.input);
  const Stopwatch readTime;
  Expected<TriangleMesh> input = readValidInput(options.input);
  if (!input) return reportInputError(input.error());
  const double readSeconds = readTime.seconds();

  // Refused at once where the output would not fit in memory: a uniform refinement peaks at
  // about 110 bytes per output triangle (demo at level 7: 1.13 GB for 10.2M). Demo at level
  // 10 (654M triangles) had been killed for memory on a 24 GB machine.
  constexpr std::size_t kUniformBytesPerTriangle = 160;
  if (const auto tooLarge = uniformLevelTooLarge(*input, options.levels, "--levels", kUniformBytesPerTriangle))
    return reportFailure(*tooLarge);

  progress.stage("refining to level " + std::to_string(options.levels));
  const Stopwatch refineTime;
  subdiv::UniformOptions uniform;
  uniform.levels = options.levels;
  uniform.projectToLimit = !options.noLimit;
  uniform.computeNormals = options.normals;
  // Open and tagged meshes get OpenSubdiv's boundary and crease rules (readValidInput has
  // already refused non-manifold, inconsistently oriented and badly tagged input).
  uniform.allowBoundary = true;
  uniform.boundaryInterpolation = options.boundary == "edge-only"         ? subdiv::BoundaryInterpolation::EdgeOnly
                                  : options.boundary == "edge-and-corner" ? subdiv::BoundaryInterpolation::EdgeAndCorner
                                                                          : subdiv::BoundaryInterpolation::FromTags;
  uniform.creaseMethod = options.creaseMethod == "uniform"   ? subdiv::CreaseMethodChoice::Uniform
                         : options.creaseMethod == "chaikin" ? subdiv::CreaseMethodChoice::Chaikin
                                                             : subdiv::CreaseMethodChoice::FromTags;
  Expected<TriangleMesh> refined = subdiv::refineUniform(*input, uniform);
  if (!refined) return reportInputError(refined.error());
  const double refineSeconds = refineTime.seconds();

  progress.stage("writing " + options.output);
  const Stopwatch writeTime;
  WriteOptions write;
  write.writeNormals = options.normals;
  if (Status written = writeMesh(options.output, *refined, write); !written)
    return reportFailure(written.error());
  const double writeSeconds = writeTime.seconds();
  progress.clear();

  std::fprintf(stderr,
               "loopbound: %s: %zu triangles, %zu vertices (level %d, %s) in %s (read %s, refine "
               "%s, write %s)\n",
               options.output.c_str(), refined->numTriangles(), refined->numVertices(),
               options.levels, options.noLimit ? "control points" : "limit positions",
               formatSeconds(total.seconds()).c_str(), formatSeconds(readSeconds).c_str(),
               formatSeconds(refineSeconds).c_str(), formatSeconds(writeSeconds).c_str());
  return kExitOk;
}

}  // namespace

Command registerUniform(CLI::App& parent) {
  auto options = std::make_shared<UniformCommandOptions>();
  CLI::App* command = parent.add_subcommand(
      "uniform", "Uniform Loop refinement (as OpenSubdiv), vertices at the limit; no bound claimed");
  command->add_option("IN", options->input, "Input mesh (.obj .gltf .glb .off .ply .stl)")->required();
  command->add_option("-o,--output", options->output, "Output mesh (.obj .ply .gltf .glb)")->required();
  command->add_option("-l,--levels", options->levels, "Number of Loop subdivision steps")
      ->required()
      ->check(CLI::Range(0, 12));
  command->add_flag("--no-limit", options->noLimit,
                    "Keep the refined control points instead of projecting them to the limit");
  command->add_flag("--normals", options->normals, "Write unit limit-surface normals");
  command
      ->add_option("--boundary", options->boundary,
                   "Boundary interpolation: 'tags' (t interpolateboundary; default edge-only), 'edge-only', "
                   "'edge-and-corner'")
      ->check(CLI::IsMember({"tags", "edge-only", "edge-and-corner"}));
  command
      ->add_option("--crease-method", options->creaseMethod,
                   "Semi-sharp crease decay: 'tags' (t creasemethod; default uniform), 'uniform', 'chaikin'")
      ->check(CLI::IsMember({"tags", "uniform", "chaikin"}));
  return {command, [options] { return runUniform(*options); }};
}

}  // namespace loopbound::cli
