// Uniform Loop refinement against OpenSubdiv Far (issue 2): refined and limit positions and
// limit normals at levels 1..4 to 1e-12 of the bounding-box diagonal, with the exact vertex
// correspondence of verify::compareUniformWithOsd; the numbering convention of uniform.h;
// and the refusals (boundaries, tags, broken topology) as InputErrors.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <numbers>
#include <random>
#include <string>

#include "normals_test_util.h"
#include "osd_compare_util.h"
#include "loopbound/mesh/io.h"
#include "loopbound/subdiv/uniform.h"
#include "loopbound/verify/osd_reference.h"

namespace {

using loopbound::Index;
using loopbound::TriangleMesh;
using loopbound::Vec3d;
namespace subdiv = loopbound::subdiv;
namespace verify = loopbound::verify;

constexpr double kRelativeTolerance = 1e-12;

double boundingBoxDiagonal(const TriangleMesh& mesh) { return loopbound::boundingBoxDiagonal(mesh.positions); }

/// Moves every vertex by up to `amount` * diagonal in each coordinate (fixed seed), so that
/// no symmetry can hide a wrong weight.
TriangleMesh perturbed(TriangleMesh mesh, double amount, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> d(-amount, amount);
  const double diag = boundingBoxDiagonal(mesh);
  for (Vec3d& p : mesh.positions) p += diag * Vec3d(d(rng), d(rng), d(rng));
  return mesh;
}

TriangleMesh tetrahedron() {
  TriangleMesh m;
  m.positions = {{1, 1, 1}, {1, -1, -1}, {-1, 1, -1}, {-1, -1, 1}};
  m.triangles = {{0, 1, 2}, {0, 2, 3}, {0, 3, 1}, {1, 3, 2}};
  return m;
}

TriangleMesh octahedron() {
  TriangleMesh m;
  m.positions = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  m.triangles = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4}, {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  return m;
}

TriangleMesh icosahedron() {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  TriangleMesh m;
  m.positions = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0}, {0, -1, t}, {0, 1, t},
                 {0, -1, -t}, {0, 1, -t}, {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  m.triangles = {{0, 11, 5}, {0, 5, 1}, {0, 1, 7}, {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                 {11, 10, 2}, {10, 7, 6}, {7, 1, 8}, {3, 9, 4}, {3, 4, 2}, {3, 2, 6}, {3, 6, 8},
                 {3, 8, 9}, {4, 9, 5}, {2, 4, 11}, {6, 2, 10}, {8, 6, 7}, {9, 8, 1}};
  return m;
}

/// An m x n grid on a torus, each quad split along its diagonal: every vertex valence 6.
TriangleMesh torus(int m, int n) {
  TriangleMesh mesh;
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < n; ++j) {
      const double u = 2 * std::numbers::pi * i / m, v = 2 * std::numbers::pi * j / n;
      mesh.positions.push_back({(2 + 0.7 * std::cos(v)) * std::cos(u), (2 + 0.7 * std::cos(v)) * std::sin(u),
                                0.7 * std::sin(v)});
    }
  auto id = [&](int i, int j) { return static_cast<Index>(((i + m) % m) * n + (j + n) % n); };
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < n; ++j) {
      mesh.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      mesh.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  return mesh;
}

/// Double pyramid over an n-gon: two poles of valence n, equator vertices of valence 4.
TriangleMesh bipyramid(int n) {
  TriangleMesh m;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * std::numbers::pi * i / n;
    m.positions.push_back({std::cos(a), std::sin(a), 0.0});
  }
  const Index top = n, bottom = n + 1;
  m.positions.push_back({0, 0, 1.2});
  m.positions.push_back({0, 0, -0.8});
  for (int i = 0; i < n; ++i) {
    const Index a = i, b = (i + 1) % n;
    m.triangles.push_back({a, b, top});
    m.triangles.push_back({b, a, bottom});
  }
  return m;
}

/// Synthetic meshes are well conditioned: their unit normals must match Far's too.
void expectMatchesOpenSubdiv(const TriangleMesh& mesh, int maxLevel, const std::string& name) {
  loopbound::testing::expectMatchesOpenSubdiv(mesh, maxLevel, name, /*checkUnitNormals=*/true);
}

