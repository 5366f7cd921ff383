// Certified per-valence tables: see table_math.h for the method and the claims it rests on.
#include "bounds/table_math.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <numbers>
#include <queue>

#include "loopbound/core/expected.h"

namespace loopbound::bounds::detail {
namespace {

constexpr double kEpsilon = std::numeric_limits<double>::epsilon();  // 2^-52
constexpr int kRegular = 6;  // the regular valence: the patch is one box-spline piece

Interval widen(double value, double margin) {
  return {roundDown(value - margin), roundUp(value + margin)};
}

double midpoint(Interval a) { return 0.5 * (a.lo + a.hi); }

/// Enclosure of cos (sine = false) or sin of 2 pi num / den. Angles that are multiples of
/// 30 or 45 degrees with a rational value (0, +-1/2, +-1) are returned exactly, so that the
/// regular case n = 6 and the ring's axis points carry no rounding at all.
Interval trigTwoPiFraction(int num, int den, bool sine) {
  LOOPBOUND_CHECK(den > 0);
  num = ((num % den) + den) % den;
  // Exact rational values: cos at multiples of 60 and 90 degrees, sin at multiples of 30/90.
  // Work in twelfths of a turn: angle = 2 pi * twelfths / 12.
  if ((12L * num) % den == 0) {
    const long twelfths = (12L * num) / den;  // 0..11
    const long shifted = sine ? (twelfths + 9) % 12 : twelfths;  // sin(x) = cos(x - 90 deg)
    switch (shifted) {
      case 0: return 1.0;
      case 2: case 10: return 0.5;
      case 3: case 9: return 0.0;
      case 4: case 8: return -0.5;
      case 6: return -1.0;
      default: break;  // 30-degree multiples with irrational cos: fall through
    }
  }
  // x carries three roundings (pi, *num, /den): |x~ - x| <= 1.5 eps |x|; cos/sin are
  // 1-Lipschitz and glibc's cos/sin err by < 1 ulp <= eps for results in [-1, 1].
  const double x = 2.0 * std::numbers::pi * num / den;
  const double value = sine ? std::sin(x) : std::cos(x);
  const double margin = 4.0 * kEpsilon * std::fabs(x) + 2.0 * kEpsilon;
  Interval result = widen(value, margin);
  result.lo = std::max(result.lo, -1.0);
  result.hi = std::min(result.hi, 1.0);
  return result;
}

using Bary2 = std::array<double, 2>;  // (l1, l2) of a parameter point; l0 = 1 - l1 - l2

Bary2 midpointOf(Bary2 a, Bary2 b) { return {0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])}; }

/// Adds weight w of net point `index` to a row under construction; the first weight of an
/// index is stored as is (no rounding), repeated indices are summed outward.
void accumulate(std::map<int, Interval>& terms, int index, Interval w) {
  const auto [it, inserted] = terms.emplace(index, w);
  if (!inserted) it->second += w;
}

/// Rows of the fine vertices of one Loop step around the patch (parent net indices).
class FineVertices {
 public:
  FineVertices(int valence) : n_(valence), weights_(loopWeights(valence)) {}

  [[nodiscard]] int ring(int m) const { return ringIndex(n_, m); }

  /// Vertex point of v0 (valence n).
  [[nodiscard]] StencilRow v0() const {
    std::map<int, Interval> terms;
    accumulate(terms, 0, weights_.vertexCenter);
    for (int m = 0; m < n_; ++m) accumulate(terms, ring(m), weights_.vertexRing);
    return toRow(terms);
  }
  /// Vertex point of a regular vertex with the given six neighbours.
  [[nodiscard]] static StencilRow regular(int center, const std::array<int, 6>& neighbours) {
    std::map<int, Interval> terms;
    accumulate(terms, center, 0.625);
    for (int v : neighbours) accumulate(terms, v, 0.0625);
    return toRow(terms);
  }
  /// Edge point of edge (a, b) with opposite vertices c, d.
  [[nodiscard]] static StencilRow edge(int a, int b, int c, int d) {
    std::map<int, Interval> terms;
    accumulate(terms, a, 0.375);
    accumulate(terms, b, 0.375);
    accumulate(terms, c, 0.125);
    accumulate(terms, d, 0.125);
    return toRow(terms);
  }
  /// v1's neighbours counter-clockwise-consistent set: v0, v(n+5), v3, v4, v5, v2.
  [[nodiscard]] std::array<int, 6> ringOfV1() const { return {0, ring(n_ - 1), 3, 4, 5, 2}; }
  /// v2's neighbours: v0, v1, v5, v6, v7, v8.
  [[nodiscard]] std::array<int, 6> ringOfV2() const { return {0, 1, 5, 6, 7, ring(2)}; }

