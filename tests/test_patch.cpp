// Patches (issue 3, "Patches"): extraction in every rotation for valences 3..12 (and 32),
// child stencils against OpenSubdiv's Far refinement over four levels, the 4f+k child
// convention of subdiv/uniform.h, corner limits and normals against Far's Limit().
#include <gtest/gtest.h>

#include <algorithm>
#include <set>
#include <thread>

#include "bounds_test_util.h"
#include "loopbound/bounds/patch.h"
#include "loopbound/core/certified.h"
#include "loopbound/mesh/topology.h"
#include "loopbound/subdiv/uniform.h"

namespace loopbound::bounds {
namespace {

using testing::FarLevels;
namespace Far = OpenSubdiv::Far;

std::vector<std::pair<std::string, TriangleMesh>> patchMeshes() {
  auto meshes = testing::closedMeshesIn(LOOPBOUND_DATA_DIR);
  // Small meshes only (this program refines them four times); torus/demo are covered by
  // the soundness tests.
  std::erase_if(meshes, [](const auto& m) { return m.second.triangles.size() > 300; });
  return meshes;
}

double diagonal(const TriangleMesh& mesh) {
  Vec3d lo(kInfinity), hi(-kInfinity);
  for (const Vec3d& p : mesh.positions) {
    lo = glm::min(lo, p);
    hi = glm::max(hi, p);
  }
  return glm::length(hi - lo);
}

MeshTopology buildTopology(const TriangleMesh& mesh) {
  Expected<MeshTopology> topology = MeshTopology::build(mesh);
  LOOPBOUND_CHECK(topology.ok());
  return std::move(topology).value();
}

std::vector<Vec3d> gather(const PatchIndices& idx, const std::vector<Vec3d>& positions) {
  std::vector<Vec3d> net;
  for (int i = 0; i < idx.numControlPoints(); ++i) net.push_back(positions[idx.vertices[i]]);
  return net;
}

/// The triangles of a canonical net, written down independently of patch.cpp from the
/// order in tables.h: centre, v0's fan, and the seven outer triangles across v1 v2.
std::vector<std::array<int, 3>> expectedNetTriangles(int n) {
  std::vector<int> ring0 = {1, 2};
  for (int k = 8; k <= n + 5; ++k) ring0.push_back(k);
  std::vector<std::array<int, 3>> tris;
  for (int k = 0; k < n; ++k) tris.push_back({0, ring0[k], ring0[(k + 1) % n]});
  const int last = n + 5;
  for (const auto& t : std::vector<std::array<int, 3>>{{1, last, 3}, {1, 3, 4}, {1, 4, 5},
                                                        {1, 5, 2}, {2, 5, 6}, {2, 6, 7},
                                                        {2, 7, 8}})
    tris.push_back(t);
  return tris;
}

/// Oriented faces of a mesh as a set of their three rotations.
std::set<std::array<Index, 3>> orientedFaces(const TriangleMesh& mesh) {
  std::set<std::array<Index, 3>> faces;
  for (const Triangle& t : mesh.triangles)
    for (int r = 0; r < 3; ++r) faces.insert({t[r], t[(r + 1) % 3], t[(r + 2) % 3]});
  return faces;
}

TEST(Patch, ExtractionIsTheOneRingInEveryRotation) {
  const auto meshes = patchMeshes();
  if (meshes.empty()) GTEST_SKIP() << "no meshes in " << LOOPBOUND_DATA_DIR;
  std::set<std::pair<int, int>> seen;  // (valence, rotation) of extraordinary patches
  int patches = 0;
  for (const auto& [name, unrotated] : meshes)
  for (int shift = 0; shift < 3; ++shift) {
    // Rotate each triangle's corner order (by shift + f mod 3) so that extraordinary
    // corners appear in every position.
    TriangleMesh base = unrotated;
    for (std::size_t f = 0; f < base.triangles.size(); ++f) {
      const Triangle t = base.triangles[f];
      const std::size_t r = (shift + f) % 3;
      base.triangles[f] = {t[r], t[(r + 1) % 3], t[(r + 2) % 3]};
    }
    const FarLevels levels = testing::refineWithFar(base, 1);
    for (int l = 0; l <= 1; ++l) {
      const TriangleMesh& mesh = levels.meshes[l];
      const MeshTopology topology = buildTopology(mesh);
      const auto faces = orientedFaces(mesh);
      for (Index f = 0; f < topology.numFaces(); ++f) {
        const Triangle& tri = mesh.triangles[f];
        int extraordinary = 0;
        for (Index v : tri) extraordinary += topology.valence(v) != 6;
        PatchIndices idx;
        const PatchStatus status = extractPatch(topology, f, idx);
        ASSERT_EQ(status == PatchStatus::Ok, extraordinary <= 1) << name << " face " << f;
        if (status != PatchStatus::Ok) continue;
        ++patches;
        const int n = idx.valence;
        EXPECT_EQ(tri[idx.rotation], idx.vertices[0]);
        EXPECT_EQ(tri[(idx.rotation + 1) % 3], idx.vertices[1]);
        EXPECT_EQ(tri[(idx.rotation + 2) % 3], idx.vertices[2]);
        EXPECT_EQ(n, topology.valence(idx.vertices[0]));
        if (n == 6) {
          EXPECT_EQ(idx.rotation, 0);
        }
        if (n != 6) seen.insert({n, idx.rotation});
        // Every triangle of the canonical net is a face of the mesh with that orientation,
        // and v0's ring is exactly {v1, v2, v8..}: the net is the right 1-ring.
        for (const auto& t : expectedNetTriangles(n))
          ASSERT_TRUE(faces.count({idx.vertices[t[0]], idx.vertices[t[1]], idx.vertices[t[2]]}))
              << name << " level " << l << " face " << f << " net triangle " << t[0] << ","
              << t[1] << "," << t[2];
        std::set<Index> ring(topology.ring(idx.vertices[0]).begin(),
                             topology.ring(idx.vertices[0]).end());
        std::set<Index> netRing = {idx.vertices[1], idx.vertices[2]};
        for (int k = 8; k < n + 6; ++k) netRing.insert(idx.vertices[k]);
        EXPECT_EQ(ring, netRing);
        // Regular patches can be extracted in any rotation; each is again a valid net.
        if (n == 6) {
          for (int r = 1; r < 3; ++r) {
            PatchIndices rotated;
            ASSERT_EQ(extractPatchWithRotation(topology, f, r, rotated), PatchStatus::Ok);
            EXPECT_EQ(rotated.vertices[0], tri[r]);
            for (const auto& t : expectedNetTriangles(6))
              ASSERT_TRUE(faces.count(
                  {rotated.vertices[t[0]], rotated.vertices[t[1]], rotated.vertices[t[2]]}));
          }
        }
      }
    }
  }
  EXPECT_GT(patches, 1000);
  for (int n = 3; n <= 12; ++n) {
    if (n == 6) continue;
    for (int r = 0; r < 3; ++r)
      EXPECT_TRUE(seen.count({n, r})) << "valence " << n << " rotation " << r << " not covered";
  }
}

TEST(Patch, StatusOfFacesWithoutAPatch) {
  // The tetrahedron: every corner has valence 3.
  TriangleMesh tet;
  tet.positions = {{1, 1, 1}, {1, -1, -1}, {-1, 1, -1}, {-1, -1, 1}};
  tet.triangles = {{0, 1, 2}, {0, 2, 3}, {0, 3, 1}, {1, 3, 2}};
  const MeshTopology topology = buildTopology(tet);
  PatchIndices idx;
  for (Index f = 0; f < 4; ++f)
    EXPECT_EQ(extractPatch(topology, f, idx), PatchStatus::TwoOrMoreExtraordinaryCorners);
  EXPECT_STREQ(describe(PatchStatus::TouchesBoundary), "touches the boundary");
}

TEST(Patch, FacesTouchingTheBoundaryHaveNoPatch) {
  // data/open/disc.obj: a disc; faces with a boundary corner are TouchesBoundary, and the
  // interior ones are patches whose net may reach the boundary.
  TriangleMesh disc;
  if (!testing::readSimpleObj(std::string(LOOPBOUND_DATA_DIR) + "/open/disc.obj", disc))
    GTEST_SKIP() << "no data/open/disc.obj";
  const MeshTopology topology = buildTopology(disc);
  int boundary = 0, ok = 0;
  for (Index f = 0; f < topology.numFaces(); ++f) {
    bool touches = false;
    for (Index v : disc.triangles[f]) touches = touches || topology.isBoundaryVertex(v);
    PatchIndices idx;
    const PatchStatus status = extractPatch(topology, f, idx);
    if (touches) {
      EXPECT_EQ(status, PatchStatus::TouchesBoundary) << "face " << f;
      ++boundary;
    } else if (status == PatchStatus::Ok) {
      ++ok;
    }
  }
  EXPECT_GT(boundary, 0);
  EXPECT_GT(ok, 0);
}

/// Canonical corners (level-l vertex indices) of canonical child c of the triangle with
/// canonical corners `p` (child convention of patch.h), using Far's child relations.
std::array<Index, 3> childCorners(const Far::TopologyLevel& level, const std::array<Index, 3>& p,
                                  int c) {
  auto vc = [&](Index v) { return static_cast<Index>(level.GetVertexChildVertex(static_cast<int>(v))); };
  auto ec = [&](Index a, Index b) {
    const int e = level.FindEdge(static_cast<int>(a), static_cast<int>(b));
    LOOPBOUND_CHECK(e >= 0);
    return static_cast<Index>(level.GetEdgeChildVertex(e));
  };
  switch (c) {
    case 0: return {vc(p[0]), ec(p[0], p[1]), ec(p[2], p[0])};
    case 1: return {ec(p[0], p[1]), vc(p[1]), ec(p[1], p[2])};
    case 2: return {ec(p[2], p[0]), ec(p[1], p[2]), vc(p[2])};
    default: return {ec(p[1], p[2]), ec(p[2], p[0]), ec(p[0], p[1])};
  }
}

struct Walk {
  const FarLevels* levels;
  const std::vector<MeshTopology>* topologies;
  double tolerance;
  int compared = 0;
  double worst = 0.0;

