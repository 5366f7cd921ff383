// Mesh input/output: OBJ forms, tags and errors; glTF (hand-built files: external buffer,
// data URI, GLB; node transforms; u8/u16/u32 and non-indexed; broken inputs); writers
// round-trip; atomic writes; sameFile.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <functional>
#include <fstream>
#include <limits>
#include <numbers>
#include <random>
#include <span>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "loopbound/core/certified.h"
#include "loopbound/mesh/io.h"
#include "loopbound/mesh/topology.h"
#include "loopbound/mesh/validate.h"

namespace fs = std::filesystem;
using namespace loopbound;
using json = nlohmann::json;

namespace {

class TempDir : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() /
           ("loopbound_mesh_io_" + std::to_string(::getpid()) + "_" + info->test_suite_name() + "_" + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::permissions(dir_, fs::perms::owner_all, fs::perm_options::add, ec);
    fs::remove_all(dir_, ec);
  }
  fs::path write(const std::string& name, const std::string& contents) const {
    const fs::path p = dir_ / name;
    std::ofstream(p, std::ios::binary) << contents;
    return p;
  }
  static std::string slurp(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), {}};
  }
  std::vector<std::string> listDir() const {
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(dir_)) names.push_back(e.path().filename().string());
    std::sort(names.begin(), names.end());
    return names;
  }
  fs::path dir_;
};

// ---------------------------------------------------------------- OBJ

using ObjTest = TempDir;

const char* kSquareVerts =
    "v 0 0 0\n"
    "v 1 0 0\n"
    "v 1 1 0\n"
    "v 0 1 0\n";

TEST_F(ObjTest, FaceFormsAllGiveTheSameTriangles) {
  const std::string body = std::string(kSquareVerts) + "vt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\n";
  const char* forms[] = {"f 1 2 3\n", "f 1/1 2/2 3/3\n", "f 1//1 2//1 3//1\n", "f 1/1/1 2/2/1 3/3/1\n",
                         "f -4 -3 -2\n", "f -4/-3 -3/-2 -2/-1\n", "f -4//-1 -3//-1 -2//-1\n",
                         "f 1// 2// 3//\n", "f 1/ 2/ 3/\n", "f 1/1/ 2/2/ 3/3/\n"};
  for (const char* form : forms) {
    auto mesh = readMesh(write("forms.obj", body + form));
    ASSERT_TRUE(mesh.ok()) << form << ": " << mesh.error().what();
    ASSERT_EQ(mesh->numTriangles(), 1u) << form;
    EXPECT_EQ(mesh->triangles[0], (Triangle{0, 1, 2})) << form;
    EXPECT_EQ(mesh->numVertices(), 4u);
  }
}

TEST_F(ObjTest, NegativeIndicesAreRelativeToTheVerticesSoFar) {
  auto mesh = readMesh(write("neg.obj", std::string(kSquareVerts) +
                                            "f -4 -3 -1\n"        // 0 1 3
                                            "v 2 0 0\nv 2 1 0\n"  // 4, 5
                                            "f -4 -2 -1\n"        // 2 4 5
                                            "f 2 -2 3\n"));       // 1 4 2
  ASSERT_TRUE(mesh.ok()) << mesh.error().what();
  ASSERT_EQ(mesh->numTriangles(), 3u);
  EXPECT_EQ(mesh->triangles[0], (Triangle{0, 1, 3}));
  EXPECT_EQ(mesh->triangles[1], (Triangle{2, 4, 5}));
  EXPECT_EQ(mesh->triangles[2], (Triangle{1, 4, 2}));
}

TEST_F(ObjTest, PolygonsAreFanTriangulatedAndCounted) {
  auto mesh = readMesh(write("poly.obj", std::string(kSquareVerts) +
                                             "v 2 0 0\nv 2 1 0\n"
                                             "# a quad, a triangle and a pentagon\n"
                                             "f 1 2 3 4\n"
                                             "f 2 5 3\n"
                                             "\n"
                                             "f 1 2 5 6 4\n"));
  ASSERT_TRUE(mesh.ok()) << mesh.error().what();
  EXPECT_EQ(mesh->polygonsTriangulated, 2u);
  const std::vector<Triangle> expected = {{0, 1, 2}, {0, 2, 3}, {1, 4, 2}, {0, 1, 4}, {0, 4, 5}, {0, 5, 3}};
  EXPECT_EQ(mesh->triangles, expected);
  EXPECT_EQ(mesh->triangleSourceLine, (std::vector<Index>{8, 8, 9, 11, 11, 11}));
  EXPECT_EQ(mesh->triangleSourceFace, (std::vector<Index>{0, 0, 1, 2, 2, 2}));
  EXPECT_EQ(mesh->describeTriangle(4), "line 11 (face 4 (input polygon 2))");
}

TEST_F(ObjTest, TriangulationAvoidsDiagonalsThatAreAlreadyEdges) {
  // Two quads sharing two consecutive sides (vertex 2 has valence 2 in the polygon mesh),
  // closed into a ring by more quads would be fine; here: quads A = (0 1 3 2) and
  // B = (0 2 3 4). Fanning both from their first corner gives both the diagonal 0-3.
  auto mesh = readMesh(write("twoquads.obj",
                             "v 0 0 0\nv 1 -1 0\nv 1 0 0.2\nv 2 0 0\nv 1 1 0\n"
                             "f 1 2 4 3\n"
                             "f 1 3 4 5\n"));
  ASSERT_TRUE(mesh.ok()) << mesh.error().what();
  EXPECT_EQ(mesh->polygonsTriangulated, 2u);
  EXPECT_TRUE(validateMesh(*mesh).ok()) << validateMesh(*mesh).error().what();
  const MeshInfo info = computeMeshInfo(*mesh);
  EXPECT_EQ(info.nonManifoldEdges, 0u);
  EXPECT_EQ(info.eulerCharacteristic, 1);  // V - E + F of the polygon mesh: 5 - 6 + 2
  // The first quad keeps the default fan (apex = first corner).
  EXPECT_EQ(mesh->triangles[0], (Triangle{0, 1, 3}));
}

TEST_F(ObjTest, IgnorableStatementsCommentsAndCrlf) {
  const std::string lf =
      "# header comment\n"
      "mtllib scene.mtl\n"
      "o thing\n"
      "g group1 group2\n"
      "s off\n"
      "usemtl stone\n"
      "v 0 0 0   # trailing comment\n"
      "v 1.5e0 0 0\n"
      "v +0 1 -0.0\n"
      "v 0 0 1 1\n"           // w = 1
      "v 0 1 1 0.5 0.5 0.5\n"  // vertex colour
      "vt 0.5\n"
      "vn 0 0 1\n"
      "vp 0.1 0.2\n"
      "\t\n"
      "l 1 2\n"
      "p 3\n"
      "s 1\n"
      "f 1 2 3\n"
      "f 1 3 4\n";
  std::string crlf;
  for (char c : lf) crlf += c == '\n' ? std::string("\r\n") : std::string(1, c);
  auto a = readMesh(write("lf.obj", lf));
  auto b = readMesh(write("crlf.obj", crlf));
  ASSERT_TRUE(a.ok()) << a.error().what();
  ASSERT_TRUE(b.ok()) << b.error().what();
  EXPECT_EQ(a->positions, b->positions);
  EXPECT_EQ(a->triangles, b->triangles);
  ASSERT_EQ(a->numVertices(), 5u);
  EXPECT_EQ(a->positions[1], Vec3d(1.5, 0, 0));
  EXPECT_EQ(a->positions[2], Vec3d(0, 1, 0));
  EXPECT_EQ(a->triangles, (std::vector<Triangle>{{0, 1, 2}, {0, 2, 3}}));
}

