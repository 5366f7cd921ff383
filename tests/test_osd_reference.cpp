// The OpenSubdiv reference itself: Bfr's triangle parametrization mapped to our corner
// order, Bfr against exact limit points (Far PrimvarRefiner::Limit at the dyadic vertices of
// a deep uniform level), the dyadic structure against our child convention, derivatives,
// and thread safety.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>
#include <string>

#include <tbb/parallel_for.h>

#include "loopbound/bounds/patch.h"
#include "loopbound/mesh/io.h"
#include "loopbound/mesh/topology.h"
#include "loopbound/refine/adaptive.h"
#include "loopbound/subdiv/uniform.h"
#include "loopbound/verify/osd_reference.h"

namespace {

using loopbound::Index;
using loopbound::TriangleMesh;
using loopbound::Vec2d;
using loopbound::Vec3d;
namespace verify = loopbound::verify;

double boundingBoxDiagonal(const TriangleMesh& mesh) { return loopbound::boundingBoxDiagonal(mesh.positions); }

/// Double pyramid over an n-gon (poles of valence n, equator valence 4), perturbed with a
/// fixed seed so that no symmetry hides a wrong weight.
TriangleMesh bipyramid(int n, unsigned seed) {
  TriangleMesh m;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> d(-0.05, 0.05);
  for (int i = 0; i < n; ++i) {
    const double a = 2 * std::numbers::pi * i / n;
    m.positions.push_back({std::cos(a) + d(rng), std::sin(a) + d(rng), d(rng)});
  }
  m.positions.push_back({d(rng), d(rng), 1.2});
  m.positions.push_back({d(rng), d(rng), -0.8});
  const Index top = n, bottom = n + 1;
  for (int i = 0; i < n; ++i) {
    const Index a = i, b = (i + 1) % n;
    m.triangles.push_back({a, b, top});
    m.triangles.push_back({b, a, bottom});
  }
  return m;
}

/// An m x n torus grid split along diagonals: every vertex regular (valence 6).
TriangleMesh regularTorus(int m, int n) {
  TriangleMesh mesh;
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < n; ++j) {
      const double u = 2 * std::numbers::pi * i / m, v = 2 * std::numbers::pi * j / n;
      mesh.positions.push_back({(2 + 0.7 * std::cos(v)) * std::cos(u), (2 + 0.7 * std::cos(v)) * std::sin(u),
                                0.7 * std::sin(v) + 0.05 * std::cos(3 * u)});
    }
  auto id = [&](int i, int j) { return static_cast<Index>(((i + m) % m) * n + (j + n) % n); };
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < n; ++j) {
      mesh.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      mesh.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  return mesh;
}

TEST(OsdReference, DyadicGridLayout) {
  EXPECT_EQ(verify::dyadicGridSize(0), 3u);
  EXPECT_EQ(verify::dyadicGridSize(1), 6u);
  EXPECT_EQ(verify::dyadicGridSize(3), 45u);
  const auto uv = verify::dyadicGridCoords(1);
  ASSERT_EQ(uv.size(), 6u);
  EXPECT_EQ(uv[0], Vec2d(0.0, 0.0));
  EXPECT_EQ(uv[1], Vec2d(0.5, 0.0));
  EXPECT_EQ(uv[2], Vec2d(1.0, 0.0));
  EXPECT_EQ(uv[3], Vec2d(0.0, 0.5));
  EXPECT_EQ(uv[4], Vec2d(0.5, 0.5));
  EXPECT_EQ(uv[5], Vec2d(0.0, 1.0));
}

/// Corner (u, v) = (0,0), (1,0), (0,1) of face f is its corner a0, a1, a2: Bfr there equals
/// Far's limit position of that vertex (exact for every valence).
TEST(OsdReference, BfrCornersAreOurCornerOrder) {
  const TriangleMesh mesh = bipyramid(7, 1);
  auto reference = verify::OsdReference::build(mesh);
  ASSERT_TRUE(reference.ok()) << reference.error().what();
  verify::OsdUniformOptions options;
  options.levels = 0;
  const auto far = reference->refineUniform(options);
  const double tolerance = 1e-12 * boundingBoxDiagonal(mesh);
  const Vec2d corners[3] = {{0, 0}, {1, 0}, {0, 1}};
  for (Index f = 0; f < mesh.triangles.size(); ++f) {
    std::vector<verify::LimitSample> samples(3);
    ASSERT_TRUE(reference->sampleFace(f, corners, samples));
    for (int k = 0; k < 3; ++k)
      EXPECT_LE(glm::length(samples[k].position - far.limitPositions[mesh.triangles[f][k]]), tolerance)
          << "face " << f << " corner " << k;
  }
}

