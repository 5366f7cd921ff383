// The per-patch error bound (Wu & Peters Sec. 2.1, plus the planar term of PAPER.md).
#pragma once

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
};

/// Certified enclosure of the error vector x(u,v) - T(u,v) over the whole parameter
/// triangle, T the linear triangle through the three limit corners.
struct PatchBound {
  Interval component[3];  ///< per world coordinate x, y, z
  double norm = 0.0;      ///< upper bound of |x - T|: |(max(|lo_c|, |hi_c|))_c|, rounded up
};

/// O(n) flops, no allocation. `net` in canonical order with table.numControlPoints points.
PatchBound boundPatch(const ValenceTable& table, const Vec3d* net,
                      Estimator estimator = Estimator::Signed);

}  // namespace loopbound::bounds