TEST_F(ObjTest, DecimalCoordinatesReadExactlyAsStrtod) {
  // from_chars must round like strtod (correctly rounded) for every digit string.
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> dist(-1e3, 1e3);
  std::ostringstream text;
  std::vector<double> expected;
  for (int i = 0; i < 300; ++i) {
    char buffer[64];
    std::snprintf(buffer, sizeof buffer, "%.*g", 6 + i % 12, dist(rng));
    text << "v " << buffer << " " << buffer << "e-5 " << buffer << "E+3\n";
    expected.push_back(std::strtod(buffer, nullptr));
    expected.push_back(std::strtod((std::string(buffer) + "e-5").c_str(), nullptr));
    expected.push_back(std::strtod((std::string(buffer) + "E+3").c_str(), nullptr));
  }
  text << "f 1 2 3\n";
  auto mesh = readMesh(write("digits.obj", text.str()));
  ASSERT_TRUE(mesh.ok()) << mesh.error().what();
  for (std::size_t v = 0; v < mesh->numVertices(); ++v)
    for (int k = 0; k < 3; ++k) ASSERT_EQ(mesh->positions[v][k], expected[3 * v + k]) << v;
}

TEST_F(ObjTest, OpenSubdivTags) {
  auto mesh = readMesh(write("tags.obj", std::string(kSquareVerts) +
                                             "f 1 2 3 4\n"
                                             "t crease 2/1/0 0 1 2.5\n"
                                             "t crease 4/2/0 1 2 2 3 1.0 10\n"
                                             "t crease 4/1/0 3 0 0 2 -1\n"  // negative clamps to 0
                                             "t corner 1/1/0 3 4\n"
                                             "t corner 2/2/0 0 1 0.5 0.25\n"
                                             "t interpolateboundary 1/0/0 1\n"
                                             "t creasemethod 0/0/1 chaikin\n"
                                             "t facevaryinginterpolateboundary 1/0/0 2\n"));
  ASSERT_TRUE(mesh.ok()) << mesh.error().what();
  const auto& tags = mesh->tags;
  ASSERT_EQ(tags.creases.size(), 5u);
  auto crease = [&](std::size_t i, Index a, Index b, float s) {
    EXPECT_EQ(tags.creases[i].v0, a) << i;
    EXPECT_EQ(tags.creases[i].v1, b) << i;
    EXPECT_EQ(tags.creases[i].sharpness, s) << i;
  };
  crease(0, 0, 1, 2.5f);
  crease(1, 1, 2, 1.0f);
  crease(2, 2, 3, 10.0f);
  crease(3, 3, 0, 0.0f);
  crease(4, 0, 2, 0.0f);
  ASSERT_EQ(tags.corners.size(), 3u);
  EXPECT_EQ(tags.corners[0].vertex, 3u);
  EXPECT_EQ(tags.corners[0].sharpness, 4.0f);
  EXPECT_EQ(tags.corners[1].vertex, 0u);
  EXPECT_EQ(tags.corners[1].sharpness, 0.5f);
  EXPECT_EQ(tags.corners[2].vertex, 1u);
  EXPECT_EQ(tags.corners[2].sharpness, 0.25f);
  EXPECT_EQ(tags.interpolateBoundary, 1);
  EXPECT_EQ(tags.creaseMethod, 1);
}

struct BadObj {
  const char* name;
  std::string text;
  Index line;
  const char* messagePart;
};

TEST_F(ObjTest, ErrorsNameTheLine) {
  const std::string v = kSquareVerts;  // lines 1-4
  const BadObj cases[] = {
      {"unknown statement", v + "f 1 2 3\ncurv 0 1 2\n", 6, "unknown OBJ statement 'curv'"},
      {"malformed coordinate", "v 0 0 0\nv 1 x 0\n", 2, "malformed number 'x'"},
      {"trailing junk in number", "v 0 0 0\nv 1 2 3abc\n", 2, "malformed number '3abc'"},
      {"too few coordinates", "v 0 0\n", 1, "needs 3 coordinates"},
      {"rational vertex", "v 0 0 0 2\n", 1, "w != 1"},
      {"index zero", v + "f 0 1 2\n", 5, "index 0"},
      {"relative index too far back", v + "f -5 1 2\n", 5, "points before the first vertex"},
      {"malformed index", v + "f 1 2 3x\n", 5, "malformed vertex index '3x'"},
      {"two-vertex face", v + "f 1 2\n", 5, "at least 3 vertices"},
      {"too many slashes", v + "f 1/1/1/1 2 3\n", 5, "more than two '/'"},
      {"malformed texture index", v + "vt 0 0\nf 1/x 2/1 3/1\n", 6, "malformed texture coordinate index 'x'"},
      {"relative normal out of range", v + "f 1//-1 2//-1 3//-1\n", 5, "before the first normal"},
      {"unsupported tag", v + "f 1 2 3\nt hole 1/0/0 0\n", 6, "tag 'hole' is not supported"},
      {"tag argument count", v + "f 1 2 3\nt crease 2/1/0 0 1\n", 6, "declares 3 arguments but has 2"},
      {"crease with odd ints", v + "f 1 2 3\nt crease 3/1/0 0 1 2 1\n", 6, "vertex pairs"},
      {"malformed tag counts", v + "f 1 2 3\nt crease 2-1-0 0 1 1\n", 6, "malformed tag counts"},
      {"negative tag vertex", v + "f 1 2 3\nt corner 1/1/0 -1 1\n", 6, "names vertex -1"},
      {"bad interpolateboundary", v + "f 1 2 3\nt interpolateboundary 1/0/0 7\n", 6, "0, 1 or 2"},
  };
  for (const BadObj& c : cases) {
    const fs::path p = write("bad.obj", c.text);
    auto mesh = readMesh(p);
    ASSERT_FALSE(mesh.ok()) << c.name;
    EXPECT_EQ(mesh.error().file, p.string()) << c.name;
    EXPECT_EQ(mesh.error().element, "line " + std::to_string(c.line)) << c.name << ": " << mesh.error().what();
    EXPECT_NE(mesh.error().message.find(c.messagePart), std::string::npos) << c.name << ": " << mesh.error().what();
  }
}

