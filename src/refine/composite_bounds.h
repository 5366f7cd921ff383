// Certified bounds of a patch, or of its crack-free pieces, from the certified enclosures of
// the cells under it: its four children or its sixteen grandchildren. Private to src/refine
// (Run in adaptive.cpp is the only user).
//
// Two forms, both two-sided bounds of the output triangle against the limit piece:
//  * parametric (lookahead, docs/design/lookahead.md): x - T over a piece Q, from each
//    overlapping child's enclosure of x - T_c shifted by the affine T_Q - T_c;
//  * distance form (docs/design/geometric-bound.md): x - M o phi for a homeomorphism phi of
//    the parameter triangle onto itself, affine on the cells, whose moves take out the
//    tangential part of the offsets; any such phi bounds the distance between the limit
//    piece and the output triangle both ways.
// Piece vertex codes and parameters are exact small integers (dyadic), so every geometric
// test here is exact; the few round-to-nearest operations on positions are covered by the
// refiner's slack (adaptive.cpp, file comment), which every result includes.
#pragma once

#include <array>
#include <cstdint>
#include <span>

#include "loopbound/bounds/estimator.h"
#include "loopbound/core/types.h"

namespace loopbound::refine::detail {

using bounds::PatchBound;

/// Piece vertex codes: 0..2 the leaf's corners, 3 + k the midpoint of side k.
using Piece = std::array<std::uint8_t, 3>;

/// Parameter positions of the piece vertex codes, doubled so that they are integers.
constexpr std::array<std::array<int, 2>, 6> kPieceParam{{{0, 0}, {2, 0}, {0, 2}, {1, 0}, {1, 1}, {0, 1}}};
/// The four children of a patch as pieces, triangle order (child k < 3 at corner k).
constexpr std::array<Piece, 4> kChildPiece{{{0, 3, 5}, {3, 1, 4}, {5, 4, 2}, {4, 5, 3}}};
/// The whole patch as a piece (lookahead bounds it from its children like any piece).
constexpr Piece kWholePiece{0, 1, 2};

/// The crack-free pieces of a leaf (Fig. 6) whose side k alone has a finer neighbour: the
/// two halves cut at that side's midpoint. O(1).
constexpr std::array<Piece, 2> piecesOneFinerSide(int k) {
  auto code = [](int x) { return static_cast<std::uint8_t>(x); };
  return {Piece{code(k), code(3 + k), code((k + 2) % 3)}, Piece{code(3 + k), code((k + 1) % 3), code((k + 2) % 3)}};
}
/// The crack-free pieces of a leaf whose sides other than `plain` have finer neighbours:
/// the corner cut at the corner between them, then the quad (the plain side's corners and
/// the two midpoints) split along diagonal 0 (from the plain side's first corner) or 1.
/// O(1).
constexpr std::array<Piece, 3> piecesTwoFinerSides(int plain, int diagonal) {
  auto code = [](int x) { return static_cast<std::uint8_t>(x); };
  const int a0 = plain, a1 = (plain + 1) % 3, a2 = (plain + 2) % 3;
  const int m1 = 3 + a1, m2 = 3 + a2;  // midpoints of sides plain + 1 and plain + 2
  const Piece corner{code(m1), code(a2), code(m2)};
  if (diagonal == 0) return {corner, Piece{code(a0), code(a1), code(m1)}, Piece{code(a0), code(m1), code(m2)}};
  return {corner, Piece{code(a0), code(a1), code(m2)}, Piece{code(a1), code(m1), code(m2)}};
}

/// The crack-free pieces of a leaf whose sides in `finer` (bit k: side k; 1..7) have finer
/// neighbours, as the tiled refiner cuts them: piecesOneFinerSide, piecesTwoFinerSides with
/// diagonal 0, the four children (kChildPiece) for all three sides. O(1).
struct PieceSet {
  std::array<Piece, 4> piece{};
  std::size_t count = 0;
};
constexpr PieceSet piecesForFinerSides(unsigned finer) {
  PieceSet out;
  auto take = [&out](const auto& list) {
    for (const Piece& p : list) out.piece[out.count++] = p;
  };
  const int sides = static_cast<int>(finer & 1u) + static_cast<int>(finer >> 1 & 1u) + static_cast<int>(finer >> 2 & 1u);
  if (sides == 1) take(piecesOneFinerSide(finer & 1u ? 0 : finer & 2u ? 1 : 2));
  else if (sides == 2) take(piecesTwoFinerSides(!(finer & 1u) ? 0 : !(finer & 2u) ? 1 : 2, 0));
  else take(kChildPiece);
  return out;
}

/// Parameters of a piece vertex code (kPieceParam / 2): corners (0, 0), (1, 0), (0, 1). O(1).
inline Vec2d pieceParam(int code) { return 0.5 * Vec2d(kPieceParam[code][0], kPieceParam[code][1]); }

/// The 4 x 4 grid of a patch's sixteen grandchildren (gridDistanceBound): vertex v at
/// parameters coord[v] / 4 (corners 0, 4 and 14), grandchild j of triangle child k is cell
/// 4 k + j with its corners in triangle order, and triangle child k's side midpoints (side s
/// from its corner s to s + 1) are the vertices childMid[k][s].
struct GridTopology {
  std::array<std::array<int, 2>, 15> coord{};
  std::array<std::array<int, 3>, 16> cell{};
  std::array<std::array<int, 3>, 4> childMid{};
};
constexpr int gridVertex(int i, int j) { return j * 5 - j * (j - 1) / 2 + i; }
constexpr GridTopology kGrid = [] {
  GridTopology g;
  for (int j = 0; j <= 4; ++j)
    for (int i = 0; i + j <= 4; ++i) g.coord[gridVertex(i, j)] = {i, j};
  for (int k = 0; k < 4; ++k) {
    // Child k's six vertex codes in grid coordinates: its corners, then its side midpoints.
    std::array<std::array<int, 2>, 6> code{};
    for (int m = 0; m < 3; ++m) code[m] = {2 * kPieceParam[kChildPiece[k][m]][0], 2 * kPieceParam[kChildPiece[k][m]][1]};
    for (int m = 0; m < 3; ++m)
      code[3 + m] = {(code[m][0] + code[(m + 1) % 3][0]) / 2, (code[m][1] + code[(m + 1) % 3][1]) / 2};
    for (int m = 0; m < 3; ++m) g.childMid[k][m] = gridVertex(code[3 + m][0], code[3 + m][1]);
    for (int j = 0; j < 4; ++j)
      for (int m = 0; m < 3; ++m) {
        const auto& c = code[kChildPiece[j][m]];
        g.cell[4 * k + j][m] = gridVertex(c[0], c[1]);
      }
  }
  return g;
}();

/// The cells of a list of crack-free pieces (pieceDistanceBounds; defined in the .cpp).
struct PieceComplex;

/// Certified enclosure of x - T_Q over piece Q of a patch (T_Q the affine map of Q's
/// parameter triangle onto the triangle through the limit points position[q[i]]) from
/// the certified enclosures of the patch's four children (x - T_c over child c, triangle
/// order). On child c, x - T_Q = (x - T_c) - (T_Q - T_c), and T_Q - T_c is affine there
/// with the values T_Q(w) - x(w) at c's corners w (T_Q extended affinely, x(w) = T_c(w)),
/// so per coordinate it lies in the hull of those three values; the norm is the smaller
/// of the per-coordinate form and |x - T_c| + max_w |T_Q(w) - x(w)| (triangle inequality,
/// convexity of the norm). Over Q: the union over the children that overlap Q. `position`:
/// limit points of the six vertex codes (only those of Q and of overlapping children's
/// corners are read). Round-to-nearest in these few operations: errors of a few ulps of
/// patch-sized values, covered by `slack` (file comment), which is added to every result.
/// O(1): 4 children x 3 corners.
///
/// `slideMidpoints` (only for Q = kWholePiece): the distance form instead, an enclosure of
/// x - T o phi for a homeomorphism phi of the patch's parameter triangle D onto itself.
/// Any such phi bounds the two-sided distance between the limit piece x(D) and the output
/// triangle T(D) by sup |x - T o phi|: each limit point x(u) is that close to the output
/// point T(phi(u)), each output point T(w) to the limit point x(phi^-1(w)). Here phi is
/// affine on each child, fixes the corners and moves the midpoint m_k of side k along that
/// side, phi(m_k) = m_k + s_k (c_{k+1} - c_k) with |s_k| <= 1/4. Then every child's image
/// is a positively oriented triangle in D (a corner child keeps its corner and gets one
/// point inside each of its two sides; the middle child one point inside each side of D)
/// and phi maps each side of D monotonically onto itself, so by the degree argument every
/// point of D has exactly one preimage and no point outside has one: phi is a
/// homeomorphism of D. On child c, T o phi is affine, so the argument above holds with
/// T o phi for T_Q: its value at m_k is T(m_k) + s_k (X_{k+1} - X_k) (X the corners). s_k
/// minimizes that shift's length, i.e. takes out the along-side part of the midpoint's
/// offset from T (the tangential error that a parametric bound pays for), clamped to
/// 1/4; any double s_k in range defines a valid phi, so only the rounding of the two extra
/// operations per midpoint enters, within the slack like the rest. A piece needs its own
/// phi (its sides are not the patch's: pieceDistanceBounds), and children inside a
/// lookahead must not use one either: their phi would not agree on the sides they share.
PatchBound boundFromChildren(const std::array<PatchBound, 4>& childBound, const std::array<Vec3d, 6>& position,
                             const Piece& q, double slack, bool slideMidpoints = false);

/// boundFromChildren's norm for children bounded by norms only (|x - T_c| <= childNorm[c]),
/// where its per-coordinate form never wins: over Q, the largest over the children c that
/// overlap Q of childNorm[c] + max over c's corners w of |x(w) - T_Q(w)|. Written with the
/// offsets of the side midpoints from the linear interpolant T of the patch's corners,
/// midpointOffset[k] = x(m_k) - T(m_k) (zero at the corners): T_Q - T is affine, so
/// x(w) - T_Q(w) = e_w - sum_i lambda_i(w) e_{Q_i} with lambda the barycentric coordinates
/// of w in Q. The same value as boundFromChildren's up to a few ulps of rounding, within
/// `slack`, which is added; inf for a NaN. For one patch refined at many eps (whole input
/// faces of the tiled refiner): the offsets are computed once, each piece is then a few
/// dozen flops and no limit points. O(1).
double pieceNormFromChildren(const std::array<double, 4>& childNorm, const std::array<Vec3d, 3>& midpointOffset,
                             const Piece& q, double slack);

/// The distance form (see boundFromChildren) on the grid of the sixteen grandchildren:
/// phi affine on each grandchild, corners fixed, the three vertices inside each side slid
/// along it by s (|s| <= 1/10 of the side, so they stay in order inside it), the three
/// interior vertices moved freely in the parameter plane. Every image cell is checked to
/// be positively oriented (with a margin far above the rounding of the check); then phi
/// maps the boundary monotonically onto itself and is a homeomorphism of D by the same
/// degree argument. Each move is the least-squares one that takes out the in-plane part of
/// the vertex's offset from T (only the along-side part on a side), scaled back by halves
/// until all cells pass (at worst to no move, the parametric grid). Unlike one level of
/// children, the interior vertices' tangential offset costs nothing. `grandBound[k][j]`:
/// the certified enclosure of x - T_g over grandchild j of triangle child k; `position`:
/// the limit points of the grid vertices. O(1): 16 cells.
PatchBound gridDistanceBound(const std::array<std::array<PatchBound, 4>, 4>& grandBound,
                             const std::array<Vec3d, 15>& position, double slack);

/// The distance form of each piece (see boundFromChildren): a homeomorphism phi of the leaf's
/// parameter triangle that maps every piece onto itself, affine on the cells of the
/// complex, bounds the two-sided distance between the limit over piece Q and Q's output
/// triangle by sup over Q of |x - M_Q o phi|, and on a cell of child c, x - M_Q o phi =
/// (x - T_c) - (M_Q o phi - T_c) with the second part affine (its values at the cell's
/// corners). phi fixes the pieces' corners, slides the points on their sides along them and
/// moves the free ones by the least-squares step toward T_c; every image cell is checked
/// positively oriented (margin 1e-9 against doubled areas of at least 1/32), the moves
/// halved until they are; with the slides in order along every side, phi maps each piece's
/// boundary monotonically onto itself and is a homeomorphism of each piece (degree
/// argument). `cellBound`: the parametric enclosures of the complex's base cells (the
/// children or the sixteen grandchildren, PieceComplex::base, as pieceComplexFor's level);
/// `basePosition`: the limit points at their corners (the six vertex codes, or the fifteen
/// grid vertices of kGrid); `position`: the output vertices of the six vertex codes. Out:
/// per piece, the enclosure (components along the world axes). O(cells).
void pieceDistanceBounds(const PieceComplex& complex, const std::array<Piece, 4>& piece, int count,
                         std::span<const PatchBound> cellBound, std::span<const Vec3d> basePosition,
                         const std::array<Vec3d, 6>& position, double slack, std::array<PatchBound, 4>& out);

/// The complex of a piece list that boundPieces makes (one finer side k: 2 pieces; two: the
/// corner cut and either diagonal of the quad), built once per process; nullptr for any
/// other list (none is made today; its pieces then keep parametric bounds). `level` 1: cut
/// from the children, 2: from the sixteen grandchildren. Thread-safe (static
/// initialization). O(number of configurations).
const PieceComplex* pieceComplexFor(const std::array<Piece, 4>& piece, int count, int level);

/// Test hook for the two versions of the cells' union that the bounds above share (portable
/// scalar code, and AVX where the CPU has it, chosen once per process): the union of
/// `cells`, cell c shifted by the hull of shifts[c], by the portable code ([0]) and by the
/// AVX code ([1]; the portable code again without AVX). They must agree bit for bit.
std::array<PatchBound, 2> cellUnionBothWays(std::span<const PatchBound> cells,
                                            std::span<const std::array<Vec3d, 3>> shifts, double slack);

/// Both a and b enclose the same error vector: their intersection per coordinate, and
/// the smallest of the two norms and the norm of the intersected magnitudes (rounded to
/// nearest plus `slack`, as in boundFromChildren). A bound with a NaN component or norm
/// (an overflowed net) is ignored: the other one is returned, or the whole space if both are.
PatchBound intersectBounds(const PatchBound& a, const PatchBound& b, double slack);

}  // namespace loopbound::refine::detail
