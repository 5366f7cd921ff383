// OFF and PLY readers.
//
// Written here rather than taken from OpenMesh because OpenMesh 9's readers are not safe
// on bad input (measured): a PLY file whose header stops early makes its reader loop for
// minutes and then throw std::bad_alloc; an OFF comment after the header is read as
// numbers; and its importer interface passes PLY points as float. These readers check
// every count against the bytes present before allocating, name the line or element in
// errors, and keep double coordinates.
#include <array>
#include <bit>
#include <charconv>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "mesh/io_internal.h"
#include "mesh/triangulate.h"

namespace loopbound::mesh_io {
namespace {

bool isBlank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v'; }

std::vector<std::string_view> splitTokens(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && isBlank(line[i])) ++i;
    const std::size_t start = i;
    while (i < line.size() && !isBlank(line[i])) ++i;
    if (i > start) out.push_back(line.substr(start, i - start));
  }
  return out;
}

template <class T>
bool parseNumber(std::string_view s, T& out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && ptr == s.data() + s.size();
}

// ------------------------------------------------------------------------------ OFF

Expected<TriangleMesh> parseOff(std::string_view text, const std::string& name) {
  TriangleMesh mesh;
  mesh.sourceName = name;
  // Tokens with their line numbers, comments (# to end of line) removed.
  struct Token {
    std::string_view text;
    Index line;
  };
  std::vector<Token> tokens;
  std::vector<std::size_t> lineStart;  // index into tokens of each non-empty line's first token
  {
    std::size_t pos = 0;
    Index line = 0;
    while (pos < text.size()) {
      std::size_t end = text.find('\n', pos);
      if (end == std::string_view::npos) end = text.size();
      ++line;
      std::string_view content = text.substr(pos, end - pos);
      if (auto hash = content.find('#'); hash != std::string_view::npos) content = content.substr(0, hash);
      const auto parts = splitTokens(content);
      if (!parts.empty()) lineStart.push_back(tokens.size());
      for (auto p : parts) tokens.push_back({p, line});
      pos = end + 1;
    }
  }
  auto fail = [&](Index line, std::string message) -> Expected<TriangleMesh> {
    return InputError{name, line ? "line " + std::to_string(line) : std::string(), std::move(message)};
  };
  if (tokens.empty()) return fail(0, "empty OFF file");
  std::size_t t = 0;
  const std::string_view keyword = tokens[0].text;
  // [ST][C][N][4][n]OFF: only 3-D variants; extra per-vertex fields follow x y z on the line.
  if (keyword.size() < 3 || keyword.substr(keyword.size() - 3) != "OFF")
    return fail(tokens[0].line, "not an OFF file (expected the keyword OFF)");
  if (keyword.find('4') != std::string_view::npos || keyword.find('n') != std::string_view::npos)
    return fail(tokens[0].line, "OFF variant '" + std::string(keyword) + "' (not 3-D) is not supported");
  ++t;
  if (t < tokens.size() && tokens[t].text == "BINARY") return fail(tokens[t].line, "binary OFF is not supported");
  long long counts[3] = {0, 0, 0};
  for (int k = 0; k < 2; ++k) {
    if (t >= tokens.size()) return fail(tokens.back().line, "missing vertex/face counts");
    if (!parseNumber(tokens[t].text, counts[k]) || counts[k] < 0)
      return fail(tokens[t].line, "malformed count '" + std::string(tokens[t].text) + "'");
    ++t;
  }
  const Index countsLine = tokens[t - 1].line;
  // The edge count is optional and unused; it is the third number on the counts line.
  if (t < tokens.size() && tokens[t].line == countsLine) {
    if (!parseNumber(tokens[t].text, counts[2])) return fail(countsLine, "malformed edge count");
    ++t;
  }
  // Each vertex takes at least 3 tokens and each face at least 4: refuse counts the file
  // cannot hold before allocating.
  const std::size_t remaining = tokens.size() - t;
  if (static_cast<unsigned long long>(counts[0]) * 3 + static_cast<unsigned long long>(counts[1]) * 4 > remaining)
    return fail(countsLine, "header announces " + std::to_string(counts[0]) + " vertices and " +
                                std::to_string(counts[1]) + " faces, more than the file contains");
  // Vertices and faces are one per line: read line by line from here.
  std::size_t lineIndex = 0;
  while (lineIndex < lineStart.size() && lineStart[lineIndex] < t) ++lineIndex;
  auto lineTokens = [&](std::size_t li) {
    const std::size_t first = lineStart[li];
    const std::size_t last = li + 1 < lineStart.size() ? lineStart[li + 1] : tokens.size();
    return std::pair{first, last};
  };
  mesh.positions.reserve(static_cast<std::size_t>(counts[0]));
  for (long long v = 0; v < counts[0]; ++v, ++lineIndex) {
    if (lineIndex >= lineStart.size()) return fail(tokens.back().line, "file ends before vertex " + std::to_string(v));
    auto [first, last] = lineTokens(lineIndex);
    if (last - first < 3) return fail(tokens[first].line, "vertex " + std::to_string(v) + " needs 3 coordinates");
    double xyz[3];
    for (int k = 0; k < 3; ++k)
      if (!parseNumber(tokens[first + k].text, xyz[k]))
        return fail(tokens[first].line, "malformed number '" + std::string(tokens[first + k].text) + "'");
    mesh.positions.emplace_back(xyz[0], xyz[1], xyz[2]);
  }
  mesh_detail::PolygonList polygons;
  for (long long f = 0; f < counts[1]; ++f, ++lineIndex) {
    if (lineIndex >= lineStart.size()) return fail(tokens.back().line, "file ends before face " + std::to_string(f));
    auto [first, last] = lineTokens(lineIndex);
    const Index line = tokens[first].line;
    long long n = 0;
    if (!parseNumber(tokens[first].text, n) || n < 3)
      return fail(line, "face " + std::to_string(f) + ": malformed or too small vertex count '" +
                            std::string(tokens[first].text) + "'");
    if (static_cast<long long>(last - first - 1) < n)
      return fail(line, "face " + std::to_string(f) + " lists fewer than " + std::to_string(n) + " vertices");
    for (long long i = 0; i < n; ++i) {  // colour values may follow the indices
      long long index = 0;
      if (!parseNumber(tokens[first + 1 + static_cast<std::size_t>(i)].text, index) || index < 0 ||
          index >= static_cast<long long>(kInvalidIndex))
        return fail(line, "malformed vertex index '" + std::string(tokens[first + 1 + static_cast<std::size_t>(i)].text) + "'");
      polygons.corners.push_back(static_cast<Index>(index));
    }
    polygons.offsets.push_back(polygons.corners.size());
    polygons.lines.push_back(line);
  }
  mesh_detail::triangulatePolygons(polygons, mesh);
  return mesh;
}

