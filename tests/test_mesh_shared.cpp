// Every mesh of the shared test set (LOOPBOUND_SHARED_DATA_DIR) reads, and its statistics
// and validation outcome match MANIFEST.md. Expectations are parsed from MANIFEST.md's
// columns at run time (V, F with the polygon breakdown, closed/bnd, nonmanE, valence,
// comps, genus, diag, notes), never copied from this library's output.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <chrono>
#include <cstring>
#include <functional>
#include <optional>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>
#include <ostream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "loopbound/mesh/io.h"
#include "loopbound/mesh/topology.h"
#include "loopbound/mesh/validate.h"

namespace fs = std::filesystem;
using namespace loopbound;

namespace {

const fs::path kShared = LOOPBOUND_SHARED_DATA_DIR;

std::string trim(const std::string& s) {
  const auto a = s.find_first_not_of(" \t"), b = s.find_last_not_of(" \t");
  return a == std::string::npos ? std::string() : s.substr(a, b - a + 1);
}

/// Genus column: "-", "g" or "gxN" (N components of genus g). Returns the Euler
/// characteristic sum(2 - 2 g), or nothing for "-".
std::optional<long> eulerFromGenus(const std::string& genus, std::size_t components) {
  if (genus.empty() || genus == "-") return std::nullopt;
  const auto x = genus.find('x');
  const long g = std::stol(genus.substr(0, x));
  const long n = x == std::string::npos ? static_cast<long>(components) : std::stol(genus.substr(x + 1));
  return n * (2 - 2 * g);
}

struct Range {
  int lo = 0, hi = 0;
};

Range parseRange(const std::string& s) {
  const auto dots = s.find("..");
  return {std::stoi(s.substr(0, dots)), std::stoi(s.substr(dots + 2))};
}

struct ManifestRow {
  std::string file;
  std::size_t vertices = 0, faces = 0;
  std::map<int, std::size_t> polygons;  // k-gon -> count, k > 3
  std::size_t boundaryEdges = 0;
  std::size_t nonManifoldEdges = 0;
  Range valence;
  std::size_t components = 0;
  std::string genus;
  std::string diag;
  std::map<std::string, std::size_t> notes;  // nonmanV, degenerate, dupV, misoriented, unrefV
  std::map<std::string, std::size_t> tags;   // crease, corner, interpolateboundary (tag lines)
  bool hasWeld = false;
  std::size_t weldVertices = 0, weldBoundary = 0, weldNonManifold = 0;
  Range weldValence;
  std::string weldGenus;