struct Accuracy {
  double regular = 0.0, irregular = 0.0;  // max |Bfr - exact| / diagonal
};

/// Bfr at the dyadic points of level `level` of every base face against the exact limit
/// positions of Far's level-`level` vertices at those points.
Accuracy measureBfr(const TriangleMesh& mesh, int level, int approxLevel) {
  verify::OsdReferenceOptions referenceOptions;
  referenceOptions.bfrApproxLevelSmooth = approxLevel;
  referenceOptions.bfrApproxLevelSharp = approxLevel;
  auto reference = verify::OsdReference::build(mesh, referenceOptions);
  EXPECT_TRUE(reference.ok());
  verify::OsdUniformOptions options;
  options.levels = level;
  options.dyadicGrid = true;
  const auto far = reference->refineUniform(options);
  const auto uv = verify::dyadicGridCoords(level);
  const std::size_t gridSize = uv.size();
  EXPECT_EQ(far.dyadicGridVertices.size(), mesh.triangles.size() * gridSize);

  std::vector<int> valence(mesh.positions.size(), 0);
  for (const auto& t : mesh.triangles)
    for (Index v : t) ++valence[v];
  const double diag = boundingBoxDiagonal(mesh);
  Accuracy accuracy;
  std::vector<verify::LimitSample> samples(gridSize);
  for (Index f = 0; f < mesh.triangles.size(); ++f) {
    EXPECT_TRUE(reference->sampleFace(f, uv, samples));
    const auto& t = mesh.triangles[f];
    const bool regular = valence[t[0]] == 6 && valence[t[1]] == 6 && valence[t[2]] == 6;
    double& worst = regular ? accuracy.regular : accuracy.irregular;
    for (std::size_t i = 0; i < gridSize; ++i) {
      const Index v = far.dyadicGridVertices[f * gridSize + i];
      EXPECT_NE(v, loopbound::kInvalidIndex);
      worst = std::max(worst, glm::length(samples[i].position - far.limitPositions[v]) / diag);
    }
  }
  return accuracy;
}

TEST(OsdReference, BfrIsExactOnRegularFaces) {
  const Accuracy a = measureBfr(regularTorus(8, 6), 4, verify::kBfrMaxApproxLevel);
  std::printf("  regular torus: max |Bfr - exact limit| / diag = %.2e\n", a.regular);
  EXPECT_LE(a.regular, 1e-12);
  EXPECT_EQ(a.irregular, 0.0);  // there are no irregular faces
}

TEST(OsdReference, BfrAccuracyOnIrregularFaces) {
  // Documented in osd_reference.h: Bfr refines adaptively approxLevel times around an
  // extraordinary vertex and closes the remaining corner region (parameter distance below
  // 2^-approxLevel from the vertex) with a Gregory triangle; everywhere else its sub-patches
  // are exact box splines. The level-5 dyadic points are therefore exact at approx level 10
  // (rounding only), while the default level 2 puts many of them into Gregory regions.
  double worstMax = 0.0, worstDefault = 0.0;
  for (int n : {3, 4, 5, 7, 8, 12}) {
    const TriangleMesh mesh = bipyramid(n, 100 + n);
    const Accuracy atMax = measureBfr(mesh, 5, verify::kBfrMaxApproxLevel);
    const Accuracy atDefault = measureBfr(mesh, 5, 2);
    std::printf("  valence %2d: max |Bfr - exact| / diag: approx level 10: %.2e, approx level 2: %.2e\n", n,
                atMax.irregular, atDefault.irregular);
    worstMax = std::max(worstMax, atMax.irregular);
    worstDefault = std::max(worstDefault, atDefault.irregular);
    // Raising the approximation level must help (the reason the reference raises it).
    EXPECT_LE(atMax.irregular, atDefault.irregular);
  }
  EXPECT_LE(worstMax, 1e-12);
  EXPECT_GT(worstDefault, 1e-6);  // the default approximation is visibly inexact
}

