// MeshTopology over mesh families (closed, open, high valence), checked against an
// independent OpenMesh TriMesh half-edge build of the same triangles: ring order (CCW),
// boundary flags, valences, neighbours; plus neighbor() symmetry, edge data, Euler
// characteristic, failure on non-manifold input, and build time next to OpenMesh's.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <ostream>
#include <string>
#include <vector>

#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>

#include "loopbound/mesh/topology.h"
#include "loopbound/mesh/validate.h"

using namespace loopbound;

namespace {

using OmMesh = OpenMesh::TriMesh_ArrayKernelT<>;

struct Family {
  std::string name;
  TriangleMesh mesh;
  long euler;  // V - E + F
};
/// GoogleTest's name for a case (instead of a byte dump in the CTest listing).
void PrintTo(const Family& family, std::ostream* os) { *os << family.name; }

TriangleMesh icosahedron() {
  TriangleMesh m;
  const double t = (1 + std::sqrt(5.0)) / 2;
  m.positions = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0}, {0, -1, t}, {0, 1, t},
                 {0, -1, -t}, {0, 1, -t}, {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  m.triangles = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                 {11, 10, 2}, {10, 7, 6}, {7, 1, 8},   {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                 {3, 8, 9},  {4, 9, 5},  {2, 4, 11},  {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  return m;
}

/// nu x nv grid on a torus (closed, genus 1) or, with `open`, a flat grid (a disk).
TriangleMesh grid(int nu, int nv, bool torus) {
  TriangleMesh m;
  const int cu = torus ? nu : nu + 1, cv = torus ? nv : nv + 1;
  for (int i = 0; i < cu; ++i)
    for (int j = 0; j < cv; ++j) {
      const double u = 2 * std::numbers::pi * i / nu, v = 2 * std::numbers::pi * j / nv;
      if (torus)
        m.positions.emplace_back((3 + std::cos(v)) * std::cos(u), (3 + std::cos(v)) * std::sin(u), std::sin(v));
      else
        m.positions.emplace_back(i, j, 0.05 * std::sin(i + 2.0 * j));
    }
  auto id = [&](int i, int j) { return static_cast<Index>((i % cu) * cv + j % cv); };
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      m.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  return m;
}

/// A pole of valence n: an open fan (cone without base) or a closed bipyramid.
TriangleMesh pole(int n, bool closed) {
  TriangleMesh m;
  m.positions.emplace_back(0, 0, 1);
  for (int i = 0; i < n; ++i)
    m.positions.emplace_back(std::cos(2 * std::numbers::pi * i / n), std::sin(2 * std::numbers::pi * i / n), 0);
  for (Index i = 0; i < static_cast<Index>(n); ++i) m.triangles.push_back({0, 1 + i, 1 + (i + 1) % n});
  if (closed) {
    m.positions.emplace_back(0, 0, -1);
    const auto bottom = static_cast<Index>(n + 1);
    for (Index i = 0; i < static_cast<Index>(n); ++i) m.triangles.push_back({bottom, 1 + (i + 1) % n, 1 + i});
  }
  return m;
}

std::vector<Family> families() {
  std::vector<Family> f;
  f.push_back({"icosahedron", icosahedron(), 2});
  f.push_back({"torus", grid(12, 7, true), 0});
  f.push_back({"disk", grid(5, 4, false), 1});
  f.push_back({"open_pole12", pole(12, false), 1});
  f.push_back({"bipyramid12", pole(12, true), 2});
  TriangleMesh single;
  single.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  single.triangles = {{0, 1, 2}};
  f.push_back({"triangle", single, 1});
  // Two components, one open and one closed, plus an unreferenced vertex.
  TriangleMesh both = icosahedron();
  const TriangleMesh fan = pole(7, false);
  const auto offset = static_cast<Index>(both.positions.size());
  for (const Vec3d& p : fan.positions) both.positions.push_back(p + Vec3d(10, 0, 0));
  for (Triangle t : fan.triangles) both.triangles.push_back({t[0] + offset, t[1] + offset, t[2] + offset});
  both.positions.emplace_back(50, 50, 50);
  f.push_back({"two_components", both, 2 + 1 + 1});  // isolated vertex counts as V
  return f;
}

OmMesh toOpenMesh(const TriangleMesh& mesh) {
  OmMesh om;
  std::vector<OmMesh::VertexHandle> vh;
  for (const Vec3d& p : mesh.positions)
    vh.push_back(om.add_vertex(OmMesh::Point(static_cast<float>(p.x), static_cast<float>(p.y), static_cast<float>(p.z))));
  for (const Triangle& t : mesh.triangles) {
    const auto fh = om.add_face(vh[t[0]], vh[t[1]], vh[t[2]]);
    EXPECT_TRUE(fh.is_valid()) << "OpenMesh refused a face of a manifold test mesh";
  }
  return om;
}

/// True if a is a rotation of b.
bool cyclicEqual(std::vector<Index> a, const std::vector<Index>& b) {
  if (a.size() != b.size()) return false;
  if (a.empty()) return true;
  auto it = std::find(a.begin(), a.end(), b[0]);
  if (it == a.end()) return false;
  std::rotate(a.begin(), it, a.end());
  return a == b;
}

class TopologyFamilies : public ::testing::TestWithParam<Family> {};

TEST_P(TopologyFamilies, MatchesOpenMeshAndIsConsistent) {
  const Family& family = GetParam();
  const TriangleMesh& mesh = family.mesh;
  ASSERT_TRUE(validateMesh(mesh).ok()) << validateMesh(mesh).error().what();
  auto built = MeshTopology::build(mesh);
  ASSERT_TRUE(built.ok()) << built.error().what();
  const MeshTopology& topo = *built;
  ASSERT_EQ(topo.numVertices(), mesh.numVertices());
  ASSERT_EQ(topo.numFaces(), mesh.numTriangles());
  EXPECT_EQ(static_cast<long>(topo.numVertices()) - static_cast<long>(topo.numEdges()) + static_cast<long>(topo.numFaces()),
            family.euler);

  const OmMesh om = toOpenMesh(mesh);
  EXPECT_EQ(om.n_edges(), topo.numEdges());

  for (Index f = 0; f < topo.numFaces(); ++f) {
    EXPECT_EQ(topo.triangle(f), mesh.triangles[f]);
    for (int s = 0; s < 3; ++s) {
      const Index a = mesh.triangles[f][s], b = mesh.triangles[f][(s + 1) % 3];
      const Index e = topo.edge(f, s);
      ASSERT_LT(e, topo.numEdges());
      const auto ev = topo.edgeVertices(e);
      EXPECT_TRUE((ev == std::array<Index, 2>{a, b}) || (ev == std::array<Index, 2>{b, a}));
      const auto ef = topo.edgeFaces(e);
      // edgeFaces[0] traverses edgeVertices[0] -> [1].
      const Triangle& t0 = mesh.triangles[ef[0]];
      const int s0 = t0[0] == ev[0] ? 0 : (t0[1] == ev[0] ? 1 : 2);
      EXPECT_EQ(t0[(s0 + 1) % 3], ev[1]);
      // Reference: OpenMesh's halfedge a -> b and its opposite face.
      const auto heh = om.find_halfedge(OmMesh::VertexHandle(static_cast<int>(a)), OmMesh::VertexHandle(static_cast<int>(b)));
      ASSERT_TRUE(heh.is_valid());
      EXPECT_EQ(om.face_handle(heh).idx(), static_cast<int>(f));
      const auto opposite = om.face_handle(om.opposite_halfedge_handle(heh));
      const FaceSide n = topo.neighbor(f, s);
      if (!opposite.is_valid()) {
        EXPECT_FALSE(n.valid()) << family.name << " face " << f << " side " << s;
        EXPECT_TRUE(topo.isBoundaryEdge(e));
        EXPECT_EQ(ef[0], f);
        continue;
      }
      ASSERT_TRUE(n.valid()) << family.name << " face " << f << " side " << s;
      EXPECT_EQ(static_cast<int>(n.face), opposite.idx());
      EXPECT_FALSE(topo.isBoundaryEdge(e));
      // Symmetry: the neighbour's side is the same edge reversed, and points back.
      const Triangle& nt = mesh.triangles[n.face];
      EXPECT_EQ(nt[n.side], b);
      EXPECT_EQ(nt[(n.side + 1) % 3], a);
      EXPECT_EQ(topo.neighbor(n.face, n.side), (FaceSide{f, static_cast<std::uint8_t>(s)}));
      EXPECT_EQ(topo.edge(n.face, n.side), e);
      EXPECT_EQ(std::min(ef[0], ef[1]), std::min(f, n.face));
      EXPECT_EQ(std::max(ef[0], ef[1]), std::max(f, n.face));
    }
  }

  for (Index v = 0; v < topo.numVertices(); ++v) {
    const OmMesh::VertexHandle vh(static_cast<int>(v));
    const auto ring = topo.ring(v);
    const std::vector<Index> mine(ring.begin(), ring.end());
    if (om.is_isolated(vh)) {  // OpenMesh's circulator is not meaningful here
      EXPECT_TRUE(mine.empty());
      EXPECT_FALSE(topo.isBoundaryVertex(v));
      continue;
    }
    std::vector<Index> reference;
    for (auto it = om.cvv_ccwiter(vh); it.is_valid(); ++it) reference.push_back(static_cast<Index>(it->idx()));
    EXPECT_EQ(topo.valence(v), static_cast<int>(om.valence(vh))) << family.name << " vertex " << v;
    EXPECT_EQ(topo.isBoundaryVertex(v), !om.is_isolated(vh) && om.is_boundary(vh)) << family.name << " vertex " << v;
    EXPECT_TRUE(cyclicEqual(mine, reference)) << family.name << " vertex " << v;
    if (topo.isBoundaryVertex(v)) {
      // Starts at the boundary neighbour whose edge a face follows CCW, ends at the other.
      ASSERT_GE(mine.size(), 2u);
      const auto first = om.find_halfedge(vh, OmMesh::VertexHandle(static_cast<int>(mine.front())));
      const auto last = om.find_halfedge(vh, OmMesh::VertexHandle(static_cast<int>(mine.back())));
      EXPECT_TRUE(om.is_boundary(om.opposite_halfedge_handle(first)) && !om.is_boundary(first)) << family.name << v;
      EXPECT_TRUE(om.is_boundary(last)) << family.name << v;
    }
  }
  // CCW: for a triangle (a, b, c), b is followed by c in ring(a).
  for (const Triangle& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) {
      const auto ring = topo.ring(t[k]);
      const auto it = std::find(ring.begin(), ring.end(), t[(k + 1) % 3]);
      ASSERT_NE(it, ring.end());
      const auto next = it + 1 == ring.end() ? ring.begin() : it + 1;
      EXPECT_EQ(*next, t[(k + 2) % 3]) << family.name;
    }
}

INSTANTIATE_TEST_SUITE_P(Families, TopologyFamilies, ::testing::ValuesIn(families()),
                         [](const ::testing::TestParamInfo<Family>& param) { return param.param.name; });

TEST(Topology, RefusesNonManifoldInputNamingTheElement) {
  TriangleMesh bowtie;
  bowtie.positions = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {-1, 0, 0}, {-1, -1, 0}};
  bowtie.triangles = {{0, 1, 2}, {0, 3, 4}};
  auto a = MeshTopology::build(bowtie);
  ASSERT_FALSE(a.ok());
  EXPECT_EQ(a.error().element, "vertex 0");

  TriangleMesh book = pole(3, false);  // faces (0,1,2) (0,2,3) (0,3,1)
  book.positions.emplace_back(0, 0, -1);
  book.triangles.push_back({0, 1, 4});
  book.triangles.push_back({1, 0, 2});  // edge (0, 1) now has 3 faces; (0,1) twice forward
  auto b = MeshTopology::build(book);
  ASSERT_FALSE(b.ok());
  EXPECT_NE(b.error().element.find("edge ("), std::string::npos) << b.error().what();

  TriangleMesh bad = icosahedron();
  bad.triangles[0] = {0, 0, 5};
  EXPECT_FALSE(MeshTopology::build(bad).ok());
}

TEST(Topology, BuildTimeNextToOpenMesh) {
  // ~29k faces, the size of armadillo.obj. The numbers are reported, and the flat build
  // must stay well within the "a few ms" budget of issue 2 (generous bound against CI noise).
  const TriangleMesh mesh = grid(170, 86, true);
  ASSERT_EQ(mesh.numTriangles(), 29240u);
  auto time = [](auto&& fn) {
    double best = 1e9;
    for (int r = 0; r < 3; ++r) {
      const auto t0 = std::chrono::steady_clock::now();
      fn();
      best = std::min(best, std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    }
    return best;
  };
  const double flat = time([&] { ASSERT_TRUE(MeshTopology::build(mesh).ok()); });
  const double openmesh = time([&] {
    const OmMesh om = toOpenMesh(mesh);
    ASSERT_EQ(om.n_faces(), mesh.numTriangles());
  });
  std::printf("[ timing ] MeshTopology::build %.2f ms, OpenMesh TriMesh build %.2f ms (29240 faces, best of 3)\n", flat,
              openmesh);
  RecordProperty("flat_ms", std::to_string(flat));
  RecordProperty("openmesh_ms", std::to_string(openmesh));
  EXPECT_LT(flat, 100.0);
}

}  // namespace