  [[nodiscard]] StencilRow v1() const { return regular(1, ringOfV1()); }
  [[nodiscard]] StencilRow v2() const { return regular(2, ringOfV2()); }
  /// Edge point of v0 - ring(m): the opposite vertices are the ring neighbours m -+ 1.
  [[nodiscard]] StencilRow e0(int m) const { return edge(0, ring(m), ring(m - 1), ring(m + 1)); }
  [[nodiscard]] StencilRow e12() const { return edge(1, 2, 0, 5); }
  /// Edge v1 - v(n+5) (triangles (v0, v(n+5), v1) and (v1, v(n+5), v3)).
  [[nodiscard]] StencilRow e1Last() const { return edge(1, ring(n_ - 1), 0, 3); }
  // v1's fan (ccw): v4, v5, v2, v0, v(n+5), v3; v2's fan: v5, v6, v7, v8, v0, v1.
  [[nodiscard]] StencilRow e13() const { return edge(1, 3, ring(n_ - 1), 4); }
  [[nodiscard]] static StencilRow e14() { return edge(1, 4, 3, 5); }
  [[nodiscard]] static StencilRow e15() { return edge(1, 5, 4, 2); }
  [[nodiscard]] static StencilRow e25() { return edge(2, 5, 1, 6); }
  [[nodiscard]] static StencilRow e26() { return edge(2, 6, 5, 7); }
  [[nodiscard]] StencilRow e27() const { return edge(2, 7, 6, ring(2)); }
  /// Edge v2 - v8 (triangles (v0, v2, v8) and (v2, v7, v8)).
  [[nodiscard]] StencilRow e28() const { return edge(2, ring(2), 0, 7); }

 private:
  static StencilRow toRow(const std::map<int, Interval>& terms) {
    return StencilRow(terms.begin(), terms.end());
  }
  int n_;
  LoopWeights weights_;
};

// ---- Bezier helpers ----------------------------------------------------------------------------

int netSize(int degree) { return (degree + 1) * (degree + 2) / 2; }

/// Position of exponents (i, j, d - i - j) in the enumeration used for every degree:
/// i descending, then j descending.
int indexOf(int degree, int i, int j) {
  int index = 0;
  for (int a = degree; a > i; --a) index += degree - a + 1;
  return index + (degree - i - j);
}

/// One de Casteljau (polar) step at barycentric u: degree d -> d - 1.
void polar(const Interval* f, int degree, const std::array<double, 3>& u, Interval* g) {
  const int d = degree - 1;
  for (int i = d; i >= 0; --i) {
    for (int j = d - i; j >= 0; --j) {
      Interval sum = 0.0;
      bool any = false;
      auto add = [&](double w, Interval value) {
        if (w == 0.0) return;
        const Interval term = (w == 1.0) ? value : value * Interval(w);
        sum = any ? sum + term : term;
        any = true;
      };
      add(u[0], f[indexOf(degree, i + 1, j)]);
      add(u[1], f[indexOf(degree, i, j + 1)]);
      add(u[2], f[indexOf(degree, i, j)]);
      g[indexOf(d, i, j)] = sum;
    }
  }
}

std::int64_t factorial(int k) {
  std::int64_t f = 1;
  for (int i = 2; i <= k; ++i) f *= i;
  return f;
}

std::int64_t power(std::int64_t base, int e) {
  std::int64_t p = 1;
  for (int i = 0; i < e; ++i) p *= base;
  return p;
}

