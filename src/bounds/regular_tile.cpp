// A-priori tile bounds and grid weights of regular patches (the derivation is in
// include/loopbound/bounds/regular_tile.h and docs/design/regular-tiles.md).
#include "loopbound/bounds/regular_tile.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <mutex>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif

#include "loopbound/bounds/patch.h"
#include "loopbound/bounds/tables.h"
#include "bounds/generated/tile_constants.h"
#include "bounds/tile_math.h"
#include "loopbound/core/certified.h"

namespace loopbound::bounds {
namespace {

/// The complete triples (p - e, p, p + e) of the regular net along e1, e2, e3 = e2 - e1, by
/// net index. The net's lattice coordinates (tables.h with k = 1 at n = 6): v0 (0, 0),
/// v1 (1, 0), v2 (0, 1), v3 (2, -1), v4 (2, 0), v5 (1, 1), v6 (0, 2), v7 (-1, 2), v8 (-1, 1),
/// v9 (-1, 0), v10 (0, -1), v11 (1, -1). tests/test_regular_tiles.cpp derives them again from
/// the table's domain points and checks that they are the triples whose reduced box spline
/// is non-zero on the patch.
constexpr int kTriples[3][4][3] = {
    {{9, 0, 1}, {0, 1, 4}, {8, 2, 5}, {10, 11, 3}},
    {{10, 0, 2}, {0, 2, 6}, {11, 1, 5}, {9, 8, 7}},
    {{11, 0, 8}, {3, 1, 2}, {1, 2, 7}, {4, 5, 6}},
};

/// Relative widening of the interpolated value: covers its round-off (fewer than 20
/// operations on values in [0, 8], about 1e-13 relative, the table values being >= 0.45 of
/// the largest) with a wide margin.
constexpr double kInterpolationWidening = 0x1p-32;

const double* directionTable(TileShape shape) {
  return shape == TileShape::Cell ? generated::kTileCellFactors : generated::kTilePieceFactors;
}

}  // namespace

std::array<double, 3> secondDifferenceBounds(const Vec3d* net) {
  // Round-to-nearest with one a-posteriori widening instead of interval operations (whose
  // branches made this 60% of a tile's cost). Per coordinate, s = fl(fl(x + z) - 2 y) errs by
  // at most 2u (|x| + 2|y| + |z|) (two roundings of values bounded by that sum; 2 y is exact),
  // covered by 2^-51 times the sum computed in round-to-nearest; the three squares, their sum
  // and the square root add under 4u relative, covered by the final factor 1 + 2^-50. Squares
  // below 2^-1074 underflow to 0, which the floor 2^-535 covers (it matters only for nets
  // smaller than about 1e-160).
  constexpr double kSumWidening = 0x1p-51, kNormWidening = 1.0 + 0x1p-50, kUnderflowFloor = 0x1p-535;
  // Per coordinate the triples' three points side by side, so that the arithmetic runs
  // over contiguous arrays (vectorized; the same operations per triple as one at a time).
  // The components are read by name: glm's operator[] is a switch.
  std::array<double, 12> sum{};
  auto accumulate = [&](auto component) {
    std::array<double, 12> x{}, y{}, z{};
    for (std::size_t t = 0; t < 12; ++t) {
      const auto& triple = kTriples[t / 4][t % 4];
      x[t] = component(net[triple[0]]), y[t] = component(net[triple[1]]), z[t] = component(net[triple[2]]);
    }
    for (std::size_t t = 0; t < 12; ++t) {
      const double second = (x[t] + z[t]) - 2.0 * y[t];
      const double widened = std::fabs(second) + kSumWidening * (std::fabs(x[t]) + std::fabs(z[t]) + 2.0 * std::fabs(y[t]));
      sum[t] += widened * widened;
    }
  };
  accumulate([](const Vec3d& p) { return p.x; });
  accumulate([](const Vec3d& p) { return p.y; });
  accumulate([](const Vec3d& p) { return p.z; });
  // One square root per direction, of the largest sum: the correctly rounded square root is
  // monotone, so this is the largest of the four norms bit for bit (the twelve square roots,
  // each with libm's errno check, had been half of this function's time).
  std::array<double, 3> out{};
  for (std::size_t d = 0; d < 3; ++d) {
    const double* n = sum.data() + 4 * d;
    const bool nan = std::isnan(n[0]) || std::isnan(n[1]) || std::isnan(n[2]) || std::isnan(n[3]);
    const double largest = std::sqrt(std::max({0.0, n[0], n[1], n[2], n[3]}));
    out[d] = nan ? kInfinity : largest * kNormWidening + kUnderflowFloor;
  }
  return out;
}

namespace {

/// Where interpolationConstant's direction m / |m|_1 lies in the Kuhn triangulation of the
/// table's grid, with its weights: shared by both shapes (regularTileBound).
struct DirectionLocation {
  double total = 0.0;       ///< |m|_1
  double special = -1.0;    ///< the result itself when m is not finite (inf) or zero (0), else < 0
  int baseSum = 0;
  std::array<int, 3> base{};
  std::array<double, 3> f{};
};

DirectionLocation locateDirection(const std::array<double, 3>& m) {
  DirectionLocation at;
  for (double x : m)
    if (!std::isfinite(x)) {
      at.special = kInfinity;
      return at;
    }
  at.total = m[0] + m[1] + m[2];
  if (at.total == 0.0) {
    at.special = 0.0;
    return at;
  }
  // Direction x = m / |m|_1 on the simplex, located in the Kuhn triangulation of its grid:
  // y = 8 x, i = floor(y); sum(y - i) is 1 (an up triangle, vertices i + e_d with weights
  // y_d - i_d) or 2 (a down triangle, vertices i + 1 - e_d with weights 1 - (y_d - i_d)) or
  // 0 (a grid point). phi is convex and positively homogeneous, so phi(m) <= |m|_1 times the
  // weighted sum of the table values.
  std::array<double, 3> y{};
  for (int d = 0; d < 3; ++d) {
    y[static_cast<std::size_t>(d)] = kTileDirectionSteps * (m[static_cast<std::size_t>(d)] / at.total);
    at.base[static_cast<std::size_t>(d)] = std::clamp(static_cast<int>(std::floor(y[static_cast<std::size_t>(d)])), 0, kTileDirectionSteps);
    at.baseSum += at.base[static_cast<std::size_t>(d)];
  }
  // Rounding can put y a hair off the simplex (|sum y - 8| below 1e-13), so that the floors
  // sum to 9 or to 5; step the base to the neighbouring lattice point in the direction of the
  // largest (smallest) fractional part. The weights below then lie in [0, 1] up to rounding.
  auto fraction = [&](int d) { return y[static_cast<std::size_t>(d)] - at.base[static_cast<std::size_t>(d)]; };
  while (at.baseSum > kTileDirectionSteps) {
    int d = 0;
    for (int e = 1; e < 3; ++e)
      if (fraction(e) < fraction(d)) d = e;
    --at.base[static_cast<std::size_t>(d)];
    --at.baseSum;
  }
  while (at.baseSum < kTileDirectionSteps - 2) {
    int d = 0;
    for (int e = 1; e < 3; ++e)
      if (fraction(e) > fraction(d)) d = e;
    ++at.base[static_cast<std::size_t>(d)];
    ++at.baseSum;
  }
  for (int d = 0; d < 3; ++d) at.f[static_cast<std::size_t>(d)] = std::clamp(fraction(d), 0.0, 1.0);
  return at;
}

double interpolateAt(const DirectionLocation& at, TileShape shape) {
  if (at.special >= 0.0) return at.special;
  const double* table = directionTable(shape);
  const auto& base = at.base;
  const auto& f = at.f;
  auto valueAt = [&](int i, int j) { return table[tileDirectionIndex(i, j)]; };
  double interpolated = 0.0;
  if (at.baseSum == kTileDirectionSteps) {
    interpolated = valueAt(base[0], base[1]);
  } else if (at.baseSum == kTileDirectionSteps - 1) {
    // Up triangle: vertex base + e_d has weight f_d (e_2 moves only the implied coordinate).
    interpolated = f[0] * valueAt(base[0] + 1, base[1]) + f[1] * valueAt(base[0], base[1] + 1) +
                   f[2] * valueAt(base[0], base[1]);
  } else {
    // Down triangle: vertex base + 1 - e_d has weight 1 - f_d.
    interpolated = (1.0 - f[0]) * valueAt(base[0], base[1] + 1) + (1.0 - f[1]) * valueAt(base[0] + 1, base[1]) +
                   (1.0 - f[2]) * valueAt(base[0] + 1, base[1] + 1);
  }
  return roundUp(roundUp(roundUp(at.total) * interpolated) * (1.0 + kInterpolationWidening));
}

}  // namespace

double interpolationConstant(TileShape shape, const std::array<double, 3>& m) {
  return interpolateAt(locateDirection(m), shape);
}

double RegularTileBound::atDepth(TileShape shape, int depth) const {
  return std::ldexp(shape == TileShape::Cell ? cell : piece, -2 * depth);
}

int RegularTileBound::depthFor(double eps, int maxDepth) const {
  for (int k = 0; k <= maxDepth; ++k)
    if (atDepth(TileShape::Cell, k) <= eps) return k;
  return -1;
}

RegularTileBound regularTileBound(const Vec3d* net) {
  const DirectionLocation at = locateDirection(secondDifferenceBounds(net));
  return {interpolateAt(at, TileShape::Cell), interpolateAt(at, TileShape::Piece)};
}

namespace {

#if defined(__x86_64__) || defined(__i386__)
// The helpers below take and return AVX vectors only inside the avx2 functions they are
// inlined into, so the ABI note (-Wpsabi, reported at the end of the file, hence not
// popped) concerns no call boundary.
#pragma GCC diagnostic ignored "-Wpsabi"

bool hasAvx2() {
  static const bool yes = [] {
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") != 0;
  }();
  return yes;
}

/// x >= +0 (or +inf) rounded one unit up, lane by lane: nextUp's bit step (core/certified.h),
/// +inf kept.
[[gnu::target("avx2"), gnu::always_inline]] inline __m256d roundUpNonNegative(__m256d x) {
  const __m256d finite = _mm256_cmp_pd(x, _mm256_set1_pd(kInfinity), _CMP_LT_OQ);  // all ones = -1
  return _mm256_castsi256_pd(_mm256_sub_epi64(_mm256_castpd_si256(x), _mm256_castpd_si256(finite)));
}
/// tileDirectionIndex(i, j) lane by lane for integral i, j >= 0 (j 9 - j (j - 1) / 2 + i,
/// exact in doubles), 0 in the lanes of `zero`.
[[gnu::target("avx2"), gnu::always_inline]] inline __m128i directionEntries(__m256d i, __m256d j, __m256d zero) {
  const __m256d rowStart = _mm256_sub_pd(_mm256_mul_pd(j, _mm256_set1_pd(kTileDirectionSteps + 1)),
                                         _mm256_mul_pd(_mm256_mul_pd(j, _mm256_sub_pd(j, _mm256_set1_pd(1.0))), _mm256_set1_pd(0.5)));
  return _mm256_cvttpd_epi32(_mm256_andnot_pd(zero, _mm256_add_pd(rowStart, i)));
}
/// |x| lane by lane (the sign bits cleared; exact).
[[gnu::target("avx2"), gnu::always_inline]] inline __m256d magnitude(__m256d x) {
  return _mm256_andnot_pd(_mm256_set1_pd(-0.0), x);
}

/// regularTileBound of four nets, one per lane. Every lane performs exactly the scalar
/// path's operations in the same order (the target has no FMA, so nothing is contracted),
/// so each result is regularTileBound's bit for bit: the sums of squares in
/// secondDifferenceBounds, the direction's location (the floor of y >= 0 is exact in
/// either), the interpolation with the weights of its triangle (a grid point's value is
/// 1 A + 0 A + 0 A = A exactly) and the three upward roundings. A lane that needs the
/// scalar path's special cases (a non-finite M, |M|_1 = 0, a base that rounding put off the
/// simplex) is redone by regularTileBound. Per four nets about 250 vector operations and
/// 100 ns on the development VM, where four scalar calls were about 320 ns (the divisions
/// and the location's branches were latency).
[[gnu::target("avx2")]] void regularTileBounds4Avx2(const Vec3d* const net[4], RegularTileBound out[4]) {
  // Coordinate c of point i of the four nets, lane l = net l.
  __m256d point[12][3];
  for (std::size_t i = 0; i < 12; ++i) {
    point[i][0] = _mm256_set_pd(net[3][i].x, net[2][i].x, net[1][i].x, net[0][i].x);
    point[i][1] = _mm256_set_pd(net[3][i].y, net[2][i].y, net[1][i].y, net[0][i].y);
    point[i][2] = _mm256_set_pd(net[3][i].z, net[2][i].z, net[1][i].z, net[0][i].z);
  }
  const __m256d two = _mm256_set1_pd(2.0);
  // secondDifferenceBounds, the twelve triples' sums of squares over x, y, z.
  constexpr double kSumWidening = 0x1p-51, kNormWidening = 1.0 + 0x1p-50, kUnderflowFloor = 0x1p-535;
  __m256d sum[12];
  for (std::size_t c = 0; c < 3; ++c)
    for (std::size_t t = 0; t < 12; ++t) {
      const auto& triple = kTriples[t / 4][t % 4];
      const __m256d x = point[static_cast<std::size_t>(triple[0])][c], y = point[static_cast<std::size_t>(triple[1])][c],
                    z = point[static_cast<std::size_t>(triple[2])][c];
      const __m256d second = _mm256_sub_pd(_mm256_add_pd(x, z), _mm256_mul_pd(two, y));
      const __m256d spread = _mm256_add_pd(_mm256_add_pd(magnitude(x), magnitude(z)), _mm256_mul_pd(two, magnitude(y)));
      const __m256d widened = _mm256_add_pd(magnitude(second), _mm256_mul_pd(_mm256_set1_pd(kSumWidening), spread));
      const __m256d square = _mm256_mul_pd(widened, widened);
      sum[t] = c == 0 ? square : _mm256_add_pd(sum[t], square);  // (0 + square is square, bit for bit)
    }
  __m256d m[3];
  for (std::size_t d = 0; d < 3; ++d) {
    const __m256d* n = sum + 4 * d;
    __m256d nan = _mm256_cmp_pd(n[0], n[0], _CMP_UNORD_Q);
    __m256d largest = _mm256_max_pd(_mm256_setzero_pd(), n[0]);
    for (std::size_t k = 1; k < 4; ++k) {
      nan = _mm256_or_pd(nan, _mm256_cmp_pd(n[k], n[k], _CMP_UNORD_Q));
      largest = _mm256_max_pd(largest, n[k]);  // exact where no sum is NaN
    }
    const __m256d bound = _mm256_add_pd(_mm256_mul_pd(_mm256_sqrt_pd(largest), _mm256_set1_pd(kNormWidening)),
                                        _mm256_set1_pd(kUnderflowFloor));
    m[d] = _mm256_blendv_pd(bound, _mm256_set1_pd(kInfinity), nan);
  }
  // locateDirection.
  const __m256d infinity = _mm256_set1_pd(kInfinity);
  __m256d special = _mm256_or_pd(_mm256_or_pd(_mm256_cmp_pd(m[0], infinity, _CMP_NLT_UQ), _mm256_cmp_pd(m[1], infinity, _CMP_NLT_UQ)),
                                 _mm256_cmp_pd(m[2], infinity, _CMP_NLT_UQ));
  const __m256d total = _mm256_add_pd(_mm256_add_pd(m[0], m[1]), m[2]);
  special = _mm256_or_pd(special, _mm256_cmp_pd(total, _mm256_setzero_pd(), _CMP_EQ_OQ));
  const __m256d steps = _mm256_set1_pd(static_cast<double>(kTileDirectionSteps));
  __m256d base[3], fraction[3];
  __m256d baseSum = _mm256_setzero_pd();
  for (std::size_t d = 0; d < 3; ++d) {
    const __m256d y = _mm256_mul_pd(steps, _mm256_div_pd(m[d], total));
    base[d] = _mm256_min_pd(_mm256_max_pd(_mm256_floor_pd(y), _mm256_setzero_pd()), steps);
    baseSum = _mm256_add_pd(baseSum, base[d]);
    fraction[d] = _mm256_sub_pd(y, base[d]);
  }
  special = _mm256_or_pd(special, _mm256_cmp_pd(baseSum, steps, _CMP_GT_OQ));
  special = _mm256_or_pd(special, _mm256_cmp_pd(baseSum, _mm256_set1_pd(kTileDirectionSteps - 2), _CMP_LT_OQ));
  const int specialLanes = _mm256_movemask_pd(special);
  for (std::size_t d = 0; d < 3; ++d)
    fraction[d] = _mm256_min_pd(_mm256_max_pd(fraction[d], _mm256_setzero_pd()), _mm256_set1_pd(1.0));
  // interpolateAt: per lane the three table entries of its triangle (branch-free: up and
  // down triangles are about equally likely, so branches on them mispredicted) and their
  // weights. Entry (i, j) is tileDirectionIndex, j 9 - j (j - 1) / 2 + i, exact in doubles;
  // a special lane reads entry 0 (its base may be NaN).
  const __m256d up = _mm256_cmp_pd(baseSum, _mm256_set1_pd(kTileDirectionSteps - 1), _CMP_EQ_OQ),
                down = _mm256_cmp_pd(baseSum, _mm256_set1_pd(kTileDirectionSteps - 2), _CMP_EQ_OQ);
  const __m256d one = _mm256_set1_pd(1.0), stepUp = _mm256_and_pd(up, one), stepDown = _mm256_and_pd(down, one);
  const __m256d i0 = _mm256_andnot_pd(special, base[0]), j0 = _mm256_andnot_pd(special, base[1]);
  // up (i + 1, j), (i, j + 1), (i, j); down (i, j + 1), (i + 1, j), (i + 1, j + 1); a grid
  // point (i, j) three times.
  const __m128i entry[3] = {directionEntries(_mm256_add_pd(i0, stepUp), _mm256_add_pd(j0, stepDown), special),
                            directionEntries(_mm256_add_pd(i0, stepDown), _mm256_add_pd(j0, stepUp), special),
                            directionEntries(_mm256_add_pd(i0, stepDown), _mm256_add_pd(j0, stepDown), special)};
  const __m256d gridPoint = _mm256_cmp_pd(baseSum, steps, _CMP_EQ_OQ);
  __m256d weight[3];
  for (std::size_t d = 0; d < 3; ++d) {
    weight[d] = _mm256_blendv_pd(fraction[d], _mm256_sub_pd(one, fraction[d]), down);
    weight[d] = _mm256_blendv_pd(weight[d], d == 0 ? one : _mm256_setzero_pd(), gridPoint);
  }
  const __m256d roundedTotal = roundUpNonNegative(total), widening = _mm256_set1_pd(1.0 + kInterpolationWidening);
  alignas(32) std::array<std::array<double, 4>, 2> result{};
  for (const TileShape shape : {TileShape::Cell, TileShape::Piece}) {
    const double* table = directionTable(shape);
    __m256d value[3];
    const __m256d every = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));  // (the masked form: GCC 12 warns on the plain one)
    for (std::size_t k = 0; k < 3; ++k) value[k] = _mm256_mask_i32gather_pd(_mm256_setzero_pd(), table, entry[k], every, 8);
    const __m256d interpolated = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(weight[0], value[0]), _mm256_mul_pd(weight[1], value[1])),
                                               _mm256_mul_pd(weight[2], value[2]));
    const __m256d bound = roundUpNonNegative(_mm256_mul_pd(roundUpNonNegative(_mm256_mul_pd(roundedTotal, interpolated)), widening));
    _mm256_store_pd(result[shape == TileShape::Cell ? 0 : 1].data(), bound);
  }
  for (std::size_t l = 0; l < 4; ++l)
    out[l] = (specialLanes >> l & 1) != 0 ? regularTileBound(net[l]) : RegularTileBound{result[0][l], result[1][l]};
}
#endif

}  // namespace

