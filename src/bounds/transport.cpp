// Bound transport (include/loopbound/bounds/transport.h): the affine fit and the certified
// scale and offset.
#include "loopbound/bounds/transport.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <utility>
#include <vector>

#include <glm/common.hpp>
#include <glm/geometric.hpp>

#include "loopbound/core/certified.h"

namespace loopbound::bounds {
namespace {

/// A relative bound of the round-off of a few floating-point operations on these values:
/// gamma_5 = 5u / (1 - 5u) < 5.6e-16 for a product-and-sum chain of five operations (Higham,
/// Accuracy and Stability, Lemma 3.1), widened to 1e-15.
constexpr double kFewOps = 1e-15;
constexpr double kSqrt3Up = 1.7320508075688774;  // (sqrt(3) = 1.73205080756887729..., rounded up)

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

/// A net's mean and the largest absolute value of its coordinates; false where a point is
/// not finite (a NaN or an inf propagates through the sum; glm::max drops a NaN). O(points).
bool meanAndScale(std::span<const Vec3d> net, Vec3d& mean, double& scale) {
  Vec3d sum(0.0), largest(0.0);
  for (const Vec3d& p : net) sum += p, largest = glm::max(largest, glm::abs(p));
  scale = std::max({largest.x, largest.y, largest.z});
  mean = sum / static_cast<double>(net.size());
  return std::isfinite(sum.x + sum.y + sum.z) && std::isfinite(scale);
}

}  // namespace

void prepareTransportFit(std::span<const Vec3d> before, std::span<Vec3d> weights) {
  std::fill(weights.begin(), weights.end(), Vec3d(0.0));
  if (before.empty() || weights.size() != before.size()) return;
  Vec3d mean;
  double scale = 0.0;
  if (!meanAndScale(before, mean, scale)) return;
  Matrix spread{};  // sum p p^T of the centred points p
  for (const Vec3d& x : before) {
    const Vec3d p = x - mean;
    const double pc[3] = {p.x, p.y, p.z};
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) spread[r][c] += pc[r] * pc[c];
  }
  // The normal equations of after - meanAfter ~ A (before - meanBefore) are A spread = cross,
  // cross = sum q p^T. The ridge: relative to the spread's trace, so that a planar net (one
  // zero eigenvalue) gets the identity's normal component, to 1e-9, instead of a singular
  // inverse. One step of iterative refinement, A += (cross - A spread) (spread + ridge)^-1,
  // takes the ridge's bias out of the directions the net spans (by a factor ridge /
  // eigenvalue; without it a scaled net kept residuals of 1e-9 of its size) and leaves the
  // normal of a planar net at the ridge's answer. Both steps are linear in cross:
  // A = cross M with M = 2 R - R spread R, R = (spread + ridge)^-1, so A = sum_j q_j w_j^T
  // with w_j = M p_j (M is symmetric): the weights depend on `before` only.
  const double ridge = 1e-9 * (spread[0][0] + spread[1][1] + spread[2][2]);
  if (!(ridge > 0.0)) return;  // (all points equal: the zero weights give A = 0, replaced by I)
  Matrix regularized = spread;
  for (int d = 0; d < 3; ++d) regularized[d][d] += ridge;
  const Matrix inverse = inverseSymmetric(regularized);
  const Matrix twice = product(product(inverse, spread), inverse);
  Matrix m{};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m[r][c] = 2.0 * inverse[r][c] - twice[r][c];
  for (std::size_t j = 0; j < before.size(); ++j) {
    const Vec3d p = before[j] - mean;
    weights[j] = Vec3d(m[0][0] * p.x + m[0][1] * p.y + m[0][2] * p.z, m[1][0] * p.x + m[1][1] * p.y + m[1][2] * p.z,
                       m[2][0] * p.x + m[2][1] * p.y + m[2][2] * p.z);
  }
  bool finite = true;
  for (const Vec3d& w : weights) finite = finite && std::isfinite(w.x + w.y + w.z);
  if (!finite) std::fill(weights.begin(), weights.end(), Vec3d(0.0));
}

