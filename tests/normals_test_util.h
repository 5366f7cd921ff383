// The limit-normal check shared by test_refine.cpp and test_tiles.cpp: computed from the
// output and OpenSubdiv only (verify/osd_reference.h).
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "loopbound/refine/adaptive.h"
#include "loopbound/subdiv/uniform.h"
#include "loopbound/verify/osd_reference.h"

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

/// The normal each triangle corner of `mesh` takes: through normalIndices where the mesh
/// has split normals, else its vertex's.
inline const Vec3d& cornerNormal(const TriangleMesh& mesh, std::size_t t, std::size_t k) {
  return mesh.normals[mesh.normalIndices.empty() ? mesh.triangles[t][k] : mesh.normalIndices[t][k]];
}

/// Per triangle corner, the dot product of its normal with the unit normal of its own input
/// face's limit patch there (Bfr's du x dv at the corner's parameters: one-sided on a sharp
/// crease or at a corner, as a renderer's split normal must be), where that is a normal (du
/// and dv not parallel). The smallest over the corners at output vertices v of
/// `category[v] == wanted` (0 where v is beyond `category`). Needs result.triangleDomain.
/// O(corners) Bfr evaluations.
inline double worstCornerAgreementWithBfr(const TriangleMesh& input, const refine::RefineResult& result,
                                          const std::vector<int>& category, int wanted) {
  Expected<verify::OsdReference> reference = verify::OsdReference::build(input);
  EXPECT_TRUE(reference.ok());
  if (!reference) return -1.0;
  EXPECT_EQ(result.triangleDomain.size(), result.mesh.triangles.size());
  double worst = 1.0;
  for (std::size_t t = 0; t < result.mesh.triangles.size(); ++t) {
    const refine::TriangleDomain& d = result.triangleDomain[t];
    for (std::size_t k = 0; k < 3; ++k) {
      const Index v = result.mesh.triangles[t][k];
      if ((v < category.size() ? category[v] : 0) != wanted) continue;
      // Just inside the triangle: Bfr's derivatives at a face's side are the face's own.
      const Vec2d uv = d.uv[k];
      const verify::LimitSample s = reference->evaluate(d.face, uv.x, uv.y);
      const Vec3d& ours = cornerNormal(result.mesh, t, k);
      EXPECT_NEAR(glm::length(ours), 1.0, 1e-12);
      // Where the patch's corner opens to a straight angle (a crease vertex whose side is one
      // face: du and dv parallel) Bfr's du x dv is no normal; its side's is checked elsewhere.
      const Vec3d cross = glm::cross(s.du, s.dv);
      if (!(glm::length(cross) > 1e-6 * glm::length(s.du) * glm::length(s.dv))) continue;
      const double dot = glm::dot(ours, glm::normalize(cross));
      worst = std::min(worst, dot);
    }
  }
  return worst;
}

}  // namespace loopbound::normals_testing
