// Certified bounds from the cells' enclosures: composite_bounds.h.
#include "refine/composite_bounds.h"

#include <algorithm>
#include <bit>
#include <cstddef>
#include <cmath>
#include <initializer_list>
#include <limits>
#include <utility>
#include <vector>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif

#include "loopbound/core/certified.h"
#include "loopbound/core/expected.h"

namespace loopbound::refine::detail {

namespace {

/// Twice the signed area of the parameter triangle a, b, c (exact integers).
constexpr int doubledArea(const std::array<int, 2>& a, const std::array<int, 2>& b, const std::array<int, 2>& c) {
  return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
}

/// Whether pieces a and b overlap with positive area (separating axes, exact).
constexpr bool piecesOverlap(const Piece& a, const Piece& b) {
  for (const Piece* t : {&a, &b}) {
    for (int e = 0; e < 3; ++e) {
      const auto& p = kPieceParam[(*t)[e]];
      const auto& r = kPieceParam[(*t)[(e + 1) % 3]];
      const int nx = -(r[1] - p[1]), ny = r[0] - p[0];
      int minA = INT32_MAX, maxA = INT32_MIN, minB = INT32_MAX, maxB = INT32_MIN;
      for (int i = 0; i < 3; ++i) {
        const int da = nx * kPieceParam[a[i]][0] + ny * kPieceParam[a[i]][1];
        const int db = nx * kPieceParam[b[i]][0] + ny * kPieceParam[b[i]][1];
        minA = std::min(minA, da), maxA = std::max(maxA, da);
        minB = std::min(minB, db), maxB = std::max(maxB, db);
      }
      if (maxA <= minB || maxB <= minA) return false;
    }
  }
  return true;
}

/// Bit c set: child c overlaps the piece with vertex codes (a, b, c) at index 36 a + 6 b + c.
/// A compile-time table, so boundFromChildren does no geometry at run time.
constexpr std::array<std::uint8_t, 216> kChildOverlapMask = [] {
  std::array<std::uint8_t, 216> mask{};
  for (int a = 0; a < 6; ++a)
    for (int b = 0; b < 6; ++b)
      for (int c = 0; c < 6; ++c) {
        const Piece q{static_cast<std::uint8_t>(a), static_cast<std::uint8_t>(b), static_cast<std::uint8_t>(c)};
        if (doubledArea(kPieceParam[a], kPieceParam[b], kPieceParam[c]) == 0) continue;  // not a piece
        for (int child = 0; child < 4; ++child)
          if (piecesOverlap(q, kChildPiece[child])) mask[36 * a + 6 * b + c] |= static_cast<std::uint8_t>(1 << child);
      }
  return mask;
}();

/// Barycentric coordinates of each vertex code w with respect to the piece with codes
/// (a, b, c): kPieceWeight[36 a + 6 b + c][w] (zero for degenerate code triples). Small
/// integers over a doubled area of 1, 2 or 4, so the doubles are exact: the same values
/// boundFromChildren would compute, at compile time.
constexpr std::array<std::array<std::array<double, 3>, 6>, 216> kPieceWeight = [] {
  std::array<std::array<std::array<double, 3>, 6>, 216> weight{};
  for (int a = 0; a < 6; ++a)
    for (int b = 0; b < 6; ++b)
      for (int c = 0; c < 6; ++c) {
        const auto &p0 = kPieceParam[a], &p1 = kPieceParam[b], &p2 = kPieceParam[c];
        const int area = doubledArea(p0, p1, p2);
        if (area == 0) continue;
        for (int w = 0; w < 6; ++w) {
          const auto& x = kPieceParam[w];
          weight[36 * a + 6 * b + c][w] = {double(doubledArea(x, p1, p2)) / area,
                                           double(doubledArea(p0, x, p2)) / area,
                                           double(doubledArea(p0, p1, x)) / area};
        }
      }
  return weight;
}();

/// |shift[v]| for the first n vertices: the square root of glm::dot, once per vertex (a
/// vertex is a corner of up to six cells). sqrt is monotone and correctly rounded, so the
/// largest of a cell's three lengths is the root of its largest squared length, bit for
/// bit. O(n).
template <std::size_t N>
void shiftLengths(const std::array<Vec3d, N>& shift, std::size_t n, std::array<double, N>& length) {
  for (std::size_t v = 0; v < n; ++v) length[v] = std::sqrt(glm::dot(shift[v], shift[v]));
}

/// The bound that says nothing: every component [-inf, inf], norm inf (a NaN enclosure).
PatchBound unknownBound() {
  PatchBound unknown;
  for (Interval& c : unknown.component) c = Interval(-kInfinity, kInfinity);
  unknown.norm = kInfinity;
  return unknown;
}

/// Lanes 0..2 of the composite's vectors hold the coordinates x, z, y: the order in which
/// AVX unpacks a PatchBound's three (lo, hi) pairs (CellUnion::addAvx).
constexpr std::array<int, 3> kLaneOf{0, 2, 1};

/// AVX (not AVX2) on this CPU, once per process.
bool haveAvx() {
#if defined(__x86_64__) || defined(__i386__)
  static const bool avx = [] {
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx") != 0;
  }();
  return avx;
#else
  return false;
#endif
}

/// The union of cells' contributions to a composite bound: cell c's certified enclosure of
/// x - T_c, shifted by the hull of the affine shift's values at its three corners, into the
/// per-coordinate union; the norm is per cell the smaller of the per-coordinate form and
/// |x - T_c| + the largest corner shift (triangle inequality, convexity of the norm), and
/// over the union the largest of them plus the slack, rounded up once at the end (addUp is
/// monotone, so that is the largest of the cells' rounded norms). NaN anywhere gives an
/// infinite norm, never a smaller one. O(1) per cell. Two versions, the same operations in
/// the same order, so the same bits: portable scalar code, and AVX with the three
/// coordinates in lanes (no FMA, so nothing is contracted), a third of the instructions.
class CellUnion {
 public:
  /// One cell by addAvx (avx) or addPortable; `maxLength` the largest of |s0|, |s1|, |s2|.
  void addWith(bool avx, const PatchBound& cell, const Vec3d& s0, const Vec3d& s1, const Vec3d& s2,
               double maxLength, double slack) {
    if (avx)
      addAvx(cell, s0, s1, s2, maxLength, slack);
    else
      addPortable(cell, s0, s1, s2, maxLength, slack);
  }
  /// Cell `cell` with corners `corner` (indices into the vertices' shifts and their lengths,
  /// shiftLengths), by the version this CPU takes.
  template <class Corners>
  void add(const PatchBound& cell, const Corners& corner, const Vec3d* shift, const double* length, double slack) {
    addWith(haveAvx(), cell, shift[corner[0]], shift[corner[1]], shift[corner[2]],
            std::max({length[corner[0]], length[corner[1]], length[corner[2]]}), slack);
  }
  /// The union's bound: no cell gives the empty union with norm 0; a NaN cell the whole
  /// space (its components too, since intersectBounds takes norms from components).
  PatchBound bound(double slack) const {
    if (nan_) return unknownBound();
    PatchBound out;
    for (int d = 0; d < 3; ++d) out.component[d] = Interval(lo_[kLaneOf[d]], hi_[kLaneOf[d]]);
    out.norm = any_ ? addUp(largest_, slack) : 0.0;
    return out;
  }

