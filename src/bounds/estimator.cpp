// The per-patch error bound (Wu & Peters Sec. 2.1; the planar term of ../shared/PAPER.md).
//
// Identity (PAPER.md, tables.h). For ANY affine map l(v) = x0 + a1 v_u + a2 v_v of the
// domain plane, with d_i = x_i - l(v_i):
//     x - T = sum_i d_i (b_i - L_i) + A (p - P),   A = [a1 a2],
// because sum_i b_i = 1 and sum_i v_i b_i = p (linear precision) give sum_i l(v_i) b_i =
// l(p), and T interpolates x at the corners (L_i, P are the corner interpolants). We pick
// a1, a2 as whatever doubles the formulas below produce; l is then exactly affine with
// double coefficients, and every d_i (including the tiny rounding residues d_1, d_2; d_0 = 0
// exactly) is a well-defined real that we enclose with an explicit error term. This is
// the paper's d_i = x_i - (s_i x0 + t_i x1 + (1 - s_i - t_i) x2) with exact s_i, t_i,
// evaluated from the stored domain coordinates instead of the (rounded) stored s_i, t_i,
// so no table rounding enters the d_i, and it costs two multiply-adds instead of three.
//
// Centre-radius form. With beta_i = b_i - L_i in [min_i, max_i] and c_i, r_i the centre and
// radius of that interval, the signed form's [sum min(d_i max_i, d_i min_i), sum max(...)]
// is exactly sum d_i c_i -+ sum |d_i| r_i: per point and coordinate one |.| and two
// multiply-adds instead of two products, a min, a max and two sums. The table constants
// hold doubles c_i, r_i with [c_i - r_i, c_i + r_i] containing [min_i, max_i] exactly (r_i
// is the exact half-width about the double c_i, rounded up: at most one ulp wider).
// Every b_i - L_i and p - P vanishes at the three corners, so a certified interval
// contains 0 (one that does not is widened to 0, which keeps it certified); hence
// |c_i| <= r_i and |pc_k| <= pr_k, which the rounding term uses.
//
// Rounding argument (u = 2^-53, gamma_k = k u / (1 - k u); Higham, Accuracy and Stability
// of Numerical Algorithms, Sec. 3.1). The sums run in round-to-nearest without any
// per-operation outward rounding; ONE a-posteriori term per coordinate covers all of it.
// a + b, a * b and a fused a * b + c each round once, so counting the unfused roundings
// covers the FMA version (avx2/fma) and the portable one alike. Per table (rounded up):
// W_r >= sum_{i>=3} r_i, D = max(1, max_{i>=2} max(|u_i|, |v_i|)). Per coordinate, with
// A = 2 (|a1| + |a2|) D and R_d = sum_{i>=3} |delta_i| r_i:
//  (1) delta_i = fl(fl(fl(x_i - x0) - a1 u_i) - a2 v_i) differs from d_i by at most
//      gamma_3 (|x_i - x0| + F_i), F_i = |a1 u_i| + |a2 v_i| <= A / 2; with |x_i - x0| <=
//      |d_i| + F_i <= |delta_i| + |delta_i - d_i| + F_i that is <= gamma_4 (|delta_i| + A).
//  (2) d_i beta_i = delta_i beta_i + (d_i - delta_i) beta_i lies in delta_i c_i -+
//      (|delta_i| r_i + 2 r_i gamma_4 (|delta_i| + A)), as |beta_i| <= |c_i| + r_i <= 2 r_i.
//  (3) The corner residues, |b_j - L_j| <= 1 (both lie in [0, 1]: Loop's weights are
//      non-negative and sum to 1): d_1 = (x1 - x0) - fl(x1 - x0), |d_1| <= gamma_1 |a1|;
//      a2 = fl(rho fl(1/v2)), rho the rounded x2 - x0 - u2 a1, gives a2 v2 = rho (1 +
//      theta), |theta| <= gamma_2, so |d_2| <= gamma_4 (|x2 - x0| + |a1 u2|) <= gamma_5 A
//      (as in (1)). Together <= gamma_6 A.
//  (4) The planar term (a1, a2 are exact) lies in a1 pc_0 + a2 pc_1 -+ (|a1| pr_0 + |a2| pr_1).
//  So x - T lies in C -+ (R + 2 gamma_4 R_d + (2 gamma_4 W_r + gamma_6) A), with the exact
//  sums of m - 1 products C = sum_{i>=3} delta_i c_i + a1 pc_0 + a2 pc_1 and R = R_d +
//  |a1| pr_0 + |a2| pr_1.
//  (5) The computed S_c, S_r (three accumulators; any order) differ from C and R by at most
//      gamma_{m-1} R each (Higham (3.4); each term of C is at most the matching term of R).
//  (6) lo = fl(fl(S_c - S_r) - err), hi = fl(fl(S_c + S_r) + err) lose at most (2u + u^2)
//      (|S_c| + S_r) + u err <= 2 gamma_3 R + u err.
// With R <= S_r / (1 - gamma_{m-1}), (1)-(6) need err >= 2 gamma_{m+8} S_r + gamma_9 (W_r +
// 1) A. We compute err = 2 gammaUp(m + 12) S_r + [gammaUp(12) (W_r + 1)] A + kUnderflowSlack
// (the bracket once per table, rounded up) in round-to-nearest: at most six roundings of
// non-negative numbers on any path, each losing a factor >= 1 - u, which the larger
// indices absorb. kUnderflowSlack covers gradual underflow of the products (each
// underflowing operation errs by at most 2^-1075 absolutely; a few hundred of them are
// far below 1e-300). No max_i |x_i - x0| or max_i |delta_i| is needed: the term is
// relative to the radius sum S_r itself plus a tiny multiple of the linear part A.
// (The previous per-product min/max form added gamma_{2m+20} (2 G (W + 2) + ...) with G >=
// max_i |x_i - x0|, W = sum max(|min_i|, |max_i|); for smooth nets S_r << G W. Compared on
// 670,000 bounds, all valences, both layouts, all estimators and both code paths,
// random, huge, tiny and non-finite nets: never looser, at most 2e-12 relatively tighter.)
#include "loopbound/bounds/estimator.h"