/// Bfr's error inside its Gregory regions, measured exactly: with approximation level k the
/// Gregory region of an extraordinary corner is the corner sub-triangle of level k, which
/// contains dyadic points of level k + 1; those are compared with Far's exact limit points.
/// The decay per level is what osd_reference.h extrapolates to the maximum level 10.
TEST(OsdReference, BfrGregoryRegionErrorDecays) {
  for (int n : {3, 5, 8, 12}) {
    const TriangleMesh mesh = bipyramid(n, 200 + n);
    std::printf("  valence %2d: max |Bfr - exact| / diag by approx level:", n);
    double previous = INFINITY, ratio = 0.0;
    for (int k = 1; k <= 5; ++k) {
      const double error = measureBfr(mesh, k + 1, k).irregular;
      std::printf(" %d: %.2e", k, error);
      EXPECT_LT(error, previous) << "valence " << n << " approx level " << k;
      ratio = error / previous;
      previous = error;
    }
    // Geometric decay (about the subdominant eigenvalue per level) extrapolated to level 10.
    std::printf("; x%.2f per level, extrapolated to level %d: %.1e\n", ratio, verify::kBfrMaxApproxLevel,
                previous * std::pow(ratio, verify::kBfrMaxApproxLevel - 5));
  }
}

TEST(OsdReference, IsBfrExactFlagsOnlyGregoryCorners) {
  const TriangleMesh mesh = bipyramid(7, 9);  // face (a, b, top): a, b valence 4, top valence 7
  auto reference = verify::OsdReference::build(mesh);
  ASSERT_TRUE(reference.ok());
  const double r = std::ldexp(1.0, -verify::kBfrMaxApproxLevel);
  EXPECT_TRUE(reference->isBfrExact(0, 0.3, 0.3));
  EXPECT_FALSE(reference->isBfrExact(0, 0.3 * r, 0.3 * r));        // at a0 (valence 4)
  EXPECT_FALSE(reference->isBfrExact(0, 1.0 - 0.5 * r, 0.2 * r));  // at a1 (valence 4)
  EXPECT_FALSE(reference->isBfrExact(0, 0.2 * r, 1.0 - 0.5 * r));  // at a2 (valence 7)
  EXPECT_TRUE(reference->isBfrExact(0, 2.0 * r, 0.0));
  const TriangleMesh torus = regularTorus(6, 6);
  auto regular = verify::OsdReference::build(torus);
  ASSERT_TRUE(regular.ok());
  EXPECT_TRUE(regular->isBfrExact(0, 0.0, 0.0));  // every vertex regular

  // Open mesh (issue 5 will verify against it): boundary vertices count as irregular, and
  // the exact dyadic grid is complete on every face.
  TriangleMesh open = regularTorus(6, 6);
  open.triangles.erase(open.triangles.begin());  // face (0, 6, 7): its corners are now on the boundary
  auto openReference = verify::OsdReference::build(open);
  ASSERT_TRUE(openReference.ok());
  const Index faceAtVertex0 = 0;  // was face 1: (0, 7, 1)
  ASSERT_EQ(open.triangles[faceAtVertex0][0], 0u);
  EXPECT_FALSE(openReference->isBfrExact(faceAtVertex0, 0.0, 0.0));
  verify::OsdUniformOptions gridOptions;
  gridOptions.levels = 3;
  gridOptions.dyadicGrid = true;
  const auto grid = openReference->refineUniform(gridOptions);
  EXPECT_EQ(std::count(grid.dyadicGridVertices.begin(), grid.dyadicGridVertices.end(), loopbound::kInvalidIndex), 0);
  EXPECT_EQ(grid.levels.back().mesh.triangles.size(), open.triangles.size() * 64);
}

/// Dyadic structure vs our child convention: our level-1 midpoint of side k of face f is at
/// (1/2, 0), (1/2, 1/2), (0, 1/2) for k = 0, 1, 2; at the limit it is Bfr's point there.
TEST(OsdReference, MidpointsMatchOurChildConvention) {
  const TriangleMesh mesh = regularTorus(6, 6);
  loopbound::subdiv::UniformOptions options;
  options.levels = 1;
  auto ours = loopbound::subdiv::refineUniform(mesh, options);
  ASSERT_TRUE(ours.ok());
  auto reference = verify::OsdReference::build(mesh);
  ASSERT_TRUE(reference.ok());
  const double tolerance = 1e-12 * boundingBoxDiagonal(mesh);
  const Vec2d at[3] = {{0.5, 0.0}, {0.5, 0.5}, {0.0, 0.5}};
  for (Index f = 0; f < mesh.triangles.size(); ++f) {
    std::vector<verify::LimitSample> samples(3);
    ASSERT_TRUE(reference->sampleFace(f, at, samples));
    const loopbound::Triangle& middle = ours->triangles[4 * f + 3];  // (m12, m20, m01)
    EXPECT_LE(glm::length(samples[0].position - ours->positions[middle[2]]), tolerance);
    EXPECT_LE(glm::length(samples[1].position - ours->positions[middle[0]]), tolerance);
    EXPECT_LE(glm::length(samples[2].position - ours->positions[middle[1]]), tolerance);
  }
}