TEST(Uniform, MatchesOpenSubdivOnPlatonicSolids) {
  expectMatchesOpenSubdiv(perturbed(tetrahedron(), 0.05, 1), 4, "tetrahedron");
  expectMatchesOpenSubdiv(perturbed(octahedron(), 0.05, 2), 4, "octahedron");
  expectMatchesOpenSubdiv(perturbed(icosahedron(), 0.05, 3), 4, "icosahedron");
}

TEST(Uniform, MatchesOpenSubdivOnTorus) {
  expectMatchesOpenSubdiv(perturbed(torus(8, 6), 0.02, 4), 4, "torus 8x6");
}

TEST(Uniform, MatchesOpenSubdivForValences3To12) {
  for (int n = 3; n <= 12; ++n)
    expectMatchesOpenSubdiv(perturbed(bipyramid(n), 0.03, 10 + n), 4, "bipyramid valence " + std::to_string(n));
}

TEST(Uniform, UnusedVerticesStayWhereTheyAreAsInOpenSubdiv) {
  TriangleMesh mesh = perturbed(octahedron(), 0.05, 8);
  mesh.positions.push_back({5.0, 5.0, 5.0});  // referenced by no face
  expectMatchesOpenSubdiv(mesh, 3, "octahedron + unused vertex");
  auto refined = subdiv::refineUniform(mesh, {});
  ASSERT_TRUE(refined.ok());
  EXPECT_EQ(refined->positions[6], Vec3d(5.0, 5.0, 5.0));
}

TEST(Uniform, MatchesOpenSubdivOnBundledData) {
  const std::filesystem::path dir = LOOPBOUND_DATA_DIR;
  if (!std::filesystem::is_directory(dir)) GTEST_SKIP() << dir << " is missing";
  int tested = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    if (entry.path().extension() != ".obj") continue;
    auto mesh = loopbound::readMesh(entry.path());
    ASSERT_TRUE(mesh.ok()) << mesh.error().what();
    if (!mesh->tags.empty()) continue;  // creases/corners: tests/test_creases.cpp
    // Closed meshes only: ours refuses boundaries (issue 5), which the probe reports.
    if (!subdiv::subdivideOnce(*mesh).ok()) continue;
    const int levels = mesh->triangles.size() > 5000 ? 2 : mesh->triangles.size() > 1000 ? 3 : 4;
    expectMatchesOpenSubdiv(*mesh, levels, entry.path().filename().string());
    ++tested;
  }
  if (tested == 0) GTEST_SKIP() << "no closed untagged meshes in " << dir;
}

/// Fan of k triangles around a boundary vertex 0 (a half disc): vertex 0 has k faces.
TriangleMesh halfDisc(int k) {
  TriangleMesh m;
  m.positions.push_back({0.0, 0.0, 0.2});
  for (int i = 0; i <= k; ++i) {
    const double a = std::numbers::pi * i / k;
    m.positions.push_back({std::cos(a), std::sin(a), 0.1 * std::cos(3 * a)});
  }
  for (int i = 1; i <= k; ++i) m.triangles.push_back({0, static_cast<Index>(i), static_cast<Index>(i + 1)});
  return m;
}

/// An m x n grid with diagonals over [0,1]^2, gently curved: boundary vertices with 1..3 faces.
TriangleMesh grid(int m, int n) {
  TriangleMesh mesh;
  for (int i = 0; i <= m; ++i)
    for (int j = 0; j <= n; ++j) {
      const double x = double(i) / m, y = double(j) / n;
      mesh.positions.push_back({x, y, 0.3 * x * x - 0.2 * x * y + 0.1 * y * y});
    }
  auto id = [&](int i, int j) { return static_cast<Index>(i * (n + 1) + j); };
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < n; ++j) {
      mesh.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      mesh.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  return mesh;
}

void expectOpenMatchesOpenSubdiv(const TriangleMesh& mesh, int maxLevel, const std::string& name) {
  subdiv::StepOptions refuse;
  EXPECT_FALSE(subdiv::subdivideOnce(mesh, refuse).ok()) << name << ": boundaries are refused by default";
  expectMatchesOpenSubdiv(mesh, maxLevel, name);
}

