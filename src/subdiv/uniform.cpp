// Uniform Loop refinement (issue 2): flat arrays, half-edge twins found once at level 0
// and then derived structurally for every further level, rules from loop_rules.h.
//
// Half-edge h = 3f + k of face f runs tri[k] -> tri[(k+1) % 3]; next(h) = 3f + (k+1) % 3,
// prev(h) = 3f + (k+2) % 3. On a closed, consistently oriented manifold mesh every
// half-edge has exactly one twin (the same edge, opposite direction), and the outgoing
// half-edges of a vertex v are visited counter-clockwise by h <- twin(prev(h)).
#include "loopbound/subdiv/uniform.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>
#include <atomic>
#include <cstdint>
#include <string>
#include <utility>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "loopbound/core/certified.h"
#include "loopbound/subdiv/crease_rules.h"
#include "loopbound/subdiv/loop_rules.h"

namespace loopbound::subdiv {
namespace {

constexpr std::uint64_t kMaxIndexCount = kInvalidIndex - 8;  // sentinels live above

// Sentinels written into the twin array while it is being built at level 0.
constexpr Index kNoTwin = kInvalidIndex;             // boundary edge
constexpr Index kDuplicateHalfedge = kInvalidIndex - 1;  // same directed edge twice
constexpr Index kManyTwins = kInvalidIndex - 2;       // more than two faces on the edge

/// Runs body(begin, end) over [0, n): serially for small n (TBB's overhead would dominate),
/// in parallel chunks otherwise. body must be safe to run concurrently on disjoint ranges.
template <class Body>
void parallelRanges(std::size_t n, const Body& body) {
  constexpr std::size_t kSerialBelow = 1u << 14;
  if (n < kSerialBelow) {
    body(std::size_t{0}, n);
    return;
  }
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 4096),
                    [&](const tbb::blocked_range<std::size_t>& r) { body(r.begin(), r.end()); });
}

inline Index prevInFace(Index h) { return h % 3 == 0 ? h + 2 : h - 1; }
inline Index nextInFace(Index h) { return h % 3 == 2 ? h - 2 : h + 1; }

/// Half-edge connectivity of one refinement level.
struct Connectivity {
  std::vector<Index> twin;            ///< per half-edge (3F)
  std::vector<Index> edgeOfHalfedge;  ///< per half-edge (3F), empty when not needed
  std::vector<Index> edgeHalfedge;    ///< per edge: its first half-edge (smaller index)
  /// Per vertex: its smallest outgoing half-edge, or kInvalidIndex (unused vertex). Always
  /// the smallest, at level 0 and in the derived levels alike, so the ring sums run in the
  /// same order whether a level is reached by refineUniform or by repeated subdivideOnce
  /// (bit-identical results).
  std::vector<Index> vertexHalfedge;
};

inline Index origin(const std::vector<Triangle>& tris, Index h) { return tris[h / 3][h % 3]; }
inline Index destination(const std::vector<Triangle>& tris, Index h) { return tris[h / 3][(h % 3 + 1) % 3]; }

/// Number of faces around the vertex that h0 leaves, walking counter-clockwise from h0
/// (the mesh is manifold, so this terminates); the walk stops at the boundary, which is why
/// a boundary vertex's vertexHalfedge is its outgoing boundary half-edge. O(n).
inline int ringFaces(const Connectivity& c, Index h0) {
  int n = 0;
  Index h = h0;
  do {
    ++n;
    h = c.twin[prevInFace(h)];
  } while (h != h0 && h != kNoTwin);
  return n;
}

/// Number of edges (= ring neighbours) of the vertex that h0 leaves: one more than its faces
/// on the boundary. O(n).
inline int ringValence(const Connectivity& c, Index h0) {
  return ringFaces(c, h0) + (c.twin[h0] == kNoTwin ? 1 : 0);
}

/// Edges in order of first appearance: half-edge h owns its edge iff h < twin(h), and the
/// edge index is the number of owners before h. O(F).
void numberEdges(Connectivity& c) {
  const std::size_t numHalfedges = c.twin.size();
  c.edgeOfHalfedge.resize(numHalfedges);
  c.edgeHalfedge.clear();
  c.edgeHalfedge.reserve(numHalfedges / 2);
  for (Index h = 0; h < numHalfedges; ++h) {
    if (h < c.twin[h]) {
      c.edgeOfHalfedge[h] = static_cast<Index>(c.edgeHalfedge.size());
      c.edgeHalfedge.push_back(h);
    }
  }
  parallelRanges(numHalfedges, [&](std::size_t begin, std::size_t end) {
    for (std::size_t h = begin; h < end; ++h)
      if (c.twin[h] < h) c.edgeOfHalfedge[h] = c.edgeOfHalfedge[c.twin[h]];
  });
}

InputError meshError(const TriangleMesh& mesh, std::string element, std::string message) {
  return InputError{mesh.sourceName, std::move(element), std::move(message)};
}

std::string edgeName(Index a, Index b) {
  return "edge (" + std::to_string(a) + ", " + std::to_string(b) + ")";
}

/// Level-0 connectivity by searching each half-edge's twin among the outgoing half-edges of
/// its destination (a CSR of half-edges by origin): O(V + F * valence). Every problem that
/// would make the rules ill-defined is an InputError naming its element.
Expected<Connectivity> buildConnectivity(const TriangleMesh& mesh, bool allowBoundary, bool ignoreBoundaryTag) {
  const auto& tris = mesh.triangles;
  const std::size_t numVertices = mesh.positions.size();
  if (tris.empty()) return meshError(mesh, "", "the mesh has no faces");
  if (3 * static_cast<std::uint64_t>(tris.size()) > kMaxIndexCount || numVertices > kMaxIndexCount)
    return meshError(mesh, "", "the mesh is too large for 32-bit indices");
  for (Index f = 0; f < tris.size(); ++f) {
    const Triangle& t = tris[f];
    for (Index v : t)
      if (v >= numVertices)
        return meshError(mesh, mesh.describeTriangle(f),
                         "vertex index " + std::to_string(v) + " is out of range");
    if (t[0] == t[1] || t[1] == t[2] || t[2] == t[0])
      return meshError(mesh, mesh.describeTriangle(f), "the face repeats a vertex");
  }

  // Outgoing half-edges of each vertex (counting sort by origin).
  const Index numHalfedges = static_cast<Index>(3 * tris.size());
  std::vector<Index> outOffset(numVertices + 1, 0);
  for (const Triangle& t : tris)
    for (Index v : t) ++outOffset[v + 1];
  for (std::size_t v = 0; v < numVertices; ++v) outOffset[v + 1] += outOffset[v];
  std::vector<Index> outHalfedges(numHalfedges);
  {
    std::vector<Index> fill(outOffset.begin(), outOffset.end() - 1);
    for (Index h = 0; h < numHalfedges; ++h) outHalfedges[fill[origin(tris, h)]++] = h;
  }

  Connectivity c;
  c.twin.resize(numHalfedges);
  parallelRanges(numHalfedges, [&](std::size_t begin, std::size_t end) {
    for (std::size_t hh = begin; hh < end; ++hh) {
      const Index h = static_cast<Index>(hh);
      const Index a = origin(tris, h), b = destination(tris, h);
      int sameDirection = 0, opposite = 0;
      Index found = kNoTwin;
      for (Index i = outOffset[a]; i < outOffset[a + 1]; ++i)
        if (destination(tris, outHalfedges[i]) == b) ++sameDirection;
      for (Index i = outOffset[b]; i < outOffset[b + 1]; ++i)
        if (destination(tris, outHalfedges[i]) == a) {
          ++opposite;
          found = outHalfedges[i];
        }
      if (sameDirection > 1) found = kDuplicateHalfedge;
      else if (opposite > 1) found = kManyTwins;
      c.twin[h] = found;
    }
  });
  for (Index h = 0; h < numHalfedges; ++h) {
    const Index t = c.twin[h];
    const Index a = origin(tris, h), b = destination(tris, h);
    // Only for a message: formatting it for every half-edge was most of this loop's time.
    auto where = [&] { return mesh.describeTriangle(h / 3) + ", " + edgeName(a, b); };
    // VTX_BOUNDARY_NONE (`t interpolateboundary 0`) makes OpenSubdiv treat the faces at the
    // boundary as holes; not modelled, so refused where it matters (on open meshes).
    if (t == kNoTwin && allowBoundary && mesh.tags.interpolateBoundary == 0 && !ignoreBoundaryTag)
      return meshError(mesh, where(),
                       "boundary interpolation 'none' (t interpolateboundary 0) is not supported; use 1 "
                       "(edge and corner) or 2 (edge only)");
    if (t < kManyTwins || (t == kNoTwin && allowBoundary)) continue;
    if (t == kNoTwin)
      return meshError(mesh, where(), "boundary edge: boundaries/creases are not supported yet (issue 5)");
    if (t == kDuplicateHalfedge)
      return meshError(mesh, where(),
                       "the directed edge is used by two faces (inconsistent orientation or a non-manifold edge)");
    return meshError(mesh, where(), "non-manifold edge (more than two faces)");
  }

  // One outgoing half-edge per vertex: the smallest, or on the boundary the (only) outgoing
  // boundary half-edge. A vertex whose faces form more than one fan has more than one
  // outgoing boundary half-edge or a ring with fewer faces than outgoing half-edges.
  c.vertexHalfedge.assign(numVertices, kInvalidIndex);
  for (std::size_t v = 0; v < numVertices; ++v) {
    const Index degree = outOffset[v + 1] - outOffset[v];
    if (degree == 0) continue;  // unused vertex: kept as is (see applyVertexMask)
    c.vertexHalfedge[v] = outHalfedges[outOffset[v]];
    int boundaryHalfedges = 0;
    for (Index i = outOffset[v]; i < outOffset[v + 1]; ++i)
      if (c.twin[outHalfedges[i]] == kNoTwin) {
        if (boundaryHalfedges++ == 0) c.vertexHalfedge[v] = outHalfedges[i];
      }
    if (boundaryHalfedges > 1 || static_cast<Index>(ringFaces(c, c.vertexHalfedge[v])) != degree)
      return meshError(mesh, "vertex " + std::to_string(v),
                       "non-manifold vertex (its faces form more than one fan)");
  }
  numberEdges(c);
  return c;
}

