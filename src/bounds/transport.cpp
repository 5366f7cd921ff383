// Bound transport (include/loopbound/bounds/transport.h): the affine fit and the certified
// scale and offset.
#include "loopbound/bounds/transport.h"

#include <algorithm>
#include <cmath>

#include <glm/mat3x3.hpp>

#include "loopbound/core/certified.h"

namespace loopbound::bounds {
namespace {

/// A relative bound of the round-off of a few floating-point operations on these values:
/// gamma_5 = 5u / (1 - 5u) < 5.6e-16 for a product-and-sum chain of five operations (Higham,
/// Accuracy and Stability, Lemma 3.1), widened to 1e-15.
constexpr double kFewOps = 1e-15;

bool finite(const glm::dmat3& m) {
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r)
      if (!std::isfinite(m[c][r])) return false;
  return true;
}
bool finite(const Vec3d& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }
double maxAbs(const Vec3d& v) { return std::max({std::fabs(v.x), std::fabs(v.y), std::fabs(v.z)}); }

/// An upper bound of ||A||_2: sqrt of the largest Gershgorin row sum of A^T A (symmetric
/// positive semi-definite, so its largest eigenvalue ||A||_2^2 is at most every bound of
/// Gershgorin's discs), each entry widened by its round-off (gamma_3 of |A|^T |A|).
double spectralNormUpperBound(const glm::dmat3& A) {
  double largest = 0.0;
  for (int r = 0; r < 3; ++r) {
    double row = 0.0, rowAbs = 0.0;
    for (int c = 0; c < 3; ++c) {
      double entry = 0.0, entryAbs = 0.0;
      for (int k = 0; k < 3; ++k) entry += A[r][k] * A[c][k], entryAbs += std::fabs(A[r][k] * A[c][k]);  // (A^T A)_rc
      row += std::fabs(entry), rowAbs += entryAbs;
    }
    // Exact row sum <= computed (1 + kFewOps) + kFewOps * rowAbs: three sums of three terms.
    largest = std::max(largest, addUp(mulUp(row, 1.0 + kFewOps), mulUp(kFewOps, rowAbs)));
  }
  return mulUp(std::sqrt(largest), 1.0 + kFewOps);  // (sqrt is correctly rounded)
}

/// A lower bound of the smallest singular value of A: sqrt of the smallest Gershgorin lower
/// end of A^T A, B_rr - sum_{c != r} |B_rc|, less the round-off of the entries (0 where
/// that is negative).
double smallestSingularLowerBound(const glm::dmat3& A) {
  double smallest = kInfinity;
  for (int r = 0; r < 3; ++r) {
    double low = 0.0, rowAbs = 0.0;
    for (int c = 0; c < 3; ++c) {
      double entry = 0.0, entryAbs = 0.0;
      for (int k = 0; k < 3; ++k) entry += A[r][k] * A[c][k], entryAbs += std::fabs(A[r][k] * A[c][k]);
      low += c == r ? entry : -std::fabs(entry);
      rowAbs += entryAbs;
    }
    smallest = std::min(smallest, low - 2.0 * kFewOps * rowAbs);
  }
  return smallest > 0.0 ? std::sqrt(smallest) * (1.0 - kFewOps) : 0.0;
}

}  // namespace