// ------------------------------------------------------------------------------ PLY

enum class Scalar { Int8, UInt8, Int16, UInt16, Int32, UInt32, Float32, Float64 };

bool scalarFromName(std::string_view n, Scalar& out) {
  static constexpr std::pair<std::string_view, Scalar> names[] = {
      {"char", Scalar::Int8},     {"int8", Scalar::Int8},     {"uchar", Scalar::UInt8},   {"uint8", Scalar::UInt8},
      {"short", Scalar::Int16},   {"int16", Scalar::Int16},   {"ushort", Scalar::UInt16}, {"uint16", Scalar::UInt16},
      {"int", Scalar::Int32},     {"int32", Scalar::Int32},   {"uint", Scalar::UInt32},   {"uint32", Scalar::UInt32},
      {"float", Scalar::Float32}, {"float32", Scalar::Float32}, {"double", Scalar::Float64}, {"float64", Scalar::Float64}};
  for (const auto& [key, value] : names)
    if (key == n) {
      out = value;
      return true;
    }
  return false;
}

std::size_t scalarBytes(Scalar s) {
  switch (s) {
    case Scalar::Int8:
    case Scalar::UInt8: return 1;
    case Scalar::Int16:
    case Scalar::UInt16: return 2;
    case Scalar::Int32:
    case Scalar::UInt32:
    case Scalar::Float32: return 4;
    case Scalar::Float64: return 8;
  }
  return 0;
}

struct PlyProperty {
  std::string name;
  Scalar type = Scalar::Float32;
  bool isList = false;
  Scalar countType = Scalar::UInt8;
};

struct PlyElement {
  std::string name;
  std::size_t count = 0;
  std::vector<PlyProperty> properties;
};

/// Reads values from an ASCII token stream or a binary byte range; every read is bounds
/// checked, so a short file is an error, never a hang or an overrun.
class PlyBody {
 public:
  PlyBody(std::string_view body, bool ascii, bool bigEndian) : body_(body), ascii_(ascii), bigEndian_(bigEndian) {}

