#include "loopbound/verify/verify.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <mutex>
#include <optional>
#include <sstream>
#include <unordered_map>

#include <nlohmann/json.hpp>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include "loopbound/render/closest_point.h"
#include "loopbound/verify/osd_reference.h"

namespace loopbound::verify {
namespace {

long eulerCharacteristic(const TriangleMesh& mesh) {
  std::vector<std::uint64_t> edges;
  edges.reserve(3 * mesh.triangles.size());
  for (const Triangle& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) {
      const Index a = t[k], b = t[(k + 1) % 3];
      edges.push_back((std::uint64_t{std::min(a, b)} << 32) | std::max(a, b));
    }
  std::sort(edges.begin(), edges.end());
  const auto numEdges = std::unique(edges.begin(), edges.end()) - edges.begin();
  return static_cast<long>(mesh.positions.size()) - static_cast<long>(numEdges) +
         static_cast<long>(mesh.triangles.size());
}

/// Check 3: every directed edge exactly once and its reverse exactly once, except edges on
/// the input's boundary (issue 5): an output edge without a reverse must lie on a side of its
/// triangle's input face (by the triangle's parameters) that is a boundary edge of the input.
/// All vertices used. `boundaryEdges` receives the number of output boundary edges.
std::string checkManifold(const TriangleMesh& mesh, const TriangleMesh& input, const refine::RefineResult& result,
                          std::size_t& boundaryEdges) {
  boundaryEdges = 0;
  std::vector<std::uint64_t> inputDirected;
  for (const Triangle& t : input.triangles)
    for (int k = 0; k < 3; ++k) inputDirected.push_back((std::uint64_t{t[k]} << 32) | t[(k + 1) % 3]);
  std::sort(inputDirected.begin(), inputDirected.end());
  auto inputBoundary = [&](Index a, Index b) {
    return !std::binary_search(inputDirected.begin(), inputDirected.end(), (std::uint64_t{b} << 32) | a);
  };
  const TriangleMesh& output = mesh;
  std::vector<std::uint64_t> directed;
  directed.reserve(3 * mesh.triangles.size());
  std::vector<std::uint8_t> used(mesh.positions.size(), 0);
  for (const Triangle& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) {
      if (t[k] >= mesh.positions.size()) return "triangle index out of range";
      used[t[k]] = 1;
      directed.push_back((std::uint64_t{t[k]} << 32) | t[(k + 1) % 3]);
    }
  std::sort(directed.begin(), directed.end());
  for (std::size_t i = 1; i < directed.size(); ++i)
    if (directed[i] == directed[i - 1]) {
      std::ostringstream s;
      s << "edge " << (directed[i] >> 32) << "->" << (directed[i] & 0xffffffffu)
        << " is used twice in the same direction (non-manifold or flipped triangle)";
      return s.str();
    }
  // Which side of the parameter triangle (a0 = (0, 0), a1 = (1, 0), a2 = (0, 1)) a point
  // lies on: bit k for side k (exact: the parameters are dyadic).
  auto sides = [](const Vec2d& p) {
    return (p.y == 0.0 ? 1 : 0) | (p.x + p.y == 1.0 ? 2 : 0) | (p.x == 0.0 ? 4 : 0);
  };
  for (Index t = 0; t < output.triangles.size(); ++t)
    for (int k = 0; k < 3; ++k) {
      const Index a = output.triangles[t][k], b = output.triangles[t][(k + 1) % 3];
      if (std::binary_search(directed.begin(), directed.end(), (std::uint64_t{b} << 32) | a)) continue;
      bool onBoundary = false;
      if (t < result.triangleDomain.size() && result.triangleDomain[t].face < input.triangles.size()) {
        const auto& d = result.triangleDomain[t];
        const int common = sides(d.uv[k]) & sides(d.uv[(k + 1) % 3]);
        const Triangle& face = input.triangles[d.face];
        for (int side = 0; side < 3; ++side)
          if ((common & (1 << side)) && inputBoundary(face[side], face[(side + 1) % 3])) onBoundary = true;
      }
      if (!onBoundary) {
        std::ostringstream s;
        s << "edge " << a << "->" << b << " has no opposite half-edge and is not on the input's boundary"
          << " (crack or T-junction)";
        return s.str();
      }
      ++boundaryEdges;
    }
  for (std::size_t v = 0; v < used.size(); ++v)
    if (!used[v]) return "vertex " + std::to_string(v) + " is not used by any triangle";
  return {};
}

/// Check 4 on the forest (paper Sec. 4: a leaf's link is a leaf within one level, or a node
/// whose two children on that side are leaves).
std::string checkBalance(const std::vector<refine::NodeInfo>& forest) {
  auto isLeaf = [&](Index n) { return forest[n].firstChild == kInvalidIndex; };
  for (Index n = 0; n < forest.size(); ++n) {
    if (!isLeaf(n)) continue;
    for (int side = 0; side < 3; ++side) {
      const Index m = forest[n].linkNode[side];
      if (m == kInvalidIndex) continue;  // the side lies on the mesh boundary
      if (m >= forest.size()) return "leaf " + std::to_string(n) + " links out of range";
      const int diff = forest[n].level - forest[m].level;
      if (isLeaf(m)) {
        if (diff < -1 || diff > 1)
          return "leaves " + std::to_string(n) + " (level " + std::to_string(forest[n].level) + ") and " +
                 std::to_string(m) + " (level " + std::to_string(forest[m].level) + ") differ by more than one level";
        continue;
      }
      const int s = forest[n].linkSide[side];
      for (const int c : {s, (s + 1) % 3}) {
        const Index child = forest[m].firstChild + static_cast<Index>(c);
        if (!isLeaf(child))
          return "leaf " + std::to_string(n) + " (level " + std::to_string(forest[n].level) +
                 ") has a neighbour two or more levels finer across side " + std::to_string(side);
      }
    }
  }
  return {};
}

/// Check 4 without the forest: triangles sharing an output edge differ by at most one level.
std::string checkBalanceFromOutput(const TriangleMesh& mesh, const std::vector<std::uint8_t>& level) {
  std::unordered_map<std::uint64_t, Index> firstUse;
  firstUse.reserve(3 * mesh.triangles.size() / 2);
  for (Index t = 0; t < mesh.triangles.size(); ++t)
    for (int k = 0; k < 3; ++k) {
      const Index a = mesh.triangles[t][k], b = mesh.triangles[t][(k + 1) % 3];
      const std::uint64_t key = (std::uint64_t{std::min(a, b)} << 32) | std::max(a, b);
      auto [it, inserted] = firstUse.emplace(key, t);
      if (!inserted && std::abs(int(level[it->second]) - int(level[t])) > 1)
        return "triangles " + std::to_string(it->second) + " and " + std::to_string(t) +
               " share an edge but differ by more than one level";
    }
  return {};
}

int chooseSampleLevel(const VerifyOptions& options, std::size_t numFaces) {
  if (options.sampleLevel >= 0) return options.sampleLevel;
  int level = 7;
  while (level > 1 && numFaces * dyadicGridSize(level) > options.maxLimitSamples) --level;
  return level;
}

}  // namespace

std::string VerifyReport::toJson() const {
  nlohmann::json j;
  j["passed"] = passed;
  j["eps_abs"] = eps;
  j["bbox_diag"] = bboxDiagonal;
  j["limit_to_output"] = {{"sample_level", sampleLevel},
                          {"samples", limitSamples},
                          {"samples_skipped_inexact_reference", limitSamplesSkipped},
                          {"max_distance", limitToOutputMax}};
  j["output_to_limit"] = {{"samples", outputSamples},
                          {"samples_skipped_inexact_reference", outputSamplesSkipped},
                          {"samples_searched", outputSamplesSearched},
                          {"max_distance", outputToLimitMax},
                          {"max_distance_equal_parameters", outputToLimitParametricMax},
                          {"max_measured_over_bound", measuredOverBoundMax},
                          {"median_measured_over_bound", measuredOverBoundMedian},
                          {"bound_violations", boundViolations},
                          {"max_certified_bound", maxCertifiedBound}};
  j["topology"] = {{"closed_manifold", watertight && boundaryEdges == 0}, {"crack_free", watertight},
                   {"boundary_edges", boundaryEdges}, {"euler_input", eulerInput},
                   {"euler_output", eulerOutput}, {"problem", topologyProblem}};
  j["balance"] = {{"balanced", balanced}, {"problem", balanceProblem}};
  j["failures"] = failures;
  return j.dump(2);
}

Expected<VerifyReport> verifyRefinement(const TriangleMesh& givenInput, const refine::RefineResult& result,
                                        const std::vector<refine::NodeInfo>& forest,
                                        const VerifyOptions& options) {
  // The surface's control points only, as the refiner takes them (mesh.h): an unused vertex
  // is neither a limit sample nor part of the Euler characteristic.
  TriangleMesh compacted;
  const TriangleMesh& input = dropUnusedVertices(givenInput, compacted) ? compacted : givenInput;
  std::optional<tbb::global_control> threadLimit;
  if (options.threads > 0)
    threadLimit.emplace(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(options.threads));

  VerifyReport report;
  report.eps = options.eps;
  const TriangleMesh& output = result.mesh;
  if (output.triangles.empty()) return InputError{input.sourceName, "", "the refinement produced no triangles"};
  if (result.triangleDomain.size() != output.triangles.size() ||
      result.triangleBound.size() != output.triangles.size())
    return InputError{input.sourceName, "", "refinement result lacks per-triangle domains or bounds"};
  report.bboxDiagonal = boundingBoxDiagonal(input.positions);

  Expected<OsdReference> reference = OsdReference::build(input);
  if (!reference) return reference.error();

  // Check 1: exact limit samples (Far limit positions of the last uniform level, or the
  // exact limit where Far's is not: below; every vertex of that level is a dyadic point of
  // some input face) against the output.
  {
    report.sampleLevel = chooseSampleLevel(options, input.triangles.size());
    OsdUniformOptions uniform;
    uniform.levels = report.sampleLevel;
    uniform.limit = true;
    // (Only tags make Far's limit inexact: the grid that finds a sample's parameter is made
    // for tagged meshes only; without it an inexact sample would be skipped and counted.)
    uniform.dyadicGrid = !input.tags.creases.empty() || !input.tags.corners.empty();
    OsdUniformResult dense = reference->refineUniform(uniform);
    // Where Far's vertex limit is not the limit surface (a dart, or a semi-sharp feature not
    // decayed by the sample level: OsdUniformResult::limitExact), the sample's limit point
    // comes from its dyadic parameter in a face holding it (exactLimitPosition: Bfr, which
    // decays every semi-sharp feature, or the decayed level's vertex limit); where that is
    // not known either, the sample is skipped (counted). Far's mask there had been 0.001
    // off at level 6 on a crease of sharpness 6.5, four times eps (0.01%).
    std::vector<std::uint8_t> known = dense.limitExact;
    if (uniform.dyadicGrid) {
      const std::size_t gridSize = dyadicGridSize(report.sampleLevel);
      const std::vector<Vec2d> gridUv = dyadicGridCoords(report.sampleLevel);
      std::vector<std::pair<Index, std::uint32_t>> firstPoint(dense.limitPositions.size(), {kInvalidIndex, 0});
      for (std::size_t k = 0; k < dense.dyadicGridVertices.size(); ++k) {
        const Index v = dense.dyadicGridVertices[k];
        if (!known[v] && firstPoint[v].first == kInvalidIndex)
          firstPoint[v] = {static_cast<Index>(k / gridSize), static_cast<std::uint32_t>(k % gridSize)};
      }
      tbb::parallel_for(std::size_t{0}, firstPoint.size(), [&](std::size_t v) {
        const auto [face, point] = firstPoint[v];
        if (face == kInvalidIndex) return;
        Vec3d position(0.0);
        if (reference->exactLimitPosition(face, gridUv[point], position)) {
          dense.limitPositions[v] = position;
          known[v] = 1;
        }
      });
    }
    Expected<render::ClosestPointQuery> query = render::ClosestPointQuery::build(output);
    if (!query) return query.error();
    std::vector<render::ClosestPoint> nearest(dense.limitPositions.size());
    query->closest(dense.limitPositions, nearest);
    for (std::size_t v = 0; v < nearest.size(); ++v) {
      if (!known[v]) {
        ++report.limitSamplesSkipped;
        continue;
      }
      report.limitToOutputMax = std::max(report.limitToOutputMax, nearest[v].distance);
    }
    report.limitSamples = nearest.size() - report.limitSamplesSkipped;
  }

  // Check 2: per output triangle, grid points against Bfr at the same parameter of the
  // input face. |T(u,v) - x(u,v)| bounds the distance from T(u,v) to the limit surface.
  {
    const int n = 1 << options.triangleSampleLevel;
    std::vector<std::array<double, 3>> bary;
    for (int j = 0; j <= n; ++j)
      for (int i = 0; i + j <= n; ++i) bary.push_back({double(n - i - j) / n, double(i) / n, double(j) / n});

    std::vector<std::vector<Index>> trianglesOfFace(input.triangles.size());
    for (Index t = 0; t < output.triangles.size(); ++t) {
      const Index f = result.triangleDomain[t].face;
      if (f >= trianglesOfFace.size()) return InputError{input.sourceName, "", "triangle domain names a face out of range"};
      trianglesOfFace[f].push_back(t);
    }
    std::vector<double> ratio(output.triangles.size(), 0.0);
    std::atomic<std::size_t> violations{0};
    std::atomic<std::size_t> skipped{0}, searched{0};
    std::atomic<bool> bfrFailed{false};
    std::mutex maxMutex;
    double outputToLimitMax = 0.0, outputToLimitParametricMax = 0.0;
    tbb::parallel_for(std::size_t{0}, trianglesOfFace.size(), [&](std::size_t f) {
      const std::vector<Index>& tris = trianglesOfFace[f];
      if (tris.empty()) return;
      std::vector<Vec2d> uv;
      uv.reserve(tris.size() * bary.size());
      for (const Index t : tris) {
        const auto& d = result.triangleDomain[t].uv;
        for (const auto& b : bary) uv.push_back(b[0] * d[0] + b[1] * d[1] + b[2] * d[2]);
      }
      std::vector<LimitSample> limit(uv.size());
      if (!reference->sampleFace(static_cast<Index>(f), uv, limit)) { bfrFailed = true; return; }
      // Per sample: the distance to the limit point at the same parameter (kInfinity where
      // Bfr is not exact), then, for distance-form bounds, a nearer limit point searched.
      std::vector<double> distance(uv.size(), kInfinity);
      std::vector<NearPointQuery> queries;
      std::vector<std::size_t> queried;
      std::size_t k = 0;
      double localParametric = 0.0;
      for (const Index t : tris) {
        const Triangle& tri = output.triangles[t];
        for (const auto& b : bary) {
          // Bfr approximates a tiny corner region at extraordinary vertices (Gregory patch
          // after 10 levels, error up to ~1e-4 of the diagonal, osd_reference.h): there the
          // limit point comes from the finer mesh (exactLimitPosition), and only a sample
          // that is in its corners too goes without a reference. Check 1's exact Far samples
          // cover that region from the other side.
          Vec3d limitPosition = limit[k].position;
          if (!reference->isBfrExact(static_cast<Index>(f), uv[k].x, uv[k].y) &&
              !reference->exactLimitPosition(static_cast<Index>(f), uv[k], limitPosition)) {
            ++k;
            ++skipped;
            continue;
          }
          const Vec3d onTriangle = b[0] * output.positions[tri[0]] + b[1] * output.positions[tri[1]] +
                                   b[2] * output.positions[tri[2]];
          distance[k] = glm::length(limitPosition - onTriangle);
          localParametric = std::max(localParametric, distance[k]);
          if (distance[k] > result.triangleBound[t] && !result.parametricBounds) {
            queries.push_back({result.triangleDomain[t].uv, uv[k], onTriangle});
            queried.push_back(k);
          }
          ++k;
        }
      }
      if (!queries.empty()) {
        std::vector<NearLimitPoint> found(queries.size());
        if (!reference->searchNearLimitPoints(static_cast<Index>(f), queries, found)) { bfrFailed = true; return; }
        for (std::size_t q = 0; q < queries.size(); ++q) {
          if (found[q].exact) distance[queried[q]] = std::min(distance[queried[q]], found[q].distance);
        }
        searched += queries.size();
      }
      double localMax = 0.0;
      k = 0;
      for (const Index t : tris) {
        double worst = 0.0;
        for (std::size_t i = 0; i < bary.size(); ++i, ++k) {
          if (distance[k] == kInfinity) continue;  // skipped above
          worst = std::max(worst, distance[k]);
          if (distance[k] > result.triangleBound[t]) ++violations;
        }
        localMax = std::max(localMax, worst);
        ratio[t] = result.triangleBound[t] > 0.0 ? worst / result.triangleBound[t] : (worst > 0.0 ? kInfinity : 0.0);
      }
      std::lock_guard lock(maxMutex);
      outputToLimitMax = std::max(outputToLimitMax, localMax);
      outputToLimitParametricMax = std::max(outputToLimitParametricMax, localParametric);
    });
    if (bfrFailed) return InputError{input.sourceName, "", "OpenSubdiv Bfr has no limit surface for a face"};
    report.outputSamplesSkipped = skipped;
    report.outputSamples = output.triangles.size() * bary.size() - skipped;
    report.outputToLimitMax = outputToLimitMax;
    report.outputToLimitParametricMax = outputToLimitParametricMax;
    report.outputSamplesSearched = searched;
    report.boundViolations = violations;
    report.maxCertifiedBound = *std::max_element(result.triangleBound.begin(), result.triangleBound.end());
    report.measuredOverBoundMax = *std::max_element(ratio.begin(), ratio.end());
    std::nth_element(ratio.begin(), ratio.begin() + ratio.size() / 2, ratio.end());
    report.measuredOverBoundMedian = ratio[ratio.size() / 2];
  }

  // Check 3.
  report.topologyProblem = checkManifold(output, input, result, report.boundaryEdges);
  report.eulerInput = eulerCharacteristic(input);
  report.eulerOutput = eulerCharacteristic(output);
  if (report.topologyProblem.empty() && report.eulerInput != report.eulerOutput)
    report.topologyProblem = "Euler characteristic changed from " + std::to_string(report.eulerInput) + " to " +
                             std::to_string(report.eulerOutput);
  report.watertight = report.topologyProblem.empty();

  // Check 4.
  report.balanceProblem = forest.empty() ? checkBalanceFromOutput(output, result.triangleLevel) : checkBalance(forest);
  report.balanced = report.balanceProblem.empty();

  auto fail = [&](std::string s) { report.failures.push_back(std::move(s)); };
  std::ostringstream s;
  if (report.limitToOutputMax > options.eps) {
    s << "limit surface to output: a limit sample is " << report.limitToOutputMax << " from the output (eps " << options.eps << ")";
    fail(s.str());
    s.str("");
  }
  if (report.outputToLimitMax > options.eps) {
    s << "output to limit surface: an output point is " << report.outputToLimitMax << " from the limit surface (eps " << options.eps << ")";
    fail(s.str());
    s.str("");
  }
  if (report.boundViolations > 0) fail(std::to_string(report.boundViolations) + " output samples exceed their triangle's certified bound");
  if (report.maxCertifiedBound > options.eps) fail("a triangle's certified bound exceeds eps");
  if (!report.watertight) fail("topology: " + report.topologyProblem);
  if (!report.balanced) fail("balance: " + report.balanceProblem);
  report.passed = report.failures.empty();
  return report;
}

}  // namespace loopbound::verify
