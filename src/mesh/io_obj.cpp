// Wavefront OBJ reader with OpenSubdiv shape tags (`t crease`, `t corner`, ...).
//
// A hand-written tokenizer over the whole file in memory, numbers through std::from_chars:
// iostream parsing is ~10x slower and locale dependent. Every error names the line.
#include <algorithm>
#include <charconv>
#include <cstdint>
#include <limits>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "mesh/io_internal.h"
#include "mesh/triangulate.h"

namespace loopbound::mesh_io {
namespace {

constexpr bool isSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v'; }

/// Splits one line into whitespace-separated tokens; `#` starts a comment anywhere
/// (it is not a legal character of any numeric field).
class Tokens {
 public:
  explicit Tokens(std::string_view line) {
    if (auto hash = line.find('#'); hash != std::string_view::npos) line = line.substr(0, hash);
    std::size_t i = 0;
    while (i < line.size()) {
      while (i < line.size() && isSpace(line[i])) ++i;
      std::size_t start = i;
      while (i < line.size() && !isSpace(line[i])) ++i;
      if (i > start) tokens_.push_back(line.substr(start, i - start));
    }
  }
  [[nodiscard]] std::size_t size() const { return tokens_.size(); }
  [[nodiscard]] bool empty() const { return tokens_.empty(); }
  std::string_view operator[](std::size_t i) const { return tokens_[i]; }

 private:
  // Small-buffer: a line rarely has more than a dozen tokens; reuse avoids churn.
  std::vector<std::string_view> tokens_;
};

bool parseDouble(std::string_view s, double& out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);  // from_chars rejects a leading '+'
  if (s.empty()) return false;
  auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && ptr == s.data() + s.size();
}

bool parseInt(std::string_view s, long long& out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && ptr == s.data() + s.size();
}

class ObjParser {
 public:
  explicit ObjParser(const std::string& name) { mesh_.sourceName = name; }

  Expected<TriangleMesh> run(std::string_view text) {
    std::size_t pos = 0;
    Index lineNumber = 0;
    while (pos < text.size()) {
      std::size_t end = text.find('\n', pos);
      if (end == std::string_view::npos) end = text.size();
      ++lineNumber;
      if (lineNumber == std::numeric_limits<Index>::max())
        return fail(lineNumber, "file has too many lines");
      line_ = lineNumber;
      if (auto status = parseLine(text.substr(pos, end - pos)); !status.ok()) return status.error();
      pos = end + 1;
    }
    mesh_detail::triangulatePolygons(polygons_, mesh_);
    return std::move(mesh_);
  }

 private:
  InputError fail(Index line, std::string message) const {
    return InputError{mesh_.sourceName, "line " + std::to_string(line), std::move(message)};
  }
  InputError fail(std::string message) const { return fail(line_, std::move(message)); }

  Status parseLine(std::string_view line) {
    Tokens tokens(line);
    if (tokens.empty()) return {};
    const std::string_view keyword = tokens[0];
    if (keyword == "v") return parseVertex(tokens);
    if (keyword == "f") return parseFace(tokens);
    if (keyword == "vt") return parseNumbers(tokens, 1, 3, textureCoordinates_);
    if (keyword == "vn") return parseNumbers(tokens, 3, 3, normalCount_);
    if (keyword == "vp") return parseNumbers(tokens, 1, 3, parameterCount_);
    if (keyword == "t") return parseTag(tokens);
    // Grouping, material and smoothing statements carry nothing the surface depends on;
    // `l` (polylines) and `p` (points) are not faces of the surface.
    if (keyword == "o" || keyword == "g" || keyword == "s" || keyword == "usemtl" ||
        keyword == "mtllib" || keyword == "l" || keyword == "p")
      return {};
    return fail("unknown OBJ statement '" + std::string(keyword) + "'");
  }

  Status parseVertex(const Tokens& tokens) {
    // `v x y z`, `v x y z w` (w must be 1: rational points are not supported) or
    // `v x y z r g b [a]` (vertex colours, ignored).
    const std::size_t n = tokens.size() - 1;
    if (n != 3 && n != 4 && n != 6 && n != 7)
      return fail("'v' needs 3 coordinates (optionally w or an RGB colour), got " + std::to_string(n) + " numbers");
    double values[7];
    for (std::size_t i = 0; i < n; ++i)
      if (!parseDouble(tokens[i + 1], values[i]))
        return fail("malformed number '" + std::string(tokens[i + 1]) + "' in 'v'");
    if (n == 4 && values[3] != 1.0) return fail("rational vertex (w != 1) is not supported");
    if (mesh_.positions.size() >= kInvalidIndex - 1) return fail("too many vertices");
    mesh_.positions.emplace_back(values[0], values[1], values[2]);
    return {};
  }

