// Input validation: everything the subdivision and bound code assumes of a mesh is
// checked here, once, and reported as an InputError naming the file and the element.
#pragma once

#include <cstddef>
#include <map>

#include "loopbound/core/expected.h"
#include "loopbound/mesh/mesh.h"

namespace loopbound {

struct ValidateOptions {
  bool allowBoundary = true;  ///< open meshes (boundary edges)
  bool allowTags = true;      ///< crease/corner tags present
};

/// Checks, in this order, and returns the first problem found:
/// empty mesh; NaN/Inf coordinates, or beyond kMaxCoordinateMagnitude = 2^500 (vertex k); out-of-range or repeated indices and
/// zero-area triangles (face/line; zero at single precision: 2 area <= FLT_EPSILON *
/// longest edge^2, since the input formats store float); non-manifold edges (more than two faces), inconsistent
/// orientation (an interior edge used twice in the same direction), non-manifold vertices
/// (faces around a vertex forming more than one fan); boundary edges if !allowBoundary;
/// tags if !allowTags, tags naming missing edges/vertices or non-finite sharpness.
/// Unreferenced vertices are allowed (they only have to be finite).
/// The InputError's file is mesh.sourceName, its element "vertex k", "edge (a, b)",
/// mesh.describeTriangle(f) or "crease tag i on edge (a, b)".
/// Cost O(V + F) plus a sort of each vertex's edges.
Status validateMesh(const TriangleMesh& mesh, const ValidateOptions& options = {});

/// Counts for `loopbound info`. Triangles with an out-of-range or repeated index are left
/// out of every count except `triangles`. Edges, valences, components, Euler
/// characteristic and bounds are over the vertices referenced by a triangle.
struct MeshInfo {
  std::size_t vertices = 0, triangles = 0, edges = 0;
  std::size_t unreferencedVertices = 0;  ///< vertices no (usable) triangle uses
  std::size_t boundaryEdges = 0, boundaryVertices = 0;
  /// nonManifoldVertices: incident faces form more than one fan, fans joined by any shared
  /// edge (so an endpoint of a non-manifold edge is not counted for that alone).
  std::size_t nonManifoldEdges = 0, nonManifoldVertices = 0;
  std::size_t creaseEdges = 0, cornerVertices = 0;  ///< tag entries (mesh.tags), not checked
  std::size_t components = 0;                        ///< connected through shared vertices
  long eulerCharacteristic = 0;                      ///< V_referenced - E + F
  std::map<int, std::size_t> valenceHistogram;  ///< valence (edge neighbours) -> vertex count
  Vec3d boundsMin{0.0}, boundsMax{0.0};
  double boundsDiagonal = 0.0;
};

/// Statistics; works on any mesh (also invalid ones, for diagnosis). O(V + F log F).
MeshInfo computeMeshInfo(const TriangleMesh& mesh);

}  // namespace loopbound
