// The check of tests/test_composite_bounds.cpp and test_composite_bounds_shared.cpp: every
// composite form (refine/composite_bounds.h) on its own against OpenSubdiv, on the patches of
// a family of closed meshes. See test_composite_bounds.cpp for what is checked and how.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <array>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include "bounds_test_util.h"
#include "loopbound/bounds/estimator.h"
#include "loopbound/bounds/patch.h"
#include "loopbound/bounds/tables.h"
#include "loopbound/core/certified.h"
#include "loopbound/mesh/topology.h"
#include "loopbound/render/closest_point.h"
#include "loopbound/verify/osd_reference.h"
#include "refine/composite_bounds.h"

namespace loopbound::refine::detail::testing_composite {

using bounds::kRegularControlPoints;
using bounds::kRegularValence;
using bounds::PatchStencils;

/// The refiner's round-off slack relative to the largest absolute coordinate
/// (kRoundoffSlackRelative, refine/adaptive.cpp): part of every bound it certifies.
constexpr double kSlackRelative = 1e-9;
/// Limit samples per patch: the dyadic grid of 32 intervals of its parameter triangle
/// (every check point below lies on it). Check points: a barycentric grid of 16 intervals
/// per side of a whole patch, 8 of a piece (its sides are halves of the patch's, or 1).
constexpr int kSampleIntervals = 32;


/// A patch: its canonical net, valence and the face parameters of its canonical corners.
struct Patch {
  int valence = kRegularValence;
  std::vector<Vec3d> net;
  std::array<Vec2d, 3> domain{};
  Index face = 0;
};

/// One certified claim to check: over the region with corners `param` (patch parameters),
/// the output triangle with corners `output`, and its bound.
struct Claim {
  std::string form;
  int intervals = 16;  ///< check points per side
  std::array<Vec2d, 3> param{};
  std::array<Vec3d, 3> output{};
  PatchBound bound;
  bool distance = false;
};

struct FormStats {
  long regions = 0, points = 0, searched = 0, violations = 0;
  double worstRatio = 0.0;
};

inline const bounds::ValenceTable& tableFor(int valence) {
  const bounds::ValenceTable* table = bounds::findValenceTable(bounds::Parametrization::Exact, valence);
  EXPECT_NE(table, nullptr) << valence;
  return *table;
}

inline PatchBound boundWithSlack(int valence, const Vec3d* net, double slack) {
  PatchBound b = bounds::boundPatch(tableFor(valence), net, bounds::Estimator::Signed);
  b.norm = addUp(b.norm, slack);
  return b;
}

/// The data the refiner computes for a patch (Run::lookaheadBound, Run::gridData), with
/// patches in canonical order (rotation 0: triangle child k is canonical child k).
struct PatchData {
  std::array<Vec3d, 6> position{};  ///< limit points of the six vertex codes
  std::array<PatchBound, 4> childBound;
  std::array<std::array<PatchBound, 4>, 4> grandBound;
  std::array<Vec3d, 15> gridPosition{};
  std::vector<Vec3d> childNets;  ///< canonical order, `stride` apart
  std::size_t stride = 0;
};

inline int childValence(int valence, int c) { return c == 0 ? valence : kRegularValence; }

/// Children's nets and bounds (canonical order at `out`) and the side midpoints.
inline void childrenOf(int valence, const Vec3d* net, double slack, Vec3d* out, std::size_t stride,
                std::array<PatchBound, 4>& bound, std::array<Vec3d, 3>& mid) {
  PatchStencils::forValence(valence).childNets(net, out, stride);
  for (int c = 0; c < 4; ++c) bound[c] = boundWithSlack(childValence(valence, c), out + c * stride, slack);
  // The midpoint of side k is corner (k + 1) % 3 of child k (Run::midpointsFromChildren).
  for (int k = 0; k < 3; ++k)
    mid[k] = PatchStencils::forValence(childValence(valence, k)).cornerLimit((k + 1) % 3, out + k * stride);
}

inline PatchData patchData(const Patch& patch, double slack) {
  PatchData d;
  d.stride = static_cast<std::size_t>(std::max(patch.valence + 6, kRegularControlPoints));
  d.childNets.resize(4 * d.stride);
  const PatchStencils& stencils = PatchStencils::forValence(patch.valence);
  std::array<Vec3d, 3> mid;
  childrenOf(patch.valence, patch.net.data(), slack, d.childNets.data(), d.stride, d.childBound, mid);
  for (int j = 0; j < 3; ++j) d.position[j] = stencils.cornerLimit(j, patch.net.data());
  for (int k = 0; k < 3; ++k) d.position[3 + k] = mid[k];
  d.gridPosition[gridVertex(0, 0)] = d.position[0];
  d.gridPosition[gridVertex(4, 0)] = d.position[1];
  d.gridPosition[gridVertex(0, 4)] = d.position[2];
  d.gridPosition[gridVertex(2, 0)] = mid[0];
  d.gridPosition[gridVertex(2, 2)] = mid[1];
  d.gridPosition[gridVertex(0, 2)] = mid[2];
  std::vector<Vec3d> grandchildren(4 * d.stride);
  for (int k = 0; k < 4; ++k) {
    std::array<Vec3d, 3> childMid;
    childrenOf(childValence(patch.valence, k), d.childNets.data() + k * d.stride, slack, grandchildren.data(),
               d.stride, d.grandBound[k], childMid);
    for (int side = 0; side < 3; ++side) d.gridPosition[kGrid.childMid[k][side]] = childMid[side];
  }
  return d;
}

inline std::array<Vec2d, 3> paramsOf(const Piece& q) { return {pieceParam(q[0]), pieceParam(q[1]), pieceParam(q[2])}; }
inline std::array<Vec3d, 3> outputOf(const Piece& q, const std::array<Vec3d, 6>& position) {
  return {position[q[0]], position[q[1]], position[q[2]]};
}

/// The piece lists boundPieces makes: one finer side k (two pieces), two finer sides (the
/// corner cut and either diagonal of the quad, three pieces).
inline std::vector<std::vector<Piece>> pieceLists() {
  std::vector<std::vector<Piece>> lists;
  for (int k = 0; k < 3; ++k) {
    const auto pieces = piecesOneFinerSide(k);
    lists.emplace_back(pieces.begin(), pieces.end());
  }
  for (int plain = 0; plain < 3; ++plain)
    for (int diagonal : {0, 1}) {
      const auto pieces = piecesTwoFinerSides(plain, diagonal);
      lists.emplace_back(pieces.begin(), pieces.end());
    }
  return lists;
}

/// Every claim the composite bounds make for one patch.
inline std::vector<Claim> claimsOf(const PatchData& d, double slack) {
  std::vector<Claim> claims;
  const std::array<Vec2d, 3> whole = paramsOf(kWholePiece);
  const std::array<Vec3d, 3> tri = outputOf(kWholePiece, d.position);
  claims.push_back(
      {"whole, parametric", 16, whole, tri, boundFromChildren(d.childBound, d.position, kWholePiece, slack)});
  claims.push_back({"whole, slid midpoints", 16, whole, tri,
                    boundFromChildren(d.childBound, d.position, kWholePiece, slack, /*slideMidpoints=*/true), true});
  claims.push_back(
      {"whole, grandchild grid", 16, whole, tri, gridDistanceBound(d.grandBound, d.gridPosition, slack), true});
  // The norm form from the children's norms and the midpoints' offsets (the tiled
  // refiner's whole input faces), a ball: every component within the norm.
  std::array<double, 4> childNorm{};
  for (int c = 0; c < 4; ++c) childNorm[c] = d.childBound[c].norm;
  std::array<Vec3d, 3> midpointOffset{};
  for (int k = 0; k < 3; ++k) midpointOffset[k] = d.position[3 + k] - 0.5 * (d.position[k] + d.position[(k + 1) % 3]);
  auto normBall = [&](const Piece& q) {
    PatchBound b;
    b.norm = pieceNormFromChildren(childNorm, midpointOffset, q, slack);
    for (Interval& c : b.component) c = Interval(-b.norm, b.norm);
    return b;
  };
  claims.push_back({"whole, norm form", 16, whole, tri, normBall(kWholePiece)});
  std::array<PatchBound, 16> cellBound;
  for (int c = 0; c < 16; ++c) cellBound[c] = d.grandBound[c / 4][c % 4];
  for (const std::vector<Piece>& list : pieceLists()) {
    std::array<Piece, 4> pieces{};
    std::copy(list.begin(), list.end(), pieces.begin());
    const int count = static_cast<int>(list.size());
    for (const Piece& q : list) {
      claims.push_back({"pieces, parametric", 8, paramsOf(q), outputOf(q, d.position),
                        boundFromChildren(d.childBound, d.position, q, slack)});
      claims.push_back({"pieces, norm form", 8, paramsOf(q), outputOf(q, d.position), normBall(q)});
    }
    for (int level : {1, 2}) {
      const PieceComplex* complex = pieceComplexFor(pieces, count, level);
      EXPECT_NE(complex, nullptr);
      if (complex == nullptr) continue;
      std::array<PatchBound, 4> out;
      if (level == 1)
        pieceDistanceBounds(*complex, pieces, count, d.childBound, d.position, d.position, slack, out);
      else
        pieceDistanceBounds(*complex, pieces, count, cellBound, d.gridPosition, d.position, slack, out);
      for (int i = 0; i < count; ++i)
        claims.push_back({level == 1 ? "pieces, distance from children" : "pieces, distance from grandchildren", 8,
                          paramsOf(pieces[i]), outputOf(pieces[i], d.position), out[i], true});
    }
  }
  return claims;
}

/// Face parameters of patch parameters w (the patch's affine domain in its face).
inline Vec2d faceParams(const Patch& patch, const Vec2d& w) {
  return patch.domain[0] + w.x * (patch.domain[1] - patch.domain[0]) + w.y * (patch.domain[2] - patch.domain[0]);
}

/// Checks one patch's claims at the check points; adds to `stats`.
inline void checkPatch(const verify::OsdReference& reference, const Patch& patch, double slack,
                       std::map<std::string, FormStats>& stats) {
  const PatchData data = patchData(patch, slack);
  constexpr int n = kSampleIntervals;
  // Limit samples on the patch's grid, (i, j) at index j (n + 1) + i (unused for i + j > n).
  std::vector<Vec2d> gridUV(static_cast<std::size_t>((n + 1) * (n + 1)), faceParams(patch, Vec2d(0.0)));
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i + j <= n; ++i)
      gridUV[static_cast<std::size_t>(j * (n + 1) + i)] = faceParams(patch, Vec2d(double(i) / n, double(j) / n));
  std::vector<verify::LimitSample> limit(gridUV.size());
  const bool sampled = reference.sampleFace(patch.face, gridUV, limit);
  EXPECT_TRUE(sampled) << "face " << patch.face << ": no Bfr limit surface";
  if (!sampled) return;
  for (const Claim& claim : claimsOf(data, slack)) {
    FormStats& s = stats[claim.form];
    ++s.regions;
    const std::array<Vec2d, 3> domain{faceParams(patch, claim.param[0]), faceParams(patch, claim.param[1]),
                                      faceParams(patch, claim.param[2])};
    std::vector<verify::NearPointQuery> queries;
    double worst = 0.0;
    const int m = claim.intervals;
    for (int b = 0; b <= m; ++b)
      for (int c = 0; b + c <= m; ++c) {
        const int a = m - b - c;
        const double la = double(a) / m, lb = double(b) / m, lc = double(c) / m;
        const Vec2d uv = la * domain[0] + lb * domain[1] + lc * domain[2];
        // The check point on the sample grid (exact: dyadic parameters).
        const Vec2d w = (la * claim.param[0] + lb * claim.param[1] + lc * claim.param[2]) * double(n);
        const int i = static_cast<int>(std::lround(w.x)), j = static_cast<int>(std::lround(w.y));
        EXPECT_EQ(double(i), w.x);
        EXPECT_EQ(double(j), w.y);
        const Vec3d x = limit[static_cast<std::size_t>(j * (n + 1) + i)].position;
        const Vec3d onTriangle = la * claim.output[0] + lb * claim.output[1] + lc * claim.output[2];
        const Vec3d error = x - onTriangle;
        double measured = glm::length(error);
        ++s.points;
        if (!claim.distance) {
          bool inside = measured <= claim.bound.norm;
          for (int k = 0; k < 3; ++k)
            inside = inside && claim.bound.component[k].lo <= error[k] && error[k] <= claim.bound.component[k].hi;
          if (!inside) ++s.violations;
        } else {
          // Limit -> triangle: the exact distance. Triangle -> limit: the limit point at equal
          // parameters, else one searched for below.
          const double beyond = measured;
          measured = glm::length(x - render::closestPointOnTriangle(x, claim.output[0], claim.output[1],
                                                                     claim.output[2]));
          if (measured > claim.bound.norm) ++s.violations;
          if (beyond > claim.bound.norm) queries.push_back({domain, uv, onTriangle});
        }
        worst = std::max(worst, measured);
      }
    if (!queries.empty()) {
      std::vector<verify::NearLimitPoint> found(queries.size());
      EXPECT_TRUE(reference.searchNearLimitPoints(patch.face, queries, found));
      for (const verify::NearLimitPoint& f : found) {
        // A search ending where Bfr approximates proves nothing: not found.
        const double distance = f.exact ? f.distance : kInfinity;
        if (distance > claim.bound.norm) ++s.violations;
        worst = std::max(worst, distance);
        ++s.searched;
      }
    }
    if (claim.bound.norm > 0.0) s.worstRatio = std::max(s.worstRatio, worst / claim.bound.norm);
  }
}

