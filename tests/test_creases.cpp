// Creases, corners and boundary interpolation in uniform refinement against OpenSubdiv Far
// (issue 5): refined positions (PrimvarRefiner::Interpolate) and limit positions
// (PrimvarRefiner::Limit, positions and normals) to 1e-12 of the bounding-box diagonal at
// levels 1..4, on the
// bundled meshes with tags added here (infinitely sharp, semi-sharp 0.5 / 1.5 / 3 and
// fractional sharpness, semi-sharp corners, both crease methods, EDGE_AND_CORNER boundaries)
// and on data/open/*.obj. The reference is Far itself (verify::compareUniformWithOsd passes
// the tags to Far's TopologyDescriptor); the crease rules are also compared function by
// function with Sdc::Crease in tests/test_loop_rules.cpp.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "osd_compare_util.h"
#include "loopbound/mesh/io.h"
#include "loopbound/subdiv/crease_rules.h"
#include "loopbound/subdiv/uniform.h"
#include "loopbound/verify/osd_reference.h"

namespace {

using loopbound::TriangleMesh;
using loopbound::Vec3d;
namespace subdiv = loopbound::subdiv;
namespace fs = std::filesystem;

constexpr double kRelativeTolerance = 1e-12;

double boundingBoxDiagonal(const TriangleMesh& mesh) { return loopbound::boundingBoxDiagonal(mesh.positions); }

TriangleMesh load(const fs::path& path) {
  auto mesh = loopbound::readMesh(path);
  EXPECT_TRUE(mesh.ok()) << path << ": " << (mesh.ok() ? "" : mesh.error().what());
  return mesh.ok() ? *mesh : TriangleMesh{};
}

TriangleMesh bundled(const std::string& name) { return load(fs::path(LOOPBOUND_DATA_DIR) / name); }

// Refined and limit positions and limit normals equal Far's at levels 1..L; one-sided
// normals at interior crease and corner vertices too (our edge order follows Far's, uniform.h).
using loopbound::testing::expectMatchesOpenSubdiv;

/// The mesh's undirected edges (a < b), in order of first appearance.
std::vector<std::array<loopbound::Index, 2>> edgesOf(const TriangleMesh& mesh) {
  std::vector<std::array<loopbound::Index, 2>> edges;
  for (const auto& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) {
      std::array<loopbound::Index, 2> e{std::min(t[k], t[(k + 1) % 3]), std::max(t[k], t[(k + 1) % 3])};
      if (std::find(edges.begin(), edges.end(), e) == edges.end()) edges.push_back(e);
    }
  return edges;
}

/// Tags every `stride`-th edge with sharpness values cycling through `values`.
TriangleMesh withCreases(TriangleMesh mesh, const std::vector<float>& values, std::size_t stride) {
  const auto edges = edgesOf(mesh);
  for (std::size_t i = 0, k = 0; i < edges.size(); i += stride, ++k)
    mesh.tags.creases.push_back({edges[i][0], edges[i][1], values[k % values.size()]});
  return mesh;
}

/// A chain of edges through vertex `start`: a crease curve (each step to the neighbour
/// with the largest index not yet used), `length` edges long.
TriangleMesh withCreaseCurve(TriangleMesh mesh, loopbound::Index start, int length, float sharpness) {
  const auto edges = edgesOf(mesh);
  std::vector<loopbound::Index> used{start};
  loopbound::Index v = start;
  for (int i = 0; i < length; ++i) {
    loopbound::Index next = loopbound::kInvalidIndex;
    for (const auto& e : edges) {
      const loopbound::Index other = e[0] == v ? e[1] : e[1] == v ? e[0] : loopbound::kInvalidIndex;
      if (other != loopbound::kInvalidIndex && std::find(used.begin(), used.end(), other) == used.end() &&
          (next == loopbound::kInvalidIndex || other > next))
        next = other;
    }
    if (next == loopbound::kInvalidIndex) break;
    mesh.tags.creases.push_back({v, next, sharpness});
    used.push_back(next);
    v = next;
  }
  return mesh;
}

TEST(Creases, InfinitelySharpCreasesAndCornersOnClosedMeshes) {
  // A crease curve (crease vertices inside, dart vertices at its ends), every third edge
  // (darts, creases and corners where three or more meet), infinitely sharp corners.
  expectMatchesOpenSubdiv(withCreaseCurve(bundled("icosahedron.obj"), 0, 4, 10.0f), 4, "icosahedron, crease curve");
  expectMatchesOpenSubdiv(withCreases(bundled("valence_7.obj"), {10.0f}, 3), 4, "valence_7, every 3rd edge sharp");
  TriangleMesh cornered = bundled("valence_5.obj");
  cornered.tags.corners = {{0, 10.0f}, {3, 10.0f}};
  expectMatchesOpenSubdiv(cornered, 4, "valence_5, two infinitely sharp corners");
  TriangleMesh tetra = withCreases(bundled("tetrahedron.obj"), {12.0f}, 1);  // > 10 is infinite too
  expectMatchesOpenSubdiv(tetra, 4, "tetrahedron, all edges sharpness 12");
}

TEST(Creases, SemiSharpCreasesDecayLikeOpenSubdiv) {
  for (float s : {0.5f, 1.0f, 1.5f, 2.3f, 3.0f, 4.75f}) {
    const std::string name = "sharpness " + std::to_string(s);
    expectMatchesOpenSubdiv(withCreaseCurve(bundled("valence_8.obj"), 0, 5, s), 4, "valence_8, crease curve, " + name);
  }
  // Mixed sharpness meeting at vertices: creases that turn into darts and smooth vertices
  // at different levels, the fractional blend of the vertex masks in between.
  expectMatchesOpenSubdiv(withCreases(bundled("valence_6.obj"), {0.5f, 1.5f, 3.0f, 0.25f, 2.6f}, 2), 4,
                          "valence_6, mixed semi-sharp edges");
  expectMatchesOpenSubdiv(withCreases(bundled("demo.obj"), {0.5f, 1.5f, 3.0f, 10.0f, 1.25f}, 4), 3,
                          "demo, mixed sharpness on every 4th edge");
}

TEST(Creases, ChaikinCreaseMethodMatchesOpenSubdiv) {
  TriangleMesh mesh = withCreases(bundled("valence_6.obj"), {0.5f, 1.5f, 3.0f, 0.25f, 2.5f}, 2);
  mesh.tags.creaseMethod = 1;
  expectMatchesOpenSubdiv(mesh, 4, "valence_6, mixed semi-sharp edges, Chaikin");
  TriangleMesh curve = withCreaseCurve(bundled("icosahedron.obj"), 0, 5, 2.5f);
  curve.tags.creases.push_back({curve.tags.creases[1].v1, curve.tags.creases[3].v1, 1.25f});  // may be no edge
  if (!subdiv::subdivideOnce(curve).ok()) curve.tags.creases.pop_back();
  curve.tags.creaseMethod = 1;
  expectMatchesOpenSubdiv(curve, 4, "icosahedron, crease curve, Chaikin");
  // Chaikin can leave only one half of an edge sharp (here 1.2 next to 0.1: 0.75 * 1.2 +
  // 0.25 * 0.1 - 1 < 0 at that end, 1.2 - 1 = 0.2 at the other, where it is the only
  // semi-sharp edge); the midpoint is then a dart and OpenSubdiv blends the edge masks with
  // weight 1.2 > 1, i.e. a negative opposite-vertex weight 1/8 (1 - 1.2)
  // (Sdc::Scheme::ComputeEdgeVertexMask). Reproduced exactly:
  TriangleMesh negative = withCreaseCurve(bundled("valence_6.obj"), 0, 2, 1.2f);
  negative.tags.creases[1].sharpness = 0.1f;
  negative.tags.creaseMethod = 1;
  const std::vector<float> atShared = {1.2f, 0.1f, 0.0f, 0.0f}, atEnd = {1.2f, 0.0f, 0.0f, 0.0f};
  ASSERT_EQ(loopbound::loop::subdivideEdgeSharpnessAtVertex(1.2f, atShared, loopbound::loop::CreaseMethod::Chaikin), 0.0f);
  ASSERT_GT(loopbound::loop::subdivideEdgeSharpnessAtVertex(1.2f, atEnd, loopbound::loop::CreaseMethod::Chaikin), 0.0f);
  expectMatchesOpenSubdiv(negative, 3, "valence_6, Chaikin 1.2 next to 0.1 (negative weights)");
  // The options override the tags, and change the result.
  subdiv::UniformOptions uniform, chaikin;
  uniform.levels = chaikin.levels = 3;
  uniform.creaseMethod = subdiv::CreaseMethodChoice::Uniform;
  chaikin.creaseMethod = subdiv::CreaseMethodChoice::Chaikin;
  auto a = subdiv::refineUniform(mesh, uniform), b = subdiv::refineUniform(mesh, chaikin);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_NE(a->positions, b->positions);
  TriangleMesh untaggedMethod = mesh;
  untaggedMethod.tags.creaseMethod = 0;
  auto c = subdiv::refineUniform(untaggedMethod, chaikin);
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->positions, b->positions);
}

