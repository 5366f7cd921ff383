// Certified per-valence tables (Wu & Peters Sec. 2.1, 3; ../shared/PAPER.md): the math shared by
// the generator (tools/gen_tables), the tests and, later, on-demand computation in the library.
//
// What is computed, for one valence n and parametrization (conventions of bounds/tables.h):
//   for every basis function b_i (i < n + 6) a certified enclosure [min, max] of b_i - L_i over
//   the whole parameter triangle, and the same for both components of p - P.
//
// How (every claim below is checked by tests/test_tables.cpp):
//  * The patch net is subdivided K times towards v0 with the (n+6)x(n+6) child-0 stencil. At each
//    step the other three children are regular patches (three valence-6 corners); their
//    12-point nets are exact quartic box-spline pieces whose 15 Bezier coefficients are an exact
//    rational 15x12 matrix applied to the net (derived here by exact interpolation at the 15
//    points (i/4, j/4), tested against OpenSubdiv). By the convex-hull property the Bezier
//    coefficients of b_i - L_i (L_i is linear: its coefficients are its values at the Bezier
//    abscissae) enclose its range; best-first midpoint subdivision of the Bezier pieces tightens
//    the enclosure until it is within a relative tolerance of the largest exact value found.
//  * What is left after K steps is a corner patch of size 2^-K: Loop's weights are
//    nonnegative, so its values lie in the convex hull of its n + 6 net values, and L_i over it
//    lies between its values at the tail's three corners.
//  * n = 6: the patch itself is one box-spline piece (no ring, no tail).
//  * b_i depends only on the parameter triangle, not on the layout: the layout (k_n) enters
//    only s_i, t_i and the planar term p - P, so both parametrizations share b_i - L_i.
//  * Arithmetic: outward-rounded Interval (core/certified.h) from the layout coordinates
//    (cos/sin enclosed with a proven margin) through the stencils, the Bezier conversion and
//    subdivision to the final min/max. Matrices are never multiplied: interval vectors of net
//    values are pushed through point stencils, so widths grow additively (measured: ~1e-15).
#pragma once

#include <array>
#include <utility>
#include <vector>

#include "loopbound/bounds/tables.h"
#include "loopbound/core/certified.h"