  Status parseNumbers(const Tokens& tokens, std::size_t minCount, std::size_t maxCount, std::size_t& counter) {
    const std::size_t n = tokens.size() - 1;
    if (n < minCount || n > maxCount) {
      std::string message(tokens[0]);
      message.append(" needs ").append(std::to_string(minCount));
      if (minCount != maxCount) message.append(" to ").append(std::to_string(maxCount));
      message.append(" numbers, got ").append(std::to_string(n));
      return fail(std::move(message));
    }
    for (std::size_t i = 1; i <= n; ++i) {
      double value = 0.0;
      if (!parseDouble(tokens[i], value))
        return fail("malformed number '" + std::string(tokens[i]) + "' in '" + std::string(tokens[0]) + "'");
    }
    ++counter;
    return {};
  }

  /// Resolves an OBJ index (1-based, or negative = relative to the current end) against
  /// `count` elements defined so far. Positive indices past the end are kept (a later
  /// `v` may define them; validateMesh reports them if not); negative ones must resolve.
  Status resolveIndex(std::string_view text, std::size_t count, const char* what, Index& out) {
    long long value = 0;
    if (!parseInt(text, value)) return fail("malformed " + std::string(what) + " index '" + std::string(text) + "'");
    if (value == 0) return fail(std::string(what) + " index 0 (OBJ indices start at 1)");
    if (value > 0) {
      if (value >= static_cast<long long>(kInvalidIndex)) return fail(std::string(what) + " index too large");
      out = static_cast<Index>(value - 1);
      return {};
    }
    if (-value > static_cast<long long>(count))
      return fail("relative " + std::string(what) + " index " + std::to_string(value) + " points before the first " +
                  what + " (only " + std::to_string(count) + " defined so far)");
    out = static_cast<Index>(static_cast<long long>(count) + value);
    return {};
  }

  Status parseFace(const Tokens& tokens) {
    const std::size_t n = tokens.size() - 1;
    if (n < 3) return fail("face needs at least 3 vertices, got " + std::to_string(n));
    for (std::size_t i = 1; i <= n; ++i) {
      // v | v/vt | v//vn | v/vt/vn. Texture and normal references are checked for syntax
      // (and relative ones for range) but not kept: the surface uses positions only.
      std::string_view ref = tokens[i];
      std::string_view parts[3];
      std::size_t numParts = 0;
      while (true) {
        const std::size_t slash = ref.find('/');
        if (numParts == 2 && slash != std::string_view::npos)
          return fail("malformed face vertex '" + std::string(tokens[i]) + "' (more than two '/')");
        parts[numParts++] = ref.substr(0, slash);
        if (slash == std::string_view::npos) break;
        ref.remove_prefix(slash + 1);
      }
      Index vertex = 0;
      if (auto s = resolveIndex(parts[0], mesh_.positions.size(), "vertex", vertex); !s.ok()) return s;
      // Empty texture/normal parts ("1//", "1/") are absent references, as in most readers.
      Index unused = 0;
      if (numParts >= 2 && !parts[1].empty())
        if (auto s = resolveIndex(parts[1], textureCoordinates_, "texture coordinate", unused); !s.ok()) return s;
      if (numParts == 3 && !parts[2].empty())
        if (auto s = resolveIndex(parts[2], normalCount_, "normal", unused); !s.ok()) return s;
      polygons_.corners.push_back(vertex);
    }
    if (polygons_.corners.size() >= kInvalidIndex - 1) return fail("too many faces");
    polygons_.offsets.push_back(polygons_.corners.size());
    polygons_.lines.push_back(line_);
    return {};
  }

