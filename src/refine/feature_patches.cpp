// Feature patches: configurations, their stencils, and the certified local bound
// (feature_patches.h has the argument).
#include "refine/feature_patches.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <deque>
#include <limits>
#include <map>
#include <mutex>
#include <numbers>
#include <utility>

#include "loopbound/core/certified.h"
#include "loopbound/subdiv/crease_rules.h"
#include "loopbound/subdiv/loop_rules.h"

namespace loopbound::refine::detail {

namespace {

using Face = std::array<int, 3>;
using Row = std::vector<std::pair<int, double>>;

/// Safety cap on the number of configurations of one refiner (each needs a few KB).
constexpr std::size_t kMaxConfigurations = 1u << 20;

/// Faces around vertex v, counter-clockwise, each rotated to (v, x, y); `closed` when the
/// fan goes all the way round. Starts at `startFace` (which must contain v); an open fan
/// is returned from its clockwise end. O(faces^2) on these small meshes.
struct Fan {
  std::vector<Face> faces;  // rotated to start at v
  std::vector<int> faceIndex;
  bool closed = false;
  /// Neighbours counter-clockwise: x of every face, then y of the last one if open.
  [[nodiscard]] std::vector<int> ring() const {
    std::vector<int> r;
    for (const Face& f : faces) r.push_back(f[1]);
    if (!closed && !faces.empty()) r.push_back(faces.back()[2]);
    return r;
  }
};

Face rotatedTo(const Face& f, int v) {
  if (f[0] == v) return f;
  if (f[1] == v) return {f[1], f[2], f[0]};
  return {f[2], f[0], f[1]};
}

bool hasVertex(const Face& f, int v) { return f[0] == v || f[1] == v || f[2] == v; }

Fan fanOf(const std::vector<Face>& faces, int v, int startFace) {
  std::vector<int> around;
  for (int i = 0; i < static_cast<int>(faces.size()); ++i)
    if (hasVertex(faces[i], v)) around.push_back(i);
  auto next = [&](const Face& f) {  // face (v, f[2], z)
    for (int i : around) {
      const Face g = rotatedTo(faces[i], v);
      if (g[1] == f[2]) return i;
    }
    return -1;
  };
  auto previous = [&](const Face& f) {  // face (v, w, f[1])
    for (int i : around) {
      const Face g = rotatedTo(faces[i], v);
      if (g[2] == f[1]) return i;
    }
    return -1;
  };
  Fan fan;
  // Walk clockwise to the fan's start (or all the way round).
  int first = startFace;
  for (std::size_t guard = 0; guard < around.size(); ++guard) {
    const int p = previous(rotatedTo(faces[first], v));
    if (p < 0) break;
    if (p == startFace) {
      first = startFace;
      fan.closed = true;
      break;
    }
    first = p;
  }
  int cur = first;
  for (std::size_t guard = 0; guard < around.size(); ++guard) {
    fan.faces.push_back(rotatedTo(faces[cur], v));
    fan.faceIndex.push_back(cur);
    const int n = next(fan.faces.back());
    if (n < 0 || n == first) break;
    cur = n;
  }
  LOOPBOUND_CHECK(fan.faces.size() == around.size());  // manifold around a corner
  return fan;
}

int patchFaceIndex(const std::vector<Face>& faces) {
  for (int i = 0; i < static_cast<int>(faces.size()); ++i) {
    const Face g = rotatedTo(faces[i], 0);
    if (g[0] == 0 && g[1] == 1 && g[2] == 2) return i;
  }
  return -1;
}

/// Sharpness of edge (a, b) from the patch's tags (0 if untagged; boundary not included).
float edgeSharpnessOf(const LocalPatch& p, int a, int b) {
  SharpEdge key;
  key.ends = {std::min(a, b), std::max(a, b)};
  const auto it = std::lower_bound(p.sharpEdges.begin(), p.sharpEdges.end(), key);
  return it != p.sharpEdges.end() && it->ends == key.ends ? it->sharpness : 0.0f;
}

/// Faces containing edge (a, b): their indices.
std::vector<int> edgeFaces(const std::vector<Face>& faces, int a, int b) {
  std::vector<int> out;
  for (int i = 0; i < static_cast<int>(faces.size()); ++i)
    if (hasVertex(faces[i], a) && hasVertex(faces[i], b)) out.push_back(i);
  return out;
}

/// The rule of corner c (< 3) and its ring data.
struct CornerInfo {
  Fan fan;
  std::vector<int> ring;
  std::vector<float> sharpness;  // per ring neighbour: of edge (c, w); boundary infinite
  std::vector<bool> sharp;       // sharpness > 0
  float vertexSharpness = 0.0f;
  loop::VertexRule rule = loop::VertexRule::Smooth;
  int firstEnd = -1, lastEnd = -1;  // crease ends (ring positions), for Crease
};

CornerInfo cornerInfo(const LocalPatch& p, int c, int startFace) {
  CornerInfo info;
  info.fan = fanOf(p.faces, c, startFace);
  info.ring = info.fan.ring();
  const int n = static_cast<int>(info.ring.size());
  int count = 0;
  for (int i = 0; i < n; ++i) {
    const bool boundary = !info.fan.closed && (i == 0 || i == n - 1);
    const float s = boundary ? loop::kInfiniteSharpness : edgeSharpnessOf(p, c, info.ring[i]);
    info.sharpness.push_back(s);
    info.sharp.push_back(loop::isSharp(s));
    if (loop::isSharp(s)) ++count;
  }
  info.vertexSharpness = p.cornerSharpness[c];
  info.rule = loop::vertexRule(info.vertexSharpness, count);
  if (info.rule == loop::VertexRule::Crease) {
    const auto ends = loop::creaseEnds(info.sharpness);
    info.firstEnd = ends[0], info.lastEnd = ends[1];
  }
  return info;
}

bool isSemiSharpCorner(const CornerInfo& info) {
  if (loop::isSemiSharp(info.vertexSharpness)) return true;
  return std::any_of(info.sharpness.begin(), info.sharpness.end(), [](float s) { return loop::isSemiSharp(s); });
}

double ruleMask(loop::VertexRule rule, const std::vector<float>& s, std::vector<double>& ring) {
  return loop::vertexRuleMask(rule, s, loop::interiorVertexMask(static_cast<int>(s.size())), ring);
}

/// Vertex point of corner c (Sdc::Scheme::ComputeVertexVertexMask with the uniform crease
/// method: the parent's and the child's rule, blended by the fractional weight when a
/// semi-sharp feature decays during the step), exactly as subdiv/uniform.cpp
/// sharpVertexPoint, which equals OpenSubdiv Far.
Row vertexPointRow(int c, const CornerInfo& info) {
  const int n = static_cast<int>(info.ring.size());
  std::vector<float> child(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) child[i] = loop::decrementSharpness(info.sharpness[i]);
  const float childVertex = loop::decrementSharpness(info.vertexSharpness);
  const auto countSharp = [](const std::vector<float>& s) {
    return static_cast<int>(std::count_if(s.begin(), s.end(), [](float x) { return loop::isSharp(x); }));
  };
  const loop::VertexRule parentRule = loop::vertexRule(info.vertexSharpness, countSharp(info.sharpness));
  const loop::VertexRule childRule = loop::vertexRule(childVertex, countSharp(child));
  std::vector<double> weight, childWeight;
  double center = 0.0;
  if (parentRule == loop::VertexRule::Smooth || parentRule == loop::VertexRule::Dart) {
    center = ruleMask(loop::VertexRule::Smooth, info.sharpness, weight);
  } else {
    center = ruleMask(parentRule, info.sharpness, weight);
    if (childRule != parentRule) {
      const double childCenter = ruleMask(childRule, child, childWeight);
      const double parentWeight = loop::fractionalWeightAtVertex(info.vertexSharpness, childVertex, info.sharpness,
                                                                 child, loop::CreaseMethod::Uniform);
      center = parentWeight * center + (1.0 - parentWeight) * childCenter;
      for (int i = 0; i < n; ++i) weight[i] = parentWeight * weight[i] + (1.0 - parentWeight) * childWeight[i];
    }
  }
  Row row;
  row.emplace_back(c, center);
  for (int i = 0; i < n; ++i)
    if (weight[i] != 0.0) row.emplace_back(info.ring[i], weight[i]);
  return row;
}

/// A dart's 1-ring matrix S (n + 1 square, row-major: new point r from old point j; 0 the
/// vertex, 1 + i ring neighbour i): the smooth vertex rule and the edge rules of its n
/// edges, the sharp one's midpoint (1/2, 1/2), whose opposite vertices are ring neighbours.
std::vector<double> dartRingMatrix(const CornerInfo& info) {
  const int n = static_cast<int>(info.ring.size());
  const int m = n + 1;
  std::vector<double> S(static_cast<std::size_t>(m * m), 0.0);  // row-major: new point r from old j
  const loop::VertexMask vm = loop::interiorVertexMask(n);
  S[0] = vm.center;
  for (int j = 1; j <= n; ++j) S[j] = vm.ring;
  for (int i = 1; i <= n; ++i) {
    double* row = &S[static_cast<std::size_t>(i * m)];
    if (info.sharp[i - 1]) {
      row[0] += 0.5, row[i] += 0.5;
    } else {
      row[0] += 0.375, row[i] += 0.375;
      row[1 + (i - 2 + n) % n] += 0.125;
      row[1 + i % n] += 0.125;
    }
  }
  return S;
}

/// True limit mask of a dart (one sharp edge, smooth vertex rule). OpenSubdiv's Far and Sdc
/// use the smooth limit mask there, which is not the limit of the dart's rules: the sharp
/// edge's midpoint (1/2, 1/2) changes the local subdivision matrix. Measured on
/// loop_icos_infsharp: 0.011 (0.27% of the diagonal) between the two, and OpenSubdiv's own
/// projection moves towards the true limit as it refines (tests/test_refine.cpp). The true
/// mask is the dominant left eigenvector of the 1-ring matrix S (vertex rule; edge rules of
/// the n incident edges, whose opposite vertices are ring neighbours), normalized to sum 1:
/// the limit of e_0 S^k. Power iteration converges like lambda_2^k (lambda_2 < 1); it runs
/// until the change is below 1e-17. O(n^2) per step, once per configuration.
Row dartLimitRow(int c, const CornerInfo& info) {
  const int n = static_cast<int>(info.ring.size());
  const int m = n + 1;
  const std::vector<double> S = dartRingMatrix(info);
  std::vector<double> l(static_cast<std::size_t>(m), 0.0), next(static_cast<std::size_t>(m));
  l[0] = 1.0;
  for (int iteration = 0; iteration < 100000; ++iteration) {
    std::fill(next.begin(), next.end(), 0.0);
    for (int r = 0; r < m; ++r)
      for (int j = 0; j < m; ++j) next[j] += l[r] * S[static_cast<std::size_t>(r * m + j)];
    double change = 0.0;
    for (int j = 0; j < m; ++j) change = std::max(change, std::fabs(next[j] - l[j]));
    l.swap(next);
    if (change < 1e-17) break;
  }
  double sum = 0.0;
  for (double w : l) sum += w;
  Row row;
  row.emplace_back(c, l[0] / sum);
  for (int i = 1; i <= n; ++i) row.emplace_back(info.ring[i - 1], l[i] / sum);
  return row;
}

/// The two limit tangents' masks of a local subdivision matrix S (m square, row-major: new
/// point r from old j; S 1 = 1), as combinations of its m points: the limit's tangent plane
/// is spanned by l P for the left eigenvectors l of S's subdominant pair, which lie in the
/// invariant subspace sum(l) = 0. Subspace iteration there on two vectors started at
/// `start` (masks near the answer), orthonormalized every step, until the span stops moving
/// (1e-15); the result is `start` projected onto the span, so that the normal keeps its
/// orientation. Each step applies S^8 (three squarings first; the subdominant eigenvalues,
/// above 0.3, keep S^8's far above the round-off of the dominant part that the projection
/// removes): convergence goes like (lambda_4 / lambda_3)^(8 k), which is slow at high valences
/// (about 0.995 per step of S at 32); it stops at 1e-15, or at the round-off floor (no
/// progress in 50 steps), at most 12,500 steps. O(m^3 + m^2 steps).
std::array<std::vector<double>, 2> subdominantTangents(const std::vector<double>& S, int m,
                                                       const std::array<std::vector<double>, 2>& start) {
  using Vector = std::vector<double>;
  auto dot = [&](const Vector& a, const Vector& b) {
    double sum = 0.0;
    for (int j = 0; j < m; ++j) sum += a[j] * b[j];
    return sum;
  };
  auto axpy = [&](Vector& y, double a, const Vector& x) {
    for (int j = 0; j < m; ++j) y[j] += a * x[j];
  };
  auto zeroSum = [&](Vector& v) {  // orthogonal projection onto sum(l) = 0
    double sum = 0.0;
    for (double x : v) sum += x;
    for (double& x : v) x -= sum / m;
  };
  auto orthonormalize = [&](Vector& a, Vector& b) {  // Gram-Schmidt
    const double na = std::sqrt(dot(a, a));
    for (double& x : a) x /= na;
    axpy(b, -dot(a, b), a);
    const double nb = std::sqrt(dot(b, b));
    for (double& x : b) x /= nb;
  };
  std::vector<double> T = S, square(S.size());
  for (int squaring = 0; squaring < 3; ++squaring) {
    std::fill(square.begin(), square.end(), 0.0);
    for (int r = 0; r < m; ++r)
      for (int i = 0; i < m; ++i) {
        const double a = T[static_cast<std::size_t>(r * m + i)];
        if (a == 0.0) continue;
        for (int j = 0; j < m; ++j) square[static_cast<std::size_t>(r * m + j)] += a * T[static_cast<std::size_t>(i * m + j)];
      }
    T.swap(square);
  }
  Vector q0 = start[0], q1 = start[1];
  zeroSum(q0), zeroSum(q1);
  orthonormalize(q0, q1);
  Vector n0(static_cast<std::size_t>(m)), n1(static_cast<std::size_t>(m));
  double best = kInfinity;
  int sinceBest = 0;
  for (int iteration = 0; iteration < 12500; ++iteration) {
    std::fill(n0.begin(), n0.end(), 0.0), std::fill(n1.begin(), n1.end(), 0.0);
    for (int r = 0; r < m; ++r)
      for (int j = 0; j < m; ++j) {
        n0[j] += q0[r] * T[static_cast<std::size_t>(r * m + j)];
        n1[j] += q1[r] * T[static_cast<std::size_t>(r * m + j)];
      }
    zeroSum(n0), zeroSum(n1);  // (exact in exact arithmetic; keeps round-off out of it)
    orthonormalize(n0, n1);
    // The span moved by the part of the new basis outside the old one.
    double moved = 0.0;
    for (const Vector* v : {&n0, &n1}) {
      Vector rest = *v;
      axpy(rest, -dot(q0, *v), q0);
      axpy(rest, -dot(q1, *v), q1);
      moved = std::max(moved, std::sqrt(dot(rest, rest)));
    }
    q0.swap(n0), q1.swap(n1);
    // Converged, or at the round-off floor (S^8's, about 1e-14): no progress in 50 steps.
    if (moved < 1e-15) break;
    if (moved < best) {
      best = moved, sinceBest = 0;
    } else if (++sinceBest > 50) {
      break;
    }
  }
  std::array<Vector, 2> t;
  for (int w = 0; w < 2; ++w) {
    t[w].assign(static_cast<std::size_t>(m), 0.0);
    axpy(t[w], dot(q0, start[w]), q0);
    axpy(t[w], dot(q1, start[w]), q1);
  }
  return t;
}

/// subdominantTangents' result for a local structure `key` (its size, a place in it, a kind),
/// made by `make` the first time: one per structure and process, as a pole's valence-32
/// dart, in every face and level around it, had taken 45 ms of a build. Thread-safe.
template <class Make>
std::array<std::vector<double>, 2> memoizedTangents(const std::array<int, 3>& key, Make&& make) {
  static std::mutex mutex;
  static std::map<std::array<int, 3>, std::array<std::vector<double>, 2>> known;
  {
    const std::lock_guard<std::mutex> lock(mutex);
    const auto found = known.find(key);
    if (found != known.end()) return found->second;
  }
  std::array<std::vector<double>, 2> made = make();
  const std::lock_guard<std::mutex> lock(mutex);
  return known.emplace(key, std::move(made)).first->second;
}

/// True limit tangents of a dart (dartRingMatrix's S, over the vertex and its ring): from
/// the smooth tangent masks, OpenSubdiv's at a dart (subdominantTangents).
std::array<Row, 2> dartTangentRows(int c, const CornerInfo& info) {
  const int n = static_cast<int>(info.ring.size());
  const int m = n + 1;
  std::array<std::vector<double>, 2> smooth{std::vector<double>(static_cast<std::size_t>(m), 0.0),
                                            std::vector<double>(static_cast<std::size_t>(m), 0.0)};
  for (int k = 0; k < n; ++k)
    for (int w = 0; w < 2; ++w) smooth[w][static_cast<std::size_t>(1 + k)] = loop::interiorTangentWeight(n, k, w);
  // The weights depend on the valence and the sharp edge's place only, and a rotation of the
  // ring rotates them (the smooth masks span the same plane, with the same orientation, from
  // any start), so they are made once per valence with the sharp edge first and rotated
  // (configurations share them: a pole's dart occurs in every face and level around it).
  const int sharpAt = static_cast<int>(std::find(info.sharp.begin(), info.sharp.end(), true) - info.sharp.begin());
  const std::array<std::vector<double>, 2> first = memoizedTangents({n, 0, 0}, [&] {
    CornerInfo rotated;
    rotated.sharp.assign(static_cast<std::size_t>(n), false);
    rotated.sharp[0] = true;
    rotated.ring = info.ring;
    return subdominantTangents(dartRingMatrix(rotated), m, smooth);
  });
  std::array<std::vector<double>, 2> l = first;
  for (int w = 0; w < 2; ++w)
    for (int k = 0; k < n; ++k) l[w][static_cast<std::size_t>(1 + k)] = first[w][static_cast<std::size_t>(1 + (k - sharpAt + n) % n)];
  std::array<Row, 2> t;
  for (int w = 0; w < 2; ++w) {
    t[w].emplace_back(c, l[w][0]);
    for (int i = 1; i <= n; ++i) t[w].emplace_back(info.ring[i - 1], l[w][static_cast<std::size_t>(i)]);
  }
  return t;
}

/// True limit tangents at an infinitely sharp crease vertex c over one side, `side` its
/// ring from one crease end to the other counter-clockwise (at least three interior edges).
/// OpenSubdiv's crease tangent masks (assignCreaseLimitTangentMasks: sin(i pi / (k + 1))
/// weights over the k interior edges) are not the limit's of the crease rules it subdivides
/// with (3/4, 1/8, 1/8): measured 1.4 and 4.3 degrees off Bfr's one-sided normals on demo and
/// valence_7 with creases, and different from the input's ring and from level 1, which a
/// limit's normal cannot be. The side is closed under the crease rules (vertex
/// (3/4, 1/8, 1/8), crease edges (1/2, 1/2), interior edges (3/8, 3/8, 1/8, 1/8) with the
/// side's neighbours), so its one-sided matrix's subdominant left eigenvectors span the
/// tangent plane (subdominantTangents, started at the masks): within 1e-9 of Bfr's normals.
std::array<Row, 2> creaseSideTangentRows(int c, const std::vector<int>& side) {
  const int k = static_cast<int>(side.size());
  const int m = k + 1;  // local 0: c, 1 + i: side[i]
  std::vector<double> S(static_cast<std::size_t>(m * m), 0.0);
  S[0] = 0.75, S[1] = 0.125, S[static_cast<std::size_t>(k)] = 0.125;
  for (int i = 1; i <= k; ++i) {
    double* row = &S[static_cast<std::size_t>(i * m)];
    row[0] += i == 1 || i == k ? 0.5 : 0.375;
    row[i] += i == 1 || i == k ? 0.5 : 0.375;
    if (i != 1 && i != k) row[i - 1] += 0.125, row[i + 1] += 0.125;
  }
  std::array<std::vector<double>, 2> start{std::vector<double>(static_cast<std::size_t>(m), 0.0),
                                           std::vector<double>(static_cast<std::size_t>(m), 0.0)};
  start[0][1] = 1.5, start[0][static_cast<std::size_t>(k)] = -1.5;
  const int interiorEdges = k - 2;
  const double theta = std::numbers::pi / (interiorEdges + 1);
  start[1][1] = start[1][static_cast<std::size_t>(k)] = -3.0 * std::sin(theta);
  for (int i = 1; i <= interiorEdges; ++i) start[1][static_cast<std::size_t>(1 + i)] = -6.0 * (std::cos(theta) - 1.0) * std::sin(i * theta);
  const std::array<std::vector<double>, 2> l = memoizedTangents({k, 0, 1}, [&] { return subdominantTangents(S, m, start); });
  std::array<Row, 2> t;
  for (int w = 0; w < 2; ++w) {
    t[w].emplace_back(c, l[w][0]);
    for (int i = 0; i < k; ++i) t[w].emplace_back(side[static_cast<std::size_t>(i)], l[w][static_cast<std::size_t>(1 + i)]);
  }
  return t;
}

Row limitRow(int c, const CornerInfo& info) {
  const int n = static_cast<int>(info.ring.size());
  Row row;
  switch (info.rule) {
    case loop::VertexRule::Dart: return dartLimitRow(c, info);
    case loop::VertexRule::Smooth: {
      const loop::VertexMask m = loop::interiorLimitMask(n);
      row.emplace_back(c, m.center);
      for (int w : info.ring) row.emplace_back(w, m.ring);
      break;
    }
    case loop::VertexRule::Crease: {
      constexpr loop::CreaseVertexMask m = loop::creaseLimitMask();
      row.emplace_back(c, m.center);
      row.emplace_back(info.ring[info.firstEnd], m.creaseEnd);
      row.emplace_back(info.ring[info.lastEnd], m.creaseEnd);
      break;
    }
    case loop::VertexRule::Corner: row.emplace_back(c, 1.0); break;
  }
  return row;
}

/// OpenSubdiv's limit tangent masks (Sdc::Scheme<LOOP> assign*LimitTangentMasks), as in
/// subdiv/uniform.cpp: smooth/dart over the whole ring (at a dart, like OpenSubdiv's, an
/// approximation: shading only); crease over the sector from the first to the last crease
/// end counter-clockwise (one-sided at an interior crease); corner from ring edges 0 and 1.
/// The position in corner c's fan of the patch's own face (the fan's start face: first for
/// a closed fan, anywhere in an open one).
int ownFacePosition(const CornerInfo& info, int startFace) {
  if (info.fan.closed) return 0;
  const auto at = std::find(info.fan.faceIndex.begin(), info.fan.faceIndex.end(), startFace);
  return at == info.fan.faceIndex.end() ? 0 : static_cast<int>(at - info.fan.faceIndex.begin());
}

/// The two limit tangents at corner c (Loop's tangent masks, as OpenSubdiv's Far limit
/// stencils; the true limit's where those are not: at a dart, dartTangentRows, and on a
/// crease side of three or more interior edges, creaseSideTangentRows). At a crease
/// OpenSubdiv takes the side between the two crease ends in ring order,
/// and at a corner the face of ring edges 0 and 1; with `ownFace` >= 0 the rows are of the
/// side the fan's face `ownFace` lies in instead (the same masks over that side's ring, the
/// patch's own normal where the surface has one per side: sectorTangent), and at a corner of
/// that face's two edges.
std::array<Row, 2> tangentRows(int c, const CornerInfo& info, int ownFace = -1) {
  const int n = static_cast<int>(info.ring.size());
  std::array<Row, 2> t;
  if (info.rule == loop::VertexRule::Dart) return dartTangentRows(c, info);
  if (info.rule == loop::VertexRule::Smooth) {
    for (int k = 0; k < n; ++k) {
      t[0].emplace_back(info.ring[k], loop::interiorTangentWeight(n, k, 0));
      t[1].emplace_back(info.ring[k], loop::interiorTangentWeight(n, k, 1));
    }
  } else if (info.rule == loop::VertexRule::Crease) {
    // The side's ring, counter-clockwise from one crease end to the other: faces first ..
    // last - 1 (OpenSubdiv's), or, where the own face is not among them (a closed fan), the
    // other side, faces last .. first + n - 1.
    std::vector<int> side;
    const bool other = ownFace >= 0 && info.fan.closed && !(ownFace >= info.firstEnd && ownFace < info.lastEnd);
    const int from = other ? info.lastEnd : info.firstEnd;
    const int to = other ? info.firstEnd + n : info.lastEnd;
    for (int k = from; k <= to; ++k) side.push_back(info.ring[k % n]);
    const int e0 = side.front(), e1 = side.back();
    t[0] = {{e0, 1.5}, {e1, -1.5}};
    const int interiorEdges = static_cast<int>(side.size()) - 2;
    if (interiorEdges >= 3) return creaseSideTangentRows(c, side);
    if (interiorEdges == 0) {
      t[1] = {{c, -6.0}, {e0, 3.0}, {e1, 3.0}};
    } else if (interiorEdges == 1) {
      t[1] = {{c, -3.0}, {side[1], 3.0}};
    } else {
      constexpr double kRoot3 = 1.73205080756887729352, kRoot3by2 = kRoot3 * 0.5;
      t[1] = {{c, -kRoot3}, {e0, -kRoot3by2}, {e1, -kRoot3by2}, {side[1], kRoot3}, {side[2], kRoot3}};
    }
  } else {
    const int face = ownFace >= 0 ? ownFace : 0;
    t[0] = {{c, -3.0}, {info.ring[face], 3.0}};
    const int next = info.fan.closed ? (face + 1) % n : std::min(face + 1, n - 1);
    t[1] = {{c, -3.0}, {info.ring[next], 3.0}};
  }
  return t;
}

/// The limit surface has more than one normal at corner c (a renderer's split normal): an
/// interior crease (two sides) or a corner (each face its own, the corner rows' normal).
bool hasSeveralNormals(const CornerInfo& info) {
  if (info.rule == loop::VertexRule::Crease) return info.fan.closed;
  return info.rule == loop::VertexRule::Corner && info.fan.faces.size() > 1;
}

/// Edge point of edge (a, b) (Sdc ComputeEdgeVertexMask, uniform crease method, as
/// subdiv/uniform.cpp): sharp with a sharp child -> (1/2, 1/2); smooth -> (3/8, 3/8, 1/8,
/// 1/8); semi-sharp of sharpness s <= 1 (its child smooth) -> the blend with weight s.
Row edgePointRow(const LocalPatch& p, int a, int b) {
  const std::vector<int> f = edgeFaces(p.faces, a, b);
  LOOPBOUND_CHECK(f.size() == 1 || f.size() == 2);
  const float s = f.size() == 1 ? loop::kInfiniteSharpness : edgeSharpnessOf(p, a, b);
  if (loop::isSharp(s) && loop::isSharp(loop::decrementSharpness(s))) {
    constexpr loop::EdgeMask m = loop::creaseEdgeMask();
    return {{a, m.endpoint}, {b, m.endpoint}};
  }
  constexpr loop::EdgeMask m = loop::interiorEdgeMask();
  const double parentWeight = loop::isSharp(s) ? static_cast<double>(s) : 0.0;
  const double endpoint = parentWeight * 0.5 + (1.0 - parentWeight) * m.endpoint;
  const double opposite = (1.0 - parentWeight) * m.opposite;
  Row row{{a, endpoint}, {b, endpoint}};
  for (int i : f) {
    const Face& g = p.faces[i];
    for (int v : g)
      if (v != a && v != b) row.emplace_back(v, opposite);
  }
  return row;
}

std::string keyOf(const LocalPatch& p) {
  std::vector<int> words;
  words.push_back(p.numVertices);
  words.push_back(static_cast<int>(p.faces.size()));
  for (const Face& f : p.faces) words.insert(words.end(), f.begin(), f.end());
  words.push_back(static_cast<int>(p.sharpEdges.size()));
  auto bits = [](float x) {
    int b = 0;
    std::memcpy(&b, &x, sizeof b);
    return b;
  };
  for (const SharpEdge& e : p.sharpEdges) words.insert(words.end(), {e.ends[0], e.ends[1], bits(e.sharpness)});
  for (float t : p.cornerSharpness) words.push_back(bits(t));
  std::string key(words.size() * sizeof(int), '\0');
  std::memcpy(key.data(), words.data(), key.size());
  return key;
}

}  // namespace

void SparseRows::addRow(const std::vector<std::pair<int, double>>& row) {
  // Merge repeated indices (a vertex can be reached twice, e.g. as opposite of two faces).
  std::map<int, double> merged;
  for (const auto& [i, w] : row) merged[i] += w;
  for (const auto& [i, w] : merged) {
    if (w == 0.0) continue;
    index.push_back(i);
    weight.push_back(w);
  }
  start.push_back(static_cast<int>(index.size()));
}

LocalPatch canonicalize(const LocalPatch& patch, std::vector<int>& order) {
  const int start = patchFaceIndex(patch.faces);
  LOOPBOUND_CHECK(start >= 0);
  std::vector<int> newIndex(static_cast<std::size_t>(patch.numVertices), -1);
  order.clear();
  auto see = [&](int v) {
    if (newIndex[v] < 0) {
      newIndex[v] = static_cast<int>(order.size());
      order.push_back(v);
    }
  };
  see(0), see(1), see(2);
  for (int c = 0; c < 3; ++c) {
    // The fan from the patch face counter-clockwise, then (open fans) clockwise from it.
    const Fan fan = fanOf(patch.faces, c, start);
    int at = 0;
    while (fan.faceIndex[at] != start) ++at;
    const int m = static_cast<int>(fan.faces.size());
    for (int i = at; i < m; ++i) see(fan.faces[i][1]), see(fan.faces[i][2]);
    if (fan.closed) {
      for (int i = 0; i < at; ++i) see(fan.faces[i][1]), see(fan.faces[i][2]);
    } else {
      for (int i = at - 1; i >= 0; --i) see(fan.faces[i][2]), see(fan.faces[i][1]);
    }
  }
  LOOPBOUND_CHECK(static_cast<int>(order.size()) == patch.numVertices);
  LocalPatch out;
  out.numVertices = patch.numVertices;
  out.cornerSharpness = patch.cornerSharpness;
  for (const Face& f : patch.faces) {
    Face g{newIndex[f[0]], newIndex[f[1]], newIndex[f[2]]};
    const int lowest = static_cast<int>(std::min_element(g.begin(), g.end()) - g.begin());
    out.faces.push_back({g[lowest], g[(lowest + 1) % 3], g[(lowest + 2) % 3]});
  }
  std::sort(out.faces.begin(), out.faces.end());
  for (const SharpEdge& e : patch.sharpEdges) {
    const int a = newIndex[e.ends[0]], b = newIndex[e.ends[1]];
    if (a > 2 && b > 2) continue;  // only edges at a corner enter the patch
    out.sharpEdges.push_back({{std::min(a, b), std::max(a, b)}, e.sharpness});
  }
  std::sort(out.sharpEdges.begin(), out.sharpEdges.end());
  return out;
}

namespace {
constexpr float kInfinityF() { return std::numeric_limits<float>::infinity(); }
std::uint64_t edgeKey(Index a, Index b) {
  return (std::uint64_t{std::min(a, b)} << 32) | std::uint64_t{std::max(a, b)};
}
}  // namespace

FeatureTopology::FeatureTopology(const TriangleMesh& mesh, const MeshTopology& topology) : topology_(topology) {
  const Index numVertices = topology.numVertices(), numFaces = topology.numFaces();
  for (const EdgeSharpness& e : mesh.tags.creases)
    if (loop::isSharp(e.sharpness)) sharpEdges_.emplace_back(edgeKey(e.v0, e.v1), e.sharpness);
  std::sort(sharpEdges_.begin(), sharpEdges_.end());
  const bool edgeAndCorner = mesh.tags.interpolateBoundary == 1;
  vertexSharpness_.assign(numVertices, 0.0f);
  featureVertex_.assign(numVertices, 0);
  for (const VertexSharpness& c : mesh.tags.corners)
    if (loop::isSharp(c.sharpness) && c.vertex < numVertices) vertexSharpness_[c.vertex] = c.sharpness;
  for (Index v = 0; v < numVertices; ++v) {
    // EDGE_AND_CORNER: a boundary vertex of one face (two edges) is an infinitely sharp corner.
    if (edgeAndCorner && topology.isBoundaryVertex(v) && topology.valence(v) == 2)
      vertexSharpness_[v] = loop::kInfiniteSharpness;
    bool feature = topology.isBoundaryVertex(v) || loop::isSharp(vertexSharpness_[v]);
    for (Index w : topology.ring(v)) feature = feature || loop::isSharp(edgeSharpness(v, w));
    featureVertex_[v] = feature ? 1 : 0;
  }
  faceStart_.assign(numVertices + 1, 0);
  faceList_.resize(3 * static_cast<std::size_t>(numFaces));
  for (Index f = 0; f < numFaces; ++f)
    for (Index v : topology.triangle(f)) ++faceStart_[v + 1];
  for (Index v = 0; v < numVertices; ++v) faceStart_[v + 1] += faceStart_[v];
  std::vector<Index> fill(faceStart_.begin(), faceStart_.end() - 1);
  for (Index f = 0; f < numFaces; ++f)
    for (Index v : topology.triangle(f)) faceList_[fill[v]++] = f;
}

float FeatureTopology::edgeSharpness(Index a, Index b) const {
  const std::uint64_t key = edgeKey(a, b);
  const auto it = std::lower_bound(sharpEdges_.begin(), sharpEdges_.end(), std::make_pair(key, -kInfinityF()));
  return it != sharpEdges_.end() && it->first == key ? it->second : 0.0f;
}

bool FeatureTopology::isFeatureFace(Index f) const {
  const Triangle& t = topology_.triangle(f);
  return featureVertex_[t[0]] || featureVertex_[t[1]] || featureVertex_[t[2]];
}

LocalPatch FeatureTopology::localPatch(Index f, std::vector<Index>& localToGlobal) const {
  const Triangle& tri = topology_.triangle(f);
  LocalPatch local;
  localToGlobal.assign(tri.begin(), tri.end());
  auto localOf = [&](Index v) {
    for (std::size_t i = 0; i < localToGlobal.size(); ++i)
      if (localToGlobal[i] == v) return static_cast<int>(i);
    localToGlobal.push_back(v);
    return static_cast<int>(localToGlobal.size() - 1);
  };
  std::vector<Index> faces;
  for (int c = 0; c < 3; ++c)
    for (Index i = faceStart_[tri[c]]; i < faceStart_[tri[c] + 1]; ++i) faces.push_back(faceList_[i]);
  std::sort(faces.begin(), faces.end());
  faces.erase(std::unique(faces.begin(), faces.end()), faces.end());
  for (Index g : faces) {
    const Triangle& t = topology_.triangle(g);
    const std::array<int, 3> lt{localOf(t[0]), localOf(t[1]), localOf(t[2])};
    local.faces.push_back(lt);
    for (int e = 0; e < 3; ++e) {
      const int a = lt[e], b = lt[(e + 1) % 3];
      if (a > 2 && b > 2) continue;
      const float s = edgeSharpness(t[e], t[(e + 1) % 3]);
      if (loop::isSharp(s)) local.sharpEdges.push_back({{std::min(a, b), std::max(a, b)}, s});
    }
  }
  std::sort(local.sharpEdges.begin(), local.sharpEdges.end());
  local.sharpEdges.erase(std::unique(local.sharpEdges.begin(), local.sharpEdges.end(),
                                     [](const SharpEdge& x, const SharpEdge& y) { return x.ends == y.ends; }),
                         local.sharpEdges.end());
  local.numVertices = static_cast<int>(localToGlobal.size());
  for (int c = 0; c < 3; ++c) local.cornerSharpness[c] = vertexSharpness_[tri[c]];
  return local;
}

namespace {

/// Weights over a child's net of its corner p: the limit (which = 0) or tangent which - 1
/// (of its own side with `sector`: FeatureConfig::sectorTangent).
std::vector<double> childCornerWeights(const FeatureConfigs& configs, const FeatureChild& child, int p, int which,
                                       bool sector = false) {
  if (isFeatureCode(child.code)) {
    const FeatureConfig& cc = configs.config(child.code);
    std::vector<double> w(static_cast<std::size_t>(cc.numPoints), 0.0);
    const SparseRows& rows = which == 0 ? cc.cornerLimit : sector ? cc.sectorTangent : cc.cornerTangent;
    const int r = which == 0 ? p : 2 * p + (which - 1);
    for (int i = rows.start[r]; i < rows.start[r + 1]; ++i) w[rows.index[i]] += rows.weight[i];
    return w;
  }
  const bounds::PatchStencils& st = bounds::PatchStencils::forValence(child.code);
  const int m = st.numControlPoints();
  const int j = (p - child.rotation + 3) % 3;  // canonical corner
  std::vector<double> w(static_cast<std::size_t>(m), 0.0);
  if (which == 0) {
    std::vector<Vec3d> unit(static_cast<std::size_t>(m));
    for (int i0 = 0; i0 < m; i0 += 3) {
      std::fill(unit.begin(), unit.end(), Vec3d(0.0));
      for (int c = 0; c < 3 && i0 + c < m; ++c) unit[static_cast<std::size_t>(i0 + c)][c] = 1.0;
      const Vec3d x = st.cornerLimit(j, unit.data());
      for (int c = 0; c < 3 && i0 + c < m; ++c) w[static_cast<std::size_t>(i0 + c)] = x[c];
    }
    return w;
  }
  const std::span<const int> ring = st.cornerRing(j);
  const int n = static_cast<int>(ring.size());
  for (int k = 0; k < n; ++k) w[ring[k]] += loop::interiorTangentWeight(n, k, which - 1);
  return w;
}

/// `weights` (over a child's net) composed with the child's stencil: a row over the parent.
Row compose(const std::vector<double>& weights, const SparseRows& childNet) {
  Row row;
  for (int r = 0; r < childNet.rows(); ++r) {
    if (weights[r] == 0.0) continue;
    for (int i = childNet.start[r]; i < childNet.start[r + 1]; ++i)
      row.emplace_back(childNet.index[i], weights[r] * childNet.weight[i]);
  }
  return row;
}

}  // namespace

Expected<int> FeatureConfigs::add(const LocalPatch& patch, std::vector<int>& order) {
  const LocalPatch canonical = canonicalize(patch, order);
  const std::size_t before = configs_.size();
  const int index = findOrCreate(canonical);
  // Close the set: expand every new configuration (breadth first), then derive the
  // midpoint limits, which need the children's corner limits.
  for (std::size_t i = before; i < configs_.size() && !overflow_; ++i) expand(static_cast<int>(i));
  if (overflow_) {
    return InputError{"", "", "more than " + std::to_string(kMaxConfigurations) +
                                  " boundary/crease patch configurations"};
  }
  for (std::size_t ci = before; ci < configs_.size(); ++ci) composeLimits(static_cast<int>(ci));
  for (std::size_t ci = before; ci < configs_.size(); ++ci) {
    FeatureConfig& cfg = configs_[ci];
    // The midpoint of side s is corner (s + 1) % 3 of triangle child s.
    for (int side = 0; side < 3; ++side)
      cfg.midpointLimit.addRow(compose(childCornerWeights(*this, cfg.child[side], (side + 1) % 3, 0), cfg.child[side].net));
  }
  return index + kFeatureCode;
}

void FeatureConfigs::composeLimits(int index) {
  FeatureConfig& cfg = configs_[index];
  if (!cfg.semiSharp || cfg.cornerLimit.rows() == 3) return;
  // Corner p of a patch is corner p of its triangle child p: its limit (and tangents) are
  // the child's, through the child's stencil. The children are decayed further, so this
  // recursion ends after the semi-sharp levels.
  for (int p = 0; p < 3; ++p)
    if (isFeatureCode(cfg.child[p].code)) composeLimits(cfg.child[p].code - kFeatureCode);
  for (int p = 0; p < 3; ++p)
    cfg.cornerLimit.addRow(compose(childCornerWeights(*this, cfg.child[p], p, 0), cfg.child[p].net));
  for (int p = 0; p < 3; ++p)
    for (int which = 1; which <= 2; ++which)
      cfg.cornerTangent.addRow(compose(childCornerWeights(*this, cfg.child[p], p, which), cfg.child[p].net));
  for (int p = 0; p < 3; ++p) {
    const FeatureChild& child = cfg.child[p];
    for (int which = 1; which <= 2; ++which)
      cfg.sectorTangent.addRow(compose(childCornerWeights(*this, child, p, which, /*sector=*/true), child.net));
    cfg.severalNormals[p] = isFeatureCode(child.code) && config(child.code).severalNormals[p];
  }
}

int FeatureConfigs::findOrCreate(const LocalPatch& canonical) {
  std::string key = keyOf(canonical);
  const auto it = byKey_.find(key);
  if (it != byKey_.end()) return it->second;
  if (configs_.size() >= kMaxConfigurations) {
    overflow_ = true;
    return 0;
  }
  const int index = static_cast<int>(configs_.size());
  byKey_.emplace(std::move(key), index);
  configs_.emplace_back();
  configs_.back().numPoints = canonical.numVertices;
  patches_.push_back(canonical);
  maxPoints_ = std::max(maxPoints_, canonical.numVertices);
  return index;
}

void FeatureConfigs::expand(int index) {
  const LocalPatch p = patches_[index];  // copy: patches_ may grow below
  const int start = patchFaceIndex(p.faces);
  std::array<CornerInfo, 3> corner;
  for (int c = 0; c < 3; ++c) corner[c] = cornerInfo(p, c, start);

  FeatureConfig cfg;
  cfg.numPoints = p.numVertices;
  cfg.semiSharp = isSemiSharpCorner(corner[0]) || isSemiSharpCorner(corner[1]) || isSemiSharpCorner(corner[2]);
  if (!cfg.semiSharp) {  // semi-sharp: composed through the children later (composeLimits)
    for (int c = 0; c < 3; ++c) cfg.cornerLimit.addRow(limitRow(c, corner[c]));
    for (int c = 0; c < 3; ++c) {
      const std::array<Row, 2> t = tangentRows(c, corner[c]);
      cfg.cornerTangent.addRow(t[0]);
      cfg.cornerTangent.addRow(t[1]);
    }
    for (int c = 0; c < 3; ++c) {
      cfg.severalNormals[c] = hasSeveralNormals(corner[c]);
      const std::array<Row, 2> t = tangentRows(c, corner[c], ownFacePosition(corner[c], start));
      cfg.sectorTangent.addRow(t[0]);
      cfg.sectorTangent.addRow(t[1]);
    }
  }

  // ---- One symbolic step: vertex points of the corners, edge points of corner edges.
  std::vector<Row> rows;                   // child-level vertex -> weights over p
  std::array<int, 3> vertexPoint{};        // child-level index of corner c's vertex point
  std::map<std::array<int, 2>, int> edgePoint;
  for (int c = 0; c < 3; ++c) {
    vertexPoint[c] = static_cast<int>(rows.size());
    rows.push_back(vertexPointRow(c, corner[c]));
  }
  auto midpoint = [&](int a, int b) {
    const std::array<int, 2> e{std::min(a, b), std::max(a, b)};
    if (e[0] > 2) return -1;  // neither end is a corner: not needed, not computable
    const auto it = edgePoint.find(e);
    if (it != edgePoint.end()) return it->second;
    const int id = static_cast<int>(rows.size());
    rows.push_back(edgePointRow(p, e[0], e[1]));
    edgePoint.emplace(e, id);
    return id;
  };
  auto vertexOf = [&](int v) { return v <= 2 ? vertexPoint[v] : -1; };
  std::vector<Face> subfaces;
  for (const Face& f : p.faces) {
    const int x = vertexOf(f[0]), y = vertexOf(f[1]), z = vertexOf(f[2]);
    const int mxy = midpoint(f[0], f[1]), myz = midpoint(f[1], f[2]), mzx = midpoint(f[2], f[0]);
    for (const Face& g : {Face{x, mxy, mzx}, Face{mxy, y, myz}, Face{mzx, myz, z}, Face{myz, mzx, mxy}})
      if (g[0] >= 0 && g[1] >= 0 && g[2] >= 0) subfaces.push_back(g);
  }
  std::vector<SharpEdge> childSharp;  // in child-level indices; uniform decay of both halves
  for (const SharpEdge& e : p.sharpEdges) {
    const int m = midpoint(e.ends[0], e.ends[1]);
    LOOPBOUND_CHECK(m >= 0);
    const float decayed = loop::decrementSharpness(e.sharpness);
    if (!loop::isSharp(decayed)) continue;
    for (int end : e.ends)
      if (end <= 2) childSharp.push_back({{std::min(vertexPoint[end], m), std::max(vertexPoint[end], m)}, decayed});
  }
  // Boundary edges of the parent are sharp by having one face; their children too.

  const int m01 = midpoint(0, 1), m12 = midpoint(1, 2), m20 = midpoint(2, 0);
  const std::array<Face, 4> childCorners{Face{vertexPoint[0], m01, m20}, Face{m01, vertexPoint[1], m12},
                                         Face{m20, m12, vertexPoint[2]}, Face{m12, m20, m01}};
  for (int k = 0; k < 4; ++k) {
    const Face& cc = childCorners[k];
    // The child's local patch: every subface at one of its corners, renumbered with the
    // corners first.
    LocalPatch child;
    std::map<int, int> local;
    std::vector<int> source;  // child-local -> child-level vertex
    for (int v : cc) {
      local.emplace(v, static_cast<int>(source.size()));
      source.push_back(v);
    }
    for (const Face& g : subfaces) {
      if (!hasVertex(g, cc[0]) && !hasVertex(g, cc[1]) && !hasVertex(g, cc[2])) continue;
      Face h{};
      for (int i = 0; i < 3; ++i) {
        const auto [it, inserted] = local.emplace(g[i], static_cast<int>(source.size()));
        if (inserted) source.push_back(g[i]);
        h[i] = it->second;
      }
      child.faces.push_back(h);
    }
    child.numVertices = static_cast<int>(source.size());
    for (const SharpEdge& e : childSharp) {
      const auto a = local.find(e.ends[0]), b = local.find(e.ends[1]);
      if (a == local.end() || b == local.end()) continue;
      child.sharpEdges.push_back({{std::min(a->second, b->second), std::max(a->second, b->second)}, e.sharpness});
    }
    std::sort(child.sharpEdges.begin(), child.sharpEdges.end());
    for (int i = 0; i < 3; ++i)
      for (int c = 0; c < 3; ++c)
        if (cc[i] == vertexPoint[c]) child.cornerSharpness[i] = loop::decrementSharpness(p.cornerSharpness[c]);

    // Smooth child: every corner interior, no sharp edge at a corner, no tag, at most one
    // extraordinary corner within the tables' range -> canonical net of bounds/patch.h.
    FeatureChild& out = cfg.child[k];
    const int childStart = patchFaceIndex(child.faces);
    LOOPBOUND_CHECK(childStart >= 0);
    std::array<CornerInfo, 3> ci;
    bool smooth = child.sharpEdges.empty();
    int extraordinary = 0, rotation = 0;
    for (int c = 0; c < 3; ++c) {
      ci[c] = cornerInfo(child, c, childStart);
      smooth = smooth && ci[c].fan.closed && !loop::isSharp(child.cornerSharpness[c]);
      const int n = static_cast<int>(ci[c].ring.size());
      if (n != bounds::kRegularValence) {
        ++extraordinary;
        rotation = c;
        smooth = smooth && n >= bounds::kMinValence && n <= bounds::kMaxValence;
      }
    }
    smooth = smooth && extraordinary <= 1;
    std::vector<int> netOrder;  // canonical net point -> child-local vertex
    if (smooth) {
      const int v0 = rotation, v1 = (rotation + 1) % 3, v2 = (rotation + 2) % 3;
      const int n = static_cast<int>(ci[v0].ring.size());
      auto ringFrom = [&](int c, int first) {
        std::vector<int> r = ci[c].ring;
        const auto at = std::find(r.begin(), r.end(), first);
        LOOPBOUND_CHECK(at != r.end());
        std::rotate(r.begin(), at, r.end());
        return r;
      };
      const std::vector<int> ring0 = ringFrom(v0, v1), ring1 = ringFrom(v1, v0), ring2 = ringFrom(v2, v0);
      LOOPBOUND_CHECK(ring0[1] == v2 && ring2[1] == v1);
      netOrder.assign(static_cast<std::size_t>(n + 6), -1);
      netOrder[0] = v0, netOrder[1] = v1, netOrder[2] = v2;
      netOrder[3] = ring1[2], netOrder[4] = ring1[3], netOrder[5] = ring1[4];
      netOrder[6] = ring2[3], netOrder[7] = ring2[4];
      for (int j = 0; j < n - 2; ++j) netOrder[8 + j] = ring0[2 + j];
      LOOPBOUND_CHECK(ring1[1] == netOrder[n + 5] && ring2[2] == netOrder[5] && ring2[5] == netOrder[8]);
      out.code = n;
      out.rotation = rotation;
      if (std::find(smoothValences_.begin(), smoothValences_.end(), n) == smoothValences_.end())
        smoothValences_.push_back(n);
    } else {
      const LocalPatch canonical = canonicalize(child, netOrder);
      out.code = kFeatureCode + findOrCreate(canonical);
      out.rotation = 0;
    }
    for (int v : netOrder) out.net.addRow(rows[source[v]]);
  }

  // ---- Lattice: unfold the net from the patch triangle by reflections, then check that
  // every rule in play reproduces it (see the header).
  std::vector<Vec2d> lambda(static_cast<std::size_t>(p.numVertices), Vec2d(0.0));
  std::vector<bool> placed(static_cast<std::size_t>(p.numVertices), false);
  lambda[0] = Vec2d(0.0, 0.0), lambda[1] = Vec2d(1.0, 0.0), lambda[2] = Vec2d(0.0, 1.0);
  placed[0] = placed[1] = placed[2] = true;
  bool consistent = true;
  std::vector<bool> done(p.faces.size(), false);
  std::deque<int> queue{start};
  done[start] = true;
  while (!queue.empty() && consistent) {
    const Face f = p.faces[queue.front()];
    queue.pop_front();
    for (int e = 0; e < 3 && consistent; ++e) {
      const int a = f[e], b = f[(e + 1) % 3], c = f[(e + 2) % 3];
      for (int g : edgeFaces(p.faces, a, b)) {
        if (done[g]) continue;
        int d = -1;
        for (int v : p.faces[g])
          if (v != a && v != b) d = v;
        const Vec2d at = lambda[a] + lambda[b] - lambda[c];
        if (placed[d]) {
          consistent = glm::length(lambda[d] - at) < 1e-9;
        } else {
          lambda[d] = at;
          placed[d] = true;
        }
        done[g] = true;
        queue.push_back(g);
      }
    }
  }
  consistent = consistent && !cfg.semiSharp && std::all_of(placed.begin(), placed.end(), [](bool b) { return b; });
  auto reproduces = [&](const Row& row, const Vec2d& expected) {
    Vec2d x(0.0);
    for (const auto& [i, w] : row) x += w * lambda[i];
    return glm::length(x - expected) < 1e-9;
  };
  for (int c = 0; c < 3 && consistent; ++c) {
    consistent = reproduces(rows[vertexPoint[c]], lambda[c]) && reproduces(limitRow(c, corner[c]), lambda[c]);
  }
  // Every rule in play stays the same below (infinitely sharp features only), so one
  // step's reproduction is every step's (the children of corner points keep their rule,
  // new vertices are regular); tests/test_feature_patches.cpp checks the children.
  for (const auto& [e, id] : edgePoint) {
    if (!consistent) break;
    consistent = reproduces(rows[id], 0.5 * (lambda[e[0]] + lambda[e[1]]));
  }
  cfg.lattice = consistent;
  if (consistent) cfg.latticePoint = std::move(lambda);
  configs_[index] = std::move(cfg);
}

// ---------------------------------------------------------------------------------------
// The bound.

namespace {

/// Recursion depth (below the patch being bounded) up to which a sub-patch of each kind
/// may still be split when its bound exceeds eps. Raised in session 19 from 2 and 3: near a
/// crease or corner vertex the smooth and lattice sub-patches beside the hull-bounded one
/// had stopped the walk, so the patch failed and was split whole (the adaptive refiner) or
/// set a tile's depth (the tiled refiner's general faces). One refinement: cube_sharp at 0.1%
/// 21,936 -> 3,408 triangles in less time (58.7 -> 44.6 ms), loop_icos_infsharp 10,582 ->
/// 5,470; the tiles' cube_sharp 229,248 -> 6,528. Two fewer levels gave the tiles 16,992,
/// two more the same as these in twice the time.
constexpr int kSmoothDepth = 6;
constexpr int kLatticeDepth = 7;
constexpr int kHullDepth = 12;


/// Positive-area intersection of two triangles (separating axes; exact for the dyadic
/// coordinates used here).
bool overlaps(const std::array<Vec2d, 3>& a, const std::array<Vec2d, 3>& b) {
  for (const std::array<Vec2d, 3>* t : {&a, &b}) {
    for (int e = 0; e < 3; ++e) {
      const Vec2d p = (*t)[e], q = (*t)[(e + 1) % 3];
      const Vec2d normal(-(q.y - p.y), q.x - p.x);
      double minA = kInfinity, maxA = -kInfinity, minB = kInfinity, maxB = -kInfinity;
      for (int i = 0; i < 3; ++i) {
        const double da = glm::dot(normal, a[i]), db = glm::dot(normal, b[i]);
        minA = std::min(minA, da), maxA = std::max(maxA, da);
        minB = std::min(minB, db), maxB = std::max(maxB, db);
      }
      if (maxA <= minB || maxB <= minA) return false;
    }
  }
  return true;
}

bool insideClosed(const std::array<Vec2d, 3>& t, const Vec2d& p) {
  auto cross = [](const Vec2d& a, const Vec2d& b, const Vec2d& c) {
    return (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
  };
  const double area = cross(t[0], t[1], t[2]);
  const double s0 = cross(t[0], t[1], p), s1 = cross(t[1], t[2], p), s2 = cross(t[2], t[0], p);
  return area > 0 ? (s0 >= 0 && s1 >= 0 && s2 >= 0) : (s0 <= 0 && s1 <= 0 && s2 <= 0);
}

struct Accumulator {
  std::array<double, 3> lo{kInfinity, kInfinity, kInfinity};
  std::array<double, 3> hi{-kInfinity, -kInfinity, -kInfinity};
  double norm = 0.0;
  void add(const std::array<double, 3>& l, const std::array<double, 3>& h, double n) {
    for (int d = 0; d < 3; ++d) lo[d] = std::min(lo[d], l[d]), hi[d] = std::max(hi[d], h[d]);
    norm = std::max(norm, n);
  }
};

/// An enclosure from a set of error vectors: per-axis box and the largest length.
/// (Squared lengths, one square root at the end: monotone, and its rounding is covered by
/// the refiner's slack like the other round-to-nearest operations here.)
struct Enclosure {
  std::array<double, 3> lo{kInfinity, kInfinity, kInfinity};
  std::array<double, 3> hi{-kInfinity, -kInfinity, -kInfinity};
  double maxSquared = 0.0;
  void add(const Vec3d& v) {
    for (int d = 0; d < 3; ++d) lo[d] = std::min(lo[d], v[d]), hi[d] = std::max(hi[d], v[d]);
    maxSquared = std::max(maxSquared, glm::dot(v, v));
  }
  [[nodiscard]] double norm() const {
    double sum = 0.0;
    for (int d = 0; d < 3; ++d) {
      const double m = std::max(std::fabs(lo[d]), std::fabs(hi[d]));
      sum += m * m;
    }
    return std::sqrt(std::min(sum, maxSquared));
  }
};

class BoundWalk {
 public:
  /// `stopEarly`: give up as soon as the bound cannot end <= eps (the refiner then splits);
  /// otherwise refine every part above eps to its depth limit and take the largest.
  BoundWalk(const FeatureConfigs& configs, const SmoothPatchAccess& smooth, const AffineTarget& target, double eps,
            bool stopEarly = true)
      : configs_(configs), smooth_(smooth), target_(target), eps_(eps), stopEarly_(stopEarly),
        stride_(std::max(configs.maxPoints(), bounds::kMaxControlPoints)) {
    const Vec2d e1 = target.domain[1] - target.domain[0], e2 = target.domain[2] - target.domain[0];
    const double det = e1.x * e2.y - e1.y * e2.x;
    inverse_ = {Vec2d(e2.y / det, -e1.y / det), Vec2d(-e2.x / det, e1.x / det)};  // columns
    const std::size_t need = static_cast<std::size_t>(kHullDepth + 2) * static_cast<std::size_t>(stride_);
    if (buffer().size() < need) buffer().resize(need);
  }

  /// T at parameter point w.
  [[nodiscard]] Vec3d at(const Vec2d& w) const {
    const Vec2d r = w - target_.domain[0];
    const double b1 = inverse_[0].x * r.x + inverse_[1].x * r.y;
    const double b2 = inverse_[0].y * r.x + inverse_[1].y * r.y;
    return target_.position[0] + b1 * (target_.position[1] - target_.position[0]) +
           b2 * (target_.position[2] - target_.position[0]);
  }

  /// Returns false when a sub-patch corner inside the region is already farther than eps
  /// from T (then no bound <= eps exists and the walk stops).
  bool visit(int code, int rotation, const Vec3d* net, const std::array<Vec2d, 3>& domain, int depth) {
    if (!wholePatch_ && !overlaps(domain, target_.domain)) return true;
    std::array<Vec3d, 3> shift;  // x(w) - T(w) at the sub-patch corners
    std::array<double, 3> lo{}, hi{};
    double norm = 0.0;
    int maxDepth = 0;
    const FeatureConfig* cfg = isFeatureCode(code) ? &configs_.config(code) : nullptr;
    if (!cfg) {
      const bounds::PatchStencils& st = *smooth_.stencils[code];
      for (int i = 0; i < 3; ++i) shift[i] = st.cornerLimit((i - rotation + 3) % 3, net) - at(domain[i]);
      const bounds::PatchBound b = bounds::boundPatch(*smooth_.tables[code], net, smooth_.estimator);
      double sum = 0.0, maxShift = 0.0;
      for (int d = 0; d < 3; ++d) {
        lo[d] = b.component[d].lo + std::min({shift[0][d], shift[1][d], shift[2][d]});
        hi[d] = b.component[d].hi + std::max({shift[0][d], shift[1][d], shift[2][d]});
        const double m = std::max(std::fabs(lo[d]), std::fabs(hi[d]));
        sum += m * m;
      }
      for (int i = 0; i < 3; ++i) maxShift = std::max(maxShift, glm::length(shift[i]));
      norm = std::min(std::sqrt(sum), b.norm + maxShift);
      maxDepth = kSmoothDepth;
    } else {
      // T at the sub-patch's corners; T is affine, so at lattice point l of the sub-patch
      // it is t0 + l.x (t1 - t0) + l.y (t2 - t0).
      const std::array<Vec3d, 3> t{at(domain[0]), at(domain[1]), at(domain[2])};
      for (int i = 0; i < 3; ++i) shift[i] = cfg->cornerLimit.apply(i, net) - t[i];
      Enclosure enc;
      if (cfg->lattice) {
        const Vec3d t1 = t[1] - t[0], t2 = t[2] - t[0];
        for (int j = 0; j < cfg->numPoints; ++j) {
          const Vec2d l = cfg->latticePoint[j];
          enc.add(net[j] - (t[0] + l.x * t1 + l.y * t2));
        }
        maxDepth = kLatticeDepth;
      } else {
        for (int j = 0; j < cfg->numPoints; ++j)
          for (int i = 0; i < 3; ++i) enc.add(net[j] - t[i]);
        maxDepth = kHullDepth;
      }
      lo = enc.lo, hi = enc.hi;
      norm = enc.norm();
    }
    for (int i = 0; i < 3; ++i) {
      if (stopEarly_ && glm::length(shift[i]) > eps_ && insideClosed(target_.domain, domain[i])) return false;
    }
    if (norm <= eps_ || depth >= maxDepth) {
      result.add(lo, hi, norm);
      // Above eps at its depth limit: the whole bound will exceed eps; stop early (the
      // caller then keeps the unsplit bound, which is valid for the whole region).
      return norm <= eps_ || !stopEarly_;
    }
    // The parts' bounds replace this one only if their largest is smaller (a part's hull
    // can reach further than its parent's when the net is rough).
    const Accumulator outer = result;
    result = Accumulator{};
    Vec3d* child = buffer().data() + static_cast<std::size_t>(depth + 1) * static_cast<std::size_t>(stride_);
    for (int k = 0; k < 4; ++k) {
      int childCode = 0, childRotation = 0;
      if (!cfg) {
        const int c = k == 3 ? 3 : (k - rotation + 3) % 3;
        smooth_.stencils[code]->childNet(c, net, child);
        childCode = c == 0 ? code : bounds::kRegularValence;
        childRotation = rotation;
      } else {
        cfg->child[k].net.applyAll(net, child);
        childCode = cfg->child[k].code;
        childRotation = cfg->child[k].rotation;
      }
      if (!visit(childCode, childRotation, child, childDomain(k, domain), depth + 1)) return false;
    }
    if (!(result.norm <= norm)) {
      result = Accumulator{};
      result.add(lo, hi, norm);
    }
    const Accumulator parts = result;
    result = outer;
    result.add(parts.lo, parts.hi, parts.norm);
    return true;
  }

  Accumulator result;

 private:
  static std::vector<Vec3d>& buffer() {
    thread_local std::vector<Vec3d> storage;
    return storage;
  }
  const FeatureConfigs& configs_;
  const SmoothPatchAccess& smooth_;
  const AffineTarget& target_;
  const double eps_;
  const bool stopEarly_;
  /// The region is the patch's whole parameter triangle: every sub-patch lies in it.
  const bool wholePatch_ = target_.domain[0] == Vec2d(0.0, 0.0) && target_.domain[1] == Vec2d(1.0, 0.0) &&
                           target_.domain[2] == Vec2d(0.0, 1.0);
  const int stride_;
  std::array<Vec2d, 2> inverse_{};
};

bounds::PatchBound toPatchBound(const Accumulator& acc) {
  bounds::PatchBound b;
  for (int d = 0; d < 3; ++d) b.component[d] = Interval(acc.lo[d], acc.hi[d]);
  b.norm = std::isfinite(acc.norm) ? roundUp(acc.norm) : kInfinity;
  return b;
}

}  // namespace

bounds::PatchBound featureBound(const FeatureConfigs& configs, const SmoothPatchAccess& smooth, int code,
                                const Vec3d* net, const AffineTarget& target, double eps, bool tight, int rotation) {
  // (The walk's buffer holds kHullDepth + 2 levels, the deepest any kind goes.)
  static_assert(kSmoothDepth <= kHullDepth && kLatticeDepth <= kHullDepth);
  const std::array<Vec2d, 3> unit{Vec2d(0.0, 0.0), Vec2d(1.0, 0.0), Vec2d(0.0, 1.0)};
  // First without splitting (always a valid bound), then refined if that exceeds eps.
  BoundWalk coarse(configs, smooth, target, kInfinity);
  coarse.visit(code, rotation, net, unit, 0);
  const bounds::PatchBound first = toPatchBound(coarse.result);
  if (first.norm <= eps || !(eps < kInfinity)) return first;
  BoundWalk fine(configs, smooth, target, eps);
  if (fine.visit(code, rotation, net, unit, 0)) {
    const bounds::PatchBound refined = toPatchBound(fine.result);
    return refined.norm < first.norm ? refined : first;
  }
  if (!tight) return first;
  // Above eps anyway, but this bound is kept (a leaf at the level cap, or a uniform level
  // being certified): refine every part above a target to its depth limit, the target
  // lowered from an eighth of the unsplit bound to a quarter of each result (three walks),
  // so the reported bound comes near the true deviation at a bounded cost.
  bounds::PatchBound best = first;
  double level = first.norm / 8.0;
  for (int walk = 0; walk < 3; ++walk) {
    BoundWalk full(configs, smooth, target, std::max(eps, level), /*stopEarly=*/false);
    full.visit(code, rotation, net, unit, 0);
    const bounds::PatchBound refined = toPatchBound(full.result);
    if (!(refined.norm < best.norm)) break;
    best = refined;
    level = refined.norm / 4.0;
  }
  return best;
}

}  // namespace loopbound::refine::detail