 private:
  [[gnu::always_inline]] void finishCell(double sum, bool nanLanes, const PatchBound& cell, double maxLength) {
    const double norm = std::min(std::sqrt(sum), cell.norm + maxLength);
    largest_ = std::max(largest_, norm);
    nan_ |= std::isnan(norm) || nanLanes;
    any_ = true;
  }
  void addPortable(const PatchBound& cell, const Vec3d& s0, const Vec3d& s1, const Vec3d& s2, double maxLength,
                   double slack) {
    double sum = 0.0, widths = 0.0;
    for (int d = 0; d < 3; ++d) {
      const double shiftLo = std::min({s0[d], s1[d], s2[d]});
      const double shiftHi = std::max({s0[d], s1[d], s2[d]});
      const double lo = cell.component[d].lo - shiftHi;
      const double hi = cell.component[d].hi - shiftLo;
      const int lane = kLaneOf[d];
      lo_[lane] = std::min(lo_[lane], lo - slack);
      hi_[lane] = std::max(hi_[lane], hi + slack);
      const double mag = std::max(std::fabs(lo), std::fabs(hi));
      sum += mag * mag;
      widths += hi - lo;  // NaN if lo or hi is (std::min, std::max and mag may drop a NaN)
    }
    finishCell(sum, std::isnan(widths), cell, maxLength);
  }
#if defined(__x86_64__) || defined(__i386__)
  /// v's coordinates in the lanes x, z, y, 0 (kLaneOf).
  [[gnu::target("avx"), gnu::always_inline]] static __m256d lanesOf(const Vec3d& v) {
    const __m128d xz = _mm_loadh_pd(_mm_load_sd(&v.x), &v.z);
    return _mm256_insertf128_pd(_mm256_castpd128_pd256(xz), _mm_load_sd(&v.y), 1);
  }
  /// addPortable lane-wise: std::min(a, b) is (b < a) ? b : a, which is _mm256_min_pd(b, a),
  /// and std::max(a, b) is _mm256_max_pd(b, a), NaN and signed zeros included; the sum of
  /// squares is added in the same order (x, y, z).
  [[gnu::target("avx")]] void addAvx(const PatchBound& cell, const Vec3d& s0, const Vec3d& s1, const Vec3d& s2,
                                     double maxLength, double slack) {
    static_assert(sizeof(PatchBound) == 7 * sizeof(double) && offsetof(Interval, hi) == sizeof(double));
    const __m256d a = lanesOf(s0), b = lanesOf(s1), c = lanesOf(s2);
    const __m256d shiftLo = _mm256_min_pd(c, _mm256_min_pd(b, a));
    const __m256d shiftHi = _mm256_max_pd(c, _mm256_max_pd(b, a));
    const __m256d first = _mm256_loadu_pd(&cell.component[0].lo);  // lo0 hi0 lo1 hi1
    const __m256d last = _mm256_insertf128_pd(_mm256_setzero_pd(), _mm_loadu_pd(&cell.component[2].lo), 0);
    const __m256d cellLo = _mm256_unpacklo_pd(first, last);  // lo0 lo2 lo1 0
    const __m256d cellHi = _mm256_unpackhi_pd(first, last);  // hi0 hi2 hi1 0
    const __m256d lo = _mm256_sub_pd(cellLo, shiftHi), hi = _mm256_sub_pd(cellHi, shiftLo);
    const __m256d slackLanes = _mm256_set1_pd(slack);
    _mm256_storeu_pd(lo_, _mm256_min_pd(_mm256_sub_pd(lo, slackLanes), _mm256_loadu_pd(lo_)));
    _mm256_storeu_pd(hi_, _mm256_max_pd(_mm256_add_pd(hi, slackLanes), _mm256_loadu_pd(hi_)));
    const __m256d signBit = _mm256_set1_pd(-0.0);
    const __m256d mag = _mm256_max_pd(_mm256_andnot_pd(signBit, hi), _mm256_andnot_pd(signBit, lo));
    const __m256d square = _mm256_mul_pd(mag, mag);
    const __m128d xz = _mm256_castpd256_pd128(square), y0 = _mm256_extractf128_pd(square, 1);
    const double sum = (_mm_cvtsd_f64(xz) + _mm_cvtsd_f64(y0)) + _mm_cvtsd_f64(_mm_unpackhi_pd(xz, xz));
    const __m256d width = _mm256_sub_pd(hi, lo);
    const bool nanLanes = _mm256_movemask_pd(_mm256_cmp_pd(width, width, _CMP_UNORD_Q)) != 0;
    finishCell(sum, nanLanes, cell, maxLength);
  }
#else
  void addAvx(const PatchBound& cell, const Vec3d& s0, const Vec3d& s1, const Vec3d& s2, double maxLength,
              double slack) {
    addPortable(cell, s0, s1, s2, maxLength, slack);
  }
#endif