/// Every patch of every `faceStride`-th face of `base` at levels 1..maxLevel (canonical nets
/// and face domains, as in tests/bounds_soundness_harness.h).
inline std::vector<Patch> patchesOf(const TriangleMesh& base, int maxLevel, int faceStride) {
  std::vector<Patch> out;
  const testing::FarLevels levels = testing::refineWithFar(base, 1);
  const TriangleMesh& mesh1 = levels.meshes[1];
  Expected<MeshTopology> topology = MeshTopology::build(mesh1);
  EXPECT_TRUE(topology.ok());
  if (!topology) return out;
  const OpenSubdiv::Far::TopologyLevel& level0 = levels.refiner->GetLevel(0);
  for (int f = 0; f < static_cast<int>(base.triangles.size()); f += faceStride) {
    const auto fv = level0.GetFaceVertices(f);
    const std::array<Vec2d, 3> corner{Vec2d(0.0, 0.0), Vec2d(1.0, 0.0), Vec2d(0.0, 1.0)};
    std::map<Index, Vec2d> coords;
    for (int k = 0; k < 3; ++k) {
      coords[static_cast<Index>(level0.GetVertexChildVertex(fv[k]))] = corner[k];
      const int e = level0.FindEdge(fv[k], fv[(k + 1) % 3]);
      coords[static_cast<Index>(level0.GetEdgeChildVertex(e))] = 0.5 * (corner[k] + corner[(k + 1) % 3]);
    }
    const auto kids = level0.GetFaceChildFaces(f);
    for (int k = 0; k < kids.size(); ++k) {
      bounds::PatchIndices idx;
      const bounds::PatchStatus status = bounds::extractPatch(*topology, static_cast<Index>(kids[k]), idx);
      EXPECT_EQ(status, bounds::PatchStatus::Ok);
      if (status != bounds::PatchStatus::Ok) continue;
      Patch p;
      p.valence = idx.valence;
      p.face = static_cast<Index>(f);
      const Triangle& t = mesh1.triangles[kids[k]];
      for (int j = 0; j < 3; ++j) p.domain[j] = coords.at(t[(idx.rotation + j) % 3]);
      for (int i = 0; i < idx.numControlPoints(); ++i) p.net.push_back(mesh1.positions[idx.vertices[i]]);
      // Depth first to maxLevel (children: the canonical convention of bounds/patch.h).
      std::vector<std::pair<Patch, int>> work{{p, 1}};
      while (!work.empty()) {
        auto [patch, level] = work.back();
        work.pop_back();
        out.push_back(patch);
        if (level >= maxLevel) continue;
        const std::array<Vec2d, 3>& d = patch.domain;
        const Vec2d m01 = 0.5 * (d[0] + d[1]), m12 = 0.5 * (d[1] + d[2]), m20 = 0.5 * (d[2] + d[0]);
        const std::array<std::array<Vec2d, 3>, 4> kidDomain{
            {{d[0], m01, m20}, {m01, d[1], m12}, {m20, m12, d[2]}, {m12, m20, m01}}};
        std::vector<Vec3d> child(std::max<std::size_t>(patch.net.size(), kRegularControlPoints));
        for (int c = 0; c < 4; ++c) {
          PatchStencils::forValence(patch.valence).childNet(c, patch.net.data(), child.data());
          Patch kid;
          kid.valence = childValence(patch.valence, c);
          kid.face = patch.face;
          kid.domain = kidDomain[c];
          kid.net.assign(child.begin(), child.begin() + kid.valence + 6);
          work.push_back({kid, level + 1});
        }
      }
    }
  }
  return out;
}