BoxSplineBezier deriveBoxSplineBezier() {
  constexpr int kPoints = kRegularNetPoints;
  // Regular stencils as exact doubles (all weights are dyadic: 3/8, 1/8, 5/8, 1/16).
  std::array<std::vector<std::vector<std::pair<int, double>>>, 4> stencils;
  for (int c = 0; c < 4; ++c) {
    for (const StencilRow& row : childStencil(6, c)) {
      std::vector<std::pair<int, double>> exactRow;
      for (const auto& [index, weight] : row) {
        LOOPBOUND_CHECK(weight.lo == weight.hi);
        exactRow.emplace_back(index, weight.lo);
      }
      stencils[c].push_back(exactRow);
    }
  }
  struct Net {
    std::vector<double> values;  // kPoints x kPoints (point-major): basis functions as columns
    std::array<std::array<int, 3>, 3> corners;  // barycentric corners in quarters
  };
  Net root;
  root.values.assign(kPoints * kPoints, 0.0);
  for (int p = 0; p < kPoints; ++p) root.values[p * kPoints + p] = 1.0;
  root.corners = {{{4, 0, 0}, {0, 4, 0}, {0, 0, 4}}};
  std::vector<Net> level = {root};
  for (int step = 0; step < 2; ++step) {
    std::vector<Net> next;
    for (const Net& net : level) {
      const auto& [a0, a1, a2] = net.corners;
      auto mid = [](const std::array<int, 3>& x, const std::array<int, 3>& y) {
        return std::array<int, 3>{(x[0] + y[0]) / 2, (x[1] + y[1]) / 2, (x[2] + y[2]) / 2};
      };
      const auto m01 = mid(a0, a1), m12 = mid(a1, a2), m20 = mid(a2, a0);
      const std::array<std::array<std::array<int, 3>, 3>, 4> childCorners = {
          {{a0, m01, m20}, {m01, a1, m12}, {m20, m12, a2}, {m12, m20, m01}}};
      for (int c = 0; c < 4; ++c) {
        Net child;
        child.corners = childCorners[c];
        child.values.assign(kPoints * kPoints, 0.0);
        for (int r = 0; r < kPoints; ++r)
          for (const auto& [index, weight] : stencils[c][r])
            for (int col = 0; col < kPoints; ++col)
              child.values[r * kPoints + col] += weight * net.values[index * kPoints + col];
        next.push_back(std::move(child));
      }
    }
    level = std::move(next);
  }
  // 12 x limit value at each of the 15 points (exact: dyadic values, integer mask 6, 1).
  std::array<std::array<double, kPoints>, kBezierCoefficients> limit12{};
  std::array<bool, kBezierCoefficients> seen{};
  const std::array<std::array<int, 6>, 3> cornerRings = {
      {{1, 2, 8, 9, 10, 11}, {0, 11, 3, 4, 5, 2}, {0, 1, 5, 6, 7, 8}}};
  for (const Net& net : level) {
    for (int corner = 0; corner < 3; ++corner) {
      const auto& q = net.corners[corner];
      const int point = indexOf(kBezierDegree, q[0], q[1]);
      std::array<double, kPoints> values{};
      for (int col = 0; col < kPoints; ++col) {
        double v = 6.0 * net.values[corner * kPoints + col];
        for (int nb : cornerRings[corner]) v += net.values[nb * kPoints + col];
        values[col] = v;
      }
      if (seen[point]) {
        LOOPBOUND_CHECK(values == limit12[point]);  // neighbouring sub-patches agree exactly
      }
      limit12[point] = values;
      seen[point] = true;
    }
  }
  for (bool s : seen) LOOPBOUND_CHECK(s);
  // Bernstein collocation matrix scaled by 256 (integers): 24 / (i! j! k!) a^i b^j c^k.
  std::array<std::array<std::int64_t, kBezierCoefficients>, kBezierCoefficients> bernstein256{};
  for (int p = 0; p < kBezierCoefficients; ++p) {
    const auto abc = bezierExponents(p);  // the point (a, b, c) / 4
    for (int r = 0; r < kBezierCoefficients; ++r) {
      const auto e = bezierExponents(r);
      bernstein256[p][r] = 24 / (factorial(e[0]) * factorial(e[1]) * factorial(e[2])) *
                           power(abc[0], e[0]) * power(abc[1], e[1]) * power(abc[2], e[2]);
    }
  }
  // Solve in double (Gauss with partial pivoting), then snap to a common denominator and
  // verify exactly in integers.
  std::array<std::array<double, kPoints>, kBezierCoefficients> coefficients{};
  {
    constexpr int m = kBezierCoefficients;
    std::array<std::array<double, m + kPoints>, m> a{};
    for (int p = 0; p < m; ++p) {
      for (int r = 0; r < m; ++r) a[p][r] = static_cast<double>(bernstein256[p][r]) / 256.0;
      for (int col = 0; col < kPoints; ++col) a[p][m + col] = limit12[p][col] / 12.0;
    }
    for (int c = 0; c < m; ++c) {
      int pivot = c;
      for (int r = c + 1; r < m; ++r)
        if (std::fabs(a[r][c]) > std::fabs(a[pivot][c])) pivot = r;
      std::swap(a[c], a[pivot]);
      for (int r = 0; r < m; ++r) {
        if (r == c) continue;
        const double factor = a[r][c] / a[c][c];
        for (int k = c; k < m + kPoints; ++k) a[r][k] -= factor * a[c][k];
      }
    }
    for (int r = 0; r < m; ++r)
      for (int col = 0; col < kPoints; ++col) coefficients[r][col] = a[r][m + col] / a[r][r];
  }
  BoxSplineBezier result;
  bool found = false;
  for (int denominator : {1, 2, 3, 4, 6, 8, 12, 16, 24, 48, 96, 192, 384, 768}) {
    bool integral = true;
    for (const auto& row : coefficients)
      for (double c : row)
        integral = integral && std::fabs(c * denominator - std::round(c * denominator)) < 1e-8;
    if (!integral) continue;
    result.denominator = denominator;
    for (int r = 0; r < kBezierCoefficients; ++r)
      for (int col = 0; col < kPoints; ++col)
        result.numerator[r][col] =
            static_cast<int>(std::lround(coefficients[r][col] * denominator));
    found = true;
    break;
  }
  LOOPBOUND_CHECK(found);
  // Exact check: 12 * sum_r (256 B_r(p)) N[r][col] == D * 256 * limit12[p][col].
  for (int p = 0; p < kBezierCoefficients; ++p) {
    for (int col = 0; col < kPoints; ++col) {
      std::int64_t lhs = 0;
      for (int r = 0; r < kBezierCoefficients; ++r) lhs += bernstein256[p][r] * result.numerator[r][col];
      const double scaled = limit12[p][col] * 256.0;
      LOOPBOUND_CHECK(scaled == std::round(scaled));
      LOOPBOUND_CHECK(12 * lhs == result.denominator * static_cast<std::int64_t>(scaled));
    }
  }
  return result;
}

