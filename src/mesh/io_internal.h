// Private interface between the format-specific readers/writers of the mesh module and
// the dispatch in io.cpp. Not installed; nothing outside src/mesh includes it.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

#include "loopbound/core/expected.h"
#include "loopbound/mesh/io.h"
#include "loopbound/mesh/mesh.h"

namespace loopbound::mesh_io {

/// The user's spelling of `path`, for InputError::file.
inline std::string displayName(const std::filesystem::path& path) { return path.string(); }

/// Parses OBJ text (the whole file in memory). `name` goes into errors and sourceName.
/// O(file size). Exposed separately from readObj so tests and callers can parse memory.
Expected<TriangleMesh> parseObj(std::string_view text, const std::string& name);

Expected<TriangleMesh> readObj(const std::filesystem::path& path);
Expected<TriangleMesh> readGltf(const std::filesystem::path& path, const ReadOptions& options);
/// OFF (ASCII, [ST][C][N]OFF) and PLY (ascii / binary little / big endian), io_off_ply.cpp.
Expected<TriangleMesh> readOff(const std::filesystem::path& path);
Expected<TriangleMesh> readPly(const std::filesystem::path& path);
/// STL (ASCII or binary) through OpenMesh's reader, which welds equal positions; raw
/// faces are kept (no half-edge repair). io_openmesh.cpp.
Expected<TriangleMesh> readStlWithOpenMesh(const std::filesystem::path& path);

// Writers serialise into memory; io.cpp moves the bytes into place atomically.
Expected<std::string> encodeObj(const TriangleMesh& mesh, const WriteOptions& options);
Expected<std::string> encodePly(const TriangleMesh& mesh, const WriteOptions& options);
Expected<std::string> encodeGltf(const TriangleMesh& mesh, const WriteOptions& options, bool binary);

/// Writes `bytes` to a fresh temporary file in the directory of `path`, then renames it
/// onto `path`. On any failure the temporary is removed and `path` is left untouched.
Status writeFileAtomically(const std::filesystem::path& path, std::string_view bytes);

/// Reads a whole file; the error names the file.
Expected<std::string> readFileBytes(const std::filesystem::path& path);

}  // namespace loopbound::mesh_io
