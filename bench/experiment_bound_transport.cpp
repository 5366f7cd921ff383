// Experiment (not a benchmark, not a guarantee of the library): can a certified patch bound be
// carried from one set of control points to a moved one instead of being recomputed? A
// proposal for the per-frame path (issue 4), measured here before it was built on
// (bounds/transport.h; refine/tiles.h FormsAtNewPositions::CarryFromRestPose).
//
//   experiment_bound_transport [MESH...] (default: data/demo.obj and, if present, fuze and
//   bumpy of ../shared/data)
//
// The argument. A patch bound bounds e(u) = sum_i w_i(u) c_i over its net c, with
// sum_i w_i = 0 (affine invariance) and sum_i |w_i| <= 2 (Loop's basis functions and limit
// masks are non-negative and sum to 1; the distance forms and the crack-free pieces have the
// same structure). For moved points c'_i = A c_i + t + r_i, with (A, t) any affine map (here
// the least-squares fit over the net), e' = A e + sum_i w_i r_i, so
//     bound' <= ||A||_2 bound + 2 max_i |r_i|,
// with ||A||_2 bounded through Gershgorin's row sums of A^T A (exactly 1 plus rounding for a
// rotation). Carried from a fixed rest pose to each frame, the slack does not accumulate.
//
// Per mesh, on every level-1 patch with a table (one extraordinary corner at most), for
// rigid motion, noise and a smooth bend: the distribution of carried / fresh bound (fresh =
// boundPatch on the moved net; both are valid, so a renderer would take the smaller), and how
// many patches that pass 0.2% of the diagonal fresh still pass carried. A necessary check: on
// the regular patches the carried bound must cover the exact limit points three levels down
// (their nets' corner limits) against the moved patch's linear interpolant; the largest
// measured / carried ratio is printed (above 1 would refute the argument). The transport is
// the library's (bounds/transport.h, certified since it was built on this measurement:
// TileRefiner::setPositions with FormsAtNewPositions::CarryFromRestPose).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include <glm/gtc/matrix_transform.hpp>

#include "descendant_limits.h"
#include "loopbound/bounds/estimator.h"
#include "loopbound/bounds/patch.h"
#include "loopbound/bounds/tables.h"
#include "loopbound/bounds/transport.h"
#include "loopbound/mesh/io.h"
#include "loopbound/mesh/topology.h"
#include "loopbound/subdiv/uniform.h"

