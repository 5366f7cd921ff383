#include "loopbound/mesh/mesh.h"

#include <glm/common.hpp>

#include <algorithm>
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
