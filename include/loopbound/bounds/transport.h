// Carrying a certified bound to moved control points (bound transport): what lets a renderer
// that animates a mesh keep the bounds it made at a rest pose instead of making them again
// every frame (refine/tiles.h, TileRefiner::setPositions with FormsAtNewPositions::
// CarryFromRestPose; measured first in bench/experiment_bound_transport.cpp).
//
// The argument. Every bound the refiners compute bounds an error of the form
//     e(u) = sum_i w_i(u) c_i   over a net c,   sum_i w_i(u) = 0,   sum_i |w_i(u)| <= 2:
// e = x - T for the limit surface x(u) = sum_i b_i(u) c_i (Loop's basis functions are
// non-negative and sum to 1) and a triangle T through limit points (each a convex combination
// of the net: Loop's limit masks, the crease and corner rules, are non-negative), taken at
// equal parameters (the parametric bounds), at phi(u) for a fixed homeomorphism phi of the
// parameter triangle (the distance forms), or on a crack-free piece (Fig. 6) of a patch or of
// one of its descendants (whose nets are convex combinations of c). For moved points
//     c'_i = A c_i + t + r_i   with any affine map (A, t),
// e'(u) = A e(u) + t sum_i w_i + sum_i w_i r_i = A e(u) + sum_i w_i r_i, so
//     sup |e'| <= ||A||_2 sup |e| + 2 max_i |r_i|.
// The same phi serves (it is a map of parameters), so a distance form stays a distance form.
// Any (A, t) gives a valid bound; a least-squares fit over the net makes it tight: a rigid
// motion has ||A||_2 = 1 and r = 0 (up to rounding), so its bounds carry over unchanged.
// Carried from one fixed rest pose to every frame, the slack does not accumulate.
//
// What is not carried: the round-off slack of the moved positions' own nets and limit points,
// which the caller adds as for a bound made at them (refine/refiner_common.h
// kRoundoffSlackRelative: a bound carried from the nets as stored bounds the exact error of
// the moved nets as stored).
#pragma once

#include <cstddef>
#include <span>

#include "loopbound/core/certified.h"
#include "loopbound/core/types.h"

namespace loopbound::bounds {

/// How a bound of a net carries to the same net moved: carried = scale * bound + offset.
/// scale >= ||A||_2 and offset >= 2 max_i |c'_i - A c_i - t| exactly, for the (A, t) the fit
/// chose, both with the round-off of computing them (outward); +inf where no bound is known
/// (a non-finite point).
struct BoundTransport {
  double scale = 1.0;
  double offset = 0.0;
  /// A lower bound of the smallest singular value of A (>= 0): what carries a lower bound
  /// (carriedLowerBound).
  double shrink = 1.0;
  /// An upper bound of |t| (what throughLinearStep needs: a step whose weights do not sum to
  /// exactly 1 moves its points by that much of t).
  double translation = 0.0;
};

/// The transport of a net `before` (its points as the bound was made on them) to `after`
/// (the same points moved; the same size, at least 1): (A, t) is the least-squares affine fit
/// of after ~ A before + t, ridge-regularized relative to the net's spread (a planar or
/// degenerate net would make the plain fit singular; any A is valid, the fit only makes the
/// result tight), the identity's translation where that fit is not finite. ||A||_2 is
/// bounded by the square root of the largest Gershgorin row sum of A^T A (exact for a
/// rotation, to rounding). Thread-safe; no allocation up to 64 points. Cost: about 40 flops
/// per point and a 3x3 inverse (about 0.2 us for a 12-point net). The same as
/// prepareTransportFit followed by preparedBoundTransport.
BoundTransport boundTransport(std::span<const Vec3d> before, std::span<const Vec3d> after);

/// The part of boundTransport's fit that depends on `before` only, for a net carried to many
/// `after`s (a rest pose to every frame): per point a weight w_j such that the fit is
/// A = sum_j (after_j - mean after) w_j^T. `weights` has before's size; all zero where no
/// fit exists (all points equal, or a non-finite point). Cost: a 3x3 inverse and 15 flops
/// per point.
void prepareTransportFit(std::span<const Vec3d> before, std::span<Vec3d> weights);
/// boundTransport with the fit's weights prepared: A from the weights (9 flops per point),
/// then the same certified scale, offset and shrink for that A (which need not be the fit:
/// any weights give a valid transport). About a third of boundTransport's cost.
BoundTransport preparedBoundTransport(std::span<const Vec3d> before, std::span<const Vec3d> after, std::span<const Vec3d> weights);

/// The transport of points made from a net by a linear step (a subdivision step: each point
/// p_i = sum_j S_ij c_j), from `parents`, the transport of the net c (the rest pose's) to c'
/// (the moved one): the same A and t serve, and every computed point moves within
///     (sum_j |S_ij|) R + |sum_j S_ij - 1| |t| + sqrt(3) (roundingAfter + ||A|| roundingBefore)
/// of A p_i + t, R the parents' residual bound (offset / 2). `absWeightSum` >= max_i sum_j
/// |S_ij| (1 for convex rules), `weightSumError` >= max_i |sum_j S_ij - 1| (the stored weights'
/// rounding), `roundingBefore` / `roundingAfter` >= per coordinate |computed p_i - exact
/// sum_j S_ij c_j| at the rest and the moved net. So one fit of the coarse net serves every
/// patch made from it (refine/tiles.cpp: an input face's fit serves its four level-1
/// patches). Precondition: every point the carried bound's nets use is such a p_i, the S_ij
/// supported in the fitted net. O(1); +inf where an argument is negative or NaN.
BoundTransport throughLinearStep(const BoundTransport& parents, double absWeightSum, double weightSumError, double roundingBefore,
                                 double roundingAfter);

/// A certified upper bound of scale * bound + offset (rounded up); +inf for a NaN, infinite
/// or negative bound, or a non-finite transport (never a small value from a NaN). O(1);
/// inline: the refiner carries a dozen bounds per face.
inline double carriedBound(const BoundTransport& transport, double bound) {
  if (!(bound >= 0.0) || !(bound < kInfinity)) return kInfinity;  // (NaN, negative, inf)
  const double carried = addUp(mulUp(transport.scale, bound), transport.offset);
  return carried < kInfinity ? carried : kInfinity;  // (a NaN from an infinite transport: +inf)
}
/// A lower bound carried the other way: if |x(u0) - T(v)| >= lower for every v (the distance
/// of a limit point to a triangle, each difference of the w form above), then at the moved
/// net it is at least shrink * lower - offset. Rounded down, at least 0; 0 for a NaN or a
/// non-finite transport. O(1).
double carriedLowerBound(const BoundTransport& transport, double lower);

}  // namespace loopbound::bounds