void regularTileBounds(std::span<const Vec3d* const> nets, RegularTileBound* out) {
  std::size_t b = 0;
#if defined(__x86_64__) || defined(__i386__)
  if (hasAvx2() && nets.size() >= 2) {
    for (; b + 4 <= nets.size(); b += 4) regularTileBounds4Avx2(nets.data() + b, out + b);
    if (b < nets.size()) {  // two or three left: padded with the last (its bound is dropped)
      const std::array<const Vec3d*, 4> padded{nets[b], nets[std::min(b + 1, nets.size() - 1)],
                                               nets[std::min(b + 2, nets.size() - 1)], nets.back()};
      std::array<RegularTileBound, 4> bound;
      regularTileBounds4Avx2(padded.data(), bound.data());
      std::copy_n(bound.begin(), nets.size() - b, out + b);
      b = nets.size();
    }
  }
#endif
  for (; b < nets.size(); ++b) out[b] = regularTileBound(nets[b]);
}

TileWeights::TileWeights(int valence, int depth) : valence_(valence), depth_(depth) {
  const int points = valence + 6;
  const int n = 1 << depth;
  weights_.assign((tileVertex(depth, 0, n) + 1) * static_cast<std::size_t>(points), 0.0);
  if (valence == kRegularValence && depth > 2) {
    // A regular patch is one quartic, so each weight is one too, fixed by its values at the
    // 15 points of the depth-2 grid: w(p) = sum_q l_q(p) w(q) with the Lagrange basis of the
    // principal lattice of degree 4, l_alpha = prod_m prod_{s < alpha_m} (4 lambda_m - s) /
    // (s + 1). About 15 x 12 multiply-adds per vertex instead of a descent of 4^depth nets
    // (depth 8: 3 against 50 ms); the values agree with the descent to a few ulp (tests).
    const TileWeights& coarse = get(kRegularValence, 2);
    constexpr int kDegree = 4;
    for (int j = 0; j <= n; ++j)
      for (int i = 0; i + j <= n; ++i) {
        const double lambda[3] = {double(n - i - j) / n, double(i) / n, double(j) / n};
        double* w = &weights_[tileVertex(depth, i, j) * static_cast<std::size_t>(points)];
        for (int qj = 0; qj <= kDegree; ++qj)
          for (int qi = 0; qi + qj <= kDegree; ++qi) {
            const int alpha[3] = {kDegree - qi - qj, qi, qj};
            double basis = 1.0;
            for (int m = 0; m < 3; ++m)
              for (int sIndex = 0; sIndex < alpha[m]; ++sIndex) basis *= (kDegree * lambda[m] - sIndex) / (sIndex + 1);
            if (basis == 0.0) continue;
            const double* c = &coarse.weights_[tileVertex(2, qi, qj) * static_cast<std::size_t>(points)];
            for (int m = 0; m < points; ++m) w[m] += basis * c[m];
          }
      }
    return;
  }
  // Passes of three unit nets (basis functions 3 pass .. 3 pass + 2 in x, y, z), each a
  // depth-first descent of `depth` levels by the child convention of patch.h with the grid
  // coordinates of every node's corners; at the leaves, the corner limits are the weights.
  // Child 0 keeps the valence, children 1..3 are regular (12 points).
  struct Node {
    std::vector<Vec3d> net;
    int valence;
    int level;
    std::array<std::array<int, 2>, 3> corner;
  };
  const int netSize = std::max(points, kRegularControlPoints);
  std::vector<Vec3d> children(static_cast<std::size_t>(4 * netSize));
  for (int pass = 0; 3 * pass < points; ++pass) {
    std::vector<Node> stack;
    Node root{std::vector<Vec3d>(static_cast<std::size_t>(points), Vec3d(0.0)), valence, 0, {{{0, 0}, {n, 0}, {0, n}}}};
    for (int axis = 0; axis < 3 && 3 * pass + axis < points; ++axis) root.net[static_cast<std::size_t>(3 * pass + axis)][axis] = 1.0;
    stack.push_back(std::move(root));
    while (!stack.empty()) {
      const Node node = std::move(stack.back());
      stack.pop_back();
      const PatchStencils& stencils = PatchStencils::forValence(node.valence);
      if (node.level == depth) {
        for (int j = 0; j < 3; ++j) {
          const Vec3d limit = stencils.cornerLimit(j, node.net.data());
          const auto& c = node.corner[static_cast<std::size_t>(j)];
          double* w = &weights_[tileVertex(depth, c[0], c[1]) * static_cast<std::size_t>(points)];
          for (int axis = 0; axis < 3 && 3 * pass + axis < points; ++axis) w[3 * pass + axis] = limit[axis];
        }
        continue;
      }
      stencils.childNets(node.net.data(), children.data(), static_cast<std::size_t>(netSize));
      const auto& a = node.corner;
      auto mid = [](const std::array<int, 2>& x, const std::array<int, 2>& y) {
        return std::array<int, 2>{(x[0] + y[0]) / 2, (x[1] + y[1]) / 2};
      };
      const auto m01 = mid(a[0], a[1]), m12 = mid(a[1], a[2]), m20 = mid(a[2], a[0]);
      const std::array<std::array<std::array<int, 2>, 3>, 4> childCorner{
          {{a[0], m01, m20}, {m01, a[1], m12}, {m20, m12, a[2]}, {m12, m20, m01}}};
      for (int c = 0; c < 4; ++c) {
        const int childValence = c == 0 ? node.valence : kRegularValence;
        const auto first = children.begin() + static_cast<std::ptrdiff_t>(c) * netSize;
        stack.push_back({std::vector<Vec3d>(first, first + childValence + 6), childValence, node.level + 1,
                         childCorner[static_cast<std::size_t>(c)]});
      }
    }
  }
}

