// The in-memory input/output mesh: an indexed triangle mesh plus OpenSubdiv-style
// subdivision tags. Plain data; topology queries live in MeshTopology (topology.h).
#pragma once

#include <array>
#include <span>
#include <string>
#include <vector>

#include "loopbound/core/types.h"

namespace loopbound {

/// OpenSubdiv shape tag `t crease 2/n/0 a b ... sharpness`: one entry per edge (a, b).
struct EdgeSharpness {
  Index v0 = kInvalidIndex;
  Index v1 = kInvalidIndex;
  float sharpness = 0.0f;  ///< >= 10 is infinitely sharp (Sdc::Crease::SHARPNESS_INFINITE)
};

/// OpenSubdiv shape tag `t corner 1/n/0 v ... sharpness`: one entry per vertex.
struct VertexSharpness {
  Index vertex = kInvalidIndex;
  float sharpness = 0.0f;
};

/// Subdivision tags as parsed from OBJ `t` lines (OpenSubdiv's shape format) or set
/// through the API. `interpolateBoundary` and `creaseMethod` are -1 when not given.
struct SubdivisionTags {
  std::vector<EdgeSharpness> creases;
  std::vector<VertexSharpness> corners;
  /// Holds the raw tag value m as read. In OpenSubdiv's shape format (RenderMan
  /// convention; regression/common/far_utils.h GetSdcOptions) m = 1 means
  /// Sdc::Options::VTX_BOUNDARY_EDGE_AND_CORNER and m = 2 VTX_BOUNDARY_EDGE_ONLY;
  /// m = 0 is VTX_BOUNDARY_NONE.
  int interpolateBoundary = -1;  ///< `t interpolateboundary 1/0/0 m`: 0 none, 1 edge-and-corner, 2 edge-only
  int creaseMethod = -1;         ///< `t creasemethod`: 0 uniform, 1 chaikin

  [[nodiscard]] bool empty() const { return creases.empty() && corners.empty(); }
};

/// Indexed triangle mesh. Invariant after validation (validate.h): every triangle has
/// three distinct in-range indices and positions are finite. `normals` is empty or has one
/// entry per vertex, followed, where `normalIndices` is not empty, by the further normals
/// of vertices that have more than one.
struct TriangleMesh {
  std::vector<Vec3d> positions;
  std::vector<Triangle> triangles;
  std::vector<Vec3d> normals;
  /// Split normals: empty (every corner takes its vertex's normal), or per triangle the
  /// index into `normals` of each corner's normal. The refiners make them where the limit
  /// surface has several normals at a vertex: on an infinitely sharp crease (one per side)
  /// and at a corner (one per face there); normals[v] is then of OpenSubdiv's side (its crease
  /// and corner tangent masks take one).
  std::vector<Triangle> normalIndices;
  SubdivisionTags tags;

  // Provenance, for messages that name the element in the user's file.
  std::string sourceName;                ///< path as given by the user (may be empty)
  std::vector<Index> triangleSourceLine;  ///< OBJ line of each triangle's `f`, or empty
  std::vector<Index> triangleSourceFace;  ///< index of the source polygon (before triangulation), or empty
  std::size_t polygonsTriangulated = 0;   ///< number of input polygons with more than 3 sides

  [[nodiscard]] std::size_t numVertices() const { return positions.size(); }
  [[nodiscard]] std::size_t numTriangles() const { return triangles.size(); }

  /// "face 12" or "line 57" (OBJ), for messages about triangle `t`.
  [[nodiscard]] std::string describeTriangle(Index t) const;
};

/// Vertices that no triangle uses are not control points of the surface (OpenSubdiv keeps
/// them as isolated points; the refiner and verify leave them out). If `mesh` has any:
/// `compacted` = the mesh on its used vertices, in their order, with triangles, provenance
/// and tags remapped (tags on dropped vertices dropped, as they touch no face), `used` (if
/// given) = the input vertex of each kept one, and true. Otherwise false and nothing is
/// written. O(V + F).
bool dropUnusedVertices(const TriangleMesh& mesh, TriangleMesh& compacted, std::vector<Index>* used = nullptr);

/// Split normals (normalIndices) from each triangle corner's own unit normal
/// (`cornerNormals`, one triple per triangle; NaN where the corner takes its vertex's normal,
/// mesh.normals[v], which must be there for every vertex): a corner whose normal differs from
/// its vertex's (dot product below 1 - 1e-12) gets one appended to mesh.normals, shared by the
/// vertex's corners of that direction. normalIndices is left empty where no corner has its
/// own. What the refiners do where the limit surface has several normals at a vertex (sharp
/// creases, corners). Sequential, O(triangles), deterministic.
void setCornerNormals(TriangleMesh& mesh, std::span<const std::array<Vec3d, 3>> cornerNormals);

/// Diagonal of the axis-aligned bounding box of `points` (0 for an empty span): the scale
/// that relative tolerances and `--eps 0.1%` refer to. O(n).
double boundingBoxDiagonal(std::span<const Vec3d> points);

}  // namespace loopbound
