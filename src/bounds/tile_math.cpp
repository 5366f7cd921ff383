// The branch and bound behind the tile constants (bounds/regular_tile.h): shared by the
// library (maximumInterpolationFactor, for tests and callers with other shapes) and the
// generator of the direction tables (tools/gen_tables, loopbound_gen_tile_constants).
#include "bounds/tile_math.h"

#include <algorithm>
#include <cmath>
#include <queue>

#include "loopbound/core/certified.h"

namespace loopbound::bounds {
namespace {

/// Sub-triangle of the branch and bound: barycentric coordinates (with respect to tau) of
/// its corners, and its upper bound.
struct SubTriangle {
  std::array<std::array<double, 3>, 3> lambda;
  double upper;
  bool operator<(const SubTriangle& other) const { return upper < other.upper; }
};

/// The data of one maximumInterpolationFactor problem.
struct InterpolationProblem {
  std::array<Vec2d, 3> corner;
  std::array<double, 3> m;

  Vec2d pointAt(const std::array<double, 3>& l) const {
    return {l[0] * corner[0].x + l[1] * corner[1].x + l[2] * corner[2].x,
            l[0] * corner[0].y + l[1] * corner[1].y + l[2] * corner[2].y};
  }

  /// Upper bound of 1/2 sum_i lambda_i B(v_i - p) over the sub-triangle: per corner v_i of
  /// tau the ranges of lambda_i, of a = v_ia - p_a, b = v_ib - p_b and of a + b (all affine
  /// in p, so their ranges are the hulls of the three corner values), then
  /// |a^2 + ab| <= |a| |a + b|, |b^2 + ab| <= |b| |a + b|, |ab| <= |a| |b| from the
  /// magnitudes, rounded up. The corner values are exact: tau's corners are multiples of
  /// 1/2 and the sub-triangles' barycentric coordinates dyadic of depth < 40.
  double upper(const std::array<std::array<double, 3>, 3>& l) const {
    std::array<Vec2d, 3> p{pointAt(l[0]), pointAt(l[1]), pointAt(l[2])};
    double total = 0.0;
    for (int i = 0; i < 3; ++i) {
      double lambdaHi = 0.0, aHi = 0.0, bHi = 0.0, sHi = 0.0;
      for (int c = 0; c < 3; ++c) {
        const double a = corner[i].x - p[c].x, b = corner[i].y - p[c].y;
        lambdaHi = std::max(lambdaHi, l[c][i]);
        aHi = std::max(aHi, std::fabs(a));
        bHi = std::max(bHi, std::fabs(b));
        sHi = std::max(sHi, std::fabs(a + b));
      }
      const double form = addUp(addUp(mulUp(m[0], mulUp(aHi, sHi)), mulUp(m[1], mulUp(bHi, sHi))),
                                mulUp(m[2], mulUp(aHi, bHi)));
      total = addUp(total, mulUp(lambdaHi, form));
    }
    return 0.5 * total;  // exact
  }

