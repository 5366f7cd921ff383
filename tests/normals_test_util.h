// The limit-normal check shared by test_refine.cpp and test_tiles.cpp: computed from the
// output and OpenSubdiv only (verify/osd_reference.h).
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "loopbound/mesh/io.h"
#include "loopbound/refine/adaptive.h"
#include "loopbound/refine/tiles.h"
#include "loopbound/subdiv/uniform.h"
#include "loopbound/verify/osd_reference.h"
#include "result_test_util.h"

namespace loopbound::normals_testing {

/// Whether the mesh has an infinitely sharp tag (a crease or corner, where the normal is
/// one-sided and a shared vertex can match only one side's).
inline bool hasInfinitelySharpTags(const TriangleMesh& mesh) {
  return std::any_of(mesh.tags.creases.begin(), mesh.tags.creases.end(), [](const EdgeSharpness& e) { return e.sharpness >= 10.0f; }) ||
         std::any_of(mesh.tags.corners.begin(), mesh.tags.corners.end(), [](const VertexSharpness& v) { return v.sharpness >= 10.0f; });
}

/// The smallest dot product between the result's normals and OpenSubdiv's unit limit normals
/// at the same parameters: those of the uniform level holding every output vertex
/// (maxLevel + 1, and at least ceil of the largest finite sharpness: before a semi-sharp
/// feature decays Far's masks are not the limit's), matched through the triangles' dyadic
/// domains. Expects every normal to be a unit vector. Needs result.triangleDomain.
inline double worstAgreementWithOpenSubdiv(const TriangleMesh& input, const refine::RefineResult& result) {
  Expected<verify::OsdReference> reference = verify::OsdReference::build(input);
  EXPECT_TRUE(reference.ok());
  if (!reference) return -1.0;
  verify::OsdUniformOptions uniform;
  uniform.levels = std::max(result.maxLevel + 1, static_cast<int>(std::ceil(subdiv::largestFiniteSharpness(input.tags))));
  uniform.limit = true;
  uniform.limitNormals = true;
  uniform.dyadicGrid = true;
  const verify::OsdUniformResult dense = reference->refineUniform(uniform);
  const long N = 1L << uniform.levels;
  const std::size_t gridSize = verify::dyadicGridSize(uniform.levels);
  double worst = 1.0;
  for (std::size_t t = 0; t < result.mesh.triangles.size(); ++t) {
    const refine::TriangleDomain& d = result.triangleDomain[t];
    for (int k = 0; k < 3; ++k) {
      const long i = std::lround(d.uv[k].x * N), j = std::lround(d.uv[k].y * N);
      const Index v = dense.dyadicGridVertices[d.face * gridSize + static_cast<std::size_t>(j * (N + 1) - j * (j - 1) / 2 + i)];
      const Vec3d& ours = result.mesh.normals[result.mesh.triangles[t][k]];
      EXPECT_NEAR(glm::length(ours), 1.0, 1e-12);
      worst = std::min(worst, glm::dot(ours, glm::normalize(dense.limitNormals[v])));
    }
  }
  return worst;
}

}  // namespace loopbound::normals_testing