  // The union per lane (kLaneOf), lane 3 unused; empty: [+inf, -inf].
  double lo_[4] = {kInfinity, kInfinity, kInfinity, kInfinity};
  double hi_[4] = {-kInfinity, -kInfinity, -kInfinity, -kInfinity};
  double largest_ = 0.0;
  bool any_ = false, nan_ = false;
};

/// The fraction of `side` that best matches `offset` (offset . side / |side|^2): how far
/// to slide a point along that side to take out the along-side part of its offset; 0 for
/// a zero side (and NaN for NaN input, which clampMove turns into 0). O(1).
inline double sideFraction(const Vec3d& offset, const Vec3d& side) {
  const double squared = glm::dot(side, side);
  return squared > 0.0 ? glm::dot(offset, side) / squared : 0.0;
}
/// x clamped to [-limit, limit]; NaN gives 0 (no move: the parametric shift). O(1).
inline double clampMove(double x, double limit) {
  return x >= -limit && x <= limit ? x : x > limit ? limit : x < -limit ? -limit : 0.0;
}
/// delta scaled down so that its largest component is at most `limit`; NaN gives 0. O(1).
inline Vec2d clampMove(Vec2d delta, double limit) {
  const double largest = std::max(std::fabs(delta.x), std::fabs(delta.y));
  if (largest <= limit) return delta;
  return largest > limit ? delta * (limit / largest) : Vec2d(0.0);
}
/// The largest of the scales 1, 1/2, 1/4, 1/8 at which `positiveAt(scale)` (every image cell
/// of the moved vertices positively oriented) holds, else 0 (no move, always valid). At most
/// five calls.
template <class PositiveAt>
double largestValidScale(const PositiveAt& positiveAt) {
  for (double scale = 1.0; scale >= 0.125; scale *= 0.5)
    if (positiveAt(scale)) return scale;
  return 0.0;
}
/// Twice the signed area of the parameter triangle (p0, p1, p2) exceeds the margin 1e-9
/// (far above the few ulps of this computation for parameters in [0, 1]). O(1).
inline bool positivelyOriented(const Vec2d& p0, const Vec2d& p1, const Vec2d& p2) {
  const Vec2d e1 = p1 - p0, e2 = p2 - p0;
  return e1.x * e2.y - e1.y * e2.x > 1e-9;
}

}  // namespace

// boundFromChildren: see composite_bounds.h.
PatchBound boundFromChildren(const std::array<PatchBound, 4>& childBound, const std::array<Vec3d, 6>& position,
                             const Piece& q, double slack, bool slideMidpoints) {
  const std::size_t key = 36 * std::size_t{q[0]} + 6 * std::size_t{q[1]} + q[2];
  const auto& weight = kPieceWeight[key];
  // T_Q(w) - x(w) per vertex code: each child corner is one of the six.
  std::array<Vec3d, 6> shiftOf;
  if (q == kWholePiece) {
    // The common case (lookahead, the distance form, forced faces), without the weights 0
    // and 1: the same values (adding 0 P is exact, up to the sign of a zero sum).
    for (int k = 0; k < 3; ++k) {
      shiftOf[k] = position[k] - position[k];  // 0, or NaN for a NaN position
      shiftOf[3 + k] = 0.5 * position[k] + 0.5 * position[(k + 1) % 3] - position[3 + k];
    }
  } else {
    for (int w = 0; w < 6; ++w) {
      shiftOf[w] = weight[w][0] * position[q[0]] + weight[w][1] * position[q[1]] + weight[w][2] * position[q[2]] -
                   position[w];
    }
  }
  if (slideMidpoints) {
    LOOPBOUND_CHECK(q == kWholePiece);
    for (int k = 0; k < 3; ++k) {
      const Vec3d side = position[(k + 1) % 3] - position[k];
      // NaN (or a zero side) leaves s_k = 0, the parametric shift.
      shiftOf[3 + k] += clampMove(sideFraction(-shiftOf[3 + k], side), 0.25) * side;
    }
  }
  std::array<double, 6> length;
  shiftLengths(shiftOf, 6, length);
  CellUnion cells;
  const unsigned overlapping = kChildOverlapMask[key];
  for (int c = 0; c < 4; ++c) {
    if (!(overlapping & (1u << c))) continue;
    cells.add(childBound[c], kChildPiece[c], shiftOf.data(), length.data(), slack);
  }
  return cells.bound(slack);
}

double pieceNormFromChildren(const std::array<double, 4>& childNorm, const std::array<Vec3d, 3>& midpointOffset,
                             const Piece& q, double slack) {
  const std::size_t key = 36 * std::size_t{q[0]} + 6 * std::size_t{q[1]} + q[2];
  const auto& weight = kPieceWeight[key];
  auto offset = [&](int w) { return w < 3 ? Vec3d(0.0) : midpointOffset[static_cast<std::size_t>(w - 3)]; };
  const std::array<Vec3d, 3> vertexOffset{offset(q[0]), offset(q[1]), offset(q[2])};
  std::array<double, 6> length{};
  for (int w = 0; w < 6; ++w) {
    // At Q's own vertices the shift is exactly 0 (weights 0, 1, 0): left out. A NaN or an
    // infinity there still reaches the other three shifts (0 * NaN and 0 * inf are NaN).
    if (w == q[0] || w == q[1] || w == q[2]) continue;
    const Vec3d shift = weight[w][0] * vertexOffset[0] + weight[w][1] * vertexOffset[1] + weight[w][2] * vertexOffset[2] - offset(w);
    length[w] = std::sqrt(glm::dot(shift, shift));
    if (std::isnan(length[w])) return kInfinity;  // (std::max would drop it)
  }
  double largest = 0.0;
  const unsigned overlapping = kChildOverlapMask[key];
  for (int c = 0; c < 4; ++c) {
    if (!(overlapping & (1u << c))) continue;
    const Piece& corner = kChildPiece[c];
    const double norm = childNorm[c] + std::max({length[corner[0]], length[corner[1]], length[corner[2]]});
    if (std::isnan(norm)) return kInfinity;
    largest = std::max(largest, norm);
  }
  return addUp(largest, slack);
}

namespace {

/// The least-squares (a, b) with a f1 + b f2 closest to r, false when f1, f2 are (nearly)
/// parallel or not finite. Computed after scaling all three by a power of two that brings
/// f1, f2 near 1, so that the products cannot overflow or underflow at any scale and the
/// result is the same, bit for bit, for the inputs scaled by any power of two (as the rest
/// of the refinement: Refine.ExtremeScales*). O(1).
bool leastSquares2(Vec3d f1, Vec3d f2, Vec3d r, double& a, double& b) {
  const double largest = std::max({std::fabs(f1.x), std::fabs(f1.y), std::fabs(f1.z), std::fabs(f2.x),
                                   std::fabs(f2.y), std::fabs(f2.z)});
  if (!(largest > 0.0) || !std::isfinite(largest)) return false;
  // largest = f 2^exponent with f in [1/2, 1) (std::frexp), read off the bits for a normal
  // double; the scaling is one product by 2^-exponent, the same double as std::ldexp (both
  // round correctly) whenever that power is a normal double. The libm calls were 3% of a
  // refinement.
  const auto bits = std::bit_cast<std::uint64_t>(largest);
  int exponent = static_cast<int>((bits >> 52) & 0x7ff) - 1022;
  if (exponent == -1022) std::frexp(largest, &exponent);  // subnormal
  if (exponent >= -1022 && exponent <= 1022) {
    const double scale = std::bit_cast<double>(static_cast<std::uint64_t>(1023 - exponent) << 52);
    for (Vec3d* v : {&f1, &f2, &r}) *v *= scale;
  } else {
    for (Vec3d* v : {&f1, &f2, &r})
      *v = Vec3d(std::ldexp(v->x, -exponent), std::ldexp(v->y, -exponent), std::ldexp(v->z, -exponent));
  }
  const double g11 = glm::dot(f1, f1), g12 = glm::dot(f1, f2), g22 = glm::dot(f2, f2);
  const double det = g11 * g22 - g12 * g12;
  if (!(det > 1e-12 * g11 * g22)) return false;
  const double r1 = glm::dot(f1, r), r2 = glm::dot(f2, r);
  a = (g22 * r1 - g12 * r2) / det;
  b = (g11 * r2 - g12 * r1) / det;
  return std::isfinite(a) && std::isfinite(b);
}

/// Parameters of grid vertex v (kGrid). O(1).
inline Vec2d gridParam(int v) { return Vec2d(kGrid.coord[v][0] / 4.0, kGrid.coord[v][1] / 4.0); }
// The sixteen cells tile the triangle, each positively oriented (twice the area of a cell is
// 1 in grid units, of the triangle 16).
static_assert([] {
  int total = 0;
  for (const auto& c : kGrid.cell) {
    const auto &p = kGrid.coord[c[0]], &q = kGrid.coord[c[1]], &r = kGrid.coord[c[2]];
    const int area = (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]);
    if (area != 1) return false;
    total += area;
  }
  return total == 16;
}());

}  // namespace