#include <immintrin.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <mutex>

#include "loopbound/bounds/patch.h"
#include "loopbound/core/expected.h"

namespace loopbound::bounds {

namespace {

constexpr double kUnitRoundoff = 0x1p-53;
constexpr double kUnderflowSlack = 1e-300;

constexpr double gamma(int k) { return k * kUnitRoundoff / (1.0 - k * kUnitRoundoff); }
/// An upper bound of gamma(k) for k <= 10^6 without a division: k u (1 + 1e-4) >= k u /
/// (1 - k u) when k u <= 1e-4 / 1.0001, and the one rounding of the product is inside the
/// 1e-4 slack.
inline double gammaUp(int k) { return k * (kUnitRoundoff * 1.0001); }

/// Upper bound of the exact sqrt(m0^2 + m1^2 + m2^2) for non-negative doubles m_c (+inf if
/// one is inf or NaN). Three products and two sums err by gamma_3 relatively, the square
/// root halves that and adds u; multiplying by (1 + 2^-50) = (1 + 8u) in round-to-nearest
/// still leaves a factor >= 1 + 6.9u > 1 + 2.6u. That needs the sum of squares s >= 1e-300
/// (so the largest square is normal and an underflowing smaller one errs by < 1e-323, far
/// inside the slack); below, every m_c < 1e-150 and 2 max(m_c) (> sqrt(3) max(m_c), exact
/// doubling) is used. One test of s covers the common case.
[[gnu::always_inline]] inline double normUp(double m0, double m1, double m2) {
  constexpr double kMax = std::numeric_limits<double>::max();
  const double squares = m0 * m0 + m1 * m1 + m2 * m2;
  if (squares >= 1e-300 && squares <= kMax) [[likely]]
    return std::sqrt(squares) * (1.0 + 0x1p-50);
  if (!(squares <= kMax)) return kInfinity;  // inf or NaN (or overflow: still an upper bound)
  return 2.0 * std::max({m0, m1, m2}) + kUnderflowSlack;
}

}  // namespace

namespace {

// Four lanes (x, y, z, unused) in GCC/Clang vector extensions: SSE2 pairs in the portable
// version, one AVX2 register (with fused multiply-adds) in the avx2/fma version.
// The helpers are always inlined, so the "AVX vector return changes the ABI" note of GCC
// (-Wpsabi, reported at the end of the file, hence not popped) concerns no call boundary.
#pragma GCC diagnostic ignored "-Wpsabi"
using Lanes = double __attribute__((vector_size(32)));
[[gnu::always_inline]] inline Lanes splat(double x) { return Lanes{x, x, x, x}; }
/// |a| lane-wise by clearing the sign bits (exact; one AND instead of compare and blend).
[[gnu::always_inline]] inline Lanes lanesAbs(Lanes a) {
  using Bits = std::int64_t __attribute__((vector_size(32)));
  Bits bits;
  std::memcpy(&bits, &a, sizeof a);
  bits &= Bits{INT64_MAX, INT64_MAX, INT64_MAX, INT64_MAX};
  std::memcpy(&a, &bits, sizeof a);
  return a;
}

// c + a b and c - a b: fused (one rounding) in the avx2/fma version, a product and a sum
// otherwise. These two are inlined into the [[gnu::target("avx2,fma")]] entry points only
// (flatten; a target-specific always_inline would be refused in the generic template).
[[gnu::target("avx2,fma")]] inline Lanes fusedMulAdd(Lanes c, Lanes a, Lanes b) {
  return _mm256_fmadd_pd(a, b, c);
}
[[gnu::target("avx2,fma")]] inline Lanes fusedMulSub(Lanes c, Lanes a, Lanes b) {
  return _mm256_fnmadd_pd(a, b, c);
}
/// *p in all four lanes: one broadcast load (GCC builds {x, x, x, x} from a scalar with
/// shuffles instead, which compete with the arithmetic for its ports).
[[gnu::target("avx2,fma")]] inline Lanes broadcastAvx(const double* p) { return _mm256_broadcast_sd(p); }
/// Whether lane 0, 1 or 2 of a mask (all bits set or clear per lane) is set.
[[gnu::target("avx2,fma")]] inline bool anyOfXyz(Lanes mask) { return (_mm256_movemask_pd(mask) & 7) != 0; }
/// The lanes where a or b is NaN (all bits set), in one unordered compare.
[[gnu::target("avx2,fma")]] inline Lanes unorderedAvx(Lanes a, Lanes b) {
  return _mm256_cmp_pd(a, b, _CMP_UNORD_Q);
}
template <bool kFma>
[[gnu::always_inline]] inline Lanes broadcast(const double* p) {
  if constexpr (kFma) return broadcastAvx(p);
  else return splat(*p);
}
using LaneMask = std::int64_t __attribute__((vector_size(32)));
template <bool kFma>
[[gnu::always_inline]] inline LaneMask eitherIsNaN(Lanes a, Lanes b) {
  if constexpr (kFma) {
    LaneMask mask;
    const Lanes bits = unorderedAvx(a, b);
    std::memcpy(&mask, &bits, sizeof mask);
    return mask;
  } else {
    return (a != a) | (b != b);
  }
}
template <bool kFma>
[[gnu::always_inline]] inline Lanes mulAdd(Lanes c, Lanes a, Lanes b) {
  if constexpr (kFma) return fusedMulAdd(c, a, b);
  else return c + a * b;
}
template <bool kFma>
[[gnu::always_inline]] inline Lanes mulSub(Lanes c, Lanes a, Lanes b) {
  if constexpr (kFma) return fusedMulSub(c, a, b);
  else return c - a * b;
}

/// What the kernel reads per point, as a structure of arrays, each value stored four
/// times (kLaneCopies doubles per point; centre and radius are 0 for i < 3): the kernel
/// reads it as a whole register, which the multiply-adds take as a memory operand, instead
/// of a separate broadcast per value (four fewer instructions per point; measured in
/// bench_bounds), and never a vector load plus lane shuffles (which a 32-byte record per
/// point invites).
constexpr int kLaneCopies = 4;
struct PointArrays {
  double* u;       ///< domain position v_i, first component
  double* v;       ///< second component
  double* center;  ///< [c_i - r_i, c_i + r_i] contains [min_i, max_i]
  double* radius;
  /// The four arrays of m points in `storage` (4 kLaneCopies m doubles).
  static PointArrays in(double* storage, int m) {
    const int n = kLaneCopies * m;
    return {storage, storage + n, storage + 2 * n, storage + 3 * n};
  }
  /// Stores x as point i's value (all copies) of `array`.
  static void set(double* array, int i, double x) {
    for (int lane = 0; lane < kLaneCopies; ++lane) array[kLaneCopies * i + lane] = x;
  }
};

/// Point i's value of a PointArrays array in all four lanes: one (unaligned) vector load.
[[gnu::always_inline]] inline Lanes copies(const double* array, int i) {
  Lanes x;
  std::memcpy(&x, array + kLaneCopies * i, sizeof x);
  return x;
}

/// Per-table data of the kernel (header comment): the point arrays, 2 D, 1 / v2, the planar
/// enclosure in centre-radius form and the two coefficients of the rounding term.
struct TableConstants {
  const double* u = nullptr;
  const double* v = nullptr;
  const double* center = nullptr;
  const double* radius = nullptr;
  int numControlPoints = 0;
  double twiceDomainExtent = 0.0;        ///< 2 D, D = max(1, max_{i>=2} max(|u_i|, |v_i|))
  double inverseV2 = 0.0;                ///< fl(1 / v2)
  double planarCenter[2] = {0.0, 0.0};
  double planarRadius[2] = {0.0, 0.0};
  bool hasPlanarTerm = false;            ///< some planar centre or radius is not 0
  double radiusRoundingFactor = 0.0;     ///< 2 gammaUp(m + 12), times S_r
  double linearRoundingFactor = 0.0;     ///< >= gammaUp(12) (W_r + 1), times A
};

constexpr std::size_t kPointDoubles = [] {
  std::size_t total = 0;
  for (int v = kMinValence; v <= kMaxTableValence; ++v) total += 2 * 4 * kLaneCopies * static_cast<std::size_t>(v + 6);
  return total;
}();

/// Centre and radius of [min(a, b, 0), max(a, b, 0)]: c the rounded midpoint, r the
/// smallest double >= both exact distances to the ends. The interval is first widened to
/// contain 0 (header comment: certified ones do). A non-finite table entry is a broken
/// table (CHECK), not a value to compute with.
void centerRadius(double a, double b, double& center, double& radius) {
  LOOPBOUND_CHECK(std::isfinite(a) && std::isfinite(b));
  const double lo = std::min({a, b, 0.0}), hi = std::max({a, b, 0.0});
  center = 0.5 * lo + 0.5 * hi;  // no overflow; a double in [lo, hi]
  radius = std::max(subtractUp(hi, center), subtractUp(center, lo));
}

/// O(m); the point arrays go to `storage` (4 kLaneCopies m doubles; 32-byte aligned, or the
/// kernel's loads straddle cache lines and run slower). Checks the layout the choice of l
/// relies on: v0 = (0, 0), v1 = (1, 0) exactly (tables.h).
TableConstants computeTableConstants(const ValenceTable& table, double* storage) {
  const int m = table.numControlPoints;
  LOOPBOUND_CHECK(m >= 3 && m <= kMaxControlPoints);
  const double* du = table.domainU;
  const double* dv = table.domainV;
  LOOPBOUND_CHECK(du[0] == 0.0 && dv[0] == 0.0 && du[1] == 1.0 && dv[1] == 0.0);
  const PointArrays points = PointArrays::in(storage, m);
  TableConstants constants;
  constants.u = points.u;
  constants.v = points.v;
  constants.center = points.center;
  constants.radius = points.radius;
  constants.numControlPoints = m;
  double radiusSum = 0.0, domainExtent = 1.0;
  for (int i = 0; i < m; ++i) {
    PointArrays::set(points.u, i, du[i]);
    PointArrays::set(points.v, i, dv[i]);
    PointArrays::set(points.center, i, 0.0);
    PointArrays::set(points.radius, i, 0.0);
    if (i >= 2) domainExtent = std::max({domainExtent, std::fabs(du[i]), std::fabs(dv[i])});
    if (i < 3) continue;
    double center = 0.0, radius = 0.0;
    centerRadius(table.deviationMin[i], table.deviationMax[i], center, radius);
    PointArrays::set(points.center, i, center);
    PointArrays::set(points.radius, i, radius);
    radiusSum = addUp(radiusSum, radius);
  }
  constants.twiceDomainExtent = 2.0 * domainExtent;
  constants.inverseV2 = 1.0 / dv[2];
  for (int k = 0; k < 2; ++k) {
    centerRadius(table.planarMin[k], table.planarMax[k], constants.planarCenter[k],
                 constants.planarRadius[k]);
    if (constants.planarCenter[k] != 0.0 || constants.planarRadius[k] != 0.0)
      constants.hasPlanarTerm = true;
  }
  constants.radiusRoundingFactor = 2.0 * gammaUp(m + 12);
  constants.linearRoundingFactor = mulUp(gammaUp(12), addUp(radiusSum, 1.0));
  return constants;
}

/// The constants of a checked-in table (computed on the first bound with that table, then
/// kept for the process; a table is recognised by its address), or nullptr for any other
/// table: the on-demand tables above kMaxTableValence (the patches at such rare vertices pay
/// O(m) per bound for their constants) and the tests' own tables (see boundPatch).
/// Thread-safe. O(1) after the table's first use; that one is O(m).
///
/// Per table, not all at once: a mesh uses a handful of the 2 x 62 tables, and computing them
/// all on the first bound wrote 1.2 MB of point arrays (about 300 page faults) and took
/// 0.7 M instructions, a third of the extra time of a process's first refine() at 0.5% of
/// demo.obj (docs/design/performance.md).
class TableConstantsCache {
 public:
  [[gnu::always_inline]] const TableConstants* find(const ValenceTable& table) {
    const int v = table.valence;
    if (v < kMinValence || v > kMaxTableValence) return nullptr;
    int p = 0;
    if (&table != address_[0][v]) {
      if (&table != address_[1][v]) return nullptr;
      p = 1;
    }
    const TableConstants* ready = ready_[p][v].load(std::memory_order_acquire);
    return ready != nullptr ? ready : fill(p, v);
  }