/// Masks per valence, built once per call for valences 0..maxValence (no per-vertex work).
struct MaskTable {
  std::vector<loop::VertexMask> vertex, limit;
  std::vector<std::vector<double>> tangent0, tangent1;

  /// Covers the valences of the input and the regular valence of every new vertex.
  MaskTable(int inputMaxValence, bool withTangents) {
    const int maxValence = std::max(inputMaxValence, loop::kRegularValence);
    vertex.resize(maxValence + 1, {1.0, 0.0});
    limit.resize(maxValence + 1, {1.0, 0.0});
    if (withTangents) {
      tangent0.resize(maxValence + 1);
      tangent1.resize(maxValence + 1);
    }
    // Valences below 3 cannot occur on a valid closed mesh without degenerate faces; the
    // formulas are still OpenSubdiv's for them (it applies the smooth rule as well).
    for (int n = 1; n <= maxValence; ++n) {
      vertex[n] = loop::interiorVertexMask(n);
      limit[n] = loop::interiorLimitMask(n);
      if (withTangents)
        for (int k = 0; k < n; ++k) {
          tangent0[n].push_back(loop::interiorTangentWeight(n, k, 0));
          tangent1[n].push_back(loop::interiorTangentWeight(n, k, 1));
        }
    }
  }
};

int maxValenceOf(const Connectivity& c) {
  int maxValence = 0;
  for (Index h : c.vertexHalfedge)
    if (h != kInvalidIndex) maxValence = std::max(maxValence, ringValence(c, h));
  return maxValence;
}

/// The two boundary neighbours of boundary vertex v (h0 its outgoing boundary half-edge):
/// the end of h0 and, after walking the fan counter-clockwise, the start of the incoming
/// boundary half-edge. O(n).
inline std::array<Index, 2> boundaryNeighbors(const std::vector<Triangle>& tris, const Connectivity& c, Index h0) {
  Index h = h0;
  for (;;) {
    const Index previous = prevInFace(h);
    if (c.twin[previous] == kNoTwin) return {destination(tris, h0), origin(tris, previous)};
    h = c.twin[previous];
  }
}

/// The vertex rule of v: for an interior vertex center * p[v] + ring * (sum of its ring),
/// masks indexed by valence; for a boundary vertex the crease rule on its two boundary
/// neighbours (VTX_BOUNDARY_EDGE_ONLY: every boundary vertex is a crease vertex).
inline Vec3d applyVertexMask(const std::vector<Vec3d>& p, const std::vector<Triangle>& tris,
                             const Connectivity& c, Index v, const std::vector<loop::VertexMask>& masks,
                             const loop::CreaseVertexMask& crease) {
  const Index h0 = c.vertexHalfedge[v];
  if (h0 == kInvalidIndex) return p[v];
  if (c.twin[h0] == kNoTwin) {
    const auto [first, last] = boundaryNeighbors(tris, c, h0);
    return crease.center * p[v] + crease.creaseEnd * (p[first] + p[last]);
  }
  Vec3d sum(0.0);
  int n = 0;
  Index h = h0;
  do {
    sum += p[destination(tris, h)];
    ++n;
    h = c.twin[prevInFace(h)];
  } while (h != h0);
  const loop::VertexMask m = masks[n];
  return m.center * p[v] + m.ring * sum;
}

/// Positions of the child level: vertex rule for old vertices, edge rule for midpoints.
void applyRules(const std::vector<Vec3d>& p, const std::vector<Triangle>& tris, const Connectivity& c,
                const MaskTable& masks, std::vector<Vec3d>& out) {
  const std::size_t numVertices = p.size(), numEdges = c.edgeHalfedge.size();
  out.resize(numVertices + numEdges);
  parallelRanges(numVertices, [&](std::size_t begin, std::size_t end) {
    for (std::size_t v = begin; v < end; ++v)
      out[v] = applyVertexMask(p, tris, c, static_cast<Index>(v), masks.vertex, loop::creaseVertexMask());
  });
  constexpr loop::EdgeMask edgeMask = loop::interiorEdgeMask();
  constexpr loop::EdgeMask creaseMask = loop::creaseEdgeMask();
  parallelRanges(numEdges, [&](std::size_t begin, std::size_t end) {
    for (std::size_t e = begin; e < end; ++e) {
      const Index h = c.edgeHalfedge[e], t = c.twin[h];
      const Triangle& f = tris[h / 3];
      const Index k = h % 3;
      const Vec3d& a = p[f[k]];
      const Vec3d& b = p[f[(k + 1) % 3]];
      if (t == kNoTwin) {  // boundary edge: the sharp rule
        out[numVertices + e] = creaseMask.endpoint * (a + b);
        continue;
      }
      const Triangle& g = tris[t / 3];
      const Index j = t % 3;
      const Vec3d& opposite0 = p[f[(k + 2) % 3]];
      const Vec3d& opposite1 = p[g[(j + 2) % 3]];
      out[numVertices + e] = edgeMask.endpoint * (a + b) + edgeMask.opposite * (opposite0 + opposite1);
    }
  });
}

/// Child triangles (numbering convention of uniform.h) and the child's twins and vertex
/// half-edges, derived from the parent's without any search. O(F).
///
/// Child k (< 3) of face f has corner a_k at position k; parent side k (a_k -> a_{k+1}) is
/// split into side k of child k (from a_k) and side k of child k+1 (to a_{k+1}). If the
/// parent twin of side k is side j of face g, the halves swap: child k side k pairs with
/// child j+1 side j of g, and child k+1 side k with child j side j. Inner edges pair
/// child 0 side 1, child 1 side 2, child 2 side 0 with child 3 sides 1, 2, 0.
void childTopology(const std::vector<Triangle>& tris, const Connectivity& parent, Index parentVertices,
                   std::vector<Triangle>& childTris, Connectivity& child, bool needTwins) {
  const std::size_t numFaces = tris.size();
  childTris.resize(4 * numFaces);
  if (needTwins) child.twin.resize(12 * numFaces);
  parallelRanges(numFaces, [&](std::size_t begin, std::size_t end) {
    for (std::size_t ff = begin; ff < end; ++ff) {
      const Index f = static_cast<Index>(ff);
      const Triangle& t = tris[f];
      const Index m01 = parentVertices + parent.edgeOfHalfedge[3 * f + 0];
      const Index m12 = parentVertices + parent.edgeOfHalfedge[3 * f + 1];
      const Index m20 = parentVertices + parent.edgeOfHalfedge[3 * f + 2];
      childTris[4 * f + 0] = {t[0], m01, m20};
      childTris[4 * f + 1] = {m01, t[1], m12};
      childTris[4 * f + 2] = {m20, m12, t[2]};
      childTris[4 * f + 3] = {m12, m20, m01};
      if (!needTwins) continue;
      auto half = [](Index face, Index childIndex, Index side) { return 3 * (4 * face + childIndex) + side; };
      for (Index k = 0; k < 3; ++k) {
        const Index pt = parent.twin[3 * f + k];
        if (pt == kNoTwin) {  // boundary side: both halves are boundary half-edges
          child.twin[half(f, k, k)] = child.twin[half(f, (k + 1) % 3, k)] = kNoTwin;
          continue;
        }
        const Index g = pt / 3, j = pt % 3;
        child.twin[half(f, k, k)] = half(g, (j + 1) % 3, j);
        child.twin[half(f, (k + 1) % 3, k)] = half(g, j, j);
      }
      child.twin[half(f, 0, 1)] = half(f, 3, 1);
      child.twin[half(f, 3, 1)] = half(f, 0, 1);
      child.twin[half(f, 1, 2)] = half(f, 3, 2);
      child.twin[half(f, 3, 2)] = half(f, 1, 2);
      child.twin[half(f, 2, 0)] = half(f, 3, 0);
      child.twin[half(f, 3, 0)] = half(f, 2, 0);
    }
  });
  if (!needTwins) return;
  const std::size_t numEdges = parent.edgeHalfedge.size();
  child.vertexHalfedge.resize(parentVertices + numEdges);
  parallelRanges(parentVertices, [&](std::size_t begin, std::size_t end) {
    for (std::size_t v = begin; v < end; ++v) {
      // h = 3f + k leaves a_k; child k of f keeps a_k at corner k, so its side k leaves a_k.
      const Index h = parent.vertexHalfedge[v];
      child.vertexHalfedge[v] = h == kInvalidIndex ? kInvalidIndex : 3 * (4 * (h / 3) + h % 3) + h % 3;
    }
  });
  // The midpoint of side k of f lies in children k, k+1 and 3; its smallest outgoing
  // half-edge is in the smaller of children k and k+1: m01 -> m20 (child 0 side 1),
  // m12 -> m01 (child 1 side 2), m20 -> a0 (child 0 side 2).
  constexpr Index kMidpointChild[3] = {0, 1, 0}, kMidpointSide[3] = {1, 2, 2};
  parallelRanges(numEdges, [&](std::size_t begin, std::size_t end) {
    for (std::size_t e = begin; e < end; ++e) {
      const Index h = parent.edgeHalfedge[e], k = h % 3;
      // On a boundary edge the midpoint's outgoing boundary half-edge is the second half,
      // side k of child k+1.
      child.vertexHalfedge[parentVertices + e] = parent.twin[h] == kNoTwin
                                                     ? 3 * (4 * (h / 3) + (k + 1) % 3) + k
                                                     : 3 * (4 * (h / 3) + kMidpointChild[k]) + kMidpointSide[k];
    }
  });
}

