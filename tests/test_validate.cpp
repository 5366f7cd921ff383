// validateMesh: every failure kind names the right element (and the OBJ line when read
// from a file); valid meshes of each family pass. computeMeshInfo on hand-counted meshes.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>

#include "loopbound/mesh/io.h"
#include "loopbound/mesh/validate.h"

namespace fs = std::filesystem;
using namespace loopbound;

namespace {

TriangleMesh tetrahedron() {
  TriangleMesh m;
  m.sourceName = "tet";
  m.positions = {{1, 1, 1}, {1, -1, -1}, {-1, 1, -1}, {-1, -1, 1}};
  m.triangles = {{0, 1, 2}, {0, 2, 3}, {0, 3, 1}, {1, 3, 2}};  // outward (checked below)
  return m;
}

TriangleMesh octahedron() {
  TriangleMesh m;
  m.positions = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  m.triangles = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4}, {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  return m;
}

/// n x n grid of quads split into triangles: an open disk.
TriangleMesh grid(int n) {
  TriangleMesh m;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) m.positions.emplace_back(i, j, 0.1 * ((i * 7 + j * 3) % 5));
  auto id = [n](int i, int j) { return static_cast<Index>(j * (n + 1) + i); };
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      m.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  return m;
}

void expectError(const Status& status, const std::string& element, const std::string& messagePart,
                 const std::string& file = "tet") {
  ASSERT_FALSE(status.ok()) << "expected an error about " << element;
  EXPECT_EQ(status.error().file, file);
  EXPECT_EQ(status.error().element, element) << status.error().what();
  EXPECT_NE(status.error().message.find(messagePart), std::string::npos) << status.error().what();
}

TEST(Validate, ValidFamiliesPass) {
  EXPECT_TRUE(validateMesh(tetrahedron()).ok());
  EXPECT_TRUE(validateMesh(octahedron()).ok());
  EXPECT_TRUE(validateMesh(grid(5)).ok());
  // A thin sliver above float precision (height 1e-6 of its length) is not degenerate.
  TriangleMesh sliver;
  sliver.positions = {{0, 0, 0}, {1, 0, 0}, {0.5, 1e-6, 0}};
  sliver.triangles = {{0, 1, 2}};
  EXPECT_TRUE(validateMesh(sliver).ok());
  // Scale does not matter.
  for (Vec3d& p : sliver.positions) p *= 1e-30;
  EXPECT_TRUE(validateMesh(sliver).ok());
  // Unreferenced vertices are allowed.
  TriangleMesh extra = tetrahedron();
  extra.positions.emplace_back(5, 5, 5);
  EXPECT_TRUE(validateMesh(extra).ok());
}

TEST(Validate, EmptyMesh) {
  TriangleMesh m;
  m.sourceName = "tet";
  expectError(validateMesh(m), "", "empty");
  m.positions = {{0, 0, 0}};
  expectError(validateMesh(m), "", "empty");
}

TEST(Validate, NonFiniteCoordinates) {
  TriangleMesh m = tetrahedron();
  for (int i = 0; i < 4; ++i) m.positions.emplace_back(0, 0, 0);
  m.positions.emplace_back(0, std::numeric_limits<double>::quiet_NaN(), 0);  // vertex 8, unreferenced
  expectError(validateMesh(m), "vertex 8", "coordinate is NaN");
  m.positions[8] = Vec3d(0, 0, 0);
  m.positions[7].x = -std::numeric_limits<double>::infinity();
  expectError(validateMesh(m), "vertex 7", "coordinate is infinite");
  // Finite but beyond 2^500, where the bounds' squares overflow (kMaxCoordinateMagnitude).
  m.positions[7].x = 0x1p500;
  EXPECT_TRUE(validateMesh(m).ok());
  m.positions[7].x = -0x1.0000000000001p500;
  expectError(validateMesh(m), "vertex 7", "beyond +-2^500");
}