TEST(Uniform, OpenMeshesMatchOpenSubdivWithBoundaryRules) {
  TriangleMesh open = perturbed(octahedron(), 0.05, 20);
  open.triangles.pop_back();
  expectOpenMatchesOpenSubdiv(open, 4, "octahedron minus a face");
  TriangleMesh single;
  single.positions = {{0, 0, 0}, {1, 0, 0.1}, {0.2, 1, -0.1}};
  single.triangles = {{0, 1, 2}};
  expectOpenMatchesOpenSubdiv(single, 4, "single triangle");
  for (int k = 2; k <= 7; ++k)
    expectOpenMatchesOpenSubdiv(perturbed(halfDisc(k), 0.02, 30 + k), 4, "half disc, boundary vertex with " +
                                                                              std::to_string(k) + " faces");
  expectOpenMatchesOpenSubdiv(perturbed(grid(4, 3), 0.02, 40), 4, "grid 4x3");
  TriangleMesh pyramid = perturbed(bipyramid(9), 0.03, 41);  // drop the bottom half: open base
  pyramid.triangles.erase(std::remove_if(pyramid.triangles.begin(), pyramid.triangles.end(),
                                         [](const loopbound::Triangle& t) { return t[2] == 10; }),
                          pyramid.triangles.end());
  expectOpenMatchesOpenSubdiv(pyramid, 4, "open pyramid, apex valence 9");
}

TEST(Uniform, OpenBundledDataMatchesOpenSubdiv) {
  const std::filesystem::path dir = std::filesystem::path(LOOPBOUND_DATA_DIR) / "open";
  if (!std::filesystem::is_directory(dir)) GTEST_SKIP() << dir << " is missing";
  int tested = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    if (entry.path().extension() != ".obj") continue;
    auto mesh = loopbound::readMesh(entry.path());
    ASSERT_TRUE(mesh.ok()) << mesh.error().what();
    if (!mesh->tags.empty()) continue;  // creases/corners: tests/test_creases.cpp
    expectMatchesOpenSubdiv(*mesh, mesh->triangles.size() > 2000 ? 3 : 4, "open/" + entry.path().filename().string());
    ++tested;
  }
  if (tested == 0) GTEST_SKIP() << "no untagged meshes in " << dir;
}

TEST(Uniform, NumberingConvention) {
  const TriangleMesh mesh = perturbed(icosahedron(), 0.05, 5);
  auto step = subdiv::subdivideOnce(mesh);
  ASSERT_TRUE(step.ok()) << step.error().what();
  const Index numVertices = static_cast<Index>(mesh.positions.size());
  ASSERT_EQ(step->parentVertices, numVertices);
  ASSERT_EQ(step->edgeVertices.size(), 30u);
  ASSERT_EQ(step->child.positions.size(), numVertices + 30u);
  ASSERT_EQ(step->child.triangles.size(), 4 * mesh.triangles.size());
  auto midpoint = [&](Index a, Index b) {
    for (Index e = 0; e < step->edgeVertices.size(); ++e) {
      const auto [p, q] = step->edgeVertices[e];
      if ((p == a && q == b) || (p == b && q == a)) return numVertices + e;
    }
    ADD_FAILURE() << "no edge (" << a << ", " << b << ")";
    return loopbound::kInvalidIndex;
  };
  // Edges in order of first appearance: face 0's sides are edges 0, 1, 2.
  EXPECT_EQ(midpoint(mesh.triangles[0][0], mesh.triangles[0][1]), numVertices + 0);
  EXPECT_EQ(midpoint(mesh.triangles[0][1], mesh.triangles[0][2]), numVertices + 1);
  EXPECT_EQ(midpoint(mesh.triangles[0][2], mesh.triangles[0][0]), numVertices + 2);
  for (Index f = 0; f < mesh.triangles.size(); ++f) {
    const auto [a0, a1, a2] = mesh.triangles[f];
    const Index m01 = midpoint(a0, a1), m12 = midpoint(a1, a2), m20 = midpoint(a2, a0);
    EXPECT_EQ(step->child.triangles[4 * f + 0], (loopbound::Triangle{a0, m01, m20}));
    EXPECT_EQ(step->child.triangles[4 * f + 1], (loopbound::Triangle{m01, a1, m12}));
    EXPECT_EQ(step->child.triangles[4 * f + 2], (loopbound::Triangle{m20, m12, a2}));
    EXPECT_EQ(step->child.triangles[4 * f + 3], (loopbound::Triangle{m12, m20, m01}));
  }
  // Every midpoint is the edge rule of its own edge: 3/8 endpoints + 1/8 opposite vertices.
  for (Index e = 0; e < step->edgeVertices.size(); ++e) {
    const auto [a, b] = step->edgeVertices[e];
    Vec3d opposite(0.0);
    int found = 0;
    for (const auto& t : mesh.triangles)
      for (int k = 0; k < 3; ++k) {
        const Index p = t[k], q = t[(k + 1) % 3];
        if ((p == a && q == b) || (p == b && q == a)) {
          opposite += mesh.positions[t[(k + 2) % 3]];
          ++found;
        }
      }
    ASSERT_EQ(found, 2);
    const Vec3d expected = 0.375 * (mesh.positions[a] + mesh.positions[b]) + 0.125 * opposite;
    EXPECT_LT(glm::length(step->child.positions[numVertices + e] - expected), 1e-15);
  }
}

