// Bound transport (include/loopbound/bounds/transport.h): the affine fit and the certified
// scale and offset.
#include "loopbound/bounds/transport.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <utility>

#include <glm/common.hpp>
#include <glm/geometric.hpp>

#include "loopbound/core/certified.h"

namespace loopbound::bounds {
namespace {

/// A relative bound of the round-off of a few floating-point operations on these values:
/// gamma_5 = 5u / (1 - 5u) < 5.6e-16 for a product-and-sum chain of five operations (Higham,
/// Accuracy and Stability, Lemma 3.1), widened to 1e-15.
constexpr double kFewOps = 1e-15;

/// A 3x3 matrix, row-major: m[r][c]. (Plain arrays: glm's operator[] is a switch per access,
/// which had made this a third slower.)
using Matrix = std::array<std::array<double, 3>, 3>;

/// The inverse of the symmetric positive semi-definite m, by its adjugate; non-finite where m
/// is singular. O(1).
Matrix inverseSymmetric(const Matrix& m) {
  const double c00 = m[1][1] * m[2][2] - m[1][2] * m[1][2], c01 = m[0][2] * m[1][2] - m[0][1] * m[2][2],
               c02 = m[0][1] * m[1][2] - m[0][2] * m[1][1], c11 = m[0][0] * m[2][2] - m[0][2] * m[0][2],
               c12 = m[0][1] * m[0][2] - m[0][0] * m[1][2], c22 = m[0][0] * m[1][1] - m[0][1] * m[0][1];
  const double inv = 1.0 / (m[0][0] * c00 + m[0][1] * c01 + m[0][2] * c02);
  return {{{c00 * inv, c01 * inv, c02 * inv}, {c01 * inv, c11 * inv, c12 * inv}, {c02 * inv, c12 * inv, c22 * inv}}};
}

/// a * b. O(1).
Matrix product(const Matrix& a, const Matrix& b) {
  Matrix p{};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) p[r][c] = a[r][0] * b[0][c] + a[r][1] * b[1][c] + a[r][2] * b[2][c];
  return p;
}

/// Upper bounds of ||A||_2 (.first) and lower bounds of A's smallest singular value (.second)
/// from Gershgorin's discs of A^T A (symmetric positive semi-definite: its eigenvalues, the
/// squared singular values, lie in the union of [B_rr - R_r, B_rr + R_r], R_r = sum_{c != r}
/// |B_rc|), each entry widened by its round-off (kFewOps of |A|^T |A|); exact for a rotation
/// up to rounding. The lower bound is 0 where a disc reaches 0.
std::pair<double, double> singularValueBounds(const Matrix& a) {
  double largest = 0.0, smallest = kInfinity;
  for (int r = 0; r < 3; ++r) {
    double row = 0.0, rowAbs = 0.0, low = 0.0;
    for (int c = 0; c < 3; ++c) {
      const double entry = a[0][r] * a[0][c] + a[1][r] * a[1][c] + a[2][r] * a[2][c];  // (A^T A)_rc
      rowAbs += std::fabs(a[0][r] * a[0][c]) + std::fabs(a[1][r] * a[1][c]) + std::fabs(a[2][r] * a[2][c]);
      row += std::fabs(entry);
      low += c == r ? entry : -std::fabs(entry);
    }
    // Exact row sum <= computed (1 + kFewOps) + kFewOps * rowAbs: three sums of three terms.
    largest = std::max(largest, addUp(mulUp(row, 1.0 + kFewOps), mulUp(kFewOps, rowAbs)));
    smallest = std::min(smallest, low - 2.0 * kFewOps * rowAbs);
  }
  return {mulUp(std::sqrt(largest), 1.0 + kFewOps),  // (sqrt is correctly rounded)
          smallest > 0.0 ? std::sqrt(smallest) * (1.0 - kFewOps) : 0.0};
}

}  // namespace

