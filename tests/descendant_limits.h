// The exact limit points of a patch's descendants, as a lower bound of its deviation from
// its linear interpolant: shared by tests/test_bound_transport.cpp and
// bench/experiment_bound_transport.cpp (which checks carried bounds against it).
#pragma once

#include <algorithm>
#include <array>
#include <cstddef>
#include <vector>

#include <glm/geometric.hpp>

#include "loopbound/bounds/patch.h"
#include "loopbound/bounds/tables.h"
#include "loopbound/core/types.h"

namespace loopbound::testing {

/// The largest distance of the exact limit points at the corners of the descendants three
/// levels below the patch (net `net`, valence n) to its linear interpolant (through its
/// corner limits): a lower bound of the patch's deviation |x - L|, 45 points. The child
/// convention of patch.h: child 0 keeps the valence at corner 0, the others are regular.
inline double measuredDeviation(int valence, const std::vector<Vec3d>& net) {
  using bounds::kRegularValence, bounds::kRegularControlPoints, bounds::PatchStencils;
  const PatchStencils& top = PatchStencils::forValence(valence);
  const std::array<Vec3d, 3> corner{top.cornerLimit(0, net.data()), top.cornerLimit(1, net.data()), top.cornerLimit(2, net.data())};
  using Bary = std::array<double, 3>;
  struct Node {
    int valence;
    std::vector<Vec3d> net;
    std::array<Bary, 3> lambda;
  };
  std::vector<Node> level{{valence, net, {Bary{1, 0, 0}, Bary{0, 1, 0}, Bary{0, 0, 1}}}};
  const std::size_t stride = static_cast<std::size_t>(std::max(valence + 6, kRegularControlPoints));
  std::vector<Vec3d> children(4 * stride);
  double largest = 0.0;
  for (int l = 0; l <= 3; ++l) {
    std::vector<Node> next;
    for (const Node& node : level) {
      const PatchStencils& stencils = PatchStencils::forValence(node.valence);
      for (int j = 0; j < 3; ++j) {
        const Bary& w = node.lambda[static_cast<std::size_t>(j)];
        largest = std::max(largest, glm::length(stencils.cornerLimit(j, node.net.data()) - (w[0] * corner[0] + w[1] * corner[1] + w[2] * corner[2])));
      }
      if (l == 3) continue;
      stencils.childNets(node.net.data(), children.data(), stride);
      auto mid = [&](int a, int b) {
        Bary m{};
        for (std::size_t i = 0; i < 3; ++i) m[i] = 0.5 * (node.lambda[static_cast<std::size_t>(a)][i] + node.lambda[static_cast<std::size_t>(b)][i]);
        return m;
      };
      const Bary m01 = mid(0, 1), m12 = mid(1, 2), m20 = mid(2, 0);
      const std::array<std::array<Bary, 3>, 4> childLambda{
          {{node.lambda[0], m01, m20}, {m01, node.lambda[1], m12}, {m20, m12, node.lambda[2]}, {m12, m20, m01}}};
      for (std::size_t c = 0; c < 4; ++c) {
        const int childValence = c == 0 ? node.valence : kRegularValence;
        const auto begin = children.begin() + static_cast<std::ptrdiff_t>(c * stride);
        next.push_back({childValence, std::vector<Vec3d>(begin, begin + childValence + 6), childLambda[c]});
      }
    }
    level.swap(next);
  }
  return largest;
}

}  // namespace loopbound::testing
