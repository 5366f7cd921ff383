// Checks shared by test_refine.cpp and test_refine_shared.cpp: each one is computed from the
// output itself or from OpenSubdiv (verify/osd_reference.h), never from the refiner's
// internals, so it can fail independently of the code under test.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cmath>
#include <filesystem>
#include <map>
#include <numeric>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "loopbound/mesh/io.h"
#include "loopbound/mesh/validate.h"
#include "loopbound/refine/adaptive.h"
#include "loopbound/render/closest_point.h"
#include "loopbound/verify/osd_reference.h"

namespace loopbound::refine::testing {

inline TriangleMesh loadMesh(const std::filesystem::path& path) {
  Expected<TriangleMesh> mesh = readMesh(path);
  EXPECT_TRUE(mesh.ok()) << (mesh.ok() ? "" : mesh.error().what());
  if (!mesh) return {};
  const Status valid = validateMesh(*mesh);
  EXPECT_TRUE(valid.ok()) << (valid.ok() ? "" : valid.error().what());
  return std::move(*mesh);
}

inline long eulerCharacteristic(const TriangleMesh& mesh) {
  std::set<std::pair<Index, Index>> edges;
  for (const Triangle& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) edges.insert(std::minmax(t[k], t[(k + 1) % 3]));
  std::set<Index> used;
  for (const Triangle& t : mesh.triangles) used.insert(t.begin(), t.end());
  return static_cast<long>(used.size()) - static_cast<long>(edges.size()) + static_cast<long>(mesh.triangles.size());
}

/// Closed 2-manifold: every directed edge once and its reverse once; every vertex used;
/// no repeated index in a triangle; Euler characteristic as the input's.
inline void expectClosedManifold(const TriangleMesh& input, const TriangleMesh& output) {
  std::map<std::pair<Index, Index>, int> directed;
  std::vector<char> used(output.positions.size(), 0);
  for (const Triangle& t : output.triangles) {
    ASSERT_TRUE(t[0] != t[1] && t[1] != t[2] && t[2] != t[0]);
    for (int k = 0; k < 3; ++k) {
      ASSERT_LT(t[k], output.positions.size());
      used[t[k]] = 1;
      ++directed[{t[k], t[(k + 1) % 3]}];
    }
  }
  std::size_t bad = 0;
  for (const auto& [edge, count] : directed) {
    const auto reverse = directed.find({edge.second, edge.first});
    if (count != 1 || reverse == directed.end() || reverse->second != 1) ++bad;
  }
  EXPECT_EQ(bad, 0u) << "directed edges used other than once each way (cracks, T-junctions or flips)";
  EXPECT_EQ(std::count(used.begin(), used.end(), 0), 0) << "unused output vertices";
  EXPECT_EQ(eulerCharacteristic(output), eulerCharacteristic(input));
}

/// Crack-free output of an open input (issue 5): every directed edge at most once; an edge
/// whose reverse is missing must lie on the input's boundary, i.e. both of its ends have
/// parameters (the triangle's domain) on one side of the input face, and that side is a
/// boundary edge of the input. Every vertex used; Euler characteristic as the input's.
inline void expectCrackFreeOpen(const TriangleMesh& input, const RefineResult& result) {
  const TriangleMesh& output = result.mesh;
  std::set<std::pair<Index, Index>> inputDirected;
  for (const Triangle& t : input.triangles)
    for (int k = 0; k < 3; ++k) inputDirected.insert({t[k], t[(k + 1) % 3]});
  std::map<std::pair<Index, Index>, Index> directed;  // edge -> triangle
  for (Index t = 0; t < output.triangles.size(); ++t)
    for (int k = 0; k < 3; ++k) {
      const bool fresh = directed.emplace(std::make_pair(output.triangles[t][k], output.triangles[t][(k + 1) % 3]), t).second;
      EXPECT_TRUE(fresh) << "a directed edge is used twice";
    }
  std::size_t cracks = 0, boundary = 0;
  for (const auto& [edge, t] : directed) {
    if (directed.count({edge.second, edge.first})) continue;
    const Triangle& tri = output.triangles[t];
    const int k = tri[0] == edge.first ? 0 : tri[1] == edge.first ? 1 : 2;
    const TriangleDomain& d = result.triangleDomain[t];
    const Vec2d p = d.uv[k], q = d.uv[(k + 1) % 3];
    const Triangle& face = input.triangles[d.face];
    bool onBoundary = false;
    // Side 0: v = 0; side 1: u + v = 1; side 2: u = 0 (dyadic parameters: exact).
    const bool onSide[3] = {p.y == 0.0 && q.y == 0.0, p.x + p.y == 1.0 && q.x + q.y == 1.0, p.x == 0.0 && q.x == 0.0};
    for (int side = 0; side < 3; ++side)
      if (onSide[side] && !inputDirected.count({face[(side + 1) % 3], face[side]})) onBoundary = true;
    if (onBoundary) ++boundary; else ++cracks;
  }
  EXPECT_EQ(cracks, 0u) << "edges without a reverse away from the input's boundary (cracks or T-junctions)";
  EXPECT_GT(boundary, 0u) << "an open input must give an open output";
  std::vector<char> used(output.positions.size(), 0);
  for (const Triangle& t : output.triangles)
    for (Index v : t) used[v] = 1;
  EXPECT_EQ(std::count(used.begin(), used.end(), 0), 0) << "unused output vertices";
  EXPECT_EQ(eulerCharacteristic(output), eulerCharacteristic(input));
}

inline bool hasBoundary(const TriangleMesh& mesh) {
  std::set<std::pair<Index, Index>> directed;
  for (const Triangle& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) directed.insert({t[k], t[(k + 1) % 3]});
  for (const auto& [a, b] : directed)
    if (!directed.count({b, a})) return true;
  return false;
}

/// Crack-free output, closed or open as the input.
inline void expectCrackFreeClosedOrOpen(const TriangleMesh& input, const RefineResult& result) {
  if (hasBoundary(input)) {
    expectCrackFreeOpen(input, result);
  } else {
    expectClosedManifold(input, result.mesh);
  }
}

/// No two output vertices at (nearly) the same position: a vertex computed twice would show
/// up here (distinct dyadic points of level <= 24 are far further apart than the tolerance).
inline void expectDistinctVertices(const std::vector<Vec3d>& positions, double tolerance) {
  std::vector<Index> order(positions.size());
  for (Index i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](Index a, Index b) { return positions[a].x < positions[b].x; });
  std::size_t duplicates = 0;
  for (std::size_t i = 0; i < order.size(); ++i) {
    for (std::size_t j = i + 1; j < order.size() && positions[order[j]].x - positions[order[i]].x <= tolerance; ++j) {
      if (glm::length(positions[order[j]] - positions[order[i]]) <= tolerance) ++duplicates;
    }
  }
  EXPECT_EQ(duplicates, 0u) << "output vertices at the same position";
}

