// Reading and writing meshes: OBJ (with OpenSubdiv shape tags), glTF 2.0 (.gltf/.glb,
// through tinygltf), OFF and PLY in (own readers: OpenMesh's hang or misread on malformed
// input), STL in (through OpenMesh), OBJ / binary PLY / glTF / GLB out.
//
// Every writer goes to a temporary file in the destination directory and renames it into
// place, so a failure never leaves a partial or clobbered output; writing onto the input
// path is refused by the CLI (see sameFile).
#pragma once

#include <filesystem>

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
  bool writeNormals = false;  ///< write mesh.normals (must have one per vertex)
};

/// Writes by extension (.obj .ply .gltf .glb). OBJ writes the shortest decimal that
/// round-trips each double (std::to_chars) and the tags as `t` lines; PLY is binary
/// little-endian with double coordinates (round-trips exactly); glTF/GLB store float32
/// positions (the format allows nothing else) with POSITION min/max, buffer embedded.
/// Atomic: written to a temporary in the destination directory and renamed; on failure
/// the destination is untouched and the temporary removed. Normals: one per vertex,
/// required if options.writeNormals.
Status writeMesh(const std::filesystem::path& path, const TriangleMesh& mesh,
                 const WriteOptions& options = {});

/// True if both paths name the same existing file (used to refuse overwriting the input).
bool sameFile(const std::filesystem::path& a, const std::filesystem::path& b);

}  // namespace loopbound