  /// Only the table addresses; the constants are filled in by find() on first use.
  TableConstantsCache() {
    std::size_t offset = 0;
    for (int p = 0; p < 2; ++p)
      for (int v = kMinValence; v <= kMaxTableValence; ++v) {
        address_[p][v] = findValenceTable(p == 0 ? Parametrization::Exact : Parametrization::Uniform, v);
        offset_[p][v] = offset;
        offset += 4 * kLaneCopies * static_cast<std::size_t>(v + 6);
      }
    LOOPBOUND_CHECK(offset == kPointDoubles);
  }

 private:
  // Out of line and cold: inlined, it made every caller of find() save registers and keep a
  // large frame on each bound (boundPatch: 59 instructions around a 178-instruction kernel).
  [[gnu::noinline, gnu::cold]] const TableConstants* fill(int p, int v) {
    const std::lock_guard<std::mutex> lock(mutex_);
    const TableConstants* ready = ready_[p][v].load(std::memory_order_relaxed);
    if (ready != nullptr) return ready;  // another thread filled it meanwhile
    LOOPBOUND_CHECK(address_[p][v]->numControlPoints == v + 6);
    value_[p][v] = computeTableConstants(*address_[p][v], &points_[offset_[p][v]]);
    ready_[p][v].store(&value_[p][v], std::memory_order_release);
    return &value_[p][v];
  }

