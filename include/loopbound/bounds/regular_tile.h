// A-priori bounds and grid evaluation for regular patches (docs/design/regular-tiles.md):
// the building blocks of a tile, a regular patch output as a uniform grid at one depth
// instead of a quadtree of 4^k leaves (issue 4's throughput).
//
// A regular Loop patch (three valence-6 corners, no tags) is one quartic: the three-direction
// box spline M_222 of its 12 control points, in the lattice coordinates (a, b) of its net
// (v0 = (0, 0), v1 = (1, 0), v2 = (0, 1): Bfr's (u, v) of the patch). For a lattice direction
// e (e1 = (1, 0), e2 = (0, 1), e3 = e2 - e1), which the box spline has twice,
//     D_e^2 x = sum_alpha (c_alpha - 2 c_{alpha-e} + c_{alpha-2e}) M'(. - alpha),
// M' = the box spline without those two directions, non-negative with partition of unity.
// On the patch's triangle exactly four alpha have M' non-zero, and their triples are the four
// complete triples of the 12-point net along e (checked by tests/test_regular_tiles.cpp from
// the supports). So |D_e^2 x| <= M_e, the largest second difference of the net along e.
//
// For w = a e1 + b e2, D_w^2 = (a^2 + ab) D_1^2 + (b^2 + ab) D_2^2 - ab D_3^2, and linear
// interpolation on any triangle tau with corners v_i errs at p by sum_i lambda_i R_i (Taylor
// from p to v_i, |R_i| <= 1/2 sup |D^2_{v_i - p} x| on tau). Hence for every p in tau
//     |x(p) - L_tau(p)| <= phi_tau(M),   phi_tau(M) = max_p 1/2 sum_i lambda_i(p) B(v_i - p),
//     B(a, b) = |a^2 + ab| M_1 + |b^2 + ab| M_2 + |ab| M_3,
// with L_tau the linear interpolant of the exact limit points at tau's corners. phi scales by
// h^2 with tau: a cell (an up or down triangle of the grid of depth k, h = 2^-k) has
// phi_cell(M) / 4^k, a crack-free piece of a cell (Fig. 6: halves and corners cut at side
// midpoints, refine/composite_bounds.h) phi_piece(M) / 4^k. phi is convex and positively
// homogeneous in M, so its values on a grid of directions, certified once by interval branch
// and bound (maximumInterpolationFactor), bound it everywhere by linear interpolation
// (interpolationConstant).
//
// Everything here bounds the patch of the net it is given (exact limit points); a caller that
// computes nets or grid positions in floating point adds its round-off slack, as the refiner
// does for its nets (refine/adaptive.cpp, "Round-off").
#pragma once

#include <array>
#include <cstddef>
#include <span>
#include <vector>

#include "loopbound/core/types.h"

namespace loopbound::bounds {

/// Deepest tile grid with precomputed weights (4^8 = 65,536 triangles per tile).
inline constexpr int kMaxTileDepth = 8;

/// The triangle shapes an a-priori bound is given for: a grid cell, or any crack-free piece of
/// one (the largest over the pieces of piecesOneFinerSide and piecesTwoFinerSides).
enum class TileShape : std::uint8_t { Cell, Piece };

/// Certified upper bounds of the largest second differences of a regular net (canonical
/// order, tables.h) along e1, e2, e3 = e2 - e1: M_d >= max |c(p + e_d) - 2 c(p) + c(p - e_d)|
/// (Euclidean norm) over the net's four complete triples along e_d. Outward rounded; a
/// non-finite net gives +inf. O(1): 12 triples.
std::array<double, 3> secondDifferenceBounds(const Vec3d* net);

/// Certified upper bound of phi_tau(M) (header comment) for the triangle `corners` in lattice
/// coordinates and M >= 0, by branch and bound over p with interval arithmetic
/// (core/certified.h): sub-triangles of tau are refined until the largest upper bound of a
/// live one is within `relativeTolerance` of the best value sampled. The result is >= the
/// maximum and at most (1 + relativeTolerance) times it (to rounding). The bound of a
/// sub-triangle is first order in its size, so the cost grows quickly: about 3 ms at 1e-2,
/// 35 ms at 1e-3, 0.4 s at 1e-4 for a cell; meant for building tables and for tests.
double maximumInterpolationFactor(const std::array<Vec2d, 3>& corners, const std::array<double, 3>& m,
                                  double relativeTolerance);

/// Certified upper bound of phi(M) for a unit cell or the largest of its crack-free pieces:
/// linear interpolation of maximumInterpolationFactor on a grid of 45 directions (M / |M|_1
/// on the simplex, 8 intervals per side; generated tables, src/bounds/generated/
/// tile_constants.cpp, by loopbound_gen_tile_constants at relative tolerance 1e-3). phi is
/// convex and positively homogeneous, so the interpolant bounds it. O(1), about 20 flops.
/// Measured at most 1.006 (cells) and 1.030 (pieces) times the sampled maximum (tests). +inf
/// if some M is not finite; M must be >= 0.
double interpolationConstant(TileShape shape, const std::array<double, 3>& m);

/// The a-priori bound of a regular patch: for every cell tau of its depth-k grid and every
/// point p of tau, |x(p) - L_tau(p)| <= cell / 4^k; for every crack-free piece of such a cell,
/// <= piece / 4^k (exact limit points of this net at the corners).
struct RegularTileBound {
  double cell = 0.0;
  double piece = 0.0;
  /// The bound of depth k for the shape (an exact scaling by 4^-k). O(1).
  [[nodiscard]] double atDepth(TileShape shape, int depth) const;
  /// The smallest depth k <= maxDepth whose cell bound is <= eps, or -1 if there is none.
  [[nodiscard]] int depthFor(double eps, int maxDepth = kMaxTileDepth) const;
};

/// secondDifferenceBounds then interpolationConstant for both shapes. O(1), about 200 flops.
RegularTileBound regularTileBound(const Vec3d* net);

/// regularTileBound of several nets: out[b] = regularTileBound(nets[b]), bit for bit. Four at
/// a time in the lanes of AVX2 vectors where the CPU has them (the same operations in the
/// same order; two or three left over fill a padded four), else one by one: on the
/// development VM about 25 ns per net against 80 through regularTileBound. For the regular
/// faces of a level and the three tiles of each ring of a fan's chain, which every new pose
/// bounds again (TileRefiner::setPositions). An empty span is allowed; `out` must hold
/// nets.size() bounds.
void regularTileBounds(std::span<const Vec3d* const> nets, RegularTileBound* out);

/// The limit points of the depth-k grid of a patch with at most one extraordinary corner
/// (valence n at v0; n = 6 regular) as weights of its n + 6 control points: vertex (i, j),
/// i + j <= N = 2^k, at lattice (i / N, j / N) (barycentric (1 - (i + j) / N, i / N, j / N)
/// of v0, v1, v2), index tileVertex(k, i, j) (j outer, as verify/osd_reference.h's
/// dyadicGridCoords). Built on first use per (valence, depth) from the Loop stencils
/// (PatchStencils: k levels of child nets of the unit nets, then corner limits; the
/// extraordinary corner's own weights are its limit mask), cached, thread-safe; regular
/// weights of depth > 2 by quartic interpolation of those of depth 2 (the regular patch is
/// one quartic; depth 8 in about 3 ms instead of 50). The weights are the limit basis
/// functions' values: non-negative and summing to 1 up to a few ulp. Memory: (n + 6) doubles
/// per vertex (depth 8, n = 6: 3.2 MB).
class TileWeights {
 public:
  /// Precondition kMinValence <= valence <= kMaxValence, 0 <= depth <= kMaxTileDepth.
  static const TileWeights& get(int valence, int depth);

