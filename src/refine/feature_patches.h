// Patches at boundaries, infinitely sharp creases and corners (issue 5; Wu & Peters Sec. 5.2,
// "sharp steps first"; docs/design/adaptive-creases.md). Private to src/refine.
//
// A feature patch is a triangle one of whose corners is a boundary vertex, carries a sharp
// incident edge or is a tagged corner. Its net is the small mesh of all faces incident to its
// three corners: the limit surface over the triangle depends only on the corners' vertex
// rules and the rules of the edges at the corners, recursively, and every one of those sees
// its complete neighbourhood in that mesh (the faces of an edge at a corner both contain the
// corner). Every rule in play has non-negative weights summing to one: smooth (Loop), dart
// (smooth vertex rule, sharp edge midpoint), crease or boundary vertex (3/4, 1/8, 1/8),
// corner (1), smooth edge (3/8, 3/8, 1/8, 1/8), sharp edge (1/2, 1/2), and with the uniform
// crease method the blends of a semi-sharp feature's parent and child rules by its
// fractional sharpness (weights in [0, 1]). Chaikin's blends reach -1/24 and its decay at an
// edge's far end looks outside the net: with Chaikin the refiner decays semi-sharp features
// on the whole mesh first.
//
// Configurations. The topology of such a net and its features (sharp edges at the corners,
// corner tags) is a configuration; its nets' children are again configurations, or smooth
// patches in the canonical order of bounds/patch.h. Configurations get a canonical vertex
// numbering (fans of the three corners walked from the patch triangle), so equal ones are
// found by key and their stencils are derived once. The refiner closes the set of
// configurations reachable from its roots at build time (finite: away from the corners'
// vertices every child is regular), so refine() only reads them.
//
// Certified bound (featureBound). For an affine target T (the output triangle or a
// crack-free piece, as a map of the patch's parameters) and a region R of the parameter
// triangle, sup over R of |x(u, v) - T(u, v)| is bounded by subdividing the net locally:
//  * smooth sub-patch: its tabulated bound of x - T_s (bounds/estimator.h) plus the affine
//    T_s - T, which takes its values x(w) - T(w) at the sub-patch corners w;
//  * "lattice" sub-patch (all corner rules reproduce an affine lattice lambda: smooth or dart
//    of valence 6, crease/boundary vertex with three faces on each side, corner vertex):
//    the rules then have linear precision, x - T = sum_j B_j (c_j - T(lambda_j)) with
//    B_j >= 0, sum B_j = 1, so |x - T| <= max_j |c_j - T(lambda_j)| (an O(h^2) bound, like
//    the control-net deviation of a box spline);
//  * any other sub-patch (an irregular boundary, crease or dart vertex, or a semi-sharp
//    feature at a corner that has not decayed yet): x lies in the hull of the net (every
//    rule is convex, above) and T in the hull of T at the sub-patch corners, so |x - T| <=
//    max_{j, w} |c_j - T(w)|; this shrinks with the sub-patch, and only the sub-patches at
//    the irregular vertex (or along the undecayed feature) are that loose at each depth. A
//    semi-sharp sub-patch's children decay its sharpness by one, so after ceil(sharpness)
//    levels of the walk the parts along the feature are bounded like any other: the patch
//    needs no split of its own to decay (until session 20 it was not bounded but split,
//    which took every patch at a feature of sharpness s to level ceil(s) at any eps).
// A sub-patch whose bound exceeds the target is split (up to a depth per kind) and the
// largest bound of the parts is taken. Cost: one bound per visited sub-patch, a few dozen to
// a few hundred flops each; no allocation after the first call on a thread.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <unordered_map>
#include <vector>

#include "loopbound/bounds/estimator.h"
#include "loopbound/bounds/patch.h"
#include "loopbound/bounds/tables.h"
#include "loopbound/core/expected.h"
#include "loopbound/core/types.h"
#include "loopbound/mesh/mesh.h"
#include "loopbound/mesh/topology.h"
#include "refine/smooth_children.h"

