// Experiment for docs/design/regular-tiles.md (not a benchmark, not a guarantee): how much
// larger is an a-priori bound for every sub-triangle of a regular patch, from the second
// differences of its net, than the largest table bound (boundPatch) of the 4^k sub-patches
// at depth k that subdividing finds? Prints the ratio's distribution per depth.
//
//   experiment_regular_tiles MESH... (default: data/demo.obj and, if present, bumpy, fuze and
//   koala_600 of ../shared/data)
//
// The a-priori bound, per patch: M_d = the largest |c(p + e_d) - 2 c(p) + c(p - e_d)| over
// the net's triples along lattice direction d (e1, e2, e3 = e2 - e1), which bounds |D_d^2 x|
// on the patch (box-spline derivative formula, the reduced box spline a partition of unity);
// then |x - L_tau| <= h^2 C for every sub-triangle tau of size h, C the largest value of
// 1/2 sum_i lambda_i B(v_i - p) over the unit up and down triangles with
// B(a, b) = |a^2 + ab| M_1 + |b^2 + ab| M_2 + |ab| M_3 (w = a e1 + b e2). C is found by
// sampling p here, so the printed ratios are estimates (regular-tiles.md lists the caveats).
// A necessary check of the bound itself: on every sub-triangle tau at depth k <= 3, the exact
// limit points at the corners of its descendants three levels down (cornerLimit of their
// nets, 45 dyadic points) must be within h^2 C of tau's linear interpolant; the largest
// measured / a-priori ratio is printed (above 1 would refute the bound).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "loopbound/bounds/estimator.h"
#include "loopbound/bounds/patch.h"
#include "loopbound/bounds/tables.h"
#include "loopbound/mesh/io.h"
#include "loopbound/mesh/topology.h"