TEST(OsdReference, DerivativesMatchFiniteDifferences) {
  const TriangleMesh mesh = bipyramid(5, 7);
  auto reference = verify::OsdReference::build(mesh);
  ASSERT_TRUE(reference.ok());
  const double h = 1e-5, diag = boundingBoxDiagonal(mesh);
  for (Index f = 0; f < mesh.triangles.size(); ++f) {
    const double u = 0.3, v = 0.25;
    const auto s = reference->evaluate(f, u, v);
    const Vec3d du = (reference->evaluate(f, u + h, v).position - reference->evaluate(f, u - h, v).position) / (2 * h);
    const Vec3d dv = (reference->evaluate(f, u, v + h).position - reference->evaluate(f, u, v - h).position) / (2 * h);
    EXPECT_LE(glm::length(s.du - du), 1e-6 * diag) << "face " << f;
    EXPECT_LE(glm::length(s.dv - dv), 1e-6 * diag) << "face " << f;
  }
}

// searchNearLimitPoints: for a target off the surface along the normal at a known limit
// point, it must find a limit point about that far away (the offset is small against the
// curvature radius, so the foot point is the nearest one), starting from elsewhere in the
// domain; its result must be a limit point (re-evaluated) and inside the domain.
TEST(OsdReference, SearchFindsTheFootPointOfAnOffsetTarget) {
  const TriangleMesh mesh = bipyramid(7, 3);
  auto reference = verify::OsdReference::build(mesh);
  ASSERT_TRUE(reference.ok());
  const double diag = boundingBoxDiagonal(mesh), offset = 1e-3 * diag;
  const std::array<Vec2d, 3> domain{Vec2d(0.25, 0.0), Vec2d(0.5, 0.0), Vec2d(0.25, 0.25)};
  const std::array<Vec2d, 4> foot{Vec2d(0.3, 0.1), Vec2d(0.45, 0.02), Vec2d(0.26, 0.2), Vec2d(0.375, 0.0)};
  for (Index f = 0; f < mesh.triangles.size(); ++f) {
    std::vector<verify::NearPointQuery> queries;
    for (const Vec2d& uv : foot) {
      const auto s = reference->evaluate(f, uv.x, uv.y);
      const Vec3d normal = glm::normalize(glm::cross(s.du, s.dv));
      queries.push_back({domain, domain[2], s.position + offset * normal});  // start at a far corner
    }
    std::vector<verify::NearLimitPoint> found(queries.size());
    ASSERT_TRUE(reference->searchNearLimitPoints(f, queries, found));
    for (std::size_t q = 0; q < queries.size(); ++q) {
      SCOPED_TRACE("face " + std::to_string(f) + " query " + std::to_string(q));
      EXPECT_TRUE(found[q].exact);
      EXPECT_NEAR(found[q].distance, offset, 1e-3 * offset);
      EXPECT_LE(glm::length(found[q].uv - foot[q]), 1e-3);
      const auto again = reference->evaluate(f, found[q].uv.x, found[q].uv.y);
      EXPECT_LE(glm::length(again.position - found[q].position), 1e-15 * diag);
      EXPECT_GE(found[q].uv.x, 0.25 - 1e-15);
      EXPECT_GE(found[q].uv.y, -1e-15);
      EXPECT_LE(found[q].uv.x + found[q].uv.y, 0.5 + 1e-15);
    }
  }
}

