// readMesh / writeMesh dispatch by extension, atomic file replacement, and the OBJ and
// binary PLY encoders (glTF lives in io_gltf.cpp, OFF/PLY input in io_off_ply.cpp, STL
// input in io_openmesh.cpp).
#include "loopbound/mesh/io.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <string>
#include <system_error>
#include <unordered_map>

#include "loopbound/core/certified.h"
#include "mesh/io_internal.h"

namespace loopbound {
namespace mesh_io {
namespace {

std::string lowerExtension(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

InputError fileError(const std::filesystem::path& path, std::string message) {
  return InputError{displayName(path), "", std::move(message)};
}

/// Appends the shortest decimal that reads back as exactly `value` (std::to_chars without
/// a precision is specified to round-trip).
void appendNumber(std::string& out, double value) {
  char buffer[64];
  auto [end, ec] = std::to_chars(buffer, buffer + sizeof buffer, value);
  LOOPBOUND_CHECK(ec == std::errc());
  out.append(buffer, end);
}

void appendIndex(std::string& out, std::uint64_t value) {
  char buffer[24];
  auto [end, ec] = std::to_chars(buffer, buffer + sizeof buffer, value);
  LOOPBOUND_CHECK(ec == std::errc());
  out.append(buffer, end);
}

template <class T>
void appendLittleEndian(std::string& out, T value) {
  unsigned char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  if constexpr (std::endian::native == std::endian::big)
    for (std::size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(bytes[i], bytes[sizeof(T) - 1 - i]);
  out.append(reinterpret_cast<const char*>(bytes), sizeof(T));
}

Status checkWritable(const TriangleMesh& mesh, const WriteOptions& options, const std::filesystem::path& path) {
  // The first index of `indices` (per face) at or beyond `count` (of `what`, plural `whats`).
  auto outOfRange = [&](const std::vector<Triangle>& indices, std::size_t count, const char* what, const char* whats) -> Status {
    for (std::size_t t = 0; t < indices.size(); ++t)
      for (Index i : indices[t])
        if (i >= count)
          return InputError{displayName(path), "face " + std::to_string(t),
                            std::string(what) + " index " + std::to_string(i) + " out of range (mesh has " +
                                std::to_string(count) + " " + whats + ")"};
    return {};
  };
  const bool split = !mesh.normalIndices.empty();
  if (options.writeNormals && (split ? mesh.normals.size() < mesh.positions.size() : mesh.normals.size() != mesh.positions.size()))
    return fileError(path, "cannot write normals: mesh has " + std::to_string(mesh.normals.size()) +
                               " normals for " + std::to_string(mesh.positions.size()) + " vertices");
  if (options.writeNormals && split) {
    if (mesh.normalIndices.size() != mesh.triangles.size())
      return fileError(path, "cannot write normals: " + std::to_string(mesh.normalIndices.size()) +
                                 " normal index triples for " + std::to_string(mesh.triangles.size()) + " triangles");
    if (auto status = outOfRange(mesh.normalIndices, mesh.normals.size(), "normal", "normals"); !status.ok()) return status;
  }
  return outOfRange(mesh.triangles, mesh.positions.size(), "vertex", "vertices");
}

}  // namespace

Expected<std::string> readFileBytes(const std::filesystem::path& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) return fileError(path, "is a directory, not a mesh file");
  std::FILE* file = std::fopen(path.c_str(), "rb");
  if (!file) return fileError(path, std::string("cannot open: ") + std::strerror(errno));
  std::string bytes;
  char buffer[1 << 16];
  std::size_t n = 0;
  while ((n = std::fread(buffer, 1, sizeof buffer, file)) > 0) bytes.append(buffer, n);
  const bool failed = std::ferror(file) != 0;
  std::fclose(file);
  if (failed) return fileError(path, "read error");
  return bytes;
}

Status writeFileAtomically(const std::filesystem::path& path, std::string_view bytes) {
  // The temporary lives in the destination's directory so that rename() is atomic (same
  // file system); O_EXCL plus pid and a counter keep concurrent writers apart.
  static std::atomic<unsigned> counter{0};
  const std::filesystem::path directory = path.has_parent_path() ? path.parent_path() : std::filesystem::path(".");
  // Built with append: GCC 12 -O3 warns falsely (-Wrestrict, bug 105329) on "lit" + string.
  std::string temporaryName(1, '.');
  temporaryName.append(path.filename().string()).append(".tmp.").append(std::to_string(::getpid()));
  temporaryName.append(1, '.').append(std::to_string(counter.fetch_add(1)));
  const std::filesystem::path temporary = directory / temporaryName;
  const int fd = ::open(temporary.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
  if (fd < 0) return fileError(path, std::string("cannot create temporary file for writing: ") + std::strerror(errno));
  const char* data = bytes.data();
  std::size_t remaining = bytes.size();
  int writeErrno = 0;
  while (remaining > 0) {
    const ssize_t written = ::write(fd, data, remaining);
    if (written < 0) {
      if (errno == EINTR) continue;
      writeErrno = errno;
      break;
    }
    data += written;
    remaining -= static_cast<std::size_t>(written);
  }
  if (::close(fd) != 0 && writeErrno == 0) writeErrno = errno;
  if (writeErrno == 0 && std::rename(temporary.c_str(), path.c_str()) != 0) writeErrno = errno;
  if (writeErrno != 0) {
    ::unlink(temporary.c_str());
    return fileError(path, std::string("cannot write: ") + std::strerror(writeErrno));
  }
  return {};
}

Expected<std::string> encodeObj(const TriangleMesh& mesh, const WriteOptions& options) {
  std::string out;
  out.reserve(mesh.positions.size() * 40 + mesh.triangles.size() * 24 + 64);
  out += "# written by loopbound\n";
  for (const Vec3d& p : mesh.positions) {
    out += "v ";
    appendNumber(out, p.x);
    out += ' ';
    appendNumber(out, p.y);
    out += ' ';
    appendNumber(out, p.z);
    out += '\n';
  }
  if (options.writeNormals) {
    for (const Vec3d& n : mesh.normals) {
      out += "vn ";
      appendNumber(out, n.x);
      out += ' ';
      appendNumber(out, n.y);
      out += ' ';
      appendNumber(out, n.z);
      out += '\n';
    }
  }
  const bool split = options.writeNormals && !mesh.normalIndices.empty();
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    out += 'f';
    for (std::size_t j = 0; j < 3; ++j) {
      const Index v = mesh.triangles[t][j];
      out += ' ';
      appendIndex(out, std::uint64_t{v} + 1);
      if (options.writeNormals) {  // normal k belongs to vertex k, unless split
        out += "//";
        appendIndex(out, std::uint64_t{split ? mesh.normalIndices[t][j] : v} + 1);
      }
    }
    out += '\n';
  }
  // Tags in OpenSubdiv's shape syntax, so that a creased mesh reads back creased.
  for (const EdgeSharpness& c : mesh.tags.creases) {
    out += "t crease 2/1/0 ";
    appendIndex(out, c.v0);
    out += ' ';
    appendIndex(out, c.v1);
    out += ' ';
    appendNumber(out, c.sharpness);
    out += '\n';
  }
  for (const VertexSharpness& c : mesh.tags.corners) {
    out += "t corner 1/1/0 ";
    appendIndex(out, c.vertex);
    out += ' ';
    appendNumber(out, c.sharpness);
    out += '\n';
  }
  if (mesh.tags.interpolateBoundary >= 0)
    out += "t interpolateboundary 1/0/0 " + std::to_string(mesh.tags.interpolateBoundary) + "\n";
  if (mesh.tags.creaseMethod >= 0)
    out += std::string("t creasemethod 0/0/1 ") + (mesh.tags.creaseMethod == 1 ? "chaikin" : "normal") + "\n";
  return out;
}

Expected<std::string> encodePly(const TriangleMesh& mesh, const WriteOptions& options) {
  // Doubles for positions so that the file round-trips exactly; int32 indices.
  if (mesh.positions.size() > static_cast<std::size_t>(INT32_MAX))
    return InputError{mesh.sourceName, "", "too many vertices for PLY int indices"};
  std::string out = "ply\nformat binary_little_endian 1.0\ncomment written by loopbound\n";
  out += "element vertex " + std::to_string(mesh.positions.size()) + "\n";
  out += "property double x\nproperty double y\nproperty double z\n";
  if (options.writeNormals) out += "property double nx\nproperty double ny\nproperty double nz\n";
  out += "element face " + std::to_string(mesh.triangles.size()) + "\n";
  out += "property list uchar int vertex_indices\nend_header\n";
  out.reserve(out.size() + mesh.positions.size() * (options.writeNormals ? 48 : 24) + mesh.triangles.size() * 13);
  for (std::size_t v = 0; v < mesh.positions.size(); ++v) {
    for (int k = 0; k < 3; ++k) appendLittleEndian(out, mesh.positions[v][k]);
    if (options.writeNormals)
      for (int k = 0; k < 3; ++k) appendLittleEndian(out, mesh.normals[v][k]);
  }
  for (const Triangle& t : mesh.triangles) {
    out += static_cast<char>(3);
    for (Index v : t) appendLittleEndian(out, static_cast<std::int32_t>(v));
  }
  return out;
}

}  // namespace mesh_io

Expected<TriangleMesh> readMesh(const std::filesystem::path& path, const ReadOptions& options) {
  const std::string ext = mesh_io::lowerExtension(path);
  Expected<TriangleMesh> result = [&]() -> Expected<TriangleMesh> {
    if (ext == ".obj") return mesh_io::readObj(path);
    if (ext == ".gltf" || ext == ".glb") return mesh_io::readGltf(path, options);
    if (ext == ".off") return mesh_io::readOff(path);
    if (ext == ".ply") return mesh_io::readPly(path);
    if (ext == ".stl") return mesh_io::readStlWithOpenMesh(path);
    return mesh_io::fileError(path, "unknown mesh format '" + ext +
                                        "' (supported: .obj .gltf .glb .off .ply .stl)");
  }();
  if (result) result->sourceName = mesh_io::displayName(path);
  return result;
}

bool storesFloat32Positions(const std::filesystem::path& path) {
  const std::string ext = mesh_io::lowerExtension(path);
  return ext == ".gltf" || ext == ".glb";
}

double float32RoundingBound(const Vec3d& maxAbs) {
  // Floats in [2^e, 2^(e+1)) are 2^(e-23) apart, so round to nearest moves any |v| <= M by
  // at most 2^(ilogb(M)-24) (also when v rounds up to the next binade); below 2^-126 the
  // subnormal spacing 2^-149 gives 2^-150. Squares of powers of two are exact in double.
  double sumOfSquares = 0.0;
  for (int k = 0; k < 3; ++k) {
    const double m = std::fabs(maxAbs[k]);
    if (!(m < static_cast<double>(std::numeric_limits<float>::max()))) return kInfinity;
    const double half = m < 0x1p-126 ? 0x1p-150 : std::ldexp(1.0, std::ilogb(m) - 24);
    sumOfSquares = addUp(sumOfSquares, half * half);
  }
  // The relative margin keeps the bound above float32Displacement's own upward rounding
  // (a few ulps) when a coordinate lies exactly half-way between two floats.
  return mulUp(roundUp(std::sqrt(sumOfSquares)), 1.0 + 0x1p-40);
}

double float32Displacement(std::span<const Vec3d> points) {
  double worst = 0.0;
  for (const Vec3d& p : points) {
    double sumOfSquares = 0.0;
    for (int k = 0; k < 3; ++k) {
      if (!(std::fabs(p[k]) < static_cast<double>(std::numeric_limits<float>::max()))) return kInfinity;
      const double moved = std::fabs(p[k] - static_cast<double>(static_cast<float>(p[k])));  // exact
      if (moved != 0.0) sumOfSquares = addUp(sumOfSquares, mulUp(moved, moved));
    }
    if (sumOfSquares != 0.0) worst = std::max(worst, roundUp(std::sqrt(sumOfSquares)));
  }
  return worst;
}

Status writeMesh(const std::filesystem::path& path, const TriangleMesh& mesh, const WriteOptions& options) {
  if (auto status = mesh_io::checkWritable(mesh, options, path); !status.ok()) return status;
  const std::string ext = mesh_io::lowerExtension(path);
  // PLY and glTF have one normal per vertex: a vertex with several is written once per normal.
  TriangleMesh split;
  const bool splitVertices = options.writeNormals && !mesh.normalIndices.empty() && ext != ".obj";
  if (splitVertices) split = splitVerticesAtNormals(mesh);
  const TriangleMesh& written = splitVertices ? split : mesh;
  Expected<std::string> bytes = [&]() -> Expected<std::string> {
    if (ext == ".obj") return mesh_io::encodeObj(mesh, options);
    if (ext == ".ply") return mesh_io::encodePly(written, options);
    if (ext == ".gltf") return mesh_io::encodeGltf(written, options, /*binary=*/false);
    if (ext == ".glb") return mesh_io::encodeGltf(written, options, /*binary=*/true);
    return mesh_io::fileError(path, "unknown output format '" + ext + "' (supported: .obj .ply .gltf .glb)");
  }();
  if (!bytes) {
    InputError error = bytes.error();
    error.file = mesh_io::displayName(path);
    return error;
  }
  return mesh_io::writeFileAtomically(path, *bytes);
}

TriangleMesh splitVerticesAtNormals(const TriangleMesh& mesh) {
  TriangleMesh out;
  if (mesh.normalIndices.empty()) {
    out.positions = mesh.positions, out.triangles = mesh.triangles, out.normals = mesh.normals;
    return out;
  }
  // Each vertex keeps its place and its own normal (index v); a further (vertex, normal)
  // pair is a new vertex after them, numbered in order of first use.
  out.positions = mesh.positions;
  out.normals.assign(mesh.normals.begin(), mesh.normals.begin() + static_cast<std::ptrdiff_t>(mesh.positions.size()));
  std::unordered_map<std::uint64_t, Index> vertexOfPair;
  out.triangles.resize(mesh.triangles.size());
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t)
    for (std::size_t j = 0; j < 3; ++j) {
      const Index v = mesh.triangles[t][j], n = mesh.normalIndices[t][j];
      if (n == v) {
        out.triangles[t][j] = v;
        continue;
      }
      const auto [at, added] = vertexOfPair.try_emplace(std::uint64_t{v} << 32 | n, static_cast<Index>(out.positions.size()));
      if (added) {
        out.positions.push_back(mesh.positions[v]);
        out.normals.push_back(mesh.normals[n]);
      }
      out.triangles[t][j] = at->second;
    }
  return out;
}

bool sameFile(const std::filesystem::path& a, const std::filesystem::path& b) {
  std::error_code ec;
  const bool same = std::filesystem::equivalent(a, b, ec);
  return !ec && same;
}

}  // namespace loopbound
