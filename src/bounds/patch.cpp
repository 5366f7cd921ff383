// Patch extraction, child stencils and corner limits (Wu & Peters Sec. 2, Fig. 3).
//
// The child stencils are not typed in by hand: the net's connectivity (tables.h order) is
// written down once as a list of triangles, refined one Loop step symbolically (every new
// point is a weight vector over the n + 6 parent points, from the masks of loop_rules.h),
// and each child's net is then read off the refined connectivity with the same ring walk
// that extractPatch uses on a mesh. So the only hand-written facts are the net's triangles
// and the canonical order, both checked by the tests against OpenSubdiv.
#include "loopbound/bounds/patch.h"

#include <algorithm>
#include <array>
#include <cstdint>
#include <cstring>
#include <map>
#include <mutex>
#include <utility>
#include <vector>

#include "loopbound/core/expected.h"
#include "loopbound/subdiv/loop_rules.h"

namespace loopbound::bounds {

namespace {

// ---------------------------------------------------------------------------------------
// Mesh extraction.

/// Position of v in a ring (MeshTopology's, or ChildTopologyView's below), or -1.
template <class Ring, class Vertex>
int findInRing(const Ring& ring, const Vertex& v) {
  for (std::size_t k = 0; k < ring.size(); ++k)
    if (ring[k] == v) return static_cast<int>(k);
  return -1;
}

// ---------------------------------------------------------------------------------------
// The regular patch (valence 6), specialized: most patches below level 1 are regular, and
// their child nets are the refiner's largest single cost.

/// One of the 18 distinct refined points of the four children of a regular patch:
/// an edge point 3/8 (x_a + x_b) + 1/8 (x_c + x_d) (index = a, b, c, d) or the vertex point
/// 5/8 x_j + 1/16 (the sum of its six ring points) (index = j, ring). Loop's interior masks
/// for valence 6 (loop_rules.h); the constructor checks this table, point by point, against
/// the symbolic refinement of the net.
struct RegularPoint {
  bool vertex;
  std::array<std::uint8_t, 7> index;
};
/// In the first-appearance order of the four child nets (child 0's net is points 0..11).
constexpr std::array<RegularPoint, 18> kRegularPoints{{
    {true, {0, 1, 2, 8, 9, 10, 11}}, {false, {0, 1, 2, 11}}, {false, {0, 2, 1, 8}},
    {false, {1, 11, 0, 3}},          {true, {1, 0, 2, 3, 4, 5, 11}}, {false, {1, 2, 0, 5}},
    {true, {2, 0, 1, 5, 6, 7, 8}},   {false, {2, 8, 0, 7}}, {false, {0, 8, 2, 9}},
    {false, {0, 9, 8, 10}},          {false, {0, 10, 9, 11}}, {false, {0, 11, 1, 10}},
    {false, {1, 3, 4, 11}},          {false, {1, 4, 3, 5}}, {false, {1, 5, 2, 4}},
    {false, {2, 5, 1, 6}},           {false, {2, 6, 5, 7}}, {false, {2, 7, 6, 8}},
}};
/// Canonical child c's net as indices into kRegularPoints.
constexpr std::array<std::array<std::uint8_t, 12>, 4> kRegularChildPoint{{
    {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11},
    {1, 4, 5, 12, 13, 14, 15, 6, 2, 0, 11, 3},
    {2, 5, 6, 4, 14, 15, 16, 17, 7, 8, 0, 1},
    {5, 2, 1, 7, 8, 0, 11, 3, 4, 14, 15, 6},
}};

/// kRegularPoints[I] from the parent net x. A convex combination in a handful of
/// roundings (the refiner's round-off argument, refine/adaptive.cpp, covers any order).
template <std::size_t I>
[[gnu::always_inline]] inline Vec3d regularPoint(const Vec3d* x) {
  constexpr RegularPoint p = kRegularPoints[I];
  constexpr auto i = p.index;
  if constexpr (p.vertex) {
    return 0.625 * x[i[0]] + 0.0625 * (((x[i[1]] + x[i[2]]) + (x[i[3]] + x[i[4]])) + (x[i[5]] + x[i[6]]));
  } else {
    return 0.375 * (x[i[0]] + x[i[1]]) + 0.125 * (x[i[2]] + x[i[3]]);
  }
}

/// Child 0's net is points 0..11 in order: written in place; 12..17 to `extra`.
template <std::size_t... I>
[[gnu::always_inline]] inline void regularPoints(const Vec3d* x, Vec3d* child0, Vec3d* extra,
                                                 std::index_sequence<I...>) {
  auto store = [&]<std::size_t J>(std::integral_constant<std::size_t, J>) __attribute__((always_inline)) {
    if constexpr (J < 12) child0[J] = regularPoint<J>(x);
    else extra[J - 12] = regularPoint<J>(x);
  };
  (store(std::integral_constant<std::size_t, I>{}), ...);
}

/// Child C's net, each point computed (childNet): the same expressions as regularChildNets.
template <std::size_t C, std::size_t... R>
[[gnu::always_inline]] inline void regularChild(const Vec3d* x, Vec3d* out, std::index_sequence<R...>) {
  ((out[R] = regularPoint<kRegularChildPoint[C][R]>(x)), ...);
}

/// Child C's net copied from the 18 points (child 0's twelve in `child0`, the rest in
/// `extra`), the sources known at compile time: straight-line copies (a loop over the index
/// table with its branch per point was 5% of a refinement's instructions).
template <std::size_t C, std::size_t... R>
[[gnu::always_inline]] inline void copyRegularChild(const Vec3d* child0, const Vec3d* extra, Vec3d* net,
                                                    std::index_sequence<R...>) {
  auto copy = [&]<std::size_t I>(std::integral_constant<std::size_t, I>) __attribute__((always_inline)) {
    if constexpr (I < 12) return child0[I];
    else return extra[I - 12];
  };
  ((net[R] = copy(std::integral_constant<std::size_t, kRegularChildPoint[C][R]>{})), ...);
}

/// The four child nets of a regular patch (childNets): 15 edge and 3 vertex points, then
/// children 1..3 copied from them. About 280 operations instead of 18 dense 12-term rows.
void regularChildNets(const Vec3d* x, Vec3d* out, std::size_t stride) {
  std::array<Vec3d, 6> extra;
  regularPoints(x, out, extra.data(), std::make_index_sequence<18>{});
  constexpr auto rows = std::make_index_sequence<12>{};
  copyRegularChild<1>(out, extra.data(), out + stride, rows);
  copyRegularChild<2>(out, extra.data(), out + 2 * stride, rows);
  copyRegularChild<3>(out, extra.data(), out + 3 * stride, rows);
}

void regularChildNet(int c, const Vec3d* x, Vec3d* out) {
  constexpr auto rows = std::make_index_sequence<12>{};
  switch (c) {
    case 0: regularChild<0>(x, out, rows); break;
    case 1: regularChild<1>(x, out, rows); break;
    case 2: regularChild<2>(x, out, rows); break;
    default: regularChild<3>(x, out, rows); break;
  }
}

/// Whether refined point `weights` (over the parent net) is exactly kRegularPoints[i].
bool matchesRegularPoint(const std::vector<double>& weights, std::size_t i) {
  const RegularPoint& p = kRegularPoints[i];
  std::vector<double> expected(weights.size(), 0.0);
  if (p.vertex) {
    expected[p.index[0]] = 0.625;
    for (int k = 1; k < 7; ++k) expected[p.index[k]] += 0.0625;
  } else {
    expected[p.index[0]] += 0.375;
    expected[p.index[1]] += 0.375;
    expected[p.index[2]] += 0.125;
    expected[p.index[3]] += 0.125;
  }
  return weights == expected;
}

}  // namespace

namespace {

/// extractPatchWithRotation over any topology with triangle(f), isBoundaryVertex(v),
/// valence(v) and ring(v) (counter-clockwise, as MeshTopology::ring): the mesh's own
/// (MeshTopology, vertices by index) and a child mesh seen from its parent
/// (ChildTopologyView, vertices named by their parent elements), so that both extract by
/// the very same steps.
template <class Topology, class Out>
PatchStatus extractWithRotation(const Topology& topology, Index f, int rotation, Out& out) {
  LOOPBOUND_CHECK(rotation >= 0 && rotation < 3);
  const auto tri = topology.triangle(f);
  const auto v0 = tri[rotation];
  const auto v1 = tri[(rotation + 1) % 3];
  const auto v2 = tri[(rotation + 2) % 3];
  if (topology.isBoundaryVertex(v0) || topology.isBoundaryVertex(v1) || topology.isBoundaryVertex(v2))
    return PatchStatus::TouchesBoundary;
  const int n = topology.valence(v0);
  if (n < kMinValence || n > kMaxValence) return PatchStatus::ValenceOutOfRange;
  if (topology.valence(v1) != kRegularValence || topology.valence(v2) != kRegularValence)
    return PatchStatus::TwoOrMoreExtraordinaryCorners;

  out.valence = n;
  out.rotation = static_cast<std::uint8_t>(rotation);
  auto* net = out.vertices.data();
  net[0] = v0;
  net[1] = v1;
  net[2] = v2;

  // v0's ring, counter-clockwise: v1, v2, v8, ..., v(n+5).
  const auto ring0 = topology.ring(v0);
  const int p0 = findInRing(ring0, v1);
  LOOPBOUND_CHECK(p0 >= 0 && ring0[static_cast<std::size_t>((p0 + 1) % n)] == v2);
  for (int k = 0; k < n - 2; ++k) net[8 + k] = ring0[static_cast<std::size_t>((p0 + 2 + k) % n)];

  // v1's ring, counter-clockwise: v0, v(n+5), v3, v4, v5, v2.
  const auto ring1 = topology.ring(v1);
  const int p1 = findInRing(ring1, v0);
  LOOPBOUND_CHECK(p1 >= 0 && ring1[(p1 + 5) % 6] == v2 && ring1[(p1 + 1) % 6] == net[n + 5]);
  net[3] = ring1[(p1 + 2) % 6];
  net[4] = ring1[(p1 + 3) % 6];
  net[5] = ring1[(p1 + 4) % 6];

  // v2's ring, counter-clockwise: v0, v1, v5, v6, v7, v8.
  const auto ring2 = topology.ring(v2);
  const int p2 = findInRing(ring2, v0);
  LOOPBOUND_CHECK(p2 >= 0 && ring2[(p2 + 1) % 6] == v1 && ring2[(p2 + 2) % 6] == net[5] &&
                  ring2[(p2 + 5) % 6] == net[8]);
  net[6] = ring2[(p2 + 3) % 6];
  net[7] = ring2[(p2 + 4) % 6];
  return PatchStatus::Ok;
}

/// extractPatch over any such topology.
template <class Topology, class Out>
PatchStatus extractAny(const Topology& topology, Index f, Out& out) {
  const auto tri = topology.triangle(f);
  int rotation = 0;
  int extraordinary = 0;
  for (int j = 0; j < 3; ++j) {
    if (topology.isBoundaryVertex(tri[j])) return PatchStatus::TouchesBoundary;
    if (topology.valence(tri[j]) != kRegularValence) {
      ++extraordinary;
      rotation = j;
    }
  }
  for (int j = 0; j < 3; ++j) {
    const int n = topology.valence(tri[j]);
    if (n < kMinValence || n > kMaxValence) return PatchStatus::ValenceOutOfRange;
  }
  if (extraordinary > 1) return PatchStatus::TwoOrMoreExtraordinaryCorners;
  return extractWithRotation(topology, f, rotation, out);
}

/// The child mesh of one Loop step of a mesh, seen from the parent's topology (numbering of
/// subdiv/uniform.h): child face 4f + k and the rings of child vertices, without building
/// the child. A child vertex is named by its parent element (edges as {min, max}). Rings of
/// interior child vertices, counter-clockwise: the point of vertex v has the points of v's
/// edges in v's ring order; the point of edge {a, b}, with faces (a, b, x) and (b, a, y),
/// has b, (b x), (x a), a, (a y), (y b) (the children of the two faces around it). Only what
/// extractWithRotation asks, of the corners of children of a face with interior corners.
class ChildTopologyView {
 public:
  using Vertex = subdiv::StepPoint;
  explicit ChildTopologyView(const MeshTopology& parent) : parent_(parent) {}
  [[nodiscard]] static Vertex point(Index v) { return {v, kInvalidIndex}; }
  [[nodiscard]] static Vertex edge(Index a, Index b) { return a < b ? Vertex{a, b} : Vertex{b, a}; }
  [[nodiscard]] std::array<Vertex, 3> triangle(Index childFace) const {
    const Triangle& t = parent_.triangle(childFace / 4);
    const Vertex a0 = point(t[0]), a1 = point(t[1]), a2 = point(t[2]);
    const Vertex m01 = edge(t[0], t[1]), m12 = edge(t[1], t[2]), m20 = edge(t[2], t[0]);
    switch (childFace % 4) {
      case 0: return {a0, m01, m20};
      case 1: return {m01, a1, m12};
      case 2: return {m20, m12, a2};
      default: return {m12, m20, m01};
    }
  }
  /// Precondition (extractChildPatch): the parent face's corners are interior, so its edges
  /// and their midpoints are too.
  [[nodiscard]] bool isBoundaryVertex(const Vertex& v) const {
    return v.isVertex() && parent_.isBoundaryVertex(v.a);
  }
  [[nodiscard]] int valence(const Vertex& v) const {
    return v.isVertex() ? parent_.valence(v.a) : kRegularValence;  // interior edge points
  }
  /// A ring on the stack (the view runs for every child of every forced face).
  struct Ring {
    /// Plain pairs, not StepPoints: those would initialize all kMaxValence entries per ring.
    std::array<std::array<Index, 2>, kMaxValence> vertex;  // only the first `count` are set
    std::size_t count = 0;
    [[nodiscard]] std::size_t size() const { return count; }
    Vertex operator[](std::size_t i) const { return {vertex[i][0], vertex[i][1]}; }
    void push(const Vertex& v) { vertex[count++] = {v.a, v.b}; }
  };
  [[nodiscard]] Ring ring(const Vertex& v) const {
    Ring out;
    if (v.isVertex()) {
      const std::span<const Index> ringV = parent_.ring(v.a);
      LOOPBOUND_CHECK(ringV.size() <= out.vertex.size());
      for (const Index w : ringV) out.push(edge(v.a, w));
      return out;
    }
    // a is interior (precondition): both faces of {a, b} are in a's ring.
    const Index a = v.a, b = v.b;
    const std::span<const Index> ringA = parent_.ring(a);
    const int n = static_cast<int>(ringA.size());
    const int at = findInRing(ringA, b);
    LOOPBOUND_CHECK(at >= 0);
    const Index x = ringA[static_cast<std::size_t>((at + 1) % n)];      // face (a, b, x)
    const Index y = ringA[static_cast<std::size_t>((at + n - 1) % n)];  // face (b, a, y)
    for (const Vertex& w : {point(b), edge(b, x), edge(x, a), point(a), edge(a, y), edge(y, b)}) out.push(w);
    return out;
  }

