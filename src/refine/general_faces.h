// The tiled refiner's general faces (refine/tiles.h, docs/design/regular-tiles.md §8): the
// level-1 faces at a boundary, a crease or a corner (feature patches, refine/feature_patches.h)
// and the faces of a fan that has one, output like a regular tile (a uniform grid of its own
// depth, Fig. 6's pieces towards finer neighbours) but bounded cell by cell with the adaptive
// refiner's certified bounds of smooth and feature patches, and evaluated by subdividing the
// face's net. Private to src/refine.
//
// Frame: everything is in the face's triangle frame, (u, v) with triangle corner 0 at (0, 0),
// corner 1 at (1, 0) and corner 2 at (0, 1); grid vertex (i, j) / 2^d is tileVertex(d, i, j).
// A smooth patch keeps its canonical net and rotation (bounds/patch.h, smooth_children.h); a
// feature patch has rotation 0 (its canonical order starts at triangle corner 0). The cells
// of depth d are the leaves of d midpoint splits (childDomain); an "up" cell (i, j), (i + 1,
// j), (i, j + 1) is always reached with its corners in that order (child 3 of child 3 is its
// grandparent scaled), so a piece's vertex codes (composite_bounds.h) are the cell's own.
#pragma once

#include <array>
#include <cstddef>
#include <vector>

#include "loopbound/core/types.h"
#include "refine/feature_patches.h"
#include "refine/smooth_children.h"

namespace loopbound::refine::detail {

/// The patch kinds a general face can hold: smooth (code = valence) and feature (code >=
/// kFeatureCode). Read-only after build; thread-safe.
struct GeneralPatchAccess {
  const FeatureConfigs* features = nullptr;
  const SmoothPatchAccess* smooth = nullptr;
  /// Room per net: every net that can occur at or below a general face.
  std::size_t stride = bounds::kMaxControlPoints;

  /// Net of triangle child k into `out` (stride points); returns its code and rotation.
  ChildPatch child(int k, int code, int rotation, const Vec3d* net, Vec3d* out) const;
  /// Limit position of triangle corner p.
  [[nodiscard]] Vec3d cornerLimit(int p, int code, int rotation, const Vec3d* net) const;
  /// Limit normal (not normalized; outward for counter-clockwise faces) at triangle corner p.
  [[nodiscard]] Vec3d cornerNormal(int p, int code, int rotation, const Vec3d* net) const;
  /// Certified bound (a norm, raw: no slack) of x - T over the target's domain, T the affine
  /// target (feature_patches.h featureBound, whose walk also takes smooth patches: the
  /// table's bound plus the affine offset, split while above `eps`).
  [[nodiscard]] double bound(int code, int rotation, const Vec3d* net, const AffineTarget& target, double eps) const;
};

/// The limit positions (and, if `normal` is not null, unit normals) of every grid vertex of
/// depth d of the patch (code, rotation, net), at tileVertex(d, i, j) of `position` (and
/// `normal`), which must hold (2^d + 1)(2^d + 2) / 2 entries. Each vertex once, from one of
/// its cells. Thread-safe. Cost: (4^(d+1) - 1) / 3 child nets and about 4^d / 2 corner
/// limits.
void generalGridPoints(const GeneralPatchAccess& access, int code, int rotation, const Vec3d* net, int d,
                       Vec3d* position, Vec3d* normal);

/// The index of side point (i, j) of the depth-`depth` grid (on a side of the face) in
/// generalSideNormals' array: side k's points from corner k, t = 0 .. 2^depth - 1, at
/// k 2^depth + t.
std::size_t sidePointIndex(int depth, int i, int j);

/// A renderer's split normals (RefineOptions::computeNormals) of the patch (code, rotation,
/// net) at the points of its sides on the depth-`depth` grid, into out[sidePointIndex] (3
/// 2^depth entries): the unit normal there of the face's own side of the surface, from a
/// cell of that depth that has the point as a corner (FeatureConfig::sectorTangent), NaN
/// where the surface has one normal (smooth patches, points off the sharp features). Every
/// point inside the face has one normal, and every cell of the face is on the face's side of
/// every crease, so one cell per point serves all its triangles. Thread-safe. Cost: the
/// child nets of the cells along the sides, about 3 2^(depth + 1), fewer where they are
/// smooth.
void generalSideNormals(const GeneralPatchAccess& access, int code, int rotation, const Vec3d* net, int depth, Vec3d* out);

/// The largest certified bound (raw, a norm; NaN-propagating as largerBound) over the 4^d
/// cells of depth d of |x - T_cell|, T_cell the interpolant of the cell's corner limits
/// (the output triangle there), each from GeneralPatchAccess::bound at `eps`. Thread-safe.
/// Cost: 4^d bounds (a few dozen to a few hundred flops each, more where a feature walk
/// splits) and the child nets down to depth d.
double generalCellBound(const GeneralPatchAccess& access, int code, int rotation, const Vec3d* net, int d, double eps);

/// The largest certified bound (raw) over the crack-free pieces (Fig. 6) of the cells of
/// depth d cut by finer neighbours on the sides in `finer` (bit k: side k, 1..7), the cells
/// and pieces forEachGridTriangle (tiles.cpp) makes: an up cell on a finer side, cut at the
/// midpoints of its sides on finer face sides; each piece's target the interpolant of the
/// limit points at its corners (the cell's corners and side midpoints, the finer
/// neighbour's points there). Thread-safe. Cost: per cut cell one descent of d child nets
/// and two to four bounds.
double generalPieceBound(const GeneralPatchAccess& access, int code, int rotation, const Vec3d* net, int d, unsigned finer,
                         double eps);

}  // namespace loopbound::refine::detail
