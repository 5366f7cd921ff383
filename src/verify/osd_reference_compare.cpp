// Regression comparison of our uniform refinement with OpenSubdiv Far (issue 2), with the
// vertex correspondence derived from both refinement hierarchies.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <string>
#include <unordered_map>
#include <unordered_set>

#include "loopbound/subdiv/uniform.h"
#include "loopbound/verify/osd_reference.h"

namespace loopbound::verify {
namespace {

std::uint64_t undirectedKey(Index a, Index b) {
  const Index lo = std::min(a, b), hi = std::max(a, b);
  return (static_cast<std::uint64_t>(lo) << 32) | hi;
}

/// A triangle as a key independent of its starting corner (rotated to its smallest index
/// first), so orientation still matters.
std::array<Index, 3> canonicalTriangle(Index a, Index b, Index c) {
  if (b < a && b < c) return {b, c, a};
  if (c < a && c < b) return {c, a, b};
  return {a, b, c};
}

struct TriangleHash {
  std::size_t operator()(const std::array<Index, 3>& t) const {
    std::uint64_t h = t[0];
    h = h * 0x9E3779B97F4A7C15ull ^ t[1];
    h = h * 0x9E3779B97F4A7C15ull ^ t[2];
    return static_cast<std::size_t>(h ^ (h >> 29));
  }
};

double maxDistance(const std::vector<Vec3d>& ours, const std::vector<Vec3d>& theirs, const std::vector<Index>& map) {
  // Per vertex: `ours` may hold more (a mesh's split normals after its per-vertex ones).
  double worst = 0.0;
  for (std::size_t v = 0; v < map.size(); ++v) {
    const double d = glm::length(ours[v] - theirs[map[v]]);
    worst = std::isnan(d) ? INFINITY : std::max(worst, d);  // a NaN must not pass a comparison
    if (std::isinf(worst)) break;
  }
  return worst;
}

/// Mean length of the edges at each vertex (each half-edge counted at its origin).
std::vector<double> meanEdgeLength(const TriangleMesh& mesh) {
  std::vector<double> sum(mesh.positions.size(), 0.0);
  std::vector<int> count(mesh.positions.size(), 0);
  for (const Triangle& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) {
      sum[t[k]] += glm::length(mesh.positions[t[(k + 1) % 3]] - mesh.positions[t[k]]);
      ++count[t[k]];
    }
  for (std::size_t v = 0; v < sum.size(); ++v)
    if (count[v] > 0) sum[v] /= count[v];
  return sum;
}

}  // namespace

Expected<std::vector<UniformLevelComparison>> compareUniformWithOsd(const TriangleMesh& mesh, int maxLevel) {
  LOOPBOUND_CHECK(maxLevel >= 1 && maxLevel <= kBfrMaxApproxLevel);
  Expected<OsdReference> reference = OsdReference::build(mesh);
  if (!reference) return reference.error();

  std::vector<UniformLevelComparison> results;
  // Our level l-1 (refined positions, subdivideOnce numbering). Level 1 refines `mesh` itself;
  // from then on `current` is the previous step's child, which carries the decayed tags.
  TriangleMesh current;
  std::vector<Index> map(mesh.positions.size());  // ours -> Far, level l-1
  std::iota(map.begin(), map.end(), Index{0});
  for (int level = 1; level <= maxLevel; ++level) {
    subdiv::StepOptions stepOptions;
    stepOptions.allowBoundary = true;  // Far's default boundary rules are ours
    Expected<subdiv::RefinementStep> step = subdiv::subdivideOnce(level == 1 ? mesh : current, stepOptions);
    if (!step) return step.error();
    subdiv::UniformOptions limitOptions;
    limitOptions.levels = level;
    limitOptions.projectToLimit = true;
    limitOptions.computeNormals = true;
    limitOptions.allowBoundary = true;
    Expected<TriangleMesh> ourLimit = subdiv::refineUniform(mesh, limitOptions);
    if (!ourLimit) return ourLimit.error();
    // Without normals refineUniform takes another path to the limit (from the level before).
    limitOptions.computeNormals = false;
    Expected<TriangleMesh> ourLimitOnly = subdiv::refineUniform(mesh, limitOptions);
    if (!ourLimitOnly) return ourLimitOnly.error();

    OsdUniformOptions osdOptions;
    osdOptions.levels = level;
    osdOptions.limit = true;
    osdOptions.limitNormals = true;
    const OsdUniformResult far = reference->refineUniform(osdOptions);
    const OsdLevel& farLevel = far.levels[level];

    UniformLevelComparison result;
    result.level = level;
    result.vertices = step->child.positions.size();
    result.triangles = step->child.triangles.size();

    // Correspondence for this level.
    std::unordered_map<std::uint64_t, Index> farEdge;
    farEdge.reserve(farLevel.edgeVertices.size());
    for (Index e = 0; e < farLevel.edgeVertices.size(); ++e)
      farEdge.emplace(undirectedKey(farLevel.edgeVertices[e][0], farLevel.edgeVertices[e][1]), e);
    std::vector<Index> childMap(step->child.positions.size(), kInvalidIndex);
    for (Index v = 0; v < step->parentVertices; ++v) childMap[v] = farLevel.vertexChildVertex[map[v]];
    for (Index e = 0; e < step->edgeVertices.size(); ++e) {
      const auto [a, b] = step->edgeVertices[e];
      const auto it = farEdge.find(undirectedKey(map[a], map[b]));
      if (it == farEdge.end()) {
        result.topologyProblem = "our edge " + std::to_string(e) + " has no Far counterpart";
        break;
      }
      childMap[step->parentVertices + e] = farLevel.edgeChildVertex[it->second];
    }
    const std::size_t farVertices = farLevel.mesh.positions.size();
    if (result.topologyProblem.empty() && farVertices != childMap.size())
      result.topologyProblem = "vertex counts differ: ours " + std::to_string(childMap.size()) + ", Far " +
                               std::to_string(farVertices);
    if (result.topologyProblem.empty()) {
      std::vector<char> hit(farVertices, 0);
      for (Index v : childMap)
        if (v >= farVertices || hit[v]++) {
          result.topologyProblem = "the vertex correspondence is not a bijection";
          break;
        }
    }
    if (result.topologyProblem.empty()) {
      std::unordered_set<std::array<Index, 3>, TriangleHash> farTriangles;
      farTriangles.reserve(farLevel.mesh.triangles.size());
      for (const Triangle& t : farLevel.mesh.triangles) farTriangles.insert(canonicalTriangle(t[0], t[1], t[2]));
      if (farTriangles.size() != step->child.triangles.size())
        result.topologyProblem = "triangle counts differ";
      for (std::size_t f = 0; f < step->child.triangles.size() && result.topologyProblem.empty(); ++f) {
        const Triangle& t = step->child.triangles[f];
        if (!farTriangles.count(canonicalTriangle(childMap[t[0]], childMap[t[1]], childMap[t[2]])))
          result.topologyProblem = "our triangle " + std::to_string(f) + " is not a Far triangle (same orientation)";
      }
    }
    if (result.topologyProblem.empty()) {
      result.maxRefinedError = maxDistance(step->child.positions, farLevel.mesh.positions, childMap);
      result.maxLimitError = std::max(maxDistance(ourLimit->positions, far.limitPositions, childMap),
                                      maxDistance(ourLimitOnly->positions, far.limitPositions, childMap));
      if (ourLimitOnly->triangles != step->child.triangles)
        result.topologyProblem = "refineUniform numbers triangles unlike subdivideOnce";
      result.maxNormalError = maxDistance(ourLimit->normals, far.limitNormals, childMap);
      const std::vector<double> scale = meanEdgeLength(farLevel.mesh);
      for (std::size_t v = 0; v < childMap.size(); ++v) {
        const double d = glm::length(ourLimit->normals[v] - far.limitNormals[childMap[v]]) * scale[childMap[v]];
        result.maxScaledNormalError = std::isnan(d) ? INFINITY : std::max(result.maxScaledNormalError, d);
      }
    } else {
      result.maxRefinedError = result.maxLimitError = result.maxNormalError = result.maxScaledNormalError = INFINITY;
    }
    results.push_back(result);
    if (!result.topologyProblem.empty()) break;
    current = std::move(step->child);
    map = std::move(childMap);
  }
  return results;
}

}  // namespace loopbound::verify