  [[nodiscard]] std::size_t note(const std::string& key) const {
    auto it = notes.find(key);
    return it == notes.end() ? 0 : it->second;
  }
  [[nodiscard]] bool isGltf() const { return file.ends_with(".glb") || file.ends_with(".gltf"); }
};
/// GoogleTest's name for a row (instead of a byte dump in the CTest listing).
void PrintTo(const ManifestRow& row, std::ostream* os) { *os << row.file; }

std::vector<ManifestRow> parseManifest() {
  std::vector<ManifestRow> rows;
  std::ifstream in(kShared / "MANIFEST.md");
  std::string line;
  const std::regex polygon(R"((\d+)-gon:(\d+))"), keyValue(R"((\w+)=(\d+))"), tag(R"((\w+):(\d+))");
  while (std::getline(in, line)) {
    if (line.rfind("| ", 0) != 0) continue;
    std::vector<std::string> cols;
    std::stringstream ss(line.substr(1));
    std::string col;
    while (std::getline(ss, col, '|')) cols.push_back(trim(col));
    if (cols.size() < 14) continue;
    ManifestRow r;
    r.file = cols[0];
    if (!(r.file.ends_with(".obj") || r.isGltf())) continue;
    r.vertices = std::stoul(cols[5]);
    r.faces = std::stoul(cols[6]);
    for (std::sregex_iterator it(cols[6].begin(), cols[6].end(), polygon), end; it != end; ++it)
      r.polygons[std::stoi((*it)[1])] = std::stoul((*it)[2]);
    r.boundaryEdges = cols[7] == "closed" ? 0 : std::stoul(cols[7].substr(cols[7].find('=') + 1));
    r.nonManifoldEdges = std::stoul(cols[8]);
    r.valence = parseRange(cols[9]);
    r.components = std::stoul(cols[10]);
    r.genus = cols[11];
    r.diag = cols[12];
    std::string notes = cols[13];
    const auto weld = notes.find("after position-weld:");
    std::string weldPart;
    if (weld != std::string::npos) {
      weldPart = notes.substr(weld);
      notes = notes.substr(0, weld);
    }
    const auto tagsAt = notes.find("tags ");
    if (tagsAt != std::string::npos) {
      const std::string tagPart = notes.substr(tagsAt);
      for (std::sregex_iterator it(tagPart.begin(), tagPart.end(), tag), end; it != end; ++it)
        r.tags[(*it)[1]] = std::stoul((*it)[2]);
      notes = notes.substr(0, tagsAt);
    }
    for (std::sregex_iterator it(notes.begin(), notes.end(), keyValue), end; it != end; ++it)
      r.notes[(*it)[1]] = std::stoul((*it)[2]);
    if (!weldPart.empty()) {
      std::smatch m;
      const std::regex weldRe(R"(V=(\d+) bnd=(\d+) nonman=(\d+) val (\d+\.\.\d+) genus (\S+))");
      if (std::regex_search(weldPart, m, weldRe)) {
        r.hasWeld = true;
        r.weldVertices = std::stoul(m[1]);
        r.weldBoundary = std::stoul(m[2]);
        r.weldNonManifold = std::stoul(m[3]);
        r.weldValence = parseRange(m[4]);
        r.weldGenus = m[5];
      }
    }
    rows.push_back(r);
  }
  return rows;
}

std::vector<ManifestRow> rowsOrPlaceholder() {
  std::vector<ManifestRow> rows;
  if (fs::exists(kShared / "MANIFEST.md")) rows = parseManifest();
  if (rows.empty()) {
    rows.emplace_back();
    rows.back().file = "missing";
  }
  return rows;
}

/// For glTF: true if the default scene instantiates every mesh exactly once (then the
/// raw, per-mesh statistics of MANIFEST.md describe what readMesh returns), and the total
/// number of primitives (the reader welds within a primitive, the manifest across the file).
struct GltfShape {
  bool eachMeshOnce = false;
  std::size_t primitives = 0;
};

GltfShape inspectGltf(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::string bytes{std::istreambuf_iterator<char>(in), {}};
  std::string text = bytes;
  if (path.extension() == ".glb") {
    std::uint32_t length = 0;
    std::memcpy(&length, bytes.data() + 12, 4);
    text = bytes.substr(20, length);
  }
  const auto doc = nlohmann::json::parse(text);
  GltfShape shape;
  std::vector<int> uses(doc["meshes"].size(), 0);
  for (const auto& m : doc["meshes"]) shape.primitives += m["primitives"].size();
  const int scene = doc.value("scene", 0);
  std::function<void(int)> visit = [&](int n) {
    const auto& node = doc["nodes"][n];
    if (node.contains("mesh")) ++uses[node["mesh"].get<int>()];
    if (node.contains("children"))
      for (int c : node["children"]) visit(c);
  };
  for (int n : doc["scenes"][scene]["nodes"]) visit(n);
  shape.eachMeshOnce = std::all_of(uses.begin(), uses.end(), [](int u) { return u == 1; });
  return shape;
}

/// Referenced vertices whose position exactly repeats an earlier referenced one.
std::size_t duplicatePositions(const TriangleMesh& mesh) {
  std::vector<char> referenced(mesh.numVertices(), 0);
  for (const Triangle& t : mesh.triangles)
    for (Index v : t)
      if (v < mesh.numVertices()) referenced[v] = 1;
  std::set<std::array<double, 3>> seen;
  std::size_t dup = 0;
  for (std::size_t v = 0; v < mesh.numVertices(); ++v)
    if (referenced[v] && !seen.insert({mesh.positions[v].x, mesh.positions[v].y, mesh.positions[v].z}).second) ++dup;
  return dup;
}

std::string fourDigits(double value) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.4g", value);
  return buffer;
}

class SharedMesh : public ::testing::TestWithParam<ManifestRow> {};