TEST(Validate, IndexProblemsNameTheFace) {
  TriangleMesh m = tetrahedron();
  m.triangles[2] = {0, 3, 9};
  expectError(validateMesh(m), "face 2", "vertex index 9 out of range (mesh has 4 vertices)");
  m = tetrahedron();
  m.triangles[3] = {1, 3, 1};
  expectError(validateMesh(m), "face 3", "vertex 1 repeated");
  m = tetrahedron();
  m.positions[3] = (m.positions[0] + m.positions[2]) * 0.5;  // face 1 = (0, 2, 3) collinear
  expectError(validateMesh(m), "face 1", "zero area");
  m = tetrahedron();
  // Collinear up to float noise: height 2e-8 over a length-2 edge (2 area / L^2 = 1e-8).
  m.positions[3] = (m.positions[0] + m.positions[2]) * 0.5 + Vec3d(0, 2e-8, 0);
  expectError(validateMesh(m), "face 1", "zero area");
  m = tetrahedron();  // a needle: two corners 1e-8 apart
  m.positions[3] = m.positions[2] + Vec3d(1e-8, 0, 0);
  expectError(validateMesh(m), "face 1", "zero area");
  m = tetrahedron();
  m.positions[3] = m.positions[1];  // faces 2 (0, 3, 1) and 3 (1, 3, 2) get coincident points
  expectError(validateMesh(m), "face 2", "zero area");  // the first one in face order
  // Scale-invariant: the same shapes at 2^-500 (squared lengths underflow there) and 2^499
  // (near the largest accepted magnitude, kMaxCoordinateMagnitude) are judged as at size 1.
  for (double scale : {0x1p-500, 0x1p499}) {
    m = tetrahedron();
    for (Vec3d& p : m.positions) p *= scale;
    EXPECT_TRUE(validateMesh(m).ok()) << scale;
    m.positions[3] = (m.positions[0] + m.positions[2]) * 0.5 + Vec3d(0, 2e-8 * scale, 0);
    expectError(validateMesh(m), "face 1", "zero area");
  }
}

TEST(Validate, NonManifoldEdge) {
  TriangleMesh m = tetrahedron();
  m.positions.emplace_back(3, 0, 0);
  m.triangles.push_back({0, 1, 4});  // third face on edge (0, 1)
  expectError(validateMesh(m), "edge (0, 1)", "non-manifold edge shared by 3 faces (face 0, face 2, face 4)");
}

TEST(Validate, InconsistentOrientation) {
  TriangleMesh m = tetrahedron();
  std::swap(m.triangles[3][1], m.triangles[3][2]);  // (1, 2, 3): flipped
  const Status status = validateMesh(m);
  ASSERT_FALSE(status.ok());
  EXPECT_NE(status.error().message.find("inconsistent orientation"), std::string::npos) << status.error().what();
  // The first reported edge is (1, 2) (edges are examined in (min, max) order), used by
  // face 0 (0, 1, 2) and flipped face 3 (1, 2, 3) in the same direction 1 -> 2.
  EXPECT_EQ(status.error().element, "edge (1, 2)");
  EXPECT_NE(status.error().message.find("face 0 and face 3"), std::string::npos) << status.error().what();
}

TEST(Validate, NonManifoldVertices) {
  // Bow tie: two triangles sharing only vertex 0.
  TriangleMesh bowtie;
  bowtie.sourceName = "tet";
  bowtie.positions = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {-1, 0, 0}, {-1, -1, 0}};
  bowtie.triangles = {{0, 1, 2}, {0, 3, 4}};
  expectError(validateMesh(bowtie), "vertex 0", "2 separate fans");
  // Two closed tetrahedra sharing a vertex (both fans are closed cycles).
  TriangleMesh twin = tetrahedron();
  for (int i = 1; i < 4; ++i) twin.positions.push_back(-twin.positions[i] + Vec3d(2, 2, 2));
  for (Triangle t : tetrahedron().triangles) {
    for (Index& v : t) v = v == 0 ? 0 : v + 3;
    std::swap(t[1], t[2]);  // point reflection flips orientation back outward
    twin.triangles.push_back(t);
  }
  expectError(validateMesh(twin), "vertex 0", "2 separate fans");
}