Status checkSize(const TriangleMesh& mesh, std::uint64_t faces, std::uint64_t vertices) {
  if (3 * faces > kMaxIndexCount || vertices > kMaxIndexCount)
    return meshError(mesh, "", "the refined mesh would exceed 32-bit indices (" + std::to_string(faces) +
                                   " triangles)");
  return Status::success();
}

/// The refinement state carried from level to level.
struct Level {
  std::vector<Vec3d> positions;
  std::vector<Triangle> triangles;
  Connectivity connectivity;
};

/// One step; `needChildEdges` numbers the child's edges (needed if it is refined again),
/// `needChildTwins` keeps its twins (needed for edges, limit projection and normals).
void refineLevel(const Level& parent, const MaskTable& masks, bool needChildTwins, bool needChildEdges,
                 Level& child) {
  applyRules(parent.positions, parent.triangles, parent.connectivity, masks, child.positions);
  childTopology(parent.triangles, parent.connectivity, static_cast<Index>(parent.positions.size()),
                child.triangles, child.connectivity, needChildTwins || needChildEdges);
  if (needChildEdges) numberEdges(child.connectivity);
}

/// Limit positions of the child level computed from the parent level, with local access
/// only (the child's rings are scattered over the child arrays; the parent's are 4x fewer
/// and each midpoint's ring lies in its two parent faces):
///  - a parent vertex keeps its limit point under subdivision, so its limit is the limit
///    mask applied to the parent ring;
///  - the midpoint m of interior parent edge (a, b) with opposite vertices c, d is a regular
///    child vertex whose child ring is a', b', m(b,c), m(c,a), m(a,d), m(d,b) (a' = child of
///    a), so its limit is 1/2 m + 1/12 (sum of those six child positions);
///  - the midpoint of a boundary edge is a boundary vertex between a' and b': crease limit.
/// Same values as the limit mask on the child level, up to rounding. O(V + E).
void limitFromParent(const Level& parent, const std::vector<Vec3d>& child, const MaskTable& masks,
                     std::vector<Vec3d>& limit) {
  const std::size_t numVertices = parent.positions.size();
  const Connectivity& c = parent.connectivity;
  const std::size_t numEdges = c.edgeHalfedge.size();
  limit.resize(numVertices + numEdges);
  parallelRanges(numVertices, [&](std::size_t begin, std::size_t end) {
    for (std::size_t v = begin; v < end; ++v)
      limit[v] = applyVertexMask(parent.positions, parent.triangles, c, static_cast<Index>(v), masks.limit, loop::creaseLimitMask());
  });
  const loop::VertexMask regular = loop::interiorLimitMask(loop::kRegularValence);
  constexpr loop::CreaseVertexMask crease = loop::creaseLimitMask();
  parallelRanges(numEdges, [&](std::size_t begin, std::size_t end) {
    for (std::size_t e = begin; e < end; ++e) {
      const Index h = c.edgeHalfedge[e], t = c.twin[h];
      const Index f = h / 3, k = h % 3;
      const Triangle& tf = parent.triangles[f];
      if (t == kNoTwin) {  // a boundary midpoint: crease limit along the boundary a' m b'
        limit[numVertices + e] =
            crease.center * child[numVertices + e] + crease.creaseEnd * (child[tf[k]] + child[tf[(k + 1) % 3]]);
        continue;
      }
      const Index g = t / 3, j = t % 3;
      // In f the other two sides are k+1 (b -> c) and k+2 (c -> a); likewise in g.
      Vec3d ring = child[tf[k]] + child[tf[(k + 1) % 3]];
      ring += child[numVertices + c.edgeOfHalfedge[3 * f + (k + 1) % 3]];
      ring += child[numVertices + c.edgeOfHalfedge[3 * f + (k + 2) % 3]];
      ring += child[numVertices + c.edgeOfHalfedge[3 * g + (j + 1) % 3]];
      ring += child[numVertices + c.edgeOfHalfedge[3 * g + (j + 2) % 3]];
      limit[numVertices + e] = regular.center * child[numVertices + e] + regular.ring * ring;
    }
  });
}

/// Unit limit normal of a boundary vertex from OpenSubdiv's crease limit tangent masks
/// (assignCreaseLimitTangentMasks) with the crease ends at ring positions 0 and n - 1 (our
/// ring starts at the outgoing boundary edge, which is followed by a face counter-clockwise,
/// as OpenSubdiv's leading edge): tangent 1 along the boundary, tangent 2 across the
/// surface, normal = t1 x t2. O(n), no allocation.
Vec3d boundaryNormal(const std::vector<Vec3d>& p, const std::vector<Triangle>& tris, const Connectivity& c, Index v) {
  const Index h0 = c.vertexHalfedge[v];
  const int faces = ringFaces(c, h0);
  const int interiorEdges = faces - 1;  // n - 2 edges between the two boundary edges
  const auto [first, last] = boundaryNeighbors(tris, c, h0);
  const Vec3d t1 = 1.5 * p[first] - 1.5 * p[last];
  Vec3d t2(0.0);
  if (interiorEdges == 0) {
    t2 = -6.0 * p[v] + 3.0 * (p[first] + p[last]);
  } else if (interiorEdges == 1) {
    t2 = -3.0 * p[v] + 3.0 * p[destination(tris, c.twin[prevInFace(h0)])];
  } else if (interiorEdges == 2) {
    constexpr double kRoot3 = 1.73205080756887729352, kRoot3by2 = kRoot3 * 0.5;
    const Index h1 = c.twin[prevInFace(h0)];
    const Index h2 = c.twin[prevInFace(h1)];
    t2 = -kRoot3 * p[v] - kRoot3by2 * (p[first] + p[last]) + kRoot3 * (p[destination(tris, h1)] + p[destination(tris, h2)]);
  } else {
    const double theta = std::numbers::pi / (interiorEdges + 1);
    t2 = -3.0 * std::sin(theta) * (p[first] + p[last]);
    const double edgeCoefficient = -3.0 * 2.0 * (std::cos(theta) - 1.0);
    Index h = c.twin[prevInFace(h0)];
    for (int i = 1; i <= interiorEdges; ++i) {
      t2 += edgeCoefficient * std::sin(i * theta) * p[destination(tris, h)];
      h = c.twin[prevInFace(h)];
    }
  }
  const Vec3d normal = glm::cross(t1, t2);
  const double length = glm::length(normal);
  return length > 0.0 ? normal / length : Vec3d(0.0);
}

// ---- Sharp features: creases, corners, EDGE_AND_CORNER boundaries (issue 5) ----
//
// The feature state of a level is a sharpness per half-edge (both halves of an edge hold the
// same value; boundary half-edges are infinitely sharp) and per vertex. The vertex rules of a
// level follow from it (loop::vertexRule); one step maps the state to the child's with
// OpenSubdiv's decay (crease_rules.h). This path is taken only for meshes with tags or with
// EDGE_AND_CORNER corners; untagged meshes keep the faster paths above.