  /// Lower bound of the function's value at the point with barycentric coordinates l
  /// (exact arguments, products and sums of non-negative values rounded down).
  double lowerAt(const std::array<double, 3>& l) const {
    const Vec2d p = pointAt(l);
    double total = 0.0;
    for (int i = 0; i < 3; ++i) {
      const double a = corner[i].x - p.x, b = corner[i].y - p.y;
      const double q1 = roundDown(std::fabs(a * (a + b))), q2 = roundDown(std::fabs(b * (a + b)));
      const double q3 = roundDown(std::fabs(a * b));
      const double form = roundDown(roundDown(roundDown(m[0] * std::max(0.0, q1)) + roundDown(m[1] * std::max(0.0, q2))) +
                                    roundDown(m[2] * std::max(0.0, q3)));
      total = roundDown(total + roundDown(l[i] * std::max(0.0, form)));
    }
    return 0.5 * std::max(0.0, total);
  }
};

/// The triangles of TileShape::Piece in lattice coordinates of the unit up cell (corners
/// (0, 0), (1, 0), (0, 1), side k from corner k to k + 1): the crack-free pieces of
/// refine/composite_bounds.h (piecesOneFinerSide, piecesTwoFinerSides and the four
/// children), by the same vertex codes (0..2 corners, 3 + k the midpoint of side k). A down
/// cell is the up cell's point reflection, which maps pieces to pieces and leaves B (even in
/// w) unchanged, so the same constants hold for it.
std::vector<std::array<Vec2d, 3>> pieceShapes() {
  const std::array<Vec2d, 6> at{Vec2d(0, 0), Vec2d(1, 0), Vec2d(0, 1), Vec2d(0.5, 0), Vec2d(0.5, 0.5), Vec2d(0, 0.5)};
  std::vector<std::array<Vec2d, 3>> shapes;
  auto add = [&](int x, int y, int z) { shapes.push_back({at[static_cast<std::size_t>(x)], at[static_cast<std::size_t>(y)], at[static_cast<std::size_t>(z)]}); };
  for (int k = 0; k < 3; ++k) {  // one finer side k: the halves
    add(k, 3 + k, (k + 2) % 3);
    add(3 + k, (k + 1) % 3, (k + 2) % 3);
  }
  for (int plain = 0; plain < 3; ++plain) {  // two finer sides: the corner, then either diagonal
    const int a0 = plain, a1 = (plain + 1) % 3, a2 = (plain + 2) % 3, m1 = 3 + a1, m2 = 3 + a2;
    add(m1, a2, m2);
    add(a0, a1, m1);
    add(a0, m1, m2);
    add(a0, a1, m2);
    add(a1, m1, m2);
  }
  for (const auto& child : {std::array<int, 3>{0, 3, 5}, {3, 1, 4}, {5, 4, 2}, {4, 5, 3}}) add(child[0], child[1], child[2]);
  return shapes;
}

}  // namespace

std::vector<std::array<Vec2d, 3>> tileShapes(TileShape shape) {
  if (shape == TileShape::Cell) return {{Vec2d(0, 0), Vec2d(1, 0), Vec2d(0, 1)}};
  return pieceShapes();
}

std::array<double, kNumTileDirections> tileDirectionFactors(TileShape shape, double relativeTolerance) {
  const std::vector<std::array<Vec2d, 3>> shapes = tileShapes(shape);
  std::array<double, kNumTileDirections> out{};
  for (int j = 0; j <= kTileDirectionSteps; ++j)
    for (int i = 0; i + j <= kTileDirectionSteps; ++i) {
      const std::array<double, 3> m{i / double(kTileDirectionSteps), j / double(kTileDirectionSteps),
                                    (kTileDirectionSteps - i - j) / double(kTileDirectionSteps)};
      double largest = 0.0;
      for (const auto& triangle : shapes) largest = std::max(largest, maximumInterpolationFactor(triangle, m, relativeTolerance));
      out[static_cast<std::size_t>(tileDirectionIndex(i, j))] = largest;
    }
  return out;
}

double maximumInterpolationFactor(const std::array<Vec2d, 3>& corners, const std::array<double, 3>& m,
                                  double relativeTolerance) {
  for (double x : m)
    if (!std::isfinite(x)) return kInfinity;
  if (m[0] == 0.0 && m[1] == 0.0 && m[2] == 0.0) return 0.0;  // B = 0
  const InterpolationProblem problem{corners, m};
  const std::array<std::array<double, 3>, 3> whole{{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
  double lower = 0.0;
  auto sample = [&](const std::array<std::array<double, 3>, 3>& l) {
    for (const auto& corner : l) lower = std::max(lower, problem.lowerAt(corner));
  };
  sample(whole);
  std::priority_queue<SubTriangle> live;
  live.push({whole, problem.upper(whole)});
  // Depth is bounded by the tolerance (a sub-triangle's upper bound exceeds the values in
  // it by O(its size)); kMaxSplits is a guard against a tolerance of 0.
  constexpr int kMaxSplits = 1 << 20;
  for (int splits = 0; splits < kMaxSplits; ++splits) {
    const SubTriangle top = live.top();
    if (top.upper <= lower * (1.0 + relativeTolerance)) break;
    live.pop();
    const auto& l = top.lambda;
    auto mid = [](const std::array<double, 3>& x, const std::array<double, 3>& y) {
      return std::array<double, 3>{0.5 * (x[0] + y[0]), 0.5 * (x[1] + y[1]), 0.5 * (x[2] + y[2])};
    };
    const auto m01 = mid(l[0], l[1]), m12 = mid(l[1], l[2]), m20 = mid(l[2], l[0]);
    const std::array<std::array<std::array<double, 3>, 3>, 4> children{
        {{l[0], m01, m20}, {m01, l[1], m12}, {m20, m12, l[2]}, {m12, m20, m01}}};
    for (const auto& child : children) sample(child);
    for (const auto& child : children) {
      const double upper = problem.upper(child);
      if (upper >= lower) live.push({child, upper});
    }
    if (live.empty()) return lower;  // every upper bound fell below a sampled value: exact there
  }
  return live.top().upper;
}

}  // namespace loopbound::bounds
