// Reading and writing meshes: OBJ (with OpenSubdiv shape tags), glTF 2.0 (.gltf/.glb,
// through tinygltf), OFF/PLY/STL in (through OpenMesh), OBJ / binary PLY / glTF / GLB out.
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
/// fan-triangulated and counted in polygonsTriangulated. Errors name the file and the line
/// (OBJ) or the element (glTF mesh/primitive/accessor). Does not validate topology: call
/// validateMesh (validate.h) next.
Expected<TriangleMesh> readMesh(const std::filesystem::path& path, const ReadOptions& options = {});

struct WriteOptions {
  bool writeNormals = false;  ///< write mesh.normals (must have one per vertex)
};

/// Writes by extension (.obj .ply .gltf .glb). OBJ uses max_digits10 precision so that
/// positions round-trip exactly; PLY is binary little-endian. Atomic (temp + rename).
Status writeMesh(const std::filesystem::path& path, const TriangleMesh& mesh,
                 const WriteOptions& options = {});

/// True if both paths name the same existing file (used to refuse overwriting the input).
bool sameFile(const std::filesystem::path& a, const std::filesystem::path& b);

}  // namespace loopbound