  bool read(Scalar type, double& out) {
    if (ascii_) {
      const std::string_view token = nextToken();
      return !token.empty() && parseNumber(token, out);
    }
    const std::size_t n = scalarBytes(type);
    if (pos_ + n > body_.size()) return false;
    unsigned char b[8];
    std::memcpy(b, body_.data() + pos_, n);
    pos_ += n;
    if (bigEndian_ != (std::endian::native == std::endian::big))
      for (std::size_t i = 0; i < n / 2; ++i) std::swap(b[i], b[n - 1 - i]);
    switch (type) {
      case Scalar::Int8: out = static_cast<std::int8_t>(b[0]); break;
      case Scalar::UInt8: out = b[0]; break;
      case Scalar::Int16: out = load<std::int16_t>(b); break;
      case Scalar::UInt16: out = load<std::uint16_t>(b); break;
      case Scalar::Int32: out = load<std::int32_t>(b); break;
      case Scalar::UInt32: out = load<std::uint32_t>(b); break;
      case Scalar::Float32: out = load<float>(b); break;
      case Scalar::Float64: out = load<double>(b); break;
    }
    return true;
  }
  [[nodiscard]] std::size_t remainingBytes() const { return body_.size() - pos_; }

 private:
  template <class T>
  static double load(const unsigned char* b) {
    T v;
    std::memcpy(&v, b, sizeof(T));
    return static_cast<double>(v);
  }
  std::string_view nextToken() {
    while (pos_ < body_.size() && (isBlank(body_[pos_]) || body_[pos_] == '\n')) ++pos_;
    const std::size_t start = pos_;
    while (pos_ < body_.size() && !isBlank(body_[pos_]) && body_[pos_] != '\n') ++pos_;
    return body_.substr(start, pos_ - start);
  }
  std::string_view body_;
  std::size_t pos_ = 0;
  bool ascii_;
  bool bigEndian_;
};