// ---- best-first enclosure of the maximum ---------------------------------------------------

struct Node {
  double upper;
  int depth;
  BezierNet net;
  bool operator<(const Node& other) const { return upper < other.upper; }
};

double maxUpper(const BezierNet& net) {
  double u = -kInfinity;
  for (const Interval& c : net) u = std::max(u, c.hi);
  return u;
}

struct MaxResult {
  double certified;  ///< upper bound of the maximum over the pieces
  double sampled;    ///< largest lower bound of an exact value found (a lower bound of it)
};

/// Certified maximum over the union of the pieces (their Bezier nets), refined best-first
/// until the top piece's bound is within `tolerance` of the best exact value found.
MaxResult enclosedMaximum(const std::vector<BezierNet>& pieces, bool negate, double tolerance,
                          const TableSettings& settings, long& piecesVisited) {
  std::priority_queue<Node> heap;
  double best = 0.0;  // b_i - L_i and p - P vanish at the corners: the maximum is >= 0
  auto visit = [&](BezierNet net, int depth) {
    if (negate)
      for (Interval& c : net) c = -c;
    for (int corner : kBezierCornerIndex) best = std::max(best, net[corner].lo);
    heap.push(Node{maxUpper(net), depth, net});
    ++piecesVisited;
  };
  for (const BezierNet& piece : pieces) visit(piece, 0);
  double certified = 0.0;
  long budget = settings.maxPiecesPerColumn;
  while (!heap.empty()) {
    const Node& top = heap.top();
    // Stopping is sound at any time: the top bounds every piece left in the heap.
    if (top.upper <= best + tolerance || --budget < 0) {
      certified = std::max(certified, top.upper);  // every other piece is below it
      break;
    }
    if (top.depth >= settings.maxBezierDepth) {
      certified = std::max(certified, top.upper);
      heap.pop();
      continue;
    }
    const BezierNet net = top.net;
    const int depth = top.depth;
    heap.pop();
    for (const BezierNet& child : splitBezier(net)) {
      // children come from an already negated net: visit without negating again
      for (int corner : kBezierCornerIndex) best = std::max(best, child[corner].lo);
      heap.push(Node{maxUpper(child), depth + 1, child});
      ++piecesVisited;
    }
  }
  return {certified, best};
}

}  // namespace

// ---- scalar helpers --------------------------------------------------------------------------

Interval divide(Interval a, Interval b) {
  LOOPBOUND_CHECK(b.lo > 0.0);
  const double q0 = a.lo / b.lo, q1 = a.lo / b.hi, q2 = a.hi / b.lo, q3 = a.hi / b.hi;
  return {roundDown(std::min({q0, q1, q2, q3})), roundUp(std::max({q0, q1, q2, q3}))};
}

Interval cosTwoPiFraction(int num, int den) { return trigTwoPiFraction(num, den, false); }
Interval sinTwoPiFraction(int num, int den) { return trigTwoPiFraction(num, den, true); }

// ---- layout -----------------------------------------------------------------------------------

int ringIndex(int valence, int m) {
  m = ((m % valence) + valence) % valence;
  if (m == 0) return 1;
  if (m == 1) return 2;
  return m + 6;
}

Interval layoutK(Parametrization param, int valence) {
  if (param == Parametrization::Uniform) return 1.0;
  const Interval c = cosTwoPiFraction(1, 2 * valence);  // cos(pi / n)
  const Interval c2 = c * c;
  return divide(Interval(7.0) - Interval(6.0) * c2, Interval(1.0) + Interval(2.0) * c2);
}

std::vector<IntervalPoint2> domainLayout(Parametrization param, int valence) {
  LOOPBOUND_CHECK(valence >= kMinValence && valence <= kMaxValence);
  std::vector<IntervalPoint2> v(valence + 6);
  v[0] = {0.0, 0.0};
  for (int m = 0; m < valence; ++m)
    v[ringIndex(valence, m)] = {cosTwoPiFraction(m, valence), sinTwoPiFraction(m, valence)};
  const Interval stretch = Interval(1.0) + layoutK(param, valence);
  v[4] = {v[1].x * stretch, v[1].y * stretch};
  v[6] = {v[2].x * stretch, v[2].y * stretch};
  v[5] = {(v[4].x + v[6].x) * Interval(0.5), (v[4].y + v[6].y) * Interval(0.5)};
  v[3] = {v[5].x, -v[5].y};  // reflection across the line v0v4 (the u axis)
  // Reflection across the line through v0 with unit direction v2: 2 (p . v2) v2 - p.
  const Interval dot = v[5].x * v[2].x + v[5].y * v[2].y;
  v[7] = {Interval(2.0) * dot * v[2].x - v[5].x, Interval(2.0) * dot * v[2].y - v[5].y};
  return v;
}