  /// `t name nint/nfloat/nstring ints... floats... strings...` as read by OpenSubdiv's
  /// regression/common/shape_utils.cpp (Shape::tag::parseTag) and applied by far_utils.h
  /// (crease ints are vertex *pairs*; one float applies to all, else one per pair/vertex;
  /// negative sharpness is clamped to 0 as in far_utils.h).
  Status parseTag(const Tokens& tokens) {
    if (tokens.size() < 3) return fail("tag needs a name and counts 'nint/nfloat/nstring'");
    const std::string_view name = tokens[1];
    long long counts[3] = {0, 0, 0};
    {
      std::string_view c = tokens[2];
      for (int k = 0; k < 3; ++k) {
        const std::size_t slash = c.find('/');
        if ((k < 2) == (slash == std::string_view::npos) || !parseInt(c.substr(0, slash), counts[k]) || counts[k] < 0)
          return fail("malformed tag counts '" + std::string(tokens[2]) + "' (expected nint/nfloat/nstring)");
        if (slash != std::string_view::npos) c.remove_prefix(slash + 1);
      }
    }
    const auto numInts = static_cast<std::size_t>(counts[0]);
    const auto numFloats = static_cast<std::size_t>(counts[1]);
    const auto numStrings = static_cast<std::size_t>(counts[2]);
    if (tokens.size() != 3 + numInts + numFloats + numStrings)
      return fail("tag '" + std::string(name) + "' declares " + std::to_string(numInts + numFloats + numStrings) +
                  " arguments but has " + std::to_string(tokens.size() - 3));
    std::vector<long long> ints(numInts);
    std::vector<float> floats(numFloats);
    for (std::size_t i = 0; i < numInts; ++i)
      if (!parseInt(tokens[3 + i], ints[i]))
        return fail("malformed integer '" + std::string(tokens[3 + i]) + "' in tag '" + std::string(name) + "'");
    for (std::size_t i = 0; i < numFloats; ++i) {
      double value = 0.0;
      if (!parseDouble(tokens[3 + numInts + i], value))
        return fail("malformed number '" + std::string(tokens[3 + numInts + i]) + "' in tag '" + std::string(name) + "'");
      floats[i] = static_cast<float>(value);
    }
    auto vertexArg = [&](long long v, Index& out) -> Status {
      if (v < 0 || v >= static_cast<long long>(kInvalidIndex))
        return fail("tag '" + std::string(name) + "' names vertex " + std::to_string(v) + ", which is not a vertex index");
      out = static_cast<Index>(v);  // existence is checked by validateMesh (a later `v` may define it)
      return {};
    };
    auto sharpnessFor = [&](std::size_t item) { return std::max(0.0f, floats.size() == 1 ? floats[0] : floats[item]); };

    if (name == "crease") {
      if (numInts < 2 || numInts % 2 != 0) return fail("tag 'crease' needs vertex pairs (an even number of integers)");
      const std::size_t pairs = numInts / 2;
      if (numFloats != 1 && numFloats != pairs)
        return fail("tag 'crease' needs 1 sharpness or one per vertex pair, got " + std::to_string(numFloats));
      for (std::size_t p = 0; p < pairs; ++p) {
        EdgeSharpness crease;
        if (auto s = vertexArg(ints[2 * p], crease.v0); !s.ok()) return s;
        if (auto s = vertexArg(ints[2 * p + 1], crease.v1); !s.ok()) return s;
        crease.sharpness = sharpnessFor(p);
        mesh_.tags.creases.push_back(crease);
      }
      return {};
    }
    if (name == "corner") {
      if (numInts < 1) return fail("tag 'corner' needs at least one vertex");
      if (numFloats != 1 && numFloats != numInts)
        return fail("tag 'corner' needs 1 sharpness or one per vertex, got " + std::to_string(numFloats));
      for (std::size_t i = 0; i < numInts; ++i) {
        VertexSharpness corner;
        if (auto s = vertexArg(ints[i], corner.vertex); !s.ok()) return s;
        corner.sharpness = sharpnessFor(i);
        mesh_.tags.corners.push_back(corner);
      }
      return {};
    }
    if (name == "interpolateboundary") {
      if (numInts != 1 || ints[0] < 0 || ints[0] > 2)
        return fail("tag 'interpolateboundary' needs one integer 0, 1 or 2");
      mesh_.tags.interpolateBoundary = static_cast<int>(ints[0]);
      return {};
    }
    if (name == "creasemethod") {
      // far_utils.h: one string, "normal" (uniform) or "chaikin"; an integer 0/1 is accepted too.
      const std::string_view value = numStrings == 1 ? tokens[3 + numInts + numFloats] : std::string_view{};
      if (numStrings == 1 && numInts == 0 && (value == "normal" || value == "uniform")) mesh_.tags.creaseMethod = 0;
      else if (numStrings == 1 && numInts == 0 && value == "chaikin") mesh_.tags.creaseMethod = 1;
      else if (numStrings == 0 && numInts == 1 && (ints[0] == 0 || ints[0] == 1)) mesh_.tags.creaseMethod = static_cast<int>(ints[0]);
      else return fail("tag 'creasemethod' needs \"normal\" or \"chaikin\"");
      return {};
    }
    // Face-varying tags only affect face-varying data (UVs), which is not read.
    if (name == "facevaryinginterpolateboundary" || name == "facevaryingpropagatecorners") return {};
    return fail("subdivision tag '" + std::string(name) + "' is not supported");
  }

  TriangleMesh mesh_;
  Index line_ = 0;
  std::size_t textureCoordinates_ = 0, normalCount_ = 0, parameterCount_ = 0;
  mesh_detail::PolygonList polygons_;  // triangulated once all faces are known
};

}  // namespace

Expected<TriangleMesh> parseObj(std::string_view text, const std::string& name) {
  return ObjParser(name).run(text);
}

Expected<TriangleMesh> readObj(const std::filesystem::path& path) {
  auto bytes = readFileBytes(path);
  if (!bytes) return bytes.error();
  return parseObj(*bytes, displayName(path));
}

}  // namespace loopbound::mesh_io