TEST_F(ObjTest, MissingFileAndUnknownExtension) {
  auto missing = readMesh(dir_ / "nope.obj");
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.error().what().find("nope.obj"), std::string::npos);
  auto unknown = readMesh(write("mesh.xyz", "v 0 0 0\n"));
  ASSERT_FALSE(unknown.ok());
  EXPECT_NE(unknown.error().message.find("unknown mesh format"), std::string::npos);
  auto directory = readMesh(dir_);
  EXPECT_FALSE(directory.ok());
  // Case-insensitive extension.
  auto upper = readMesh(write("UPPER.OBJ", std::string(kSquareVerts) + "f 1 2 3\n"));
  EXPECT_TRUE(upper.ok());
}

// ---------------------------------------------------------------- OFF / PLY / STL

using OpenMeshFormatTest = TempDir;  // (STL goes through OpenMesh; OFF and PLY do not)

TEST_F(OpenMeshFormatTest, OffPolygonsAreTriangulated) {
  auto mesh = readMesh(write("quad.off",
                             "OFF\n"
                             "# a quad and a triangle\n"
                             "5 2 0\n"
                             "0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 0.5 0\n"
                             "4 0 1 2 3\n"
                             "3 1 4 2\n"));
  ASSERT_TRUE(mesh.ok()) << mesh.error().what();
  EXPECT_EQ(mesh->numVertices(), 5u);
  EXPECT_EQ(mesh->triangles, (std::vector<Triangle>{{0, 1, 2}, {0, 2, 3}, {1, 4, 2}}));
  EXPECT_EQ(mesh->polygonsTriangulated, 1u);
  EXPECT_EQ(mesh->triangleSourceFace, (std::vector<Index>{0, 0, 1}));
  EXPECT_TRUE(validateMesh(*mesh).ok());
}

TEST_F(OpenMeshFormatTest, OffNonManifoldInputIsKeptRawForValidation) {
  // OpenMesh's own importer would re-add the third face on duplicated vertices; the raw
  // faces must reach validateMesh unchanged.
  auto mesh = readMesh(write("book.off",
                             "OFF\n5 3 0\n0 0 0\n1 0 0\n0 1 0\n0 -1 0\n0 0 1\n"
                             "3 0 1 2\n3 1 0 3\n3 0 1 4\n"));
  ASSERT_TRUE(mesh.ok()) << mesh.error().what();
  EXPECT_EQ(mesh->numVertices(), 5u);
  EXPECT_EQ(mesh->triangles, (std::vector<Triangle>{{0, 1, 2}, {1, 0, 3}, {0, 1, 4}}));
  const Status s = validateMesh(*mesh);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error().element, "edge (0, 1)");
}

TEST_F(OpenMeshFormatTest, AsciiStlIsWeldedByPosition) {
  auto mesh = readMesh(write("two.stl",
                             "solid two\n"
                             "facet normal 0 0 1\n outer loop\n  vertex 0 0 0\n  vertex 1 0 0\n  vertex 1 1 0\n"
                             " endloop\nendfacet\n"
                             "facet normal 0 0 1\n outer loop\n  vertex 0 0 0\n  vertex 1 1 0\n  vertex 0 1 0\n"
                             " endloop\nendfacet\n"
                             "endsolid two\n"));
  ASSERT_TRUE(mesh.ok()) << mesh.error().what();
  EXPECT_EQ(mesh->numVertices(), 4u);
  ASSERT_EQ(mesh->numTriangles(), 2u);
  const MeshInfo info = computeMeshInfo(*mesh);
  EXPECT_EQ(info.edges, 5u);
  EXPECT_EQ(info.boundaryEdges, 4u);
  EXPECT_TRUE(validateMesh(*mesh).ok());
}

TEST_F(OpenMeshFormatTest, AsciiAndBigEndianPly) {
  // Hand-written PLY in two encodings, with an extra element and extra properties to skip.
  const std::string header =
      "element vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\n"
      "element face 2\nproperty list uchar int vertex_indices\nproperty int flags\n"
      "element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n";
  auto ascii = readMesh(write("a.ply", "ply\nformat ascii 1.0\ncomment hi\n" + header +
                                           "0 0 0 255\n1 0 0 0\n1 1 0 0\n0 1 0.5 0\n3 0 1 2 7\n4 0 2 3 1 9\n0 1\n"));
  ASSERT_TRUE(ascii.ok()) << ascii.error().what();
  EXPECT_EQ(ascii->positions[3], Vec3d(0, 1, 0.5));
  std::string be = "ply\nformat binary_big_endian 1.0\n" + header;
  auto put = [&](auto value) {
    char b[sizeof(value)];
    std::memcpy(b, &value, sizeof(value));
    std::reverse(b, b + sizeof(value));  // test machine is little endian (x86/arm64)
    be.append(b, sizeof(value));
  };
  const float points[4][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0.5f}};
  for (const auto& p : points) {
    for (float c : p) put(c);
    be += '\0';
  }
  be += '\3';
  for (std::int32_t i : {0, 1, 2, 7}) put(i);
  be += '\4';
  for (std::int32_t i : {0, 2, 3, 1, 9}) put(i);
  put(std::int32_t{0});
  put(std::int32_t{1});
  auto big = readMesh(write("b.ply", be));
  ASSERT_TRUE(big.ok()) << big.error().what();
  EXPECT_EQ(big->positions, ascii->positions);
  EXPECT_EQ(big->triangles, ascii->triangles);
  EXPECT_EQ(ascii->triangles, (std::vector<Triangle>{{0, 1, 2}, {0, 2, 3}, {0, 3, 1}}));
}

TEST_F(OpenMeshFormatTest, MalformedFilesAreErrorsNotHangs) {
  struct Case {
    const char* file;
    std::string text;
    const char* part;
  };
  const Case cases[] = {
      {"trunc.off", "OFF\n3 1 0\n0 0 0\n", "more than the file contains"},
      {"badnum.off", "OFF\n3 1 0\n0 0 0\n1 0 x\n0 1 0\n3 0 1 2\n", "malformed number 'x'"},
      // (vertex colours on line 5 give the file enough numbers to pass the count check)
      {"shortface.off", "OFF\n3 1\n0 0 0\n1 0 0\n0 1 0 0.5 0.5 0.5\n3 0 1\n", "line 6: face 0 lists fewer than 3"},
      {"notoff.off", "COFFEE\n", "not an OFF file"},
      {"noend.ply", "ply\nformat ascii 1.0\nelement vertex 2\n", "no end_header"},  // hangs OpenMesh 9
      {"huge.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\n"
                   "property float y\nproperty float z\nend_header\n", "more than the file contains"},
      {"short.ply", "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
                    "property float z\nend_header\n0 0 0\n1 1\n", "vertex 1"},
      {"noxyz.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n0\n", "lacks x, y or z"},
      {"garbage.stl", "this is not an STL file at all", "no triangles"},
  };
  for (const Case& c : cases) {
    const auto t0 = std::chrono::steady_clock::now();
    auto mesh = readMesh(write(c.file, c.text));
    EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 1.0) << c.file;
    ASSERT_FALSE(mesh.ok()) << c.file;
    EXPECT_NE(mesh.error().what().find(c.part), std::string::npos) << c.file << ": " << mesh.error().what();
  }
  EXPECT_FALSE(readMesh(dir_ / "missing.stl").ok());
}

// ---------------------------------------------------------------- glTF (hand-built)