TEST_P(SharedMesh, ReadsAndMatchesManifest) {
  const ManifestRow& row = GetParam();
  if (row.file == "missing") GTEST_SKIP() << "no shared data at " << kShared;
  const fs::path path = kShared / row.file;
  ASSERT_TRUE(fs::exists(path)) << path;

  // Raw statistics are comparable to what readMesh returns for OBJ, and for glTF without
  // welding when every mesh is instantiated exactly once.
  const GltfShape shape = row.isGltf() ? inspectGltf(path) : GltfShape{true, 0};
  auto raw = readMesh(path, ReadOptions{.weldGltfVertices = false});
  ASSERT_TRUE(raw.ok()) << raw.error().what();
  const TriangleMesh& mesh = *raw;
  const MeshInfo info = computeMeshInfo(mesh);
  const bool allTriangles = row.polygons.empty();
  if (shape.eachMeshOnce) {
    EXPECT_EQ(info.vertices - info.unreferencedVertices, row.vertices);
    std::size_t extraTriangles = 0, polygons = 0;
    for (const auto& [k, count] : row.polygons) {
      extraTriangles += count * static_cast<std::size_t>(k - 3);
      polygons += count;
    }
    EXPECT_EQ(mesh.numTriangles(), row.faces + extraTriangles);
    EXPECT_EQ(mesh.polygonsTriangulated, polygons);
    EXPECT_EQ(info.boundaryEdges, row.boundaryEdges);
    EXPECT_EQ(info.nonManifoldEdges, row.nonManifoldEdges);
    EXPECT_EQ(info.components, row.components);
    if (allTriangles) {  // fan diagonals add edge neighbours to polygon meshes
      ASSERT_FALSE(info.valenceHistogram.empty());
      EXPECT_EQ(info.valenceHistogram.begin()->first, row.valence.lo);
      EXPECT_EQ(info.valenceHistogram.rbegin()->first, row.valence.hi);
    }
    // V - E + F is unchanged by triangulating polygons (one edge and one face per diagonal).
    if (auto euler = eulerFromGenus(row.genus, row.components)) {
      EXPECT_EQ(info.eulerCharacteristic, *euler);
    }
    EXPECT_EQ(info.nonManifoldVertices, row.note("nonmanV"));
    EXPECT_EQ(duplicatePositions(mesh), row.note("dupV"));
    EXPECT_EQ(info.unreferencedVertices, row.note("unrefV"));
  }
  if (!row.isGltf()) {  // glTF: the manifest ignores node transforms
    EXPECT_EQ(fourDigits(info.boundsDiagonal), row.diag);
  }
  for (const auto& [name, lines] : row.tags) {
    // All tag lines of the set are single-item forms (`t crease 2/1/0`, `t corner 1/1/0`).
    if (name == "crease") {
      EXPECT_EQ(mesh.tags.creases.size(), lines);
    } else if (name == "corner") {
      EXPECT_EQ(mesh.tags.corners.size(), lines);
    } else if (name == "interpolateboundary") {
      EXPECT_GE(mesh.tags.interpolateBoundary, 0);
    }
  }

  // Validation. Order in validateMesh: degenerate faces, non-manifold edges, orientation,
  // non-manifold vertices.
  const bool degenerate = row.note("degenerate") > 0;
  if (!row.isGltf()) {
    const bool expectValid =
        !degenerate && row.nonManifoldEdges == 0 && row.note("misoriented") == 0 && row.note("nonmanV") == 0;
    const Status status = validateMesh(mesh);
    EXPECT_EQ(status.ok(), expectValid) << (status.ok() ? "valid" : status.error().what());
    if (!status.ok()) {
      EXPECT_EQ(status.error().file, path.string());
      const std::string& element = status.error().element;
      if (degenerate) {
        EXPECT_EQ(element.rfind("line ", 0), 0u) << element;
      } else if (row.nonManifoldEdges > 0 || row.note("misoriented") > 0) {
        EXPECT_EQ(element.rfind("edge (", 0), 0u) << element;
      } else {
        EXPECT_EQ(element.rfind("vertex ", 0), 0u) << element;
      }
    } else {
      auto topology = MeshTopology::build(mesh);
      ASSERT_TRUE(topology.ok()) << topology.error().what();
      EXPECT_EQ(static_cast<long>(topology->numVertices()) - static_cast<long>(topology->numEdges()) +
                    static_cast<long>(topology->numFaces()),
                info.eulerCharacteristic + static_cast<long>(info.unreferencedVertices));
      std::size_t boundary = 0;
      for (Index e = 0; e < topology->numEdges(); ++e) boundary += topology->isBoundaryEdge(e);
      EXPECT_EQ(boundary, row.boundaryEdges);
    }
  }

  if (row.isGltf()) {
    auto welded = readMesh(path);  // default: weld within each primitive
    ASSERT_TRUE(welded.ok()) << welded.error().what();
    const Status status = validateMesh(*welded);
    if (degenerate) {
      ASSERT_FALSE(status.ok());
      EXPECT_EQ(status.error().element.rfind("face ", 0), 0u) << status.error().what();
    }
    if (row.hasWeld && shape.eachMeshOnce && shape.primitives == 1) {
      const MeshInfo w = computeMeshInfo(*welded);
      EXPECT_EQ(w.vertices - w.unreferencedVertices, row.weldVertices);
      EXPECT_EQ(row.vertices - row.note("dupV"), row.weldVertices);  // the manifest is self-consistent
      EXPECT_EQ(w.boundaryEdges, row.weldBoundary);
      EXPECT_EQ(w.nonManifoldEdges, row.weldNonManifold);
      EXPECT_EQ(w.valenceHistogram.begin()->first, row.weldValence.lo);
      EXPECT_EQ(w.valenceHistogram.rbegin()->first, row.weldValence.hi);
      if (auto euler = eulerFromGenus(row.weldGenus, 1)) {
        EXPECT_EQ(w.eulerCharacteristic, *euler);
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Manifest, SharedMesh, ::testing::ValuesIn(rowsOrPlaceholder()),
                         [](const ::testing::TestParamInfo<ManifestRow>& param) {
                           std::string name = param.param.file;
                           for (char& c : name)
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           return name;
                         });

class SharedNamed : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kShared / "MANIFEST.md")) GTEST_SKIP() << "no shared data at " << kShared;
  }
};