namespace loopbound::normals_testing {

/// Per input vertex: 2 if its limit is a corner (OpenSubdiv's corner rule: three or more
/// infinitely sharp edges, boundary edges counted, or an infinitely sharp corner tag, or with
/// EDGE_AND_CORNER a boundary vertex of one face), 3 a dart (one sharp edge, interior), 1 on
/// an infinitely sharp crease or a boundary (two), else 0.
inline std::vector<int> featureVertexCategories(const TriangleMesh& mesh) {
  std::map<std::pair<Index, Index>, int> faces;
  std::vector<int> facesAt(mesh.positions.size(), 0);
  for (const Triangle& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) {
      ++faces[std::minmax(t[k], t[(k + 1) % 3])];
      ++facesAt[t[k]];
    }
  std::set<std::pair<Index, Index>> sharp;
  for (const EdgeSharpness& e : mesh.tags.creases)
    if (e.sharpness >= 10.0f) sharp.insert(std::minmax(e.v0, e.v1));
  std::vector<int> sharpEdges(mesh.positions.size(), 0);
  std::vector<bool> boundary(mesh.positions.size(), false);
  for (const auto& [edge, count] : faces) {
    if (count == 1) boundary[edge.first] = boundary[edge.second] = true;
    if (count == 1 || sharp.contains(edge)) ++sharpEdges[edge.first], ++sharpEdges[edge.second];
  }
  std::vector<int> category(mesh.positions.size(), 0);
  for (std::size_t v = 0; v < category.size(); ++v) {
    const bool corner = sharpEdges[v] >= 3 || (mesh.tags.interpolateBoundary == 1 && boundary[v] && facesAt[v] == 1);
    category[v] = corner ? 2 : sharpEdges[v] == 1 && !boundary[v] ? 3 : sharpEdges[v] == 2 ? 1 : 0;
  }
  for (const VertexSharpness& c : mesh.tags.corners)
    if (c.sharpness >= 10.0f) category[c.vertex] = 2;
  return category;
}

/// The normal each triangle corner of `mesh` takes: through normalIndices where the mesh
/// has split normals, else its vertex's.
inline const Vec3d& cornerNormal(const TriangleMesh& mesh, std::size_t t, std::size_t k) {
  return mesh.normals[mesh.normalIndices.empty() ? mesh.triangles[t][k] : mesh.normalIndices[t][k]];
}

/// Per triangle corner, the dot product of its normal with the unit normal of its own input
/// face's limit patch there (Bfr's du x dv at the corner's parameters: one-sided on a sharp
/// crease or at a corner, as a renderer's split normal must be), where that is a normal (du
/// and dv not parallel). The smallest per category c of the corners' input vertex v,
/// [c] for category[v] == c (featureVertexCategories; 0 for corners that are no input
/// vertex: inside an input face or on its sides). Needs result.triangleDomain. O(corners)
/// Bfr evaluations.
inline std::array<double, 4> worstCornerAgreementWithBfr(const TriangleMesh& input, const refine::RefineResult& result,
                                                         const std::vector<int>& category) {
  std::array<double, 4> worst{1.0, 1.0, 1.0, 1.0};
  Expected<verify::OsdReference> reference = verify::OsdReference::build(input);
  EXPECT_TRUE(reference.ok());
  if (!reference) return {-1.0, -1.0, -1.0, -1.0};
  EXPECT_EQ(result.triangleDomain.size(), result.mesh.triangles.size());
  for (std::size_t t = 0; t < result.mesh.triangles.size(); ++t) {
    const refine::TriangleDomain& d = result.triangleDomain[t];
    for (std::size_t k = 0; k < 3; ++k) {
      const Vec2d& at = d.uv[k];
      const int place = at == Vec2d(0.0, 0.0) ? 0 : at == Vec2d(1.0, 0.0) ? 1 : at == Vec2d(0.0, 1.0) ? 2 : -1;
      const auto kind = static_cast<std::size_t>(place < 0 ? 0 : category[input.triangles[d.face][static_cast<std::size_t>(place)]]);
      // Bfr's derivatives at a point of a face's side are the face's own (one-sided).
      const verify::LimitSample s = reference->evaluate(d.face, at.x, at.y);
      const Vec3d& ours = cornerNormal(result.mesh, t, k);
      EXPECT_NEAR(glm::length(ours), 1.0, 1e-12);
      // Where the patch's corner opens to a straight angle (a crease vertex whose side is one
      // face: du and dv parallel) Bfr's du x dv is no normal: skipped.
      const Vec3d cross = glm::cross(s.du, s.dv);
      if (!(glm::length(cross) > 1e-6 * glm::length(s.du) * glm::length(s.dv))) continue;
      const double dot = glm::dot(ours, glm::normalize(cross));
      worst[kind] = std::min(worst[kind], dot);
    }
  }
  return worst;
}

struct NamedMesh {
  std::string name;
  TriangleMesh mesh;
};

/// Meshes with every kind of infinitely sharp feature, from `data` (the repository's data/):
/// sharp cubes (a jittered copy too: curved sides), boundaries (disc, tube; disc with
/// EDGE_AND_CORNER: corners of one face), a dart, a sharp triangle (crease vertices whose
/// side is one face), a crease path through demo (crease vertices of either side of
/// OpenSubdiv's choice), corner tags without sharp edges.
inline std::vector<NamedMesh> sharpFeatureMeshes(const std::filesystem::path& data) {
  auto load = [&](const char* name) {
    Expected<TriangleMesh> mesh = readMesh(data / name);
    EXPECT_TRUE(mesh.ok()) << name;
    return mesh.ok() ? *mesh : TriangleMesh{};
  };
  std::vector<NamedMesh> meshes;
  for (const char* name : {"open/cube_sharp.obj", "open/disc.obj", "open/tube.obj"}) meshes.push_back({name, load(name)});
  TriangleMesh disc = load("open/disc.obj");
  disc.tags.interpolateBoundary = 1;
  meshes.push_back({"disc+corners", std::move(disc)});
  TriangleMesh dart = load("icosahedron.obj");
  dart.tags.creases.push_back({dart.triangles[0][0], dart.triangles[0][1], 10.0f});
  meshes.push_back({"icosahedron+dart", std::move(dart)});
  TriangleMesh crease = load("valence_7.obj");
  for (int k = 0; k < 3; ++k) crease.tags.creases.push_back({crease.triangles[3][k], crease.triangles[3][(k + 1) % 3], 10.0f});
  meshes.push_back({"valence_7+crease", std::move(crease)});
  TriangleMesh path = load("demo.obj");
  for (std::size_t t : {0u, 1u, 2u}) path.tags.creases.push_back({path.triangles[t][0], path.triangles[t][1], 10.0f});
  meshes.push_back({"demo+crease", std::move(path)});
  TriangleMesh corners = load("valence_5.obj");
  corners.tags.corners = {{0, 10.0f}, {3, 10.0f}};
  meshes.push_back({"valence_5+corners", std::move(corners)});
  TriangleMesh jittered = load("open/cube_sharp.obj");
  for (std::size_t v = 0; v < jittered.positions.size(); ++v) {
    const double x = static_cast<double>(v);
    jittered.positions[v] += 0.05 * Vec3d(std::sin(1.3 * x), std::cos(2.1 * x), std::sin(0.7 * x + 1.0));
  }
  meshes.push_back({"cube_sharp+jitter", std::move(jittered)});
  return meshes;
}

/// The split-normal checks of one refinement of a sharpFeatureMeshes mesh (with normals and
/// domains): normalIndices exactly where the mesh has an interior sharp feature or a corner
/// of several faces, and every corner's normal Bfr's one-sided one (to rounding) away from
/// the input's feature vertices. With `trueLimitNormals` (the refiners': at crease vertices
/// of three or more interior edges on a side, and at darts, from the one-sided ring matrix's
/// subdominant eigenvectors), within 1e-6 at its crease vertices (measured 1e-9) and 0.8
/// degrees at its darts (measured 0.3, the same from the input's ring and from level 1);
/// without (uniform's: OpenSubdiv's crease masks, which are not the limit's there, measured
/// 1.4 degrees off from the input's ring and 4.3 from level 1, and its smooth masks at darts,
/// 9.5 off) within 8 degrees at crease vertices, the side told apart (the other side's
/// normal is 31 degrees off or more on these meshes). At its corners (each face the normal of
/// its two edges there, OpenSubdiv's approximation, up to 32 degrees off) printed only.
/// Returns the number of normals beyond one per vertex.
inline std::size_t expectSplitNormalsOfBfr(const NamedMesh& c, const refine::RefineResult& r, bool trueLimitNormals) {
  const bool several = hasInfinitelySharpTags(c.mesh) || c.name.find("cube_sharp") != std::string::npos;
  EXPECT_EQ(!r.mesh.normalIndices.empty(), several);
  if (!r.mesh.normalIndices.empty()) {
    EXPECT_EQ(r.mesh.normalIndices.size(), r.mesh.triangles.size());
  }
  const std::vector<int> category = featureVertexCategories(c.mesh);
  const auto [away, creases, corners, darts] = worstCornerAgreementWithBfr(c.mesh, r, category);
  std::printf("%s: %zu normals for %zu vertices, worst dot with Bfr's %.15f, at the input's crease vertices %.15f, "
              "darts %.15f, corners %.15f\n",
              c.name.c_str(), r.mesh.normals.size(), r.mesh.positions.size(), away, creases, darts, corners);
  EXPECT_GT(away, 1.0 - 1e-9);
  EXPECT_GT(creases, trueLimitNormals ? 1.0 - 1e-6 : 0.99);
  if (trueLimitNormals) {
    EXPECT_GT(darts, 0.9999);
  }
  return r.mesh.normals.size() - r.mesh.positions.size();
}

/// `mesh` refined by `Refiner` (refine::AdaptiveRefiner with refine::RefineOptions, or
/// refine::TileRefiner with refine::TileOptions) to `relative` of its diagonal, with normals
/// and domains; the result must meet eps.
/// With `sameOnThreadsAndKept`, the result is also expected the same (result_test_util.h)
/// on one thread and on two, and refined into a kept result of another eps first.
template <class Refiner, class Options>
refine::RefineResult refineWithNormals(const TriangleMesh& mesh, double relative, bool sameOnThreadsAndKept = false) {
  Expected<Refiner> refiner = Refiner::build(mesh);
  EXPECT_TRUE(refiner.ok()) << (refiner.ok() ? "" : refiner.error().what());
  if (!refiner) return {};
  Options options;
  options.eps = relative * refiner->boundingBoxDiagonal();
  options.computeNormals = true;
  options.computeDomains = true;
  refine::RefineResult r = refiner->refine(options);
  EXPECT_TRUE(r.met);
  if (sameOnThreadsAndKept) {
    Options one = options, two = options, coarser = options;
    one.threads = 1, two.threads = 2, coarser.eps *= 4.0;
    testing::expectSameResult(refiner->refine(one), r);
    testing::expectSameResult(refiner->refine(two), r);
    refine::RefineResult kept = refiner->refine(coarser);
    refiner->refine(two, kept);
    testing::expectSameResult(kept, r);
  }
  return r;
}

}  // namespace loopbound::normals_testing