std::string base64(const std::string& bytes) {
  static const char* table = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  std::size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const unsigned n = (static_cast<unsigned char>(bytes[i]) << 16) | (static_cast<unsigned char>(bytes[i + 1]) << 8) |
                       static_cast<unsigned char>(bytes[i + 2]);
    out += {table[n >> 18], table[(n >> 12) & 63], table[(n >> 6) & 63], table[n & 63]};
  }
  if (i + 1 == bytes.size()) {
    const unsigned n = static_cast<unsigned char>(bytes[i]) << 16;
    out += {table[n >> 18], table[(n >> 12) & 63], '=', '='};
  } else if (i + 2 == bytes.size()) {
    const unsigned n = (static_cast<unsigned char>(bytes[i]) << 16) | (static_cast<unsigned char>(bytes[i + 1]) << 8);
    out += {table[n >> 18], table[(n >> 12) & 63], table[(n >> 6) & 63], '='};
  }
  return out;
}

template <class T>
void appendRaw(std::string& out, T value) {
  char b[sizeof(T)];
  std::memcpy(b, &value, sizeof(T));
  out.append(b, sizeof(T));
}

/// A glTF document under construction: one buffer, accessors appended as needed.
struct GltfBuilder {
  json doc = {{"asset", {{"version", "2.0"}}}};
  std::string bin;

  int addView(const std::string& bytes, int stride = 0) {
    while (bin.size() % 4) bin += '\0';
    json view = {{"buffer", 0}, {"byteOffset", bin.size()}, {"byteLength", bytes.size()}};
    if (stride) view["byteStride"] = stride;
    bin += bytes;
    doc["bufferViews"].push_back(view);
    return static_cast<int>(doc["bufferViews"].size() - 1);
  }
  int addAccessor(int view, int componentType, const char* type, std::size_t count) {
    doc["accessors"].push_back({{"bufferView", view}, {"componentType", componentType}, {"type", type}, {"count", count}});
    return static_cast<int>(doc["accessors"].size() - 1);
  }
  int addPositions(const std::vector<std::array<float, 3>>& points) {
    std::string bytes;
    for (const auto& p : points)
      for (float c : p) appendRaw(bytes, c);
    return addAccessor(addView(bytes), 5126, "VEC3", points.size());
  }
  /// componentType 5121 (u8), 5123 (u16) or 5125 (u32).
  int addIndices(const std::vector<std::uint32_t>& indices, int componentType) {
    std::string bytes;
    for (std::uint32_t i : indices) {
      if (componentType == 5121) appendRaw(bytes, static_cast<std::uint8_t>(i));
      if (componentType == 5123) appendRaw(bytes, static_cast<std::uint16_t>(i));
      if (componentType == 5125) appendRaw(bytes, i);
    }
    return addAccessor(addView(bytes), componentType, "SCALAR", indices.size());
  }
  /// Adds mesh {one primitive} and returns its index.
  int addMesh(int positions, int indices = -1, int mode = -1) {
    json primitive = {{"attributes", {{"POSITION", positions}}}};
    if (indices >= 0) primitive["indices"] = indices;
    if (mode >= 0) primitive["mode"] = mode;
    doc["meshes"].push_back({{"primitives", json::array({primitive})}});
    return static_cast<int>(doc["meshes"].size() - 1);
  }
  int addNode(json node) {
    doc["nodes"].push_back(std::move(node));
    return static_cast<int>(doc["nodes"].size() - 1);
  }
  void setScene(std::vector<int> roots) {
    doc["scenes"] = json::array({{{"nodes", roots}}});
    doc["scene"] = 0;
  }

  std::string gltfWithUri(const std::string& uri) const {
    json d = doc;
    d["buffers"] = json::array({{{"byteLength", bin.size()}, {"uri", uri}}});
    return d.dump();
  }
  std::string gltfEmbedded() const { return gltfWithUri("data:application/octet-stream;base64," + base64(bin)); }
  std::string glb() const {
    json d = doc;
    d["buffers"] = json::array({{{"byteLength", bin.size()}}});
    std::string text = d.dump();
    while (text.size() % 4) text += ' ';
    std::string data = bin;
    while (data.size() % 4) data += '\0';
    std::string out;
    appendRaw(out, std::uint32_t{0x46546C67});
    appendRaw(out, std::uint32_t{2});
    appendRaw(out, static_cast<std::uint32_t>(12 + 8 + text.size() + 8 + data.size()));
    appendRaw(out, static_cast<std::uint32_t>(text.size()));
    appendRaw(out, std::uint32_t{0x4E4F534A});
    out += text;
    appendRaw(out, static_cast<std::uint32_t>(data.size()));
    appendRaw(out, std::uint32_t{0x004E4942});
    out += data;
    return out;
  }
};

using GltfTest = TempDir;

// Two triangles of a unit square; vertex 0 and 3 duplicated (as at a UV seam).
const std::vector<std::array<float, 3>> kSeamPoints = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 0, 0}, {1, 1, 0}, {0, 1, 0}};

TEST_F(GltfTest, IndexTypesAndContainers) {
  for (int componentType : {5121, 5123, 5125}) {
    GltfBuilder b;
    const int pos = b.addPositions(kSeamPoints);
    const int idx = b.addIndices({0, 1, 2, 3, 4, 5}, componentType);
    b.setScene({b.addNode({{"mesh", b.addMesh(pos, idx)}})});
    const std::string tag = "type " + std::to_string(componentType);
    std::ofstream(dir_ / "buf.bin", std::ios::binary) << b.bin;
    for (const fs::path& p : {write("ext.gltf", b.gltfWithUri("buf.bin")), write("emb.gltf", b.gltfEmbedded()),
                              write("bin.glb", b.glb())}) {
      auto welded = readMesh(p);
      ASSERT_TRUE(welded.ok()) << tag << " " << p << ": " << welded.error().what();
      EXPECT_EQ(welded->numVertices(), 4u) << tag << p;  // seam closed by the weld
      EXPECT_EQ(welded->triangles, (std::vector<Triangle>{{0, 1, 2}, {0, 2, 3}})) << tag << p;
      EXPECT_EQ(welded->positions[3], Vec3d(0, 1, 0));
      auto raw = readMesh(p, ReadOptions{.weldGltfVertices = false});
      ASSERT_TRUE(raw.ok());
      EXPECT_EQ(raw->numVertices(), 6u) << tag << p;
      EXPECT_EQ(raw->triangles, (std::vector<Triangle>{{0, 1, 2}, {3, 4, 5}})) << tag << p;
    }
  }
}

