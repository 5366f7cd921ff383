// Reading and writing meshes: OBJ (with OpenSubdiv shape tags), glTF 2.0 (.gltf/.glb,
// through tinygltf), OFF and PLY in (own readers: OpenMesh's hang or misread on malformed
// input), STL in (through OpenMesh), OBJ / binary PLY / glTF / GLB out.
//
// Every writer goes to a temporary file in the destination directory and renames it into
// place, so a failure never leaves a partial or clobbered output; writing onto the input
// path is refused by the CLI (see sameFile).
#pragma once

#include <filesystem>
#include <span>

#include "loopbound/core/expected.h"
#include "loopbound/mesh/mesh.h"

namespace loopbound {

struct ReadOptions {
  /// glTF: weld vertices with bitwise-equal positions within a primitive (seams split by
  /// UVs/normals would otherwise make every seam a boundary).
  bool weldGltfVertices = true;
};

/// Reads by extension (.obj .gltf .glb .off .ply .stl, case-insensitive). Polygons are
/// fan-triangulated (apex chosen so no diagonal duplicates an existing edge) and counted in
/// polygonsTriangulated. Errors name the file and the line (OBJ, OFF), the element (glTF
/// mesh/primitive/accessor, PLY element record). glTF: the default scene (or scene 0), node
/// transforms applied, winding flipped under mirroring transforms, positions welded per
/// primitive if options.weldGltfVertices. OBJ texture/normal references are checked but
/// not kept; `normals` stays empty. Does not validate topology: call validateMesh
/// (validate.h) next. O(file size).
Expected<TriangleMesh> readMesh(const std::filesystem::path& path, const ReadOptions& options = {});

struct WriteOptions {
  /// Write mesh.normals (one per vertex, or per corner through mesh.normalIndices: OBJ writes
  /// `f v//n`, PLY and glTF split those vertices, splitVerticesAtNormals).
  bool writeNormals = false;
};

/// Writes by extension (.obj .ply .gltf .glb). OBJ writes the shortest decimal that
/// round-trips each double (std::to_chars) and the tags as `t` lines; PLY is binary
/// little-endian with double coordinates (round-trips exactly); glTF/GLB store float32
/// positions (the format allows nothing else) with POSITION min/max, buffer embedded.
/// Atomic: written to a temporary in the destination directory and renamed; on failure
/// the destination is untouched and the temporary removed. Normals: one per vertex (or per
/// corner, mesh.normalIndices), required if options.writeNormals.
Status writeMesh(const std::filesystem::path& path, const TriangleMesh& mesh,
                 const WriteOptions& options = {});

/// The mesh with one normal per vertex: each (vertex, normal) pair of `mesh.normalIndices`
/// beyond a vertex's own normal becomes a vertex of its own at the same position (bit for
/// bit), after the original vertices (which keep their indices and normals[v]); triangles
/// renumbered, normalIndices empty, tags and provenance not copied. What writeMesh does for
/// PLY and glTF, which have no per-corner normals, and what a renderer wants for vertex
/// buffers. Precondition: normalIndices is empty or valid (one triple per triangle, indices
/// below normals.size(), normals.size() >= positions.size()). O(V + T).
TriangleMesh splitVerticesAtNormals(const TriangleMesh& mesh);

/// True if writeMesh stores positions as float32 for this path's extension (.gltf, .glb):
/// writing then moves each vertex by up to float32RoundingBound of its coordinates.
bool storesFloat32Positions(const std::filesystem::path& path);

/// Upper bound on |p - float32(p)| (Euclidean; round to nearest, as the glTF writer does)
/// for every point p with |p_k| <= maxAbs[k] in each coordinate k: half the float32 spacing
/// at maxAbs[k] per coordinate, combined in the 2-norm and rounded up (with a relative margin
/// of 2^-40, so it stays above float32Displacement's upward rounding). +inf if a coordinate
/// reaches the float32 range's end (FLT_MAX) or is not finite. O(1).
double float32RoundingBound(const Vec3d& maxAbs);

/// max over `points` of |p - float32(p)|, rounded up; +inf if a point is beyond the float32
/// range. What float32 storage actually does to these points (<= float32RoundingBound of
/// their coordinates' magnitudes). O(points).
double float32Displacement(std::span<const Vec3d> points);

/// True if both paths name the same existing file (used to refuse overwriting the input).
bool sameFile(const std::filesystem::path& a, const std::filesystem::path& b);

}  // namespace loopbound
