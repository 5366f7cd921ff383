#include "loopbound/mesh/mesh.h"

#include <glm/common.hpp>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

namespace loopbound {

std::string TriangleMesh::describeTriangle(Index t) const {
  std::string s = "face " + std::to_string(t);
  if (t < triangleSourceFace.size() && triangleSourceFace[t] != t)
    s += " (input polygon " + std::to_string(triangleSourceFace[t]) + ")";
  if (t < triangleSourceLine.size() && triangleSourceLine[t] != 0)
    s = "line " + std::to_string(triangleSourceLine[t]) + " (" + s + ")";
  return s;
}

void setCornerNormals(TriangleMesh& mesh, std::span<const std::array<Vec3d, 3>> cornerNormals) {
  std::vector<Triangle>& indices = mesh.normalIndices;
  indices.clear();
  const bool any = std::any_of(cornerNormals.begin(), cornerNormals.end(), [](const std::array<Vec3d, 3>& corners) {
    return !std::isnan(corners[0].x) || !std::isnan(corners[1].x) || !std::isnan(corners[2].x);
  });
  if (!any) return;
  // Per vertex its further normals, a chain through nextExtra from firstExtra[v].
  std::vector<Index> firstExtra(mesh.positions.size(), kInvalidIndex), nextExtra;
  const std::size_t perVertex = mesh.normals.size();
  indices.resize(mesh.triangles.size());
  constexpr double kSame = 1.0 - 1e-12;
  for (std::size_t t = 0; t < indices.size(); ++t)
    for (std::size_t j = 0; j < 3; ++j) {
      const Index v = mesh.triangles[t][j];
      const Vec3d n = cornerNormals[t][j];
      Index chosen = v;
      if (!std::isnan(n.x) && glm::dot(n, mesh.normals[v]) < kSame) {
        chosen = kInvalidIndex;
        for (Index e = firstExtra[v]; e != kInvalidIndex && chosen == kInvalidIndex; e = nextExtra[e - perVertex])
          if (glm::dot(n, mesh.normals[e]) >= kSame) chosen = e;
        if (chosen == kInvalidIndex) {
          chosen = static_cast<Index>(mesh.normals.size());
          mesh.normals.push_back(n);
          nextExtra.push_back(firstExtra[v]);
          firstExtra[v] = chosen;
        }
      }
      indices[t][j] = chosen;
    }
}


double boundingBoxDiagonal(std::span<const Vec3d> points) {
  if (points.empty()) return 0.0;
  Vec3d lo = points.front(), hi = points.front();
  for (const Vec3d& p : points) {
    lo = glm::min(lo, p);
    hi = glm::max(hi, p);
  }
  return glm::length(hi - lo);
}

bool dropUnusedVertices(const TriangleMesh& mesh, TriangleMesh& compacted, std::vector<Index>* usedOut) {
  std::vector<Index> local;
  std::vector<Index>& used = usedOut != nullptr ? *usedOut : local;
  std::vector<Index> compactOf(mesh.positions.size(), kInvalidIndex);
  for (const Triangle& t : mesh.triangles)
    for (Index v : t)
      if (v < compactOf.size()) compactOf[v] = 0;  // used (numbered below)
  if (std::find(compactOf.begin(), compactOf.end(), kInvalidIndex) == compactOf.end()) return false;
  compacted = TriangleMesh{};
  used.clear();
  for (Index v = 0; v < static_cast<Index>(compactOf.size()); ++v) {
    if (compactOf[v] == kInvalidIndex) continue;
    compactOf[v] = static_cast<Index>(used.size());
    used.push_back(v);
    compacted.positions.push_back(mesh.positions[v]);
  }
  auto remap = [&](Index v) { return v < compactOf.size() ? compactOf[v] : kInvalidIndex; };
  for (const Triangle& t : mesh.triangles) compacted.triangles.push_back({remap(t[0]), remap(t[1]), remap(t[2])});
  compacted.tags = mesh.tags;  // the options as they are; the indexed tags rebuilt below
  compacted.tags.creases.clear();
  compacted.tags.corners.clear();
  for (const EdgeSharpness& e : mesh.tags.creases)
    if (remap(e.v0) != kInvalidIndex && remap(e.v1) != kInvalidIndex)
      compacted.tags.creases.push_back({remap(e.v0), remap(e.v1), e.sharpness});
  for (const VertexSharpness& c : mesh.tags.corners)
    if (remap(c.vertex) != kInvalidIndex) compacted.tags.corners.push_back({remap(c.vertex), c.sharpness});
  compacted.sourceName = mesh.sourceName;
  compacted.triangleSourceLine = mesh.triangleSourceLine;
  compacted.triangleSourceFace = mesh.triangleSourceFace;
  compacted.polygonsTriangulated = mesh.polygonsTriangulated;
  return true;
}

}  // namespace loopbound
