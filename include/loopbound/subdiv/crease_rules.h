// OpenSubdiv's creasing rules as data and small functions (STYLE.md #2; issue 5), knowing
// no mesh type: sharpness classification and decay per level (Sdc::Crease, sdc/crease.h and
// crease.cpp: uniform and Chaikin methods), the choice of vertex rule from the vertex
// sharpness and the number of sharp incident edges (smooth / dart / crease / corner), and
// the fractional weight that blends the parent's and the child's vertex masks when a
// semi-sharp feature decays to smooth during one step (Sdc::Scheme::ComputeVertexVertexMask).
// Sharpness is float, as in OpenSubdiv, and every operation is evaluated in float in
// OpenSubdiv's order, so the values are bit-identical (tests/test_loop_rules.cpp compares
// them with Sdc::Crease).
//
// A mesh's feature state at one level is a sharpness per edge and per vertex; the rules of
// every vertex at that level follow from it (vertexRule), which is what OpenSubdiv's Vtr
// tags amount to for uniform refinement (Vtr::Refinement::reclassifySemisharpVertices).
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "loopbound/subdiv/loop_rules.h"

namespace loopbound::loop {

/// Sdc::Crease::SHARPNESS_INFINITE: sharpness >= 10 never decays.
inline constexpr float kInfiniteSharpness = 10.0f;

inline constexpr bool isSmooth(float s) { return s <= 0.0f; }
inline constexpr bool isSharp(float s) { return s > 0.0f; }
inline constexpr bool isInfinite(float s) { return s >= kInfiniteSharpness; }
inline constexpr bool isSemiSharp(float s) { return s > 0.0f && s < kInfiniteSharpness; }

/// Sdc::Options::CreasingMethod (`t creasemethod`: 0 or "normal"/"uniform", 1 or "chaikin").
enum class CreaseMethod : std::uint8_t { Uniform, Chaikin };

/// Sdc::Crease::Rule; the values are OpenSubdiv's bits.
enum class VertexRule : std::uint8_t { Smooth = 1, Dart = 2, Crease = 4, Corner = 8 };

/// Sharpness after one level (Sdc::Crease::SubdivideUniformSharpness / SubdivideVertexSharpness,
/// also Chaikin's rule for vertices): smooth stays 0, infinite stays infinite, s > 1 becomes
/// s - 1, 0 < s <= 1 becomes 0. O(1).
inline constexpr float decrementSharpness(float s) {
  if (isSmooth(s)) return 0.0f;
  if (isInfinite(s)) return kInfiniteSharpness;
  if (s > 1.0f) return s - 1.0f;
  return 0.0f;
}

/// Sdc::Crease::DetermineVertexVertexRule: a sharp vertex is a corner; otherwise 0, 1, 2 or
/// more sharp incident edges give smooth, dart, crease, corner. O(1).
inline constexpr VertexRule vertexRule(float vertexSharpness, int sharpEdgeCount) {
  if (isSharp(vertexSharpness)) return VertexRule::Corner;
  if (sharpEdgeCount > 2) return VertexRule::Corner;
  return static_cast<VertexRule>(1 << sharpEdgeCount);
}

/// Sharpness of the child edge at end vertex w of an edge of sharpness `edgeSharpness`
/// (Sdc::Crease::SubdivideEdgeSharpnessAtVertex). `aroundEndVertex` holds the sharpness of
/// every edge at w (including this one). Uniform: decrementSharpness. Chaikin: a semi-sharp
/// edge takes 3/4 of its sharpness plus 1/4 of the mean of the other semi-sharp edges at w,
/// minus 1. O(valence of w).
inline float subdivideEdgeSharpnessAtVertex(float edgeSharpness, std::span<const float> aroundEndVertex,
                                            CreaseMethod method) {
  if (method == CreaseMethod::Uniform || aroundEndVertex.size() < 2) return decrementSharpness(edgeSharpness);
  if (isSmooth(edgeSharpness)) return 0.0f;
  if (isInfinite(edgeSharpness)) return kInfiniteSharpness;
  float sharpSum = 0.0f;
  int sharpCount = 0;
  for (float s : aroundEndVertex)
    if (isSemiSharp(s)) {
      ++sharpCount;
      sharpSum += s;
    }
  if (sharpCount > 1) {
    const float averageOfOthers = (sharpSum - edgeSharpness) / static_cast<float>(sharpCount - 1);
    edgeSharpness = (0.75f * edgeSharpness) + (0.25f * averageOfOthers);
  }
  edgeSharpness -= 1.0f;
  return isSharp(edgeSharpness) ? edgeSharpness : 0.0f;
}

/// First and last sharp edge of a vertex's edges in ring order
/// (Sdc::Crease::GetSharpEdgePairOfCrease). Precondition: one exists. O(valence).
inline std::array<int, 2> creaseEnds(std::span<const float> s) {
  int first = 0, last = static_cast<int>(s.size()) - 1;
  while (isSmooth(s[first])) ++first;
  while (isSmooth(s[last])) --last;
  return {first, last};
}

/// Weights of vertex rule `rule` (Loop's assign{Smooth,Crease,Corner}MaskForVertex) for a
/// vertex whose ring edges have sharpness `s`: returns the centre weight, writes one
/// weight per ring edge into `ring`. `smooth` is the smooth mask of valence s.size()
/// (interiorVertexMask, passed in so callers can tabulate it). O(valence).
inline double vertexRuleMask(VertexRule rule, std::span<const float> s, VertexMask smooth, std::vector<double>& ring) {
  ring.assign(s.size(), 0.0);
  if (rule == VertexRule::Smooth || rule == VertexRule::Dart) {
    std::fill(ring.begin(), ring.end(), smooth.ring);
    return smooth.center;
  }
  if (rule == VertexRule::Crease) {
    constexpr CreaseVertexMask crease = creaseVertexMask();
    const auto [first, last] = creaseEnds(s);
    ring[first] = ring[last] = crease.creaseEnd;
    return crease.center;
  }
  return cornerVertexMask().center;
}

/// Weight of the parent's mask when a vertex's rule changes during a step
/// (Sdc::Crease::ComputeFractionalWeightAtVertex; the child's mask gets 1 - weight): the mean
/// sharpness of the features that become smooth (the vertex itself if its sharpness decays
/// to 0; each incident edge of sharpness <= 1 (uniform) or whose child is smooth (Chaikin)),
/// clamped to 1. `parentEdges` and `childEdges` are the incident edges' sharpness before and
/// after the step, in the same order. O(valence).
inline float fractionalWeightAtVertex(float parentVertexSharpness, float childVertexSharpness,
                                      std::span<const float> parentEdges, std::span<const float> childEdges,
                                      CreaseMethod method) {
  int transitionCount = 0;
  float transitionSum = 0.0f;
  if (isSharp(parentVertexSharpness) && isSmooth(childVertexSharpness)) {
    transitionCount = 1;
    transitionSum = parentVertexSharpness;
  }
  for (std::size_t i = 0; i < parentEdges.size(); ++i) {
    const float s = parentEdges[i];
    const bool becomesSmooth = method == CreaseMethod::Uniform ? (isSharp(s) && s <= 1.0f)
                                                               : (isSharp(s) && isSmooth(childEdges[i]));
    if (becomesSmooth) {
      transitionSum += s;
      ++transitionCount;
    }
  }
  if (transitionCount == 0) return 0.0f;
  const float weight = transitionSum / static_cast<float>(transitionCount);
  return weight > 1.0f ? 1.0f : weight;
}

}  // namespace loopbound::loop