/// data/pole_32.obj (two poles of valence 32 whose faces have no other extraordinary corner)
/// and its OpenSubdiv reference: visit(mesh, reference, face, patch, diagonal) on each of the
/// 64 faces around the poles. Returns how many were visited.
template <class Visit>
int forEachPoleFace(const Visit& visit) {
  auto mesh = loopbound::readMesh(std::string(LOOPBOUND_DATA_DIR) + "/pole_32.obj");
  EXPECT_TRUE(mesh.ok()) << (mesh.ok() ? "" : mesh.error().what());
  if (!mesh) return 0;
  auto reference = verify::OsdReference::build(*mesh);
  auto topology = loopbound::MeshTopology::build(*mesh);
  EXPECT_TRUE(reference.ok() && topology.ok());
  if (!reference || !topology) return 0;
  const double diag = boundingBoxDiagonal(*mesh);
  int visited = 0;
  for (Index f = 0; f < mesh->triangles.size(); ++f) {
    loopbound::bounds::PatchIndices patch;
    if (loopbound::bounds::extractPatch(*topology, f, patch) != loopbound::bounds::PatchStatus::Ok ||
        patch.valence != 32)
      continue;
    SCOPED_TRACE("face " + std::to_string(f));
    visit(*mesh, *reference, f, patch, diag);
    ++visited;
  }
  return visited;
}

// A limit point deep in Bfr's Gregory corner of a valence-32 pole (parameter 2^-11 from it,
// inside the 2^-10 corner): the search must still return an exact limit point at it, found
// on the finer mesh. The target comes from our own exact evaluation (the patch's corner
// child taken 11 times, then the limit mask at its second corner), independent of Bfr.
TEST(OsdReference, SearchIsExactInsideGregoryCorners) {
  constexpr int kSteps = 11;
  const double t = std::ldexp(1.0, -kSteps);
  const int tested = forEachPoleFace([&](const TriangleMesh& mesh, const verify::OsdReference& reference, Index f,
                                         const loopbound::bounds::PatchIndices& patch, double diag) {
    const auto& stencils = loopbound::bounds::PatchStencils::forValence(patch.valence);
    std::vector<Vec3d> net(patch.numControlPoints()), child(patch.numControlPoints());
    for (int i = 0; i < patch.numControlPoints(); ++i) net[i] = mesh.positions[patch.vertices[i]];
    {
      // At the pole itself: Far's limit of the vertex, which is our limit mask's value.
      std::array<double, 3> atPole{};
      atPole[patch.rotation] = 1.0;
      Vec3d pole(0.0);
      ASSERT_TRUE(reference.exactLimitPosition(f, Vec2d(atPole[1], atPole[2]), pole));
      EXPECT_LE(glm::length(pole - stencils.cornerLimit(0, net.data())), 1e-12 * diag);
    }
    for (int k = 0; k < kSteps; ++k) {
      stencils.childNet(0, net.data(), child.data());  // the corner child at the pole (canonical v0)
      std::swap(net, child);
    }
    // Corner v1 of that sub-patch: weight 1 - t on the pole (face corner r = rotation), t on
    // the next corner; in the face's (u, v) the weights of corners a1 and a2.
    const Vec3d onSurface = stencils.cornerLimit(1, net.data());
    std::array<double, 3> weight{};
    weight[patch.rotation] = 1.0 - t;
    weight[(patch.rotation + 1) % 3] = t;
    const Vec2d uv(weight[1], weight[2]);
    ASSERT_FALSE(reference.isBfrExact(f, uv.x, uv.y));
    // The limit position at that parameter, from the finer mesh: our value to rounding.
    Vec3d exact(0.0);
    ASSERT_TRUE(reference.exactLimitPosition(f, uv, exact));
    EXPECT_LE(glm::length(exact - onSurface), 1e-12 * diag);
    // Closer to the pole than the finer mesh's own corner region (2^-12): no exact value.
    Vec3d none(0.0);
    std::array<double, 3> deeper{};
    deeper[patch.rotation] = 1.0 - std::ldexp(1.0, -13);
    deeper[(patch.rotation + 1) % 3] = std::ldexp(1.0, -13);
    EXPECT_FALSE(reference.exactLimitPosition(f, Vec2d(deeper[1], deeper[2]), none));
    const std::array<Vec2d, 3> domain{Vec2d(0.0, 0.0), Vec2d(1.0, 0.0), Vec2d(0.0, 1.0)};
    const std::vector<verify::NearPointQuery> queries{{domain, Vec2d(1.0 / 3.0, 1.0 / 3.0), onSurface}};
    std::vector<verify::NearLimitPoint> found(1);
    ASSERT_TRUE(reference.searchNearLimitPoints(f, queries, found));
    EXPECT_TRUE(found[0].exact);
    EXPECT_LE(found[0].distance, 1e-9 * diag);
    EXPECT_LE(glm::length(found[0].uv - uv), 1e-6);
  });
  EXPECT_EQ(tested, 64);  // 32 faces around each pole
}

