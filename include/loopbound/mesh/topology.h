// Adjacency of a validated manifold triangle mesh, built once into flat arrays for the hot
// paths (patch extraction, quadtree roots).
//
// The build does not go through OpenMesh's half-edge structure: bucketing half-edges by
// vertex gives the same adjacency several times faster (see the report in
// tests/test_topology.cpp, which checks rings, boundaries and neighbours against an
// OpenMesh TriMesh built from the same triangles). OpenMesh is used for OFF/PLY/STL input.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "loopbound/core/expected.h"
#include "loopbound/mesh/mesh.h"

namespace loopbound {

/// A side of a triangle: side k is the directed edge tri[k] -> tri[(k+1) % 3].
struct FaceSide {
  Index face = kInvalidIndex;
  std::uint8_t side = 0;
  [[nodiscard]] bool valid() const { return face != kInvalidIndex; }
  friend bool operator==(FaceSide, FaceSide) = default;
};

/// Precondition for build(): validateMesh(mesh) succeeded. All queries O(1).
/// Edges are numbered in increasing (min vertex, max vertex) order.
class MeshTopology {
 public:
  /// O(V + F) (plus a sort of each vertex's edges). Fails, naming the element, on
  /// out-of-range/repeated indices, non-manifold edges or vertices and inconsistent
  /// orientation, should such a mesh reach it without validation.
  static Expected<MeshTopology> build(const TriangleMesh& mesh);

  [[nodiscard]] Index numVertices() const { return static_cast<Index>(ringOffsets_.size() - 1); }
  [[nodiscard]] Index numFaces() const { return static_cast<Index>(triangles_.size()); }
  [[nodiscard]] Index numEdges() const { return static_cast<Index>(edgeVertices_.size()); }

  [[nodiscard]] const Triangle& triangle(Index f) const { return triangles_[f]; }

  /// The neighbour across side `side` of face `f`, as the neighbour's own side (the same
  /// edge traversed in the opposite direction); invalid on a boundary edge.
  [[nodiscard]] FaceSide neighbor(Index f, int side) const { return neighbors_[3 * f + side]; }

  /// Edge index of side `side` of face `f`.
  [[nodiscard]] Index edge(Index f, int side) const { return faceEdges_[3 * f + side]; }
  /// The endpoints in the direction edgeFaces(e)[0] traverses the edge (so edgeFaces(e)[1],
  /// if any, traverses it from [1] to [0]).
  [[nodiscard]] std::array<Index, 2> edgeVertices(Index e) const { return edgeVertices_[e]; }
  /// The one or two faces of edge e (second is kInvalidIndex on the boundary); the
  /// lower face index first.
  [[nodiscard]] std::array<Index, 2> edgeFaces(Index e) const { return edgeFaces_[e]; }
  [[nodiscard]] bool isBoundaryEdge(Index e) const { return edgeFaces_[e][1] == kInvalidIndex; }

  /// Edge neighbours of v in counter-clockwise order. For an interior vertex the order
  /// is cyclic; for a boundary vertex it starts at the boundary neighbour whose edge is
  /// followed by a face (counter-clockwise) and ends at the other boundary neighbour.
  [[nodiscard]] std::span<const Index> ring(Index v) const {
    return {ringVertices_.data() + ringOffsets_[v], ringVertices_.data() + ringOffsets_[v + 1]};
  }
  /// Number of edge neighbours (ring size); 0 for a vertex no triangle uses.
  [[nodiscard]] int valence(Index v) const { return static_cast<int>(ringOffsets_[v + 1] - ringOffsets_[v]); }
  /// Where v's ring starts in the concatenation of all rings in vertex order: ringOffset(v)
  /// + k is a dense index of (v, its k-th neighbour), below numRingEntries() (the sum of the
  /// valences: two per edge).
  [[nodiscard]] Index ringOffset(Index v) const { return ringOffsets_[v]; }
  [[nodiscard]] Index numRingEntries() const { return ringOffsets_.back(); }
  [[nodiscard]] bool isBoundaryVertex(Index v) const { return boundaryVertex_[v] != 0; }

 private:
  std::vector<Triangle> triangles_;
  std::vector<FaceSide> neighbors_;
  std::vector<Index> faceEdges_;
  std::vector<std::array<Index, 2>> edgeVertices_;
  std::vector<std::array<Index, 2>> edgeFaces_;
  std::vector<Index> ringOffsets_{0};
  std::vector<Index> ringVertices_;
  std::vector<std::uint8_t> boundaryVertex_;
};

}  // namespace loopbound