TEST_F(GltfTest, InterleavedAttributesWithByteStride) {
  // POSITION and NORMAL interleaved in one view (stride 24); POSITION at byteOffset 0,
  // NORMAL at 12. A second POSITION accessor reads the view from offset 12 (the normals).
  GltfBuilder b;
  std::string bytes;
  for (const auto& p : kSeamPoints) {
    for (float c : p) appendRaw(bytes, c);
    for (float c : {0.0f, 0.0f, 1.0f}) appendRaw(bytes, c);
  }
  const int view = b.addView(bytes, 24);
  const int pos = b.addAccessor(view, 5126, "VEC3", kSeamPoints.size());
  const int nrm = b.addAccessor(view, 5126, "VEC3", kSeamPoints.size());
  b.doc["accessors"][nrm]["byteOffset"] = 12;
  const int idx = b.addIndices({0, 1, 2, 3, 4, 5}, 5121);
  b.setScene({b.addNode({{"mesh", b.addMesh(pos, idx)}}), b.addNode({{"mesh", b.addMesh(nrm)}})});
  auto mesh = readMesh(write("interleaved.glb", b.glb()), ReadOptions{.weldGltfVertices = false});
  ASSERT_TRUE(mesh.ok()) << mesh.error().what();
  ASSERT_EQ(mesh->numVertices(), 12u);
  for (std::size_t i = 0; i < 6; ++i) {
    EXPECT_EQ(mesh->positions[i], Vec3d(kSeamPoints[i][0], kSeamPoints[i][1], kSeamPoints[i][2])) << i;
    EXPECT_EQ(mesh->positions[6 + i], Vec3d(0, 0, 1)) << i;
  }
  // Stride too small for a VEC3 of floats is refused.
  b.doc["bufferViews"][view]["byteStride"] = 8;
  auto bad = readMesh(write("stride.glb", b.glb()));
  EXPECT_FALSE(bad.ok());
}

TEST_F(GltfTest, NonIndexedPrimitiveAndMinusZeroWeld) {
  GltfBuilder b;
  auto points = kSeamPoints;
  points[3] = {-0.0f, 0.0f, -0.0f};  // same point as vertex 0
  b.setScene({b.addNode({{"mesh", b.addMesh(b.addPositions(points))}})});
  auto mesh = readMesh(write("flat.glb", b.glb()));
  ASSERT_TRUE(mesh.ok()) << mesh.error().what();
  EXPECT_EQ(mesh->numVertices(), 4u);
  EXPECT_EQ(mesh->triangles, (std::vector<Triangle>{{0, 1, 2}, {0, 2, 3}}));
}

TEST_F(GltfTest, NodeTransformsThroughTheHierarchy) {
  GltfBuilder b;
  const int mesh = b.addMesh(b.addPositions({{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}));
  const double h = std::sqrt(0.5);
  // child: T(1,2,3) R(90 deg about z) S(2); parent: T(10,0,0). p -> parent * T R S p.
  const int child = b.addNode({{"mesh", mesh}, {"translation", {1, 2, 3}}, {"rotation", {0, 0, h, h}}, {"scale", {2, 2, 2}}});
  const int parent = b.addNode({{"translation", {10, 0, 0}}, {"children", {child}}});
  // A column-major matrix: x scaled by 3, then translated by (0, 0, -5); mirrors (det < 0)
  // through y -> -y, which must flip the winding.
  const int mirrored = b.addNode({{"mesh", mesh}, {"matrix", {3, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, -5, 1}}});
  b.setScene({parent, mirrored});
  auto result = readMesh(write("xf.gltf", b.gltfEmbedded()));
  ASSERT_TRUE(result.ok()) << result.error().what();
  ASSERT_EQ(result->numVertices(), 6u);
  // R z90: (x, y, z) -> (-y, x, z).
  const Vec3d expected[6] = {{11, 4, 3}, {9, 2, 3}, {11, 2, 5}, {3, 0, -5}, {0, -1, -5}, {0, 0, -4}};
  for (int i = 0; i < 6; ++i)
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(result->positions[i][k], expected[i][k], 1e-12) << i << " " << k;
  EXPECT_EQ(result->triangles[0], (Triangle{0, 1, 2}));
  EXPECT_EQ(result->triangles[1], (Triangle{3, 5, 4}));  // flipped
}

TEST_F(GltfTest, OnlyTheDefaultSceneIsRead) {
  GltfBuilder b;
  const int m = b.addMesh(b.addPositions(kSeamPoints));
  const int n0 = b.addNode({{"mesh", m}});
  const int n1 = b.addNode({{"mesh", m}, {"translation", {5, 0, 0}}});
  b.doc["scenes"] = json::array({{{"nodes", {n0}}}, {{"nodes", {n0, n1}}}});
  b.doc["scene"] = 1;
  auto both = readMesh(write("s1.glb", b.glb()));
  ASSERT_TRUE(both.ok()) << both.error().what();
  EXPECT_EQ(both->numTriangles(), 4u);
  b.doc.erase("scene");  // no default: scene 0
  auto first = readMesh(write("s0.glb", b.glb()));
  ASSERT_TRUE(first.ok()) << first.error().what();
  EXPECT_EQ(first->numTriangles(), 2u);
}

struct BadGltf {
  const char* name;
  std::function<void(GltfBuilder&)> breakIt;
  const char* elementPart;
  const char* messagePart;
};

TEST_F(GltfTest, BrokenInputsAreErrorsNamingTheElement) {
  const BadGltf cases[] = {
      {"lines primitive", [](GltfBuilder& b) { b.doc["meshes"][0]["primitives"][0]["mode"] = 1; }, "mesh 0 primitive 0",
       "not TRIANGLES"},
      {"no POSITION", [](GltfBuilder& b) { b.doc["meshes"][0]["primitives"][0]["attributes"].erase("POSITION"); },
       "mesh 0 primitive 0", "no POSITION"},
      {"accessor past its view", [](GltfBuilder& b) { b.doc["accessors"][0]["count"] = 7; }, "accessor 0",
       "past the end of buffer view"},
      {"POSITION not VEC3", [](GltfBuilder& b) { b.doc["accessors"][0]["type"] = "VEC2"; }, "accessor 0", "type"},
      {"float indices", [](GltfBuilder& b) { b.doc["accessors"][1]["componentType"] = 5126; }, "accessor 1",
       "component type"},
      {"index out of range", [](GltfBuilder& b) { b.bin[b.doc["bufferViews"][1]["byteOffset"].get<std::size_t>()] = 9; },
       "accessor 1", "out of range"},
      {"index count not a multiple of 3", [](GltfBuilder& b) { b.doc["accessors"][1]["count"] = 5; },
       "mesh 0 primitive 0", "multiple of 3"},
      {"missing mesh", [](GltfBuilder& b) { b.doc["nodes"][0]["mesh"] = 4; }, "", "mesh"},
  };
  for (const BadGltf& c : cases) {
    GltfBuilder b;
    const int pos = b.addPositions(kSeamPoints);
    const int idx = b.addIndices({0, 1, 2, 3, 4, 5}, 5123);
    b.setScene({b.addNode({{"mesh", b.addMesh(pos, idx)}})});
    c.breakIt(b);
    const fs::path p = write("bad.glb", b.glb());
    auto mesh = readMesh(p);
    ASSERT_FALSE(mesh.ok()) << c.name;
    EXPECT_EQ(mesh.error().file, p.string()) << c.name;
    EXPECT_NE(mesh.error().element.find(c.elementPart), std::string::npos) << c.name << ": " << mesh.error().what();
    EXPECT_NE(mesh.error().what().find(c.messagePart), std::string::npos) << c.name << ": " << mesh.error().what();
  }
}

TEST_F(GltfTest, RequiredExtensionsAreRefused) {
  GltfBuilder b;
  b.setScene({b.addNode({{"mesh", b.addMesh(b.addPositions(kSeamPoints))}})});
  b.doc["extensionsUsed"] = {"KHR_draco_mesh_compression"};
  b.doc["extensionsRequired"] = {"KHR_draco_mesh_compression"};
  auto mesh = readMesh(write("draco.GLB", b.glb()));  // also: extension case does not matter
  ASSERT_FALSE(mesh.ok());
  EXPECT_NE(mesh.error().message.find("KHR_draco_mesh_compression"), std::string::npos) << mesh.error().what();
  b.doc["extensionsUsed"] = {"KHR_materials_unlit"};  // appearance only: geometry is fine
  b.doc["extensionsRequired"] = {"KHR_materials_unlit"};
  auto unlit = readMesh(write("unlit.glb", b.glb()));
  EXPECT_TRUE(unlit.ok()) << unlit.error().what();
}

TEST_F(GltfTest, MissingExternalBufferIsAnError) {
  GltfBuilder b;
  b.setScene({b.addNode({{"mesh", b.addMesh(b.addPositions(kSeamPoints))}})});
  auto mesh = readMesh(write("nobuf.gltf", b.gltfWithUri("does_not_exist.bin")));
  ASSERT_FALSE(mesh.ok());
  EXPECT_NE(mesh.error().what().find("nobuf.gltf"), std::string::npos);
  auto garbage = readMesh(write("garbage.glb", "this is not a glb file"));
  EXPECT_FALSE(garbage.ok());
}

// ---------------------------------------------------------------- writers

TriangleMesh randomTorusLikeMesh(unsigned seed) {
  // A closed 8x6 grid on a torus with random (not representable in float) coordinates.
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> jitter(-1e-3, 1e-3);
  TriangleMesh mesh;
  const int nu = 8, nv = 6;
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      const double u = 2 * std::numbers::pi * i / nu, v = 2 * std::numbers::pi * j / nv;
      mesh.positions.emplace_back((2 + std::cos(v)) * std::cos(u) + jitter(rng),
                                  (2 + std::cos(v)) * std::sin(u) + jitter(rng), std::sin(v) + jitter(rng));
      mesh.normals.push_back(glm::normalize(Vec3d(std::cos(v) * std::cos(u), std::cos(v) * std::sin(u), std::sin(v))));
    }
  auto id = [&](int i, int j) { return static_cast<Index>(((i + nu) % nu) * nv + (j + nv) % nv); };
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      mesh.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      mesh.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  return mesh;
}