const TileWeights& TileWeights::get(int valence, int depth) {
  // One slot per (valence, depth), filled once; the vector of slots never reallocates.
  // Recursive: the regular weights of depth > 2 are built from those of depth 2.
  static std::recursive_mutex mutex;
  static std::vector<std::unique_ptr<TileWeights>> cache(
      static_cast<std::size_t>((kMaxValence + 1) * (kMaxTileDepth + 1)));
  const auto slot = static_cast<std::size_t>(valence * (kMaxTileDepth + 1) + depth);
  std::lock_guard<std::recursive_mutex> lock(mutex);
  if (!cache[slot]) cache[slot].reset(new TileWeights(valence, depth));
  return *cache[slot];
}

RegularTangentWeights::RegularTangentWeights(int depth) : depth_(depth) {
  // w(lambda) = sum_alpha l_alpha(lambda) w(alpha / 4) over the principal lattice of degree
  // 4 (TileWeights' regular interpolation), l_alpha = prod_m g_{alpha_m}(lambda_m) with
  // g_a(t) = prod_{s < a} (4 t - s) / (s + 1). With lambda = (1 - u - v, u, v):
  // d/du = d/dlambda_1 - d/dlambda_0 and d/dv = d/dlambda_2 - d/dlambda_0.
  constexpr int kDegree = 4;
  const TileWeights& coarse = TileWeights::get(kRegularValence, 2);
  const int n = 1 << depth;
  weights_.assign((tileVertex(depth, 0, n) + 1) * 2 * kRegularControlPoints, 0.0);
  auto factor = [](int a, double t) {
    double g = 1.0;
    for (int s = 0; s < a; ++s) g *= (kDegree * t - s) / (s + 1);
    return g;
  };
  auto derivative = [](int a, double t) {
    double sum = 0.0;
    for (int s = 0; s < a; ++s) {
      double term = double(kDegree) / (s + 1);
      for (int r = 0; r < a; ++r)
        if (r != s) term *= (kDegree * t - r) / (r + 1);
      sum += term;
    }
    return sum;
  };
  const std::span<const double> w = coarse.weights();
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i + j <= n; ++i) {
      const double lambda[3] = {double(n - i - j) / n, double(i) / n, double(j) / n};
      double* du = &weights_[tileVertex(depth, i, j) * 2 * kRegularControlPoints];
      double* dv = du + kRegularControlPoints;
      for (int qj = 0; qj <= kDegree; ++qj)
        for (int qi = 0; qi + qj <= kDegree; ++qi) {
          const int alpha[3] = {kDegree - qi - qj, qi, qj};
          double g[3], dg[3];
          for (int m = 0; m < 3; ++m) g[m] = factor(alpha[m], lambda[m]), dg[m] = derivative(alpha[m], lambda[m]);
          const double d0 = dg[0] * g[1] * g[2], d1 = g[0] * dg[1] * g[2], d2 = g[0] * g[1] * dg[2];
          const double* c = &w[tileVertex(2, qi, qj) * kRegularControlPoints];
          for (int m = 0; m < kRegularControlPoints; ++m) {
            du[m] += (d1 - d0) * c[m];
            dv[m] += (d2 - d0) * c[m];
          }
        }
    }
}