std::vector<std::array<long double, 2>> domainLayoutLong(Parametrization param, int valence) {
  // Closed forms of the construction (tables.h): with theta = 2 pi / n, v5 = (v4 + v6) / 2 has
  // radius R = (1 + k) cos(theta / 2) at angle theta / 2, so its reflections v3 and v7 lie at
  // angles -theta / 2 and 3 theta / 2.
  const long double pi = std::numbers::pi_v<long double>;
  const long double theta = 2.0L * pi / valence;
  const long double stretch = 1.0L + layoutKLong(param, valence);
  std::vector<std::array<long double, 2>> v(valence + 6);
  v[0] = {0.0L, 0.0L};
  for (int m = 0; m < valence; ++m)
    v[ringIndex(valence, m)] = {std::cos(m * theta), std::sin(m * theta)};
  const long double radius = stretch * std::cos(theta / 2.0L);
  v[3] = {radius * std::cos(-theta / 2.0L), radius * std::sin(-theta / 2.0L)};
  v[4] = {stretch, 0.0L};
  v[5] = {radius * std::cos(theta / 2.0L), radius * std::sin(theta / 2.0L)};
  v[6] = {stretch * std::cos(theta), stretch * std::sin(theta)};
  v[7] = {radius * std::cos(1.5L * theta), radius * std::sin(1.5L * theta)};
  return v;
}

long double layoutKLong(Parametrization param, int valence) {
  if (param == Parametrization::Uniform) return 1.0L;
  const long double c = std::cos(std::numbers::pi_v<long double> / valence);
  return (7.0L - 6.0L * c * c) / (1.0L + 2.0L * c * c);
}

double nearestDouble(long double x) {
  // Every nonzero coordinate, s and t of the layouts has magnitude > 1e-3 (n <= 64); a
  // smaller result is the rounding residue of an exact zero (e.g. sin(pi)).
  return std::fabs(x) < 1e-15L ? 0.0 : static_cast<double>(x);
}

// ---- rules -------------------------------------------------------------------------------------

LoopWeights loopWeights(int valence) {
  LOOPBOUND_CHECK(valence >= 3);
  if (valence == kRegular) return {0.625, 0.0625, 0.5, divide(1.0, 12.0)};
  const Interval n = static_cast<double>(valence);
  const Interval beta = Interval(0.375) + cosTwoPiFraction(1, valence) * Interval(0.25);
  const Interval ring = divide(Interval(0.625) - beta * beta, n);
  const Interval limitRing = divide(1.0, n + divide(3.0, Interval(8.0) * ring));
  return {Interval(1.0) - n * ring, ring, Interval(1.0) - n * limitRing, limitRing};
}

Stencil childStencil(int valence, int child) {
  const FineVertices f(valence);
  const int n = valence;
  switch (child) {
    case 0: {  // (V0, E01, E02, E(v1,v(n+5)), V1, E12, V2, E(v2,v8), E0 of the rest of the ring)
      Stencil s(n + 6);
      s[0] = f.v0();
      s[1] = f.e0(0);
      s[2] = f.e0(1);
      s[3] = f.e1Last();
      s[4] = f.v1();
      s[5] = f.e12();
      s[6] = f.v2();
      s[7] = f.e28();
      for (int m = 2; m < n; ++m) s[ringIndex(n, m)] = f.e0(m);
      return s;
    }
    case 1:  // corners (E01, V1, E12)
      return {f.e0(0), f.v1(), f.e12(), f.e13(), f.e14(), f.e15(),
              f.e25(), f.v2(), f.e0(1), f.v0(), f.e0(n - 1), f.e1Last()};
    case 2:  // corners (E02, E12, V2)
      return {f.e0(1), f.e12(), f.v2(), f.v1(), f.e15(), f.e25(),
              f.e26(), f.e27(), f.e28(), f.e0(2), f.v0(), f.e0(0)};
    case 3:  // corners (E12, E02, E01)
      return {f.e12(), f.e0(1), f.e0(0), f.e28(), f.e0(2), f.v0(),
              f.e0(n - 1), f.e1Last(), f.v1(), f.e15(), f.e25(), f.v2()};
    default: LOOPBOUND_CHECK(false && "child index out of range");
  }
  return {};
}

std::array<StencilRow, 3> cornerLimitRows(int valence) {
  const LoopWeights w = loopWeights(valence);
  const Interval twelfth = divide(1.0, 12.0);
  std::array<StencilRow, 3> rows;
  rows[0].emplace_back(0, w.limitCenter);
  for (int m = 0; m < valence; ++m) rows[0].emplace_back(ringIndex(valence, m), w.limitRing);
  const FineVertices f(valence);
  rows[1].emplace_back(1, 0.5);
  for (int v : f.ringOfV1()) rows[1].emplace_back(v, twelfth);
  rows[2].emplace_back(2, 0.5);
  for (int v : f.ringOfV2()) rows[2].emplace_back(v, twelfth);
  return rows;
}