// gridDistanceBound: see composite_bounds.h.
PatchBound gridDistanceBound(const std::array<std::array<PatchBound, 4>, 4>& grandBound,
                             const std::array<Vec3d, 15>& position, double slack) {
  const Vec3d x0 = position[gridVertex(0, 0)];
  const Vec3d a1 = position[gridVertex(4, 0)] - x0, a2 = position[gridVertex(0, 4)] - x0;
  auto onT = [&](const Vec2d& p) { return x0 + p.x * a1 + p.y * a2; };
  std::array<Vec2d, 15> move{};
  constexpr double kMaxSlide = 0.1, kMaxMove = 0.1;
  for (int v = 0; v < 15; ++v) {
    const auto [i, j] = kGrid.coord[v];
    if ((i == 0 && j == 0) || (i == 4 && j == 0) || (i == 0 && j == 4)) continue;  // corners stay
    const Vec3d offset = position[v] - onT(gridParam(v));  // x(v) - T(v)
    Vec2d direction(0.0);
    if (j == 0) direction = Vec2d(1.0, 0.0);                // side 0
    else if (i + j == 4) direction = Vec2d(-1.0, 1.0);      // side 1
    else if (i == 0) direction = Vec2d(0.0, -1.0);          // side 2
    if (direction != Vec2d(0.0)) {
      move[v] = clampMove(sideFraction(offset, direction.x * a1 + direction.y * a2), kMaxSlide) * direction;
    } else if (Vec2d delta; leastSquares2(a1, a2, offset, delta.x, delta.y)) {
      // Least squares A delta = offset, A = [a1 a2] the linear part of T in the parameters.
      move[v] = clampMove(delta, kMaxMove);
    }
  }
  // Twice a cell's area is 1/16 unmoved.
  const double scale = largestValidScale([&](double trial) {
    auto image = [&](int v) { return gridParam(v) + trial * move[v]; };
    for (const auto& c : kGrid.cell)
      if (!positivelyOriented(image(c[0]), image(c[1]), image(c[2]))) return false;
    return true;
  });
  // T(phi(v)) - x(v) per vertex.
  std::array<Vec3d, 15> shift;
  for (int v = 0; v < 15; ++v) shift[v] = onT(gridParam(v) + scale * move[v]) - position[v];
  std::array<double, 15> length;
  shiftLengths(shift, 15, length);
  CellUnion cells;
  for (int k = 0; k < 4; ++k)
    for (int j = 0; j < 4; ++j) cells.add(grandBound[k][j], kGrid.cell[4 * k + j], shift.data(), length.data(), slack);
  return cells.bound(slack);
}