const RegularTangentWeights& RegularTangentWeights::get(int depth) {
  static std::array<std::once_flag, kMaxTileDepth + 1> once;
  static std::array<std::unique_ptr<RegularTangentWeights>, kMaxTileDepth + 1> cache;
  const auto k = static_cast<std::size_t>(depth);
  std::call_once(once[k], [&] { cache[k].reset(new RegularTangentWeights(depth)); });
  return *cache[k];
}

std::array<Vec3d, 2> RegularTangentWeights::tangents(const Vec3d* net, std::size_t vertex) const {
  const double* w = weights_.data() + vertex * 2 * kRegularControlPoints;
  Vec3d du(0.0), dv(0.0);
  for (int m = 0; m < kRegularControlPoints; ++m) {
    du += w[m] * net[m];
    dv += w[kRegularControlPoints + m] * net[m];
  }
  return {du, dv};
}

Vec3d RegularTangentWeights::normal(const Vec3d* net, std::size_t vertex) const {
  const std::array<Vec3d, 2> t = tangents(net, vertex);
  return glm::cross(t[0], t[1]);
}

void TileWeights::evaluate(const Vec3d* net, Vec3d* out) const {
  const std::size_t count = numVertices();
  // Four vertices at a time: four independent sums (each in evaluateVertex's order, so the
  // same bits), which the CPU overlaps; one vertex's sum is a chain of dependent additions.
  const auto points = static_cast<std::size_t>(valence_ + 6);
  std::size_t v = 0;
  for (; v + 4 <= count; v += 4) {
    const double* w = weights_.data() + v * points;
    Vec3d s0 = w[0] * net[0], s1 = w[points] * net[0], s2 = w[2 * points] * net[0], s3 = w[3 * points] * net[0];
    for (std::size_t m = 1; m < points; ++m) {
      s0 += w[m] * net[m];
      s1 += w[points + m] * net[m];
      s2 += w[2 * points + m] * net[m];
      s3 += w[3 * points + m] * net[m];
    }
    out[v] = s0, out[v + 1] = s1, out[v + 2] = s2, out[v + 3] = s3;
  }
  for (; v < count; ++v) out[v] = evaluateVertex(net, v);
}

