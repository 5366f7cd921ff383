#include "loopbound/mesh/mesh.h"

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

}  // namespace loopbound
