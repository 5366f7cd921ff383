// loop_rules.h against OpenSubdiv's Sdc::Scheme<SCHEME_LOOP>, queried through its public
// mask interface with a minimal vertex/edge neighbourhood adapter, valences 3..128 (loopbound::bounds::kMaxValence), 1e-15.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
#include <opensubdiv/sdc/crease.h>
#include <opensubdiv/sdc/loopScheme.h>
#include <opensubdiv/sdc/options.h>
#include <opensubdiv/sdc/scheme.h>
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif

#include "loopbound/bounds/tables.h"
#include "loopbound/subdiv/crease_rules.h"
#include "loopbound/subdiv/loop_rules.h"

namespace {

namespace Sdc = OpenSubdiv::Sdc;
namespace loop = loopbound::loop;
using LoopScheme = Sdc::Scheme<Sdc::SCHEME_LOOP>;

constexpr double kTolerance = 1e-15;

/// The VERTEX neighbourhood Sdc asks about: n edges (and n faces for an interior vertex),
/// a vertex sharpness and per-edge sharpnesses. Sharpness does not decay in these tests.
struct VertexNeighborhood {
  int edges = 0, faces = 0;
  float sharpness = 0.0f;
  std::vector<float> edgeSharpness;

  int GetNumEdges() const { return edges; }
  int GetNumFaces() const { return faces; }
  float GetSharpness() const { return sharpness; }
  float* GetSharpnessPerEdge(float* out) const {
    for (int i = 0; i < edges; ++i) out[i] = edgeSharpness[i];
    return out;
  }
  float GetChildSharpness(const Sdc::Crease&) const { return sharpness; }
  float* GetChildSharpnessPerEdge(const Sdc::Crease&, float* out) const { return GetSharpnessPerEdge(out); }
};

struct EdgeNeighborhood {
  int faces = 2;
  float sharpness = 0.0f;
  int GetNumFaces() const { return faces; }
  float GetSharpness() const { return sharpness; }
  void GetChildSharpnesses(const Sdc::Crease&, float out[2]) const { out[0] = out[1] = sharpness; }
};

/// Sdc's MASK concept over owned storage (double weights).
struct Mask {
  using Weight = double;
  std::vector<double> vertex = std::vector<double>(4), edge = std::vector<double>(128),
                      face = std::vector<double>(128);
  int vCount = 0, eCount = 0, fCount = 0;
  bool faceCenters = false;