TEST(Validate, BoundaryAndTagOptions) {
  TriangleMesh open = grid(2);
  open.sourceName = "tet";
  EXPECT_TRUE(validateMesh(open).ok());
  const Status refused = validateMesh(open, {.allowBoundary = false});
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.error().element, "edge (0, 1)");
  EXPECT_NE(refused.error().message.find("boundary"), std::string::npos);

  TriangleMesh tagged = tetrahedron();
  tagged.tags.creases.push_back({0, 1, 2.0f});
  EXPECT_TRUE(validateMesh(tagged).ok());
  expectError(validateMesh(tagged, {.allowTags = false}), "tags", "not supported");
}

TEST(Validate, TagsNamingMissingElements) {
  TriangleMesh m = grid(1);  // square 0 1 / 2 3 split along 0-3
  m.sourceName = "tet";
  m.tags.creases.push_back({0, 3, 1.0f});
  EXPECT_TRUE(validateMesh(m).ok());
  m.tags.creases.push_back({1, 2, 1.0f});  // the other diagonal: not an edge
  expectError(validateMesh(m), "crease tag 1 on edge (1, 2)", "no such edge");
  m.tags.creases.pop_back();
  m.tags.creases.push_back({0, 7, 1.0f});
  expectError(validateMesh(m), "crease tag 1 on edge (0, 7)", "no such edge");
  m.tags.creases.pop_back();
  m.tags.corners.push_back({4, 1.0f});
  expectError(validateMesh(m), "corner tag 0 on vertex 4", "no such vertex");
  m.tags.corners.back().vertex = 2;
  m.tags.corners.back().sharpness = std::numeric_limits<float>::quiet_NaN();
  expectError(validateMesh(m), "corner tag 0 on vertex 2", "not finite");
}

class ValidateObj : public ::testing::Test {
 protected:
  fs::path write(const std::string& text) {
    path_ = fs::temp_directory_path() / ("loopbound_validate_" + std::to_string(::getpid()) + ".obj");
    std::ofstream(path_) << text;
    return path_;
  }
  void TearDown() override { fs::remove(path_); }
  fs::path path_;
};

TEST_F(ValidateObj, MessagesNameTheObjLine) {
  const std::string verts = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 2 0\n";  // lines 1-5
  {
    auto mesh = readMesh(write(verts + "f 1 2 3 4\n# comment\nf 1 2 9\n"));
    ASSERT_TRUE(mesh.ok()) << mesh.error().what();
    const Status s = validateMesh(*mesh);
    expectError(s, "line 8 (face 2 (input polygon 1))", "vertex index 8 out of range", path_.string());
  }
  {
    auto mesh = readMesh(write(verts + "f 1 2 3\nf 1 1 4\n"));
    ASSERT_TRUE(mesh.ok());
    expectError(validateMesh(*mesh), "line 7 (face 1)", "repeated", path_.string());
  }
  {
    auto mesh = readMesh(write(verts + "f 1 2 3 4\nf 1 3 5\n"));  // (0,0)-(1,1)-(2,2) collinear
    ASSERT_TRUE(mesh.ok());
    expectError(validateMesh(*mesh), "line 7 (face 2 (input polygon 1))", "zero area", path_.string());
  }
  {
    auto mesh = readMesh(write(verts));
    ASSERT_TRUE(mesh.ok());
    expectError(validateMesh(*mesh), "", "empty", path_.string());
  }
}

// ---------------------------------------------------------------- computeMeshInfo