TEST(Uniform, RefineUniformNumbersLikeRepeatedSteps) {
  const TriangleMesh mesh = perturbed(bipyramid(7), 0.05, 6);
  TriangleMesh chained = mesh;
  for (int level = 1; level <= 3; ++level) {
    auto step = subdiv::subdivideOnce(chained);
    ASSERT_TRUE(step.ok()) << step.error().what();
    chained = std::move(step->child);
    subdiv::UniformOptions options;
    options.levels = level;
    options.projectToLimit = false;
    auto refined = subdiv::refineUniform(mesh, options);
    ASSERT_TRUE(refined.ok()) << refined.error().what();
    EXPECT_EQ(refined->triangles, chained.triangles) << "level " << level;
    EXPECT_EQ(refined->positions, chained.positions) << "level " << level;  // same arithmetic
  }
}

/// StepStencils built on `mesh` against subdivideOnce, bit for bit: every child vertex, on
/// the mesh's own positions and on moved ones (the stencils built once), and a scattered
/// subset in scrambled order (their own indexing). Returns the child vertices compared.
std::size_t expectStepStencilsEqualSteps(const TriangleMesh& mesh, const std::string& name) {
  subdiv::StepOptions options;
  options.allowBoundary = true;
  auto step = subdiv::subdivideOnce(mesh, options);
  EXPECT_TRUE(step.ok()) << name << ": " << step.error().what();
  if (!step) return 0;
  const std::size_t numChild = step->child.positions.size();
  std::vector<Index> all(numChild);
  for (std::size_t i = 0; i < numChild; ++i) all[i] = static_cast<Index>(i);
  auto stencils = subdiv::StepStencils::build(mesh, options, all);
  EXPECT_TRUE(stencils.ok()) << name << ": " << stencils.error().what();
  if (!stencils) return 0;
  EXPECT_EQ(stencils->size(), numChild);
  std::vector<Vec3d> out(numChild);
  auto expectEqual = [&](const std::vector<Vec3d>& expected, const std::string& what) {
    std::size_t differ = 0;
    for (std::size_t i = 0; i < numChild; ++i) differ += out[i] == expected[i] ? 0 : 1;
    EXPECT_EQ(differ, 0u) << name << " (" << what << "): child positions not bit-identical to subdivideOnce";
  };
  stencils->apply(mesh.positions, out);
  expectEqual(step->child.positions, "own positions");
  // Moved positions: the stencils carry no positions, only the rules.
  const TriangleMesh moved = perturbed(mesh, 0.03, 77);
  auto movedStep = subdiv::subdivideOnce(moved, options);
  EXPECT_TRUE(movedStep.ok());
  if (!movedStep) return 0;
  stencils->apply(moved.positions, out);
  expectEqual(movedStep->child.positions, "moved positions");
  // A subset, scrambled.
  std::vector<Index> some;
  for (std::size_t i = numChild; i-- > 0;)
    if (i % 3 != 1) some.push_back(static_cast<Index>(i));
  auto subset = subdiv::StepStencils::build(mesh, options, some);
  EXPECT_TRUE(subset.ok());
  if (!subset) return 0;
  std::vector<Vec3d> part(some.size());
  subset->apply(moved.positions, part);
  std::size_t differ = 0;
  for (std::size_t i = 0; i < some.size(); ++i) differ += part[i] == movedStep->child.positions[some[i]] ? 0 : 1;
  EXPECT_EQ(differ, 0u) << name << " (subset)";
  // Named by their parents (every other edge with its ends swapped): the same points.
  std::vector<subdiv::StepPoint> named(numChild);
  const std::size_t numParent = mesh.positions.size();
  for (std::size_t i = 0; i < numChild; ++i) {
    if (i < numParent) {
      named[i] = {static_cast<Index>(i), loopbound::kInvalidIndex};
    } else {
      const auto [a, b] = step->edgeVertices[i - numParent];
      named[i] = i % 2 == 0 ? subdiv::StepPoint{a, b} : subdiv::StepPoint{b, a};
    }
  }
  auto byName = subdiv::StepStencils::build(mesh, options, named);
  EXPECT_TRUE(byName.ok()) << name << ": " << byName.error().what();
  if (!byName) return 0;
  byName->apply(moved.positions, out);
  expectEqual(movedStep->child.positions, "named by parents");
  return numChild;
}