TEST(Creases, SemiSharpCornersMatchOpenSubdiv) {
  TriangleMesh mesh = bundled("valence_9.obj");
  mesh.tags.corners = {{0, 0.5f}, {1, 1.5f}, {5, 2.25f}, {12, 3.0f}};
  expectMatchesOpenSubdiv(mesh, 4, "valence_9, semi-sharp corners");
  // A semi-sharp corner on a semi-sharp crease.
  TriangleMesh both = withCreaseCurve(bundled("valence_4.obj"), 0, 3, 1.5f);
  both.tags.corners = {{both.tags.creases[1].v0, 2.5f}};
  expectMatchesOpenSubdiv(both, 4, "valence_4, semi-sharp corner on a semi-sharp crease");
}

TEST(Creases, BundledTaggedAndOpenMeshesMatchOpenSubdiv) {
  const fs::path dir = fs::path(LOOPBOUND_DATA_DIR) / "open";
  if (!fs::is_directory(dir)) GTEST_SKIP() << dir << " is missing";
  int tested = 0;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().extension() != ".obj") continue;
    const TriangleMesh mesh = load(entry.path());
    expectMatchesOpenSubdiv(mesh, 4, "open/" + entry.path().filename().string());
    TriangleMesh chaikin = mesh;
    chaikin.tags.creaseMethod = 1;
    if (!mesh.tags.creases.empty()) expectMatchesOpenSubdiv(chaikin, 3, "open/" + entry.path().filename().string() + ", Chaikin");
    ++tested;
  }
  EXPECT_GE(tested, 5);
}