namespace {

using namespace loopbound;


struct Motion {
  const char* name;
  double noise;  ///< per-vertex uniform noise, fraction of the diagonal
  double bend;   ///< amplitude of a smooth bend along x, fraction of the diagonal
};

void run(const std::string& path) {
  Expected<TriangleMesh> mesh = readMesh(path);
  if (!mesh) {
    std::printf("%s: %s\n", path.c_str(), mesh.error().what().c_str());
    return;
  }
  subdiv::UniformOptions once;
  once.levels = 1;
  once.projectToLimit = false;
  Expected<TriangleMesh> level1 = subdiv::refineUniform(*mesh, once);
  Expected<MeshTopology> topology = level1 ? MeshTopology::build(*level1) : Expected<MeshTopology>(level1.error());
  if (!topology) {
    std::printf("%s: %s\n", path.c_str(), topology.error().what().c_str());
    return;
  }
  const std::vector<Vec3d>& rest = level1->positions;
  const double diagonal = boundingBoxDiagonal(rest);
  Vec3d lo(kInfinity), hi(-kInfinity);
  for (const Vec3d& p : rest) lo = glm::min(lo, p), hi = glm::max(hi, p);
  const glm::dmat4 rotation = glm::rotate(glm::dmat4(1.0), 0.5, glm::normalize(Vec3d(1, 2, 3)));
  for (const Motion& motion : {Motion{"rigid", 0, 0}, Motion{"rigid + noise 1e-5", 1e-5, 0},
                               Motion{"rigid + noise 1e-4", 1e-4, 0}, Motion{"rigid + noise 1e-3", 1e-3, 0},
                               Motion{"rigid + bend 0.02", 0, 0.02}, Motion{"rigid + bend 0.1", 0, 0.1}}) {
    std::mt19937 rng(1);
    std::uniform_real_distribution<double> unit(-1.0, 1.0);
    std::vector<Vec3d> moved(rest.size());
    for (std::size_t v = 0; v < rest.size(); ++v) {
      Vec3d p = rest[v];
      p.y += motion.bend * diagonal * std::sin(3.0 * (p.x - lo.x) / (hi.x - lo.x));
      p = Vec3d(rotation * glm::dvec4(p, 1.0)) + Vec3d(0.3 * diagonal);
      moved[v] = p + motion.noise * diagonal * Vec3d(unit(rng), unit(rng), unit(rng));
    }
    std::vector<double> ratio;
    std::size_t passFresh = 0, passCarried = 0, checked = 0;
    double worstMeasured = 0.0, worstExcess = -kInfinity;
    const double eps = 0.002 * diagonal;
    for (Index f = 0; f < topology->numFaces(); ++f) {
      bounds::PatchIndices indices;
      if (bounds::extractPatch(*topology, f, indices) != bounds::PatchStatus::Ok) continue;
      const bounds::ValenceTable* table = bounds::findValenceTable(bounds::Parametrization::Exact, indices.valence);
      if (table == nullptr) continue;
      const auto m = static_cast<std::size_t>(indices.numControlPoints());
      std::vector<Vec3d> before(m), after(m);
      for (std::size_t i = 0; i < m; ++i) before[i] = rest[indices.vertices[i]], after[i] = moved[indices.vertices[i]];
      const double restBound = bounds::boundPatch(*table, before.data()).norm;
      const double fresh = bounds::boundPatch(*table, after.data()).norm;
      const double carried = bounds::carriedBound(bounds::boundTransport(before, after), restBound);
      ratio.push_back(carried / fresh);
      if (fresh <= eps) ++passFresh, passCarried += carried <= eps ? 1 : 0;
      if (indices.valence == bounds::kRegularValence && checked < 500) {
        // (Flat patches, an exact affine image of the lattice, have carried and fresh bounds
        // of 0 up to rounding, which is not certified here: the excess over the bound is
        // printed in units of the diagonal, and ratios are taken above 1e-9 of it.)
        const double measured = testing::measuredDeviation(bounds::kRegularValence, after);
        worstExcess = std::max(worstExcess, (measured - carried) / diagonal);
        if (carried > 1e-9 * diagonal) worstMeasured = std::max(worstMeasured, measured / carried);
        ++checked;
      }
    }
    std::sort(ratio.begin(), ratio.end());
    const std::size_t n = ratio.size();
    std::printf("%-28s %-20s %6zu patches: carried / fresh median %.3f, p90 %.3f; passing 0.2%% fresh %5zu, "
                "carried too %5zu (%5.1f%%); measured / carried on %zu regular patches at most %.3f (excess at most %.1e)\n",
                std::filesystem::path(path).filename().string().c_str(), motion.name, n, ratio[n / 2],
                ratio[n * 9 / 10], passFresh, passCarried, 100.0 * static_cast<double>(passCarried) / static_cast<double>(std::max<std::size_t>(passFresh, 1)),
                checked, worstMeasured, worstExcess);
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> meshes(argv + 1, argv + argc);
  if (meshes.empty()) {
    meshes.push_back(std::string(LOOPBOUND_DATA_DIR) + "/demo.obj");
    for (const char* name : {"fuze.obj", "bumpy.obj"}) {
      const std::filesystem::path shared = std::filesystem::path(LOOPBOUND_SHARED_DATA_DIR) / name;
      if (std::filesystem::exists(shared)) meshes.push_back(shared.string());
    }
  }
  for (const std::string& mesh : meshes) run(mesh);
}