Expected<TriangleMesh> parsePly(std::string_view bytes, const std::string& name) {
  auto fail = [&](std::string element, std::string message) -> Expected<TriangleMesh> {
    return InputError{name, std::move(element), std::move(message)};
  };
  std::vector<PlyElement> elements;
  bool ascii = false, bigEndian = false, haveFormat = false;
  std::size_t pos = 0;
  Index line = 0;
  bool ended = false;
  while (pos < bytes.size()) {
    std::size_t end = bytes.find('\n', pos);
    if (end == std::string_view::npos) end = bytes.size();
    ++line;
    const auto words = splitTokens(bytes.substr(pos, end - pos));
    pos = end + 1;
    const std::string where = "header line " + std::to_string(line);
    if (line == 1) {
      if (words.size() != 1 || words[0] != "ply") return fail("", "not a PLY file (missing 'ply' magic)");
      continue;
    }
    if (words.empty() || words[0] == "comment" || words[0] == "obj_info") continue;
    if (words[0] == "end_header") {
      ended = true;
      break;
    }
    if (words[0] == "format") {
      if (words.size() != 3 || words[2] != "1.0") return fail(where, "malformed format line");
      if (words[1] == "ascii") ascii = true;
      else if (words[1] == "binary_little_endian") bigEndian = false;
      else if (words[1] == "binary_big_endian") bigEndian = true;
      else return fail(where, "unknown PLY format '" + std::string(words[1]) + "'");
      haveFormat = true;
    } else if (words[0] == "element") {
      unsigned long long count = 0;
      if (words.size() != 3 || !parseNumber(words[2], count)) return fail(where, "malformed element line");
      elements.push_back({std::string(words[1]), static_cast<std::size_t>(count), {}});
    } else if (words[0] == "property") {
      if (elements.empty()) return fail(where, "property before any element");
      PlyProperty p;
      if (words.size() == 5 && words[1] == "list") {
        p.isList = true;
        if (!scalarFromName(words[2], p.countType) || !scalarFromName(words[3], p.type))
          return fail(where, "unknown list types");
        p.name = words[4];
      } else if (words.size() == 3) {
        if (!scalarFromName(words[1], p.type)) return fail(where, "unknown property type '" + std::string(words[1]) + "'");
        p.name = words[2];
      } else {
        return fail(where, "malformed property line");
      }
      elements.back().properties.push_back(p);
    } else {
      return fail(where, "unknown header statement '" + std::string(words[0]) + "'");
    }
  }
  if (!ended) return fail("", "PLY header has no end_header");
  if (!haveFormat) return fail("", "PLY header has no format line");

  PlyBody body(pos <= bytes.size() ? bytes.substr(pos) : std::string_view{}, ascii, bigEndian);
  TriangleMesh mesh;
  mesh.sourceName = name;
  mesh_detail::PolygonList polygons;
  bool sawVertices = false;
  for (const PlyElement& element : elements) {
    // Each record needs at least one byte (binary) or one token (ASCII, >= 2 bytes with a
    // separator): refuse counts the remaining file cannot hold before allocating.
    std::size_t minRecord = 0;
    for (const PlyProperty& p : element.properties) minRecord += ascii ? 1 : scalarBytes(p.isList ? p.countType : p.type);
    if (minRecord > 0 && element.count > body.remainingBytes() / minRecord)
      return fail("element " + element.name, "header announces " + std::to_string(element.count) +
                                                 " records, more than the file contains");
    const bool isVertex = element.name == "vertex", isFace = element.name == "face";
    int xyz[3] = {-1, -1, -1};
    int indexList = -1;
    for (std::size_t i = 0; i < element.properties.size(); ++i) {
      const PlyProperty& p = element.properties[i];
      if (isVertex && !p.isList && (p.name == "x" || p.name == "y" || p.name == "z")) xyz[p.name[0] - 'x'] = static_cast<int>(i);
      if (isFace && p.isList && (p.name == "vertex_indices" || p.name == "vertex_index")) indexList = static_cast<int>(i);
    }
    if (isVertex) {
      if (xyz[0] < 0 || xyz[1] < 0 || xyz[2] < 0) return fail("element vertex", "vertex element lacks x, y or z");
      if (element.count >= kInvalidIndex) return fail("element vertex", "too many vertices");
      mesh.positions.reserve(element.count);
      sawVertices = true;
    }
    if (isFace && indexList < 0) return fail("element face", "face element lacks a vertex_indices list");
    for (std::size_t r = 0; r < element.count; ++r) {
      const std::string record = element.name + " " + std::to_string(r);
      Vec3d point(0.0);
      for (std::size_t i = 0; i < element.properties.size(); ++i) {
        const PlyProperty& p = element.properties[i];
        if (!p.isList) {
          double value = 0;
          if (!body.read(p.type, value)) return fail(record, "file ends or number malformed in property " + p.name);
          for (int k = 0; k < 3; ++k)
            if (isVertex && static_cast<int>(i) == xyz[k]) point[k] = value;
          continue;
        }
        double countValue = 0;
        if (!body.read(p.countType, countValue) || countValue < 0 || countValue != static_cast<double>(static_cast<long long>(countValue)))
          return fail(record, "malformed list length in property " + p.name);
        const auto n = static_cast<std::size_t>(countValue);
        if (!ascii && n * scalarBytes(p.type) > body.remainingBytes()) return fail(record, "file ends inside list " + p.name);
        const bool keep = isFace && static_cast<int>(i) == indexList;
        if (keep && n < 3) return fail(record, "face has " + std::to_string(n) + " vertices");
        for (std::size_t k = 0; k < n; ++k) {
          double value = 0;
          if (!body.read(p.type, value)) return fail(record, "file ends or number malformed in list " + p.name);
          if (!keep) continue;
          if (value < 0 || value >= static_cast<double>(kInvalidIndex) || value != static_cast<double>(static_cast<long long>(value)))
            return fail(record, "malformed vertex index");
          polygons.corners.push_back(static_cast<Index>(value));
        }
        if (keep) polygons.offsets.push_back(polygons.corners.size());
      }
      if (isVertex) mesh.positions.push_back(point);
    }
  }
  if (!sawVertices) return fail("", "PLY file has no vertex element");
  mesh_detail::triangulatePolygons(polygons, mesh);
  return mesh;
}

}  // namespace

Expected<TriangleMesh> readOff(const std::filesystem::path& path) {
  auto bytes = readFileBytes(path);
  if (!bytes) return bytes.error();
  return parseOff(*bytes, displayName(path));
}

Expected<TriangleMesh> readPly(const std::filesystem::path& path) {
  auto bytes = readFileBytes(path);
  if (!bytes) return bytes.error();
  return parsePly(*bytes, displayName(path));
}

}  // namespace loopbound::mesh_io