void applyStencil(const Stencil& stencil, const std::vector<Interval>& in, int columns,
                  std::vector<Interval>& out) {
  out.assign(stencil.size() * columns, Interval(0.0));
  for (std::size_t r = 0; r < stencil.size(); ++r) {
    Interval* row = &out[r * columns];
    bool first = true;
    for (const auto& [index, weight] : stencil[r]) {
      const Interval* source = &in[static_cast<std::size_t>(index) * columns];
      for (int c = 0; c < columns; ++c) {
        const Interval term = source[c] * weight;
        row[c] = first ? term : row[c] + term;
      }
      first = false;
    }
  }
}

// ---- Bezier ------------------------------------------------------------------------------------

std::array<int, 3> bezierExponents(int index) {
  int k = 0;
  for (int i = kBezierDegree; i >= 0; --i)
    for (int j = kBezierDegree - i; j >= 0; --j) {
      if (k == index) return {i, j, kBezierDegree - i - j};
      ++k;
    }
  LOOPBOUND_CHECK(false && "Bezier index out of range");
  return {};
}

int bezierIndex(int i, int j, int k) {
  LOOPBOUND_CHECK(i + j + k == kBezierDegree && i >= 0 && j >= 0 && k >= 0);
  return indexOf(kBezierDegree, i, j);
}

const BoxSplineBezier& boxSplineBezier() {
  static const BoxSplineBezier table = deriveBoxSplineBezier();
  return table;
}

BezierNet subTriangle(const BezierNet& net, const std::array<std::array<double, 3>, 3>& corners) {
  // memo[(a, b, c)] = blossom of `net` with a copies of corner 0, b of corner 1, c of
  // corner 2 consumed: a net of degree 4 - a - b - c.
  std::array<std::array<Interval, kBezierCoefficients>, 35> memo{};
  auto slot = [](int a, int b, int c) {
    const int total = a + b + c;
    int base = 0;
    for (int t = 0; t < total; ++t) base += netSize(t);
    return base + indexOf(total, a, b);
  };
  memo[slot(0, 0, 0)] = net;
  for (int total = 1; total <= kBezierDegree; ++total) {
    for (int a = total; a >= 0; --a) {
      for (int b = total - a; b >= 0; --b) {
        const int c = total - a - b;
        const int degree = kBezierDegree - total + 1;  // degree of the parent entry
        if (a > 0)
          polar(memo[slot(a - 1, b, c)].data(), degree, corners[0], memo[slot(a, b, c)].data());
        else if (b > 0)
          polar(memo[slot(0, b - 1, c)].data(), degree, corners[1], memo[slot(a, b, c)].data());
        else
          polar(memo[slot(0, 0, c - 1)].data(), degree, corners[2], memo[slot(a, b, c)].data());
      }
    }
  }
  BezierNet out;
  for (int r = 0; r < kBezierCoefficients; ++r) {
    const auto e = bezierExponents(r);
    out[r] = memo[slot(e[0], e[1], e[2])][0];
  }
  return out;
}

std::array<BezierNet, 4> splitBezier(const BezierNet& net) {
  constexpr std::array<double, 3> a{1, 0, 0}, b{0, 1, 0}, c{0, 0, 1};
  constexpr std::array<double, 3> mab{0.5, 0.5, 0}, mbc{0, 0.5, 0.5}, mca{0.5, 0, 0.5};
  return {subTriangle(net, {a, mab, mca}), subTriangle(net, {mab, b, mbc}),
          subTriangle(net, {mca, mbc, c}), subTriangle(net, {mbc, mca, mab})};
}

Interval evaluateBezier(const BezierNet& net, const std::array<double, 3>& u) {
  std::array<Interval, kBezierCoefficients> a = net, b{};
  for (int degree = kBezierDegree; degree > 0; --degree) {
    polar(a.data(), degree, u, b.data());
    std::swap(a, b);
  }
  return a[0];
}

// ---- tables ------------------------------------------------------------------------------------