/// The crack-free pieces of a leaf cut into cells for their distance form (pieceDistance-
/// Bounds): every cell is the part of one child inside one piece (the children clipped by
/// the pieces, fan-triangulated), so on a cell both T_c (the child's triangle) and the
/// piece's affine map M_Q are affine. Vertices: `fixed` where they are corners of a piece,
/// else on a piece's side (slid along it, at most 0.4 of the gap to the next vertex on that
/// side, so their order stays), else free inside one piece. Parameters as kPieceParam / 2;
/// dyadic throughout (the pieces' sides meet the children's at dyadic points), so exact.
struct PieceComplex {
  /// The cells the pieces cut: the children (level 1) or the sixteen grandchildren (level 2,
  /// grid cell 4 k + j), each with its corners' parameters and their indices in the table of
  /// limit points the bound is given (the six vertex codes, or the fifteen grid vertices).
  struct BaseCells {
    std::vector<std::array<Vec2d, 3>> param;
    std::vector<std::array<int, 3>> corner;
  };
  static BaseCells children() {
    BaseCells b;
    for (const Piece& c : kChildPiece) {
      b.param.push_back({pieceParam(c[0]), pieceParam(c[1]), pieceParam(c[2])});
      b.corner.push_back({c[0], c[1], c[2]});
    }
    return b;
  }
  static BaseCells grandchildren() {
    BaseCells b;
    for (const auto& c : kGrid.cell) {
      b.param.push_back({gridParam(c[0]), gridParam(c[1]), gridParam(c[2])});
      b.corner.push_back({c[0], c[1], c[2]});
    }
    return b;
  }
  struct Cell {
    int child = 0, piece = 0;  ///< `child`: the base cell it is part of
    std::array<int, 3> vertex{};
  };
  struct Vertex {
    Vec2d param{0.0};
    enum Kind { kFixed, kSlide, kFree } kind = kFixed;
    int child = 0;                    ///< a base cell containing it (T_c there is the same for all)
    int piece = 0;                    ///< a piece containing it
    std::array<double, 3> childWeight{};  ///< barycentric coordinates in base cell `child`
    std::array<double, 3> pieceWeight{};  ///< barycentric coordinates in piece `piece`
    std::array<int, 2> side{};        ///< kSlide: vertex codes of the piece side it is on
    double maxSlide = 0.0;            ///< kSlide: how far it may slide (fraction of that side)
  };
  static constexpr std::size_t kMaxVertices = 64;  ///< checked when built
  BaseCells base;
  std::vector<Cell> cells;
  std::vector<Vertex> vertices;
};