 private:
  const MeshTopology& parent_;
};

}  // namespace

PatchStatus extractPatchWithRotation(const MeshTopology& topology, Index f, int rotation,
                                     PatchIndices& out) {
  return extractWithRotation(topology, f, rotation, out);
}

PatchStatus extractPatch(const MeshTopology& topology, Index f, PatchIndices& out) {
  return extractAny(topology, f, out);
}

PatchStatus extractChildPatch(const MeshTopology& parent, Index f, int k, ChildPatchIndices& out) {
  LOOPBOUND_CHECK(f < parent.numFaces() && k >= 0 && k < 4);
  for (const Index v : parent.triangle(f)) LOOPBOUND_CHECK(!parent.isBoundaryVertex(v));
  return extractAny(ChildTopologyView(parent), 4 * f + static_cast<Index>(k), out);
}

const char* describe(PatchStatus status) {
  switch (status) {
    case PatchStatus::Ok: return "ok";
    case PatchStatus::TwoOrMoreExtraordinaryCorners: return "two or more extraordinary corners";
    case PatchStatus::TouchesBoundary: return "touches the boundary";
    case PatchStatus::ValenceOutOfRange: return "valence out of range";
  }
  return "unknown";
}

// ---------------------------------------------------------------------------------------
// Stencils.

namespace {

using Tri = std::array<int, 3>;

/// The triangles of the canonical net of valence n (tables.h order), counter-clockwise.
std::vector<Tri> netTriangles(int n) {
  const int last = n + 5;  // v(n+5), v0's ring neighbour before v1
  // Fan around v0 with ring v1, v2, v8, ..., v(n+5); its first triangle is the centre
  // (v0, v1, v2), which the stencil builder relies on.
  std::vector<int> ring0 = {1, 2};
  for (int k = 8; k <= last; ++k) ring0.push_back(k);
  std::vector<Tri> tris;
  for (int k = 0; k < n; ++k) tris.push_back({0, ring0[k], ring0[(k + 1) % n]});
  // Outer triangles across v1 v2, from v1's ring (v0, v(n+5), v3, v4, v5, v2) and v2's
  // ring (v0, v1, v5, v6, v7, v8), both counter-clockwise.
  const std::array<Tri, 7> outer = {
      Tri{1, last, 3}, Tri{1, 3, 4}, Tri{1, 4, 5}, Tri{1, 5, 2},
      Tri{2, 5, 6},    Tri{2, 6, 7}, Tri{2, 7, 8}};
  tris.insert(tris.end(), outer.begin(), outer.end());
  return tris;
}

/// A small triangle mesh given by a face list (no boundary handling beyond "ring not
/// closed"), used only to derive stencils once per valence.
struct LocalMesh {
  std::vector<Tri> tris;

