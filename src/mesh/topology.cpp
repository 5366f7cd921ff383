#include "loopbound/mesh/topology.h"

#include <string>

#include "mesh/edge_table.h"

namespace loopbound {

using mesh_detail::halfedgeFace;
using mesh_detail::halfedgeSide;
using mesh_detail::previousHalfedge;

Expected<MeshTopology> MeshTopology::build(const TriangleMesh& mesh) {
  const auto numVertices = static_cast<Index>(mesh.positions.size());
  const auto numFaces = static_cast<Index>(mesh.triangles.size());
  auto fail = [&](std::string element, std::string message) -> Expected<MeshTopology> {
    return InputError{mesh.sourceName, std::move(element), "cannot build topology: " + std::move(message)};
  };

  const mesh_detail::EdgeTable table = mesh_detail::buildEdgeTable(mesh);
  for (Index f = 0; f < numFaces; ++f)
    if (!table.usable(f)) return fail(mesh.describeTriangle(f), "out-of-range or repeated vertex index");

  MeshTopology topo;
  topo.triangles_ = mesh.triangles;
  topo.faceEdges_ = table.edgeOfHalfedge;
  topo.neighbors_.assign(3 * std::size_t{numFaces}, FaceSide{});
  topo.edgeVertices_.resize(table.numEdges());
  topo.edgeFaces_.resize(table.numEdges());
  // twin[h]: the opposite half-edge, kInvalidIndex on the boundary.
  std::vector<Index> twin(3 * std::size_t{numFaces}, kInvalidIndex);
  for (Index e = 0; e < table.numEdges(); ++e) {
    const auto hs = table.halfedgesOf(e);
    const Index a = mesh_detail::halfedgeFrom(mesh, hs[0]), b = mesh_detail::halfedgeTo(mesh, hs[0]);
    auto name = [&] { return "edge (" + std::to_string(a) + ", " + std::to_string(b) + ")"; };  // errors only
    if (hs.size() > 2) return fail(name(), "non-manifold edge (" + std::to_string(hs.size()) + " faces)");
    // Edge vertices follow the direction in which edgeFaces[0] traverses the edge.
    topo.edgeVertices_[e] = {a, b};
    topo.edgeFaces_[e] = {halfedgeFace(hs[0]), kInvalidIndex};
    if (hs.size() == 2) {
      if (mesh_detail::halfedgeFrom(mesh, hs[1]) != b) return fail(name(), "inconsistent orientation");
      topo.edgeFaces_[e][1] = halfedgeFace(hs[1]);
      twin[hs[0]] = hs[1];
      twin[hs[1]] = hs[0];
      topo.neighbors_[hs[0]] = {halfedgeFace(hs[1]), static_cast<std::uint8_t>(halfedgeSide(hs[1]))};
      topo.neighbors_[hs[1]] = {halfedgeFace(hs[0]), static_cast<std::uint8_t>(halfedgeSide(hs[0]))};
    }
  }

  // Outgoing half-edges of every vertex (CSR), in increasing half-edge order.
  std::vector<Index> outStart(std::size_t{numVertices} + 1, 0);
  for (const Triangle& t : mesh.triangles)
    for (Index v : t) ++outStart[v + 1];
  for (Index v = 0; v < numVertices; ++v) outStart[v + 1] += outStart[v];
  std::vector<Index> outgoing(outStart.back());
  {
    std::vector<Index> fill(outStart.begin(), outStart.end() - 1);
    for (Index h = 0; h < 3 * numFaces; ++h) outgoing[fill[mesh_detail::halfedgeFrom(mesh, h)]++] = h;
  }

  // Rings: walk counter-clockwise around v. From outgoing v->b in face (v, b, c) the next
  // outgoing half-edge is twin(c->v) = v->c. A boundary vertex starts at the outgoing
  // half-edge without a twin (v->b on the boundary, a face following it CCW) and ends at
  // the `c` whose edge c->v has no twin. Covering fewer faces than v has means several
  // fans, i.e. a non-manifold vertex.
  topo.boundaryVertex_.assign(numVertices, 0);
  topo.ringOffsets_.assign(1, 0);
  topo.ringOffsets_.reserve(std::size_t{numVertices} + 1);
  topo.ringVertices_.reserve(outgoing.size() + 64);
  for (Index v = 0; v < numVertices; ++v) {
    const Index first = outStart[v], last = outStart[v + 1];
    if (first != last) {
      Index start = outgoing[first];
      for (Index i = first; i < last; ++i)
        if (twin[outgoing[i]] == kInvalidIndex) {
          start = outgoing[i];
          topo.boundaryVertex_[v] = 1;
          break;
        }
      Index facesVisited = 0;
      Index h = start;
      while (true) {
        topo.ringVertices_.push_back(mesh_detail::halfedgeTo(mesh, h));
        ++facesVisited;
        const Index incoming = previousHalfedge(h);  // c -> v
        if (twin[incoming] == kInvalidIndex) {
          topo.ringVertices_.push_back(mesh_detail::halfedgeFrom(mesh, incoming));
          break;
        }
        h = twin[incoming];
        if (h == start || facesVisited > last - first) break;
      }
      if (facesVisited != last - first)
        return fail("vertex " + std::to_string(v), "non-manifold vertex (faces form more than one fan)");
    }
    topo.ringOffsets_.push_back(static_cast<Index>(topo.ringVertices_.size()));
  }
  return topo;
}

}  // namespace loopbound