BoundTransport boundTransport(std::span<const Vec3d> before, std::span<const Vec3d> after) {
  const BoundTransport none{kInfinity, kInfinity, 0.0};
  if (before.empty() || before.size() != after.size()) return none;
  const std::size_t count = before.size();
  Vec3d meanBefore(0.0), meanAfter(0.0), absBefore(0.0), absAfter(0.0);
  for (std::size_t i = 0; i < count; ++i) {
    meanBefore += before[i], meanAfter += after[i];
    absBefore = glm::max(absBefore, glm::abs(before[i])), absAfter = glm::max(absAfter, glm::abs(after[i]));
  }
  const double scaleBefore = std::max({absBefore.x, absBefore.y, absBefore.z}), scaleAfter = std::max({absAfter.x, absAfter.y, absAfter.z});
  // (A NaN or an inf propagates through the sums; glm::max drops a NaN.)
  const bool finite = std::isfinite(meanBefore.x + meanBefore.y + meanBefore.z) && std::isfinite(meanAfter.x + meanAfter.y + meanAfter.z);
  if (!finite || !std::isfinite(scaleBefore) || !std::isfinite(scaleAfter)) return none;
  meanBefore /= static_cast<double>(count), meanAfter /= static_cast<double>(count);
  // The normal equations of after - meanAfter ~ A (before - meanBefore): A spread = cross,
  // spread = sum p p^T, cross = sum q p^T.
  Matrix spread{}, cross{};
  for (std::size_t i = 0; i < count; ++i) {
    const Vec3d p = before[i] - meanBefore, q = after[i] - meanAfter;
    const double pc[3] = {p.x, p.y, p.z}, qc[3] = {q.x, q.y, q.z};
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) spread[r][c] += pc[r] * pc[c], cross[r][c] += qc[r] * pc[c];
  }
  // The ridge: relative to the spread's trace, so that a planar net (one zero eigenvalue)
  // gets the identity's normal component, to 1e-9, instead of a singular inverse. One step
  // of iterative refinement, A += (cross - A spread) (spread + ridge)^-1, takes the ridge's
  // bias out of the directions the net spans (by a factor ridge / eigenvalue; without it a
  // scaled net kept residuals of 1e-9 of its size) and leaves the normal of a planar net at
  // the ridge's answer.
  const double ridge = 1e-9 * (spread[0][0] + spread[1][1] + spread[2][2]);
  Matrix regularized = spread;
  for (int d = 0; d < 3; ++d) regularized[d][d] += ridge;
  const Matrix inverse = inverseSymmetric(regularized);
  Matrix a = product(cross, inverse);
  {
    const Matrix fitted = product(a, spread);
    Matrix gap{};
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) gap[r][c] = cross[r][c] - fitted[r][c];
    const Matrix correction = product(gap, inverse);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) a[r][c] += correction[r][c];
  }
  bool usable = ridge > 0.0;
  for (const auto& row : a) usable = usable && std::isfinite(row[0]) && std::isfinite(row[1]) && std::isfinite(row[2]);
  if (!usable) a = {{{1.0, 0.0, 0.0}, {0.0, 1.0, 0.0}, {0.0, 0.0, 1.0}}};  // (all points equal)
  const Vec3d t(meanAfter.x - (a[0][0] * meanBefore.x + a[0][1] * meanBefore.y + a[0][2] * meanBefore.z),
                meanAfter.y - (a[1][0] * meanBefore.x + a[1][1] * meanBefore.y + a[1][2] * meanBefore.z),
                meanAfter.z - (a[2][0] * meanBefore.x + a[2][1] * meanBefore.y + a[2][2] * meanBefore.z));
  // The residuals r_i = after_i - (A before_i + t), exactly for these (A, t): each computed
  // coordinate is within kFewOps (|after| + sum_j |A_kj| |before_j| + |t_k|) of the exact one.
  double rowAbsSum = 0.0;
  for (const auto& row : a) rowAbsSum = std::max(rowAbsSum, std::fabs(row[0]) + std::fabs(row[1]) + std::fabs(row[2]));
  const double tAbs = std::max({std::fabs(t.x), std::fabs(t.y), std::fabs(t.z)});
  const double perCoordinate = mulUp(kFewOps, addUp(addUp(scaleAfter, mulUp(mulUp(rowAbsSum, 1.0 + kFewOps), scaleBefore)), tAbs));
  double largestResidual = 0.0;
  for (std::size_t i = 0; i < count; ++i) {
    const Vec3d& p = before[i];
    const Vec3d r(after[i].x - (a[0][0] * p.x + a[0][1] * p.y + a[0][2] * p.z + t.x),
                  after[i].y - (a[1][0] * p.x + a[1][1] * p.y + a[1][2] * p.z + t.y),
                  after[i].z - (a[2][0] * p.x + a[2][1] * p.y + a[2][2] * p.z + t.z));
    largestResidual = std::max(largestResidual, glm::dot(r, r));
  }
  // |exact r| <= |computed r| + sqrt(3) perCoordinate; the computed norm within 3 ulps.
  const double residual = addUp(mulUp(std::sqrt(largestResidual), 1.0 + kFewOps), mulUp(1.7320508075688774, perCoordinate));
  const auto [scale, shrink] = singularValueBounds(a);
  BoundTransport out{scale, mulUp(2.0, residual), shrink};
  if (!std::isfinite(out.scale) || !std::isfinite(out.offset) || !std::isfinite(out.shrink)) return none;
  return out;
}

double carriedBound(const BoundTransport& transport, double bound) {
  if (!(bound >= 0.0) || !(bound < kInfinity)) return kInfinity;  // (NaN, negative, inf)
  const double carried = addUp(mulUp(transport.scale, bound), transport.offset);
  return carried < kInfinity ? carried : kInfinity;  // (a NaN from an infinite transport: +inf)
}

double carriedLowerBound(const BoundTransport& transport, double lower) {
  if (!(lower > 0.0) || !std::isfinite(transport.offset) || !std::isfinite(transport.shrink)) return 0.0;
  // (Rounded down: the product and the difference each one step down, as nextDown.)
  const double carried = nextDown(nextDown(transport.shrink * lower) - transport.offset);
  return carried > 0.0 ? carried : 0.0;
}

}  // namespace loopbound::bounds