namespace {

/// evaluateVertices' four sums at a time, into out(k) (a Vec3d&). O(vertex.size() (n + 6)).
template <class Out>
void evaluateFourAtATime(const TileWeights& tile, const Vec3d* net, std::span<const std::size_t> vertex, Out&& out) {
  const auto points = static_cast<std::size_t>(tile.numControlPoints());
  const double* weights = tile.weights().data();
  std::size_t k = 0;
  for (; k + 4 <= vertex.size(); k += 4) {
    const double* w0 = weights + vertex[k] * points;
    const double* w1 = weights + vertex[k + 1] * points;
    const double* w2 = weights + vertex[k + 2] * points;
    const double* w3 = weights + vertex[k + 3] * points;
    Vec3d s0 = w0[0] * net[0], s1 = w1[0] * net[0], s2 = w2[0] * net[0], s3 = w3[0] * net[0];
    for (std::size_t m = 1; m < points; ++m) {
      s0 += w0[m] * net[m];
      s1 += w1[m] * net[m];
      s2 += w2[m] * net[m];
      s3 += w3[m] * net[m];
    }
    out(k) = s0, out(k + 1) = s1, out(k + 2) = s2, out(k + 3) = s3;
  }
  for (; k < vertex.size(); ++k) out(k) = tile.evaluateVertex(net, vertex[k]);
}

}  // namespace

void TileWeights::evaluateVertices(const Vec3d* net, std::span<const std::size_t> vertex, std::span<Vec3d* const> out) const {
  evaluateFourAtATime(*this, net, vertex, [out](std::size_t k) -> Vec3d& { return *out[k]; });
}

void TileWeights::evaluateVertices(const Vec3d* net, std::span<const std::size_t> vertex, Vec3d* out) const {
  evaluateFourAtATime(*this, net, vertex, [out](std::size_t k) -> Vec3d& { return out[k]; });
}

Vec3d TileWeights::evaluateVertex(const Vec3d* net, std::size_t vertex) const {
  const int points = valence_ + 6;
  const double* w = weights_.data() + vertex * static_cast<std::size_t>(points);
  Vec3d sum = w[0] * net[0];
  for (int m = 1; m < points; ++m) sum += w[m] * net[m];
  return sum;
}

}  // namespace loopbound::bounds