namespace loopbound::refine::detail {

/// Corner parameters of triangle child k (bounds/patch.h convention) given the parent's:
/// the midpoint split, exact for dyadic parameters. O(1).
inline std::array<Vec2d, 3> childDomain(int k, const std::array<Vec2d, 3>& uv) {
  const Vec2d m0 = 0.5 * (uv[0] + uv[1]), m1 = 0.5 * (uv[1] + uv[2]), m2 = 0.5 * (uv[2] + uv[0]);
  switch (k) {
    case 0: return {uv[0], m0, m2};
    case 1: return {m0, uv[1], m1};
    case 2: return {m2, m1, uv[2]};
    default: return {m1, m2, m0};
  }
}

/// Patch codes: a smooth patch is coded by its valence (3..bounds::kMaxValence), a feature
/// patch by kFeatureCode + its configuration index.
inline constexpr int kFeatureCode = 1 << 10;
static_assert(kFeatureCode > bounds::kMaxValence, "patch codes of valences and features must not overlap");
inline bool isFeatureCode(int code) { return code >= kFeatureCode; }

/// Rows of weights over a parent net (compressed sparse rows).
struct SparseRows {
  std::vector<int> start{0};
  std::vector<int> index;
  std::vector<double> weight;

  [[nodiscard]] int rows() const { return static_cast<int>(start.size()) - 1; }
  void addRow(const std::vector<std::pair<int, double>>& row);
  [[nodiscard]] Vec3d apply(int row, const Vec3d* net) const {
    Vec3d x(0.0);
    for (int i = start[row]; i < start[row + 1]; ++i) x += weight[i] * net[index[i]];
    return x;
  }
  void applyAll(const Vec3d* net, Vec3d* out) const {
    for (int r = 0; r < rows(); ++r) out[r] = apply(r, net);
  }
};

/// A sharp edge of a local patch: local ends (min, max) and OpenSubdiv's sharpness (> 0;
/// >= 10 infinitely sharp).
struct SharpEdge {
  std::array<int, 2> ends{};
  float sharpness = 0.0f;
  friend bool operator<(const SharpEdge& a, const SharpEdge& b) { return a.ends < b.ends; }
};

/// A patch's net as a small mesh (see the file comment). Vertices 0, 1, 2 are the patch's
/// corners in triangle order; faces counter-clockwise.
struct LocalPatch {
  int numVertices = 0;
  std::vector<std::array<int, 3>> faces;
  std::vector<SharpEdge> sharpEdges;       ///< sorted by ends; boundary edges are implicit
  std::array<float, 3> cornerSharpness{};  ///< vertex sharpness of the corners (corner rule when > 0)
};

struct FeatureChild {
  int code = 0;      ///< patch code of the child
  int rotation = 0;  ///< for smooth children (bounds/patch.h); 0 for feature children
  SparseRows net;    ///< the child's net (canonical order of its kind) from the parent's
};

struct FeatureConfig {
  int numPoints = 0;
  /// A semi-sharp feature at a corner has not decayed yet: its limit rows are composed
  /// through its children, and featureBound bounds it by the hull (file comment) or its parts.
  bool semiSharp = false;
  std::array<FeatureChild, 4> child;  ///< triangle child k (bounds/patch.h convention)
  SparseRows cornerLimit;             ///< 3 rows: limit of corner p (triangle order)
  SparseRows midpointLimit;           ///< 3 rows: limit of the midpoint of side p
  SparseRows cornerTangent;           ///< 6 rows: two limit tangents per corner (normals)
  /// 6 rows: the limit tangents per corner of this patch's own side where the surface has
  /// several normals there (`severalNormals`), else cornerTangent's (a renderer's split
  /// normals, RefineOptions::computeNormals: OpenSubdiv's one-sided crease and corner
  /// tangents are of one side only).
  SparseRows sectorTangent;
  /// Per corner: on an interior infinitely sharp crease (two normals, one per side) or at a
  /// corner (one per face, of its two edges there).
  std::array<bool, 3> severalNormals{};
  bool lattice = false;               ///< linear precision on the lattice below
  std::vector<Vec2d> latticePoint;    ///< per net point, in the patch's parameters
};

/// The configurations of one refiner (immutable after build).
class FeatureConfigs {
 public:
  /// Configuration of a local patch in any vertex numbering; `order` receives, per
  /// canonical net point, the local vertex it is. Creates the configuration and everything
  /// reachable from it. Errors if the set grows beyond a safety cap.
  Expected<int> add(const LocalPatch& patch, std::vector<int>& order);