/// Checks every form on up to about `patchesPerMesh` patches (levels 1..maxLevel, from at
/// most about `facesPerMesh` base faces) of each mesh, with the refiner's slack; expects no
/// violation, prints the totals per form and returns them.
inline std::map<std::string, FormStats> checkMeshes(const std::vector<std::pair<std::string, TriangleMesh>>& meshes,
                                                    std::size_t patchesPerMesh, int facesPerMesh, int maxLevel) {
  std::map<std::string, FormStats> total;
  long patches = 0;
  for (const auto& [name, base] : meshes) {
    SCOPED_TRACE(name);
    Expected<verify::OsdReference> reference = verify::OsdReference::build(base);
    EXPECT_TRUE(reference.ok()) << name;
    if (!reference) continue;
    double maxAbs = 0.0;
    for (const Vec3d& q : base.positions) maxAbs = std::max({maxAbs, std::fabs(q.x), std::fabs(q.y), std::fabs(q.z)});
    const double slack = kSlackRelative * maxAbs;
    const int faceStride = std::max(1, static_cast<int>(base.triangles.size()) / facesPerMesh);
    const std::vector<Patch> all = patchesOf(base, maxLevel, faceStride);
    // At most about patchesPerMesh patches, spread over the mesh.
    const std::size_t step = all.size() > patchesPerMesh ? all.size() / patchesPerMesh : 1;
    std::map<std::string, FormStats> stats;
    for (std::size_t i = 0; i < all.size(); i += step) {
      checkPatch(*reference, all[i], slack, stats);
      ++patches;
    }
    for (const auto& [form, s] : stats) {
      EXPECT_EQ(s.violations, 0) << form << ": samples beyond the certified bound";
      FormStats& t = total[form];
      t.regions += s.regions;
      t.points += s.points;
      t.searched += s.searched;
      t.violations += s.violations;
      t.worstRatio = std::max(t.worstRatio, s.worstRatio);
    }
  }
  std::printf("%ld patches of %zu meshes (levels 1-%d)\n", patches, meshes.size(), maxLevel);
  for (const auto& [form, s] : total)
    std::printf("  %-36s %6ld regions %8ld points %6ld searched: max measured/bound %.6f, %ld violations\n",
                form.c_str(), s.regions, s.points, s.searched, s.worstRatio, s.violations);
  // Every form must have been exercised, and the distance forms' searches too.
  EXPECT_EQ(total.size(), 8u);
  EXPECT_GT(total["whole, grandchild grid"].searched + total["whole, slid midpoints"].searched, 0);
  return total;
}

}  // namespace loopbound::refine::detail::testing_composite
