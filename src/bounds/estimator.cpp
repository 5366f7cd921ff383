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
// Rounding argument (u = 2^-53, gamma_k = k u / (1 - k u), Higham's notation). Per world
// coordinate, with G := B + (|a1| + |a2|) D, B = max_i |fl(x_i - x0)| (1 + 2u), D =
// max_i max(|u_i|, |v_i|), W = sum_{i>=3} max(|max_i|, |min_i|), P_k = max(|planarMin_k|,
// |planarMax_k|):
//  (1) fl(d_i) = fl(fl(fl(x_i - x0) - fl(a1 u_i)) - fl(a2 v_i)) differs from d_i by at most
//      gamma_3 (|x_i - x0| + |a1 u_i| + |a2 v_i|) <= gamma_3 G (an FMA only removes roundings).
//  (2) d -> min(d max_i, d min_i) (and max) is max(|max_i|, |min_i|)-Lipschitz, so (1) moves
//      the i-th term by <= gamma_3 G w_i; rounding the product adds u |d_i| w_i (rounding is
//      monotone, so min of rounded = rounded min).
//  (3) the corner residues: d_1 = (x1 - x0) - fl(x1 - x0), |d_1| <= u G; a2 = fl(r fl(1/v2))
//      gives a2 v2 = r (1 + e1)(1 + e2) with r the rounded numerator, so |d_2| <= gamma_5 G;
//      |b_j - L_j| <= 1 (both lie in [0, 1]: Loop's weights are non-negative and sum to 1),
//      so they add <= 2 gamma_6 G.
//  (4) the sum of the m - 3 + 2 rounded terms adds gamma_{m} (G W + |a1| P_0 + |a2| P_1)
//      (1 + gamma_4).
//  (5) computing the error term itself (about 10 operations on non-negative numbers) and
//      the final lo - err, hi + err (<= u (|lo| + err), |lo| bounded by the bracket of (4))
//      lose at most a factor (1 + 12 u) and one more gamma_1 of the bracket.
// Everything is <= gamma_{2m+20} (2 G (W + 2) + |a1| P_0 + |a2| P_1), which is what we add
// (the factor 2 and the index 2m + 20 > m + 12 absorb every (1 + O(u)) factor above), plus
// kUnderflowSlack per component for gradual underflow of the products (each underflowing
// operation errs by at most 2^-1075 absolutely; a few dozen of them are far below 1e-300).
#include "loopbound/bounds/estimator.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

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

/// Upper bound of the exact sqrt(m0^2 + m1^2 + m2^2) for non-negative doubles m_c.
/// Three products and two sums err by gamma_3 relatively, the square root halves that and
/// adds u; multiplying by (1 + 2^-50) = (1 + 8u) in round-to-nearest still leaves a factor
/// >= 1 + 6.9u > 1 + 2.6u. Below 1e-150 the squares may underflow; then 2 max(m_c)
/// (> sqrt(3) max(m_c), exact doubling) is used.
double normUp(double m0, double m1, double m2) {
  constexpr double kMax = std::numeric_limits<double>::max();
  if (!(m0 <= kMax && m1 <= kMax && m2 <= kMax)) return kInfinity;  // inf or NaN
  const double largest = std::max({m0, m1, m2});
  if (largest < 1e-150) return 2.0 * largest + kUnderflowSlack;
  return std::sqrt(m0 * m0 + m1 * m1 + m2 * m2) * (1.0 + 0x1p-50);
}

}  // namespace