  [[nodiscard]] const FeatureConfig& config(int code) const { return configs_[code - kFeatureCode]; }
  [[nodiscard]] std::size_t size() const { return configs_.size(); }
  [[nodiscard]] int maxPoints() const { return maxPoints_; }
  /// A configuration has a corner of several normals (FeatureConfig::severalNormals): the
  /// refiners' split normals have something to make. O(configurations).
  [[nodiscard]] bool anySeveralNormals() const {
    return std::any_of(configs_.begin(), configs_.end(), [](const FeatureConfig& c) {
      return c.severalNormals[0] || c.severalNormals[1] || c.severalNormals[2];
    });
  }

  /// Valences of smooth children (their tables and stencils must be prepared).
  [[nodiscard]] const std::vector<int>& smoothValences() const { return smoothValences_; }

 private:
  int findOrCreate(const LocalPatch& canonical);
  void expand(int index);
  void composeLimits(int index);
  std::vector<FeatureConfig> configs_;
  std::vector<LocalPatch> patches_;
  std::unordered_map<std::string, int> byKey_;
  std::vector<int> smoothValences_;
  int maxPoints_ = 0;
  bool overflow_ = false;
};

/// Puts `patch` in canonical order (see the file comment). order[i] = old index of new i.
LocalPatch canonicalize(const LocalPatch& patch, std::vector<int>& order);

/// The features of a mesh: sharp edges (tags with sharpness > 0; boundary edges implicitly),
/// sharp vertices (corner tags; with EDGE_AND_CORNER also boundary vertices of one face,
/// infinitely sharp), and the feature vertices (boundary, sharp, or with a sharp edge).
/// Semi-sharp values are kept for the uniform crease method (the configurations decay them
/// locally); with Chaikin's method the refiner decays them on the whole mesh first, because
/// Chaikin's child sharpness at an edge's far end depends on edges outside the local patch.
/// O(V + F + tags) to build.
class FeatureTopology {
 public:
  FeatureTopology(const TriangleMesh& mesh, const MeshTopology& topology);

  [[nodiscard]] bool isFeatureFace(Index f) const;
  [[nodiscard]] float edgeSharpness(Index a, Index b) const;
  [[nodiscard]] float vertexSharpness(Index v) const { return vertexSharpness_[v]; }
  /// The local patch of face f: every face at one of its corners, corners first;
  /// `localToGlobal` receives the mesh vertex of each local vertex. O(faces at the corners^2).
  [[nodiscard]] LocalPatch localPatch(Index f, std::vector<Index>& localToGlobal) const;

 private:
  const MeshTopology& topology_;
  std::vector<std::pair<std::uint64_t, float>> sharpEdges_;  // sorted by (min << 32 | max)
  std::vector<float> vertexSharpness_;
  std::vector<std::uint8_t> featureVertex_;
  std::vector<Index> faceStart_, faceList_;  // faces around each vertex
};

/// The affine target: domain triangle `domain` (in the patch's parameters, a0 = (0, 0),
/// a1 = (1, 0), a2 = (0, 1)) onto `position`; `region` (a triangle) is where the bound must
/// hold. Both are the whole triangle for a whole patch, the piece for a crack-free piece.
struct AffineTarget {
  std::array<Vec2d, 3> domain;
  std::array<Vec3d, 3> position;
};

/// Certified enclosure of x - T over the target's domain triangle (file comment). `eps` is
/// what the caller compares with: parts above it are subdivided, and when the bound cannot
/// end below eps the walk stops early and returns the unsplit bound (the caller splits).
/// With `tight`, such a bound is refined anyway (for bounds that are kept although above
/// eps: leaves at the level cap, certified uniform levels). Round-off of these operations
/// is a few ulps of the patch size, covered by the refiner's slack. `code` may also be a
/// smooth patch's valence (its net canonical, with `rotation`; the tiled refiner's general
/// faces): the walk is the same. Thread-safe.
bounds::PatchBound featureBound(const FeatureConfigs& configs, const SmoothPatchAccess& smooth, int code,
                                const Vec3d* net, const AffineTarget& target, double eps, bool tight = false,
                                int rotation = 0);

}  // namespace loopbound::refine::detail