  // Checks the four children of the patch (face f of level l, canonical corners p, net),
  // then recurses down to the last level.
  void visit(int l, Index f, const std::array<Index, 3>& p, const std::vector<Vec3d>& net,
             int valence) {
    if (l + 1 >= static_cast<int>(levels->meshes.size())) return;
    const Far::TopologyLevel& level = levels->refiner->GetLevel(l);
    const TriangleMesh& childMesh = levels->meshes[l + 1];
    const PatchStencils& stencils = PatchStencils::forValence(valence);
    const auto kids = level.GetFaceChildFaces(static_cast<int>(f));
    for (int c = 0; c < 4; ++c) {
      const std::array<Index, 3> q = childCorners(level, p, c);
      Index face = kInvalidIndex;
      int rotation = -1;
      for (int k = 0; k < kids.size(); ++k) {
        const Triangle& t = childMesh.triangles[kids[k]];
        for (int r = 0; r < 3; ++r)
          if (t[r] == q[0] && t[(r + 1) % 3] == q[1] && t[(r + 2) % 3] == q[2]) {
            face = static_cast<Index>(kids[k]);
            rotation = r;
          }
      }
      ASSERT_NE(face, kInvalidIndex) << "child " << c << " not found";
      PatchIndices idx;
      ASSERT_EQ(extractPatchWithRotation((*topologies)[l + 1], face, rotation, idx),
                PatchStatus::Ok);
      const int childValence = c == 0 ? valence : 6;
      ASSERT_EQ(idx.valence, childValence);
      const std::vector<Vec3d> expected = gather(idx, childMesh.positions);
      std::vector<Vec3d> got(expected.size());
      stencils.childNet(c, net.data(), got.data());
      for (std::size_t i = 0; i < got.size(); ++i) {
        const double err = glm::length(got[i] - expected[i]);
        worst = std::max(worst, err);
        ASSERT_LE(err, tolerance) << "level " << l + 1 << " child " << c << " point " << i;
      }
      ++compared;
      visit(l + 1, face, q, got, childValence);
    }
  }
};

TEST(Patch, ChildNetsEqualFarRefinementDownToLevelFour) {
  const auto meshes = patchMeshes();
  if (meshes.empty()) GTEST_SKIP() << "no meshes in " << LOOPBOUND_DATA_DIR;
  int compared = 0;
  for (const auto& [name, base] : meshes) {
    const FarLevels levels = testing::refineWithFar(base, 4);
    std::vector<MeshTopology> topologies;
    for (const TriangleMesh& mesh : levels.meshes) topologies.push_back(buildTopology(mesh));
    Walk walk{&levels, &topologies, 1e-13 * diagonal(base)};
    // Every patch of level 1 (one uniform step) and its descendants at levels 2, 3, 4.
    // Large meshes: every 7th level-1 face keeps this program fast.
    const Index stride = levels.meshes[1].triangles.size() > 400 ? 7 : 1;
    for (Index f = 0; f < topologies[1].numFaces(); f += stride) {
      PatchIndices idx;
      if (extractPatch(topologies[1], f, idx) != PatchStatus::Ok) continue;
      const Triangle& t = levels.meshes[1].triangles[f];
      const std::array<Index, 3> p = {t[idx.rotation], t[(idx.rotation + 1) % 3],
                                      t[(idx.rotation + 2) % 3]};
      walk.visit(1, f, p, gather(idx, levels.meshes[1].positions), idx.valence);
      if (::testing::Test::HasFatalFailure()) return;
    }
    compared += walk.compared;
    std::printf("  %-14s child nets compared: %6d, worst |stencil - Far| = %.2e (diag %.3f)\n",
                name.c_str(), walk.compared, walk.worst, diagonal(base));
  }
  EXPECT_GT(compared, 10000);
}

TEST(Patch, ChildConventionOfUniformRefinement) {
  // subdiv/uniform.h numbers the children of f as 4f+k in the child convention of patch.h:
  // triangle child k < 3 is canonical child (k - r) mod 3, child 3 the middle one, and the
  // child inherits the rotation r.
  const auto meshes = patchMeshes();
  if (meshes.empty()) GTEST_SKIP() << "no meshes in " << LOOPBOUND_DATA_DIR;
  int compared = 0;
  for (const auto& [name, base] : meshes) {
    Expected<subdiv::RefinementStep> one = subdiv::subdivideOnce(base);
    ASSERT_TRUE(one.ok()) << one.error().what();
    Expected<subdiv::RefinementStep> two = subdiv::subdivideOnce(one->child);
    ASSERT_TRUE(two.ok()) << two.error().what();
    const MeshTopology top1 = buildTopology(one->child), top2 = buildTopology(two->child);
    const double tolerance = 1e-13 * diagonal(base);
    for (Index f = 0; f < top1.numFaces(); ++f) {
      PatchIndices idx;
      if (extractPatch(top1, f, idx) != PatchStatus::Ok) continue;
      const std::vector<Vec3d> net = gather(idx, one->child.positions);
      const PatchStencils& stencils = PatchStencils::forValence(idx.valence);
      const int r = idx.rotation;
      for (int k = 0; k < 4; ++k) {
        const int c = k == 3 ? 3 : (k - r + 3) % 3;
        PatchIndices childIdx;
        ASSERT_EQ(extractPatchWithRotation(top2, 4 * f + k, r, childIdx), PatchStatus::Ok);
        const std::vector<Vec3d> expected = gather(childIdx, two->child.positions);
        std::vector<Vec3d> got(expected.size());
        stencils.childNet(c, net.data(), got.data());
        for (std::size_t i = 0; i < got.size(); ++i)
          ASSERT_LE(glm::length(got[i] - expected[i]), tolerance)
              << name << " face " << f << " child " << k << " point " << i;
        ++compared;
      }
    }
  }
  EXPECT_GT(compared, 1000);
}

TEST(Patch, ChildPatchesFromTheParentEqualExtractionOnTheChildMesh) {
  // extractChildPatch must give, for every child of every face with interior corners, what
  // extractPatch gives on the subdivided mesh: status, valence, rotation and the control
  // points in order (child vertices named by their parents through edgeVertices). Every mesh
  // of data/ (demo and torus included) and the interior faces of the open ones.
  auto meshes = testing::closedMeshesIn(LOOPBOUND_DATA_DIR);
  for (const char* open : {"open/disc.obj", "open/strip.obj", "open/tube.obj"}) {
    TriangleMesh mesh;
    if (testing::readSimpleObj(std::filesystem::path(LOOPBOUND_DATA_DIR) / open, mesh)) meshes.emplace_back(open, mesh);
  }
  if (meshes.empty()) GTEST_SKIP() << "no meshes in " << LOOPBOUND_DATA_DIR;
  int compared = 0, forced = 0;
  for (const auto& [name, base] : meshes) {
    subdiv::StepOptions options;
    options.allowBoundary = true;
    Expected<subdiv::RefinementStep> one = subdiv::subdivideOnce(base, options);
    ASSERT_TRUE(one.ok()) << one.error().what();
    const MeshTopology parent = buildTopology(base), child = buildTopology(one->child);
    auto nameOf = [&](Index v) {
      if (v < one->parentVertices) return subdiv::StepPoint{v, kInvalidIndex};
      const auto [a, b] = one->edgeVertices[v - one->parentVertices];
      return subdiv::StepPoint{std::min(a, b), std::max(a, b)};
    };
    for (Index f = 0; f < parent.numFaces(); ++f) {
      const Triangle& t = parent.triangle(f);
      if (parent.isBoundaryVertex(t[0]) || parent.isBoundaryVertex(t[1]) || parent.isBoundaryVertex(t[2])) continue;
      PatchIndices own;
      forced += extractPatch(parent, f, own) == PatchStatus::TwoOrMoreExtraordinaryCorners ? 1 : 0;
      for (int k = 0; k < 4; ++k) {
        PatchIndices expected;
        ChildPatchIndices got;
        const PatchStatus expectedStatus = extractPatch(child, 4 * f + static_cast<Index>(k), expected);
        ASSERT_EQ(extractChildPatch(parent, f, k, got), expectedStatus) << name << " face " << f << " child " << k;
        if (expectedStatus != PatchStatus::Ok) continue;
        ASSERT_EQ(got.valence, expected.valence) << name << " face " << f << " child " << k;
        ASSERT_EQ(got.rotation, expected.rotation) << name << " face " << f << " child " << k;
        for (int i = 0; i < expected.numControlPoints(); ++i)
          ASSERT_EQ(got.vertices[i], nameOf(expected.vertices[i])) << name << " face " << f << " child " << k << " point " << i;
        ++compared;
      }
    }
  }
  EXPECT_GT(compared, 8000);  // 8,824 children when written
  EXPECT_GT(forced, 100);  // faces the refiner splits first, the ones it uses this for
}

TEST(Patch, CornerLimitsAndNormalsEqualFar) {
  const auto meshes = patchMeshes();
  if (meshes.empty()) GTEST_SKIP() << "no meshes in " << LOOPBOUND_DATA_DIR;
  int checked = 0;
  for (const auto& [name, base] : meshes) {
    const FarLevels levels = testing::refineWithFar(base, 1);
    const TriangleMesh& mesh = levels.meshes[1];
    const MeshTopology topology = buildTopology(mesh);
    // Far's limit positions and tangents of level 1.
    std::unique_ptr<Far::TopologyRefiner> refiner = testing::makeRefiner(base);
    Far::TopologyRefiner::UniformOptions options(1);
    options.fullTopologyInLastLevel = true;
    refiner->RefineUniform(options);
    std::vector<testing::Point3> src(mesh.positions.size()), limit(src.size()), du(src.size()),
        dv(src.size());
    for (std::size_t i = 0; i < src.size(); ++i)
      src[i] = {{mesh.positions[i].x, mesh.positions[i].y, mesh.positions[i].z}};
    testing::Point3 *from = src.data(), *to = limit.data(), *t1 = du.data(), *t2 = dv.data();
    Far::PrimvarRefinerReal<double>(*refiner).Limit(from, to, t1, t2);
    const double tolerance = 1e-13 * diagonal(base);
    for (Index f = 0; f < topology.numFaces(); ++f) {
      PatchIndices idx;
      if (extractPatch(topology, f, idx) != PatchStatus::Ok) continue;
      const std::vector<Vec3d> net = gather(idx, mesh.positions);
      const PatchStencils& stencils = PatchStencils::forValence(idx.valence);
      for (int j = 0; j < 3; ++j) {
        const Index v = idx.vertices[j];
        const Vec3d expected(limit[v].p[0], limit[v].p[1], limit[v].p[2]);
        ASSERT_LE(glm::length(stencils.cornerLimit(j, net.data()) - expected), tolerance)
            << name << " face " << f << " corner " << j;
        const Vec3d farNormal = glm::normalize(glm::cross(
            Vec3d(du[v].p[0], du[v].p[1], du[v].p[2]), Vec3d(dv[v].p[0], dv[v].p[1], dv[v].p[2])));
        const Vec3d normal = glm::normalize(stencils.cornerNormal(j, net.data()));
        ASSERT_GT(glm::dot(normal, farNormal), 1.0 - 1e-12) << name << " face " << f;
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 3000);
}

TEST(Patch, StencilsAreAffineForEveryValenceAndThreadSafe) {
  // Every output point is an affine combination (weights sum to 1): translating the net
  // translates every child net. Built concurrently from four threads.
  std::vector<std::thread> threads;
  std::array<const PatchStencils*, kMaxValence + 1> seen{};
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&seen, t] {
      for (int n = kMinValence + t; n <= kMaxValence; n += 4) seen[n] = &PatchStencils::forValence(n);
    });
  for (std::thread& thread : threads) thread.join();
  for (int n = kMinValence; n <= kMaxValence; ++n) {
    const PatchStencils& stencils = PatchStencils::forValence(n);
    ASSERT_EQ(&stencils, seen[n]);
    ASSERT_EQ(stencils.numControlPoints(), n + 6);
    std::vector<Vec3d> net(n + 6), shifted(n + 6);
    std::vector<Vec3d> a(std::max(n + 6, 12)), b(std::max(n + 6, 12));  // children 1..3: 12
    for (int i = 0; i < n + 6; ++i) {
      net[i] = Vec3d(std::sin(1.3 * i), std::cos(0.7 * i * i), 0.1 * i);
      shifted[i] = net[i] + Vec3d(3.0, -2.0, 5.0);
    }
    for (int c = 0; c < 4; ++c) {
      const int count = c == 0 ? n + 6 : 12;
      stencils.childNet(c, net.data(), a.data());
      stencils.childNet(c, shifted.data(), b.data());
      for (int i = 0; i < count; ++i)
        ASSERT_LE(glm::length(b[i] - a[i] - Vec3d(3.0, -2.0, 5.0)), 1e-13) << n << " " << c;
    }
    for (int j = 0; j < 3; ++j)
      ASSERT_LE(glm::length(stencils.cornerLimit(j, shifted.data()) -
                            stencils.cornerLimit(j, net.data()) - Vec3d(3.0, -2.0, 5.0)),
                1e-13);
  }
}

TEST(Patch, AllFourChildNetsAtOnceEqualFourCalls) {
  // childNets (shared rows) must give bit for bit what four childNet calls give, for every
  // valence (the shared form exists up to n = 10, the others fall back to the calls).
  for (int n = kMinValence; n <= kMaxValence; ++n) {
    const PatchStencils& stencils = PatchStencils::forValence(n);
    const std::size_t stride = static_cast<std::size_t>(std::max(n + 6, 12));
    std::vector<Vec3d> net(n + 6), together(4 * stride), single(stride);
    for (int i = 0; i < n + 6; ++i) net[i] = Vec3d(std::sin(1.3 * i + n), std::cos(0.7 * i * i), 0.1 * i - 0.3 * n);
    stencils.childNets(net.data(), together.data(), stride);
    for (int c = 0; c < 4; ++c) {
      stencils.childNet(c, net.data(), single.data());
      const int count = c == 0 ? n + 6 : 12;
      for (int i = 0; i < count; ++i) {
        ASSERT_EQ(together[c * stride + i], single[i]) << "valence " << n << " child " << c << " point " << i;
      }
    }
  }
}

}  // namespace
}  // namespace loopbound::bounds