/// Extreme doubles that only the double-precision writers (OBJ, PLY) can carry.
TriangleMesh withExtremeCoordinates(TriangleMesh mesh) {
  mesh.positions[5] = Vec3d(std::numeric_limits<double>::denorm_min(), -0.0, 1e300);
  mesh.positions[6] = Vec3d(std::numeric_limits<double>::max(), 1.0 / 3.0, -std::numeric_limits<double>::min());
  return mesh;
}

using WriterTest = TempDir;

TEST_F(WriterTest, ObjRoundTripsExactlyWithTagsAndNormals) {
  TriangleMesh mesh = withExtremeCoordinates(randomTorusLikeMesh(1));
  mesh.tags.creases.push_back({0, 1, 2.75f});
  mesh.tags.corners.push_back({3, 10.0f});
  mesh.tags.interpolateBoundary = 2;
  mesh.tags.creaseMethod = 1;
  const fs::path p = dir_ / "out.obj";
  ASSERT_TRUE(writeMesh(p, mesh, {.writeNormals = true}).ok());
  auto back = readMesh(p);
  ASSERT_TRUE(back.ok()) << back.error().what();
  EXPECT_EQ(back->positions, mesh.positions);  // bitwise: shortest round-trip digits
  EXPECT_EQ(back->triangles, mesh.triangles);
  ASSERT_EQ(back->tags.creases.size(), 1u);
  EXPECT_EQ(back->tags.creases[0].sharpness, 2.75f);
  EXPECT_EQ(back->tags.corners[0].vertex, 3u);
  EXPECT_EQ(back->tags.interpolateBoundary, 2);
  EXPECT_EQ(back->tags.creaseMethod, 1);
  // One vn per vertex, faces in v//vn form.
  const std::string text = slurp(p);
  std::size_t vn = 0, pos = 0;
  while ((pos = text.find("\nvn ", pos)) != std::string::npos) ++vn, ++pos;
  EXPECT_EQ(vn, mesh.numVertices());
  EXPECT_NE(text.find("\nf 1//1 "), std::string::npos);
}

TEST_F(WriterTest, SplitNormalsArePerCornerInObjAndSplitVerticesInPlyAndGltf) {
  // Two triangles folded along their shared edge (1, 2), each side with its own normal there
  // (mesh.normalIndices): OBJ names each corner's normal, PLY and glTF, which have one normal
  // per vertex, get a vertex per (vertex, normal) at the same position, bit for bit.
  TriangleMesh mesh;
  mesh.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 1}};
  mesh.triangles = {{0, 1, 2}, {2, 1, 3}};
  mesh.normals = {{0, 0, 1}, {0, 0, 1}, {0, 0, 1}, {0.57735, -0.57735, 0.57735}, {0.57735, -0.57735, 0.57735},
                  {0.57735, -0.57735, 0.57735}};
  mesh.normalIndices = {{0, 1, 2}, {5, 4, 3}};
  const TriangleMesh split = splitVerticesAtNormals(mesh);
  ASSERT_EQ(split.positions.size(), 6u);  // vertices 1 and 2 once more each
  EXPECT_TRUE(split.normalIndices.empty());
  ASSERT_EQ(split.normals.size(), split.positions.size());
  for (std::size_t t = 0; t < 2; ++t)
    for (std::size_t k = 0; k < 3; ++k) {
      EXPECT_EQ(split.positions[split.triangles[t][k]], mesh.positions[mesh.triangles[t][k]]);
      EXPECT_EQ(split.normals[split.triangles[t][k]], mesh.normals[mesh.normalIndices[t][k]]);
    }
  EXPECT_EQ(split.triangles[0], mesh.triangles[0]);  // the first side keeps the vertices
  const fs::path obj = dir_ / "out.obj";
  ASSERT_TRUE(writeMesh(obj, mesh, {.writeNormals = true}).ok());
  const std::string text = slurp(obj);
  EXPECT_NE(text.find("\nf 1//1 2//2 3//3\n"), std::string::npos);
  EXPECT_NE(text.find("\nf 3//6 2//5 4//4\n"), std::string::npos);
  const fs::path ply = dir_ / "out.ply";
  ASSERT_TRUE(writeMesh(ply, mesh, {.writeNormals = true}).ok());
  const fs::path glb = dir_ / "out.glb";
  ASSERT_TRUE(writeMesh(glb, mesh, {.writeNormals = true}).ok());
  for (const fs::path& p : {ply, glb}) {
    Expected<TriangleMesh> back = readMesh(p, {.weldGltfVertices = false});
    ASSERT_TRUE(back.ok()) << back.error().what();
    EXPECT_EQ(back->positions.size(), 6u) << p;
    EXPECT_EQ(back->triangles, split.triangles) << p;
  }
  // Bad indices are refused naming the face, and nothing is written.
  mesh.normalIndices[1][2] = 6;
  const fs::path bad = dir_ / "bad.obj";
  const Status status = writeMesh(bad, mesh, {.writeNormals = true});
  ASSERT_FALSE(status.ok());
  EXPECT_NE(std::string(status.error().what()).find("face 1"), std::string::npos) << status.error().what();
  EXPECT_FALSE(fs::exists(bad));
}