  std::array<std::array<const ValenceTable*, kMaxTableValence + 1>, 2> address_{};
  std::array<std::array<std::size_t, kMaxTableValence + 1>, 2> offset_{};
  /// &value_[p][v] once that entry is filled, else nullptr.
  std::array<std::array<std::atomic<const TableConstants*>, kMaxTableValence + 1>, 2> ready_{};
  std::array<std::array<TableConstants, kMaxTableValence + 1>, 2> value_{};
  std::mutex mutex_;
  // Static storage (no allocation, ever; pages of unused tables are never touched), on a
  // cache line: each table's arrays then start on a 32-byte boundary (PointArrays: 32 m
  // bytes each), so no load of four copies straddles two lines. Only 8-byte aligned, half of
  // them did, and the n = 6 kernel ran at 30 M bounds/s instead of 37 M/s (bench_bounds,
  // best of 5 interleaved).
  alignas(64) std::array<double, kPointDoubles> points_;
};

[[gnu::always_inline]] inline const TableConstants* cachedTableConstants(const ValenceTable& table) {
  static TableConstantsCache cache;
  return cache.find(table);
}

/// From the sums over i >= 3 (lane-wise S_c and S_r before the planar term) to the
/// enclosure: the planar term A (p - P), then err = 2 gammaUp(m + 12) S_r + [gammaUp(12)
/// (W_r + 1)] A + slack (header comment). `magnitude` (may be null): max(|lo_c|, |hi_c|) as
/// fl(fl(|S_c| + S_r) + err), the same double (round-to-nearest is symmetric and monotone)
/// from a shorter dependency chain; NaN where lo or hi is.
template <bool kFma>
[[gnu::always_inline]] inline void finishEnclosure(const TableConstants& constants, Lanes a1, Lanes a2,
                                                   Lanes sumC, Lanes sumR, Lanes& lo, Lanes& hi,
                                                   Lanes* magnitude) {
  const Lanes abs1 = lanesAbs(a1), abs2 = lanesAbs(a2);
  if (constants.hasPlanarTerm) {  // n != 6 (exactly zero for the regular tables)
    sumC = mulAdd<kFma>(mulAdd<kFma>(sumC, a1, broadcast<kFma>(&constants.planarCenter[0])), a2,
                        broadcast<kFma>(&constants.planarCenter[1]));
    sumR = mulAdd<kFma>(mulAdd<kFma>(sumR, abs1, broadcast<kFma>(&constants.planarRadius[0])), abs2,
                        broadcast<kFma>(&constants.planarRadius[1]));
  }
  const Lanes linear = (abs1 + abs2) * broadcast<kFma>(&constants.twiceDomainExtent);  // A
  const Lanes err = mulAdd<kFma>(mulAdd<kFma>(splat(kUnderflowSlack), linear,
                                              broadcast<kFma>(&constants.linearRoundingFactor)),
                                 sumR, broadcast<kFma>(&constants.radiusRoundingFactor));
  const Lanes sumLo = (sumC - sumR) - err;
  const Lanes sumHi = (sumC + sumR) + err;
  if (magnitude != nullptr) *magnitude = (lanesAbs(sumC) + sumR) + err;
  // NaN or inf input: "unbounded" (lane-wise: a coordinate whose lo or hi is NaN).
  const Lanes inf = {kInfinity, kInfinity, kInfinity, kInfinity};
  if constexpr (kFma) {
    // One mask test instead of two blends on the common path (no NaN in x, y, z).
    if (!anyOfXyz(unorderedAvx(sumLo, sumHi))) [[likely]] {
      lo = sumLo;
      hi = sumHi;
      return;
    }
  }
  const auto unbounded = eitherIsNaN<kFma>(sumLo, sumHi);
  lo = unbounded ? -inf : sumLo;
  hi = unbounded ? inf : sumHi;
}

/// The signed enclosure [lo_c, hi_c] of (x - T)_c for the net given by `point(i)` (x, y,
/// z, any), with the rounding term of the header comment already added; lane 3 is
/// meaningless. O(m): per point one load, two broadcast-fused multiply-subtracts for d_i,
/// |d_i| and two multiply-adds, on the three coordinates at once.
/// kPoints > 0: compile-time number of control points (the regular case, fully unrolled).
/// `magnitude`: see finishEnclosure.
template <int kPoints, bool kFma, class Net>
[[gnu::always_inline]] inline void signedEnclosureLanes(const TableConstants& constants, const Net& point,
                                                        Lanes& lo, Lanes& hi, Lanes* magnitude = nullptr) {
  const int m = kPoints > 0 ? kPoints : constants.numControlPoints;
  const double* du = constants.u;
  const double* dv = constants.v;
  const double* dc = constants.center;
  const double* dr = constants.radius;

  // x0 and the linear part (a1, a2) of l, lane-wise per coordinate.
  const Lanes x0 = point.wide(0);
  const Lanes a1 = point.wide(1) - x0;
  const Lanes e2 = point.wide(2) - x0;
  const Lanes a2 = mulSub<kFma>(e2, a1, copies(du, 2)) *
                   broadcast<kFma>(&constants.inverseV2);  // any double a2 defines an exact l

  // The d_i loop, three points per step with separate accumulators (short dependency
  // chains): S_c and S_r of the header comment.
  const Lanes zero = {0.0, 0.0, 0.0, 0.0};
  Lanes center[3] = {zero, zero, zero}, radius[3] = {zero, zero, zero};
  auto term = [&](int j, int k) __attribute__((always_inline)) {
    // Lane 3 is never read at the end (only x, y, z are), so for all but the last point
    // the four consecutive doubles x_j, y_j, z_j, x_{j+1} are loaded at once.
    const Lanes e = (j + 1 < m ? point.wide(j) : point(j)) - x0;
    const Lanes d = mulSub<kFma>(mulSub<kFma>(e, a1, copies(du, j)), a2, copies(dv, j));
    center[k] = mulAdd<kFma>(center[k], d, copies(dc, j));
    radius[k] = mulAdd<kFma>(radius[k], lanesAbs(d), copies(dr, j));
  };
  int i = 3;
#pragma GCC unroll 8
  for (; i + 2 < m; i += 3) {
    term(i, 0);
    term(i + 1, 1);
    term(i + 2, 2);
  }
  if (i < m) term(i, 0);
  if (i + 1 < m) term(i + 1, 1);

  finishEnclosure<kFma>(constants, a1, a2, (center[0] + center[1]) + center[2],
                        (radius[0] + radius[1]) + radius[2], lo, hi, magnitude);
}

static_assert(sizeof(Vec3d) == 3 * sizeof(double), "nets are arrays of packed x, y, z");

struct WorldNet {
  const Vec3d* net;
  [[gnu::always_inline]] Lanes operator()(int i) const { return Lanes{net[i].x, net[i].y, net[i].z, 0.0}; }
  /// x_i, y_i, z_i and x_{i+1} (precondition: point i + 1 exists).
  [[gnu::always_inline]] Lanes wide(int i) const {
    Lanes v;
    std::memcpy(&v, &net[i].x, sizeof v);
    return v;
  }
};

struct LocalNet {
  const double (*y)[3];
  [[gnu::always_inline]] Lanes operator()(int i) const { return Lanes{y[i][0], y[i][1], y[i][2], 0.0}; }
  [[gnu::always_inline]] Lanes wide(int i) const {
    Lanes v;
    std::memcpy(&v, &y[i][0], sizeof v);
    return v;
  }
};

static_assert(sizeof(Interval) == 2 * sizeof(double) && offsetof(Interval, hi) == sizeof(double),
              "an Interval is the doubles lo, hi");
/// The three (lo_c, hi_c) pairs from the lanes: two unpacks and three 16-byte stores (GCC's
/// element-wise stores of the same values took five shuffles).
[[gnu::target("avx2,fma")]] inline void storeComponentsAvx(Lanes lo, Lanes hi, Interval* out) {
  const __m256d even = _mm256_unpacklo_pd(lo, hi);  // lo0 hi0 lo2 hi2
  const __m256d odd = _mm256_unpackhi_pd(lo, hi);   // lo1 hi1 lo3 hi3
  _mm_storeu_pd(&out[0].lo, _mm256_castpd256_pd128(even));
  _mm_storeu_pd(&out[1].lo, _mm256_castpd256_pd128(odd));
  _mm_storeu_pd(&out[2].lo, _mm256_extractf128_pd(even, 1));
}

/// Signed and Paper (boundPatch) from the enclosure: Paper's width (h - l)(1 + 2^-50) (the
/// exact error is 0 at the corners, so 0 lies in [l, h] and |x - T| <= h - l; one more
/// rounding), the magnitudes max(|l|, |h|) and the norm. Lane-wise the same operations as
/// per coordinate.
template <bool kFma>
[[gnu::always_inline]] inline void storeBound(Lanes lo, Lanes hi, Lanes magnitude, bool paper,
                                              PatchBound& bound) {
  if (paper) {
    const Lanes width = (hi - lo) * (1.0 + 0x1p-50);
    lo = -width;
    hi = width;
    magnitude = width;
  }
  if constexpr (kFma) {
    storeComponentsAvx(lo, hi, bound.component);
  } else {
    for (int c = 0; c < 3; ++c) bound.component[c] = Interval(lo[c], hi[c]);
  }
  bound.norm = normUp(magnitude[0], magnitude[1], magnitude[2]);
}

/// The enclosure, its magnitudes and the norm in one function, so the lanes never go
/// through memory between them.
template <bool kFma>
[[gnu::always_inline]] inline void signedBoundImpl(const TableConstants& constants, const Vec3d* net,
                                                   bool paper, PatchBound& bound) {
  Lanes lo, hi, magnitude;
  if (constants.numControlPoints == kRegularControlPoints)
    signedEnclosureLanes<kRegularControlPoints, kFma>(constants, WorldNet{net}, lo, hi, &magnitude);
  else
    signedEnclosureLanes<0, kFma>(constants, WorldNet{net}, lo, hi, &magnitude);
  storeBound<kFma>(lo, hi, magnitude, paper, bound);
}

// Two versions, chosen once per process (cpuLevel): AVX2 with FMA, and portable (SSE2 on
// x86-64). Their bounds may differ in the last bits (the fused roundings); both are
// certified by the same argument. (A two-points-per-register AVX-512 version was 3-5%
// faster for n >= 5 and 12% slower for n = 3: the kernel is bound by its latency, not by
// the arithmetic, so it is not worth a third path.)
// The AVX2 entry points: one net (boundPatch), or `count` nets of one table `stride` apart
// in one loop (boundPatches; one net through that loop ran 10% slower than without it).
// The regular valence (n = 6, fully unrolled) has functions of its own: sharing a function
// with the loop over the points of the other valences made it save and restore six
// registers per bound.
template <int kPoints>
[[gnu::always_inline]] inline void signedBoundOne(const TableConstants& constants, const Vec3d* net, bool paper,
                                                  PatchBound& bound) {
  Lanes lo, hi, magnitude;
  signedEnclosureLanes<kPoints, true>(constants, WorldNet{net}, lo, hi, &magnitude);
  storeBound<true>(lo, hi, magnitude, paper, bound);
}
template <int kPoints>
[[gnu::always_inline]] inline void signedBoundsLoop(const TableConstants& constants, const Vec3d* nets,
                                                    std::size_t stride, std::size_t count, bool paper,
                                                    PatchBound* out) {
  for (std::size_t b = 0; b < count; ++b) signedBoundOne<kPoints>(constants, nets + b * stride, paper, out[b]);
}
[[gnu::target("avx2,fma"), gnu::flatten]] void signedBoundsFmaRegular(const TableConstants& constants,
                                                                     const Vec3d* nets, std::size_t stride,
                                                                     std::size_t count, bool paper,
                                                                     PatchBound* out) {
  signedBoundsLoop<kRegularControlPoints>(constants, nets, stride, count, paper, out);
}
[[gnu::target("avx2,fma"), gnu::flatten]] void signedBoundsFmaIrregular(const TableConstants& constants,
                                                                       const Vec3d* nets, std::size_t stride,
                                                                       std::size_t count, bool paper,
                                                                       PatchBound* out) {
  signedBoundsLoop<0>(constants, nets, stride, count, paper, out);
}
[[gnu::target("avx2,fma"), gnu::flatten]] void signedBoundFmaRegular(const TableConstants& constants,
                                                                    const Vec3d* net, bool paper,
                                                                    PatchBound& bound) {
  signedBoundOne<kRegularControlPoints>(constants, net, paper, bound);
}
[[gnu::target("avx2,fma"), gnu::flatten]] void signedBoundFmaIrregular(const TableConstants& constants,
                                                                      const Vec3d* net, bool paper,
                                                                      PatchBound& bound) {
  signedBoundOne<0>(constants, net, paper, bound);
}
void signedBoundPortable(const TableConstants& constants, const Vec3d* net, bool paper,
                         PatchBound& bound) {
  signedBoundImpl<false>(constants, net, paper, bound);
}
/// Four nets: the same code four times in one frame (boundPatches4). (Interleaving the
/// operations of two nets point by point, for n = 6, measured no faster on the 2-core VM,
/// within its noise of about 30%.)
[[gnu::target("avx2,fma"), gnu::flatten]] void signedBound4Fma(const TableConstants* const constants[4],
                                                              const Vec3d* const net[4], bool paper,
                                                              PatchBound out[4]) {
  for (int k = 0; k < 4; ++k) signedBoundImpl<true>(*constants[k], net[k], paper, out[k]);
}
void signedBound4Portable(const TableConstants* const constants[4], const Vec3d* const net[4], bool paper,
                          PatchBound out[4]) {
  for (int k = 0; k < 4; ++k) signedBoundImpl<false>(*constants[k], net[k], paper, out[k]);
}

[[gnu::target("avx2,fma"), gnu::flatten]] void signedEnclosureLocalFma(const TableConstants& constants,
                                                                      const double (*y)[3],
                                                                      double lo[3], double hi[3]) {
  Lanes l, h;
  signedEnclosureLanes<0, true>(constants, LocalNet{y}, l, h);
  for (int c = 0; c < 3; ++c) {
    lo[c] = l[c];
    hi[c] = h[c];
  }
}
void signedEnclosureLocalPortable(const TableConstants& constants, const double (*y)[3],
                                  double lo[3], double hi[3]) {
  Lanes l, h;
  signedEnclosureLanes<0, false>(constants, LocalNet{y}, l, h);
  for (int c = 0; c < 3; ++c) {
    lo[c] = l[c];
    hi[c] = h[c];
  }
}

/// 1: AVX2 and FMA, 0: not both. Once per process.
int cpuLevel() {
  static const int level = [] {
#if defined(__x86_64__) || defined(__i386__)
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") ? 1 : 0;
#else
    return 0;
#endif
  }();
  return level;
}

/// The version for this CPU.
[[gnu::always_inline]] inline void signedBound(const TableConstants& constants, const Vec3d* net,
                                               bool paper, PatchBound& bound) {
  if (cpuLevel() < 1)
    signedBoundPortable(constants, net, paper, bound);
  else if (constants.numControlPoints == kRegularControlPoints)
    signedBoundFmaRegular(constants, net, paper, bound);
  else
    signedBoundFmaIrregular(constants, net, paper, bound);
}

void signedEnclosureLocal(const ValenceTable& table, const double (*y)[3], double lo[3], double hi[3]) {
  alignas(64) double scratch[4 * kLaneCopies * kMaxControlPoints];
  const TableConstants* cached = cachedTableConstants(table);
  const TableConstants constants = cached != nullptr ? *cached : computeTableConstants(table, scratch);
  if (cpuLevel() >= 1)
    signedEnclosureLocalFma(constants, y, lo, hi);
  else
    signedEnclosureLocalPortable(constants, y, lo, hi);
}

/// SignedFrame (header). Returns false (caller falls back to Signed) on a degenerate frame.
///
/// Rigour. x'_i = fl(x_i - x0) = x_i - x0 + eps_i, |eps_ik| <= u |x_i - x0|_k; y_i =
/// fl(R x'_i) = R x'_i + delta_i, |delta_ic| <= gamma_3 sum_k |R_ck| |x'_ik|. Limit and T
/// are linear in the net and commute with translations, and a net's limit and T lie in the
/// convex hull of its points, so (R (x - T))_c = (y-limit - T_y)_c + r_c with
/// |r_c| <= 2 max_i |delta_ic| + 2 sum_k |R_ck| max_i |eps_ik| <= 2 gamma_5 sum_k |R_ck| X_k
/// (X_k = max_i |x'_ik|, exact up to 1 + 2u); we add 2 gamma_8 sum_k |R_ck| X_k. Then
/// |v| <= |R v| / sigma_min(R) and sigma_min(R)^2 = lambda_min(R R^T) >= 1 - eta with
/// eta >= ||R R^T - I||_2, bounded by the sum of |fl(r_j . r_k) - delta_jk| plus their
/// rounding (9 gamma_4 max |r_j|^2); 1 / sqrt(1 - eta) <= 1 + eta for eta <= 1/2.
bool frameBound(const ValenceTable& table, const Vec3d* net, PatchBound& bound) {
  const int m = table.numControlPoints;
  const Vec3d x0 = net[0];
  const Vec3d a = net[1] - x0, b = net[2] - x0;
  const Vec3d normal = glm::cross(a, b);
  const double normalLength = glm::length(normal), aLength = glm::length(a);
  if (!(normalLength > 1e-280 && aLength > 1e-280) || !std::isfinite(normalLength)) return false;
  const Vec3d e3 = normal / normalLength;
  const Vec3d e1 = a / aLength;
  const Vec3d e2 = glm::cross(e3, e1);
  const Vec3d rows[3] = {e1, e2, e3};
  double eta = 0.0, rowMax = 0.0;
  for (int j = 0; j < 3; ++j) {
    rowMax = std::max(rowMax, glm::dot(rows[j], rows[j]));
    for (int k = 0; k < 3; ++k) eta += std::fabs(glm::dot(rows[j], rows[k]) - (j == k ? 1.0 : 0.0));
  }
  eta = (eta + 9.0 * gamma(4) * rowMax) * (1.0 + 0x1p-50);
  if (!(eta <= 0.5)) return false;

  double y[kMaxControlPoints][3];
  double extent[3] = {0.0, 0.0, 0.0};  // X_k
  for (int i = 0; i < m; ++i) {
    const Vec3d d = net[i] - x0;
    for (int k = 0; k < 3; ++k) extent[k] = std::max(extent[k], std::fabs(d[k]));
    for (int c = 0; c < 3; ++c) y[i][c] = glm::dot(rows[c], d);
  }
  double lo[3], hi[3];
  signedEnclosureLocal(table, y, lo, hi);
  double magnitude[3];
  for (int c = 0; c < 3; ++c) {
    const double spill = 2.0 * gamma(8) *
                         (std::fabs(rows[c].x) * extent[0] + std::fabs(rows[c].y) * extent[1] +
                          std::fabs(rows[c].z) * extent[2]) * (1.0 + 0x1p-50);
    magnitude[c] = std::max(std::fabs(lo[c]), std::fabs(hi[c])) + spill;
  }
  const double norm = normUp(magnitude[0], magnitude[1], magnitude[2]) * (1.0 + eta) *
                      (1.0 + 0x1p-50);
  bound.norm = std::isnan(norm) ? kInfinity : norm;
  for (Interval& component : bound.component) component = Interval(-bound.norm, bound.norm);
  return true;
}

/// A table that is not one of the generated ones: its constants per call (O(m)).
[[gnu::noinline]] void signedBoundUncached(const ValenceTable& table, const Vec3d* net, bool paper,
                                           PatchBound& bound) {
  alignas(64) double scratch[4 * kLaneCopies * kMaxControlPoints];
  const TableConstants constants = computeTableConstants(table, scratch);
  signedBound(constants, net, paper, bound);
}

}  // namespace

PatchBound boundPatch(const ValenceTable& table, const Vec3d* net, Estimator estimator) {
  PatchBound bound;
  if (estimator == Estimator::SignedFrame && frameBound(table, net, bound)) return bound;
  const bool paper = estimator == Estimator::Paper;
  const TableConstants* cached = cachedTableConstants(table);
  if (cached == nullptr) [[unlikely]]
    signedBoundUncached(table, net, paper, bound);
  else
    signedBound(*cached, net, paper, bound);
  return bound;
}

void boundPatches(const ValenceTable& table, const Vec3d* nets, std::size_t stride, std::size_t count,
                  Estimator estimator, PatchBound* out) {
  const TableConstants* cached = estimator != Estimator::SignedFrame ? cachedTableConstants(table) : nullptr;
  if (cached == nullptr) [[unlikely]] {  // the frame estimator, or a table without stored constants
    for (std::size_t b = 0; b < count; ++b) out[b] = boundPatch(table, nets + b * stride, estimator);
    return;
  }
  const bool paper = estimator == Estimator::Paper;
  if (cpuLevel() < 1) {
    for (std::size_t b = 0; b < count; ++b) signedBoundPortable(*cached, nets + b * stride, paper, out[b]);
  } else if (cached->numControlPoints == kRegularControlPoints) {
    signedBoundsFmaRegular(*cached, nets, stride, count, paper, out);
  } else {
    signedBoundsFmaIrregular(*cached, nets, stride, count, paper, out);
  }
}

void boundPatches4(const ValenceTable* const table[4], const Vec3d* const net[4], Estimator estimator,
                   PatchBound out[4]) {
  const TableConstants* constants[4];
  bool cached = estimator != Estimator::SignedFrame;  // the frame estimator: one by one
  for (int k = 0; k < 4 && cached; ++k) cached = (constants[k] = cachedTableConstants(*table[k])) != nullptr;
  if (!cached) [[unlikely]] {
    for (int k = 0; k < 4; ++k) out[k] = boundPatch(*table[k], net[k], estimator);
    return;
  }
  const bool paper = estimator == Estimator::Paper;
  if (cpuLevel() >= 1)
    signedBound4Fma(constants, net, paper, out);
  else
    signedBound4Portable(constants, net, paper, out);
}

double vertexError(int valence, const Vec3d* net) {
  const PatchStencils& stencils = PatchStencils::forValence(valence);
  double worst = 0.0;
  for (int j = 0; j < 3; ++j)
    worst = std::max(worst, glm::length(net[j] - stencils.cornerLimit(j, net)));
  return worst;
}

double boxBound(const Vec3d* net, int numControlPoints) {
  Vec3d lo = net[0], hi = net[0];
  for (int i = 1; i < numControlPoints; ++i) {
    lo = glm::min(lo, net[i]);
    hi = glm::max(hi, net[i]);
  }
  // Widths rounded up per operation, then the norm rounded up.
  const double w0 = roundUp(hi.x - lo.x), w1 = roundUp(hi.y - lo.y), w2 = roundUp(hi.z - lo.z);
  const double norm = normUp(w0, w1, w2);
  return std::isnan(norm) ? kInfinity : norm;
}

}  // namespace loopbound::bounds