namespace {

using namespace loopbound;

constexpr int kMaxDepth = 4;
constexpr int kCheckDepth = 3;  ///< sub-triangles checked against exact limit points down to this depth
constexpr int kCheckLevels = 3; ///< levels below each checked sub-triangle for its limit points

/// Largest |x(p) - L(p)| over the corners of the descendants `levels` below the patch with
/// net `net` (L the linear interpolant of its corner limits; patch.h's child convention for
/// the descendants' parameters). O(4^levels) child nets.
double measuredDeviation(const bounds::PatchStencils& stencils, const std::vector<Vec3d>& net, int levels) {
  const std::array<Vec3d, 3> corner{stencils.cornerLimit(0, net.data()), stencils.cornerLimit(1, net.data()),
                                    stencils.cornerLimit(2, net.data())};
  struct Node {
    std::vector<Vec3d> net;
    std::array<std::array<double, 3>, 3> lambda;  // barycentric coordinates of its corners
  };
  std::vector<Node> level{{net, {{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}}}};
  double largest = 0.0;
  std::vector<Vec3d> children(48);
  for (int l = 0; l <= levels; ++l) {
    std::vector<Node> next;
    for (const Node& n : level) {
      for (int j = 0; j < 3; ++j) {
        const auto& w = n.lambda[static_cast<std::size_t>(j)];
        const Vec3d linear = w[0] * corner[0] + w[1] * corner[1] + w[2] * corner[2];
        largest = std::max(largest, glm::length(stencils.cornerLimit(j, n.net.data()) - linear));
      }
      if (l == levels) continue;
      stencils.childNets(n.net.data(), children.data(), 12);
      auto mid = [&](int a, int b) {
        std::array<double, 3> m{};
        for (int i = 0; i < 3; ++i) m[static_cast<std::size_t>(i)] = 0.5 * (n.lambda[static_cast<std::size_t>(a)][static_cast<std::size_t>(i)] + n.lambda[static_cast<std::size_t>(b)][static_cast<std::size_t>(i)]);
        return m;
      };
      const auto a0 = n.lambda[0], a1 = n.lambda[1], a2 = n.lambda[2];
      const auto m01 = mid(0, 1), m12 = mid(1, 2), m20 = mid(2, 0);
      const std::array<std::array<std::array<double, 3>, 3>, 4> childLambda{
          {{a0, m01, m20}, {m01, a1, m12}, {m20, m12, a2}, {m12, m20, m01}}};
      for (int c = 0; c < 4; ++c)
        next.push_back({std::vector<Vec3d>(children.begin() + 12 * c, children.begin() + 12 * c + 12),
                        childLambda[static_cast<std::size_t>(c)]});
    }
    level.swap(next);
  }
  return largest;
}
constexpr std::size_t kPatchesPerMesh = 400;

/// Lattice coordinates (a, b), domain point = a e1 + b e2, of the regular net's points.
std::array<std::array<int, 2>, 12> latticeCoordinates(const bounds::ValenceTable& table) {
  std::array<std::array<int, 2>, 12> ab{};
  for (int i = 0; i < 12; ++i) {
    const double b = table.domainV[i] / (std::sqrt(3.0) / 2.0), a = table.domainU[i] - 0.5 * b;
    ab[static_cast<std::size_t>(i)] = {static_cast<int>(std::lround(a)), static_cast<int>(std::lround(b))};
  }
  return ab;
}

/// C of the header comment, by sampling p on a barycentric grid of 40 steps.
double unitConstant(const std::array<double, 3>& m) {
  constexpr double kTriangles[2][3][2] = {{{0, 0}, {1, 0}, {0, 1}}, {{1, 0}, {1, 1}, {0, 1}}};
  constexpr int kSteps = 40;
  double largest = 0.0;
  for (const auto& tri : kTriangles)
    for (int i = 0; i <= kSteps; ++i)
      for (int j = 0; i + j <= kSteps; ++j) {
        const std::array<double, 3> lambda{double(i) / kSteps, double(j) / kSteps, 1.0 - double(i + j) / kSteps};
        double pa = 0.0, pb = 0.0;
        for (int q = 0; q < 3; ++q) pa += lambda[q] * tri[q][0], pb += lambda[q] * tri[q][1];
        double sum = 0.0;
        for (int q = 0; q < 3; ++q) {
          const double a = tri[q][0] - pa, b = tri[q][1] - pb;
          sum += lambda[q] * (std::fabs(a * a + a * b) * m[0] + std::fabs(b * b + a * b) * m[1] + std::fabs(a * b) * m[2]);
        }
        largest = std::max(largest, 0.5 * sum);
      }
  return largest;
}

void runMesh(const std::filesystem::path& path) {
  Expected<TriangleMesh> mesh = readMesh(path);
  if (!mesh) {
    std::fprintf(stderr, "%s: %s\n", path.string().c_str(), mesh.error().what().c_str());
    return;
  }
  Expected<MeshTopology> topology = MeshTopology::build(*mesh);
  if (!topology) return;
  const bounds::ValenceTable& table = *bounds::findValenceTable(bounds::Parametrization::Exact, 6);
  const bounds::PatchStencils& stencils = bounds::PatchStencils::forValence(6);
  const auto ab = latticeCoordinates(table);
  auto pointAt = [&](int a, int b) {
    for (int i = 0; i < 12; ++i)
      if (ab[static_cast<std::size_t>(i)] == std::array<int, 2>{a, b}) return i;
    return -1;
  };
  constexpr int kDirection[3][2] = {{1, 0}, {0, 1}, {-1, 1}};
  std::array<std::vector<double>, kMaxDepth + 1> ratio;
  double worstMeasured = 0.0;  // largest measured / a-priori over the checked sub-triangles
  std::size_t patches = 0;
  for (Index f = 0; f < topology->numFaces() && patches < kPatchesPerMesh; ++f) {
    bounds::PatchIndices indices;
    if (bounds::extractPatch(*topology, f, indices) != bounds::PatchStatus::Ok || indices.valence != 6) continue;
    std::vector<Vec3d> net(12);
    for (int i = 0; i < 12; ++i) net[static_cast<std::size_t>(i)] = mesh->positions[indices.vertices[static_cast<std::size_t>(i)]];
    std::array<double, 3> m{};
    for (int d = 0; d < 3; ++d)
      for (int i = 0; i < 12; ++i) {
        const auto& p = ab[static_cast<std::size_t>(i)];
        const int before = pointAt(p[0] - kDirection[d][0], p[1] - kDirection[d][1]);
        const int after = pointAt(p[0] + kDirection[d][0], p[1] + kDirection[d][1]);
        if (before < 0 || after < 0) continue;
        const Vec3d second = net[static_cast<std::size_t>(after)] - 2.0 * net[static_cast<std::size_t>(i)] +
                             net[static_cast<std::size_t>(before)];
        m[static_cast<std::size_t>(d)] = std::max(m[static_cast<std::size_t>(d)], glm::length(second));
      }
    const double constant = unitConstant(m);
    std::vector<std::vector<Vec3d>> level{net};
    for (int k = 0; k <= kMaxDepth; ++k) {
      double tableBound = 0.0;
      for (const auto& n : level) tableBound = std::max(tableBound, bounds::boundPatch(table, n.data()).norm);
      const double apriori = constant * std::ldexp(1.0, -2 * k);
      ratio[static_cast<std::size_t>(k)].push_back(apriori / tableBound);
      if (k <= kCheckDepth && patches < 100)
        for (const auto& n : level)
          worstMeasured = std::max(worstMeasured, measuredDeviation(stencils, n, kCheckLevels) / apriori);
      if (k == kMaxDepth) break;
      std::vector<std::vector<Vec3d>> next;
      std::vector<Vec3d> children(48);
      for (const auto& n : level) {
        stencils.childNets(n.data(), children.data(), 12);
        for (int c = 0; c < 4; ++c) next.emplace_back(children.begin() + 12 * c, children.begin() + 12 * c + 12);
      }
      level.swap(next);
    }
    ++patches;
  }
  std::printf("%s: %zu regular patches; a-priori bound / largest table bound at depth k\n", path.string().c_str(),
              patches);
  std::printf("  exact limit points (first 100 patches, depth <= %d): largest measured / a-priori %.3f\n", kCheckDepth,
              worstMeasured);
  for (int k = 0; k <= kMaxDepth; ++k) {
    auto& r = ratio[static_cast<std::size_t>(k)];
    if (r.empty()) continue;
    std::sort(r.begin(), r.end());
    std::printf("  depth %d: min %.2f  median %.2f  p90 %.2f  max %.2f\n", k, r.front(), r[r.size() / 2],
                r[r.size() * 9 / 10], r.back());
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::filesystem::path> paths(argv + 1, argv + argc);
  if (paths.empty()) {
    paths.push_back(std::filesystem::path(LOOPBOUND_DATA_DIR) / "demo.obj");
    for (const char* name : {"bumpy.obj", "fuze.obj", "koala_600.obj"}) {
      const auto shared = std::filesystem::path(LOOPBOUND_SHARED_DATA_DIR) / name;
      if (std::filesystem::exists(shared)) paths.push_back(shared);
    }
  }
  for (const auto& path : paths) runMesh(path);
  return 0;
}
