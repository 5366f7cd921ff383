// How a renderer uses the library: build the refiner once (topology, patches, tables), then
// refine many times, with a new eps, a new camera, or new vertex positions per frame. This
// is the code the README's "Using the library" section shows. CTest runs it on a bundled
// mesh, in the build tree and again against the installed package (find_package(loopbound)),
// so the example and the install both stay true.
//
//   refine_many MESH [OUT.obj]
//
// Prints one line per refinement; exit code 0 when every refinement met its target, 1 if
// one did not, 2 on bad input (the message names the file and the element).
#include <cmath>
#include <cstdio>
#include <vector>

#include "loopbound/mesh/io.h"
#include "loopbound/mesh/validate.h"
#include "loopbound/refine/adaptive.h"
#include "loopbound/refine/tiles.h"
#include "loopbound/render/camera.h"
#include "loopbound/render/view_dependent.h"

namespace {

using namespace loopbound;

bool report(const char* what, const refine::RefineResult& result, double eps) {
  std::printf("%-34s %7zu triangles, max level %2d, certified bound %.4g <= %.4g: %s\n", what,
              result.mesh.numTriangles(), result.maxLevel, result.maxBound, eps, result.met ? "met" : "NOT met");
  if (!result.met) std::printf("  reason: %s\n", result.reason.c_str());
  return result.met;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || argc > 3) {
    std::fprintf(stderr, "usage: %s MESH [OUT.obj]\n", argv[0]);
    return 2;
  }
  // Read and validate: errors name the file and the element (line, face, vertex).
  Expected<TriangleMesh> mesh = readMesh(argv[1]);
  if (!mesh) {
    std::fprintf(stderr, "%s\n", mesh.error().what().c_str());
    return 2;
  }
  if (Status valid = validateMesh(*mesh); !valid) {
    std::fprintf(stderr, "%s\n", valid.error().what().c_str());
    return 2;
  }

  // Build once: topology, the patches' control nets, the per-valence tables.
  Expected<refine::AdaptiveRefiner> refiner = refine::AdaptiveRefiner::build(*mesh);
  if (!refiner) {
    std::fprintf(stderr, "%s\n", refiner.error().what().c_str());
    return 2;
  }
  const double diagonal = refiner->boundingBoxDiagonal();
  bool allMet = true;

  // Refine many: the same refiner, several tolerances. Each result is an indexed mesh at
  // exact limit positions with a certified bound per triangle; refine() is const and
  // thread-safe, so independent calls may also run concurrently.
  refine::RefineOptions options;
  options.computeDomains = false;  // only verify needs the parameter domains
  refine::RefineResult finest;
  for (double percent : {0.5, 0.2, 0.1}) {
    options.eps = percent / 100.0 * diagonal;
    refine::RefineResult result = refiner->refine(options);
    char what[64];
    std::snprintf(what, sizeof what, "eps %.1f%% of the diagonal", percent);
    allMet &= report(what, result, options.eps);
    if (percent == 0.1) finest = std::move(result);
  }

  // View-dependent (Sec. 5.1): at most half a pixel of screen-space error for this camera;
  // the world-space eps is off (+inf), so only the criterion decides.
  render::Camera camera;
  Vec3d lo = mesh->positions[0], hi = lo;
  for (const Vec3d& p : mesh->positions) lo = glm::min(lo, p), hi = glm::max(hi, p);
  camera.target = 0.5 * (lo + hi);
  camera.eye = camera.target + Vec3d(0.0, 0.3 * diagonal, 1.2 * diagonal);
  camera.width = 800;
  camera.height = 600;
  refine::RefineOptions view = options;
  view.eps = kInfinity;
  view.criterion = render::screenSpaceCriterion(camera, 0.5);
  allMet &= report("at most 0.5 px for the camera", refiner->refine(view), kInfinity);

  // Animation: new positions for the same topology, then refine again. setPositions only
  // re-gathers the control nets; the topology and the tables are kept. Each frame refines
  // into the same result object, whose arrays are reused (and the refiner reuses its own
  // working buffers), so a frame allocates no new memory.
  std::vector<Vec3d> moved = mesh->positions;
  refine::RefineResult frameResult;
  for (int frame = 1; frame <= 2; ++frame) {
    for (std::size_t v = 0; v < moved.size(); ++v)
      moved[v] = mesh->positions[v] +
                 0.02 * diagonal * std::sin(0.7 * frame + static_cast<double>(v)) * Vec3d(0.0, 0.0, 1.0);
    if (Status ok = refiner->setPositions(moved); !ok) {
      std::fprintf(stderr, "%s\n", ok.error().what().c_str());
      return 2;
    }
    options.eps = 0.002 * refiner->boundingBoxDiagonal();
    char what[64];
    std::snprintf(what, sizeof what, "frame %d, eps 0.2%%", frame);
    refiner->refine(options, frameResult);
    allMet &= report(what, frameResult, options.eps);
  }

  // Animation near a rest pose with the tiled refiner (refine/tiles.h; closed or open
  // meshes, throughput): refine at the rest pose at the frames' eps (and at 0.9 of it: the
  // frames carry the finest of the rest's bounds at or below their eps, and that margin
  // absorbs a motion's stretch), keep it as the rest pose, then per frame carry its
  // certified bounds to the new positions (bound transport) instead of making them again.
  // Each frame's bounds hold at its own positions; where the motion is far from an affine
  // map per patch, the refiner makes them again itself.
  if (Expected<refine::TileRefiner> tiles = refine::TileRefiner::build(*mesh)) {
    refine::TileOptions tileOptions;
    tileOptions.eps = 0.002 * diagonal;
    tileOptions.computeDomains = false;
    refine::RefineResult tileResult = tiles->refine(tileOptions);
    allMet &= report("tiles at the rest pose, eps 0.2%", tileResult, tileOptions.eps);
    refine::TileOptions margin = tileOptions;
    margin.eps *= 0.9;
    (void)tiles->refine(margin);  // (its bounds only: the frames carry them)
    tiles->setRestPose();
    for (int frame = 1; frame <= 2; ++frame) {
      const double angle = 0.3 * frame, c = std::cos(angle), s = std::sin(angle);
      for (std::size_t v = 0; v < moved.size(); ++v) {
        const Vec3d& p = mesh->positions[v];
        moved[v] = Vec3d(c * p.x - s * p.z, p.y, s * p.x + c * p.z);  // (turned about y)
      }
      if (Status ok = tiles->setPositions(moved, refine::FormsAtNewPositions::CarryFromRestPose); !ok) {
        std::fprintf(stderr, "%s\n", ok.error().what().c_str());
        return 2;
      }
      tiles->refine(tileOptions, tileResult);
      char what[64];
      std::snprintf(what, sizeof what, "tiles frame %d (%zu faces carried)", frame, tileResult.formFacesCarried);
      allMet &= report(what, tileResult, tileOptions.eps);
    }
  }

  // Writing is atomic (a temporary renamed into place). .obj and .ply keep the doubles; for
  // .gltf/.glb set RefineOptions::outputRounding = float32RoundingBound(...) before refining.
  if (argc == 3) {
    if (Status written = writeMesh(argv[2], finest.mesh); !written) {
      std::fprintf(stderr, "%s\n", written.error().what().c_str());
      return 1;
    }
  }
  return allMet ? 0 : 1;
}