namespace {

// Four lanes (x, y, z, unused) in GCC/Clang vector extensions: SSE2 pairs by default, one
// AVX2 register in the avx2 clone of signedEnclosure (target_clones below).
// The helpers are always inlined, so the "AVX vector return changes the ABI" note of GCC
// (-Wpsabi, reported at the end of the file, hence not popped) concerns no call boundary.
#pragma GCC diagnostic ignored "-Wpsabi"
using Lanes = double __attribute__((vector_size(32)));
[[gnu::always_inline]] inline Lanes lanesMin(Lanes a, Lanes b) { return b < a ? b : a; }
[[gnu::always_inline]] inline Lanes lanesMax(Lanes a, Lanes b) { return a < b ? b : a; }
/// |a| lane-wise by clearing the sign bits (exact; one AND instead of compare and blend).
[[gnu::always_inline]] inline Lanes lanesAbs(Lanes a) {
  using Bits = std::int64_t __attribute__((vector_size(32)));
  Bits bits;
  std::memcpy(&bits, &a, sizeof a);
  bits &= Bits{INT64_MAX, INT64_MAX, INT64_MAX, INT64_MAX};
  std::memcpy(&a, &bits, sizeof a);
  return a;
}

/// Per-table constants of the rounding term (header comment): W = sum_{i>=3}
/// max(|max_i|, |min_i|) and D = max_{i>=2} max(|u_i|, |v_i|) (the points whose d_i carry
/// the a1 u_i + a2 v_i rounding of (1); d_1 is bounded separately in (3)).
struct TableConstants {
  double lipschitzSum = 0.0;
  double domainExtent = 0.0;
  double inverseV2 = 0.0;  ///< fl(1 / v2), the same double the per-call division gave
  bool layoutChecked = false;  ///< v0 = (0, 0), v1 = (1, 0) verified (generated tables)
};

/// O(m). Two accumulators for W; the order is fixed, so the result is reproducible.
TableConstants computeTableConstants(const ValenceTable& table) {
  const int m = table.numControlPoints;
  const double* du = table.domainU;
  const double* dv = table.domainV;
  const double* dmax = table.deviationMax;
  const double* dmin = table.deviationMin;
  double lipschitzEven = 0.0, lipschitzOdd = 0.0;
  double domainExtent = std::max(std::fabs(du[2]), std::fabs(dv[2]));
  int i = 3;
  for (; i + 1 < m; i += 2) {
    lipschitzEven += std::max(std::fabs(dmax[i]), std::fabs(dmin[i]));
    lipschitzOdd += std::max(std::fabs(dmax[i + 1]), std::fabs(dmin[i + 1]));
    domainExtent = std::max(domainExtent, std::max(std::max(std::fabs(du[i]), std::fabs(dv[i])),
                                                   std::max(std::fabs(du[i + 1]), std::fabs(dv[i + 1]))));
  }
  if (i < m) {
    lipschitzEven += std::max(std::fabs(dmax[i]), std::fabs(dmin[i]));
    domainExtent = std::max(domainExtent, std::max(std::fabs(du[i]), std::fabs(dv[i])));
  }
  return {lipschitzEven + lipschitzOdd, domainExtent, 1.0 / dv[2]};
}

/// W and D of `table`: O(1) for the generated tables (computed once, on first use, for
/// every valence and both parametrizations; a table is recognised by its address), O(m)
/// for any other table (tests build their own). Thread-safe (static initialization).
[[gnu::always_inline]] inline TableConstants tableConstants(const ValenceTable& table) {
  struct Cache {
    std::array<std::array<TableConstants, kMaxValence + 1>, 2> value{};
    std::array<std::array<const ValenceTable*, kMaxValence + 1>, 2> address{};
    Cache() {
      for (int v = kMinValence; v <= kMaxValence; ++v) {
        address[0][v] = findValenceTable(Parametrization::Exact, v);
        address[1][v] = findValenceTable(Parametrization::Uniform, v);
        for (int p = 0; p < 2; ++p) {
          const ValenceTable& t = *address[p][v];
          LOOPBOUND_CHECK(t.domainU[0] == 0.0 && t.domainV[0] == 0.0 && t.domainU[1] == 1.0 &&
                          t.domainV[1] == 0.0);
          value[p][v] = computeTableConstants(t);
          value[p][v].layoutChecked = true;
        }
      }
    }
  };
  static const Cache cache;
  const int v = table.valence;
  if (v >= kMinValence && v <= kMaxValence) {
    if (&table == cache.address[0][v]) return cache.value[0][v];
    if (&table == cache.address[1][v]) return cache.value[1][v];
  }
  return computeTableConstants(table);
}

/// The signed enclosure [lo_c, hi_c] of (x - T)_c for the net given by `point(i)` (x, y,
/// z, 0), with the rounding term of the header comment already added. O(m) per coordinate.
/// kPoints > 0: compile-time number of control points (the regular case, fully unrolled).
template <int kPoints, class Net>
[[gnu::always_inline]] inline void signedEnclosureLanes(const ValenceTable& table, const Net& point,
                                                        Lanes& lo, Lanes& hi) {
  const int m = kPoints > 0 ? kPoints : table.numControlPoints;
  const double* du = table.domainU;
  const double* dv = table.domainV;
  const double* dmax = table.deviationMax;
  const double* dmin = table.deviationMin;
  // W, D and 1 / v2 depend on the table only: precomputed once per generated table (the
  // same operations, hence the same doubles, as for any other table).
  const TableConstants constants = tableConstants(table);
  // The choice of l below needs v0 = (0, 0) and v1 = (1, 0) exactly (tables.h layout);
  // checked once per generated table (they are immutable), per call for any other.
  LOOPBOUND_CHECK(constants.layoutChecked ||
                  (du[0] == 0.0 && dv[0] == 0.0 && du[1] == 1.0 && dv[1] == 0.0));
  const double u2 = du[2];

  // x0, the linear part (a1, a2) of l, and B (extent), all lane-wise per coordinate.
  const Lanes x0 = point(0);
  const Lanes a1 = point(1) - x0;
  const Lanes e2 = point(2) - x0;
  const Lanes a2 = (e2 - u2 * a1) * constants.inverseV2;  // any double a2 defines an exact l
  Lanes extent = lanesMax(lanesAbs(a1), lanesAbs(e2));
  const double lipschitzSum = constants.lipschitzSum;  // W
  const double domainExtent = constants.domainExtent;  // D

  // The d_i loop, two points per step with separate accumulators (shorter add chains).
  const Lanes zero = {0.0, 0.0, 0.0, 0.0};
  Lanes sumLo = zero, sumHi = zero, sumLo2 = zero, sumHi2 = zero, extent2 = zero;
  auto term = [&](int j, Lanes& accLo, Lanes& accHi, Lanes& accExtent) __attribute__((always_inline)) {
    // Lane 3 is never read at the end (only x, y, z are), so for all but the last point
    // the four consecutive doubles x_j, y_j, z_j, x_{j+1} are loaded at once.
    const Lanes e = (j + 1 < m ? point.wide(j) : point(j)) - x0;
    accExtent = lanesMax(accExtent, lanesAbs(e));
    const Lanes d = e - a1 * du[j] - a2 * dv[j];
    const Lanes p = d * dmax[j], q = d * dmin[j];
    accLo += lanesMin(p, q);
    accHi += lanesMax(p, q);
  };
  int i = 3;
  for (; i + 1 < m; i += 2) {
    term(i, sumLo, sumHi, extent);
    term(i + 1, sumLo2, sumHi2, extent2);
  }
  if (i < m) term(i, sumLo, sumHi, extent);
  sumLo += sumLo2;
  sumHi += sumHi2;
  extent = lanesMax(extent, extent2);

  // Planar term A (p - P) and the rounding term.
  const double pMin0 = table.planarMin[0], pMax0 = table.planarMax[0];
  const double pMin1 = table.planarMin[1], pMax1 = table.planarMax[1];
  const double planarMag0 = std::max(std::fabs(pMin0), std::fabs(pMax0));
  const double planarMag1 = std::max(std::fabs(pMin1), std::fabs(pMax1));
  const Lanes p0 = a1 * pMin0, q0 = a1 * pMax0, p1 = a2 * pMin1, q1 = a2 * pMax1;
  sumLo += lanesMin(p0, q0) + lanesMin(p1, q1);
  sumHi += lanesMax(p0, q0) + lanesMax(p1, q1);
  const Lanes abs1 = lanesAbs(a1), abs2 = lanesAbs(a2);
  const Lanes bigG = extent * (1.0 + 2.0 * kUnitRoundoff) + (abs1 + abs2) * domainExtent;
  const Lanes err = gammaUp(2 * m + 20) *
                        (2.0 * bigG * (lipschitzSum + 2.0) + abs1 * planarMag0 + abs2 * planarMag1) +
                    kUnderflowSlack;
  sumLo -= err;
  sumHi += err;
  // NaN or inf input: "unbounded" (lane-wise: a coordinate whose lo or hi is NaN).
  const auto unbounded = (sumLo != sumLo) | (sumHi != sumHi);
  const Lanes inf = {kInfinity, kInfinity, kInfinity, kInfinity};
  lo = unbounded ? -inf : sumLo;
  hi = unbounded ? inf : sumHi;
}

/// The same into per-coordinate arrays.
template <int kPoints, class Net>
[[gnu::always_inline]] inline void signedEnclosureImpl(const ValenceTable& table, const Net& point,
                                                       double lo[3], double hi[3]) {
  Lanes l, h;
  signedEnclosureLanes<kPoints>(table, point, l, h);
  for (int c = 0; c < 3; ++c) {
    lo[c] = l[c];
    hi[c] = h[c];
  }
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

// Function multiversioning: the loader picks the AVX2 clone where the CPU has it (the
// arithmetic, hence the bound, is the same in both: no FMA contraction is assumed).
/// Signed and Paper (boundPatch): the enclosure, its magnitudes and the norm in one clone,
/// so the lanes never go through memory between them. Lane-wise the same operations as
/// per coordinate: Paper's width (h - l)(1 + 2^-50) (the exact error is 0 at the corners,
/// so 0 lies in [l, h] and |x - T| <= h - l; one more rounding), magnitude max(|l|, |h|).
[[gnu::target_clones("avx2", "default")]] void signedBound(const ValenceTable& table, const Vec3d* net,
                                                           bool paper, PatchBound& bound) {
  Lanes lo, hi;
  if (table.numControlPoints == kRegularControlPoints)
    signedEnclosureLanes<kRegularControlPoints>(table, WorldNet{net}, lo, hi);
  else
    signedEnclosureLanes<0>(table, WorldNet{net}, lo, hi);
  if (paper) {
    const Lanes width = (hi - lo) * (1.0 + 0x1p-50);
    lo = -width;
    hi = width;
  }
  const Lanes magnitude = lanesMax(lanesAbs(lo), lanesAbs(hi));
  for (int c = 0; c < 3; ++c) bound.component[c] = Interval(lo[c], hi[c]);
  bound.norm = normUp(magnitude[0], magnitude[1], magnitude[2]);
}

[[gnu::target_clones("avx2", "default")]] void signedEnclosureLocal(const ValenceTable& table,
                                                                    const double (*y)[3],
                                                                    double lo[3], double hi[3]) {
  signedEnclosureImpl<0>(table, LocalNet{y}, lo, hi);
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

}  // namespace

PatchBound boundPatch(const ValenceTable& table, const Vec3d* net, Estimator estimator) {
  PatchBound bound;
  if (estimator == Estimator::SignedFrame && frameBound(table, net, bound)) return bound;
  signedBound(table, net, estimator == Estimator::Paper, bound);
  return bound;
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