/// Resolved boundary interpolation and crease method of one refinement.
struct FeatureSettings {
  bool edgeAndCorner = false;
  loop::CreaseMethod method = loop::CreaseMethod::Uniform;
};

Expected<FeatureSettings> resolveFeatures(const TriangleMesh& mesh, BoundaryInterpolation boundary,
                                          CreaseMethodChoice crease) {
  FeatureSettings settings;
  const int tag = mesh.tags.interpolateBoundary;
  if (tag < -1 || tag > 2)
    return meshError(mesh, "tag interpolateboundary",
                     "unknown boundary interpolation " + std::to_string(tag) + " (0, 1 or 2)");
  settings.edgeAndCorner = boundary == BoundaryInterpolation::EdgeAndCorner ||
                           (boundary == BoundaryInterpolation::FromTags && tag == 1);
  if (crease == CreaseMethodChoice::FromTags) {
    if (mesh.tags.creaseMethod < -1 || mesh.tags.creaseMethod > 1)
      return meshError(mesh, "tag creasemethod",
                       "unknown crease method " + std::to_string(mesh.tags.creaseMethod) + " (0 or 1)");
    settings.method = mesh.tags.creaseMethod == 1 ? loop::CreaseMethod::Chaikin : loop::CreaseMethod::Uniform;
  } else {
    settings.method = crease == CreaseMethodChoice::Chaikin ? loop::CreaseMethod::Chaikin : loop::CreaseMethod::Uniform;
  }
  return settings;
}

bool hasBoundary(const Connectivity& c) {
  return std::any_of(c.twin.begin(), c.twin.end(), [](Index t) { return t == kNoTwin; });
}

struct Sharpness {
  std::vector<float> halfedge;  ///< per half-edge (3F)
  std::vector<float> vertex;    ///< per vertex
};

/// A half-edge of edge (a, b) (either direction), or kInvalidIndex. O(valence of a).
Index findHalfedge(const std::vector<Triangle>& tris, const Connectivity& c, Index a, Index b) {
  const Index h0 = c.vertexHalfedge[a];
  if (h0 == kInvalidIndex) return kInvalidIndex;
  Index h = h0;
  do {
    if (destination(tris, h) == b) return h;
    const Index previous = prevInFace(h);
    if (origin(tris, previous) == b) return previous;
    h = c.twin[previous];
  } while (h != h0 && h != kNoTwin);
  return kInvalidIndex;
}

/// Level-0 feature state from the tags, as Far's TopologyRefinerFactory builds it
/// (prepareComponentTagsAndSharpness): tagged sharpness as given (a repeated tag: the last
/// wins), boundary edges infinitely sharp, with EDGE_AND_CORNER every vertex of one face and
/// two edges infinitely sharp. O(V + F + tags * valence).
Expected<Sharpness> initialSharpness(const TriangleMesh& mesh, const Connectivity& c, bool edgeAndCorner) {
  Sharpness sharp;
  sharp.halfedge.assign(c.twin.size(), 0.0f);
  sharp.vertex.assign(mesh.positions.size(), 0.0f);
  for (std::size_t i = 0; i < mesh.tags.creases.size(); ++i) {
    const EdgeSharpness& tag = mesh.tags.creases[i];
    const std::string element = "crease tag " + std::to_string(i) + " on " + edgeName(tag.v0, tag.v1);
    if (!std::isfinite(tag.sharpness)) return meshError(mesh, element, "the sharpness is not finite");
    const Index h = tag.v0 < mesh.positions.size() && tag.v1 < mesh.positions.size()
                        ? findHalfedge(mesh.triangles, c, tag.v0, tag.v1)
                        : kInvalidIndex;
    if (h == kInvalidIndex) return meshError(mesh, element, "the tag names no edge of the mesh");
    sharp.halfedge[h] = tag.sharpness;
    if (c.twin[h] != kNoTwin) sharp.halfedge[c.twin[h]] = tag.sharpness;
  }
  for (std::size_t i = 0; i < mesh.tags.corners.size(); ++i) {
    const VertexSharpness& tag = mesh.tags.corners[i];
    const std::string element = "corner tag " + std::to_string(i) + " on vertex " + std::to_string(tag.vertex);
    if (!std::isfinite(tag.sharpness)) return meshError(mesh, element, "the sharpness is not finite");
    if (tag.vertex >= mesh.positions.size()) return meshError(mesh, element, "the vertex index is out of range");
    sharp.vertex[tag.vertex] = tag.sharpness;
  }
  for (std::size_t h = 0; h < c.twin.size(); ++h)
    if (c.twin[h] == kNoTwin) sharp.halfedge[h] = loop::kInfiniteSharpness;
  if (edgeAndCorner)
    for (std::size_t v = 0; v < mesh.positions.size(); ++v) {
      const Index h0 = c.vertexHalfedge[v];
      if (h0 != kInvalidIndex && c.twin[h0] == kNoTwin && ringFaces(c, h0) == 1)
        sharp.vertex[v] = loop::kInfiniteSharpness;
    }
  return sharp;
}

/// One vertex's edges in OpenSubdiv's order: counter-clockwise from the vertex's half-edge
/// (for a boundary vertex from its outgoing boundary edge to its incoming one). Reused
/// scratch, so a parallel chunk allocates once.
struct Ring {
  std::vector<Index> neighbor;     ///< the other end of each edge
  std::vector<Index> halfedge;     ///< a half-edge of each edge (outgoing, except the last boundary edge)
  std::vector<float> sharpness;    ///< of each edge
  std::vector<float> childSharpness;  ///< of the child edge at this vertex, after one step
  std::vector<double> weight;      ///< mask weights per edge (scratch)
  std::vector<double> childWeight;
  bool boundary = false;

  void gather(const std::vector<Triangle>& tris, const Connectivity& c, const std::vector<float>& halfSharpness,
              Index h0) {
    neighbor.clear();
    halfedge.clear();
    sharpness.clear();
    boundary = c.twin[h0] == kNoTwin;
    Index h = h0;
    do {
      neighbor.push_back(destination(tris, h));
      halfedge.push_back(h);
      sharpness.push_back(halfSharpness[h]);
      const Index previous = prevInFace(h);
      if (c.twin[previous] == kNoTwin) {
        neighbor.push_back(origin(tris, previous));
        halfedge.push_back(previous);
        sharpness.push_back(halfSharpness[previous]);
        break;
      }
      h = c.twin[previous];
    } while (h != h0);
  }
  [[nodiscard]] int size() const { return static_cast<int>(neighbor.size()); }
};

int countSharp(const std::vector<float>& s) {
  return static_cast<int>(std::count_if(s.begin(), s.end(), [](float x) { return loop::isSharp(x); }));
}

/// Weights of rule `rule` for a vertex with ring sharpness `s` (crease_rules.h), with the
/// tabulated smooth mask. O(n).
double ruleMask(loop::VertexRule rule, const std::vector<float>& s, const MaskTable& masks, std::vector<double>& ring) {
  return loop::vertexRuleMask(rule, s, masks.vertex[s.size()], ring);
}

/// The weights of parent vertex v's refined position (returned: the centre weight; the
/// ring's in ring.weight) and the child sharpness of its edges (ring.childSharpness)
/// (Sdc::Scheme::ComputeVertexVertexMask with the parent's and the child's rule, blended by
/// the fractional weight when they differ). Independent of the positions. O(n).
double sharpVertexWeights(float vertexSharpness, Ring& ring, const MaskTable& masks, loop::CreaseMethod method) {
  const int n = ring.size();
  ring.childSharpness.resize(n);
  for (int i = 0; i < n; ++i)
    ring.childSharpness[i] = loop::subdivideEdgeSharpnessAtVertex(ring.sharpness[i], ring.sharpness, method);
  const float childVertexSharpness = loop::decrementSharpness(vertexSharpness);
  const loop::VertexRule parentRule = loop::vertexRule(vertexSharpness, countSharp(ring.sharpness));
  const loop::VertexRule childRule = loop::vertexRule(childVertexSharpness, countSharp(ring.childSharpness));
  double center = 0.0;
  if (parentRule == loop::VertexRule::Smooth || parentRule == loop::VertexRule::Dart) {
    center = ruleMask(loop::VertexRule::Smooth, ring.sharpness, masks, ring.weight);
  } else {
    center = ruleMask(parentRule, ring.sharpness, masks, ring.weight);
    if (childRule != parentRule) {
      const double childCenter = ruleMask(childRule, ring.childSharpness, masks, ring.childWeight);
      const double parentWeight = loop::fractionalWeightAtVertex(vertexSharpness, childVertexSharpness, ring.sharpness,
                                                                 ring.childSharpness, method);
      const double childWeight = 1.0 - parentWeight;
      center = parentWeight * center + childWeight * childCenter;
      for (int i = 0; i < n; ++i) ring.weight[i] = parentWeight * ring.weight[i] + childWeight * ring.childWeight[i];
    }
  }
  return center;
}

