// Loop's subdivision rules as data (STYLE.md #2): masks with weights, knowing no mesh type.
// Identical to OpenSubdiv's Sdc::Scheme<SCHEME_LOOP> (sdc/loopScheme.h), including its
// special-casing of valence 6 and the order in which it evaluates the irregular weights,
// so that refined and limit positions agree with OpenSubdiv to rounding.
//
// Conventions: a vertex mask weighs the vertex itself (`center`) and each of its n edge
// neighbours (`ring`, all equal for the smooth interior rules). The edge mask weighs the
// two endpoints and the two vertices opposite the edge.
#pragma once

#include <cmath>
#include <numbers>

namespace loopbound::loop {

/// Smooth interior vertex rule (Loop 1987 with Warren's-free original beta, as OpenSubdiv):
/// new = center * v + ring * sum(neighbours). n = 6: 5/8 and 1/16. Precondition n >= 3.
struct VertexMask {
  double center;
  double ring;
};

inline VertexMask interiorVertexMask(int n) {
  if (n == 6) return {0.625, 0.0625};
  const double invValence = 1.0 / n;
  const double cosTheta = std::cos(std::numbers::pi * 2.0 * invValence);
  const double beta = 0.25 * cosTheta + 0.375;
  const double ring = (0.625 - beta * beta) * invValence;
  return {1.0 - ring * n, ring};
}

/// Smooth interior edge rule: 3/8 per endpoint, 1/8 per opposite vertex.
struct EdgeMask {
  double endpoint = 0.375;
  double opposite = 0.125;
};

inline constexpr EdgeMask interiorEdgeMask() { return {}; }

/// Limit position of a smooth interior vertex: center * v + ring * sum(neighbours).
/// n = 6: 1/2 and 1/12; otherwise ring = 1 / (n + 3 / (8 beta_n)).
inline VertexMask interiorLimitMask(int n) {
  if (n == 6) return {0.5, 1.0 / 12.0};
  const double invValence = 1.0 / n;
  const double cosTheta = std::cos(std::numbers::pi * 2.0 * invValence);
  const double beta = 0.25 * cosTheta + 0.375;
  const double gamma = (0.625 - beta * beta) * invValence;
  const double ring = 1.0 / (n + 3.0 / (8.0 * gamma));
  return {1.0 - ring * n, ring};
}

/// Weight of ring neighbour k (0-based, in ring order) in the two limit tangent masks of a
/// smooth interior vertex (OpenSubdiv's assignSmoothLimitTangentMasks: cos / sin of
/// 2 pi k / n; the center weight is zero). Tangent1 x tangent2 is the outward normal for
/// counter-clockwise rings.
inline double interiorTangentWeight(int n, int k, int which) {
  const double theta = 2.0 * std::numbers::pi * k / n;
  return which == 0 ? std::cos(theta) : std::sin(theta);
}

}  // namespace loopbound::loop
