// The tiled refiner's general faces (refine/general_faces.h).
#include "refine/general_faces.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>

#include "loopbound/bounds/regular_tile.h"
#include "loopbound/core/expected.h"
#include "refine/refiner_common.h"

namespace loopbound::refine::detail {

ChildPatch GeneralPatchAccess::child(int k, int code, int rotation, const Vec3d* net, Vec3d* out) const {
  if (isFeatureCode(code)) {
    const FeatureChild& c = features->config(code).child[static_cast<std::size_t>(k)];
    c.net.applyAll(net, out);
    return {c.code, c.rotation};
  }
  const int c = canonicalChild(k, rotation);
  smooth->stencil(code).childNet(c, net, out);
  return {c == 0 ? code : bounds::kRegularValence, rotation};
}

Vec3d GeneralPatchAccess::cornerLimit(int p, int code, int rotation, const Vec3d* net) const {
  if (isFeatureCode(code)) return features->config(code).cornerLimit.apply(p, net);
  return smooth->stencil(code).cornerLimit(canonicalCorner(p, rotation), net);
}

Vec3d GeneralPatchAccess::cornerNormal(int p, int code, int rotation, const Vec3d* net) const {
  if (isFeatureCode(code)) {
    const FeatureConfig& cfg = features->config(code);
    return glm::cross(cfg.cornerTangent.apply(2 * p, net), cfg.cornerTangent.apply(2 * p + 1, net));
  }
  return smooth->stencil(code).cornerNormal(canonicalCorner(p, rotation), net);
}

double GeneralPatchAccess::bound(int code, int rotation, const Vec3d* net, const AffineTarget& target, double eps) const {
  return featureBound(*features, *smooth, code, net, target, eps, /*tight=*/false, rotation).norm;
}

namespace {

/// A cell's corners in lattice coordinates of the depth-d grid (the face's (u, v) times 2^d):
/// integers, exact in double, and childDomain's midpoints of a coarser cell's corners are
/// integers too (they lie on even coordinates of the finer level).
using Domain = std::array<Vec2d, 3>;
/// Lattice index of a corner (an integer-valued coordinate).
int lattice(double x) { return static_cast<int>(x); }

/// Per-thread nets, one per level below the root (the walks are depth first).
Vec3d* levelNets(std::size_t levels, std::size_t stride) {
  thread_local std::vector<Vec3d> storage;
  if (storage.size() < levels * stride) storage.resize(levels * stride);
  return storage.data();
}

/// Depth-first visit of the cells of depth d: leaf(code, rotation, net, corners).
template <class Leaf>
void forEachCell(const GeneralPatchAccess& access, int code, int rotation, const Vec3d* net, int d, Leaf&& leaf) {
  Vec3d* nets = levelNets(static_cast<std::size_t>(d) + 1, access.stride);
  auto visit = [&](auto&& self, int level, int c, int r, const Vec3d* at, const Domain& uv) -> void {
    if (level == d) {
      leaf(c, r, at, uv);
      return;
    }
    Vec3d* child = nets + static_cast<std::size_t>(level) * access.stride;
    for (int k = 0; k < 4; ++k) {
      const ChildPatch p = access.child(k, c, r, at, child);
      self(self, level + 1, p.code, p.rotation, child, childDomain(k, uv));
    }
  };
  const auto n = static_cast<double>(std::int64_t{1} << d);
  visit(visit, 0, code, rotation, net, Domain{Vec2d(0.0, 0.0), Vec2d(n, 0.0), Vec2d(0.0, n)});
}

}  // namespace

void generalGridPoints(const GeneralPatchAccess& access, int code, int rotation, const Vec3d* net, int d,
                       Vec3d* position, Vec3d* normal) {
  const std::size_t n = std::size_t{1} << d, count = (n + 1) * (n + 2) / 2;
  thread_local std::vector<std::uint8_t> done;
  done.assign(count, 0);
  forEachCell(access, code, rotation, net, d, [&](int c, int r, const Vec3d* at, const Domain& uv) {
    for (int p = 0; p < 3; ++p) {
      const std::size_t vertex = bounds::tileVertex(d, lattice(uv[static_cast<std::size_t>(p)].x), lattice(uv[static_cast<std::size_t>(p)].y));
      if (done[vertex]) continue;
      done[vertex] = 1;
      position[vertex] = access.cornerLimit(p, c, r, at);
      if (normal) normal[vertex] = safeNormalize(access.cornerNormal(p, c, r, at));
    }
  });
}

std::size_t sidePointIndex(int depth, int i, int j) {
  const int n = 1 << depth;
  if (j == 0 && i < n) return static_cast<std::size_t>(i);                // side 0, from corner 0
  if (i + j == n && i > 0) return static_cast<std::size_t>(n + j);        // side 1, from corner 1
  return static_cast<std::size_t>(2 * n + (n - j));                       // side 2, from corner 2
}

void generalSideNormals(const GeneralPatchAccess& access, int code, int rotation, const Vec3d* net, int depth, Vec3d* out) {
  const int n = 1 << depth;
  std::fill_n(out, 3 * static_cast<std::size_t>(n), Vec3d(std::numeric_limits<double>::quiet_NaN()));
  Vec3d* nets = levelNets(static_cast<std::size_t>(depth) + 1, access.stride);
  auto onSide = [n](const Vec2d& q) { return q.y == 0.0 || q.x == 0.0 || q.x + q.y == static_cast<double>(n); };
  auto visit = [&](auto&& self, int level, int c, int r, const Vec3d* at, const Domain& uv) -> void {
    if (!isFeatureCode(c)) return;  // smooth below: one normal everywhere
    if (level == depth) {
      const FeatureConfig& cfg = access.features->config(c);
      for (int p = 0; p < 3; ++p) {
        const Vec2d& q = uv[static_cast<std::size_t>(p)];
        if (!cfg.severalNormals[static_cast<std::size_t>(p)] || !onSide(q)) continue;
        Vec3d& normal = out[sidePointIndex(depth, lattice(q.x), lattice(q.y))];
        if (std::isnan(normal.x))
          normal = safeNormalize(glm::cross(cfg.sectorTangent.apply(2 * p, at), cfg.sectorTangent.apply(2 * p + 1, at)));
      }
      return;
    }
    Vec3d* child = nets + static_cast<std::size_t>(level) * access.stride;
    for (int k = 0; k < 4; ++k) {
      const Domain childUv = childDomain(k, uv);
      if (!onSide(childUv[0]) && !onSide(childUv[1]) && !onSide(childUv[2])) continue;
      const ChildPatch p = access.child(k, c, r, at, child);
      self(self, level + 1, p.code, p.rotation, child, childUv);
    }
  };
  visit(visit, 0, code, rotation, net, Domain{Vec2d(0.0, 0.0), Vec2d(n, 0.0), Vec2d(0.0, n)});
}

double generalCellBound(const GeneralPatchAccess& access, int code, int rotation, const Vec3d* net, int d, double eps) {
  double largest = 0.0;
  forEachCell(access, code, rotation, net, d, [&](int c, int r, const Vec3d* at, const Domain&) {
    const AffineTarget target{{Vec2d(0.0, 0.0), Vec2d(1.0, 0.0), Vec2d(0.0, 1.0)},
                              {access.cornerLimit(0, c, r, at), access.cornerLimit(1, c, r, at), access.cornerLimit(2, c, r, at)}};
    largest = largerBound(largest, access.bound(c, r, at, target, eps));
  });
  return largest;
}

double generalPieceBound(const GeneralPatchAccess& access, int code, int rotation, const Vec3d* net, int d, unsigned finer,
                         double eps) {
  const std::int64_t n = std::int64_t{1} << d;
  Vec3d* nets = levelNets(static_cast<std::size_t>(d) + 2, access.stride);
  double largest = 0.0;
  for (std::int64_t j = 0; j < n; ++j)
    for (std::int64_t i = 0; i + j < n; ++i) {
      // The up cell (i, j), cut as forEachGridTriangle cuts it.
      const std::array<bool, 3> cut{j == 0 && (finer & 1u) != 0, i + j + 1 == n && (finer & 2u) != 0, i == 0 && (finer & 4u) != 0};
      const int count = cut[0] + cut[1] + cut[2];
      if (count == 0) continue;
      // Descend to it: at each level the child whose triangle holds its centroid (strictly
      // inside one triangle of every coarser level), in coordinates scaled by 3 (integers:
      // the signs below are exact).
      const Vec2d centroid(static_cast<double>(3 * i + 1), static_cast<double>(3 * j + 1));
      auto inside = [&](const Domain& uv) {
        auto side = [&](const Vec2d& a, const Vec2d& b) {
          return (3.0 * b.x - 3.0 * a.x) * (centroid.y - 3.0 * a.y) - (3.0 * b.y - 3.0 * a.y) * (centroid.x - 3.0 * a.x);
        };
        const double s0 = side(uv[0], uv[1]), s1 = side(uv[1], uv[2]), s2 = side(uv[2], uv[0]);
        return (s0 > 0 && s1 > 0 && s2 > 0) || (s0 < 0 && s1 < 0 && s2 < 0);
      };
      const auto size = static_cast<double>(n);
      Domain uv{Vec2d(0.0, 0.0), Vec2d(size, 0.0), Vec2d(0.0, size)};
      int c = code, r = rotation;
      const Vec3d* at = net;
      for (int level = 0; level < d; ++level) {
        int k = 0;
        while (k < 3 && !inside(childDomain(k, uv))) ++k;
        Vec3d* child = nets + static_cast<std::size_t>(level) * access.stride;
        const ChildPatch p = access.child(k, c, r, at, child);
        c = p.code, r = p.rotation, at = child, uv = childDomain(k, uv);
      }
      const auto ci = static_cast<double>(i), cj = static_cast<double>(j);
      LOOPBOUND_CHECK((uv == Domain{Vec2d(ci, cj), Vec2d(ci + 1.0, cj), Vec2d(ci, cj + 1.0)}));
      // Its corners' and cut sides' limit points (the midpoint of side k is corner k + 1 of
      // triangle child k).
      std::array<Vec3d, 6> position;
      for (int p = 0; p < 3; ++p) position[static_cast<std::size_t>(p)] = access.cornerLimit(p, c, r, at);
      Vec3d* scratch = nets + static_cast<std::size_t>(d) * access.stride;
      for (int k = 0; k < 3; ++k) {
        if (!cut[static_cast<std::size_t>(k)]) continue;  // (pieces use the cut sides' midpoints only)
        const ChildPatch p = access.child(k, c, r, at, scratch);
        position[static_cast<std::size_t>(3 + k)] = access.cornerLimit((k + 1) % 3, p.code, p.rotation, scratch);
      }
      auto boundPieces = [&](const auto& pieces) {
        for (const Piece& q : pieces) {
          AffineTarget target;
          for (std::size_t m = 0; m < 3; ++m) {
            target.domain[m] = pieceParam(q[m]);
            target.position[m] = position[q[m]];
          }
          largest = largerBound(largest, access.bound(c, r, at, target, eps));
        }
      };
      const PieceSet pieces = piecesForFinerSides((cut[0] ? 1u : 0u) | (cut[1] ? 2u : 0u) | (cut[2] ? 4u : 0u));
      boundPieces(std::span<const Piece>(pieces.piece.data(), pieces.count));
    }
  return largest;
}

}  // namespace loopbound::refine::detail