/// The refined position of parent vertex v from its weights (sharpVertexWeights); the
/// expression StepStencils::Kind::Weighted repeats. Fills ring.childSharpness. O(n).
Vec3d sharpVertexPoint(const std::vector<Vec3d>& p, Index v, float vertexSharpness, Ring& ring,
                       const MaskTable& masks, loop::CreaseMethod method) {
  const double center = sharpVertexWeights(vertexSharpness, ring, masks, method);
  Vec3d out = center * p[v];
  for (int i = 0; i < ring.size(); ++i)
    if (ring.weight[i] != 0.0) out += ring.weight[i] * p[ring.neighbor[i]];
  return out;
}

/// One step of the sharp path: child positions (vertex points, then edge points) and the
/// child's feature state (child half-edges 3 (4f + c) + side as in childTopology).
/// Cost O(V + F * valence).
void applySharpRules(const std::vector<Vec3d>& p, const std::vector<Triangle>& tris, const Connectivity& c,
                     const Sharpness& sharp, const MaskTable& masks, loop::CreaseMethod method,
                     std::vector<Vec3d>& out, Sharpness& child) {
  const std::size_t numVertices = p.size(), numEdges = c.edgeHalfedge.size(), numFaces = tris.size();
  out.resize(numVertices + numEdges);
  // Child sharpness of the half of edge(h) at origin(h), written by origin(h)'s pass.
  std::vector<float> childAtOrigin(c.twin.size(), loop::kInfiniteSharpness);
  child.vertex.assign(numVertices + numEdges, 0.0f);
  parallelRanges(numVertices, [&](std::size_t begin, std::size_t end) {
    Ring ring;
    for (std::size_t vv = begin; vv < end; ++vv) {
      const Index v = static_cast<Index>(vv);
      child.vertex[v] = loop::decrementSharpness(sharp.vertex[v]);
      const Index h0 = c.vertexHalfedge[v];
      if (h0 == kInvalidIndex) {
        out[v] = p[v];
        continue;
      }
      ring.gather(tris, c, sharp.halfedge, h0);
      out[v] = sharpVertexPoint(p, v, sharp.vertex[v], ring, masks, method);
      for (int i = 0; i < ring.size(); ++i)
        if (origin(tris, ring.halfedge[i]) == v) childAtOrigin[ring.halfedge[i]] = ring.childSharpness[i];
    }
  });
  constexpr loop::EdgeMask smooth = loop::interiorEdgeMask();
  constexpr loop::EdgeMask crease = loop::creaseEdgeMask();
  parallelRanges(numEdges, [&](std::size_t begin, std::size_t end) {
    for (std::size_t e = begin; e < end; ++e) {
      const Index h = c.edgeHalfedge[e], t = c.twin[h];
      const Triangle& f = tris[h / 3];
      const Index k = h % 3;
      const Vec3d& a = p[f[k]];
      const Vec3d& b = p[f[(k + 1) % 3]];
      const float s = sharp.halfedge[h];
      const bool childCrease =
          loop::isSharp(childAtOrigin[h]) && (t == kNoTwin || loop::isSharp(childAtOrigin[t]));
      if (loop::isSharp(s) && childCrease) {  // Sdc: child rule crease -> the sharp rule
        out[numVertices + e] = crease.endpoint * (a + b);
        continue;
      }
      // t exists: a boundary edge is infinitely sharp, so its children are sharp.
      const Triangle& g = tris[t / 3];
      const Vec3d& opposite0 = p[f[(k + 2) % 3]];
      const Vec3d& opposite1 = p[g[(t % 3 + 2) % 3]];
      if (loop::isSmooth(s)) {
        out[numVertices + e] = smooth.endpoint * (a + b) + smooth.opposite * (opposite0 + opposite1);
        continue;
      }
      // Semi-sharp edge whose child is not a crease: blend by the parent's sharpness
      // (ComputeEdgeVertexMask; Chaikin can leave one child sharp, the weight can exceed 1).
      const double parentWeight = s;
      const double childWeight = 1.0 - parentWeight;
      const double endpoint = parentWeight * 0.5 + childWeight * smooth.endpoint;
      const double opposite = childWeight * smooth.opposite;
      out[numVertices + e] = endpoint * a + endpoint * b + opposite * opposite0 + opposite * opposite1;
    }
  });
  child.halfedge.assign(12 * numFaces, 0.0f);
  parallelRanges(numFaces, [&](std::size_t begin, std::size_t end) {
    for (std::size_t f = begin; f < end; ++f)
      for (std::size_t k = 0; k < 3; ++k) {
        const Index h = static_cast<Index>(3 * f + k), t = c.twin[h];
        child.halfedge[3 * (4 * f + k) + k] = childAtOrigin[h];
        child.halfedge[3 * (4 * f + (k + 1) % 3) + k] = t == kNoTwin ? loop::kInfiniteSharpness : childAtOrigin[t];
      }
  });
}

/// OpenSubdiv's first edge of every child vertex, as an outgoing child half-edge. Far orders
/// a vertex's edges from a fixed first one (Vtr::TriRefinement::populateVertexEdgesFrom*):
/// a vertex child keeps its parent's first edge (its child half), the midpoint of an edge
/// starts with the half towards the edge's second vertex in the edge's first face, which is
/// always the face of lower index (our owner half-edge h < twin(h)); at level 0 the first
/// edge leaves the vertex in its lowest-index face (Level::orderVertexFacesAndEdges), i.e.
/// vertexHalfedge. Crease and corner tangent masks depend on this order. O(V + E).
std::vector<Index> childEdgeOrderStart(const Connectivity& parent, const std::vector<Index>& parentStart) {
  const std::size_t numVertices = parentStart.size(), numEdges = parent.edgeHalfedge.size();
  std::vector<Index> start(numVertices + numEdges);
  for (std::size_t v = 0; v < numVertices; ++v) {
    const Index h = parentStart[v];
    start[v] = h == kInvalidIndex ? kInvalidIndex : 3 * (4 * (h / 3) + h % 3) + h % 3;
  }
  for (std::size_t e = 0; e < numEdges; ++e) {
    const Index h = parent.edgeHalfedge[e], k = h % 3;
    start[numVertices + e] = 3 * (4 * (h / 3) + (k + 1) % 3) + k;
  }
  return start;
}

/// Limit position (and, if `normal`, the unit limit normal) of vertex v by the rule of its
/// level (PrimvarRefiner::Limit: ComputeVertexLimitMask with the level's rule). O(n).
Vec3d sharpLimit(const std::vector<Vec3d>& p, Index v, float vertexSharpness, const Ring& ring,
                 const MaskTable& masks, Vec3d* normal) {
  const int n = ring.size();
  const loop::VertexRule rule = loop::vertexRule(vertexSharpness, countSharp(ring.sharpness));
  Vec3d position(0.0), t1(0.0), t2(0.0);
  if (rule == loop::VertexRule::Smooth || rule == loop::VertexRule::Dart) {
    const loop::VertexMask m = masks.limit[n];
    Vec3d sum(0.0);
    for (int i = 0; i < n; ++i) sum += p[ring.neighbor[i]];
    position = m.center * p[v] + m.ring * sum;
    if (normal)
      for (int k = 0; k < n; ++k) {
        t1 += masks.tangent0[n][k] * p[ring.neighbor[k]];
        t2 += masks.tangent1[n][k] * p[ring.neighbor[k]];
      }
  } else if (rule == loop::VertexRule::Crease) {
    constexpr loop::CreaseVertexMask crease = loop::creaseLimitMask();
    const auto [first, last] = loop::creaseEnds(ring.sharpness);
    const Vec3d& e0 = p[ring.neighbor[first]];
    const Vec3d& e1 = p[ring.neighbor[last]];
    position = crease.center * p[v] + crease.creaseEnd * (e0 + e1);
    if (normal) {  // assignCreaseLimitTangentMasks
      t1 = 1.5 * e0 - 1.5 * e1;
      const int interiorEdges = last - first - 1;
      if (interiorEdges == 0) {
        t2 = -6.0 * p[v] + 3.0 * (e0 + e1);
      } else if (interiorEdges == 1) {
        t2 = -3.0 * p[v] + 3.0 * p[ring.neighbor[first + 1]];
      } else if (interiorEdges == 2) {
        constexpr double kRoot3 = 1.73205080756887729352, kRoot3by2 = kRoot3 * 0.5;
        t2 = -kRoot3 * p[v] - kRoot3by2 * (e0 + e1) +
             kRoot3 * (p[ring.neighbor[first + 1]] + p[ring.neighbor[first + 2]]);
      } else {
        const double theta = std::numbers::pi / (interiorEdges + 1);
        t2 = -3.0 * std::sin(theta) * (e0 + e1);
        const double edgeCoefficient = -3.0 * 2.0 * (std::cos(theta) - 1.0);
        for (int i = 1; i <= interiorEdges; ++i)
          t2 += edgeCoefficient * std::sin(i * theta) * p[ring.neighbor[first + i]];
      }
    }
  } else {
    position = p[v];
    if (normal) {  // assignCornerLimitTangentMasks: edges 0 and 1
      t1 = -3.0 * p[v] + 3.0 * p[ring.neighbor[0]];
      t2 = -3.0 * p[v] + 3.0 * p[ring.neighbor[1]];
    }
  }
  if (normal) {
    const Vec3d cross = glm::cross(t1, t2);
    const double length = glm::length(cross);
    *normal = length > 0.0 ? cross / length : Vec3d(0.0);
  }
  return position;
}