TEST_F(WriterTest, PlyRoundTripsExactly) {
  const TriangleMesh mesh = withExtremeCoordinates(randomTorusLikeMesh(2));
  for (bool normals : {false, true}) {
    const fs::path p = dir_ / "out.ply";
    ASSERT_TRUE(writeMesh(p, mesh, {.writeNormals = normals}).ok());
    const std::string bytes = slurp(p);
    EXPECT_EQ(bytes.substr(0, 36), "ply\nformat binary_little_endian 1.0\n");
    // The payload after the header holds the exact doubles (read here independently).
    const std::size_t body = bytes.find("end_header\n") + 11;
    const std::size_t stride = normals ? 6 : 3;
    ASSERT_EQ(bytes.size(), body + mesh.numVertices() * stride * 8 + mesh.numTriangles() * 13);
    for (std::size_t v = 0; v < mesh.numVertices(); ++v)
      for (int k = 0; k < 3; ++k) {
        double value = 0;
        std::memcpy(&value, bytes.data() + body + (v * stride + k) * 8, 8);
        ASSERT_EQ(value, mesh.positions[v][k]);
      }
    auto back = readMesh(p);
    ASSERT_TRUE(back.ok()) << back.error().what();
    EXPECT_EQ(back->positions, mesh.positions) << normals;
    EXPECT_EQ(back->triangles, mesh.triangles) << normals;
  }
}

TEST_F(WriterTest, GltfAndGlbRoundTripAtFloatPrecision) {
  const TriangleMesh mesh = randomTorusLikeMesh(3);
  for (const char* name : {"out.gltf", "out.glb"}) {
    const fs::path p = dir_ / name;
    ASSERT_TRUE(writeMesh(p, mesh, {.writeNormals = true}).ok()) << name;
    auto back = readMesh(p, ReadOptions{.weldGltfVertices = false});
    ASSERT_TRUE(back.ok()) << name << ": " << back.error().what();
    ASSERT_EQ(back->numVertices(), mesh.numVertices());
    for (std::size_t v = 0; v < mesh.numVertices(); ++v)
      for (int k = 0; k < 3; ++k)
        ASSERT_EQ(back->positions[v][k], static_cast<double>(static_cast<float>(mesh.positions[v][k]))) << name << v;
    EXPECT_EQ(back->triangles, mesh.triangles) << name;
  }
  // The JSON, read independently: POSITION min/max are the componentwise extremes of the
  // float positions; NORMAL present; buffer embedded as a data URI.
  const json doc = json::parse(slurp(dir_ / "out.gltf"));
  const auto& primitive = doc["meshes"][0]["primitives"][0];
  ASSERT_TRUE(primitive["attributes"].contains("NORMAL"));
  const auto& position = doc["accessors"][primitive["attributes"]["POSITION"].get<int>()];
  EXPECT_EQ(position["count"], mesh.numVertices());
  for (int k = 0; k < 3; ++k) {
    float lo = std::numeric_limits<float>::infinity(), hi = -lo;
    for (const Vec3d& p : mesh.positions) {
      lo = std::min(lo, static_cast<float>(p[k]));
      hi = std::max(hi, static_cast<float>(p[k]));
    }
    EXPECT_EQ(position["min"][k].get<double>(), static_cast<double>(lo)) << k;
    EXPECT_EQ(position["max"][k].get<double>(), static_cast<double>(hi)) << k;
  }
  EXPECT_EQ(doc["buffers"][0]["uri"].get<std::string>().rfind("data:application/octet-stream;base64,", 0), 0u);
}

// What float32 storage does to positions (the refiner's RefineOptions::outputRounding for
// glTF output): float32RoundingBound bounds float32Displacement, which is what the glTF
// writer really does; coordinates beyond float32 are refused by name.
TEST_F(WriterTest, Float32RoundingIsBoundedMeasuredAndRefusedBeyondRange) {
  EXPECT_TRUE(storesFloat32Positions("a/b.GLB"));
  EXPECT_TRUE(storesFloat32Positions("x.gltf"));
  EXPECT_FALSE(storesFloat32Positions("x.obj"));
  EXPECT_FALSE(storesFloat32Positions("x.ply"));
  // |v| <= 1.5 in [1, 2): floats 2^-23 apart, so at most 2^-24 per coordinate.
  const double unit = float32RoundingBound(Vec3d(1.5, 1.5, 1.5));
  EXPECT_GE(unit, std::sqrt(3.0) * 0x1p-24);
  EXPECT_LE(unit, std::sqrt(3.0) * 0x1p-24 * (1 + 1e-11));
  // Half-way between two floats is the worst case and is reached (ties to even: 1).
  const Vec3d tie(1.0 + 0x1p-24, 0.0, 0.0);
  EXPECT_GE(float32Displacement(std::span(&tie, 1)), 0x1p-24);
  EXPECT_LE(float32Displacement(std::span(&tie, 1)), float32RoundingBound(glm::abs(tie)));
  EXPECT_EQ(float32RoundingBound(Vec3d(1e39, 0, 0)), kInfinity);
  EXPECT_EQ(float32RoundingBound(Vec3d(std::nan(""), 0, 0)), kInfinity);

  TriangleMesh mesh = randomTorusLikeMesh(5);
  for (Vec3d& p : mesh.positions) p = p * 1000.0 + Vec3d(12345.678, -9876.5, 0.25);
  Vec3d maxAbs(0.0);
  for (const Vec3d& p : mesh.positions) maxAbs = glm::max(maxAbs, glm::abs(p));
  const double bound = float32RoundingBound(maxAbs), moved = float32Displacement(mesh.positions);
  EXPECT_LE(moved, bound);
  EXPECT_GT(moved, 0.2 * bound);  // the bound is of the right size, not just an upper bound
  const fs::path p = dir_ / "far.glb";
  ASSERT_TRUE(writeMesh(p, mesh).ok());
  auto back = readMesh(p, ReadOptions{.weldGltfVertices = false});
  ASSERT_TRUE(back.ok()) << back.error().what();
  ASSERT_EQ(back->numVertices(), mesh.numVertices());
  double worst = 0.0;
  for (std::size_t v = 0; v < mesh.numVertices(); ++v) worst = std::max(worst, glm::length(back->positions[v] - mesh.positions[v]));
  EXPECT_LE(worst, moved);
  EXPECT_GE(worst, moved * (1 - 1e-12));

  const TriangleMesh extreme = withExtremeCoordinates(mesh);
  const Status refused = writeMesh(dir_ / "extreme.glb", extreme);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(std::string(refused.error().what()).find("vertex 6"), std::string::npos) << refused.error().what();
  EXPECT_NE(std::string(refused.error().what()).find("float32"), std::string::npos) << refused.error().what();
  EXPECT_FALSE(fs::exists(dir_ / "extreme.glb"));
  EXPECT_EQ(float32Displacement(extreme.positions), kInfinity);
}

