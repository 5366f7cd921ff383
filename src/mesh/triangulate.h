// Polygon triangulation shared by the OBJ and OpenMesh readers.
#pragma once

#include <vector>

#include "loopbound/mesh/mesh.h"

namespace loopbound::mesh_detail {

/// Polygons as read: corners[offsets[p] .. offsets[p+1]) with source line lines[p] (0 if
/// the format has none).
struct PolygonList {
  std::vector<Index> corners;
  std::vector<std::size_t> offsets{0};
  std::vector<Index> lines;
  [[nodiscard]] std::size_t size() const { return offsets.size() - 1; }
};

/// Fan-triangulates every polygon into mesh.triangles (keeping its orientation) and fills
/// triangleSourceFace / triangleSourceLine / polygonsTriangulated.
///
/// The fan apex is the polygon's first corner unless one of that fan's diagonals is
/// already an edge of the mesh (a polygon side or an earlier diagonal): then the first
/// apex whose diagonals are all new is used. Two quads sharing two consecutive sides (a
/// valence-2 vertex, e.g. suzanne.obj lines 1170-1171) would otherwise both get the same
/// diagonal and make it a non-manifold edge that the polygon mesh does not have.
/// O(total corners) expected (hash set of edges), O(n^2) for one n-gon in the worst case.
void triangulatePolygons(const PolygonList& polygons, TriangleMesh& mesh);

}  // namespace loopbound::mesh_detail