/// Whether the limit has several normals at the vertex of `ring` (split normals): 1 on an
/// interior crease (one per side), 2 at a corner of several faces (one per face), else 0.
std::uint8_t severalNormalsKind(const Ring& ring, float vertexSharpness) {
  const loop::VertexRule rule = loop::vertexRule(vertexSharpness, countSharp(ring.sharpness));
  const int faces = ring.boundary ? ring.size() - 1 : ring.size();
  if (rule == loop::VertexRule::Crease && !ring.boundary) return 1;
  return rule == loop::VertexRule::Corner && faces > 1 ? 2 : 0;
}

/// Split normals (TriangleMesh::normalIndices) of the sharp path's last level, `kind` per
/// vertex from severalNormalsKind: each triangle corner at such a vertex the normal of its own
/// side from OpenSubdiv's crease tangent masks over that side's ring (the ring started at the
/// side's clockwise crease end), or of its own face's two edges at a corner; out.normals (one
/// per vertex, OpenSubdiv's side) must be there. O(corners at such vertices x valence);
/// parallel over triangles.
void splitNormals(const std::vector<Vec3d>& p, const Connectivity& c, const Sharpness& sharpness, const MaskTable& masks,
                  const std::vector<std::uint8_t>& kind, TriangleMesh& out) {
  const std::vector<Triangle>& tris = out.triangles;
  if (std::none_of(kind.begin(), kind.end(), [](std::uint8_t k) { return k != 0; })) {
    out.normalIndices.clear();
    return;
  }
  const Vec3d unset(std::numeric_limits<double>::quiet_NaN());
  std::vector<std::array<Vec3d, 3>> corner(tris.size(), {unset, unset, unset});
  parallelRanges(tris.size(), [&](std::size_t begin, std::size_t end) {
    Ring ring;
    for (std::size_t t = begin; t < end; ++t)
      for (std::size_t j = 0; j < 3; ++j) {
        const Index v = tris[t][j];
        if (kind[v] == 0) continue;
        // The corner's outgoing half-edge; at a crease, clockwise to the side's first end.
        Index h = static_cast<Index>(3 * t + j);
        if (kind[v] == 1)
          while (!loop::isSharp(sharpness.halfedge[h])) h = nextInFace(c.twin[h]);
        ring.gather(tris, c, sharpness.halfedge, h);
        Vec3d normal(0.0);
        (void)sharpLimit(p, v, sharpness.vertex[v], ring, masks, &normal);
        corner[t][j] = normal;
      }
  });
  setCornerNormals(out, corner);
}

/// The feature state as tags of a mesh (the child of subdivideOnce): sharp non-boundary
/// edges and sharp vertices, with the resolved settings. O(F + V).
SubdivisionTags sharpnessTags(const std::vector<Triangle>& tris, const Connectivity& c, const Sharpness& sharp,
                              const FeatureSettings& settings) {
  SubdivisionTags tags;
  tags.interpolateBoundary = settings.edgeAndCorner ? 1 : 2;
  tags.creaseMethod = settings.method == loop::CreaseMethod::Chaikin ? 1 : 0;
  for (Index h = 0; h < c.twin.size(); ++h)
    if (c.twin[h] != kNoTwin && h < c.twin[h] && loop::isSharp(sharp.halfedge[h]))
      tags.creases.push_back({origin(tris, h), destination(tris, h), sharp.halfedge[h]});
  for (Index v = 0; v < sharp.vertex.size(); ++v)
    if (loop::isSharp(sharp.vertex[v])) tags.corners.push_back({v, sharp.vertex[v]});
  return tags;
}

/// What refineUniform and subdivideOnce share: level-0 connectivity, the resolved feature
/// settings, and the level-0 feature state when the sharp path is needed.
struct Prepared {
  Connectivity connectivity;
  FeatureSettings settings;
  bool sharpPath = false;
  Sharpness sharpness;
};

Expected<Prepared> prepare(const TriangleMesh& mesh, bool allowBoundary, BoundaryInterpolation boundary,
                           CreaseMethodChoice crease) {
  Expected<FeatureSettings> settings = resolveFeatures(mesh, boundary, crease);
  if (!settings) return settings.error();
  // An explicit boundary option overrides the tag, including a refused `none`.
  Expected<Connectivity> conn = buildConnectivity(mesh, allowBoundary, boundary != BoundaryInterpolation::FromTags);
  if (!conn) return conn.error();
  Prepared prepared;
  prepared.settings = *settings;
  prepared.connectivity = std::move(*conn);
  prepared.sharpPath = !mesh.tags.empty() || (prepared.settings.edgeAndCorner && hasBoundary(prepared.connectivity));
  if (prepared.sharpPath) {
    Expected<Sharpness> sharp = initialSharpness(mesh, prepared.connectivity, prepared.settings.edgeAndCorner);
    if (!sharp) return sharp.error();
    prepared.sharpness = std::move(*sharp);
  }
  return prepared;
}

}  // namespace

float largestFiniteSharpness(const SubdivisionTags& tags) {
  float largest = 0.0f;
  for (const EdgeSharpness& e : tags.creases)
    if (loop::isSemiSharp(e.sharpness)) largest = std::max(largest, e.sharpness);
  for (const VertexSharpness& v : tags.corners)
    if (loop::isSemiSharp(v.sharpness)) largest = std::max(largest, v.sharpness);
  return largest;
}

Expected<RefinementStep> subdivideOnce(const TriangleMesh& mesh, const StepOptions& options) {
  Expected<Prepared> prepared = prepare(mesh, options.allowBoundary, options.boundaryInterpolation, options.creaseMethod);
  if (!prepared) return prepared.error();
  const Connectivity& conn = prepared->connectivity;
  const std::uint64_t numEdges = conn.edgeHalfedge.size();
  if (Status s = checkSize(mesh, 4 * mesh.triangles.size(), mesh.positions.size() + numEdges); !s)
    return s.error();
  const MaskTable masks(maxValenceOf(conn), false);

  RefinementStep step;
  step.parentVertices = static_cast<Index>(mesh.positions.size());
  Connectivity childConnectivity;
  if (prepared->sharpPath) {
    Sharpness childSharpness;
    applySharpRules(mesh.positions, mesh.triangles, conn, prepared->sharpness, masks, prepared->settings.method,
                    step.child.positions, childSharpness);
    childTopology(mesh.triangles, conn, step.parentVertices, step.child.triangles, childConnectivity, true);
    step.child.tags = sharpnessTags(step.child.triangles, childConnectivity, childSharpness, prepared->settings);
  } else {
    applyRules(mesh.positions, mesh.triangles, conn, masks, step.child.positions);
    childTopology(mesh.triangles, conn, step.parentVertices, step.child.triangles, childConnectivity, false);
    if (prepared->settings.edgeAndCorner) step.child.tags.interpolateBoundary = 1;
  }
  step.edgeVertices.resize(numEdges);
  for (std::size_t e = 0; e < numEdges; ++e) {
    const Index h = conn.edgeHalfedge[e];
    step.edgeVertices[e] = {origin(mesh.triangles, h), destination(mesh.triangles, h)};
  }
  step.child.sourceName = mesh.sourceName;
  return step;
}