TEST_F(WriterTest, FailuresLeaveNoPartialFileAndKeepTheDestination) {
  const TriangleMesh mesh = randomTorusLikeMesh(4);
  // Normals requested but absent: refused before anything is written.
  TriangleMesh noNormals = mesh;
  noNormals.normals.clear();
  const fs::path existing = write("keep.obj", "original contents\n");
  EXPECT_FALSE(writeMesh(existing, noNormals, {.writeNormals = true}).ok());
  EXPECT_EQ(slurp(existing), "original contents\n");
  // The destination is a directory: rename fails after the temporary was written.
  fs::create_directory(dir_ / "adir.obj");
  EXPECT_FALSE(writeMesh(dir_ / "adir.obj", mesh).ok());
  EXPECT_TRUE(fs::is_directory(dir_ / "adir.obj"));
  EXPECT_TRUE(fs::is_empty(dir_ / "adir.obj"));
  // Missing directory.
  EXPECT_FALSE(writeMesh(dir_ / "no" / "such" / "dir.ply", mesh).ok());
  // Out-of-range index: refused, no output.
  TriangleMesh broken = mesh;
  broken.triangles[0][1] = 999;
  EXPECT_FALSE(writeMesh(dir_ / "broken.glb", broken).ok());
  // Unknown extension.
  EXPECT_FALSE(writeMesh(dir_ / "x.stl", mesh).ok());
  EXPECT_EQ(listDir(), (std::vector<std::string>{"adir.obj", "keep.obj"}));  // no temporaries left
}

TEST_F(WriterTest, ReadOnlyDirectoryIsRefusedCleanly) {
  // /proc refuses file creation even for root; a 0555 directory does for other users.
  const TriangleMesh mesh = randomTorusLikeMesh(5);
  EXPECT_FALSE(writeMesh("/proc/loopbound_cannot_write_here.obj", mesh).ok());
  if (::geteuid() == 0) GTEST_SKIP() << "running as root: directory permissions are not enforced";
  const fs::path ro = dir_ / "ro";
  fs::create_directory(ro);
  const fs::path target = ro / "mesh.obj";
  std::ofstream(target) << "old\n";
  fs::permissions(ro, fs::perms::owner_read | fs::perms::owner_exec);
  EXPECT_FALSE(writeMesh(target, mesh).ok());
  fs::permissions(ro, fs::perms::owner_all);
  EXPECT_EQ(slurp(target), "old\n");
  EXPECT_EQ(std::distance(fs::directory_iterator(ro), fs::directory_iterator()), 1);
}

TEST_F(WriterTest, OverwritesAnExistingFileAtomically) {
  const TriangleMesh mesh = randomTorusLikeMesh(6);
  const fs::path p = write("mesh.obj", "old\n");
  ASSERT_TRUE(writeMesh(p, mesh).ok());
  auto back = readMesh(p);
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->positions, mesh.positions);
  EXPECT_EQ(listDir(), (std::vector<std::string>{"mesh.obj"}));
}

TEST_F(WriterTest, CorruptedFilesNeverCrashOrHang) {
  // Every format, written by the writers, then damaged (random byte flips, truncation,
  // digit/newline substitutions, fixed seed). Reading must return a value or an error;
  // whatever reads is then validated, summarised and, if valid, given a topology.
  TriangleMesh mesh = randomTorusLikeMesh(8);
  mesh.tags.creases.push_back({0, 1, 1.5f});
  std::mt19937 rng(2024);
  int readable = 0, refused = 0;
  for (const char* name : {"c.obj", "c.ply", "c.gltf", "c.glb", "c.off", "c.stl"}) {
    const fs::path original = dir_ / (std::string("orig_") + name);
    std::string bytes;
    if (std::string(name) == "c.off") {
      std::ostringstream off;
      off << "OFF\n" << mesh.numVertices() << " " << mesh.numTriangles() << " 0\n";
      for (const Vec3d& p : mesh.positions) off << p.x << " " << p.y << " " << p.z << "\n";
      for (const Triangle& t : mesh.triangles) off << "3 " << t[0] << " " << t[1] << " " << t[2] << "\n";
      bytes = off.str();
    } else if (std::string(name) == "c.stl") {
      std::ostringstream stl;
      stl << "solid c\n";
      for (const Triangle& t : mesh.triangles) {
        stl << "facet normal 0 0 1\nouter loop\n";
        for (Index v : t) stl << "vertex " << mesh.positions[v].x << " " << mesh.positions[v].y << " " << mesh.positions[v].z << "\n";
        stl << "endloop\nendfacet\n";
      }
      stl << "endsolid c\n";
      bytes = stl.str();
    } else {
      ASSERT_TRUE(writeMesh(original, mesh).ok()) << name;
      bytes = slurp(original);
    }
    for (int trial = 0; trial < 60; ++trial) {
      std::string damaged = bytes;
      const int kind = trial % 3;
      if (kind == 0) {
        for (int k = 0; k < 1 + trial % 7; ++k) damaged[rng() % damaged.size()] = static_cast<char>(rng());
      } else if (kind == 1) {
        damaged.resize(rng() % damaged.size());
      } else {
        const char swaps[] = {'9', '-', '\n', ' ', '/', 'e', '0', '#'};
        for (int k = 0; k < 3; ++k) damaged[rng() % damaged.size()] = swaps[rng() % 8];
      }
      const fs::path p = write(name, damaged);
      const auto t0 = std::chrono::steady_clock::now();
      auto result = readMesh(p);
      ASSERT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 2.0) << name << trial;
      if (!result.ok()) {
        ++refused;
        EXPECT_FALSE(result.error().what().empty());
        continue;
      }
      ++readable;
      (void)computeMeshInfo(*result);
      if (validateMesh(*result).ok()) {
        (void)validateMesh(*result, {.allowBoundary = false, .allowTags = false});
        EXPECT_TRUE(MeshTopology::build(*result).ok()) << name << " trial " << trial;
      }
    }
  }
  EXPECT_GT(readable, 0);
  EXPECT_GT(refused, 0);
}

TEST_F(WriterTest, SameFile) {
  const fs::path a = write("a.obj", "x"), b = write("b.obj", "x");
  EXPECT_TRUE(sameFile(a, a));
  EXPECT_TRUE(sameFile(a, dir_ / "." / "a.obj"));
  fs::create_hard_link(a, dir_ / "hard.obj");
  EXPECT_TRUE(sameFile(a, dir_ / "hard.obj"));
  fs::create_symlink(a, dir_ / "sym.obj");
  EXPECT_TRUE(sameFile(dir_ / "sym.obj", a));
  EXPECT_FALSE(sameFile(a, b));
  EXPECT_FALSE(sameFile(a, dir_ / "missing.obj"));
}

}  // namespace