/// The meshes the step stencils are checked on: closed, open and with an unused vertex; the
/// bundled meshes, untagged and tagged (creases, corners, semi-sharp), and the sharp path's
/// other two ways in: edge-and-corner boundaries, Chaikin's method.
std::vector<std::pair<std::string, TriangleMesh>> stepStencilMeshes() {
  std::vector<std::pair<std::string, TriangleMesh>> meshes;
  meshes.emplace_back("icosahedron", perturbed(icosahedron(), 0.05, 3));
  meshes.emplace_back("bipyramid 11", perturbed(bipyramid(11), 0.05, 4));
  TriangleMesh open = perturbed(octahedron(), 0.05, 20);
  open.triangles.pop_back();
  meshes.emplace_back("octahedron minus a face", std::move(open));
  TriangleMesh isolated = perturbed(tetrahedron(), 0.05, 8);
  isolated.positions.push_back({5.0, 5.0, 5.0});  // used by no face: copied
  meshes.emplace_back("tetrahedron with an unused vertex", std::move(isolated));
  const std::filesystem::path dir = LOOPBOUND_DATA_DIR;
  for (const std::string file : {"demo.obj", "valence_3.obj", "valence_12.obj", "pole_32.obj", "open/disc.obj",
                                 "open/strip.obj", "open/tube.obj", "open/cube_sharp.obj", "open/cube_semisharp.obj"}) {
    auto mesh = loopbound::readMesh(dir / file);
    EXPECT_TRUE(mesh.ok()) << mesh.error().what();
    if (!mesh) continue;
    meshes.emplace_back(file, *mesh);
    if (mesh->tags.creases.empty() && !mesh->tags.corners.empty()) continue;
    TriangleMesh variant = *mesh;
    if (!variant.tags.empty()) {
      variant.tags.creaseMethod = 1;
      meshes.emplace_back(file + " (Chaikin)", std::move(variant));
    } else if (file.starts_with("open/")) {
      variant.tags.interpolateBoundary = 1;
      meshes.emplace_back(file + " (edge and corner)", std::move(variant));
    }
  }
  return meshes;
}

TEST(Uniform, StepStencilsEqualSubdivideOnceBitForBit) {
  std::size_t compared = 0;
  for (const auto& [name, mesh] : stepStencilMeshes()) compared += expectStepStencilsEqualSteps(mesh, name);
  EXPECT_GT(compared, 3000u);  // 3,561 child vertices when written
}

