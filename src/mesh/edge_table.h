// Undirected edges of a triangle mesh with the half-edges (face sides) that use them.
// The one adjacency build shared by validateMesh, computeMeshInfo and MeshTopology::build.
#pragma once

#include <array>
#include <span>
#include <vector>

#include "loopbound/mesh/mesh.h"

namespace loopbound::mesh_detail {

/// Half-edge h = 3 f + k is side k of face f: tri[k] -> tri[(k + 1) % 3].
inline Index halfedgeFace(Index h) { return h / 3; }
inline int halfedgeSide(Index h) { return static_cast<int>(h % 3); }
inline Index halfedgeFrom(const TriangleMesh& m, Index h) { return m.triangles[h / 3][h % 3]; }
inline Index halfedgeTo(const TriangleMesh& m, Index h) { return m.triangles[h / 3][(h + 1) % 3]; }
inline Index previousHalfedge(Index h) { return 3 * (h / 3) + (h + 2) % 3; }

/// Triangles with an out-of-range or repeated index are left out (usable(f) is false), so
/// that the table can be built for diagnosis of any mesh.
struct EdgeTable {
  std::vector<std::array<Index, 2>> endpoints;  ///< per edge (min vertex, max vertex), sorted
  std::vector<Index> halfedgeOffsets{0};        ///< CSR: edge e owns halfedges[offsets[e]..offsets[e+1])
  std::vector<Index> halfedges;                 ///< in increasing half-edge (= face) order
  std::vector<Index> edgeOfHalfedge;            ///< per half-edge, kInvalidIndex for unusable faces
  std::vector<std::uint8_t> usableFace;

  [[nodiscard]] Index numEdges() const { return static_cast<Index>(endpoints.size()); }
  [[nodiscard]] std::span<const Index> halfedgesOf(Index e) const {
    return {halfedges.data() + halfedgeOffsets[e], halfedges.data() + halfedgeOffsets[e + 1]};
  }
  [[nodiscard]] bool usable(Index f) const { return usableFace[f] != 0; }
  /// The edge between a and b, or kInvalidIndex. O(log n) in the number of edges.
  [[nodiscard]] Index find(Index a, Index b) const;
};

/// O(V + F), plus a sort of each vertex's (small) bucket of edges.
EdgeTable buildEdgeTable(const TriangleMesh& mesh);

/// Number of fans around each vertex: corners of the vertex joined when their faces share
/// an edge at the vertex (any number of faces per edge, orientation ignored). 0 for an
/// unreferenced vertex, 1 for a manifold one. O(F alpha(F)).
std::vector<Index> countFans(const TriangleMesh& mesh, const EdgeTable& table);

}  // namespace loopbound::mesh_detail