Expected<TriangleMesh> refineUniform(const TriangleMesh& mesh, const UniformOptions& options) {
  if (options.levels < 0)
    return meshError(mesh, "", "the number of levels must be >= 0 (got " + std::to_string(options.levels) + ")");
  Expected<Prepared> prepared = prepare(mesh, options.allowBoundary, options.boundaryInterpolation, options.creaseMethod);
  if (!prepared) return prepared.error();
  {
    // F_L = 4^L F; level l adds E_l = (3 F_l + B_l) / 2 <= 3 F_l vertices, and
    // sum_{l<L} 3 F_l = F_L - F bounds V_L - V.
    std::uint64_t faces = mesh.triangles.size();
    for (int l = 0; l < options.levels && faces <= kMaxIndexCount; ++l) faces *= 4;
    const std::uint64_t vertices = mesh.positions.size() + (faces - mesh.triangles.size());
    if (Status s = checkSize(mesh, faces, vertices); !s) return s.error();
  }
  const bool sharpPath = prepared->sharpPath;
  const MaskTable masks(maxValenceOf(prepared->connectivity), options.computeNormals);
  // Without normals the limit of the last level comes from the level before it (see
  // limitFromParent), so the last level needs no connectivity at all. Not on the sharp path:
  // there a vertex's rule can change in the last step.
  const bool limitFromParentLevel =
      !sharpPath && options.projectToLimit && !options.computeNormals && options.levels > 0;
  const bool needFinalTwins = sharpPath || options.computeNormals || (options.projectToLimit && !limitFromParentLevel);

  // Level 0 is the input itself; copy only what later levels overwrite.
  Level current;
  current.positions = mesh.positions;
  current.triangles = mesh.triangles;
  current.connectivity = std::move(prepared->connectivity);
  Sharpness sharpness = std::move(prepared->sharpness);
  std::vector<Index> edgeOrderStart;  // sharp path: OpenSubdiv's first edge per vertex
  if (sharpPath) edgeOrderStart = current.connectivity.vertexHalfedge;
  std::vector<Vec3d> limit;
  for (int l = 0; l < options.levels; ++l) {
    const bool last = l + 1 == options.levels;
    Level next;
    if (sharpPath) {
      Sharpness childSharpness;
      applySharpRules(current.positions, current.triangles, current.connectivity, sharpness, masks,
                      prepared->settings.method, next.positions, childSharpness);
      childTopology(current.triangles, current.connectivity, static_cast<Index>(current.positions.size()),
                    next.triangles, next.connectivity, true);
      if (!last) numberEdges(next.connectivity);
      sharpness = std::move(childSharpness);
      edgeOrderStart = childEdgeOrderStart(current.connectivity, edgeOrderStart);
    } else {
      refineLevel(current, masks, last ? needFinalTwins : true, !last, next);
      if (last && limitFromParentLevel) limitFromParent(current, next.positions, masks, limit);
    }
    current = std::move(next);
  }

  TriangleMesh out;
  out.sourceName = mesh.sourceName;
  out.triangles = std::move(current.triangles);
  const Connectivity& c = current.connectivity;
  const std::size_t numVertices = current.positions.size();
  if (sharpPath) {
    if (options.computeNormals) out.normals.assign(numVertices, Vec3d(0.0));
    if (options.projectToLimit) out.positions.resize(numVertices);
    std::vector<std::uint8_t> severalNormals(options.computeNormals ? numVertices : 0, 0);  // (severalNormalsKind)
    if (options.computeNormals || options.projectToLimit)
      parallelRanges(numVertices, [&](std::size_t begin, std::size_t end) {
        Ring ring;
        for (std::size_t vv = begin; vv < end; ++vv) {
          const Index v = static_cast<Index>(vv);
          const Index h0 = c.vertexHalfedge[v];
          if (h0 == kInvalidIndex) {
            if (options.projectToLimit) out.positions[v] = current.positions[v];
            continue;
          }
          // A boundary vertex's order is fixed (outgoing boundary edge first); an interior one
          // starts where OpenSubdiv's does, for its one-sided crease and corner tangents.
          ring.gather(out.triangles, c, sharpness.halfedge, c.twin[h0] == kNoTwin ? h0 : edgeOrderStart[v]);
          const Vec3d position = sharpLimit(current.positions, v, sharpness.vertex[v], ring, masks,
                                            options.computeNormals ? &out.normals[v] : nullptr);
          if (options.projectToLimit) out.positions[v] = position;
          if (options.computeNormals) severalNormals[v] = severalNormalsKind(ring, sharpness.vertex[v]);
        }
      });
    if (options.computeNormals) splitNormals(current.positions, c, sharpness, masks, severalNormals, out);
    if (!options.projectToLimit) out.positions = std::move(current.positions);
    return out;
  }
  if (options.computeNormals) {
    out.normals.resize(numVertices);
    parallelRanges(numVertices, [&](std::size_t begin, std::size_t end) {
      for (std::size_t v = begin; v < end; ++v) {
        const Index h0 = c.vertexHalfedge[v];
        if (h0 == kInvalidIndex) {
          out.normals[v] = Vec3d(0.0);
          continue;
        }
        if (c.twin[h0] == kNoTwin) {
          out.normals[v] = boundaryNormal(current.positions, out.triangles, c, static_cast<Index>(v));
          continue;
        }
        const int n = ringValence(c, h0);
        const double* w0 = masks.tangent0[n].data();
        const double* w1 = masks.tangent1[n].data();
        Vec3d t0(0.0), t1(0.0);
        Index h = h0;
        for (int k = 0; k < n; ++k) {
          const Vec3d& q = current.positions[destination(out.triangles, h)];
          t0 += w0[k] * q;
          t1 += w1[k] * q;
          h = c.twin[prevInFace(h)];
        }
        const Vec3d normal = glm::cross(t0, t1);
        const double length = glm::length(normal);
        out.normals[v] = length > 0.0 ? normal / length : Vec3d(0.0);
      }
    });
  }
  if (limitFromParentLevel) {
    out.positions = std::move(limit);
  } else if (options.projectToLimit) {
    out.positions.resize(numVertices);
    parallelRanges(numVertices, [&](std::size_t begin, std::size_t end) {
      for (std::size_t v = begin; v < end; ++v)
        out.positions[v] = applyVertexMask(current.positions, out.triangles, c, static_cast<Index>(v), masks.limit,
                                          loop::creaseLimitMask());
    });
  } else {
    out.positions = std::move(current.positions);
  }
  return out;
}

// StepStencils: see uniform.h. Each kind is the expression the step itself evaluates:
// applyVertexMask and the edge loop of applyRules (untagged meshes), sharpVertexPoint and
// the edge loop of applySharpRules (the sharp path), with their constants and operand order.
Expected<StepStencils> StepStencils::build(const TriangleMesh& mesh, const StepOptions& options,
                                           std::span<const Index> childVertices) {
  return buildWith(mesh, options, childVertices.size(),
                   [&](std::size_t i, const Connectivity& c, ChildSource& source) -> std::optional<InputError> {
                     const std::size_t numVertices = mesh.positions.size(), numEdges = c.edgeHalfedge.size();
                     const Index child = childVertices[i];
                     if (child >= numVertices + numEdges) {
                       return meshError(mesh, "", "StepStencils: child vertex " + std::to_string(child) +
                                                      " is past the step's " + std::to_string(numVertices + numEdges) +
                                                      " vertices");
                     }
                     source = child < numVertices ? ChildSource{child, kInvalidIndex}
                                                  : ChildSource{kInvalidIndex, c.edgeHalfedge[child - numVertices]};
                     return std::nullopt;
                   });
}

Expected<StepStencils> StepStencils::build(const TriangleMesh& mesh, const StepOptions& options,
                                           std::span<const StepPoint> childVertices) {
  return buildWith(mesh, options, childVertices.size(),
                   [&](std::size_t i, const Connectivity& c, ChildSource& source) -> std::optional<InputError> {
                     const StepPoint& point = childVertices[i];
                     const std::size_t numVertices = mesh.positions.size();
                     if (point.a >= numVertices || (!point.isVertex() && point.b >= numVertices)) {
                       return meshError(mesh, "", "StepStencils: vertex " + std::to_string(point.a) + " or " +
                                                      std::to_string(point.b) + " is not in the mesh");
                     }
                     if (point.isVertex()) {
                       source = {point.a, kInvalidIndex};
                       return std::nullopt;
                     }
                     const Index h = findHalfedge(mesh.triangles, c, point.a, point.b);
                     if (h == kInvalidIndex) {
                       return meshError(mesh, "", "StepStencils: the mesh has no edge " + std::to_string(point.a) +
                                                      "-" + std::to_string(point.b));
                     }
                     // The edge's own half-edge (Connectivity::edgeHalfedge): the smaller one.
                     source = {kInvalidIndex, std::min(h, c.twin[h])};
                     return std::nullopt;
                   });
}

