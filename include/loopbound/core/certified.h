// Conservative rounding for everything that feeds a guarantee (STYLE.md #5).
//
// We do not change the FPU rounding mode (that is global state, unsafe in a library).
// Instead every bound is computed in round-to-nearest and then widened: one nextafter
// step toward +inf per operation covers the 0.5 ulp error of that operation. Interval
// does this per operation (outward); roundUp/roundDown are the scalar helpers. Hot loops
// avoid even that and add one a-posteriori gamma_k-style term per sum instead (e.g.
// bounds/estimator.cpp).
#pragma once

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>

namespace loopbound {

inline constexpr double kInfinity = std::numeric_limits<double>::infinity();

/// The largest coordinate magnitude the refiner accepts (validateMesh, setPositions): 2^500,
/// about 3.3e150. The bounds square patch-sized values (norms, least squares), which
/// overflow near 2^512: demo.obj scaled by 2^520 still met its eps (with wider bounds), by
/// 2^525 every bound was infinite and the refinement ran to its triangle cap. Tiny
/// coordinates need no limit: their bounds only widen as they underflow.
inline constexpr double kMaxCoordinateMagnitude = 0x1p500;

/// Exactly std::nextafter(x, +inf), inline and constexpr (the libm call is not inlined and
/// cost a few percent of the hot paths). Finite non-zero x: the next double toward +inf is
/// one unit up in the bit pattern for x > 0 and one down for x < 0 (IEEE 754 orders
/// magnitudes like their bit patterns); +-0 -> the smallest subnormal; +inf and NaN stay;
/// -inf -> -DBL_MAX; -denorm_min -> -0.
constexpr double nextUp(double x) {
  if (!(x < kInfinity)) return x;
  if (x == 0.0) return std::numeric_limits<double>::denorm_min();
  const auto bits = std::bit_cast<std::uint64_t>(x);
  return std::bit_cast<double>(x > 0.0 ? bits + 1 : bits - 1);
}
/// Exactly std::nextafter(x, -inf), the mirror image of nextUp.
constexpr double nextDown(double x) {
  if (!(x > -kInfinity)) return x;
  if (x == 0.0) return -std::numeric_limits<double>::denorm_min();
  const auto bits = std::bit_cast<std::uint64_t>(x);
  return std::bit_cast<double>(x > 0.0 ? bits - 1 : bits + 1);
}

/// nextUp for x >= +0, +inf or NaN, without a branch: one unit up in the bit pattern unless
/// x is +inf or NaN (+0 -> the smallest subnormal, as nextUp). For the last rounding of a
/// bound in the hot loops, where a bound is a sum of norms. Precondition: x is not negative
/// and not -0 (for those the step would go down).
constexpr double nextUpNonNegative(double x) {
  return std::bit_cast<double>(std::bit_cast<std::uint64_t>(x) + (x < kInfinity ? 1u : 0u));
}

/// Next double above x (x itself if +inf). Turns a round-to-nearest result into an upper
/// bound of the exact result of the single operation that produced it.
constexpr double roundUp(double x) { return nextUp(x); }
/// Next double below x.
constexpr double roundDown(double x) { return nextDown(x); }

/// Upper bound of a + b, a * b for nonnegative arguments (the common case in bound sums).
constexpr double addUp(double a, double b) { return roundUp(a + b); }
constexpr double mulUp(double a, double b) { return roundUp(a * b); }

/// The smallest double >= the exact a + b: the rounded sum, one ulp up only when TwoSum
/// (Knuth; exact in round-to-nearest without contraction) says the rounding went down.
/// Tighter than addUp, which always steps: an exact sum stays as it is, so a bound b <= eps - r
/// gives addTightUp(b, r) <= eps. Finite arguments (no overflow).
inline double addTightUp(double a, double b) {
  const double s = a + b;
  const double bv = s - a;
  const double error = (a - (s - bv)) + (b - bv);  // s + error == a + b exactly
  return error > 0.0 ? nextUp(s) : s;
}
/// The smallest double >= the exact a - b.
inline double subtractUp(double a, double b) { return addTightUp(a, -b); }
/// The largest double <= the exact a - b.
inline double subtractDown(double a, double b) { return -addTightUp(-a, b); }

/// A closed interval [lo, hi] with outward-rounded arithmetic. Every operation returns an
/// interval that contains the exact result for all arguments in the operands.
struct Interval {
  double lo = 0.0;
  double hi = 0.0;

  constexpr Interval() = default;
  constexpr Interval(double x) : lo(x), hi(x) {}  // NOLINT: a point is an interval
  constexpr Interval(double l, double h) : lo(l), hi(h) {}

  [[nodiscard]] double width() const { return roundUp(hi - lo); }
  [[nodiscard]] double magnitude() const { return std::max(std::fabs(lo), std::fabs(hi)); }
  [[nodiscard]] bool contains(double x) const { return lo <= x && x <= hi; }

  friend Interval operator+(Interval a, Interval b) {
    return {roundDown(a.lo + b.lo), roundUp(a.hi + b.hi)};
  }
  friend Interval operator-(Interval a, Interval b) {
    return {roundDown(a.lo - b.hi), roundUp(a.hi - b.lo)};
  }
  friend Interval operator-(Interval a) { return {-a.hi, -a.lo}; }
  friend Interval operator*(Interval a, Interval b) {
    const double p0 = a.lo * b.lo, p1 = a.lo * b.hi, p2 = a.hi * b.lo, p3 = a.hi * b.hi;
    return {roundDown(std::min({p0, p1, p2, p3})), roundUp(std::max({p0, p1, p2, p3}))};
  }
  Interval& operator+=(Interval b) { return *this = *this + b; }
  Interval& operator-=(Interval b) { return *this = *this - b; }
  Interval& operator*=(Interval b) { return *this = *this * b; }

  /// Smallest interval containing both.
  friend Interval hull(Interval a, Interval b) {
    return {std::min(a.lo, b.lo), std::max(a.hi, b.hi)};
  }
};

}  // namespace loopbound