namespace {

inline double cross2(const Vec2d& a, const Vec2d& b) { return a.x * b.y - a.y * b.x; }

/// Barycentric coordinates of p in the triangle of parameters (a, b, c). O(1).
inline std::array<double, 3> barycentric(const Vec2d& p, const Vec2d& a, const Vec2d& b, const Vec2d& c) {
  const double area = cross2(b - a, c - a);
  return {cross2(b - p, c - p) / area, cross2(c - p, a - p) / area, cross2(a - p, b - p) / area};
}

/// A convex polygon being clipped (buildPieceComplex): a triangle cut by three half-planes
/// has at most 6 vertices, and one clip step at most one more than its input.
struct Polygon {
  std::array<Vec2d, 8> point{};
  int size = 0;
  void push(const Vec2d& p) {
    LOOPBOUND_CHECK(size < static_cast<int>(point.size()));
    point[static_cast<std::size_t>(size++)] = p;
  }
};

/// Builds the complex of `count` pieces (a crack-free triangulation of the leaf). O(1),
/// about a hundred polygon operations.
PieceComplex buildPieceComplex(const std::array<Piece, 4>& piece, int count, PieceComplex::BaseCells base) {
  PieceComplex complex;
  complex.base = std::move(base);
  auto vertexOf = [&](const Vec2d& p, int child, int q) {
    for (std::size_t v = 0; v < complex.vertices.size(); ++v)
      if (complex.vertices[v].param == p) return static_cast<int>(v);
    PieceComplex::Vertex vertex;
    vertex.param = p;
    vertex.child = child;
    vertex.piece = q;
    complex.vertices.push_back(vertex);
    return static_cast<int>(complex.vertices.size()) - 1;
  };
  for (int q = 0; q < count; ++q) {
    const std::array<Vec2d, 3> tri{pieceParam(piece[q][0]), pieceParam(piece[q][1]), pieceParam(piece[q][2])};
    for (int c = 0; c < static_cast<int>(complex.base.param.size()); ++c) {
      // Sutherland-Hodgman: the base cell clipped by the piece's three half-planes (ccw).
      // Each clip adds at most one vertex to a convex polygon: at most 6 here. Fixed-size
      // buffers, since this runs 18 times per process (pieceComplexFor) and the vectors'
      // allocations were most of its cost.
      Polygon poly;
      for (const Vec2d& p : complex.base.param[c]) poly.push(p);
      for (int e = 0; e < 3 && poly.size > 0; ++e) {
        const Vec2d a = tri[e], b = tri[(e + 1) % 3];
        auto side = [&](const Vec2d& p) { return cross2(b - a, p - a); };
        Polygon next;
        for (int i = 0; i < poly.size; ++i) {
          const Vec2d p = poly.point[i], r = poly.point[(i + 1) % poly.size];
          const double sp = side(p), sr = side(r);
          if (sp >= 0.0) next.push(p);
          if ((sp > 0.0 && sr < 0.0) || (sp < 0.0 && sr > 0.0)) next.push(p + (sp / (sp - sr)) * (r - p));
        }
        poly.size = 0;
        for (int i = 0; i < next.size; ++i)  // drop repeated points
          if (poly.size == 0 || next.point[i] != poly.point[poly.size - 1]) poly.push(next.point[i]);
        if (poly.size > 1 && poly.point[0] == poly.point[poly.size - 1]) --poly.size;
      }
      if (poly.size < 3) continue;
      for (int i = 1; i + 1 < poly.size; ++i) {
        const Vec2d p0 = poly.point[0], p1 = poly.point[i], p2 = poly.point[i + 1];
        if (!(cross2(p1 - p0, p2 - p0) > 0.0)) continue;  // collinear
        complex.cells.push_back({c, q, {vertexOf(p0, c, q), vertexOf(p1, c, q), vertexOf(p2, c, q)}});
      }
    }
  }
  // Classify the vertices.
  for (PieceComplex::Vertex& v : complex.vertices) {
    bool corner = false;
    for (int q = 0; q < count; ++q)
      for (int i = 0; i < 3; ++i) corner |= pieceParam(piece[q][i]) == v.param;
    if (corner) continue;
    v.kind = PieceComplex::Vertex::kFree;
    for (int q = 0; q < count && v.kind == PieceComplex::Vertex::kFree; ++q)
      for (int i = 0; i < 3; ++i) {
        const Vec2d a = pieceParam(piece[q][i]), b = pieceParam(piece[q][(i + 1) % 3]);
        if (cross2(b - a, v.param - a) != 0.0) continue;
        const double t = glm::dot(v.param - a, b - a) / glm::dot(b - a, b - a);
        if (!(t > 0.0 && t < 1.0)) continue;
        v.kind = PieceComplex::Vertex::kSlide;
        v.side = {piece[q][i], piece[q][(i + 1) % 3]};
        v.piece = q;
        break;
      }
  }
  for (PieceComplex::Vertex& v : complex.vertices) {
    if (v.kind != PieceComplex::Vertex::kSlide) continue;
    const Vec2d a = pieceParam(v.side[0]), b = pieceParam(v.side[1]);
    auto placeOnSide = [&](const Vec2d& p) { return glm::dot(p - a, b - a) / glm::dot(b - a, b - a); };
    const double t = placeOnSide(v.param);
    double gap = std::min(t, 1.0 - t);
    for (const PieceComplex::Vertex& w : complex.vertices) {
      if (&w == &v || cross2(b - a, w.param - a) != 0.0) continue;
      const double tw = placeOnSide(w.param);
      if (tw > 0.0 && tw < 1.0) gap = std::min(gap, std::fabs(tw - t));
    }
    v.maxSlide = 0.4 * gap;
  }
  // The vertices' barycentric coordinates, which pieceDistanceBounds needs on every call
  // (six divisions per vertex): the same doubles barycentric() gives there.
  for (PieceComplex::Vertex& v : complex.vertices) {
    const auto& p = complex.base.param[v.child];
    v.childWeight = barycentric(v.param, p[0], p[1], p[2]);
    const Piece& q = piece[v.piece];
    v.pieceWeight = barycentric(v.param, pieceParam(q[0]), pieceParam(q[1]), pieceParam(q[2]));
  }
  LOOPBOUND_CHECK(complex.vertices.size() <= PieceComplex::kMaxVertices);
  return complex;
}


}  // namespace

