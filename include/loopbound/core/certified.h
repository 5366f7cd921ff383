// Conservative rounding for everything that feeds a guarantee (STYLE.md #5).
//
// We do not change the FPU rounding mode (that is global state, unsafe in a library).
// Instead every bound is computed in round-to-nearest and then widened: one nextafter
// step toward +inf per operation covers the 0.5 ulp error of that operation. Interval
// does this per operation (outward); roundUp/roundDown are the scalar helpers.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>

namespace loopbound {

inline constexpr double kInfinity = std::numeric_limits<double>::infinity();

/// Next double above x (x itself if +inf). Turns a round-to-nearest result into an upper
/// bound of the exact result of the single operation that produced it.
inline double roundUp(double x) { return std::nextafter(x, kInfinity); }
/// Next double below x.
inline double roundDown(double x) { return std::nextafter(x, -kInfinity); }

/// Upper bound of a + b, a * b for nonnegative arguments (the common case in bound sums).
inline double addUp(double a, double b) { return roundUp(a + b); }
inline double mulUp(double a, double b) { return roundUp(a * b); }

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