  int GetNumVertexWeights() const { return vCount; }
  int GetNumEdgeWeights() const { return eCount; }
  int GetNumFaceWeights() const { return fCount; }
  void SetNumVertexWeights(int n) { vCount = n; }
  void SetNumEdgeWeights(int n) { eCount = n; }
  void SetNumFaceWeights(int n) { fCount = n; }
  double& VertexWeight(int i) { return vertex[i]; }
  double& EdgeWeight(int i) { return edge[i]; }
  double& FaceWeight(int i) { return face[i]; }
  double const& VertexWeight(int i) const { return vertex[i]; }
  double const& EdgeWeight(int i) const { return edge[i]; }
  double const& FaceWeight(int i) const { return face[i]; }
  bool AreFaceWeightsForFaceCenters() const { return faceCenters; }
  void SetFaceWeightsForFaceCenters(bool on) { faceCenters = on; }
};

VertexNeighborhood interiorVertex(int n) { return {n, n, 0.0f, std::vector<float>(n, 0.0f)}; }

LoopScheme scheme() {
  Sdc::Options options;
  options.SetVtxBoundaryInterpolation(Sdc::Options::VTX_BOUNDARY_EDGE_ONLY);
  return LoopScheme(options);
}

TEST(LoopRules, InteriorVertexMaskMatchesSdc) {
  for (int n = 3; n <= loopbound::bounds::kMaxValence; ++n) {
    Mask mask;
    scheme().ComputeVertexVertexMask(interiorVertex(n), mask, Sdc::Crease::RULE_SMOOTH);
    const loop::VertexMask ours = loop::interiorVertexMask(n);
    ASSERT_EQ(mask.GetNumVertexWeights(), 1);
    ASSERT_EQ(mask.GetNumEdgeWeights(), n);
    EXPECT_NEAR(ours.center, mask.VertexWeight(0), kTolerance) << "n = " << n;
    for (int i = 0; i < n; ++i) EXPECT_NEAR(ours.ring, mask.EdgeWeight(i), kTolerance) << "n = " << n;
    // Affine invariance: the weights sum to one.
    EXPECT_NEAR(ours.center + n * ours.ring, 1.0, kTolerance);
  }
}

TEST(LoopRules, RuleDeterminedBySdcIsSmoothForUntaggedVertices) {
  // Without a given rule Sdc derives it from the sharpness; untagged vertices are smooth.
  for (int n : {3, 6, 17}) {
    Mask mask;
    scheme().ComputeVertexVertexMask(interiorVertex(n), mask);
    EXPECT_NEAR(loop::interiorVertexMask(n).center, mask.VertexWeight(0), kTolerance);
  }
}

TEST(LoopRules, InteriorLimitMaskMatchesSdc) {
  for (int n = 3; n <= loopbound::bounds::kMaxValence; ++n) {
    Mask mask;
    scheme().ComputeVertexLimitMask(interiorVertex(n), mask, Sdc::Crease::RULE_SMOOTH);
    const loop::VertexMask ours = loop::interiorLimitMask(n);
    EXPECT_NEAR(ours.center, mask.VertexWeight(0), kTolerance) << "n = " << n;
    for (int i = 0; i < n; ++i) EXPECT_NEAR(ours.ring, mask.EdgeWeight(i), kTolerance) << "n = " << n;
    EXPECT_NEAR(ours.center + n * ours.ring, 1.0, kTolerance);
  }
}

TEST(LoopRules, InteriorTangentMasksMatchSdc) {
  for (int n = 3; n <= loopbound::bounds::kMaxValence; ++n) {
    Mask position, tangent0, tangent1;
    scheme().ComputeVertexLimitMask(interiorVertex(n), position, tangent0, tangent1, Sdc::Crease::RULE_SMOOTH);
    EXPECT_EQ(tangent0.VertexWeight(0), 0.0);
    EXPECT_EQ(tangent1.VertexWeight(0), 0.0);
    for (int k = 0; k < n; ++k) {
      EXPECT_NEAR(loop::interiorTangentWeight(n, k, 0), tangent0.EdgeWeight(k), kTolerance) << n << " " << k;
      EXPECT_NEAR(loop::interiorTangentWeight(n, k, 1), tangent1.EdgeWeight(k), kTolerance) << n << " " << k;
    }
  }
}

TEST(LoopRules, RegularValenceIsExact) {
  // n = 6 must be the exact dyadic weights (OpenSubdiv special-cases it).
  EXPECT_EQ(loop::interiorVertexMask(6).center, 0.625);
  EXPECT_EQ(loop::interiorVertexMask(6).ring, 0.0625);
  EXPECT_EQ(loop::interiorLimitMask(6).center, 0.5);
  EXPECT_EQ(loop::interiorLimitMask(6).ring, 1.0 / 12.0);
  // The general formula gives the same values to rounding.
  EXPECT_NEAR(loop::loopBeta(6), 0.0625, kTolerance);
}

TEST(LoopRules, EdgeMasksMatchSdc) {
  Mask smooth;
  scheme().ComputeEdgeVertexMask(EdgeNeighborhood{2, 0.0f}, smooth, Sdc::Crease::RULE_SMOOTH,
                                 Sdc::Crease::RULE_SMOOTH);
  ASSERT_EQ(smooth.GetNumVertexWeights(), 2);
  ASSERT_EQ(smooth.GetNumFaceWeights(), 2);
  ASSERT_FALSE(smooth.AreFaceWeightsForFaceCenters());  // face weights = opposite vertices
  const loop::EdgeMask ours = loop::interiorEdgeMask();
  EXPECT_NEAR(ours.endpoint, smooth.VertexWeight(0), kTolerance);
  EXPECT_NEAR(ours.endpoint, smooth.VertexWeight(1), kTolerance);
  EXPECT_NEAR(ours.opposite, smooth.FaceWeight(0), kTolerance);
  EXPECT_NEAR(ours.opposite, smooth.FaceWeight(1), kTolerance);

  Mask sharp;
  scheme().ComputeEdgeVertexMask(EdgeNeighborhood{2, Sdc::Crease::SHARPNESS_INFINITE}, sharp);
  const loop::EdgeMask crease = loop::creaseEdgeMask();
  EXPECT_NEAR(crease.endpoint, sharp.VertexWeight(0), kTolerance);
  EXPECT_NEAR(crease.endpoint, sharp.VertexWeight(1), kTolerance);
  for (int i = 0; i < sharp.GetNumFaceWeights(); ++i) EXPECT_NEAR(crease.opposite, sharp.FaceWeight(i), kTolerance);
}

TEST(LoopRules, CreaseAndCornerMasksMatchSdc) {
  for (int n = 3; n <= loopbound::bounds::kMaxValence; n += 7) {
    // Two infinitely sharp edges (0 and n/2) make an interior crease vertex.
    VertexNeighborhood v = interiorVertex(n);
    v.edgeSharpness[0] = v.edgeSharpness[n / 2] = Sdc::Crease::SHARPNESS_INFINITE;
    Mask refine, limit;
    scheme().ComputeVertexVertexMask(v, refine);
    scheme().ComputeVertexLimitMask(v, limit, Sdc::Crease::RULE_CREASE);
    const loop::CreaseVertexMask ours = loop::creaseVertexMask(), oursLimit = loop::creaseLimitMask();
    EXPECT_NEAR(ours.center, refine.VertexWeight(0), kTolerance) << n;
    EXPECT_NEAR(oursLimit.center, limit.VertexWeight(0), kTolerance) << n;
    for (int i = 0; i < n; ++i) {
      const bool end = i == 0 || i == n / 2;
      EXPECT_NEAR(end ? ours.creaseEnd : 0.0, refine.EdgeWeight(i), kTolerance) << n << " " << i;
      EXPECT_NEAR(end ? oursLimit.creaseEnd : 0.0, limit.EdgeWeight(i), kTolerance) << n << " " << i;
    }

    VertexNeighborhood corner = interiorVertex(n);
    corner.sharpness = Sdc::Crease::SHARPNESS_INFINITE;
    Mask cornerMask;
    scheme().ComputeVertexVertexMask(corner, cornerMask);
    EXPECT_NEAR(loop::cornerVertexMask().center, cornerMask.VertexWeight(0), kTolerance);
    for (int i = 0; i < cornerMask.GetNumEdgeWeights(); ++i)
      EXPECT_NEAR(loop::cornerVertexMask().ring, cornerMask.EdgeWeight(i), kTolerance);
  }
}

// ---- crease_rules.h against Sdc::Crease, bit for bit (float, OpenSubdiv's order) ----

Sdc::Crease sdcCrease(loop::CreaseMethod method) {
  Sdc::Options options;
  options.SetCreasingMethod(method == loop::CreaseMethod::Chaikin ? Sdc::Options::CREASE_CHAIKIN
                                                                  : Sdc::Options::CREASE_UNIFORM);
  return Sdc::Crease(options);
}

/// Sharpness values that exercise every branch: smooth, negative, tiny, exactly 1, around
/// integers, fractional, infinite and beyond.
const std::vector<float> kSharpness = {-1.0f, 0.0f, 1e-6f, 0.25f, 0.5f, 0.999f, 1.0f, 1.001f, 1.5f,
                                       2.0f,  2.3f, 3.0f, 4.75f, 9.5f, 9.99f, 10.0f, 12.0f};

TEST(CreaseRules, ClassificationAndDecayEqualSdc) {
  const Sdc::Crease sdc = sdcCrease(loop::CreaseMethod::Uniform);
  for (float s : kSharpness) {
    EXPECT_EQ(loop::isSmooth(s), Sdc::Crease::IsSmooth(s)) << s;
    EXPECT_EQ(loop::isSharp(s), Sdc::Crease::IsSharp(s)) << s;
    EXPECT_EQ(loop::isInfinite(s), Sdc::Crease::IsInfinite(s)) << s;
    EXPECT_EQ(loop::isSemiSharp(s), Sdc::Crease::IsSemiSharp(s)) << s;
    EXPECT_EQ(loop::decrementSharpness(s), sdc.SubdivideUniformSharpness(s)) << s;
    EXPECT_EQ(loop::decrementSharpness(s), sdc.SubdivideVertexSharpness(s)) << s;
  }
  EXPECT_EQ(loop::kInfiniteSharpness, Sdc::Crease::SHARPNESS_INFINITE);
}

TEST(CreaseRules, VertexRuleEqualsSdc) {
  const Sdc::Crease sdc = sdcCrease(loop::CreaseMethod::Uniform);
  for (float vertexSharpness : {0.0f, -0.5f, 0.5f, 10.0f})
    for (int sharpEdges = 0; sharpEdges <= 6; ++sharpEdges)
      EXPECT_EQ(static_cast<int>(loop::vertexRule(vertexSharpness, sharpEdges)),
                static_cast<int>(sdc.DetermineVertexVertexRule(vertexSharpness, sharpEdges)))
          << vertexSharpness << " " << sharpEdges;
}

/// Deterministic sharpness patterns around a vertex of n edges.
std::vector<std::vector<float>> sharpnessPatterns(int n) {
  std::vector<std::vector<float>> patterns;
  for (std::size_t seed = 0; seed < 40; ++seed) {
    std::vector<float> p(n);
    for (int i = 0; i < n; ++i) {
      const std::size_t pick = (seed * 7 + static_cast<std::size_t>(i) * (seed % 5 + 3)) % (kSharpness.size() + 4);
      p[i] = pick < kSharpness.size() ? kSharpness[pick] : 0.0f;  // smooth edges are common
    }
    patterns.push_back(p);
  }
  return patterns;
}

TEST(CreaseRules, EdgeSharpnessDecayEqualsSdcForBothMethods) {
  for (loop::CreaseMethod method : {loop::CreaseMethod::Uniform, loop::CreaseMethod::Chaikin}) {
    const Sdc::Crease sdc = sdcCrease(method);
    for (int n = 1; n <= 9; ++n)
      for (const std::vector<float>& around : sharpnessPatterns(n)) {
        std::vector<float> children(n);
        sdc.SubdivideEdgeSharpnessesAroundVertex(n, around.data(), children.data());
        for (int i = 0; i < n; ++i) {
          const float ours = loop::subdivideEdgeSharpnessAtVertex(around[i], around, method);
          EXPECT_EQ(ours, sdc.SubdivideEdgeSharpnessAtVertex(around[i], n, around.data())) << n << " " << i;
          EXPECT_EQ(ours, children[i]) << "around-vertex form, n " << n << " edge " << i;
        }
      }
  }
}

TEST(CreaseRules, FractionalWeightEqualsSdcForBothMethods) {
  for (loop::CreaseMethod method : {loop::CreaseMethod::Uniform, loop::CreaseMethod::Chaikin}) {
    const Sdc::Crease sdc = sdcCrease(method);
    for (int n = 2; n <= 8; ++n)
      for (const std::vector<float>& parent : sharpnessPatterns(n)) {
        std::vector<float> child(n);
        sdc.SubdivideEdgeSharpnessesAroundVertex(n, parent.data(), child.data());
        for (float vertexSharpness : {0.0f, 0.5f, 1.0f, 1.5f, 10.0f}) {
          const float childVertex = sdc.SubdivideVertexSharpness(vertexSharpness);
          EXPECT_EQ(loop::fractionalWeightAtVertex(vertexSharpness, childVertex, parent, child, method),
                    sdc.ComputeFractionalWeightAtVertex(vertexSharpness, childVertex, n, parent.data(), child.data()))
              << n << " " << vertexSharpness;
        }
      }
  }
}

}  // namespace