BoundTransport boundTransport(std::span<const Vec3d> before, std::span<const Vec3d> after) {
  const BoundTransport none{kInfinity, kInfinity, 0.0};
  if (before.empty() || before.size() != after.size()) return none;
  const auto count = static_cast<double>(before.size());
  Vec3d meanBefore(0.0), meanAfter(0.0);
  double scaleBefore = 0.0, scaleAfter = 0.0;
  for (std::size_t i = 0; i < before.size(); ++i) {
    if (!finite(before[i]) || !finite(after[i])) return none;
    meanBefore += before[i], meanAfter += after[i];
    scaleBefore = std::max(scaleBefore, maxAbs(before[i]));
    scaleAfter = std::max(scaleAfter, maxAbs(after[i]));
  }
  meanBefore /= count, meanAfter /= count;
  // The normal equations of after - meanAfter ~ A (before - meanBefore). (Column-major:
  // glm's m[c][r]; outer products as sums of columns.)
  glm::dmat3 spread(0.0), cross(0.0);
  for (std::size_t i = 0; i < before.size(); ++i) {
    const Vec3d p = before[i] - meanBefore, q = after[i] - meanAfter;
    for (int c = 0; c < 3; ++c) spread[c] += p[c] * p, cross[c] += p[c] * q;
  }
  // The ridge: relative to the spread's trace, so that a planar net (one zero eigenvalue)
  // gets the identity's normal component, to 1e-9, instead of a singular inverse.
  // Two steps of iterative refinement, A += (cross - A spread) (spread + ridge)^-1, take the
  // ridge's bias out of the directions the net spans (by a factor ridge / eigenvalue each;
  // without them a scaled net kept residuals of 1e-9 of its size) and leave the normal of a
  // planar net at the ridge's answer.
  const double ridge = 1e-9 * (spread[0][0] + spread[1][1] + spread[2][2]);
  const glm::dmat3 inverse = glm::inverse(spread + glm::dmat3(ridge));
  glm::dmat3 A = cross * inverse;
  for (int step = 0; step < 2; ++step) A += (cross - A * spread) * inverse;
  Vec3d t = meanAfter - A * meanBefore;
  if (!(ridge > 0.0) || !finite(A) || !finite(t)) A = glm::dmat3(1.0), t = meanAfter - meanBefore;  // (all points equal)
  // The residuals r_i = after_i - (A before_i + t), exactly for these (A, t): each computed
  // coordinate is within kFewOps (|after| + sum_j |A_kj| |before_j| + |t_k|) of the exact one.
  double rowAbsSum = 0.0;
  for (int r = 0; r < 3; ++r) rowAbsSum = std::max(rowAbsSum, std::fabs(A[0][r]) + std::fabs(A[1][r]) + std::fabs(A[2][r]));
  const double perCoordinate = mulUp(kFewOps, addUp(addUp(scaleAfter, mulUp(mulUp(rowAbsSum, 1.0 + kFewOps), scaleBefore)), maxAbs(t)));
  double largestResidual = 0.0;
  for (std::size_t i = 0; i < before.size(); ++i) {
    const Vec3d r = after[i] - (A * before[i] + t);
    largestResidual = std::max(largestResidual, glm::dot(r, r));
  }
  // |exact r| <= |computed r| + sqrt(3) perCoordinate; the computed norm within 3 ulps.
  const double residual = addUp(mulUp(std::sqrt(largestResidual), 1.0 + kFewOps), mulUp(1.7320508075688774, perCoordinate));
  BoundTransport out{spectralNormUpperBound(A), mulUp(2.0, residual), smallestSingularLowerBound(A)};
  if (!std::isfinite(out.scale) || !std::isfinite(out.offset) || !std::isfinite(out.shrink)) return none;
  return out;
}

double carriedBound(const BoundTransport& transport, double bound) {
  if (!(bound >= 0.0) || !(bound < kInfinity)) return kInfinity;  // (NaN, negative, inf)
  const double carried = addUp(mulUp(transport.scale, bound), transport.offset);
  return carried < kInfinity ? carried : kInfinity;  // (a NaN of inf * 0 cannot occur: scale >= 0 finite or inf)
}

double carriedLowerBound(const BoundTransport& transport, double lower) {
  if (!(lower > 0.0) || !std::isfinite(transport.offset) || !std::isfinite(transport.shrink)) return 0.0;
  // (Rounded down: the product and the difference each one step down, as nextDown.)
  const double carried = nextDown(nextDown(transport.shrink * lower) - transport.offset);
  return carried > 0.0 ? carried : 0.0;
}

}  // namespace loopbound::bounds
