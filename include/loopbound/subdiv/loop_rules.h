// Loop's subdivision rules as data (STYLE.md #2): masks with weights, knowing no mesh type.
// Identical to OpenSubdiv's Sdc::Scheme<SCHEME_LOOP> (sdc/loopScheme.h), including its
// special-casing of valence 6 and the order in which it evaluates the irregular weights,
// so that refined and limit positions agree with OpenSubdiv to rounding
// (tests/test_loop_rules.cpp compares every mask with Sdc for valences 3..128 to 1e-15).
//
// Conventions: a vertex mask weighs the vertex itself (`center`) and each of its n edge
// neighbours (`ring`, all equal for the smooth interior rules). The edge mask weighs the
// two endpoints and the two vertices opposite the edge. Valence n = number of edges at
// the vertex (= number of faces for an interior vertex).
#pragma once

#include <cmath>
#include <numbers>

namespace loopbound::loop {

/// The regular valence of the Loop scheme (Sdc::Scheme<SCHEME_LOOP>::GetRegularVertexValence).
inline constexpr int kRegularValence = 6;

/// new = center * v + ring * (sum of the n edge neighbours).
struct VertexMask {
  double center;
  double ring;
};

/// Loop's beta_n as OpenSubdiv evaluates it (the edge-neighbour weight of the smooth vertex
/// rule): (5/8 - (3/8 + cos(2 pi / n) / 4)^2) / n, with OpenSubdiv's operation order so the
/// result is bit-identical. Precondition n >= 3. O(1).
inline double loopBeta(int n) {
  const double invValence = 1.0 / n;
  const double cosTheta = std::cos(std::numbers::pi * 2.0 * invValence);
  const double beta = 0.25 * cosTheta + 0.375;
  return (0.625 - beta * beta) * invValence;
}

/// Smooth interior vertex rule (Loop 1987, OpenSubdiv's assignSmoothMaskForVertex).
/// n = 6: 5/8 and 1/16 exactly. Precondition n >= 3. O(1).
inline VertexMask interiorVertexMask(int n) {
  if (n == kRegularValence) return {0.625, 0.0625};
  const double ring = loopBeta(n);
  return {1.0 - ring * n, ring};
}

/// Edge rule: weight of each endpoint and of each of the two vertices opposite the edge.
struct EdgeMask {
  double endpoint = 0.375;
  double opposite = 0.125;
};

/// Smooth interior edge rule: 3/8 per endpoint, 1/8 per opposite vertex.
inline constexpr EdgeMask interiorEdgeMask() { return {}; }

/// Limit position of a smooth interior vertex: center * v + ring * sum(neighbours).
/// n = 6: 1/2 and 1/12; otherwise ring = 1 / (n + 3 / (8 beta_n)) (OpenSubdiv's
/// assignSmoothLimitMask). Precondition n >= 3. O(1).
inline VertexMask interiorLimitMask(int n) {
  if (n == kRegularValence) return {0.5, 1.0 / 12.0};
  const double gamma = loopBeta(n);
  const double ring = 1.0 / (n + 3.0 / (8.0 * gamma));
  return {1.0 - ring * n, ring};
}

/// Weight of ring neighbour k (0-based, counter-clockwise ring order) in limit tangent mask
/// `which` (0 or 1) of a smooth interior vertex; the center weight is zero. Exactly
/// OpenSubdiv's assignSmoothLimitTangentMasks: n = 6 uses the exact table
/// (1, 1/2, -1/2, -1, -1/2, 1/2) and (0, r, r, 0, -r, -r) with r = sqrt(3)/2; otherwise
/// cos / sin of (2 pi / n) * k, evaluated in that order. Tangent0 x tangent1 is the outward
/// normal for counter-clockwise rings, whichever neighbour is k = 0. O(1).
inline double interiorTangentWeight(int n, int k, int which) {
  if (n == kRegularValence) {
    constexpr double kRoot3by2 = 0.5 * 1.73205080756887729352;
    constexpr double kCos6[6] = {1.0, 0.5, -0.5, -1.0, -0.5, 0.5};
    constexpr double kSin6[6] = {0.0, kRoot3by2, kRoot3by2, 0.0, -kRoot3by2, -kRoot3by2};
    return which == 0 ? kCos6[k] : kSin6[k];
  }
  const double alpha = 2.0 * std::numbers::pi / n;
  const double alphaK = alpha * k;
  return which == 0 ? std::cos(alphaK) : std::sin(alphaK);
}

// ---- Sharp rules (boundaries, infinitely sharp creases, corners; used by issue 5) ----
// A crease/boundary vertex has exactly two sharp incident edges; its rules weigh only the
// vertex and the two neighbours along those edges (the "crease ends").

/// Crease (and boundary) vertex rule: 3/4 * v + 1/8 * (each crease-end neighbour).
struct CreaseVertexMask {
  double center = 0.75;
  double creaseEnd = 0.125;
};
inline constexpr CreaseVertexMask creaseVertexMask() { return {}; }

/// Sharp edge rule: the midpoint (1/2, 1/2), opposite vertices weigh 0.
inline constexpr EdgeMask creaseEdgeMask() { return {0.5, 0.0}; }

/// Corner vertex rule and corner limit: the vertex stays where it is.
inline constexpr VertexMask cornerVertexMask() { return {1.0, 0.0}; }

/// Limit position of a crease/boundary vertex: the uniform cubic B-spline limit
/// (1/6, 2/3, 1/6) along the crease for every valence (OpenSubdiv's assignCreaseLimitMask).
inline constexpr CreaseVertexMask creaseLimitMask() { return {4.0 / 6.0, 1.0 / 6.0}; }

}  // namespace loopbound::loop
