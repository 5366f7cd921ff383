// The per-patch error bound (Wu & Peters Sec. 2.1, plus the planar term of PAPER.md).
#pragma once

#include <cstddef>

#include "loopbound/bounds/tables.h"
#include "loopbound/core/certified.h"
#include "loopbound/core/types.h"

namespace loopbound::bounds {

enum class Estimator {
  /// Signed form (default): per coordinate c, (x - T)_c lies in
  /// [sum min(d_i max_i, d_i min_i) + planar_lo, sum max(...) + planar_hi]; tighter than Paper.
  Signed,
  /// The paper's form e_c = sum |d_i| (max_i - min_i), plus the planar term.
  Paper,
  /// Beyond the paper, still certified: the signed form in the frame of the triangle of the
  /// three corner control points (e3 its normal). The identity is linear in the d_i, so it
  /// holds in any frame; the d_i of a smooth surface point mostly along the normal, so the
  /// tangential boxes are thin. The translation/rotation into the frame is rounded and the
  /// frame is only nearly orthonormal: both are bounded explicitly (estimator.cpp). The norm
  /// is invariant under rigid motions of the net (to rounding); `component` is [-norm, norm]
  /// on every world axis. Falls back to Signed when the corner triangle is degenerate.
  SignedFrame,
};

/// Certified enclosure of the error vector x(u,v) - T(u,v) over the whole parameter
/// triangle, T the linear triangle through the three limit corners.
struct PatchBound {
  Interval component[3];  ///< per world coordinate x, y, z
  double norm = 0.0;      ///< upper bound of |x - T|: |(max(|lo_c|, |hi_c|))_c|, rounded up
};

/// Certified bound of |x - T| over the patch's whole parameter triangle (T the linear
/// triangle through the three limit corners; PAPER.md identity). O(n) flops (n = 6: the
/// d_i loop over 9 points, per point and coordinate two multiply-subtracts for d_i and
/// two multiply-adds for the centre and radius sums), no allocation, thread-safe. `net` in
/// canonical order with table.numControlPoints points. Uses AVX2 with FMA where the CPU
/// has them (else SSE2); the two versions agree to the last few bits and are certified by
/// the same argument.
///
/// Rounding (core/certified.h): the sums run in round-to-nearest and every component is
/// widened by one a-posteriori term, 2 gamma(m + 12) times the radius sum plus gamma(12)-
/// sized multiples of the linear part (m = numControlPoints; estimator.cpp proves it covers
/// all rounding of the d_i, the products, the sums and the widening itself); the norm is
/// rounded up. Non-finite input gives norm = +inf, never NaN.
/// Precondition: the table's layout has v0 = (0, 0) and v1 = (1, 0) (tables.h) and its
/// planar enclosure is valid for the stored domain coordinates.
PatchBound boundPatch(const ValenceTable& table, const Vec3d* net,
                      Estimator estimator = Estimator::Signed);

/// boundPatch for `count` nets of one table, `stride` points apart (nets + b stride, b <
/// count): out[b] = boundPatch(table, nets + b stride, estimator), bit for bit. One dispatch
/// and one loop for all of them, so consecutive bounds overlap in the pipeline: at n = 6 on
/// the development VM about 47 M bounds/s against 36 M/s through boundPatch (bench_bounds
/// BM_BoundPatches). For many patches of one valence: a uniform level, a renderer's visible
/// patches. (For the four children of a regular patch the refiner measured it no faster
/// than boundPatches4.) count 0 is allowed; `out` must hold `count` bounds.
void boundPatches(const ValenceTable& table, const Vec3d* nets, std::size_t stride, std::size_t count,
                  Estimator estimator, PatchBound* out);

/// Four boundPatch calls in one: out[k] = boundPatch(*table[k], net[k], estimator), bit for
/// bit. For the four children of a patch (the refiner bounds them together): one dispatch
/// and one function frame for the four (in the refiner about 60 fewer instructions per
/// bound; bench_bounds BM_BoundFourChildren).
void boundPatches4(const ValenceTable* const table[4], const Vec3d* const net[4], Estimator estimator,
                   PatchBound out[4]);

// ---- Comparison measures (paper Table 1 / Fig. 2; issue 3) --------------------------------

/// NOT a guarantee: the "v-error", the largest distance between a corner control vertex and
/// its limit position, max_j |x_j - x(c_j)|, j = 0, 1, 2. It says nothing about the interior
/// of the patch (a flat-looking net can still bulge). O(n).
double vertexError(int valence, const Vec3d* net);

/// Certified but loose: the diagonal of the axis-aligned box of the net's points, rounded up.
/// Loop's weights are non-negative, so the limit patch and its corners (hence T) lie in the
/// convex hull of the net, which the box contains; |x - T| <= diagonal. O(n).
double boxBound(const Vec3d* net, int numControlPoints);

}  // namespace loopbound::bounds