TEST(Creases, EdgeAndCornerBoundaryInterpolation) {
  const fs::path dir = fs::path(LOOPBOUND_DATA_DIR) / "open";
  for (const char* name : {"strip.obj", "disc.obj", "tube.obj"}) {
    TriangleMesh mesh = load(dir / name);
    mesh.tags.interpolateBoundary = 1;  // `t interpolateboundary 1`: EDGE_AND_CORNER
    expectMatchesOpenSubdiv(mesh, 4, std::string("open/") + name + ", EDGE_AND_CORNER");
  }
  // A single triangle: all three vertices are corners; a semi-sharp crease inside a strip.
  TriangleMesh single;
  single.positions = {{0, 0, 0}, {1, 0, 0.1}, {0.2, 1, -0.1}};
  single.triangles = {{0, 1, 2}};
  single.tags.interpolateBoundary = 1;
  expectMatchesOpenSubdiv(single, 4, "single triangle, EDGE_AND_CORNER");
  TriangleMesh strip = withCreases(load(dir / "strip.obj"), {1.5f, 0.5f}, 5);
  strip.tags.interpolateBoundary = 1;
  expectMatchesOpenSubdiv(strip, 4, "strip, EDGE_AND_CORNER, semi-sharp edges");

  // The option gives the same as the tag, and corners stay put (corner rule and limit).
  TriangleMesh untagged = load(dir / "strip.obj");
  subdiv::UniformOptions options;
  options.levels = 3;
  options.allowBoundary = true;
  options.boundaryInterpolation = subdiv::BoundaryInterpolation::EdgeAndCorner;
  TriangleMesh tagged = untagged;
  tagged.tags.interpolateBoundary = 1;
  subdiv::UniformOptions fromTags = options;
  fromTags.boundaryInterpolation = subdiv::BoundaryInterpolation::FromTags;
  auto a = subdiv::refineUniform(untagged, options), b = subdiv::refineUniform(tagged, fromTags);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->positions, b->positions);
  options.levels = 2;
  options.projectToLimit = true;
  auto c = subdiv::refineUniform(single, options);
  ASSERT_TRUE(c.ok());
  for (loopbound::Index v = 0; v < 3; ++v) EXPECT_EQ(c->positions[v], single.positions[v]);
}