TEST(OsdReference, SearchEndingOnAnExtraordinaryCornerIsExact) {
  // A target beyond a pole corner of the domain (outward from the face, in the plane of its
  // corners): the nearest point of the domain is that corner, where the search ends,
  // projected onto it, and where neither Bfr nor the finer mesh is exact. The point met is
  // the corner's vertex limit, so the result must be exact, at the target's distance from it.
  // (On koala.obj at 0.2% a thin triangle's sample had its nearest limit point there.)
  const std::array<Vec2d, 3> domain{Vec2d(0.0, 0.0), Vec2d(1.0, 0.0), Vec2d(0.0, 1.0)};
  const int tested = forEachPoleFace([&](const TriangleMesh&, const verify::OsdReference& reference, Index f,
                                         const loopbound::bounds::PatchIndices& patch, double diag) {
    std::array<double, 3> atPole{};
    atPole[patch.rotation] = 1.0;
    const Vec2d poleUv(atPole[1], atPole[2]);
    Vec3d pole(0.0);
    ASSERT_TRUE(reference.exactLimitPosition(f, poleUv, pole));
    ASSERT_FALSE(reference.isBfrExact(f, poleUv.x, poleUv.y));
    Vec3d centre(0.0);
    for (const Vec2d& corner : domain) centre += reference.evaluate(f, corner.x, corner.y).position / 3.0;
    const Vec3d target = pole + 0.05 * (pole - centre);
    const std::vector<verify::NearPointQuery> queries{{domain, Vec2d(1.0 / 3.0, 1.0 / 3.0), target}};
    std::vector<verify::NearLimitPoint> found(1);
    ASSERT_TRUE(reference.searchNearLimitPoints(f, queries, found));
    EXPECT_TRUE(found[0].exact);
    EXPECT_LE(found[0].distance, glm::length(target - pole) * (1.0 + 1e-12) + 1e-12 * diag);
  });
  EXPECT_EQ(tested, 64);
}

// The same with tags: data/open/cube_sharp.obj (sharp edges, tagged corners) has the flat
// cube as its limit, so a point of a face near a cube corner is a limit point; 0.001 from
// the corner it lies in Bfr's corner region there (tagged vertices are irregular for Bfr).
// The finer mesh must carry the tags (decayed by Far) or its limit would not be the cube.
TEST(OsdReference, SearchIsExactInsideGregoryCornersOfTaggedVertices) {
  auto mesh = loopbound::readMesh(std::string(LOOPBOUND_DATA_DIR) + "/open/cube_sharp.obj");
  ASSERT_TRUE(mesh.ok()) << mesh.error().what();
  ASSERT_FALSE(mesh->tags.empty());
  auto reference = verify::OsdReference::build(*mesh);
  ASSERT_TRUE(reference.ok());
  int tested = 0;
  for (Index f = 0; f < mesh->triangles.size(); ++f) {
    // Faces (centre, corner a1, corner a2): the point near a1, towards a2 and a little towards
    // the centre, in the face's plane.
    const auto& t = mesh->triangles[f];
    const Vec3d centre = mesh->positions[t[0]], corner = mesh->positions[t[1]], along = mesh->positions[t[2]];
    const Vec3d direction = glm::normalize(glm::normalize(along - corner) + 0.2 * glm::normalize(centre - corner));
    const Vec3d onSurface = corner + 0.001 * direction;
    const std::array<Vec2d, 3> domain{Vec2d(0.0, 0.0), Vec2d(1.0, 0.0), Vec2d(0.0, 1.0)};
    const std::vector<verify::NearPointQuery> queries{{domain, Vec2d(0.5, 0.25), onSurface}};
    std::vector<verify::NearLimitPoint> found(1);
    ASSERT_TRUE(reference->searchNearLimitPoints(f, queries, found));
    SCOPED_TRACE("face " + std::to_string(f));
    // The tagged corner itself (three infinitely sharp edges and a corner tag): Far's vertex
    // limit, which is the cube's corner (FarVertexLimitIsTrustedOnlyWhereItIsTheLimit).
    Vec3d atCorner(0.0);
    EXPECT_TRUE(reference->exactLimitPosition(f, Vec2d(1.0, 0.0), atCorner));
    EXPECT_LE(glm::length(atCorner - corner), 1e-12);
    EXPECT_TRUE(found[0].exact);
    EXPECT_GT(found[0].uv.x, 0.99);                                      // near a1 = (1, 0) ...
    EXPECT_FALSE(reference->isBfrExact(f, found[0].uv.x, found[0].uv.y));  // ... in its corner region
    EXPECT_LE(found[0].distance, 1e-9);
    ++tested;
  }
  EXPECT_EQ(tested, 24);
}

