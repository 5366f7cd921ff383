// Feature patch configurations (refine/feature_patches.h, issue 5): the invariants the
// certified bound relies on, checked on every configuration reachable from the open and
// creased meshes of data/open, plus the certified bound itself against OpenSubdiv.
//  * every child-net, limit and midpoint row has non-negative weights summing to one (the
//    convex-hull argument and the refiner's round-off argument);
//  * a configuration marked "lattice" has linear precision: its children are lattice
//    configurations or regular (valence 6) smooth patches, and subdividing its lattice
//    points gives the children's lattice points at the dyadic positions;
//  * a regular boundary patch is a lattice configuration, a boundary vertex of two faces is not;
//  * canonical keys make the set of configurations finite and small;
//  * featureBound encloses Bfr's limit points of root patches of data/open.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "loopbound/mesh/io.h"
#include "loopbound/mesh/topology.h"
#include "loopbound/verify/osd_reference.h"
#include "refine/feature_patches.h"

namespace loopbound::refine::detail {
namespace {

const std::filesystem::path kData = LOOPBOUND_DATA_DIR;

struct Loaded {
  TriangleMesh mesh;
  MeshTopology topology;
};

Loaded load(const std::string& name) {
  Loaded l;
  Expected<TriangleMesh> mesh = readMesh(kData / name);
  EXPECT_TRUE(mesh.ok());
  if (!mesh) return l;
  l.mesh = std::move(*mesh);
  Expected<MeshTopology> topology = MeshTopology::build(l.mesh);
  EXPECT_TRUE(topology.ok());
  if (topology) l.topology = std::move(*topology);
  return l;
}

/// Adds every feature face of the mesh; returns the codes of its root patches.
std::vector<int> addAll(const Loaded& l, FeatureConfigs& configs) {
  const FeatureTopology features(l.mesh, l.topology);
  std::vector<int> codes;
  std::vector<Index> localToGlobal;
  std::vector<int> order;
  for (Index f = 0; f < l.topology.numFaces(); ++f) {
    if (!features.isFeatureFace(f)) continue;
    Expected<int> code = configs.add(features.localPatch(f, localToGlobal), order);
    EXPECT_TRUE(code.ok());
    if (code) codes.push_back(*code);
  }
  return codes;
}

void expectConvexRows(const SparseRows& rows, const std::string& what) {
  for (int r = 0; r < rows.rows(); ++r) {
    double sum = 0.0;
    for (int i = rows.start[r]; i < rows.start[r + 1]; ++i) {
      EXPECT_GE(rows.weight[i], 0.0) << what << " row " << r;
      sum += rows.weight[i];
    }
    EXPECT_NEAR(sum, 1.0, 1e-14) << what << " row " << r;
  }
}

// The open and creased meshes of data/ (semi-sharp ones decay inside the configurations).
const char* const kMeshes[] = {"open/disc.obj", "open/strip.obj", "open/tube.obj", "open/cube_sharp.obj",
                               "open/cube_semisharp.obj"};

TEST(FeaturePatches, RowsAreConvexCombinations) {
  for (const char* name : kMeshes) {
    SCOPED_TRACE(name);
    FeatureConfigs configs;
    addAll(load(name), configs);
    ASSERT_GT(configs.size(), 0u);
    for (std::size_t i = 0; i < configs.size(); ++i) {
      const FeatureConfig& cfg = configs.config(kFeatureCode + static_cast<int>(i));
      for (int k = 0; k < 4; ++k) expectConvexRows(cfg.child[k].net, "child " + std::to_string(k));
      expectConvexRows(cfg.cornerLimit, "corner limit");
      expectConvexRows(cfg.midpointLimit, "midpoint limit");
    }
  }
}

TEST(FeaturePatches, LatticeConfigurationsHaveLinearPrecision) {
  std::size_t lattice = 0, hull = 0;
  for (const char* name : kMeshes) {
    SCOPED_TRACE(name);
    FeatureConfigs configs;
    addAll(load(name), configs);
    for (std::size_t i = 0; i < configs.size(); ++i) {
      const FeatureConfig& cfg = configs.config(kFeatureCode + static_cast<int>(i));
      if (!cfg.lattice) {
        ++hull;
        continue;
      }
      ++lattice;
      ASSERT_EQ(cfg.latticePoint.size(), static_cast<std::size_t>(cfg.numPoints));
      const std::array<Vec2d, 3> unit{Vec2d(0, 0), Vec2d(1, 0), Vec2d(0, 1)};
      for (int k = 0; k < 4; ++k) {
        const FeatureChild& child = cfg.child[k];
        // The child's triangle in the parent's parameters (child convention of bounds/patch.h).
        const Vec2d m0 = 0.5 * (unit[0] + unit[1]), m1 = 0.5 * (unit[1] + unit[2]), m2 = 0.5 * (unit[2] + unit[0]);
        const std::array<std::array<Vec2d, 3>, 4> domains{{{unit[0], m0, m2}, {m0, unit[1], m1}, {m2, m1, unit[2]}, {m1, m2, m0}}};
        const std::array<Vec2d, 3>& d = domains[k];
        std::vector<Vec3d> parent(cfg.numPoints), out(child.net.rows());
        for (int j = 0; j < cfg.numPoints; ++j) parent[j] = Vec3d(cfg.latticePoint[j], 0.0);
        child.net.applyAll(parent.data(), out.data());
        if (isFeatureCode(child.code)) {
          const FeatureConfig& cc = configs.config(child.code);
          ASSERT_TRUE(cc.lattice) << "child " << k << " of a lattice configuration is not one";
          for (int j = 0; j < cc.numPoints; ++j) {
            const Vec2d expected = d[0] + cc.latticePoint[j].x * (d[1] - d[0]) + cc.latticePoint[j].y * (d[2] - d[0]);
            EXPECT_NEAR(out[j].x, expected.x, 1e-12);
            EXPECT_NEAR(out[j].y, expected.y, 1e-12);
          }
        } else {
          EXPECT_EQ(child.code, 6) << "a smooth child of a lattice configuration must be regular";
        }
      }
    }
  }
  EXPECT_GT(lattice, 0u);
  EXPECT_GT(hull, 0u);
}

TEST(FeaturePatches, RegularBoundaryIsLatticeAndValenceTwoBoundaryIsNot) {
  // strip.obj: a 12 x 3 grid of quads split into triangles. Its corner vertices have one or
  // two faces; the middle of its long sides are regular boundary vertices (three faces).
  const Loaded l = load("open/strip.obj");
  const FeatureTopology features(l.mesh, l.topology);
  FeatureConfigs configs;
  std::vector<Index> localToGlobal;
  std::vector<int> order;
  int regularSeen = 0, irregularSeen = 0;
  for (Index f = 0; f < l.topology.numFaces(); ++f) {
    if (!features.isFeatureFace(f)) continue;
    const Triangle& t = l.topology.triangle(f);
    bool allRegular = true, anyIrregular = false;
    for (Index v : t) {
      const int faces = l.topology.isBoundaryVertex(v) ? l.topology.valence(v) - 1 : l.topology.valence(v);
      const bool regular = l.topology.isBoundaryVertex(v) ? faces == 3 : faces == 6;
      allRegular = allRegular && regular;
      anyIrregular = anyIrregular || (l.topology.isBoundaryVertex(v) && faces != 3);
    }
    Expected<int> code = configs.add(features.localPatch(f, localToGlobal), order);
    ASSERT_TRUE(code.ok());
    if (allRegular) {
      EXPECT_TRUE(configs.config(*code).lattice) << "face " << f;
      ++regularSeen;
    }
    if (anyIrregular) {
      EXPECT_FALSE(configs.config(*code).lattice) << "face " << f;
      ++irregularSeen;
    }
  }
  EXPECT_GT(regularSeen, 0);
  EXPECT_GT(irregularSeen, 0);
}

TEST(FeaturePatches, CanonicalKeysKeepTheSetSmall) {
  // The strip's 44 faces: its root configurations and everything below them. Adding the
  // mesh again adds nothing.
  const Loaded l = load("open/strip.obj");
  FeatureConfigs configs;
  addAll(l, configs);
  const std::size_t first = configs.size();
  EXPECT_LT(first, 200u);
  addAll(l, configs);
  EXPECT_EQ(configs.size(), first);
}

TEST(FeaturePatches, BoundEnclosesOpenSubdivLimit) {
  // Root patches of data/open: featureBound against T = the triangle through the limit
  // corners; Bfr's limit points (exact away from irregular corners) on a grid of the patch
  // must be within the bound, for an eps that forces some local subdivision and for +inf.
  double worstOverall = 0.0;
  for (const char* name : kMeshes) {
    SCOPED_TRACE(name);
    const Loaded l = load(name);
    Expected<verify::OsdReference> reference = verify::OsdReference::build(l.mesh);
    ASSERT_TRUE(reference.ok());
    const FeatureTopology features(l.mesh, l.topology);
    FeatureConfigs configs;
    std::vector<Index> localToGlobal;
    std::vector<int> order;
    SmoothPatchAccess smooth;
    for (int n = bounds::kMinValence; n <= bounds::kMaxTableValence; ++n) {  // these meshes' valences
      smooth.tables[n] = bounds::findValenceTable(bounds::Parametrization::Exact, n);
      smooth.stencils[n] = &bounds::PatchStencils::forValence(n);
    }
    const double diag = boundingBoxDiagonal(l.mesh.positions);
    double worstRatio = 0.0;
    for (Index f = 0; f < l.topology.numFaces(); ++f) {
      if (!features.isFeatureFace(f)) continue;
      Expected<int> code = configs.add(features.localPatch(f, localToGlobal), order);
      ASSERT_TRUE(code.ok());
      const FeatureConfig& cfg = configs.config(*code);
      std::vector<Vec3d> net;
      for (int i : order) net.push_back(l.mesh.positions[localToGlobal[i]]);
      AffineTarget target{{Vec2d(0, 0), Vec2d(1, 0), Vec2d(0, 1)}, {}};
      for (int p = 0; p < 3; ++p) target.position[p] = cfg.cornerLimit.apply(p, net.data());
      for (double eps : {0.002 * diag, kInfinity}) {
        const bounds::PatchBound b = featureBound(configs, smooth, *code, net.data(), target, eps);
        const int n = 16;
        for (int j = 0; j <= n; ++j)
          for (int i = 0; i + j <= n; ++i) {
            const double u = double(i) / n, v = double(j) / n;
            if (!reference->isBfrExact(f, u, v)) continue;
            const Vec3d x = reference->evaluate(f, u, v).position;
            const Vec3d t = (1 - u - v) * target.position[0] + u * target.position[1] + v * target.position[2];
            const Vec3d e = x - t;
            EXPECT_LE(glm::length(e), b.norm) << "face " << f << " at " << u << ", " << v;
            for (int d = 0; d < 3; ++d) {
              EXPECT_LE(e[d], b.component[d].hi + 1e-12 * diag);
              EXPECT_GE(e[d], b.component[d].lo - 1e-12 * diag);
            }
            if (b.norm > 0) worstRatio = std::max(worstRatio, glm::length(e) / b.norm);
          }
      }
    }
    std::printf("  %s: %zu configurations, max measured/bound %.3f\n", name, configs.size(), worstRatio);
    worstOverall = std::max(worstOverall, worstRatio);
  }
  // Not vacuous: somewhere the bound is nearly attained (the root patches are coarse, so
  // on most meshes the bound is well above the samples; test_verify has the tightness).
  EXPECT_GT(worstOverall, 0.5);
}

}  // namespace
}  // namespace loopbound::refine::detail