TEST_F(SharedNamed, CycloidalIsRefusedNamingAnEdge) {
  auto mesh = readMesh(kShared / "cycloidal_nonmanifold.obj");
  ASSERT_TRUE(mesh.ok()) << mesh.error().what();
  const Status s = validateMesh(*mesh);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error().element.rfind("edge (", 0), 0u) << s.error().what();
  EXPECT_NE(s.error().message.find("non-manifold edge"), std::string::npos) << s.error().what();
  EXPECT_FALSE(MeshTopology::build(*mesh).ok());
}

TEST_F(SharedNamed, NonManifoldEdge100IsRefused) {
  auto mesh = readMesh(kShared / "opensubdiv" / "loop_nonman_edge100.obj");
  ASSERT_TRUE(mesh.ok()) << mesh.error().what();
  const Status s = validateMesh(*mesh);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.error().message.find("shared by 100 faces"), std::string::npos) << s.error().what();
}

TEST_F(SharedNamed, SoupIsAValidOpenMeshOf100Components) {
  auto mesh = readMesh(kShared / "soup.obj");
  ASSERT_TRUE(mesh.ok()) << mesh.error().what();
  EXPECT_TRUE(validateMesh(*mesh).ok());
  EXPECT_FALSE(validateMesh(*mesh, {.allowBoundary = false}).ok());
  EXPECT_EQ(computeMeshInfo(*mesh).components, 100u);
}

TEST_F(SharedNamed, NegativeIndicesMatchTheirPositiveReading) {
  // negative_indices.obj: each face written with relative indices; rewriting them as
  // absolute ones by hand gives the same triangles.
  std::ifstream in(kShared / "negative_indices.obj");
  std::string line, rewritten;
  long vertices = 0;
  while (std::getline(in, line)) {
    if (line.rfind("v ", 0) == 0) ++vertices;
    if (line.rfind("f ", 0) == 0) {
      std::stringstream ss(line.substr(2));
      std::string token;
      rewritten += "f";
      while (ss >> token) {
        const long index = std::stol(token.substr(0, token.find('/')));
        rewritten += " " + std::to_string(index < 0 ? vertices + index + 1 : index);
      }
      rewritten += "\n";
    } else if (line.rfind("v ", 0) == 0) {
      rewritten += line + "\n";
    }
  }
  const fs::path tmp = fs::temp_directory_path() / "loopbound_negative_rewritten.obj";
  std::ofstream(tmp) << rewritten;
  auto a = readMesh(kShared / "negative_indices.obj");
  auto b = readMesh(tmp);
  fs::remove(tmp);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->triangles, b->triangles);
  EXPECT_EQ(a->positions, b->positions);
  EXPECT_TRUE(validateMesh(*a).ok());
}

TEST_F(SharedNamed, ArmadilloReadsFast) {
  double best = 1e9;
  for (int r = 0; r < 3; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    auto mesh = readMesh(kShared / "armadillo.obj");
    best = std::min(best, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    ASSERT_TRUE(mesh.ok());
    ASSERT_EQ(mesh->numTriangles(), 29170u);
  }
  auto mesh = readMesh(kShared / "armadillo.obj");
  const auto t0 = std::chrono::steady_clock::now();
  auto topology = MeshTopology::build(*mesh);
  const double topo = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(topology.ok());
  std::printf("[ timing ] armadillo.obj read %.1f ms (best of 3), MeshTopology::build %.1f ms\n", 1e3 * best, 1e3 * topo);
  EXPECT_LT(best, 0.1);
}

}  // namespace
