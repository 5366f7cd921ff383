#include "loopbound/mesh/validate.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>
#include <vector>

#include <glm/common.hpp>

#include "loopbound/core/certified.h"
#include "mesh/edge_table.h"

namespace loopbound {
namespace {

using mesh_detail::EdgeTable;

std::string edgeName(Index a, Index b) { return "edge (" + std::to_string(a) + ", " + std::to_string(b) + ")"; }

/// Zero area at single precision: 2 area <= eps_float * (longest edge)^2, i.e. the height
/// over the longest edge (or the shortest edge, for a needle) is below float rounding of
/// that edge. Most mesh formats store float, so such a triangle's shape is rounding noise
/// of the input (testplate.glb has one at sin(angle) = 7.9e-8; the next-thinnest face of
/// the shared set, 7.6e-7, is kept). Exactly repeated positions give exactly zero.
bool isDegenerate(const Vec3d& a, const Vec3d& b, const Vec3d& c) {
  // Scale-invariant: the edges are divided by the longest one first, so a mesh of size 1e-200
  // (whose squared lengths would underflow) or 1e200 is judged as the same mesh at size 1.
  const double longest = std::max({glm::length(b - a), glm::length(c - b), glm::length(a - c)});
  if (!(longest > 0.0) || !(longest < std::numeric_limits<double>::infinity())) return true;
  const double twiceArea = glm::length(glm::cross((b - a) / longest, (c - a) / longest));
  return !(twiceArea > static_cast<double>(std::numeric_limits<float>::epsilon()));
}

}  // namespace

Status validateMesh(const TriangleMesh& mesh, const ValidateOptions& options) {
  const std::string& file = mesh.sourceName;
  auto error = [&](std::string element, std::string message) -> Status {
    return InputError{file, std::move(element), std::move(message)};
  };
  if (mesh.triangles.empty() || mesh.positions.empty())
    return error("", "mesh is empty (" + std::to_string(mesh.positions.size()) + " vertices, " +
                         std::to_string(mesh.triangles.size()) + " triangles)");

  for (std::size_t v = 0; v < mesh.positions.size(); ++v)
    for (int k = 0; k < 3; ++k) {
      const double c = mesh.positions[v][k];
      if (std::isnan(c)) return error("vertex " + std::to_string(v), "coordinate is NaN");
      if (std::isinf(c)) return error("vertex " + std::to_string(v), "coordinate is infinite");
      if (std::fabs(c) > kMaxCoordinateMagnitude) {
        return error("vertex " + std::to_string(v), "coordinate " + formatForMessage(c) +
                                                        " is beyond +-2^500 (3.3e150), where the certified bounds overflow");
      }
    }

  const std::size_t numVertices = mesh.positions.size();
  for (Index f = 0; f < mesh.triangles.size(); ++f) {
    const Triangle& t = mesh.triangles[f];
    for (Index v : t)
      if (v >= numVertices)
        return error(mesh.describeTriangle(f), "vertex index " + std::to_string(v) + " out of range (mesh has " +
                                                   std::to_string(numVertices) + " vertices)");
    for (int k = 0; k < 3; ++k)
      if (t[k] == t[(k + 1) % 3])
        return error(mesh.describeTriangle(f), "degenerate triangle: vertex " + std::to_string(t[k]) + " repeated");
    if (isDegenerate(mesh.positions[t[0]], mesh.positions[t[1]], mesh.positions[t[2]]))
      return error(mesh.describeTriangle(f), "degenerate triangle: (near) zero area, below 1.2e-7 of its longest edge squared (vertices " + std::to_string(t[0]) + ", " +
                                                 std::to_string(t[1]) + ", " + std::to_string(t[2]) + ")");
  }

  const EdgeTable table = mesh_detail::buildEdgeTable(mesh);
  for (Index e = 0; e < table.numEdges(); ++e) {
    const auto hs = table.halfedgesOf(e);
    if (hs.size() > 2) {
      std::string faces;
      for (std::size_t i = 0; i < hs.size() && i < 4; ++i)
        faces += (i ? ", " : "") + mesh.describeTriangle(mesh_detail::halfedgeFace(hs[i]));
      if (hs.size() > 4) faces += ", ...";
      return error(edgeName(table.endpoints[e][0], table.endpoints[e][1]),
                   "non-manifold edge shared by " + std::to_string(hs.size()) + " faces (" + faces + ")");
    }
  }
  for (Index e = 0; e < table.numEdges(); ++e) {
    const auto hs = table.halfedgesOf(e);
    if (hs.size() == 2 && mesh_detail::halfedgeFrom(mesh, hs[0]) == mesh_detail::halfedgeFrom(mesh, hs[1]))
      return error(edgeName(mesh_detail::halfedgeFrom(mesh, hs[0]), mesh_detail::halfedgeTo(mesh, hs[0])),
                   "inconsistent orientation: " + mesh.describeTriangle(mesh_detail::halfedgeFace(hs[0])) + " and " +
                       mesh.describeTriangle(mesh_detail::halfedgeFace(hs[1])) +
                       " traverse the edge in the same direction");
  }
  const std::vector<Index> fans = mesh_detail::countFans(mesh, table);
  for (std::size_t v = 0; v < fans.size(); ++v)
    if (fans[v] > 1)
      return error("vertex " + std::to_string(v),
                   "non-manifold vertex: its faces form " + std::to_string(fans[v]) + " separate fans");

  if (!options.allowBoundary)
    for (Index e = 0; e < table.numEdges(); ++e)
      if (table.halfedgesOf(e).size() == 1)
        return error(edgeName(table.endpoints[e][0], table.endpoints[e][1]),
                     "open mesh (boundary edge of " +
                         mesh.describeTriangle(mesh_detail::halfedgeFace(table.halfedgesOf(e)[0])) +
                         "): meshes with boundary are not supported yet");

  if (!options.allowTags && !mesh.tags.empty())
    return error("tags", "crease/corner tags (" + std::to_string(mesh.tags.creases.size()) + " creases, " +
                             std::to_string(mesh.tags.corners.size()) + " corners) are not supported yet");
  for (std::size_t i = 0; i < mesh.tags.creases.size(); ++i) {
    const EdgeSharpness& c = mesh.tags.creases[i];
    const std::string element = "crease tag " + std::to_string(i) + " on " + edgeName(c.v0, c.v1);
    if (c.v0 >= numVertices || c.v1 >= numVertices || table.find(c.v0, c.v1) == kInvalidIndex)
      return error(element, "no such edge in the mesh");
    if (!std::isfinite(c.sharpness)) return error(element, "sharpness is not finite");
  }
  for (std::size_t i = 0; i < mesh.tags.corners.size(); ++i) {
    const VertexSharpness& c = mesh.tags.corners[i];
    const std::string element = "corner tag " + std::to_string(i) + " on vertex " + std::to_string(c.vertex);
    if (c.vertex >= numVertices || fans[c.vertex] == 0) return error(element, "no such vertex in the mesh");
    if (!std::isfinite(c.sharpness)) return error(element, "sharpness is not finite");
  }
  return {};
}

MeshInfo computeMeshInfo(const TriangleMesh& mesh) {
  MeshInfo info;
  info.vertices = mesh.positions.size();
  info.triangles = mesh.triangles.size();
  info.creaseEdges = mesh.tags.creases.size();
  info.cornerVertices = mesh.tags.corners.size();

  const EdgeTable table = mesh_detail::buildEdgeTable(mesh);
  const std::size_t numVertices = mesh.positions.size();
  info.edges = table.numEdges();
  std::vector<std::uint8_t> referenced(numVertices, 0), onBoundary(numVertices, 0);
  std::vector<Index> valence(numVertices, 0);
  std::size_t usableFaces = 0;
  for (Index f = 0; f < mesh.triangles.size(); ++f)
    if (table.usable(f)) {
      ++usableFaces;
      for (Index v : mesh.triangles[f]) referenced[v] = 1;
    }
  for (Index e = 0; e < table.numEdges(); ++e) {
    const std::size_t faces = table.halfedgesOf(e).size();
    for (Index v : table.endpoints[e]) ++valence[v];
    if (faces == 1) {
      ++info.boundaryEdges;
      onBoundary[table.endpoints[e][0]] = onBoundary[table.endpoints[e][1]] = 1;
    } else if (faces > 2) {
      ++info.nonManifoldEdges;
    }
  }
  const std::vector<Index> fans = mesh_detail::countFans(mesh, table);

  // Components through shared vertices (so a pinched surface is one component).
  std::vector<Index> parent(numVertices);
  std::iota(parent.begin(), parent.end(), Index{0});
  auto root = [&](Index x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  for (Index f = 0; f < mesh.triangles.size(); ++f)
    if (table.usable(f)) {
      const Triangle& t = mesh.triangles[f];
      for (int k = 1; k < 3; ++k) {
        const Index a = root(t[0]), b = root(t[k]);
        if (a != b) parent[b] = a;
      }
    }

  std::size_t referencedCount = 0;
  bool haveBounds = false;
  for (Index v = 0; v < numVertices; ++v) {
    if (!referenced[v]) continue;
    ++referencedCount;
    info.boundaryVertices += onBoundary[v];
    if (fans[v] > 1) ++info.nonManifoldVertices;
    if (root(v) == v) ++info.components;
    ++info.valenceHistogram[static_cast<int>(valence[v])];
    const Vec3d& p = mesh.positions[v];
    if (std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z)) {
      info.boundsMin = haveBounds ? glm::min(info.boundsMin, p) : p;
      info.boundsMax = haveBounds ? glm::max(info.boundsMax, p) : p;
      haveBounds = true;
    }
  }
  info.unreferencedVertices = numVertices - referencedCount;
  info.eulerCharacteristic = static_cast<long>(referencedCount) - static_cast<long>(info.edges) +
                             static_cast<long>(usableFaces);
  info.boundsDiagonal = haveBounds ? glm::length(info.boundsMax - info.boundsMin) : 0.0;
  return info;
}

}  // namespace loopbound
