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
/// empty mesh; NaN/Inf coordinates (vertex k); out-of-range or repeated indices and
/// zero-area triangles (face/line); non-manifold edges (more than two faces), inconsistent
/// orientation (an interior edge used twice in the same direction), non-manifold vertices
/// (faces around a vertex forming more than one fan); tags naming missing edges/vertices.
/// Cost O(V + F log F).
Status validateMesh(const TriangleMesh& mesh, const ValidateOptions& options = {});

/// Counts for `loopbound info`.
struct MeshInfo {
  std::size_t vertices = 0, triangles = 0, edges = 0;
  std::size_t boundaryEdges = 0, boundaryVertices = 0;
  std::size_t nonManifoldEdges = 0, nonManifoldVertices = 0;
  std::size_t creaseEdges = 0, cornerVertices = 0;
  std::size_t components = 0;
  long eulerCharacteristic = 0;
  std::map<int, std::size_t> valenceHistogram;  ///< valence (edge neighbours) -> vertex count
  Vec3d boundsMin{0.0}, boundsMax{0.0};
  double boundsDiagonal = 0.0;
};

/// Statistics; works on any mesh (also invalid ones, for diagnosis). O(V + F log F).
MeshInfo computeMeshInfo(const TriangleMesh& mesh);

}  // namespace loopbound