/// Balance and link consistency of the forest (paper Fig. 5): for every leaf and side, the
/// linked node is at the same level or one coarser; if it is split, its children j, j+1 are
/// leaves and link back; roots are the input faces.
inline void expectBalanced(const std::vector<NodeInfo>& forest) {
  std::size_t violations = 0;
  for (Index n = 0; n < forest.size(); ++n) {
    const NodeInfo& node = forest[n];
    if (node.firstChild != kInvalidIndex) continue;
    for (int k = 0; k < 3; ++k) {
      if (node.linkNode[k] == kInvalidIndex) {
        // On the mesh boundary: side k must lie on side k of every ancestor up to the root
        // (only children k and k + 1 touch their parent's side k).
        for (Index a = n; forest[a].parent != kInvalidIndex; a = forest[a].parent) {
          const Index c = a - forest[forest[a].parent].firstChild;
          if (c != static_cast<Index>(k) && c != static_cast<Index>((k + 1) % 3)) ++violations;
        }
        continue;
      }
      const NodeInfo& across = forest[node.linkNode[k]];
      const int diff = node.level - across.level;
      if (diff < 0 || diff > 1) {
        ++violations;
        continue;
      }
      if (across.firstChild != kInvalidIndex) {
        if (diff != 0) {
          ++violations;
          continue;
        }
        const int j = node.linkSide[k];
        for (int c : {j, (j + 1) % 3}) {
          const NodeInfo& child = forest[across.firstChild + static_cast<Index>(c)];
          if (child.firstChild != kInvalidIndex) ++violations;             // two levels finer
          if (forest[child.linkNode[j]].level != node.level) ++violations;  // links back to us
        }
      } else if (diff == 0) {
        // Same-level leaf neighbours link to each other.
        if (across.linkNode[node.linkSide[k]] != n) ++violations;
      }
    }
  }
  EXPECT_EQ(violations, 0u) << "unbalanced or inconsistent links";
}