TEST(Creases, LimitIsTheTrueLimitOnlyOnceSemiSharpFeaturesHaveDecayed) {
  // Like PrimvarRefiner::Limit, the limit projection uses the rules of the last level, so
  // below ceil(max sharpness) levels it is not the limit surface (a semi-sharp crease limit
  // mask where the crease will still smooth out); from there on it is. Base vertices keep
  // their index at every level, so compare their limit points across levels.
  const TriangleMesh mesh = load(fs::path(LOOPBOUND_DATA_DIR) / "open" / "cube_semisharp.obj");  // max 3
  const double diag = boundingBoxDiagonal(mesh);
  auto limitAt = [&](int levels) {
    subdiv::UniformOptions options;
    options.levels = levels;
    auto refined = subdiv::refineUniform(mesh, options);
    EXPECT_TRUE(refined.ok());
    return std::vector<Vec3d>(refined->positions.begin(), refined->positions.begin() + mesh.positions.size());
  };
  auto maxDistance = [](const std::vector<Vec3d>& a, const std::vector<Vec3d>& b) {
    double worst = 0.0;
    for (std::size_t v = 0; v < a.size(); ++v) worst = std::max(worst, glm::length(a[v] - b[v]));
    return worst;
  };
  const std::vector<Vec3d> deep = limitAt(5);
  EXPECT_GT(maxDistance(limitAt(1), deep), 1e-3 * diag);
  EXPECT_GT(maxDistance(limitAt(2), deep), 1e-4 * diag);
  EXPECT_LE(maxDistance(limitAt(3), deep), kRelativeTolerance * diag);
  EXPECT_LE(maxDistance(limitAt(4), deep), kRelativeTolerance * diag);
}

TEST(Creases, StepsCarryTheDecayedTags) {
  // subdivideOnce hands the child level's sharpness on as tags: 1.5 -> 0.5 -> gone.
  TriangleMesh mesh = withCreaseCurve(bundled("octahedron.obj"), 0, 2, 1.5f);
  mesh.tags.corners = {{5, 2.0f}};
  auto step1 = subdiv::subdivideOnce(mesh);
  ASSERT_TRUE(step1.ok());
  ASSERT_EQ(step1->child.tags.creases.size(), 4u);  // each crease edge split in two
  for (const auto& c : step1->child.tags.creases) EXPECT_EQ(c.sharpness, 0.5f);
  ASSERT_EQ(step1->child.tags.corners.size(), 1u);
  EXPECT_EQ(step1->child.tags.corners[0].vertex, 5u);
  EXPECT_EQ(step1->child.tags.corners[0].sharpness, 1.0f);
  auto step2 = subdiv::subdivideOnce(step1->child);
  ASSERT_TRUE(step2.ok());
  EXPECT_TRUE(step2->child.tags.creases.empty());
  EXPECT_TRUE(step2->child.tags.corners.empty());
}

}  // namespace