BoundTransport preparedBoundTransport(std::span<const Vec3d> before, std::span<const Vec3d> after, std::span<const Vec3d> weights) {
  const BoundTransport none{kInfinity, kInfinity, 0.0, kInfinity};
  if (before.empty() || before.size() != after.size() || weights.size() != before.size()) return none;
  const std::size_t count = before.size();
  Vec3d meanBefore, meanAfter;
  double scaleBefore = 0.0, scaleAfter = 0.0;
  if (!meanAndScale(before, meanBefore, scaleBefore) || !meanAndScale(after, meanAfter, scaleAfter)) return none;
  Matrix a{};
  bool zero = true;
  for (std::size_t j = 0; j < count; ++j) {
    const Vec3d q = after[j] - meanAfter, w = weights[j];
    const double qc[3] = {q.x, q.y, q.z};
    for (int r = 0; r < 3; ++r) a[r][0] += qc[r] * w.x, a[r][1] += qc[r] * w.y, a[r][2] += qc[r] * w.z;
    zero = zero && w.x == 0.0 && w.y == 0.0 && w.z == 0.0;
  }
  bool usable = !zero;
  for (const auto& row : a) usable = usable && std::isfinite(row[0]) && std::isfinite(row[1]) && std::isfinite(row[2]);
  if (!usable) a = {{{1.0, 0.0, 0.0}, {0.0, 1.0, 0.0}, {0.0, 0.0, 1.0}}};  // (all points equal, or no fit)
  const Vec3d t(meanAfter.x - (a[0][0] * meanBefore.x + a[0][1] * meanBefore.y + a[0][2] * meanBefore.z),
                meanAfter.y - (a[1][0] * meanBefore.x + a[1][1] * meanBefore.y + a[1][2] * meanBefore.z),
                meanAfter.z - (a[2][0] * meanBefore.x + a[2][1] * meanBefore.y + a[2][2] * meanBefore.z));
  // Any (A, t) gives a valid transport; what is certified is the residuals of these (A, t):
  // r_i = after_i - (A before_i + t) exactly. Each computed coordinate is within
  // kFewOps (|after| + sum_j |A_kj| |before_j| + |t_k|) of the exact one.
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
  const double residual = addUp(mulUp(std::sqrt(largestResidual), 1.0 + kFewOps), mulUp(kSqrt3Up, perCoordinate));
  const auto [scale, shrink] = singularValueBounds(a);
  // |t| <= sqrt(3) max |t_k|; the computed t is the t the residuals were certified for.
  BoundTransport out{scale, mulUp(2.0, residual), shrink, mulUp(kSqrt3Up, tAbs)};
  if (!std::isfinite(out.scale) || !std::isfinite(out.offset) || !std::isfinite(out.shrink) || !std::isfinite(out.translation)) return none;
  return out;
}

BoundTransport boundTransport(std::span<const Vec3d> before, std::span<const Vec3d> after) {
  constexpr std::size_t kOnStack = 64;
  std::array<Vec3d, kOnStack> stack;
  std::vector<Vec3d> heap;
  std::span<Vec3d> weights(stack.data(), std::min(before.size(), kOnStack));
  if (before.size() > kOnStack) heap.resize(before.size()), weights = heap;
  prepareTransportFit(before, weights);
  return preparedBoundTransport(before, after, weights);
}

BoundTransport throughLinearStep(const BoundTransport& parents, double absWeightSum, double weightSumError, double roundingBefore,
                                 double roundingAfter) {
  const BoundTransport none{kInfinity, kInfinity, 0.0, kInfinity};
  if (!(absWeightSum >= 0.0) || !(weightSumError >= 0.0) || !(roundingBefore >= 0.0) || !(roundingAfter >= 0.0)) return none;
  // child' = S c' + d' and child = S c + d (|d|, |d'| <= sqrt(3) rounding per point), with
  // c' = A c + t + r: child' = A child + t + [(sum_j S_ij - 1) t + S r + d' - A d].
  const double residual = addUp(addUp(mulUp(absWeightSum, 0.5 * parents.offset), mulUp(weightSumError, parents.translation)),
                                mulUp(kSqrt3Up, addUp(roundingAfter, mulUp(parents.scale, roundingBefore))));
  BoundTransport out{parents.scale, mulUp(2.0, residual), parents.shrink, parents.translation};
  if (!(out.offset < kInfinity)) return none;
  return out;
}

double carriedLowerBound(const BoundTransport& transport, double lower) {
  if (!(lower > 0.0) || !std::isfinite(transport.offset) || !std::isfinite(transport.shrink)) return 0.0;
  // (Rounded down: the product and the difference each one step down, as nextDown.)
  const double carried = nextDown(nextDown(transport.shrink * lower) - transport.offset);
  return carried > 0.0 ? carried : 0.0;
}

}  // namespace loopbound::bounds