  [[nodiscard]] int valence() const { return valence_; }
  [[nodiscard]] int depth() const { return depth_; }
  [[nodiscard]] int numControlPoints() const { return valence_ + 6; }
  [[nodiscard]] std::size_t numVertices() const { return weights_.size() / static_cast<std::size_t>(valence_ + 6); }
  /// numControlPoints() weights per vertex, in canonical net order.
  [[nodiscard]] std::span<const double> weights() const { return weights_; }

  /// Limit positions of all grid vertices from the net: out[v] = sum_m w[v][m] net[m]
  /// (3 (n + 6) multiply-adds per vertex). `out` must hold numVertices() points.
  void evaluate(const Vec3d* net, Vec3d* out) const;
  /// The limit position of one grid vertex. O(n).
  [[nodiscard]] Vec3d evaluateVertex(const Vec3d* net, std::size_t vertex) const;
  /// *out[k] = evaluateVertex(net, vertex[k]) for every k (the same bits), four vertices at a
  /// time: one vertex's sum is a chain of dependent additions, four independent ones overlap
  /// in the CPU (about 1.5x faster per vertex). Precondition: the spans have equal sizes.
  void evaluateVertices(const Vec3d* net, std::span<const std::size_t> vertex, std::span<Vec3d* const> out) const;
  /// The same into consecutive outputs: out[k] = evaluateVertex(net, vertex[k]) (the same
  /// bits). Precondition: `out` holds vertex.size() points.
  void evaluateVertices(const Vec3d* net, std::span<const std::size_t> vertex, Vec3d* out) const;

 private:
  TileWeights(int valence, int depth);
  int valence_;
  int depth_;
  std::vector<double> weights_;
};

/// The limit tangents of a regular patch at the vertices of its depth-k grid, as weights of
/// its 12 control points: per vertex the derivatives along v0 -> v1 (d/du) and v0 -> v2
/// (d/dv) of the patch over the unit parameter triangle. A regular patch is one quartic, so
/// each position weight is one too, fixed by its values at the 15 points of the depth-2 grid
/// (TileWeights::get(6, 2)); the tangents are the derivatives of that Lagrange form, exact up
/// to rounding at every depth. d/du x d/dv is the limit normal, outward for a counter-
/// clockwise net (unnormalized). Built on first use per depth, cached, thread-safe.
class RegularTangentWeights {
 public:
  /// Precondition 0 <= depth <= kMaxTileDepth.
  static const RegularTangentWeights& get(int depth);
  [[nodiscard]] int depth() const { return depth_; }
  /// The unnormalized limit normal at grid vertex `vertex` (tileVertex order) of the regular
  /// patch with control points `net`. 72 multiply-adds and a cross product.
  [[nodiscard]] Vec3d normal(const Vec3d* net, std::size_t vertex) const;
  /// The two tangents (d/du, d/dv) at grid vertex `vertex`.
  [[nodiscard]] std::array<Vec3d, 2> tangents(const Vec3d* net, std::size_t vertex) const;

 private:
  explicit RegularTangentWeights(int depth);
  int depth_;
  std::vector<double> weights_;  ///< per vertex 12 weights of d/du, then 12 of d/dv
};

/// Index of grid vertex (i, j) of depth k: j (2^k + 1) - j (j - 1) / 2 + i. O(1).
constexpr std::size_t tileVertex(int depth, int i, int j) {
  const std::size_t n = std::size_t{1} << depth, jj = static_cast<std::size_t>(j);
  return jj * (n + 1) - jj * (jj - 1) / 2 + static_cast<std::size_t>(i);
}

}  // namespace loopbound::bounds