/// StepStencils' terms (appendTerms) and combination bounds on `mesh`, what carries an
/// affine fit of the parents through the step (bounds/transport.h throughLinearStep): the
/// terms are exactly the points apply reads (with some parents NaN, a child is NaN iff a
/// term names one), and at positions far from the origin apply's value is within
/// relativeRounding * max |p| of the terms' sum in extended precision, whose weights sum to
/// 1 within weightSumError and in absolute value to at most absWeightSum. Returns the child
/// vertices checked.
std::size_t expectStepTermsAndBounds(const TriangleMesh& mesh, const std::string& name) {
  subdiv::StepOptions options;
  options.allowBoundary = true;
  auto step = subdiv::subdivideOnce(mesh, options);
  EXPECT_TRUE(step.ok()) << name;
  if (!step) return 0;
  const std::size_t numChild = step->child.positions.size();
  std::vector<Index> all(numChild);
  for (std::size_t i = 0; i < numChild; ++i) all[i] = static_cast<Index>(i);
  auto stencils = subdiv::StepStencils::build(mesh, options, all);
  EXPECT_TRUE(stencils.ok()) << name;
  if (!stencils) return 0;
  const subdiv::StepStencils::CombinationBounds bounds = stencils->combinationBounds();
  EXPECT_GE(bounds.absWeightSum, 1.0) << name;
  EXPECT_LE(bounds.absWeightSum, 1.0 + 1e-13) << name;  // (Loop's rules, the crease rules and their blends are convex)
  EXPECT_LE(bounds.weightSumError, 1e-14) << name;
  EXPECT_GT(bounds.relativeRounding, 0.0) << name;
  EXPECT_LE(bounds.relativeRounding, 1e-13) << name;
  // Far from the origin, so that the rounding is large against the shape.
  TriangleMesh moved = perturbed(mesh, 0.03, 5);
  for (Vec3d& p : moved.positions) p = 1.7 * p + Vec3d(1234.5, -987.25, 55.125);
  double maxAbs = 0.0;
  for (const Vec3d& p : moved.positions) maxAbs = std::max({maxAbs, std::fabs(p.x), std::fabs(p.y), std::fabs(p.z)});
  std::vector<Vec3d> out(numChild);
  stencils->apply(moved.positions, out);
  std::vector<std::pair<Index, double>> terms;
  std::size_t offRounding = 0, offSum = 0, offAbsSum = 0;
  double worstRounding = 0.0;
  for (std::size_t i = 0; i < numChild; ++i) {
    terms.clear();
    stencils->appendTerms(i, terms);
    long double x = 0, y = 0, z = 0, sum = 0, absSum = 0;
    for (const auto& [j, w] : terms) {
      const Vec3d& p = moved.positions[j];
      x += static_cast<long double>(w) * p.x, y += static_cast<long double>(w) * p.y, z += static_cast<long double>(w) * p.z;
      sum += w, absSum += std::fabs(w);
    }
    const double error = static_cast<double>(std::max({std::fabs(out[i].x - x), std::fabs(out[i].y - y), std::fabs(out[i].z - z)}));
    worstRounding = std::max(worstRounding, error / maxAbs);
    offRounding += error <= bounds.relativeRounding * maxAbs ? 0 : 1;
    offSum += std::fabs(static_cast<double>(sum - 1.0L)) <= bounds.weightSumError ? 0 : 1;
    offAbsSum += static_cast<double>(absSum) <= bounds.absWeightSum ? 0 : 1;
  }
  EXPECT_EQ(offRounding, 0u) << name << ": apply's rounding beyond relativeRounding (worst " << worstRounding << " of max |p|, bound "
                             << bounds.relativeRounding << ")";
  EXPECT_GT(worstRounding, 0.0) << name;  // (the check sees rounding at all)
  EXPECT_EQ(offSum, 0u) << name;
  EXPECT_EQ(offAbsSum, 0u) << name;
  // The terms are what apply reads.
  std::mt19937 random(17);
  for (int round = 0; round < 4; ++round) {
    std::vector<Vec3d> probe = moved.positions;
    std::vector<bool> isNaN(probe.size(), false);
    for (std::size_t j = 0; j < probe.size(); ++j)
      if (random() % 10 == 0) isNaN[j] = true, probe[j] = Vec3d(std::numeric_limits<double>::quiet_NaN());
    stencils->apply(probe, out);
    std::size_t differ = 0;
    for (std::size_t i = 0; i < numChild; ++i) {
      terms.clear();
      stencils->appendTerms(i, terms);
      const bool reads = std::any_of(terms.begin(), terms.end(), [&](const auto& term) { return isNaN[term.first]; });
      differ += reads == std::isnan(out[i].x) ? 0 : 1;
    }
    EXPECT_EQ(differ, 0u) << name << ": child points whose terms are not the points apply reads";
  }
  return numChild;
}

TEST(Uniform, StepStencilsTermsAndCombinationBounds) {
  std::size_t checked = 0;
  for (const auto& [name, mesh] : stepStencilMeshes()) checked += expectStepTermsAndBounds(mesh, name);
  EXPECT_GT(checked, 3000u);  // 3,561 child vertices when written
}

TEST(Uniform, StepStencilsRefuseAChildVertexPastTheStep) {
  const TriangleMesh mesh = tetrahedron();
  const std::vector<Index> past{0, 10};  // 4 vertices + 6 edges: 10 is one past the end
  auto stencils = subdiv::StepStencils::build(mesh, {}, past);
  ASSERT_FALSE(stencils.ok());
  EXPECT_NE(std::string(stencils.error().what()).find("child vertex 10"), std::string::npos) << stencils.error().what();
  // By name: a vertex the mesh does not have (the tetrahedron's are 0..3), and two vertices
  // with no edge between them (the octahedron's opposite poles).
  const std::vector<subdiv::StepPoint> noEdge{{0, 4}};
  auto named = subdiv::StepStencils::build(mesh, {}, noEdge);
  ASSERT_FALSE(named.ok());
  EXPECT_NE(std::string(named.error().what()).find("not in the mesh"), std::string::npos) << named.error().what();
  TriangleMesh octa = octahedron();
  const std::vector<subdiv::StepPoint> opposite{{0, 1}};  // opposite poles: no edge between them
  auto missing = subdiv::StepStencils::build(octa, {}, opposite);
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(std::string(missing.error().what()).find("no edge 0-1"), std::string::npos) << missing.error().what();
}

