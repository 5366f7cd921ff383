// wholeTriangleForms (refine/smooth_children.h): a smooth patch bounded as one triangle and as
// its crack-free pieces with every form of refine/composite_bounds.h.
#include "refine/smooth_children.h"

#include <algorithm>
#include <cmath>

namespace loopbound::refine::detail {

WholeTriangleForms wholeTriangleForms(const SmoothPatchAccess& smooth, double slack, int valence, int rotation,
                                      const Vec3d* net, const std::array<Vec3d, 3>& tri, unsigned pieceSets,
                                      double otherWhole, double enough) {
  constexpr std::size_t kStride = bounds::kMaxControlPoints;
  // The four child nets, then (gridData) each child's four children in turn.
  std::array<Vec3d, 8 * kStride> nets;
  std::array<PatchBound, 4> childBound;
  smoothChildBounds(smooth, slack, valence, rotation, net, nets.data(), kStride, childBound);
  const std::array<Vec3d, 3> mid = midpointsFromChildren(smooth, valence, rotation, nets.data(), kStride);
  const std::array<Vec3d, 6> position{tri[0], tri[1], tri[2], mid[0], mid[1], mid[2]};

  WholeTriangleForms out;
  PatchBound direct = bounds::boundPatch(smooth.table(valence), net, smooth.estimator);
  direct.norm = addUp(direct.norm, slack);
  out.parametric = intersectBounds(direct, boundFromChildren(childBound, position, kWholePiece, slack), slack).norm;
  // With `enough`, each form only while the bound the caller will test (the smaller of the
  // forms so far and otherWhole) fails.
  auto passes = [&](double bound) { return smallerBound(bound, otherWhole) <= enough; };
  const double slid = passes(out.parametric) ? kInfinity : boundFromChildren(childBound, position, kWholePiece, slack, /*slideMidpoints=*/true).norm;
  std::array<std::array<PatchBound, 4>, 4> grandBound;
  std::array<Vec3d, 15> gridPosition;
  std::array<PatchBound, 16> cellBound;  // (the grid's cells, grandBound flat: the pieces' second level)
  bool haveGrid = false;
  auto makeGrid = [&] {
    if (haveGrid) return;
    gridData(smooth, slack, valence, rotation, tri, mid, nets.data(), kStride, grandBound, gridPosition);
    for (std::size_t c = 0; c < 16; ++c) cellBound[c] = grandBound[c / 4][c % 4];
    haveGrid = true;
  };
  out.whole = smallerBound(out.parametric, slid);
  if (!passes(out.whole)) {
    makeGrid();
    const double grid = gridDistanceBound(grandBound, gridPosition, slack).norm;
    // (A NaN form, of an overflowed net, bounds nothing: smallerBound and largerBound.)
    out.whole = smallerBound(out.whole, grid);
  }
  if (out.whole < out.parametric) out.distanceForm |= 1u;
  if ((pieceSets & kAllPieceSets) == 0) return out;

  const double wholeBound = smallerBound(out.whole, otherWhole);  // what the pieces' tests come after
  for (unsigned finer = 1; finer < 8; ++finer) {
    if (!(pieceSets & (1u << finer))) continue;
    const PieceSet pieces = piecesForFinerSides(finer);
    const std::array<Piece, 4>& piece = pieces.piece;
    const int count = static_cast<int>(pieces.count);
    std::array<double, 4> best{};
    double parametricWorst = 0.0;
    for (int i = 0; i < count; ++i) {
      best[static_cast<std::size_t>(i)] = boundFromChildren(childBound, position, piece[static_cast<std::size_t>(i)], slack).norm;
      parametricWorst = largerBound(parametricWorst, best[static_cast<std::size_t>(i)]);
    }
    // The distance forms, on the children and on the grandchildren (one phi per set maps every
    // piece onto itself; none for the four children, which have nothing to move). Only while
    // some piece is above the whole triangle's bound: the pieces are tested only where that
    // passes too (its cells at that depth), so below it they decide nothing.
    std::array<PatchBound, 4> distance;
    auto worstOf = [&] {
      double worst = 0.0;
      for (std::size_t i = 0; i < static_cast<std::size_t>(count); ++i) worst = largerBound(worst, best[i]);
      return worst;
    };
    for (int level = 1; level <= 2; ++level) {
      const PieceComplex* complex = pieceComplexFor(piece, count, level);
      if (complex == nullptr || worstOf() <= wholeBound) continue;
      if (enough >= 0.0 && (worstOf() <= enough || !(wholeBound <= enough))) continue;  // (decides nothing)
      if (level == 2) makeGrid();
      if (level == 1) pieceDistanceBounds(*complex, piece, count, childBound, position, position, slack, distance);
      else pieceDistanceBounds(*complex, piece, count, cellBound, gridPosition, position, slack, distance);
      for (std::size_t i = 0; i < static_cast<std::size_t>(count); ++i) best[i] = smallerBound(best[i], distance[i].norm);
    }
    const double worst = worstOf();
    out.piece[finer] = worst;
    if (worst < parametricWorst) out.distanceForm |= static_cast<std::uint8_t>(1u << finer);
  }
  return out;
}

std::array<double, 2> wholeTriangleLowerBounds(const SmoothPatchAccess& smooth, double slack, int valence, int rotation,
                                               const Vec3d* net, const std::array<Vec3d, 3>& tri) {
  constexpr std::size_t kStride = bounds::kMaxControlPoints;
  std::array<Vec3d, 8 * kStride> nets;  // the children, then one child's children
  smooth.stencil(valence).childNets(net, nets.data(), kStride);
  const std::array<Vec3d, 3> mid = midpointsFromChildren(smooth, valence, rotation, nets.data(), kStride);
  // The largest distance of `points` to the plane of `corners` (0 for a degenerate one).
  auto planeDistance = [](const std::array<Vec3d, 3>& points, const std::array<Vec3d, 3>& corners) {
    const Vec3d normal = glm::cross(corners[1] - corners[0], corners[2] - corners[0]);
    const double length = glm::length(normal);
    if (!(length > 0.0)) return 0.0;
    double largest = 0.0;
    for (const Vec3d& p : points) largest = std::max(largest, std::fabs(glm::dot(normal, p - corners[0])) / length);
    return largest;
  };
  const double whole = planeDistance(mid, tri);
  double children = 0.0;
  for (int k = 0; k < 4; ++k) {
    const int c = canonicalChild(k, rotation);
    const int childValence = c == 0 ? valence : bounds::kRegularValence;
    smooth.stencil(childValence).childNets(nets.data() + static_cast<std::size_t>(c) * kStride, nets.data() + 4 * kStride, kStride);
    const std::array<Vec3d, 3> childMid = midpointsFromChildren(smooth, childValence, rotation, nets.data() + 4 * kStride, kStride);
    children = std::max(children, planeDistance(childMid, childTriangle(k, tri, mid)));
  }
  auto lower = [&](double distance) { return std::max(0.0, distance * (1.0 - 1e-6) - 2.0 * slack); };
  return {lower(whole), lower(children)};
}

}  // namespace loopbound::refine::detail
