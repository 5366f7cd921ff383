#include "loopbound/mesh/mesh.h"

#include <glm/common.hpp>

#include <string>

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

}  // namespace loopbound