// pieceDistanceBounds: see composite_bounds.h.
void pieceDistanceBounds(const PieceComplex& complex, const std::array<Piece, 4>& piece, int count,
                         std::span<const PatchBound> cellBound, std::span<const Vec3d> basePosition,
                         const std::array<Vec3d, 6>& position, double slack, std::array<PatchBound, 4>& out) {
  LOOPBOUND_CHECK(cellBound.size() == complex.base.param.size());
  const std::size_t n = complex.vertices.size();
  LOOPBOUND_CHECK(n <= PieceComplex::kMaxVertices);
  std::array<Vec3d, PieceComplex::kMaxVertices> target, onPiece, shift;
  std::array<Vec2d, PieceComplex::kMaxVertices> move;
  move.fill(Vec2d(0.0));
  auto pieceAt = [&](int q, const std::array<double, 3>& w) {
    return w[0] * position[piece[q][0]] + w[1] * position[piece[q][1]] + w[2] * position[piece[q][2]];
  };
  auto pieceMap = [&](int q, const Vec2d& p) {
    return pieceAt(q, barycentric(p, pieceParam(piece[q][0]), pieceParam(piece[q][1]), pieceParam(piece[q][2])));
  };
  for (std::size_t i = 0; i < n; ++i) {
    const PieceComplex::Vertex& v = complex.vertices[i];
    const auto& c = complex.base.corner[v.child];
    const auto& w = v.childWeight;
    target[i] = w[0] * basePosition[c[0]] + w[1] * basePosition[c[1]] + w[2] * basePosition[c[2]];  // T_c(v)
    onPiece[i] = pieceAt(v.piece, v.pieceWeight);                                                   // M_Q(v)
    const Vec3d offset = target[i] - onPiece[i];
    if (v.kind == PieceComplex::Vertex::kSlide) {
      const Vec3d side = position[v.side[1]] - position[v.side[0]];
      move[i] = clampMove(sideFraction(offset, side), v.maxSlide) * (pieceParam(v.side[1]) - pieceParam(v.side[0]));
    } else if (v.kind == PieceComplex::Vertex::kFree) {
      // Least squares J delta = offset, J the linear part of M_Q in the parameters.
      const Piece& q = piece[v.piece];
      const Vec2d p0 = pieceParam(q[0]);
      const Vec2d e1 = pieceParam(q[1]) - p0, e2 = pieceParam(q[2]) - p0;
      const Vec3d f1 = position[q[1]] - position[q[0]], f2 = position[q[2]] - position[q[0]];
      // M_Q(p0 + a e1 + b e2) = P0 + a f1 + b f2: solve for (a, b), then delta = a e1 + b e2.
      if (double a = 0.0, b = 0.0; leastSquares2(f1, f2, offset, a, b)) move[i] = clampMove(a * e1 + b * e2, 1.0 / 32.0);
    }
  }
  const double scale = largestValidScale([&](double trial) {
    auto image = [&](int v) { return complex.vertices[v].param + trial * move[v]; };
    for (const PieceComplex::Cell& cell : complex.cells)
      if (!positivelyOriented(image(cell.vertex[0]), image(cell.vertex[1]), image(cell.vertex[2]))) return false;
    return true;
  });
  for (std::size_t i = 0; i < n; ++i) {  // M(phi(v)) - T_c(v); M agrees on the pieces' shared sides
    const PieceComplex::Vertex& v = complex.vertices[i];
    const Vec2d moved = v.param + scale * move[i];
    shift[i] = (moved == v.param ? onPiece[i] : pieceMap(v.piece, moved)) - target[i];
  }
  std::array<double, PieceComplex::kMaxVertices> length;
  shiftLengths(shift, n, length);
  std::array<CellUnion, 4> cells;
  for (const PieceComplex::Cell& cell : complex.cells)
    cells[cell.piece].add(cellBound[cell.child], cell.vertex, shift.data(), length.data(), slack);
  for (int q = 0; q < count; ++q) out[q] = cells[q].bound(slack);
}