  /// Counter-clockwise ring of v starting at `first`; empty when v's fan is not closed.
  [[nodiscard]] std::vector<int> ring(int v, int first) const {
    std::map<int, int> next;  // around v, a precedes b counter-clockwise in face (v, a, b)
    for (const Tri& t : tris)
      for (int p = 0; p < 3; ++p)
        if (t[p] == v) {
          const int a = t[(p + 1) % 3], b = t[(p + 2) % 3];
          if (!next.emplace(a, b).second) return {};
        }
    std::vector<int> out;
    int cur = first;
    for (std::size_t guard = 0; guard <= next.size(); ++guard) {
      const auto it = next.find(cur);
      if (it == next.end()) return {};
      out.push_back(cur);
      cur = it->second;
      if (cur == first) return out.size() == next.size() ? out : std::vector<int>{};
    }
    return {};
  }

  /// Third vertices of the faces with edge {a, b} (one or two).
  [[nodiscard]] std::vector<int> opposite(int a, int b) const {
    std::vector<int> out;
    for (const Tri& t : tris)
      for (int p = 0; p < 3; ++p)
        if ((t[p] == a && t[(p + 1) % 3] == b) || (t[p] == b && t[(p + 1) % 3] == a))
          out.push_back(t[(p + 2) % 3]);
    return out;
  }
};

/// Canonical net of the triangle (c0, c1, c2) of `mesh` with c0 the valence-n corner:
/// the same walk as extractPatchWithRotation. Returns an empty vector if a ring is open.
std::vector<int> localNet(const LocalMesh& mesh, int c0, int c1, int c2) {
  const std::vector<int> ring0 = mesh.ring(c0, c1);
  const std::vector<int> ring1 = mesh.ring(c1, c0);
  const std::vector<int> ring2 = mesh.ring(c2, c0);
  LOOPBOUND_CHECK(!ring0.empty() && ring1.size() == 6 && ring2.size() == 6);
  const int n = static_cast<int>(ring0.size());
  std::vector<int> net(static_cast<std::size_t>(n + 6), -1);
  net[0] = c0;
  net[1] = c1;
  net[2] = c2;
  LOOPBOUND_CHECK(ring0[1] == c2);
  for (int k = 0; k < n - 2; ++k) net[8 + k] = ring0[2 + k];
  LOOPBOUND_CHECK(ring1[5] == c2 && ring1[1] == net[n + 5]);
  net[3] = ring1[2];
  net[4] = ring1[3];
  net[5] = ring1[4];
  LOOPBOUND_CHECK(ring2[1] == c1 && ring2[2] == net[5] && ring2[5] == net[8]);
  net[6] = ring2[3];
  net[7] = ring2[4];
  return net;
}

}  // namespace

static_assert(sizeof(Vec3d) == 3 * sizeof(double), "nets are arrays of packed x, y, z");

// Four doubles in a GCC/Clang vector (one AVX2 register in the avx2 clone of childNet, two
// SSE2 registers otherwise). Only used inside always-inlined code, hence no ABI concern.
#pragma GCC diagnostic ignored "-Wpsabi"
using DenseLanes = double __attribute__((vector_size(32)));

struct PatchStencils::Data {
  /// Sparse rows: row r of child c is entries [rowBegin[c][r], rowBegin[c][r + 1]).
  struct Sparse {
    std::vector<std::uint32_t> rowBegin;
    std::vector<std::uint8_t> column;
    std::vector<double> weight;
  };
  std::array<Sparse, 4> child;
  /// The same rows regrouped by length for childNet (the hot path of the refiner): rows
  /// with exactly 4 entries (interior edge points; the vertex point of a valence-3 v0) and
  /// exactly 7 (regular vertex points) as fixed-size records whose loops unroll fully, the
  /// rest (the vertex point of v0 for n != 3, 6) through the sparse form. Entries keep
  /// their order within a row, so the sums are the same roundings as the sparse loop.
  template <int K>
  struct FixedRow {
    std::array<double, K> weight;
    std::array<std::uint8_t, K> column;
    std::uint8_t row;
  };
  struct Grouped {
    std::vector<FixedRow<4>> rows4;
    std::vector<FixedRow<7>> rows7;
    std::vector<std::uint32_t> otherRows;  ///< row indices into the sparse form
  };
  std::array<Grouped, 4> grouped;
  /// Small stencils (rows and columns <= kDenseMax, i.e. valences 3..10, in particular the
  /// regular 12 x 12 case) also as dense column-major blocks of four rows: weight (row 4b
  /// + j, column k) is lane j of dense[c][k * rowBlocks + b] (zero where the sparse form has
  /// no entry). Summing a column's zero entries adds exact zeros and the sparse entries are
  /// in increasing column order too, so the dense sums round exactly like the sparse ones
  /// (for finite nets).
  static constexpr int kDenseMax = 16;
  std::array<int, 4> rowBlocks{};  ///< 0: no dense form
  /// Stored as plain doubles (four per block) and loaded unaligned: a std::vector of the
  /// vector type would silently drop its 32-byte alignment (template argument attributes).
  std::array<std::vector<double>, 4> dense;
  /// All four children at once (childNets): the 48 or so rows of the four nets are only
  /// n + 12 distinct refined points (the corners' vertex points and the corners' edge
  /// points), computed once in dense groups of at most twelve rows (same layout and the
  /// same roundings as `dense`), then copied to their places. Empty: not available.
  struct SharedGroup {
    int rows = 0;
    int blocks = 0;
    std::vector<double> dense;
  };
  static constexpr int kSharedMax = 32;
  std::vector<SharedGroup> sharedGroups;
  std::array<std::vector<std::uint8_t>, 4> sharedIndex;  ///< child c row r -> distinct row
  /// Rings of v0, v1, v2 in the net (counter-clockwise), for the limit masks.
  std::array<std::vector<int>, 3> cornerRing;
  /// cornerRing[j] again for the corners of valence 6 (v1 and v2 always, v0 when n = 6),
  /// fixed-size so that cornerLimit's ring sum unrolls.
  std::array<std::array<std::uint8_t, kRegularValence>, 3> regularRing{};
  std::array<loop::VertexMask, 3> limitMask;
  /// Tangent weights per corner and ring position (two masks).
  std::array<std::vector<double>, 3> tangent1, tangent2;
};

PatchStencils::PatchStencils(int valence) : valence_(valence) {
  LOOPBOUND_CHECK(valence >= kMinValence && valence <= kMaxValence);
  const int n = valence;
  const int m = n + 6;
  auto* data = new Data;  // owned by the per-valence cache for the program's lifetime

  LocalMesh parent{netTriangles(n)};

  // Refined points of the symbolic step: vertex points of the net's vertices with closed
  // rings and edge points of edges with two faces, as weight vectors over the parent net.
  // Ids: vertex point of j is j; edge point of {a, b} is m + index in edgeIds.
  std::map<std::pair<int, int>, int> edgeIds;
  std::vector<std::vector<double>> weights(static_cast<std::size_t>(m));
  std::vector<bool> valid(static_cast<std::size_t>(m), false);
  for (int j = 0; j < m; ++j) {
    std::vector<int> r;
    for (const Tri& t : parent.tris)
      for (int p = 0; p < 3; ++p)
        if (t[p] == j) {
          r = parent.ring(j, t[(p + 1) % 3]);
          break;
        }
    weights[j].assign(static_cast<std::size_t>(m), 0.0);
    if (r.empty()) continue;  // not needed by any child (checked below)
    const loop::VertexMask mask = loop::interiorVertexMask(static_cast<int>(r.size()));
    weights[j][j] = mask.center;
    for (const int k : r) weights[j][k] += mask.ring;
    valid[j] = true;
  }
  auto edgePoint = [&](int a, int b) {
    const auto key = std::minmax(a, b);
    const auto [it, inserted] = edgeIds.emplace(key, static_cast<int>(weights.size()));
    if (inserted) {
      std::vector<double> w(static_cast<std::size_t>(m), 0.0);
      const std::vector<int> opp = parent.opposite(a, b);
      const loop::EdgeMask mask = loop::interiorEdgeMask();
      w[a] += mask.endpoint;
      w[b] += mask.endpoint;
      for (const int o : opp) w[o] += mask.opposite;
      weights.push_back(std::move(w));
      valid.push_back(opp.size() == 2);
    }
    return it->second;
  };
  LocalMesh refined;
  std::array<Tri, 4> centerChildren{};
  for (std::size_t fi = 0; fi < parent.tris.size(); ++fi) {
    const auto [a, b, c] = parent.tris[fi];
    const int ab = edgePoint(a, b), bc = edgePoint(b, c), ca = edgePoint(c, a);
    const std::array<Tri, 4> kids = {Tri{a, ab, ca}, Tri{ab, b, bc}, Tri{ca, bc, c},
                                     Tri{bc, ca, ab}};
    refined.tris.insert(refined.tris.end(), kids.begin(), kids.end());
    if (fi == 0) centerChildren = kids;  // parent.tris[0] is the centre (v0, v1, v2)
  }

  std::vector<int> distinct;  // refined point ids of all four nets, first appearance order
  for (int c = 0; c < 4; ++c) {
    const Tri& kid = centerChildren[c];
    const std::vector<int> net = localNet(refined, kid[0], kid[1], kid[2]);
    for (const int id : net) {
      const auto at = std::find(distinct.begin(), distinct.end(), id);
      data->sharedIndex[c].push_back(static_cast<std::uint8_t>(at - distinct.begin()));
      if (at == distinct.end()) distinct.push_back(id);
    }
    LOOPBOUND_CHECK(static_cast<int>(net.size()) == (c == 0 ? m : kRegularControlPoints));
    Data::Sparse& s = data->child[c];
    s.rowBegin.push_back(0);
    for (const int id : net) {
      LOOPBOUND_CHECK(valid[id]);
      for (int k = 0; k < m; ++k)
        if (weights[id][k] != 0.0) {
          s.column.push_back(static_cast<std::uint8_t>(k));
          s.weight.push_back(weights[id][k]);
        }
      s.rowBegin.push_back(static_cast<std::uint32_t>(s.column.size()));
    }
    Data::Grouped& g = data->grouped[c];
    for (std::uint32_t r = 0; r + 1 < s.rowBegin.size(); ++r) {
      const std::uint32_t begin = s.rowBegin[r], count = s.rowBegin[r + 1] - begin;
      auto fill = [&](auto& rowRecord) {
        rowRecord.row = static_cast<std::uint8_t>(r);
        for (std::uint32_t e = 0; e < count; ++e) {
          rowRecord.column[e] = s.column[begin + e];
          rowRecord.weight[e] = s.weight[begin + e];
        }
      };
      if (count == 4) {
        fill(g.rows4.emplace_back());
      } else if (count == 7) {
        fill(g.rows7.emplace_back());
      } else {
        g.otherRows.push_back(r);
      }
    }
    const int rows = static_cast<int>(net.size());
    if (rows <= Data::kDenseMax && m <= Data::kDenseMax) {
      const int blocks = (rows + 3) / 4;
      data->rowBlocks[c] = blocks;
      std::vector<double>& d = data->dense[c];
      d.assign(static_cast<std::size_t>(4 * m * blocks), 0.0);
      for (int r = 0; r < rows; ++r)
        for (std::uint32_t e = s.rowBegin[r]; e < s.rowBegin[r + 1]; ++e)
          d[static_cast<std::size_t>(4 * (s.column[e] * blocks + r / 4) + r % 4)] = s.weight[e];
    }
  }
  if (m <= Data::kDenseMax && static_cast<int>(distinct.size()) <= Data::kSharedMax) {
    for (std::size_t first = 0; first < distinct.size(); first += 12) {
      Data::SharedGroup& g = data->sharedGroups.emplace_back();
      g.rows = static_cast<int>(std::min<std::size_t>(12, distinct.size() - first));
      g.blocks = (g.rows + 3) / 4;
      g.dense.assign(static_cast<std::size_t>(4 * m * g.blocks), 0.0);
      for (int r = 0; r < g.rows; ++r)
        for (int k = 0; k < m; ++k)
          g.dense[static_cast<std::size_t>(4 * (k * g.blocks + r / 4) + r % 4)] = weights[distinct[first + r]][k];
    }
  } else {
    for (auto& index : data->sharedIndex) index.clear();
  }

  if (n == kRegularValence) {  // the specialized path's tables are this refinement
    LOOPBOUND_CHECK(distinct.size() == kRegularPoints.size());
    for (std::size_t i = 0; i < distinct.size(); ++i) LOOPBOUND_CHECK(matchesRegularPoint(weights[distinct[i]], i));
    for (int c = 0; c < 4; ++c)
      LOOPBOUND_CHECK(std::equal(data->sharedIndex[c].begin(), data->sharedIndex[c].end(),
                                 kRegularChildPoint[c].begin(), kRegularChildPoint[c].end()));
  }
  // Corner rings and limit / tangent masks (loop_rules.h, as OpenSubdiv's Sdc).
  data->cornerRing[0] = parent.ring(0, 1);
  data->cornerRing[1] = parent.ring(1, 0);
  data->cornerRing[2] = parent.ring(2, 0);
  for (int j = 0; j < 3; ++j) {
    const int nj = static_cast<int>(data->cornerRing[j].size());
    LOOPBOUND_CHECK(nj == (j == 0 ? n : kRegularValence));
    if (nj == kRegularValence)
      for (int k = 0; k < nj; ++k) data->regularRing[j][k] = static_cast<std::uint8_t>(data->cornerRing[j][k]);
    data->limitMask[j] = loop::interiorLimitMask(nj);
    for (int k = 0; k < nj; ++k) {
      data->tangent1[j].push_back(loop::interiorTangentWeight(nj, k, 0));
      data->tangent2[j].push_back(loop::interiorTangentWeight(nj, k, 1));
    }
  }
  data_ = data;
}

const PatchStencils& PatchStencils::forValence(int valence) {
  LOOPBOUND_CHECK(valence >= kMinValence && valence <= kMaxValence);
  // One slot per valence, each built on first use under its own once_flag, so concurrent
  // callers of different valences do not serialize and no caller sees a partial object.
  static std::array<std::once_flag, kMaxValence + 1> once;
  static std::array<const PatchStencils*, kMaxValence + 1> cache{};
  std::call_once(once[valence], [valence] { cache[valence] = new PatchStencils(valence); });
  return *cache[valence];
}

namespace {

/// out[row] = sum_e weight[e] * parent[column[e]], left to right (the same roundings as
/// the sparse loop: its leading 0 + w0 p0 is exact). K is a compile-time length, so the
/// loop unrolls into straight-line multiply-adds on x, y, z.
template <int K, class Row>
[[gnu::always_inline]] inline void applyFixedRow(const Row& rowRecord, const Vec3d* parent, Vec3d* out) {
  const Vec3d& p0 = parent[rowRecord.column[0]];
  double x = rowRecord.weight[0] * p0.x, y = rowRecord.weight[0] * p0.y, z = rowRecord.weight[0] * p0.z;
  for (int e = 1; e < K; ++e) {
    const Vec3d& p = parent[rowRecord.column[e]];
    const double w = rowRecord.weight[e];
    x += w * p.x;
    y += w * p.y;
    z += w * p.z;
  }
  out[rowRecord.row] = Vec3d(x, y, z);
}

/// Dense form (Data::dense): per parent point k, broadcast x_k, y_k, z_k and add the
/// column's weights times them into kBlocks accumulators per coordinate (rows on lanes).
/// kColumns > 0: compile-time number of parent points (the regular case, fully unrolled).
template <int kBlocks, int kColumns>
[[gnu::always_inline]] inline void applyDense(const double* weight, int columns, int rows,
                                              const Vec3d* parent, Vec3d* out) {
  const int m = kColumns > 0 ? kColumns : columns;
  DenseLanes ax[kBlocks], ay[kBlocks], az[kBlocks];
  for (int b = 0; b < kBlocks; ++b) ax[b] = ay[b] = az[b] = DenseLanes{0.0, 0.0, 0.0, 0.0};
  for (int k = 0; k < m; ++k) {
    const double x = parent[k].x, y = parent[k].y, z = parent[k].z;
    for (int b = 0; b < kBlocks; ++b) {
      DenseLanes w;
      std::memcpy(&w, weight + 4 * (k * kBlocks + b), sizeof w);  // unaligned load
      ax[b] += w * x;
      ay[b] += w * y;
      az[b] += w * z;
    }
  }
  if (rows == 4 * kBlocks) {
    // Rows 4b..4b+3 as 12 consecutive doubles x y z x | y z x y | z x y z: a 4 x 3
    // transpose by six two-input shuffles (pure data movement).
#if defined(__clang__)
#define LOOPBOUND_SHUFFLE(a, b, i, j, k, l) __builtin_shufflevector(a, b, i, j, k, l)
#else
    using Mask = std::int64_t __attribute__((vector_size(32)));
#define LOOPBOUND_SHUFFLE(a, b, i, j, k, l) __builtin_shuffle(a, b, Mask{i, j, k, l})
#endif
    double* o = &out[0].x;
    for (int b = 0; b < kBlocks; ++b) {
      const DenseLanes t0 = LOOPBOUND_SHUFFLE(ax[b], ay[b], 0, 4, 1, 5);  // x0 y0 x1 y1
      const DenseLanes t1 = LOOPBOUND_SHUFFLE(ay[b], az[b], 1, 5, 2, 6);  // y1 z1 y2 z2
      const DenseLanes t2 = LOOPBOUND_SHUFFLE(ax[b], ay[b], 3, 7, 2, 6);  // x3 y3 x2 y2
      const DenseLanes o0 = LOOPBOUND_SHUFFLE(t0, az[b], 0, 1, 4, 2);     // x0 y0 z0 x1
      const DenseLanes o1 = LOOPBOUND_SHUFFLE(t1, ax[b], 0, 1, 6, 2);     // y1 z1 x2 y2
      const DenseLanes o2 = LOOPBOUND_SHUFFLE(t2, az[b], 6, 0, 1, 7);     // z2 x3 y3 z3
#undef LOOPBOUND_SHUFFLE
      std::memcpy(o + 12 * b, &o0, sizeof o0);
      std::memcpy(o + 12 * b + 4, &o1, sizeof o1);
      std::memcpy(o + 12 * b + 8, &o2, sizeof o2);
    }
    return;
  }
  for (int r = 0; r < rows; ++r) out[r] = Vec3d(ax[r / 4][r % 4], ay[r / 4][r % 4], az[r / 4][r % 4]);
}

// The loader picks the AVX2 clone where the CPU has it; no FMA target, so no contraction:
// both clones round every product and sum alike (identical nets on every machine).
[[gnu::target_clones("avx2", "default")]] void applyDenseStencil(const double* weight, int blocks,
                                                                 int columns, int rows,
                                                                 const Vec3d* parent, Vec3d* out) {
  if (blocks == 3 && columns == kRegularControlPoints)
    applyDense<3, kRegularControlPoints>(weight, columns, rows, parent, out);
  else if (blocks == 3)
    applyDense<3, 0>(weight, columns, rows, parent, out);
  else if (blocks == 4)
    applyDense<4, 0>(weight, columns, rows, parent, out);
  else if (blocks == 2)
    applyDense<2, 0>(weight, columns, rows, parent, out);
  else
    applyDense<1, 0>(weight, columns, rows, parent, out);
}

}  // namespace

void PatchStencils::childNet(int c, const Vec3d* parent, Vec3d* out) const {
  LOOPBOUND_CHECK(c >= 0 && c < 4);
  if (valence_ == kRegularValence) {
    regularChildNet(c, parent, out);
    return;
  }
  if (const int blocks = data_->rowBlocks[c]; blocks != 0) {
    const int rows = static_cast<int>(data_->child[c].rowBegin.size()) - 1;
    applyDenseStencil(data_->dense[c].data(), blocks, numControlPoints(), rows, parent, out);
    return;
  }
  const Data::Grouped& g = data_->grouped[c];
  for (const auto& rowRecord : g.rows4) applyFixedRow<4>(rowRecord, parent, out);
  for (const auto& rowRecord : g.rows7) applyFixedRow<7>(rowRecord, parent, out);
  if (g.otherRows.empty()) return;
  const Data::Sparse& s = data_->child[c];
  const std::uint8_t* column = s.column.data();
  const double* weight = s.weight.data();
  for (const std::uint32_t r : g.otherRows) {
    Vec3d sum(0.0);
    for (std::uint32_t e = s.rowBegin[r]; e < s.rowBegin[r + 1]; ++e)
      sum += weight[e] * parent[column[e]];
    out[r] = sum;
  }
}

void PatchStencils::childNets(const Vec3d* parent, Vec3d* out, std::size_t stride) const {
  if (valence_ == kRegularValence) {
    regularChildNets(parent, out, stride);
    return;
  }
  if (data_->sharedGroups.empty()) {
    for (int c = 0; c < 4; ++c) childNet(c, parent, out + c * stride);
    return;
  }
  std::array<Vec3d, Data::kSharedMax> points;
  int row = 0;
  for (const Data::SharedGroup& g : data_->sharedGroups) {
    applyDenseStencil(g.dense.data(), g.blocks, numControlPoints(), g.rows, parent, points.data() + row);
    row += g.rows;
  }
  for (int c = 0; c < 4; ++c) {
    const std::vector<std::uint8_t>& index = data_->sharedIndex[c];
    Vec3d* net = out + c * stride;
    if (index.size() == kRegularControlPoints) {  // children 1..3 (regular): a fixed count, unrolled
      for (std::size_t r = 0; r < kRegularControlPoints; ++r) net[r] = points[index[r]];
    } else {
      for (std::size_t r = 0; r < index.size(); ++r) net[r] = points[index[r]];
    }
  }
}

Vec3d PatchStencils::cornerLimit(int j, const Vec3d* net) const {
  LOOPBOUND_CHECK(j >= 0 && j < 3);
  Vec3d ringSum(0.0);
  if (j != 0 || valence_ == kRegularValence) {  // valence 6: the same sum, unrolled
    const std::array<std::uint8_t, kRegularValence>& ring = data_->regularRing[j];
    for (int k = 0; k < kRegularValence; ++k) ringSum += net[ring[k]];
  } else {
    for (const int k : data_->cornerRing[0]) ringSum += net[k];
  }
  const loop::VertexMask& mask = data_->limitMask[j];
  return mask.center * net[j] + mask.ring * ringSum;
}

Vec3d PatchStencils::cornerNormal(int j, const Vec3d* net) const {
  LOOPBOUND_CHECK(j >= 0 && j < 3);
  const std::vector<int>& ring = data_->cornerRing[j];
  Vec3d t1(0.0), t2(0.0);
  for (std::size_t k = 0; k < ring.size(); ++k) {
    t1 += data_->tangent1[j][k] * net[ring[k]];
    t2 += data_->tangent2[j][k] * net[ring[k]];
  }
  return glm::cross(t1, t2);
}

std::span<const int> PatchStencils::cornerRing(int j) const {
  LOOPBOUND_CHECK(j >= 0 && j < 3);
  return data_->cornerRing[j];
}

}  // namespace loopbound::bounds