/// Whether p - P vanishes identically for the regular (n = 6) layout (domainU, domainV: the
/// stored doubles, which the estimator's identity uses). It does when the stored points are
/// exactly the image of integer lattice points lambda_i under one linear map F(a, b) =
/// (a + b / 2, b h) (h = v2's stored second coordinate) and the box spline reproduces the
/// lattice: then p = sum b_i F(lambda_i) = F(sum b_i lambda_i) is affine, so it equals its
/// corner interpolant P. Both are checked exactly, in integers: each v_i against F, and
/// linear precision on the exact Bezier form of the patch (boxSplineBezier), whose
/// coefficient r at the abscissa (j P1 + k P2) / 4 (exponents (i, j, k); lambda = (1, 0) at
/// v1 and (0, 1) at v2) must be sum_m numerator[r][m] lambda_m / denominator = (j, k) / 4.
/// (The interval computation of the other valences gives [-7e-15, 6e-15] here: its own
/// rounding, which the estimator would otherwise carry as a planar term.) O(15 * 12).
bool regularPlanarTermVanishes(const std::vector<double>& domainU, const std::vector<double>& domainV) {
  if (domainU.size() != kRegularNetPoints || domainV.size() != kRegularNetPoints) return false;
  const double h = domainV[2];
  if (!(h > 0.0)) return false;
  std::array<std::array<long long, 2>, kRegularNetPoints> lattice{};
  for (int i = 0; i < kRegularNetPoints; ++i) {
    const double b = std::nearbyint(domainV[i] / h);
    if (!(std::fabs(b) <= 4.0) || b * h != domainV[i]) return false;  // small b: b h is exact
    const double a = domainU[i] - 0.5 * b;  // exact: both are small multiples of 1/2
    if (a != std::nearbyint(a) || !(std::fabs(a) <= 4.0)) return false;
    lattice[i] = {static_cast<long long>(a), static_cast<long long>(b)};
  }
  if (lattice[0] != std::array<long long, 2>{0, 0} || lattice[1] != std::array<long long, 2>{1, 0} ||
      lattice[2] != std::array<long long, 2>{0, 1})
    return false;
  const BoxSplineBezier& bezier = boxSplineBezier();
  for (int r = 0; r < kBezierCoefficients; ++r) {
    const auto e = bezierExponents(r);
    for (int c = 0; c < 2; ++c) {
      long long sum = 0;
      for (int m = 0; m < kRegularNetPoints; ++m) sum += bezier.numerator[r][m] * lattice[m][c];
      if (4 * sum != static_cast<long long>(bezier.denominator) * e[1 + c]) return false;
    }
  }
  return true;
}