TEST(Uniform, LevelZeroProjectsToTheLimit) {
  const TriangleMesh mesh = perturbed(icosahedron(), 0.05, 7);
  subdiv::UniformOptions options;
  options.levels = 0;
  auto ours = subdiv::refineUniform(mesh, options);
  ASSERT_TRUE(ours.ok());
  auto reference = verify::OsdReference::build(mesh);
  ASSERT_TRUE(reference.ok());
  verify::OsdUniformOptions osdOptions;
  osdOptions.levels = 0;
  const auto far = reference->refineUniform(osdOptions);
  ASSERT_EQ(far.limitPositions.size(), ours->positions.size());
  const double diag = boundingBoxDiagonal(mesh);
  for (std::size_t v = 0; v < ours->positions.size(); ++v)
    EXPECT_LE(glm::length(ours->positions[v] - far.limitPositions[v]), kRelativeTolerance * diag);
  EXPECT_EQ(ours->triangles, mesh.triangles);
}

void expectRefused(const TriangleMesh& mesh, const std::string& fragment) {
  auto step = subdiv::subdivideOnce(mesh);
  ASSERT_FALSE(step.ok());
  EXPECT_NE(step.error().what().find(fragment), std::string::npos) << step.error().what();
  auto refined = subdiv::refineUniform(mesh, {});
  ASSERT_FALSE(refined.ok());
  EXPECT_EQ(refined.error().what(), step.error().what());
}

TEST(Uniform, RefusesBoundariesAndBadTagsNamingTheElement) {
  TriangleMesh open = octahedron();
  open.sourceName = "open.obj";
  open.triangles.pop_back();  // removes (0, 3, 5): its edges become boundary edges
  expectRefused(open, "open.obj: face 3, edge (3, 0): boundary edge: boundaries/creases are not supported yet (issue 5)");

  TriangleMesh badCrease = octahedron();
  badCrease.tags.creases.push_back({0, 2, 2.0f});
  badCrease.tags.creases.push_back({0, 1, 2.0f});  // 0 and 1 are opposite: no edge
  expectRefused(badCrease, "crease tag 1 on edge (0, 1): the tag names no edge of the mesh");

  TriangleMesh nanCrease = octahedron();
  nanCrease.tags.creases.push_back({0, 2, NAN});
  expectRefused(nanCrease, "crease tag 0 on edge (0, 2): the sharpness is not finite");

  TriangleMesh badCorner = octahedron();
  badCorner.tags.corners.push_back({17, 3.0f});
  expectRefused(badCorner, "corner tag 0 on vertex 17: the vertex index is out of range");

  // VTX_BOUNDARY_NONE (`t interpolateboundary 0`) makes boundary faces holes in OpenSubdiv:
  // refused on open meshes, irrelevant (accepted) on closed ones.
  TriangleMesh openNone = octahedron();
  openNone.triangles.pop_back();
  openNone.tags.interpolateBoundary = 0;
  subdiv::StepOptions allow;
  allow.allowBoundary = true;
  auto refused = subdiv::subdivideOnce(openNone, allow);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.error().what().find("boundary interpolation 'none'"), std::string::npos) << refused.error().what();
  allow.boundaryInterpolation = subdiv::BoundaryInterpolation::EdgeOnly;  // an explicit option overrides the tag
  EXPECT_TRUE(subdiv::subdivideOnce(openNone, allow).ok());
  TriangleMesh closedNone = octahedron();
  closedNone.tags.interpolateBoundary = 0;
  EXPECT_TRUE(subdiv::subdivideOnce(closedNone).ok());

  TriangleMesh badMode = octahedron();
  badMode.tags.interpolateBoundary = 3;
  expectRefused(badMode, "unknown boundary interpolation 3");
}

