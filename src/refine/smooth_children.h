// The children and grandchildren of a smooth patch as the composite bounds read them
// (refine/composite_bounds.h): their nets, certified bounds and limit points, in triangle
// order. Shared by the adaptive refiner (lookahead, the distance forms of whole leaves and of
// their crack-free pieces) and the tiled refiner (the distance forms of its level-1 patches,
// computed once per positions). Private to src/refine.
//
// Orientation: a patch's net is in canonical order (bounds/patch.h); its triangle position p
// is canonical corner (p - rotation) mod 3, and every child keeps the parent's rotation.
// Triangle child k < 3 is the one at triangle corner k, child 3 the middle one (the order of
// composite_bounds.h's kChildPiece).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "loopbound/bounds/estimator.h"
#include "loopbound/bounds/patch.h"
#include "loopbound/bounds/tables.h"
#include "loopbound/core/certified.h"
#include "loopbound/core/types.h"
#include "refine/composite_bounds.h"

namespace loopbound::refine::detail {

/// What the bounds of smooth patches need: per valence its table and stencils (null where
/// not used), and the estimator.
struct SmoothPatchAccess {
  std::array<const bounds::ValenceTable*, bounds::kMaxValence + 1> tables{};
  std::array<const bounds::PatchStencils*, bounds::kMaxValence + 1> stencils{};
  bounds::Estimator estimator = bounds::Estimator::Signed;