ValenceBounds computeValenceBounds(Parametrization param, int valence,
                                   const TableSettings& settings) {
  LOOPBOUND_CHECK(valence >= kMinValence && valence <= kMaxValence);
  const int n = valence;
  const int points = n + 6;
  const int columns = n + 8;  // n + 6 basis functions, then the planar net's u and v
  const int planarU = points, planarV = points + 1;

  ValenceBounds out;
  out.param = param;
  out.valence = n;
  out.k = layoutK(param, n);
  const std::vector<IntervalPoint2> layout = domainLayout(param, n);
  out.kNearest = static_cast<double>(layoutKLong(param, n));
  const std::vector<std::array<long double, 2>> nearLayout = domainLayoutLong(param, n);
  for (int i = 0; i < points; ++i) {
    out.domainU.push_back(nearestDouble(nearLayout[i][0]));
    out.domainV.push_back(nearestDouble(nearLayout[i][1]));
    // The certified layout brackets the exact value by doubles, so it holds its nearest double.
    LOOPBOUND_CHECK(layout[i].x.contains(out.domainU.back()) &&
                    layout[i].y.contains(out.domainV.back()));
    // v_i = t v1 + w v2 (v0 = 0, v1 = (1, 0)): w = y / v2.y, t = x - w v2.x, s = 1 - t - w.
    const long double w = nearLayout[i][1] / nearLayout[2][1];  // v2.y = sin(2 pi / n) > 0
    const long double t = nearLayout[i][0] - w * nearLayout[2][0];
    out.s.push_back(nearestDouble(1.0L - t - w));
    out.t.push_back(nearestDouble(t));
  }

  std::vector<Interval> net(static_cast<std::size_t>(points) * columns, Interval(0.0));
  for (int p = 0; p < points; ++p) {
    net[p * columns + p] = 1.0;
    net[p * columns + planarU] = layout[p].x;
    net[p * columns + planarV] = layout[p].y;
  }
  // Corner values of every column (limit masks): L at (l1, l2) is
  // L0 + l1 (L1 - L0) + l2 (L2 - L0), with l1, l2 exact dyadic (no 1 - 2^-k rounding).
  const auto limitRows = cornerLimitRows(n);
  std::vector<Interval> cornerValues;
  applyStencil(Stencil(limitRows.begin(), limitRows.end()), net, columns, cornerValues);
  auto linearAt = [&](int col, Bary2 x) {
    const Interval l0 = cornerValues[col];
    return l0 + Interval(x[0]) * (cornerValues[columns + col] - l0) +
           Interval(x[1]) * (cornerValues[2 * columns + col] - l0);
  };

  const BoxSplineBezier& bezier = boxSplineBezier();
  std::vector<std::vector<BezierNet>> pieces(columns);
  // Bezier net of (column - L) on a regular piece with 12-point net `childNet` and corners
  // `corner` (parameter points of the piece's v0, v1, v2).
  auto addPiece = [&](const std::vector<Interval>& childNet, const std::array<Bary2, 3>& corner) {
    for (int col = 0; col < columns; ++col) {
      BezierNet piece;
      for (int r = 0; r < kBezierCoefficients; ++r) {
        Interval sum = 0.0;
        for (int m = 0; m < kRegularNetPoints; ++m) {
          const int numerator = bezier.numerator[r][m];
          if (numerator != 0)
            sum += childNet[m * columns + col] * Interval(static_cast<double>(numerator));
        }
        const auto e = bezierExponents(r);
        const Bary2 abscissa = {
            (e[0] * corner[0][0] + e[1] * corner[1][0] + e[2] * corner[2][0]) / 4.0,
            (e[0] * corner[0][1] + e[1] * corner[1][1] + e[2] * corner[2][1]) / 4.0};
        piece[r] = divide(sum, static_cast<double>(bezier.denominator)) - linearAt(col, abscissa);
        out.maxCoefficientWidth = std::max(out.maxCoefficientWidth, piece[r].width());
      }
      pieces[col].push_back(piece);
    }
  };

  std::vector<Interval> tail(columns, Interval(0.0));  // enclosure of column - L on the tail
  bool hasTail = false;
  if (n == kRegular && settings.regularAsOnePiece) {
    addPiece(net, {Bary2{0, 0}, Bary2{1, 0}, Bary2{0, 1}});
  } else {
    const std::array<Stencil, 4> stencils = {childStencil(n, 0), childStencil(n, 1),
                                             childStencil(n, 2), childStencil(n, 3)};
    std::vector<Interval> childNet, nextNet;
    double h = 1.0;  // the current corner triangle: (0,0), (h,0), (0,h) in (l1, l2)
    for (int level = 0; level < settings.ringLevels; ++level) {
      const Bary2 c0{0, 0}, c1{h, 0}, c2{0, h};
      const Bary2 m01 = midpointOf(c0, c1), m12 = midpointOf(c1, c2), m20 = midpointOf(c2, c0);
      applyStencil(stencils[1], net, columns, childNet);
      addPiece(childNet, {m01, c1, m12});
      applyStencil(stencils[2], net, columns, childNet);
      addPiece(childNet, {m20, m12, c2});
      applyStencil(stencils[3], net, columns, childNet);
      addPiece(childNet, {m12, m20, m01});
      applyStencil(stencils[0], net, columns, nextNet);
      std::swap(net, nextNet);
      h *= 0.5;
    }
    // Tail: values in the hull of the net (nonnegative weights), L between its corner values.
    hasTail = true;
    for (int col = 0; col < columns; ++col) {
      Interval values = net[col];
      for (int p = 1; p < points; ++p) values = hull(values, net[p * columns + col]);
      Interval linear = linearAt(col, {0, 0});
      linear = hull(linear, linearAt(col, {h, 0}));
      linear = hull(linear, linearAt(col, {0, h}));
      tail[col] = values - linear;
      out.tailSpread = std::max(out.tailSpread, tail[col].width());
      out.maxCoefficientWidth = std::max(out.maxCoefficientWidth, values.width());
    }
  }

  for (int col = 0; col < columns; ++col) {
    // Width estimate from the exact corner values of the pieces, for the stopping rule.
    // The floor of the tolerance also covers the rounding widths of the coefficients: below
    // them subdivision cannot tighten anything (e.g. p - P for n = 6, which is zero).
    double high = 0.0, low = 0.0, widest = 0.0;
    for (const BezierNet& piece : pieces[col]) {
      for (int corner : kBezierCornerIndex) {
        high = std::max(high, midpoint(piece[corner]));
        low = std::min(low, midpoint(piece[corner]));
      }
      for (const Interval& c : piece) widest = std::max(widest, c.width());
    }
    const double tolerance = std::max({settings.relativeTolerance * (high - low),
                                       settings.absoluteTolerance, 8.0 * widest});
    const MaxResult upper = enclosedMaximum(pieces[col], false, tolerance, settings, out.bezierPieces);
    const MaxResult lower = enclosedMaximum(pieces[col], true, tolerance, settings, out.bezierPieces);
    double certifiedMax = upper.certified, certifiedMin = -lower.certified;
    if (hasTail) {
      certifiedMax = std::max(certifiedMax, tail[col].hi);
      certifiedMin = std::min(certifiedMin, tail[col].lo);
    }
    // One more outward step: the table must never be the exact boundary of a rounding.
    const Interval certified{roundDown(certifiedMin), roundUp(certifiedMax)};
    const Interval sampled{-lower.sampled, upper.sampled};
    if (col < points) {
      out.deviation.push_back(certified);
      out.sampled.push_back(sampled);
    } else {
      out.planar[col - points] = certified;
      out.planarSampled[col - points] = sampled;
    }
  }
  // The regular layout's planar term is exactly zero (regularPlanarTermVanishes), not the
  // few ulps the interval computation leaves; the estimator then skips it for n = 6.
  if (n == kRegular && regularPlanarTermVanishes(out.domainU, out.domainV))
    out.planar = {Interval(0.0), Interval(0.0)};
  return out;
}

}  // namespace loopbound::bounds::detail