TEST(Uniform, RefusesBrokenTopology) {
  TriangleMesh outOfRange = octahedron();
  outOfRange.triangles[3][1] = 17;
  expectRefused(outOfRange, "face 3: vertex index 17 is out of range");

  TriangleMesh repeated = octahedron();
  repeated.triangles[2] = {1, 1, 4};
  expectRefused(repeated, "face 2: the face repeats a vertex");

  TriangleMesh flipped = octahedron();
  std::swap(flipped.triangles[5][0], flipped.triangles[5][1]);
  expectRefused(flipped, "inconsistent orientation");

  // Two tetrahedra sharing one vertex: closed, every edge has two faces, but vertex 0 has
  // two fans.
  TriangleMesh pinched = tetrahedron();
  const TriangleMesh second = tetrahedron();
  for (std::size_t v = 1; v < 4; ++v) pinched.positions.push_back(second.positions[v] + Vec3d(3, 0, 0));
  for (auto t : second.triangles) {
    for (Index& v : t) v = v == 0 ? 0 : v + 3;
    pinched.triangles.push_back(t);
  }
  expectRefused(pinched, "vertex 0: non-manifold vertex");

  TriangleMesh empty;
  expectRefused(empty, "the mesh has no faces");

  subdiv::UniformOptions negative;
  negative.levels = -1;
  auto refined = subdiv::refineUniform(octahedron(), negative);
  ASSERT_FALSE(refined.ok());
  EXPECT_NE(refined.error().what().find("levels must be >= 0"), std::string::npos);
}

TEST(Uniform, NormalsPointOutwardAndAreUnit) {
  subdiv::UniformOptions options;
  options.levels = 2;
  options.computeNormals = true;
  auto refined = subdiv::refineUniform(icosahedron(), options);
  ASSERT_TRUE(refined.ok());
  ASSERT_EQ(refined->normals.size(), refined->positions.size());
  for (std::size_t v = 0; v < refined->positions.size(); ++v) {
    EXPECT_NEAR(glm::length(refined->normals[v]), 1.0, 1e-14);
    // A convex, origin-centred solid: the outward normal points away from the origin.
    EXPECT_GT(glm::dot(refined->normals[v], glm::normalize(refined->positions[v])), 0.9);
  }
}

}  // namespace

TEST(Uniform, SplitNormalsAreEachSidesLimitNormal) {
  // As the refiners' (test_refine.cpp, test_tiles.cpp): on an infinitely sharp crease each
  // side's normal, at a corner each face's (mesh.normalIndices), checked against Bfr through
  // the domains that the numbering gives (face 4f + k is child k of face f, uniform.h).
  std::size_t split = 0;
  namespace normals_testing = loopbound::normals_testing;
  for (const normals_testing::NamedMesh& c : normals_testing::sharpFeatureMeshes(LOOPBOUND_DATA_DIR)) {
    SCOPED_TRACE(c.name);
    subdiv::UniformOptions options;
    options.levels = 3;
    options.computeNormals = true;
    options.allowBoundary = true;
    loopbound::Expected<loopbound::TriangleMesh> refined = subdiv::refineUniform(c.mesh, options);
    ASSERT_TRUE(refined.ok()) << refined.error().what();
    loopbound::refine::RefineResult result;
    result.mesh = std::move(*refined);
    result.triangleDomain.resize(result.mesh.triangles.size());
    for (std::size_t t = 0; t < result.mesh.triangles.size(); ++t) {
      using loopbound::Vec2d;
      std::array<Vec2d, 3> uv{Vec2d(0.0, 0.0), Vec2d(1.0, 0.0), Vec2d(0.0, 1.0)};
      for (int l = options.levels - 1; l >= 0; --l) {
        const std::size_t k = (t >> (2 * l)) & 3u;
        const Vec2d m01 = 0.5 * (uv[0] + uv[1]), m12 = 0.5 * (uv[1] + uv[2]), m20 = 0.5 * (uv[2] + uv[0]);
        const std::array<std::array<Vec2d, 3>, 4> child{{{uv[0], m01, m20}, {m01, uv[1], m12}, {m20, m12, uv[2]}, {m12, m20, m01}}};
        uv = child[k];
      }
      result.triangleDomain[t] = {static_cast<loopbound::Index>(t >> (2 * options.levels)), uv};
    }
    split += normals_testing::expectSplitNormalsOfBfr(c, result, /*trueLimitNormals=*/false);
  }
  EXPECT_GT(split, 100u);
}