namespace loopbound::bounds::detail {

// ---- certified scalar helpers ----------------------------------------------------------------

/// Enclosure of a / b for b > 0 (precondition b.lo > 0). O(1).
Interval divide(Interval a, Interval b);
/// Enclosures of cos(2 pi num / den) and sin(2 pi num / den), den > 0. The double argument
/// carries <= 3 eps relative error and libm's cos/sin <= 1 ulp; both are covered by a margin
/// (cos and sin are 1-Lipschitz). O(1).
Interval cosTwoPiFraction(int num, int den);
Interval sinTwoPiFraction(int num, int den);

struct IntervalPoint2 {
  Interval x;
  Interval y;
};

// ---- layout (tables.h conventions) -----------------------------------------------------------

/// Canonical net index of v0's ring neighbour m (0-based, counter-clockwise from v1; taken
/// mod n): 0 -> v1, 1 -> v2, m >= 2 -> v(m + 6). O(1).
int ringIndex(int valence, int m);

/// The layout's k_n (Exact: (7 - 6c^2)/(1 + 2c^2), c = cos(pi/n); Uniform: 1), certified.
Interval layoutK(Parametrization param, int valence);

/// Domain positions v_0..v_(n+5) (Sec. 3.1, Fig. 3), certified. O(n).
std::vector<IntervalPoint2> domainLayout(Parametrization param, int valence);

/// The same layout in long double (closed forms, error ~1e-18): the source of the nearest
/// doubles stored in the tables (domain, s, t, k), which are data, not bounds. O(n).
std::vector<std::array<long double, 2>> domainLayoutLong(Parametrization param, int valence);
long double layoutKLong(Parametrization param, int valence);
/// Nearest double, with rounding residues of exact zeros (|x| < 1e-15) mapped to 0.
double nearestDouble(long double x);

// ---- Loop's rules as certified weights --------------------------------------------------------

/// OpenSubdiv's smooth Loop weights (subdiv/loop_rules.h) as enclosures of the exact values:
/// vertex rule center/ring, limit mask center/ring. Exact for n = 6. O(1).
struct LoopWeights {
  Interval vertexCenter;
  Interval vertexRing;
  Interval limitCenter;
  Interval limitRing;
};
LoopWeights loopWeights(int valence);

/// One row of a stencil: sum of weight * net[index]; indices are distinct.
using StencilRow = std::vector<std::pair<int, Interval>>;
using Stencil = std::vector<StencilRow>;

/// Rows computing canonical child c's net from its parent's (patch.h child convention):
/// c = 0: n + 6 rows (valence-n child at v0); c = 1, 2, 3: 12 rows (regular children).
/// Stencils of the edge/vertex points (derived in table_math.cpp): child 0 uses v0's vertex
/// point, the n edge points at v0, the vertex points of v1, v2 and the edge points of v1v2,
/// v1-v(n+5), v2-v8. O(n) to build.
Stencil childStencil(int valence, int child);

/// Limit masks of the patch corners v0 (valence n), v1, v2 (valence 6) as rows over the net.
std::array<StencilRow, 3> cornerLimitRows(int valence);

/// Applies `stencil` to a column-major-by-point net: `in` has stencil-input points x `columns`
/// values (point p, column c at p * columns + c); `out` gets stencil.size() x columns.
void applyStencil(const Stencil& stencil, const std::vector<Interval>& in, int columns,
                  std::vector<Interval>& out);

// ---- quartic Bezier triangles ------------------------------------------------------------------

inline constexpr int kBezierDegree = 4;
inline constexpr int kBezierCoefficients = 15;

/// Exponents (i, j, k) of corners (P0, P1, P2), i + j + k = 4, of Bezier coefficient `index`;
/// coefficient 0 is (4,0,0), 10 is (0,4,0), 14 is (0,0,4).
std::array<int, 3> bezierExponents(int index);
int bezierIndex(int i, int j, int k);
inline constexpr std::array<int, 3> kBezierCornerIndex = {0, 10, 14};

/// Exact Bezier form of the regular (n = 6) Loop patch: coefficient r of the piece with net
/// y (12 points, tables.h order, corners v0, v1, v2) is (sum_m numerator[r][m] y_m) /
/// denominator. Derived once by exact interpolation of limit values at the 15 points
/// (a/4, b/4, c/4) and verified in exact integer arithmetic (LOOPBOUND_CHECK).
inline constexpr int kRegularNetPoints = 12;
struct BoxSplineBezier {
  int denominator = 1;
  std::array<std::array<int, kRegularNetPoints>, kBezierCoefficients> numerator{};
};
const BoxSplineBezier& boxSplineBezier();

/// Whether the planar term p - P of the regular patch vanishes identically for the layout
/// with these stored coordinates (12 points): they are exactly F(lambda_i) for integer
/// lattice points lambda_i and one linear map F, and the patch reproduces the lattice
/// (checked exactly on its Bezier form). computeValenceBounds then writes [0, 0] for n = 6.
bool regularPlanarTermVanishes(const std::vector<double>& domainU, const std::vector<double>& domainV);

using BezierNet = std::array<Interval, kBezierCoefficients>;

/// Certified Bezier coefficients of the sub-triangle with corners p0, p1, p2 (barycentric in
/// the net's triangle), by blossoming. O(35 * 15) interval operations.
BezierNet subTriangle(const BezierNet& net, const std::array<std::array<double, 3>, 3>& corners);
/// The four midpoint children (patch.h child convention). O(4 * 35 * 15).
std::array<BezierNet, 4> splitBezier(const BezierNet& net);
/// Value at barycentric point u (de Casteljau, certified). O(20 * 3).
Interval evaluateBezier(const BezierNet& net, const std::array<double, 3>& u);

// ---- the tables -----------------------------------------------------------------------------------

struct TableSettings {
  int ringLevels = 60;               ///< K: subdivision steps towards v0 before the tail
  int maxBezierDepth = 14;           ///< cap of the best-first Bezier subdivision per piece
  double relativeTolerance = 5e-4;   ///< stop when upper - (largest exact value) <= tol * width
  double absoluteTolerance = 1e-14;  ///< floor of that tolerance
  long maxPiecesPerColumn = 200000;  ///< work cap per column and side (stopping stays sound)
  bool regularAsOnePiece = true;     ///< n = 6: one Bezier piece (false: the generic ring route)
};

/// Everything the generator writes for one (param, valence), plus diagnostics.
struct ValenceBounds {
  Parametrization param = Parametrization::Exact;
  int valence = 0;
  Interval k;
  double kNearest = 0.0;
  std::vector<double> domainU, domainV, s, t;  ///< nearest doubles of the exact values
  std::vector<Interval> deviation;  ///< certified [min, max] of b_i - L_i, i < n + 6
  std::array<Interval, 2> planar{};  ///< certified [min, max] of (p - P)_u, (p - P)_v
  // Diagnostics (not certified): hull of lower bounds of exact values found (a sampled range,
  // inside the true range), the widest interval met, tail size, work done.
  std::vector<Interval> sampled;
  std::array<Interval, 2> planarSampled{};
  double maxCoefficientWidth = 0.0;
  double tailSpread = 0.0;  ///< max over columns of the tail enclosure width
  long bezierPieces = 0;
};

/// Certified tables of one valence (kMinValence..kMaxValence). O(K n^2 + pieces). Pure.
ValenceBounds computeValenceBounds(Parametrization param, int valence,
                                   const TableSettings& settings = {});

}  // namespace loopbound::bounds::detail