// pieceComplexFor: see composite_bounds.h.
const PieceComplex* pieceComplexFor(const std::array<Piece, 4>& piece, int count, int level) {
  struct Entry {
    std::array<Piece, 4> piece{};
    int count = 0;
    int level = 1;
    PieceComplex complex;
  };
  static const std::vector<Entry> known = [] {
    std::vector<Entry> entries;
    auto add = [&](std::span<const Piece> list) {
      for (int cells : {1, 2}) {
        Entry e;
        for (const Piece& q : list) e.piece[e.count++] = q;
        e.level = cells;
        e.complex = buildPieceComplex(e.piece, e.count,
                                      cells == 1 ? PieceComplex::children() : PieceComplex::grandchildren());
        entries.push_back(std::move(e));
      }
    };
    for (int k = 0; k < 3; ++k) add(piecesOneFinerSide(k));
    for (int plain = 0; plain < 3; ++plain)
      for (int diagonal : {0, 1}) add(piecesTwoFinerSides(plain, diagonal));
    return entries;
  }();
  for (const Entry& e : known) {
    if (e.count != count || e.level != level) continue;
    bool same = true;
    for (int q = 0; q < count; ++q) same &= e.piece[q] == piece[q];
    if (same) return &e.complex;
  }
  return nullptr;
}


// cellUnionBothWays: see composite_bounds.h.
std::array<PatchBound, 2> cellUnionBothWays(std::span<const PatchBound> cells,
                                            std::span<const std::array<Vec3d, 3>> shifts, double slack) {
  LOOPBOUND_CHECK(cells.size() == shifts.size());
  std::array<PatchBound, 2> out;
  for (int way = 0; way < 2; ++way) {
    CellUnion cellUnion;
    for (std::size_t c = 0; c < cells.size(); ++c) {
      const auto& s = shifts[c];
      std::array<double, 3> length;
      for (int i = 0; i < 3; ++i) length[i] = std::sqrt(glm::dot(s[i], s[i]));  // as shiftLengths
      cellUnion.addWith(way == 1 && haveAvx(), cells[c], s[0], s[1], s[2],
                        std::max({length[0], length[1], length[2]}), slack);
    }
    out[way] = cellUnion.bound(slack);
  }
  return out;
}

// intersectBounds: see composite_bounds.h.
PatchBound intersectBounds(const PatchBound& a, const PatchBound& b, double slack) {
  // A NaN component (an overflowed net) says nothing: the other bound alone, since
  // std::max, std::min and the magnitudes below may drop a NaN and narrow the result.
  auto hasNan = [](const PatchBound& p) {
    double widths = 0.0;
    for (const Interval& c : p.component) widths += c.hi - c.lo;
    return std::isnan(widths) || std::isnan(p.norm);
  };
  if (hasNan(a) || hasNan(b)) {
    if (!hasNan(a)) return a;
    if (!hasNan(b)) return b;
    return unknownBound();
  }
  PatchBound out;
  double sum = 0.0;
  for (int d = 0; d < 3; ++d) {
    out.component[d] = Interval(std::max(a.component[d].lo, b.component[d].lo),
                                std::min(a.component[d].hi, b.component[d].hi));
    const double mag = std::max(std::fabs(out.component[d].lo), std::fabs(out.component[d].hi));
    sum += mag * mag;
  }
  const double fromComponents = addUp(std::sqrt(sum), slack);
  out.norm = std::min({a.norm, b.norm, std::isnan(fromComponents) ? a.norm : fromComponents});
  return out;
}

}  // namespace loopbound::refine::detail
