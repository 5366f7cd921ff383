// Bound transport (bounds/transport.h): a bound made on a net, carried to the net moved, still
// bounds the moved patch. On every level-1 patch with a table of the data meshes (valences
// 3..12 and 32), for rigid motions, affine maps, noise, bends and single moved control
// points, the carried patch bound (and the carried lower bound of the deviation measured at
// the rest) is checked against the exact limit points of the moved
// patch three levels down (the corners of its descendants' nets: PatchStencils, itself checked
// against OpenSubdiv in test_patch) and their distances to its linear interpolant. The
// residual term is what makes it a bound: without it the same check fails.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include <glm/gtc/matrix_transform.hpp>

#include "bounds_test_util.h"
#include "descendant_limits.h"
#include "loopbound/bounds/estimator.h"
#include "loopbound/bounds/patch.h"
#include "loopbound/bounds/tables.h"
#include "loopbound/bounds/transport.h"
#include "loopbound/core/certified.h"
#include "loopbound/mesh/topology.h"
#include "loopbound/subdiv/uniform.h"

namespace loopbound::bounds {
namespace {

using testing::measuredDeviation;

/// A level-1 patch of a data mesh: its valence and net (canonical order).
struct Net {
  int valence;
  std::vector<Vec3d> points;
};

/// Every level-1 patch with a table of the closed data meshes (at most `perMesh` each).
std::vector<Net> dataNets(std::size_t perMesh) {
  std::vector<Net> nets;
  for (const auto& [name, mesh] : testing::closedMeshesIn(LOOPBOUND_DATA_DIR)) {
    subdiv::UniformOptions once;
    once.levels = 1;
    once.projectToLimit = false;
    Expected<TriangleMesh> level1 = subdiv::refineUniform(mesh, once);
    EXPECT_TRUE(level1) << name;
    if (!level1) continue;
    Expected<MeshTopology> topology = MeshTopology::build(*level1);
    EXPECT_TRUE(topology) << name;
    if (!topology) continue;
    std::size_t taken = 0;
    for (Index f = 0; f < topology->numFaces() && taken < perMesh; ++f) {
      PatchIndices indices;
      if (extractPatch(*topology, f, indices) != PatchStatus::Ok) continue;
      if (findValenceTable(Parametrization::Exact, indices.valence) == nullptr) continue;
      Net net{indices.valence, {}};
      for (int i = 0; i < indices.numControlPoints(); ++i) net.points.push_back(level1->positions[indices.vertices[static_cast<std::size_t>(i)]]);
      nets.push_back(std::move(net));
      ++taken;
    }
  }
  return nets;
}


double netSize(const std::vector<Vec3d>& net) {
  Vec3d lo(kInfinity), hi(-kInfinity);
  for (const Vec3d& p : net) lo = glm::min(lo, p), hi = glm::max(hi, p);
  return glm::length(hi - lo);
}

/// A motion of a net: applied to each point with its index (for single moved points).
using Motion = std::function<Vec3d(const Vec3d&, std::size_t)>;

struct Case {
  const char* name;
  Motion motion;
};

std::vector<Case> motions(double size) {
  const glm::dmat4 rotation = glm::rotate(glm::dmat4(1.0), 0.7, glm::normalize(Vec3d(1, -2, 3)));
  const Vec3d shift(3.0, -1.0, 2.5);
  auto rigid = [rotation, shift](const Vec3d& p) { return Vec3d(rotation * glm::dvec4(p, 1.0)) + shift; };
  const glm::dmat3 shear(1.3, 0.2, -0.1, 0.4, 0.8, 0.3, 0.0, -0.5, 1.1);
  auto noise = [size](std::size_t i, double amount) {
    std::mt19937 rng(static_cast<unsigned>(17 + i));
    std::uniform_real_distribution<double> unit(-1.0, 1.0);
    return amount * size * Vec3d(unit(rng), unit(rng), unit(rng));
  };
  return {
      {"rigid", [rigid](const Vec3d& p, std::size_t) { return rigid(p); }},
      {"affine", [shear, shift](const Vec3d& p, std::size_t) { return shear * p + shift; }},
      {"rigid + noise 1%", [rigid, noise](const Vec3d& p, std::size_t i) { return rigid(p) + noise(i, 0.01); }},
      {"bend", [rigid, size](const Vec3d& p, std::size_t) {
         return rigid(p + Vec3d(0.0, 0.3 * size * std::sin(4.0 * p.x / size), 0.0));
       }},
      {"strong bend", [rigid, size](const Vec3d& p, std::size_t) {
         return rigid(p + Vec3d(0.0, 0.8 * size * std::sin(7.0 * p.x / size), 0.3 * size * std::cos(5.0 * p.y / size)));
       }},
      {"one point moved", [rigid, size](const Vec3d& p, std::size_t i) { return rigid(p) + (i == 0 ? Vec3d(0.0, 0.0, 0.4 * size) : Vec3d(0.0)); }},
  };
}

TEST(BoundTransport, CarriedPatchBoundsCoverTheMovedPatches) {
  const std::vector<Net> nets = dataNets(60);
  ASSERT_GE(nets.size(), 300u);
  std::array<bool, kMaxValence + 1> seen{};
  for (const Net& net : nets) seen[static_cast<std::size_t>(net.valence)] = true;
  for (int n = 3; n <= 12; ++n) EXPECT_TRUE(seen[static_cast<std::size_t>(n)]) << "valence " << n;
  for (const Case& c : motions(1.0)) {
    double worst = 0.0;
    std::size_t checked = 0, exceededWithoutResidual = 0;
    for (const Net& net : nets) {
      const double size = netSize(net.points);
      std::vector<Vec3d> moved(net.points.size());
      // (The motions are relative to the net's size, about its first point.)
      for (std::size_t i = 0; i < moved.size(); ++i)
        moved[i] = net.points[0] + size * c.motion((net.points[i] - net.points[0]) / size, i);
      const ValenceTable& table = *findValenceTable(Parametrization::Exact, net.valence);
      const double before = boundPatch(table, net.points.data()).norm;
      const BoundTransport transport = boundTransport(net.points, moved);
      const double carried = carriedBound(transport, before);
      ASSERT_TRUE(std::isfinite(carried)) << c.name;
      const double measured = measuredDeviation(net.valence, moved);
      // The lower bound carried the other way: at each of the 45 points e' = A e + sum w r,
      // so the largest deviation measured at the moved net is at least shrink times the
      // rest's, less the offset.
      const double restMeasured = measuredDeviation(net.valence, net.points);
      EXPECT_GE(measured + 1e-12 * (size + glm::length(moved[0])), bounds::carriedLowerBound(transport, restMeasured)) << c.name;
      EXPECT_LE(transport.shrink, transport.scale) << c.name;
      // The reference's own rounding: the limit points are computed in absolute coordinates.
      const double rounding = 1e-12 * (size + glm::length(moved[0]));
      EXPECT_LE(measured, carried + rounding) << c.name << ", valence " << net.valence;
      EXPECT_LE(measured, boundPatch(table, moved.data()).norm + rounding) << c.name;  // (the reference agrees with a fresh bound)
      if (carried > 1e-9 * size) worst = std::max(worst, measured / carried);
      exceededWithoutResidual += measured > transport.scale * before + rounding ? 1 : 0;
      ++checked;
    }
    std::printf("%-18s %zu patches: measured / carried at most %.3f; %zu exceed scale * bound alone\n", c.name, checked, worst,
                exceededWithoutResidual);
    const std::string name = c.name;
    if (name == "rigid" || name == "affine") {
      EXPECT_EQ(exceededWithoutResidual, 0u) << name;  // (an affine image: no residual)
    }
    if (name == "one point moved") {
      EXPECT_GT(exceededWithoutResidual, 0u) << name;  // (the term is needed)
    }
  }
}

/// One input face's fit, carried through the Loop step (throughLinearStep), is a transport of
/// each of its level-1 patches' nets as the step computes them (refine/tiles.cpp carries the
/// input faces' fits so): on input faces of the data meshes, the carried bound of each child
/// patch covers the moved child patch's exact limit points three levels down, at positions
/// far from the origin (the step's rounding). The fit must cover the children's whole
/// support: without the moved point (the fit then exact for the others) the check fails.
TEST(BoundTransport, AnInputFaceFitCarriedThroughTheStepCoversItsLevel1Patches) {
  std::size_t checked = 0, exceededWithoutThePoint = 0;
  std::array<bool, kMaxValence + 1> seen{};
  for (const auto& [name, original] : testing::closedMeshesIn(LOOPBOUND_DATA_DIR)) {
    TriangleMesh mesh = original;
    for (Vec3d& p : mesh.positions) p = 3.0 * p + Vec3d(700.25, -120.5, 33.0);
    subdiv::StepOptions options;
    Expected<subdiv::RefinementStep> step = subdiv::subdivideOnce(mesh, options);
    ASSERT_TRUE(step) << name;
    std::vector<Index> all(step->child.positions.size());
    for (std::size_t i = 0; i < all.size(); ++i) all[i] = static_cast<Index>(i);
    Expected<subdiv::StepStencils> stencils = subdiv::StepStencils::build(mesh, options, all);
    ASSERT_TRUE(stencils) << name;
    const subdiv::StepStencils::CombinationBounds stepBounds = stencils->combinationBounds();
    Expected<MeshTopology> topology = MeshTopology::build(step->child);
    ASSERT_TRUE(topology) << name;
    auto maxAbs = [](const std::vector<Vec3d>& points) {
      double m = 0.0;
      for (const Vec3d& p : points) m = std::max({m, std::fabs(p.x), std::fabs(p.y), std::fabs(p.z)});
      return m;
    };
    const std::size_t numInput = std::min<std::size_t>(mesh.triangles.size(), 40);
    for (std::size_t input = 0; input < numInput; ++input) {
      // Its children's patches and the control points they are made of.
      std::vector<PatchIndices> children;
      std::vector<std::pair<Index, double>> terms;
      for (Index f = 4 * static_cast<Index>(input); f < 4 * static_cast<Index>(input) + 4; ++f) {
        PatchIndices indices;
        if (extractPatch(*topology, f, indices) != PatchStatus::Ok) continue;
        if (findValenceTable(Parametrization::Exact, indices.valence) == nullptr) continue;
        children.push_back(indices);
        for (int i = 0; i < indices.numControlPoints(); ++i) stencils->appendTerms(indices.vertices[static_cast<std::size_t>(i)], terms);
      }
      std::vector<Index> support;
      for (const auto& term : terms) support.push_back(term.first);
      std::sort(support.begin(), support.end());
      support.erase(std::unique(support.begin(), support.end()), support.end());
      if (children.empty()) continue;
      std::vector<Vec3d> restSupport;
      for (Index v : support) restSupport.push_back(mesh.positions[v]);
      const double size = netSize(restSupport);
      std::vector<Vec3d> weights(support.size());
      prepareTransportFit(restSupport, weights);
      for (const Case& c : motions(1.0)) {
        // The motion of every control point (relative to the support's size, about its first
        // point; a support point with its index there, for "one point moved").
        std::vector<Vec3d> moved(mesh.positions.size());
        std::vector<std::size_t> indexInSupport(mesh.positions.size(), support.size());
        for (std::size_t j = 0; j < support.size(); ++j) indexInSupport[support[j]] = j;
        for (std::size_t v = 0; v < moved.size(); ++v)
          moved[v] = restSupport[0] + size * c.motion((mesh.positions[v] - restSupport[0]) / size, indexInSupport[v]);
        std::vector<Vec3d> level1(all.size());
        stencils->apply(moved, level1);
        std::vector<Vec3d> movedSupport;
        for (Index v : support) movedSupport.push_back(moved[v]);
        const double rounding0 = mulUp(stepBounds.relativeRounding, maxAbs(mesh.positions));
        const double rounding1 = mulUp(stepBounds.relativeRounding, maxAbs(moved));
        const BoundTransport transport = throughLinearStep(preparedBoundTransport(restSupport, movedSupport, weights),
                                                           stepBounds.absWeightSum, stepBounds.weightSumError, rounding0, rounding1);
        // The fit without the moved point ("one point moved"): exact for the others.
        std::vector<Vec3d> restPart(restSupport.begin() + 1, restSupport.end()), movedPart(movedSupport.begin() + 1, movedSupport.end());
        const BoundTransport partial = throughLinearStep(boundTransport(restPart, movedPart), stepBounds.absWeightSum,
                                                         stepBounds.weightSumError, rounding0, rounding1);
        for (const PatchIndices& child : children) {
          std::vector<Vec3d> restNet, movedNet;
          for (int i = 0; i < child.numControlPoints(); ++i) {
            restNet.push_back(step->child.positions[child.vertices[static_cast<std::size_t>(i)]]);
            movedNet.push_back(level1[child.vertices[static_cast<std::size_t>(i)]]);
          }
          const ValenceTable& table = *findValenceTable(Parametrization::Exact, child.valence);
          const double before = boundPatch(table, restNet.data()).norm;
          const double carried = carriedBound(transport, before);
          ASSERT_TRUE(std::isfinite(carried)) << name << ", " << c.name;
          const double measured = measuredDeviation(child.valence, movedNet);
          const double rounding = 1e-12 * (netSize(movedNet) + glm::length(movedNet[0]));  // (the reference's own)
          EXPECT_LE(measured, carried + rounding) << name << ", input face " << input << ", " << c.name;
          if (std::string(c.name) == "one point moved" && measured > carriedBound(partial, before) + rounding) ++exceededWithoutThePoint;
          seen[static_cast<std::size_t>(child.valence)] = true;
          ++checked;
        }
      }
    }
  }
  EXPECT_GT(checked, 1500u);
  for (int n = 3; n <= 12; ++n) EXPECT_TRUE(seen[static_cast<std::size_t>(n)]) << "valence " << n;
  EXPECT_GT(exceededWithoutThePoint, 0u);  // (the support is needed whole)
  std::printf("%zu child patches checked; %zu exceed the bound carried without the moved point\n", checked, exceededWithoutThePoint);
}

TEST(BoundTransport, RigidAndAffineMotionsCarryTheBoundUnchanged) {
  const std::vector<Net> nets = dataNets(10);
  ASSERT_FALSE(nets.empty());
  const glm::dmat4 rotation = glm::rotate(glm::dmat4(1.0), 2.1, glm::normalize(Vec3d(0.3, 1, -0.4)));
  for (const Net& net : nets) {
    std::vector<Vec3d> rotated(net.points.size()), scaled(net.points.size());
    for (std::size_t i = 0; i < net.points.size(); ++i) {
      rotated[i] = Vec3d(rotation * glm::dvec4(net.points[i], 1.0)) + Vec3d(-4.0, 5.0, 1.0);
      scaled[i] = 2.5 * net.points[i];
    }
    const double size = netSize(net.points);
    const BoundTransport rigid = boundTransport(net.points, rotated);
    EXPECT_LE(rigid.scale, 1.0 + 1e-12);
    EXPECT_GE(rigid.scale, 1.0 - 1e-12);  // (an upper bound of ||A|| = 1)
    EXPECT_LE(rigid.offset, 1e-12 * (size + 10.0));
    EXPECT_GE(rigid.shrink, 1.0 - 1e-12);  // (a lower bound of the smallest singular value, 1)
    EXPECT_GE(carriedLowerBound(rigid, size), size * (1.0 - 1e-12) - rigid.offset);
    const BoundTransport doubled = boundTransport(net.points, scaled);
    EXPECT_NEAR(doubled.scale, 2.5, 1e-9);
    EXPECT_LE(doubled.offset, 1e-12 * (size + 10.0));
  }
}

TEST(BoundTransport, DegenerateNetsGiveValidOrInfiniteTransports) {
  // A planar net (the plain fit is singular): moved within its plane and out of it.
  std::vector<Vec3d> planar, lifted, shifted;
  for (int i = 0; i < 12; ++i) {
    const Vec3d p(std::cos(i), std::sin(2.0 * i), 0.0);
    planar.push_back(p);
    shifted.push_back(p + Vec3d(1.0, 2.0, 3.0));
    lifted.push_back(p + Vec3d(0.0, 0.0, 0.1 * p.x * p.x));
  }
  const BoundTransport inPlane = boundTransport(planar, shifted);
  EXPECT_NEAR(inPlane.scale, 1.0, 1e-6);
  EXPECT_LE(inPlane.offset, 1e-12);
  const BoundTransport out = boundTransport(planar, lifted);
  ASSERT_TRUE(std::isfinite(out.scale) && std::isfinite(out.offset));
  // Whatever (A, t) the fit chose, the residuals it certifies are at least those of the best
  // affine map, which leaves the quadratic lift: an offset of 0 would be a wrong bound.
  EXPECT_GT(out.offset, 0.01);
  // All points equal: the identity's translation.
  const std::vector<Vec3d> point(9, Vec3d(1.0, 1.0, 1.0));
  std::vector<Vec3d> spread(point);
  spread[3] += Vec3d(0.0, 0.5, 0.0);
  const BoundTransport single = boundTransport(point, spread);
  EXPECT_NEAR(single.scale, 1.0, 1e-14);
  EXPECT_GE(single.offset, 2.0 * 0.5 * 8.0 / 9.0);  // (the moved point's residual against the mean shift)
  // Non-finite points and mismatched nets: no bound.
  std::vector<Vec3d> bad(shifted);
  bad[5].y = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(carriedBound(boundTransport(planar, bad), 1.0), kInfinity);
  EXPECT_EQ(carriedBound(boundTransport(planar, std::vector<Vec3d>(3, Vec3d(0.0))), 1.0), kInfinity);
  EXPECT_EQ(carriedBound(boundTransport({}, {}), 1.0), kInfinity);
}

TEST(BoundTransport, CarriedBoundNeverComesFromANaN) {
  const BoundTransport unit{1.0, 0.5};
  EXPECT_EQ(carriedBound(unit, std::numeric_limits<double>::quiet_NaN()), kInfinity);
  EXPECT_EQ(carriedBound(unit, kInfinity), kInfinity);
  EXPECT_EQ(carriedBound(unit, -1.0), kInfinity);
  EXPECT_EQ(carriedBound({kInfinity, kInfinity}, 0.0), kInfinity);
  EXPECT_GE(carriedBound(unit, 0.25), 0.75);
  EXPECT_GE(carriedBound({1.0 + 1e-16, 0.1}, 0.2), 0.30000000000000004);  // (rounded up, never down)
  // Through a step: a NaN or negative argument gives no bound; else the offset grows by the
  // weights' sum error times |t| and the rounding (sqrt(3) per coordinate, the after's plus
  // the before's scaled by ||A||).
  const BoundTransport moved{2.0, 0.5, 1.0, 10.0};
  EXPECT_EQ(carriedBound(throughLinearStep(moved, std::numeric_limits<double>::quiet_NaN(), 0.0, 0.0, 0.0), 1.0), kInfinity);
  EXPECT_EQ(carriedBound(throughLinearStep(moved, 1.0, -1.0, 0.0, 0.0), 1.0), kInfinity);
  const BoundTransport stepped = throughLinearStep(moved, 1.0, 1e-3, 1e-4, 2e-4);
  EXPECT_EQ(stepped.scale, 2.0);
  EXPECT_GE(stepped.offset, 2.0 * (0.25 + 1e-3 * 10.0 + std::sqrt(3.0) * (2e-4 + 2.0 * 1e-4)));
  EXPECT_LE(stepped.offset, 1.0000001 * 2.0 * (0.25 + 1e-3 * 10.0 + std::sqrt(3.0) * (2e-4 + 2.0 * 1e-4)));
}

}  // namespace
}  // namespace loopbound::bounds
