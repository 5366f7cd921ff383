// core/certified.h: the directed-rounding helpers every bound is built from. Each claim is
// checked against an independent reference: std::nextafter for nextUp/nextDown, and for the
// sums an exact comparison in long double (x86-64: 64-bit mantissa; the sum or difference of
// two doubles whose exponents differ by d needs at most 54 + d bits, so with the exponents
// below, 0..9, it is exact there).
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "loopbound/core/certified.h"

namespace loopbound {
namespace {

static_assert(std::numeric_limits<long double>::digits >= 64, "the exact reference needs x87 long double");

TEST(Certified, NextUpAndNextDownAreNextafter) {
  const double specials[] = {0.0, -0.0, 1.0, -1.0, std::numeric_limits<double>::denorm_min(),
                             -std::numeric_limits<double>::denorm_min(), std::numeric_limits<double>::min(),
                             std::numeric_limits<double>::max(), -std::numeric_limits<double>::max(), kInfinity,
                             -kInfinity, 0x1p-1074, 0x1p52, 3.0 * 0x1p-1060};
  for (double x : specials) {
    EXPECT_EQ(nextUp(x), std::nextafter(x, kInfinity)) << x;
    EXPECT_EQ(nextDown(x), std::nextafter(x, -kInfinity)) << x;
  }
  EXPECT_TRUE(std::isnan(nextUp(std::nan(""))));
}

TEST(Certified, NextUpNonNegativeIsNextUpOnItsDomain) {
  std::mt19937_64 rng(11);
  std::vector<double> values{0.0, std::numeric_limits<double>::denorm_min(), std::numeric_limits<double>::min(), 1.0,
                             std::numeric_limits<double>::max(), kInfinity, 0x1p52, 3.0 * 0x1p-1060};
  for (int i = 0; i < 10000; ++i) values.push_back(std::bit_cast<double>(rng() >> 1));  // every positive pattern (and NaNs)
  for (double x : values) {
    if (std::isnan(x)) {
      EXPECT_TRUE(std::isnan(nextUpNonNegative(x)));
      continue;
    }
    EXPECT_EQ(std::bit_cast<std::uint64_t>(nextUpNonNegative(x)), std::bit_cast<std::uint64_t>(std::nextafter(x, kInfinity))) << x;
  }
}

TEST(Certified, TightDirectedSumsAreTheNearestSafeDoubles) {
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> mantissa(1.0, 2.0);
  std::uniform_int_distribution<int> exponent(0, 9), sign(0, 1);
  auto draw = [&] { return (sign(rng) ? -1.0 : 1.0) * std::ldexp(mantissa(rng), exponent(rng)); };
  int exactCases = 0, roundedCases = 0;
  for (int i = 0; i < 200000; ++i) {
    const double a = draw(), b = draw();
    const long double sum = static_cast<long double>(a) + b, difference = static_cast<long double>(a) - b;
    const double up = addTightUp(a, b);
    // up is an upper bound and the smallest one: the double below it is below the sum.
    ASSERT_GE(static_cast<long double>(up), sum) << a << " + " << b;
    ASSERT_LT(static_cast<long double>(nextDown(up)), sum) << a << " + " << b;
    const double upDifference = subtractUp(a, b), downDifference = subtractDown(a, b);
    ASSERT_GE(static_cast<long double>(upDifference), difference);
    ASSERT_LT(static_cast<long double>(nextDown(upDifference)), difference);
    ASSERT_LE(static_cast<long double>(downDifference), difference);
    ASSERT_GT(static_cast<long double>(nextUp(downDifference)), difference);
    (static_cast<long double>(a + b) == sum ? exactCases : roundedCases)++;
  }
  // Both branches were exercised, and an exact sum is never stepped (unlike addUp).
  EXPECT_GT(exactCases, 1000);
  EXPECT_GT(roundedCases, 1000);
  EXPECT_EQ(addTightUp(0.5, 0.25), 0.75);
  EXPECT_EQ(subtractDown(1.0, 0.25), 0.75);
  EXPECT_GT(addUp(0.5, 0.25), 0.75);
}

TEST(Certified, IntervalOperationsContainTheExactResults) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> value(-4.0, 4.0);
  for (int i = 0; i < 100000; ++i) {
    double a0 = value(rng), a1 = value(rng), b0 = value(rng), b1 = value(rng);
    if (a0 > a1) std::swap(a0, a1);
    if (b0 > b1) std::swap(b0, b1);
    const Interval a(a0, a1), b(b0, b1);
    const Interval sum = a + b, difference = a - b, product = a * b;
    for (double x : {a0, a1, 0.5 * (a0 + a1)})
      for (double y : {b0, b1, 0.5 * (b0 + b1)}) {
        const long double lx = x, ly = y;
        ASSERT_LE(static_cast<long double>(sum.lo), lx + ly);
        ASSERT_GE(static_cast<long double>(sum.hi), lx + ly);
        ASSERT_LE(static_cast<long double>(difference.lo), lx - ly);
        ASSERT_GE(static_cast<long double>(difference.hi), lx - ly);
        // The long double product is rounded to 64 bits (2^-64 relative), far inside the
        // half ulp (2^-54 relative) by which the outward-rounded ends clear the exact one.
        ASSERT_LE(static_cast<long double>(product.lo), lx * ly);
        ASSERT_GE(static_cast<long double>(product.hi), lx * ly);
      }
  }
}

}  // namespace
}  // namespace loopbound