TEST(MeshInfo, ClosedMeshes) {
  const MeshInfo tet = computeMeshInfo(tetrahedron());
  EXPECT_EQ(tet.vertices, 4u);
  EXPECT_EQ(tet.triangles, 4u);
  EXPECT_EQ(tet.edges, 6u);
  EXPECT_EQ(tet.boundaryEdges, 0u);
  EXPECT_EQ(tet.boundaryVertices, 0u);
  EXPECT_EQ(tet.components, 1u);
  EXPECT_EQ(tet.eulerCharacteristic, 2);
  EXPECT_EQ(tet.valenceHistogram, (std::map<int, std::size_t>{{3, 4}}));
  EXPECT_EQ(tet.boundsMin, Vec3d(-1, -1, -1));
  EXPECT_EQ(tet.boundsMax, Vec3d(1, 1, 1));
  EXPECT_DOUBLE_EQ(tet.boundsDiagonal, std::sqrt(12.0));

  const MeshInfo oct = computeMeshInfo(octahedron());
  EXPECT_EQ(oct.edges, 12u);
  EXPECT_EQ(oct.eulerCharacteristic, 2);
  EXPECT_EQ(oct.valenceHistogram, (std::map<int, std::size_t>{{4, 6}}));
}

TEST(MeshInfo, OpenDisjointAndUnreferenced) {
  // grid(3): 16 vertices, 18 triangles, 3*4*2 + 9 diagonals = 33 edges, 12 on the boundary.
  const MeshInfo g = computeMeshInfo(grid(3));
  EXPECT_EQ(g.edges, 33u);
  EXPECT_EQ(g.boundaryEdges, 12u);
  EXPECT_EQ(g.boundaryVertices, 12u);
  EXPECT_EQ(g.eulerCharacteristic, 1);
  // Corners: (0,0) and (3,3) have valence 3, (3,0) and (0,3) valence 2; other boundary
  // vertices 4; interior 6.
  EXPECT_EQ(g.valenceHistogram, (std::map<int, std::size_t>{{2, 2}, {3, 2}, {4, 8}, {6, 4}}));

  TriangleMesh two = tetrahedron();
  for (const Vec3d& p : tetrahedron().positions) two.positions.push_back(p + Vec3d(5, 0, 0));
  for (Triangle t : tetrahedron().triangles) two.triangles.push_back({t[0] + 4, t[1] + 4, t[2] + 4});
  two.positions.emplace_back(100, 100, 100);  // unreferenced: not in counts nor bounds
  const MeshInfo info = computeMeshInfo(two);
  EXPECT_EQ(info.vertices, 9u);
  EXPECT_EQ(info.unreferencedVertices, 1u);
  EXPECT_EQ(info.components, 2u);
  EXPECT_EQ(info.eulerCharacteristic, 4);
  EXPECT_EQ(info.boundsMax, Vec3d(6, 1, 1));
}

TEST(MeshInfo, NonManifoldCountsAndTags) {
  TriangleMesh m = tetrahedron();
  m.positions.emplace_back(3, 0, 0);
  m.triangles.push_back({0, 1, 4});  // edge (0, 1) now has 3 faces
  m.positions.emplace_back(-3, -3, -3);
  m.positions.emplace_back(-3, -4, -3);
  m.triangles.push_back({2, 5, 6});  // a triangle hanging on vertex 2 only: 2 fans there
  m.triangles.push_back({0, 0, 3});  // repeated index: left out
  m.tags.creases.push_back({0, 1, 1.0f});
  m.tags.corners.push_back({2, 1.0f});
  const MeshInfo info = computeMeshInfo(m);
  EXPECT_EQ(info.triangles, 7u);
  EXPECT_EQ(info.nonManifoldEdges, 1u);
  EXPECT_EQ(info.nonManifoldVertices, 1u);  // vertex 2; vertices 0, 1 are on one edge-connected fan
  EXPECT_EQ(info.boundaryEdges, 5u);        // (0,4), (1,4), (2,5), (5,6), (2,6)
  EXPECT_EQ(info.components, 1u);
  EXPECT_EQ(info.creaseEdges, 1u);
  EXPECT_EQ(info.cornerVertices, 1u);
}

}  // namespace