template <class Resolve>
Expected<StepStencils> StepStencils::buildWith(const TriangleMesh& mesh, const StepOptions& options,
                                               std::size_t count, const Resolve& resolve) {
  Expected<Prepared> prepared = prepare(mesh, options.allowBoundary, options.boundaryInterpolation, options.creaseMethod);
  if (!prepared) return prepared.error();
  const Connectivity& c = prepared->connectivity;
  const std::vector<Triangle>& tris = mesh.triangles;
  const std::size_t numVertices = mesh.positions.size();
  const MaskTable masks(maxValenceOf(c), false);
  const loop::CreaseMethod method = prepared->settings.method;
  const bool sharpPath = prepared->sharpPath;
  const std::vector<float>& halfSharpness = prepared->sharpness.halfedge;
  StepStencils out;
  out.numParentVertices_ = numVertices;
  out.rules_.reserve(count);
  Ring ring;
  // Sharp path: the child sharpness of edge(h)'s half at origin(h), as the vertex pass of
  // applySharpRules records it (childAtOrigin).
  auto childSharpnessAtOrigin = [&](Index h) {
    ring.gather(tris, c, halfSharpness, c.vertexHalfedge[origin(tris, h)]);
    for (int i = 0; i < ring.size(); ++i)
      if (ring.halfedge[i] == h)
        return loop::subdivideEdgeSharpnessAtVertex(ring.sharpness[i], ring.sharpness, method);
    return loop::kInfiniteSharpness;  // not an outgoing half-edge of its origin: never set there
  };
  auto addPoints = [&](Rule& rule, std::initializer_list<Index> points) {
    rule.first = static_cast<std::uint32_t>(out.index_.size());
    rule.count = static_cast<std::uint32_t>(points.size());
    for (Index i : points) {
      out.index_.push_back(i);
      out.weight_.push_back(0.0);
    }
  };
  for (std::size_t point = 0; point < count; ++point) {
    Rule rule;
    ChildSource source;
    if (std::optional<InputError> error = resolve(point, c, source)) return *error;
    if (source.vertex != kInvalidIndex) {
      const Index v = source.vertex;
      rule.center = v;
      const Index h0 = c.vertexHalfedge[v];
      if (h0 == kInvalidIndex) {
        rule.kind = Kind::Copy;
      } else if (sharpPath) {
        ring.gather(tris, c, halfSharpness, h0);
        rule.kind = Kind::Weighted;
        rule.a = sharpVertexWeights(prepared->sharpness.vertex[v], ring, masks, method);
        rule.first = static_cast<std::uint32_t>(out.index_.size());
        for (int i = 0; i < ring.size(); ++i) {
          if (ring.weight[i] == 0.0) continue;
          out.index_.push_back(ring.neighbor[i]);
          out.weight_.push_back(ring.weight[i]);
        }
        rule.count = static_cast<std::uint32_t>(out.index_.size() - rule.first);
      } else if (c.twin[h0] == kNoTwin) {
        const auto [first, last] = boundaryNeighbors(tris, c, h0);
        constexpr loop::CreaseVertexMask crease = loop::creaseVertexMask();
        rule.kind = Kind::CenterEnds;
        rule.a = crease.center;
        rule.b = crease.creaseEnd;
        addPoints(rule, {first, last});
      } else {
        rule.kind = Kind::CenterRing;
        rule.first = static_cast<std::uint32_t>(out.index_.size());
        Index h = h0;
        do {
          out.index_.push_back(destination(tris, h));
          out.weight_.push_back(0.0);
          h = c.twin[prevInFace(h)];
        } while (h != h0);
        rule.count = static_cast<std::uint32_t>(out.index_.size() - rule.first);
        const loop::VertexMask m = masks.vertex[rule.count];
        rule.a = m.center;
        rule.b = m.ring;
      }
    } else {
      const Index h = source.halfedge, t = c.twin[h];
      const Triangle& f = tris[h / 3];
      const Index k = h % 3;
      const Index a = f[k], b = f[(k + 1) % 3];
      constexpr loop::EdgeMask smooth = loop::interiorEdgeMask();
      constexpr loop::EdgeMask crease = loop::creaseEdgeMask();
      bool ends = t == kNoTwin;
      float s = 0.0f;
      if (sharpPath) {
        s = halfSharpness[h];
        const bool childCrease = loop::isSharp(childSharpnessAtOrigin(h)) &&
                                 (t == kNoTwin || loop::isSharp(childSharpnessAtOrigin(t)));
        ends = loop::isSharp(s) && childCrease;
      }
      if (ends) {
        rule.kind = Kind::EdgeEnds;
        rule.a = crease.endpoint;
        addPoints(rule, {a, b});
      } else {
        const Triangle& g = tris[t / 3];
        const Index opposite0 = f[(k + 2) % 3], opposite1 = g[(t % 3 + 2) % 3];
        if (!sharpPath || loop::isSmooth(s)) {
          rule.kind = Kind::EdgeSmooth;
          rule.a = smooth.endpoint;
          rule.b = smooth.opposite;
        } else {
          const double parentWeight = s;
          const double childWeight = 1.0 - parentWeight;
          rule.kind = Kind::EdgeBlend;
          rule.a = parentWeight * 0.5 + childWeight * smooth.endpoint;
          rule.b = childWeight * smooth.opposite;
        }
        addPoints(rule, {a, b, opposite0, opposite1});
      }
    }
    out.rules_.push_back(rule);
  }
  return out;
}

void StepStencils::appendTerms(std::size_t i, std::vector<std::pair<Index, double>>& out) const {
  const Rule& rule = rules_[i];
  const Index* n = index_.data() + rule.first;
  switch (rule.kind) {
    case Kind::Copy: out.emplace_back(rule.center, 1.0); break;
    case Kind::CenterRing:
    case Kind::CenterEnds:
      out.emplace_back(rule.center, rule.a);
      for (std::uint32_t k = 0; k < rule.count; ++k) out.emplace_back(n[k], rule.b);
      break;
    case Kind::Weighted:
      out.emplace_back(rule.center, rule.a);
      for (std::uint32_t k = 0; k < rule.count; ++k) out.emplace_back(n[k], weight_[rule.first + k]);
      break;
    case Kind::EdgeEnds: out.emplace_back(n[0], rule.a), out.emplace_back(n[1], rule.a); break;
    case Kind::EdgeSmooth:
    case Kind::EdgeBlend:
      for (int k = 0; k < 4; ++k) out.emplace_back(n[k], k < 2 ? rule.a : rule.b);
      break;
  }
}

StepStencils::CombinationBounds StepStencils::combinationBounds() const {
  // Per rule its weights as appendTerms lists them: one per point apply reads.
  CombinationBounds out{0.0, 0.0, 0.0};
  constexpr double u = 0x1p-53;  // (the unit round-off)
  auto gammaUp = [](double k) { return roundUp(roundUp(k * u) / roundDown(1.0 - k * u)); };  // gamma_k = k u / (1 - k u)
  std::vector<std::pair<Index, double>> terms;
  for (std::size_t r = 0; r < rules_.size(); ++r) {
    terms.clear();
    appendTerms(r, terms);
    double sum = 0.0, absSum = 0.0;
    for (const auto& term : terms) sum += term.second, absSum += std::fabs(term.second);
    const auto count = static_cast<double>(terms.size());
    // The computed sums are within gamma_count absSum of the exact ones. apply's value: a
    // sum of `count` products in at most count + 2 roundings, so within gamma_(count + 3) of
    // sum_j |S_ij| |p_j| per coordinate (Higham, Lemma 3.1 and 3.5). (The exact absSum <=
    // computed / (1 - gamma) <= computed (1 + gamma_2k); the k here are count + 1, wider.)
    const double absBound = roundUp(absSum * (1.0 + gammaUp(2.0 * (count + 1.0))));
    const double sumError = roundUp(gammaUp(count + 1.0) * absBound);
    out.absWeightSum = std::max(out.absWeightSum, absBound);
    out.weightSumError = std::max(out.weightSumError, roundUp(roundUp(std::fabs(sum - 1.0)) + sumError));
    out.relativeRounding = std::max(out.relativeRounding, roundUp(gammaUp(count + 3.0) * absBound));
  }
  return out;
}

void StepStencils::apply(std::span<const Vec3d> p, std::span<Vec3d> out) const {
  LOOPBOUND_CHECK(p.size() == numParentVertices_ && out.size() == rules_.size());
  parallelRanges(rules_.size(), [&](std::size_t begin, std::size_t end) {
    for (std::size_t r = begin; r < end; ++r) {
      const Rule& rule = rules_[r];
      const Index* n = index_.data() + rule.first;
      switch (rule.kind) {
        case Kind::Copy: out[r] = p[rule.center]; break;
        case Kind::CenterRing: {
          Vec3d sum(0.0);
          for (std::uint32_t i = 0; i < rule.count; ++i) sum += p[n[i]];
          out[r] = rule.a * p[rule.center] + rule.b * sum;
          break;
        }
        case Kind::CenterEnds: out[r] = rule.a * p[rule.center] + rule.b * (p[n[0]] + p[n[1]]); break;
        case Kind::Weighted: {
          const double* w = weight_.data() + rule.first;
          Vec3d x = rule.a * p[rule.center];
          for (std::uint32_t i = 0; i < rule.count; ++i) x += w[i] * p[n[i]];
          out[r] = x;
          break;
        }
        case Kind::EdgeEnds: out[r] = rule.a * (p[n[0]] + p[n[1]]); break;
        case Kind::EdgeSmooth: out[r] = rule.a * (p[n[0]] + p[n[1]]) + rule.b * (p[n[2]] + p[n[3]]); break;
        case Kind::EdgeBlend: out[r] = rule.a * p[n[0]] + rule.a * p[n[1]] + rule.b * p[n[2]] + rule.b * p[n[3]]; break;
      }
    }
  });
}

}  // namespace loopbound::subdiv