// exactLimitPosition at a face corner takes Far's vertex limit only where its masks give the
// limit: at smooth, crease and corner vertices, and at a semi-sharp tag once it has decayed
// (two Far steps for sharpness 1.5), not at a dart (one infinitely sharp edge: Far takes the
// smooth mask, which is not the limit of the dart's rules). An octahedron with the tags that
// make each kind. Every value it gives must be the limit point that loopbound's refiner
// (its own crease rules and eigenvectors, refine/feature_patches.cpp) puts at that corner.
TEST(OsdReference, FarVertexLimitIsTrustedOnlyWhereItIsTheLimit) {
  TriangleMesh mesh;
  mesh.positions = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  mesh.triangles = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4}, {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  // Vertex 4: a crease (edges 0-4 and 4-1 infinitely sharp); 0 and 1: darts (one sharp edge
  // each); 2: next to the semi-sharp edge 2-5, and so is 5; 3: smooth.
  mesh.tags.creases = {{0, 4, 10.0f}, {4, 1, 10.0f}, {2, 5, 1.5f}};
  auto reference = verify::OsdReference::build(mesh);
  ASSERT_TRUE(reference.ok()) << reference.error().what();
  const std::array<bool, 6> trusted{true, true, true, true, true, true};
  // loopbound's limit point at every input face corner: the output vertex there.
  loopbound::Expected<loopbound::refine::AdaptiveRefiner> refiner = loopbound::refine::AdaptiveRefiner::build(mesh);
  ASSERT_TRUE(refiner.ok()) << refiner.error().what();
  loopbound::refine::RefineOptions options;
  options.eps = 0.01 * refiner->boundingBoxDiagonal();
  const loopbound::refine::RefineResult refined = refiner->refine(options);
  ASSERT_TRUE(refined.met) << refined.reason;
  const std::array<Vec2d, 3> cornerParam{Vec2d(0.0, 0.0), Vec2d(1.0, 0.0), Vec2d(0.0, 1.0)};
  std::array<std::array<Vec3d, 3>, 8> ours{};
  std::array<std::array<bool, 3>, 8> found{};
  for (std::size_t t = 0; t < refined.mesh.triangles.size(); ++t) {
    const loopbound::refine::TriangleDomain& d = refined.triangleDomain[t];
    for (int i = 0; i < 3; ++i)
      for (int k = 0; k < 3; ++k)
        if (d.uv[i] == cornerParam[k]) {
          ours[d.face][k] = refined.mesh.positions[refined.mesh.triangles[t][i]];
          found[d.face][k] = true;
        }
  }
  std::array<int, 6> checked{};
  for (Index f = 0; f < mesh.triangles.size(); ++f)
    for (int k = 0; k < 3; ++k) {
      const Index v = mesh.triangles[f][k];
      SCOPED_TRACE("face " + std::to_string(f) + " vertex " + std::to_string(v));
      Vec3d at(0.0);
      EXPECT_EQ(reference->exactLimitPosition(f, cornerParam[k], at), trusted[v]);
      ASSERT_TRUE(found[f][k]);
      if (trusted[v]) {
        EXPECT_LT(glm::length(at - ours[f][k]), 1e-12) << at.x << " " << ours[f][k].x;
      }
      ++checked[v];
    }
  for (int v = 0; v < 6; ++v) EXPECT_EQ(checked[v], 4) << v;
}

