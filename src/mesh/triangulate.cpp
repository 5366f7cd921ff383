#include "mesh/triangulate.h"

#include <algorithm>
#include <cstdint>
#include <unordered_set>

namespace loopbound::mesh_detail {
namespace {
std::uint64_t edgeKey(Index a, Index b) {
  return (std::uint64_t{std::min(a, b)} << 32) | std::uint64_t{std::max(a, b)};
}
}  // namespace

void triangulatePolygons(const PolygonList& polygons, TriangleMesh& mesh) {
  std::size_t triangles = 0;
  bool anyPolygon = false;
  for (std::size_t p = 0; p < polygons.size(); ++p) {
    const std::size_t n = polygons.offsets[p + 1] - polygons.offsets[p];
    triangles += n - 2;
    anyPolygon = anyPolygon || n > 3;
  }
  mesh.triangles.reserve(mesh.triangles.size() + triangles);
  mesh.triangleSourceFace.reserve(triangles);
  const bool haveLines = !polygons.lines.empty();
  if (haveLines) mesh.triangleSourceLine.reserve(triangles);

  // Every polygon side is an edge of the mesh; diagonals are added as they are chosen.
  std::unordered_set<std::uint64_t> edges;
  if (anyPolygon) {
    edges.reserve(2 * polygons.corners.size());
    for (std::size_t p = 0; p < polygons.size(); ++p) {
      const Index* c = polygons.corners.data() + polygons.offsets[p];
      const std::size_t n = polygons.offsets[p + 1] - polygons.offsets[p];
      for (std::size_t i = 0; i < n; ++i) edges.insert(edgeKey(c[i], c[(i + 1) % n]));
    }
  }

  for (std::size_t p = 0; p < polygons.size(); ++p) {
    const Index* c = polygons.corners.data() + polygons.offsets[p];
    const std::size_t n = polygons.offsets[p + 1] - polygons.offsets[p];
    std::size_t apex = 0;
    if (n > 3) {
      ++mesh.polygonsTriangulated;
      auto diagonalsAreNew = [&](std::size_t a) {
        for (std::size_t i = 2; i + 1 < n; ++i)
          if (edges.count(edgeKey(c[a], c[(a + i) % n]))) return false;
        return true;
      };
      for (std::size_t a = 0; a < n; ++a)
        if (diagonalsAreNew(a)) {
          apex = a;
          break;
        }
      for (std::size_t i = 2; i + 1 < n; ++i) edges.insert(edgeKey(c[apex], c[(apex + i) % n]));
    }
    for (std::size_t i = 1; i + 1 < n; ++i) {
      mesh.triangles.push_back({c[apex], c[(apex + i) % n], c[(apex + i + 1) % n]});
      mesh.triangleSourceFace.push_back(static_cast<Index>(p));
      if (haveLines) mesh.triangleSourceLine.push_back(polygons.lines[p]);
    }
  }
}

}  // namespace loopbound::mesh_detail