  [[nodiscard]] const bounds::ValenceTable& table(int valence) const { return *tables[static_cast<std::size_t>(valence)]; }
  [[nodiscard]] const bounds::PatchStencils& stencil(int valence) const { return *stencils[static_cast<std::size_t>(valence)]; }
};

/// A child patch: its valence (or feature code) and rotation.
struct ChildPatch {
  int code;
  int rotation;
};

/// The smaller and the larger of two bounds, a NaN (a bound of an overflowed net: no
/// bound) counting as +inf: the smaller is then the other one, the larger +inf, which fails
/// every test. (std::min and std::max pass a NaN through or drop it by argument order.)
inline double smallerBound(double a, double b) { return std::min(std::isnan(a) ? kInfinity : a, std::isnan(b) ? kInfinity : b); }
inline double largerBound(double a, double b) { return std::isnan(a) || std::isnan(b) ? kInfinity : std::max(a, b); }

/// Canonical child of triangle child k (< 3) of a patch with rotation r (patch.h).
inline int canonicalChild(int k, int rotation) { return k == 3 ? 3 : (k - rotation + 3) % 3; }
/// Canonical corner index of triangle position p.
inline int canonicalCorner(int p, int rotation) { return (p - rotation + 3) % 3; }
/// The corners of triangle child k (kChildPiece) of the triangle with corners `tri` and side
/// midpoints `mid` (triangle order: mid[k] on side k, from corner k to k + 1). O(1).
inline std::array<Vec3d, 3> childTriangle(int k, const std::array<Vec3d, 3>& tri, const std::array<Vec3d, 3>& mid) {
  const std::array<Vec3d, 6> position{tri[0], tri[1], tri[2], mid[0], mid[1], mid[2]};
  const Piece& child = kChildPiece[static_cast<std::size_t>(k)];
  return {position[child[0]], position[child[1]], position[child[2]]};
}

/// The four child nets of a smooth patch of `valence` into `children` (canonical order,
/// `stride` apart, stride >= max(valence + 6, 12); bounds/patch.h childNets) and their
/// certified bounds with the round-off slack into `childBound` (triangle order). Canonical
/// child 0 keeps the valence, the others are regular. O(n).
inline void smoothChildBounds(const SmoothPatchAccess& smooth, double slack, int valence, int rotation, const Vec3d* net,
                              Vec3d* children, std::size_t stride, std::array<PatchBound, 4>& childBound) {
  smooth.stencil(valence).childNets(net, children, stride);
  const bounds::ValenceTable* childTable[4];
  const Vec3d* childNetOf[4];
  for (int k = 0; k < 4; ++k) {
    const int c = canonicalChild(k, rotation);
    childTable[k] = &smooth.table(c == 0 ? valence : bounds::kRegularValence);
    childNetOf[k] = children + static_cast<std::size_t>(c) * stride;
  }
  bounds::boundPatches4(childTable, childNetOf, smooth.estimator, childBound.data());
  for (PatchBound& b : childBound) b.norm = addUp(b.norm, slack);  // as a patch bound
}

/// The limit points of the three side midpoints (triangle order: side k from corner k to
/// k + 1) from the four child nets at `children` (canonical order, `stride` apart): each is
/// a corner of a child, three corner masks of at most n + 1 points. An exact limit point
/// up to round-off (the children's nets are one more level of convex combinations). O(n).
inline std::array<Vec3d, 3> midpointsFromChildren(const SmoothPatchAccess& smooth, int valence, int rotation,
                                                  const Vec3d* children, std::size_t stride) {
  std::array<Vec3d, 3> mid;
  for (int k = 0; k < 3; ++k) {
    const int c = canonicalChild(k, rotation);
    const Vec3d* childNetOf = children + static_cast<std::size_t>(c) * stride;
    mid[k] = smooth.stencil(c == 0 ? valence : bounds::kRegularValence).cornerLimit(canonicalCorner((k + 1) % 3, rotation), childNetOf);
  }
  return mid;
}

/// The data of gridDistanceBound from a patch's four children (triangle order: smooth
/// patches, their codes, rotations and nets), its corners `tri` and side midpoints `mid`:
/// the grandchildren's certified parametric enclosures (grid cell 4 k + j, with the slack)
/// and the limit points of the fifteen grid vertices (kGrid). The grandchildren's nets go
/// to `grandchildren` (four nets, `stride` apart, reused per child). Cost: four childNets,
/// sixteen patch bounds, twelve midpoint limits.
inline void gridDataOf(const SmoothPatchAccess& smooth, double slack, const std::array<Vec3d, 3>& tri,
                       const std::array<Vec3d, 3>& mid, const std::array<ChildPatch, 4>& child,
                       const std::array<const Vec3d*, 4>& childNetOf, Vec3d* grandchildren, std::size_t stride,
                       std::array<std::array<PatchBound, 4>, 4>& grandBound, std::array<Vec3d, 15>& position) {
  position[gridVertex(0, 0)] = tri[0];
  position[gridVertex(4, 0)] = tri[1];
  position[gridVertex(0, 4)] = tri[2];
  position[gridVertex(2, 0)] = mid[0];
  position[gridVertex(2, 2)] = mid[1];
  position[gridVertex(0, 2)] = mid[2];
  for (int k = 0; k < 4; ++k) {
    smoothChildBounds(smooth, slack, child[k].code, child[k].rotation, childNetOf[k], grandchildren, stride, grandBound[k]);
    const std::array<Vec3d, 3> childMid = midpointsFromChildren(smooth, child[k].code, child[k].rotation, grandchildren, stride);
    for (int side = 0; side < 3; ++side) position[kGrid.childMid[k][side]] = childMid[side];
  }
}

/// gridDataOf for a smooth patch whose own four child nets are at `children` (canonical
/// order, `stride` apart; the grandchildren's go after them, at children + 4 stride).
inline void gridData(const SmoothPatchAccess& smooth, double slack, int valence, int rotation,
                     const std::array<Vec3d, 3>& tri, const std::array<Vec3d, 3>& mid, Vec3d* children,
                     std::size_t stride, std::array<std::array<PatchBound, 4>, 4>& grandBound,
                     std::array<Vec3d, 15>& position) {
  std::array<ChildPatch, 4> child;
  std::array<const Vec3d*, 4> childNetOf;
  for (int k = 0; k < 4; ++k) {
    const int c = canonicalChild(k, rotation);
    child[k] = {c == 0 ? valence : bounds::kRegularValence, rotation};
    childNetOf[k] = children + static_cast<std::size_t>(c) * stride;
  }
  gridDataOf(smooth, slack, tri, mid, child, childNetOf, children + 4 * stride, stride, grandBound, position);
}

/// Every certified bound of a smooth patch output as one triangle, and as the crack-free
/// pieces (Fig. 6) of each set of sides with a finer neighbour, from its children and
/// grandchildren: what the tiled refiner keeps per level-1 patch (TileRefiner::State), so
/// that at every eps a whole level-1 face is bounded as tightly as the adaptive refiner
/// bounds a leaf. All values are norms with the round-off slack added; the corners and side
/// midpoints are the exact limit points (up to round-off, within the slack), which are the
/// output vertices there.
struct WholeTriangleForms {
  /// The parametric bound |x(u) - T(u)|: the patch's own (the table's) intersected with the
  /// one from its four children (boundFromChildren, lookahead's argument).
  double parametric = 0.0;
  /// The smallest of `parametric`, the distance form with the side midpoints slid
  /// (boundFromChildren with slideMidpoints) and the grid's (gridDistanceBound).
  double whole = 0.0;
  /// Per set of finer sides (bit k: side k; 1..7), the largest over its pieces
  /// (piecesOneFinerSide, piecesTwoFinerSides with diagonal 0, the four children for all
  /// three) of each piece's smallest bound: parametric from the children, or the distance
  /// form of pieceDistanceBounds on the children or on the grandchildren, each tried only
  /// while the set's largest is above the whole triangle's bound (the smaller of `whole`
  /// and the caller's own, wholeTriangleForms' `otherWhole`: a caller tests the pieces only
  /// where the whole triangle's bound passes, so below it they decide nothing). [0]: unused
  /// (0).
  std::array<double, 8> piece{};
  /// Bit 0: `whole` is of the distance form (it is below `parametric`); bit m: piece[m] is
  /// below the largest parametric piece bound of set m.
  std::uint8_t distanceForm = 0;
};

/// WholeTriangleForms of the smooth patch of `valence` and `rotation` with net `net`
/// (canonical order) and corners `tri` (triangle order, as output), its pieces only for the
/// sets of finer sides in `pieceSets` (bit m: set m; the others stay 0). `otherWhole`: a
/// bound of the whole triangle the caller has besides these (an a-priori one), which it
/// will use where it is smaller. `enough` >= 0: the caller tests every bound against
/// `enough` and nothing else (a pass limit), and reads the pieces only where the whole
/// triangle passes; then a bound that passes is not tightened further (the grid form is
/// made only where the others fail, a piece's distance forms only while the set fails) and
/// no piece distance form is made where the whole triangle fails. Every test against
/// `enough` decides as with every form; the values are upper bounds either way, looser
/// where they pass. Negative: every form. Thread-safe; no allocation. Cost, with every
/// form: five childNets, twenty patch bounds and the grid form (about 2 us on the
/// development machine), and two piece distance forms per set (about 0.4 us); with
/// `enough`, about a third of that where the midpoints slid pass.
WholeTriangleForms wholeTriangleForms(const SmoothPatchAccess& smooth, double slack, int valence, int rotation,
                                      const Vec3d* net, const std::array<Vec3d, 3>& tri, unsigned pieceSets,
                                      double otherWhole = kInfinity, double enough = -1.0);
/// Lower bounds on every raw bound (of any form, parametric or distance) of the smooth patch
/// of `valence` and `rotation` with net `net` (canonical order) as one triangle with corners
/// `tri` (triangle order) ([0]), and on the largest of its four children's as the triangles
/// of its corners and side midpoints' limit points ([1]; the cells the tiled refiner bounds
/// at depth 1): a bound of either form is at least the distance of each limit point of its
/// patch to the triangle, so at least that of the side midpoints' limit points to the
/// triangle's plane, less round-off (twice `slack`, and a relative 1e-6 of the distance).
/// What lets the tiled refiner skip the forms of a face that can pass at neither depth.
/// Thread-safe; no allocation. Cost: five childNets and fifteen corner limits, about a tenth
/// of wholeTriangleForms on the patch and its children.
std::array<double, 2> wholeTriangleLowerBounds(const SmoothPatchAccess& smooth, double slack, int valence, int rotation,
                                               const Vec3d* net, const std::array<Vec3d, 3>& tri);
/// Every set of finer sides (pieceSets of wholeTriangleForms).
inline constexpr unsigned kAllPieceSets = 0xFEu;

}  // namespace loopbound::refine::detail