/// The guarantee, sampled exactly: for every output triangle, the exact limit points
/// (OpenSubdiv Far limit positions of uniform level S vertices) at a barycentric grid of
/// the triangle's parameter domain are within the triangle's certified bound of the
/// corresponding points of the triangle; the triangle's vertices are the exact limit
/// points of their dyadic parameters (to 1e-11 of the diagonal). S = deepest level + 3, so
/// every triangle (vertices at level <= deepest + 1) gets a grid of 4 intervals per side.
/// Unless the bounds are parametric (RefineOptions::parametricBounds), a sample farther
/// than the bound from its partner passes if both directions hold there as distances: the
/// limit point is within the bound of the triangle (exact point-triangle distance), and a
/// limit point within the bound of the triangle's point is found (Bfr search in the
/// triangle's domain, verify::OsdReference::searchNearLimitPoints).
/// Returns the largest measured / bound ratio (at equal parameters, or the distances).
inline double expectWithinBoundsAgainstOsd(const TriangleMesh& input, const RefineResult& result,
                                           int extraLevels = 2) {
  // Keep the dense reference affordable (a few million samples).
  while (extraLevels > 1 &&
         input.triangles.size() * verify::dyadicGridSize(result.maxLevel + 1 + extraLevels) > 3'000'000) {
    --extraLevels;
  }
  Expected<verify::OsdReference> reference = verify::OsdReference::build(input);
  EXPECT_TRUE(reference.ok());
  if (!reference) return 0.0;
  const int vertexLevel = result.maxLevel + 1;
  const int S = vertexLevel + extraLevels;
  verify::OsdUniformOptions uniformOptions;
  uniformOptions.levels = S;
  uniformOptions.limit = true;
  uniformOptions.dyadicGrid = true;
  const verify::OsdUniformResult dense = reference->refineUniform(uniformOptions);
  const long N = 1L << S;
  const std::size_t gridSize = verify::dyadicGridSize(S);
  auto gridIndex = [&](long i, long j) {  // rows j' < j hold N + 1 - j' points
    return static_cast<std::size_t>(j * (N + 1) - j * (j - 1) / 2 + i);
  };
  // Far's vertex limit, or where it is not the limit surface (a dart, or a semi-sharp
  // feature not decayed by level S: OsdUniformResult::limitExact) the exact limit at the
  // dyadic point (exactLimitPosition: Bfr, which decays them all); a point known neither way
  // fails the test.
  auto limitAt = [&](Index face, long i, long j, Index osdVertex) {
    if (dense.limitExact[osdVertex]) return dense.limitPositions[osdVertex];
    Vec3d position(0.0);
    const Vec2d uv(static_cast<double>(i) / static_cast<double>(N), static_cast<double>(j) / static_cast<double>(N));
    EXPECT_TRUE(reference->exactLimitPosition(face, uv, position))
        << "no exact limit at face " << face << " (" << uv.x << ", " << uv.y << ")";
    return position;
  };
  const double diag = boundingBoxDiagonal(input.positions);
  double worstRatio = 0.0, worstVertex = 0.0;
  std::size_t violations = 0, searched = 0;
  // Samples beyond their bound at equal parameters, per face: searched below.
  struct Beyond {
    std::size_t triangle;
    verify::NearPointQuery query;
  };
  std::vector<std::vector<Beyond>> beyond(input.triangles.size());
  for (std::size_t t = 0; t < result.mesh.triangles.size(); ++t) {
    const TriangleDomain& d = result.triangleDomain[t];
    std::array<std::array<long, 2>, 3> ij;
    for (int k = 0; k < 3; ++k) {
      const double u = d.uv[k].x * static_cast<double>(N), v = d.uv[k].y * static_cast<double>(N);
      ij[k] = {std::lround(u), std::lround(v)};
      EXPECT_EQ(static_cast<double>(ij[k][0]), u);
      EXPECT_EQ(static_cast<double>(ij[k][1]), v);
    }
    // Samples: a barycentric grid of M intervals per side, M the largest power of two
    // (at most 16) for which every grid point is a dyadic point of level S.
    long g = N;
    for (int k = 0; k < 3; ++k) g = std::gcd(g, std::gcd(ij[k][0], ij[k][1]));
    const long M = std::min(g, 16L);
    const Triangle& tri = result.mesh.triangles[t];
    for (int k = 0; k < 3; ++k) {
      const Index osdVertex = dense.dyadicGridVertices[d.face * gridSize + gridIndex(ij[k][0], ij[k][1])];
      worstVertex = std::max(worstVertex, glm::length(limitAt(d.face, ij[k][0], ij[k][1], osdVertex) - result.mesh.positions[tri[k]]));
    }
    double worst = 0.0;
    for (long b = 0; b <= M; ++b) {
      for (long c = 0; b + c <= M; ++c) {
        const long a = M - b - c;
        const long i = (a * ij[0][0] + b * ij[1][0] + c * ij[2][0]) / M;
        const long j = (a * ij[0][1] + b * ij[1][1] + c * ij[2][1]) / M;
        const Index osdVertex = dense.dyadicGridVertices[d.face * gridSize + gridIndex(i, j)];
        const Vec3d onTriangle = (double(a) * result.mesh.positions[tri[0]] + double(b) * result.mesh.positions[tri[1]] +
                                  double(c) * result.mesh.positions[tri[2]]) / static_cast<double>(M);
        const Vec3d limit = limitAt(d.face, i, j, osdVertex);
        double distance = glm::length(limit - onTriangle);
        if (distance > result.triangleBound[t] && !result.parametricBounds) {
          // Limit -> triangle as a distance; triangle -> limit searched below.
          const Vec3d& p0 = result.mesh.positions[tri[0]];
          const Vec3d& p1 = result.mesh.positions[tri[1]];
          const Vec3d& p2 = result.mesh.positions[tri[2]];
          distance = glm::length(limit - render::closestPointOnTriangle(limit, p0, p1, p2));
          const Vec2d uv(static_cast<double>(i) / static_cast<double>(N), static_cast<double>(j) / static_cast<double>(N));
          beyond[d.face].push_back({t, {d.uv, uv, onTriangle}});
        }
        worst = std::max(worst, distance);
      }
    }
    if (worst > result.triangleBound[t]) ++violations;
    if (result.triangleBound[t] > 0) worstRatio = std::max(worstRatio, worst / result.triangleBound[t]);
  }
  for (std::size_t f = 0; f < beyond.size(); ++f) {
    if (beyond[f].empty()) continue;
    std::vector<verify::NearPointQuery> queries;
    for (const Beyond& b : beyond[f]) queries.push_back(b.query);
    std::vector<verify::NearLimitPoint> found(queries.size());
    EXPECT_TRUE(reference->searchNearLimitPoints(static_cast<Index>(f), queries, found));
    for (std::size_t q = 0; q < queries.size(); ++q) {
      const double bound = result.triangleBound[beyond[f][q].triangle];
      // Bfr is exact outside tiny corner regions (osd_reference.h); a search ending in one
      // proves nothing, so it counts as not found.
      const double distance = found[q].exact ? found[q].distance : kInfinity;
      if (distance > bound) ++violations;
      if (bound > 0) worstRatio = std::max(worstRatio, distance / bound);
      ++searched;
    }
  }
  EXPECT_EQ(violations, 0u) << "sampled distance above the certified bound";
  EXPECT_LE(worstVertex, 1e-11 * diag) << "output vertices are not the exact limit points";
  std::printf("  %zu triangles (%zu distance form), max level %d, samples at level %d (%zu searched): max measured/bound "
              "%.4f, vertex error %.2e diag\n",
              result.mesh.triangles.size(), result.distanceFormTriangles, result.maxLevel, S, searched, worstRatio,
              worstVertex / diag);
  return worstRatio;
}

/// Everything that must hold for any successful refinement.
inline void expectValidRefinement(const TriangleMesh& input, const RefineResult& result,
                                  const std::vector<NodeInfo>& forest, double eps) {
  EXPECT_TRUE(result.met) << result.reason;
  ASSERT_EQ(result.triangleBound.size(), result.mesh.triangles.size());
  ASSERT_EQ(result.triangleLevel.size(), result.mesh.triangles.size());
  ASSERT_EQ(result.triangleDomain.size(), result.mesh.triangles.size());
  double maxBound = 0.0;
  for (double b : result.triangleBound) {
    EXPECT_LE(b, eps);
    maxBound = std::max(maxBound, b);
  }
  EXPECT_EQ(maxBound, result.maxBound);
  expectCrackFreeClosedOrOpen(input, result);
  expectDistinctVertices(result.mesh.positions, 1e-9 * boundingBoxDiagonal(input.positions));
  expectBalanced(forest);
}

}  // namespace loopbound::refine::testing