// OsdUniformResult::limitExact: Far's vertex limit at level L is flagged exact only where it
// is the limit surface. The icosahedron with a chain of semi-sharp edges (4.5: not decayed at
// level 2) and an isolated infinitely sharp edge (two darts). Every flagged vertex agrees with
// the exact limit at its dyadic point (exactLimitPosition: Bfr, which decays the feature), the
// vertices beside the chain too (a vertex's limit depends on its own and its edges' rules
// only); on the chain Far's mask is off by far more (it treats the crease as infinitely
// sharp), which is why verify and the tests take the exact limit there.
TEST(OsdReference, FarLimitIsFlaggedInexactOnUndecayedFeatures) {
  auto mesh = loopbound::readMesh(std::string(LOOPBOUND_DATA_DIR) + "/icosahedron.obj");
  ASSERT_TRUE(mesh.ok()) << mesh.error().what();
  const auto& t = mesh->triangles;
  // A chain of two edges through t[0][1], and one edge of a face far from it.
  mesh->tags.creases = {{t[0][0], t[0][1], 4.5f}, {t[0][1], t[0][2], 4.5f}};
  Index far = 0;
  for (Index f = 0; f < t.size(); ++f)
    if (std::none_of(t[f].begin(), t[f].end(), [&](Index v) { return v == t[0][0] || v == t[0][1] || v == t[0][2]; })) far = f;
  ASSERT_NE(far, 0u);
  mesh->tags.creases.push_back({t[far][0], t[far][1], 10.0f});
  auto reference = verify::OsdReference::build(*mesh);
  ASSERT_TRUE(reference.ok()) << reference.error().what();
  constexpr int kLevel = 2;
  verify::OsdUniformOptions options;
  options.levels = kLevel;
  options.limit = true;
  options.dyadicGrid = true;
  const verify::OsdUniformResult dense = reference->refineUniform(options);
  ASSERT_EQ(dense.limitExact.size(), dense.limitPositions.size());
  const std::vector<Vec2d> uv = verify::dyadicGridCoords(kLevel);
  const double diag = boundingBoxDiagonal(*mesh);
  double worstFlaggedExact = 0.0, worstInexact = 0.0;
  std::size_t exactPoints = 0, inexactPoints = 0;
  for (Index f = 0; f < t.size(); ++f)
    for (std::size_t k = 0; k < uv.size(); ++k) {
      const Index v = dense.dyadicGridVertices[f * uv.size() + k];
      Vec3d exact(0.0);
      ASSERT_TRUE(reference->exactLimitPosition(f, uv[k], exact)) << "face " << f << " point " << k;
      const double error = glm::length(dense.limitPositions[v] - exact) / diag;
      if (dense.limitExact[v]) {
        worstFlaggedExact = std::max(worstFlaggedExact, error);
        ++exactPoints;
      } else {
        worstInexact = std::max(worstInexact, error);
        ++inexactPoints;
      }
    }
  EXPECT_LT(worstFlaggedExact, 1e-12);
  EXPECT_GT(worstInexact, 1e-4);
  // The chain's 2 * 2^L + 1 vertices and the two darts.
  const std::size_t flagged = std::count(dense.limitExact.begin(), dense.limitExact.end(), std::uint8_t{0});
  EXPECT_EQ(flagged, 2u * (1u << kLevel) + 1u + 2u);
  EXPECT_EQ(exactPoints + inexactPoints, t.size() * uv.size());
}

TEST(OsdReference, SamplingIsThreadSafe) {
  const TriangleMesh mesh = bipyramid(9, 3);
  auto reference = verify::OsdReference::build(mesh);
  ASSERT_TRUE(reference.ok());
  const auto uv = verify::dyadicGridCoords(4);
  const std::size_t numFaces = mesh.triangles.size();
  std::vector<verify::LimitSample> serial(numFaces * uv.size()), parallel(numFaces * uv.size());
  for (Index f = 0; f < numFaces; ++f)
    ASSERT_TRUE(reference->sampleFace(f, uv, std::span(serial).subspan(f * uv.size(), uv.size())));
  // A fresh reference so that the parallel run also builds the topology cache concurrently.
  auto fresh = verify::OsdReference::build(mesh);
  ASSERT_TRUE(fresh.ok());
  tbb::parallel_for(std::size_t{0}, numFaces, [&](std::size_t f) {
    fresh->sampleFace(static_cast<Index>(f), uv, std::span(parallel).subspan(f * uv.size(), uv.size()));
  });
  for (std::size_t i = 0; i < serial.size(); ++i) ASSERT_EQ(serial[i].position, parallel[i].position) << i;
}

}  // namespace
