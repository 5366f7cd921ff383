#include "mesh/edge_table.h"

#include <algorithm>
#include <numeric>
#include <utility>

namespace loopbound::mesh_detail {

Index EdgeTable::find(Index a, Index b) const {
  const std::array<Index, 2> key{std::min(a, b), std::max(a, b)};
  auto it = std::lower_bound(endpoints.begin(), endpoints.end(), key);
  return it != endpoints.end() && *it == key ? static_cast<Index>(it - endpoints.begin()) : kInvalidIndex;
}

EdgeTable buildEdgeTable(const TriangleMesh& mesh) {
  const std::size_t numVertices = mesh.positions.size();
  const std::size_t numFaces = mesh.triangles.size();
  EdgeTable table;
  table.usableFace.assign(numFaces, 0);
  table.edgeOfHalfedge.assign(3 * numFaces, kInvalidIndex);
  for (std::size_t f = 0; f < numFaces; ++f) {
    const Triangle& t = mesh.triangles[f];
    const bool inRange = t[0] < numVertices && t[1] < numVertices && t[2] < numVertices;
    table.usableFace[f] = inRange && t[0] != t[1] && t[1] != t[2] && t[2] != t[0];
  }
  // Bucket every half-edge under its smaller endpoint (counting sort), then sort each
  // bucket by the other endpoint: edges come out ordered by (min, max).
  std::vector<Index> bucketStart(numVertices + 1, 0);
  for (std::size_t f = 0; f < numFaces; ++f)
    if (table.usableFace[f])
      for (int k = 0; k < 3; ++k) ++bucketStart[std::min(mesh.triangles[f][k], mesh.triangles[f][(k + 1) % 3]) + 1];
  std::partial_sum(bucketStart.begin(), bucketStart.end(), bucketStart.begin());
  std::vector<std::pair<Index, Index>> bucket(bucketStart.back());  // (other endpoint, half-edge)
  {
    std::vector<Index> fill(bucketStart.begin(), bucketStart.end() - 1);
    for (std::size_t f = 0; f < numFaces; ++f) {
      if (!table.usableFace[f]) continue;
      for (int k = 0; k < 3; ++k) {
        const Index a = mesh.triangles[f][k], b = mesh.triangles[f][(k + 1) % 3];
        bucket[fill[std::min(a, b)]++] = {std::max(a, b), static_cast<Index>(3 * f + k)};
      }
    }
  }
  table.halfedges.reserve(bucket.size());
  table.endpoints.reserve(bucket.size() / 2 + 1);
  table.halfedgeOffsets.reserve(bucket.size() / 2 + 2);
  for (std::size_t v = 0; v < numVertices; ++v) {
    auto first = bucket.begin() + bucketStart[v], last = bucket.begin() + bucketStart[v + 1];
    std::sort(first, last);
    for (auto it = first; it != last;) {
      const Index other = it->first;
      const Index e = static_cast<Index>(table.endpoints.size());
      table.endpoints.push_back({static_cast<Index>(v), other});
      for (; it != last && it->first == other; ++it) {
        table.halfedges.push_back(it->second);
        table.edgeOfHalfedge[it->second] = e;
      }
      table.halfedgeOffsets.push_back(static_cast<Index>(table.halfedges.size()));
    }
  }
  return table;
}

namespace {
Index findRoot(std::vector<Index>& parent, Index x) {
  while (parent[x] != x) {
    parent[x] = parent[parent[x]];  // path halving
    x = parent[x];
  }
  return x;
}
}  // namespace

std::vector<Index> countFans(const TriangleMesh& mesh, const EdgeTable& table) {
  // Union-find over corners (corner 3f+k = vertex tri[k] of face f).
  const std::size_t numCorners = 3 * mesh.triangles.size();
  std::vector<Index> parent(numCorners);
  std::iota(parent.begin(), parent.end(), Index{0});
  auto cornerOf = [&](Index face, Index vertex) {
    const Triangle& t = mesh.triangles[face];
    const int k = t[0] == vertex ? 0 : (t[1] == vertex ? 1 : 2);
    return 3 * face + static_cast<Index>(k);
  };
  for (Index e = 0; e < table.numEdges(); ++e) {
    const auto hs = table.halfedgesOf(e);
    for (Index endpoint : table.endpoints[e]) {
      const Index first = findRoot(parent, cornerOf(halfedgeFace(hs[0]), endpoint));
      for (std::size_t i = 1; i < hs.size(); ++i) {
        const Index other = findRoot(parent, cornerOf(halfedgeFace(hs[i]), endpoint));
        if (other != first) parent[other] = first;
      }
    }
  }
  std::vector<Index> fans(mesh.positions.size(), 0);
  for (Index c = 0; c < numCorners; ++c)
    if (table.usable(c / 3) && findRoot(parent, c) == c) ++fans[mesh.triangles[c / 3][c % 3]];
  return fans;
}

}  // namespace loopbound::mesh_detail
