// Tiled refinement (refine/tiles.h, docs/design/regular-tiles.md).
//
// Pipeline of refine():
//  1. Bounds per tile and depth d <= maxDepth: a regular tile's a-priori cell and piece
//     bounds (regularTileBound, scaled by 4^-d); a tile with an extraordinary corner: the
//     table bound of the corner's sub-patch at level d of its chain and the a-priori bounds
//     of the three regular children at every level j <= d of the chain (their cells at depth
//     d are cells of depth d - j of theirs). Every bound gets the adaptive refiner's
//     round-off slack (1e-9 times the largest control-point coordinate: one Loop step and a
//     weight sum of at most 134 non-negative terms are far inside it; adaptive.cpp,
//     "Round-off") and the output rounding.
//  2. Depths: the smallest whose cell bound meets eps, then raised to a fixed point of:
//     neighbours differ by at most one level; a tile with an extraordinary corner is at least
//     as deep as each neighbour (it has no piece bounds); a regular tile with a finer
//     neighbour meets eps with its piece bound too. Depths only grow and are capped, so it
//     terminates, in O(F maxDepth) steps.
//  3. Vertices: the level-1 mesh's vertices (the tiles' corners), then per level-1 edge the
//     2^D - 1 points of the finer of its two tiles (D its depth), computed by that tile
//     (the lower face index on a tie) and read reversed by the other, then each tile's
//     interior points. Every vertex is computed once, by one tile's weights.
//  4. Triangles: every cell of every tile; the up cells along a side whose neighbour is finer
//     are cut into the crack-free pieces (Fig. 6) at that side's midpoints, which are the
//     finer tile's edge points.
#include "loopbound/refine/tiles.h"

#include <algorithm>
#include <cmath>
#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include "loopbound/bounds/estimator.h"
#include "loopbound/bounds/patch.h"
#include "loopbound/bounds/regular_tile.h"
#include "loopbound/bounds/tables.h"
#include "loopbound/core/certified.h"
#include "loopbound/mesh/topology.h"
#include "loopbound/subdiv/uniform.h"
#include "refine/composite_bounds.h"

namespace loopbound::refine {

using bounds::kMaxTileDepth;
using bounds::kRegularValence;
using bounds::TileShape;
using bounds::TileWeights;

namespace {

/// The adaptive refiner's round-off slack (adaptive.cpp, "Round-off"), relative to the
/// largest absolute control-point coordinate.
constexpr double kRoundoffSlackRelative = 1e-9;

/// Parameters of the corners of child k of a face (subdiv/uniform.h: 4f+k), in the face's
/// (u, v): a0 = (0, 0), a1 = (1, 0), a2 = (0, 1), then the side midpoints.
constexpr std::array<std::array<std::array<double, 2>, 3>, 4> kChildCorner{{
    {{{0, 0}, {0.5, 0}, {0, 0.5}}},
    {{{0.5, 0}, {1, 0}, {0.5, 0.5}}},
    {{{0, 0.5}, {0.5, 0.5}, {0, 1}}},
    {{{0.5, 0.5}, {0, 0.5}, {0.5, 0}}},
}};

/// Number of interior points of a depth grid with N = 2^depth: (N - 1)(N - 2) / 2.
std::size_t interiorPoints(int depth) {
  const std::size_t n = std::size_t{1} << depth;
  return n < 3 ? 0 : (n - 1) * (n - 2) / 2;
}
/// Index of interior point (i, j) (i, j >= 1, i + j <= N - 1) among them, j outer.
std::size_t interiorIndex(std::size_t n, std::size_t i, std::size_t j) {
  return (j - 1) * (n - 1) - (j - 1) * j / 2 + (i - 1);
}

}  // namespace

struct TileRefiner::State {
  TriangleMesh level1;  ///< after one Loop step (faces 4f + k)
  MeshTopology topology;
  std::vector<bounds::PatchIndices> patch;  ///< per level-1 face
  std::vector<FaceSide> vertexOwner;        ///< per level-1 vertex: a face and its corner there
  std::size_t numInputFaces = 0;
  double bboxDiagonal = 0.0;
  double maxAbsCoordinate = 0.0;
  std::array<const bounds::ValenceTable*, bounds::kMaxValence + 1> tables{};
};

TileRefiner::TileRefiner(std::unique_ptr<State> state) : state_(std::move(state)) {}
TileRefiner::TileRefiner(TileRefiner&&) noexcept = default;
TileRefiner& TileRefiner::operator=(TileRefiner&&) noexcept = default;
TileRefiner::~TileRefiner() = default;

std::size_t TileRefiner::numInputFaces() const { return state_->numInputFaces; }
double TileRefiner::boundingBoxDiagonal() const { return state_->bboxDiagonal; }

Expected<TileRefiner> TileRefiner::build(const TriangleMesh& input) {
  const std::string file = input.sourceName;
  if (!input.tags.empty())
    return InputError{file, "", "tiled refinement has no crease or corner rules; refine without --tiles"};
  TriangleMesh compacted;
  const TriangleMesh& mesh = dropUnusedVertices(input, compacted) ? compacted : input;
  Expected<MeshTopology> base = MeshTopology::build(mesh);
  if (!base) return base.error();
  for (Index e = 0; e < base->numEdges(); ++e)
    if (base->isBoundaryEdge(e)) {
      const auto v = base->edgeVertices(e);
      return InputError{file, "edge " + std::to_string(v[0]) + "-" + std::to_string(v[1]),
                        "the mesh is open; tiled refinement needs a closed mesh (refine without --tiles)"};
    }
  for (Index v = 0; v < base->numVertices(); ++v)
    if (base->valence(v) > bounds::kMaxValence || base->valence(v) < bounds::kMinValence)
      return InputError{file, "vertex " + std::to_string(v),
                        "valence " + std::to_string(base->valence(v)) + " is outside [" +
                            std::to_string(bounds::kMinValence) + ", " + std::to_string(bounds::kMaxValence) + "]"};

  auto state = std::make_unique<State>();
  state->numInputFaces = mesh.triangles.size();
  state->bboxDiagonal = loopbound::boundingBoxDiagonal(mesh.positions);
  for (const Vec3d& x : mesh.positions)
    state->maxAbsCoordinate = std::max({state->maxAbsCoordinate, std::fabs(x.x), std::fabs(x.y), std::fabs(x.z)});
  Expected<subdiv::RefinementStep> step = subdiv::subdivideOnce(mesh);
  if (!step) return step.error();
  state->level1 = std::move(step->child);
  Expected<MeshTopology> topology = MeshTopology::build(state->level1);
  if (!topology) return topology.error();
  state->topology = std::move(*topology);
  const MeshTopology& top = state->topology;
  state->patch.resize(top.numFaces());
  state->vertexOwner.assign(top.numVertices(), FaceSide{});
  for (Index f = 0; f < top.numFaces(); ++f) {
    const bounds::PatchStatus status = bounds::extractPatch(top, f, state->patch[f]);
    if (status != bounds::PatchStatus::Ok)  // after one step: only a valence out of range
      return InputError{file, "face " + std::to_string(f / 4), bounds::describe(status)};
    const int n = state->patch[f].valence;
    if (!state->tables[static_cast<std::size_t>(n)]) {
      state->tables[static_cast<std::size_t>(n)] = bounds::findValenceTable(bounds::Parametrization::Exact, n);
      if (!state->tables[static_cast<std::size_t>(n)])
        return InputError{file, "face " + std::to_string(f / 4), "no table for valence " + std::to_string(n)};
    }
    for (int c = 0; c < 3; ++c) {
      FaceSide& owner = state->vertexOwner[top.triangle(f)[static_cast<std::size_t>(c)]];
      if (!owner.valid()) owner = {f, static_cast<std::uint8_t>(c)};
    }
  }
  return TileRefiner(std::move(state));
}

RefineResult TileRefiner::refine(const TileOptions& options) const {
  const State& s = *state_;
  const MeshTopology& top = s.topology;
  RefineResult result;
  result.parametricBounds = true;
  if (!(options.eps > 0.0) || !(options.outputRounding >= 0.0)) {
    result.reason = "eps must be positive and the output rounding non-negative";
    return result;
  }
  const int maxDepth = std::clamp(options.maxLevel - 1, 0, kMaxTileDepth);
  const Index numFaces = top.numFaces();
  const double slack = kRoundoffSlackRelative * s.maxAbsCoordinate;
  auto certified = [&](double bound) { return addUp(addUp(bound, slack), options.outputRounding); };

  std::optional<tbb::global_control> threadLimit;
  if (options.threads > 0)
    threadLimit.emplace(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(options.threads));

  auto netOf = [&](Index f, std::vector<Vec3d>& net) {
    const bounds::PatchIndices& p = s.patch[f];
    net.resize(static_cast<std::size_t>(p.numControlPoints()));
    for (int i = 0; i < p.numControlPoints(); ++i)
      net[static_cast<std::size_t>(i)] = s.level1.positions[p.vertices[static_cast<std::size_t>(i)]];
  };

  // 1. Bounds per tile and depth (certified, with slack and rounding).
  using DepthBounds = std::array<double, kMaxTileDepth + 1>;
  std::vector<DepthBounds> cellBound(numFaces), pieceBound(numFaces);
  tbb::parallel_for(tbb::blocked_range<Index>(0, numFaces, 256), [&](const tbb::blocked_range<Index>& range) {
    std::vector<Vec3d> net, chain, children;
    for (Index f = range.begin(); f != range.end(); ++f) {
      netOf(f, net);
      const int n = s.patch[f].valence;
      DepthBounds& cell = cellBound[f];
      DepthBounds& piece = pieceBound[f];
      if (n == kRegularValence) {
        const bounds::RegularTileBound tile = bounds::regularTileBound(net.data());
        for (int d = 0; d <= maxDepth; ++d) {
          cell[static_cast<std::size_t>(d)] = certified(tile.atDepth(TileShape::Cell, d));
          piece[static_cast<std::size_t>(d)] = certified(tile.atDepth(TileShape::Piece, d));
        }
        continue;
      }
      // The chain of corner sub-patches (valence n) and the regular children beside it.
      const bounds::PatchStencils& stencils = bounds::PatchStencils::forValence(n);
      const std::size_t stride = static_cast<std::size_t>(std::max(n + 6, bounds::kRegularControlPoints));
      chain = net;
      children.resize(4 * stride);
      double regular = 0.0;  // largest a-priori cell constant of the regular children so far, at the current depth
      cell[0] = certified(bounds::boundPatch(*s.tables[static_cast<std::size_t>(n)], chain.data()).norm);
      piece[0] = kInfinity;
      for (int d = 1; d <= maxDepth; ++d) {
        stencils.childNets(chain.data(), children.data(), stride);
        regular = 0.25 * regular;  // exact: the earlier children's cells one level finer
        for (int c = 1; c < 4; ++c)
          regular = std::max(regular, bounds::regularTileBound(children.data() + static_cast<std::size_t>(c) * stride).cell);
        std::copy_n(children.begin(), n + 6, chain.begin());
        const double corner = bounds::boundPatch(*s.tables[static_cast<std::size_t>(n)], chain.data()).norm;
        cell[static_cast<std::size_t>(d)] = certified(std::max(corner, regular));
        piece[static_cast<std::size_t>(d)] = kInfinity;
      }
    }
  });

  // 2. Depths.
  std::vector<std::uint8_t> depth(numFaces);
  for (Index f = 0; f < numFaces; ++f) {
    int d = 0;
    while (d < maxDepth && !(cellBound[f][static_cast<std::size_t>(d)] <= options.eps)) ++d;
    depth[f] = static_cast<std::uint8_t>(d);
  }
  {
    std::deque<Index> work;
    std::vector<std::uint8_t> queued(numFaces, 1);
    for (Index f = 0; f < numFaces; ++f) work.push_back(f);
    while (!work.empty()) {
      const Index f = work.front();
      work.pop_front();
      queued[f] = 0;
      const bool regular = s.patch[f].valence == kRegularValence;
      int need = depth[f];
      for (int side = 0; side < 3; ++side) {
        const int other = depth[top.neighbor(f, side).face];
        need = std::max(need, regular ? other - 1 : other);
      }
      if (regular)
        for (bool finer = true; finer && need < maxDepth;) {
          finer = false;
          for (int side = 0; side < 3; ++side) finer = finer || depth[top.neighbor(f, side).face] > need;
          if (finer && !(pieceBound[f][static_cast<std::size_t>(need)] <= options.eps)) ++need;
          else finer = false;
        }
      if (need > depth[f]) {
        depth[f] = static_cast<std::uint8_t>(need);
        for (int side = 0; side < 3; ++side) {
          const Index g = top.neighbor(f, side).face;
          if (!queued[g]) queued[g] = 1, work.push_back(g);
        }
      }
    }
  }

  // 3. Vertex numbering.
  const Index numCorners = top.numVertices();
  const Index numEdges = top.numEdges();
  std::vector<std::uint8_t> edgeDepth(numEdges);
  std::vector<FaceSide> edgeOwner(numEdges);
  std::vector<std::size_t> edgeOffset(numEdges + 1), faceOffset(numFaces + 1);
  for (Index f = 0; f < numFaces; ++f)
    for (int side = 0; side < 3; ++side) {
      const Index e = top.edge(f, side);
      const FaceSide across = top.neighbor(f, side);
      const bool mine = depth[f] > depth[across.face] || (depth[f] == depth[across.face] && f < across.face);
      if (mine) edgeOwner[e] = {f, static_cast<std::uint8_t>(side)}, edgeDepth[e] = depth[f];
    }
  edgeOffset[0] = numCorners;
  for (Index e = 0; e < numEdges; ++e) edgeOffset[e + 1] = edgeOffset[e] + ((std::size_t{1} << edgeDepth[e]) - 1);
  faceOffset[0] = edgeOffset[numEdges];
  for (Index f = 0; f < numFaces; ++f) faceOffset[f + 1] = faceOffset[f] + interiorPoints(depth[f]);
  const std::size_t numVertices = faceOffset[numFaces];

  // The output vertex at (u, v) = (U, V) / M of level-1 face f (M a power of two, at least
  // 2^depth[f]; a point of f's grid or of the finer grid on a side).
  auto vertexId = [&](Index f, std::size_t u, std::size_t v, std::size_t m) -> Index {
    const Triangle& tri = top.triangle(f);
    if (v == 0 && u == 0) return tri[0];
    if (v == 0 && u == m) return tri[1];
    if (u == 0 && v == m) return tri[2];
    int side = -1;
    std::size_t t = 0;
    if (v == 0) side = 0, t = u;
    else if (u + v == m) side = 1, t = v;
    else if (u == 0) side = 2, t = m - v;
    if (side >= 0) {
      const Index e = top.edge(f, side);
      const std::size_t ne = std::size_t{1} << edgeDepth[e];
      const std::size_t along = t * ne / m;  // exact: the point is on the edge's grid
      const bool owner = edgeOwner[e].face == f && edgeOwner[e].side == side;
      return static_cast<Index>(edgeOffset[e] + (owner ? along - 1 : ne - along - 1));
    }
    const std::size_t n = std::size_t{1} << depth[f], scale = m / n;
    return static_cast<Index>(faceOffset[f] + interiorIndex(n, u / scale, v / scale));
  };
  // Canonical grid index of triangle point (u, v) / 2^d of face f (the net's v0 is triangle
  // corner `rotation`).
  auto canonicalVertex = [&](Index f, int d, std::size_t u, std::size_t v) {
    const std::size_t n = std::size_t{1} << d;
    const std::array<std::size_t, 3> p{n - u - v, u, v};
    const int r = s.patch[f].rotation;
    return bounds::tileVertex(d, static_cast<int>(p[static_cast<std::size_t>((r + 1) % 3)]),
                              static_cast<int>(p[static_cast<std::size_t>((r + 2) % 3)]));
  };

  result.mesh.positions.resize(numVertices);
  std::vector<Vec3d>& position = result.mesh.positions;
  tbb::parallel_for(tbb::blocked_range<Index>(0, numFaces, 64), [&](const tbb::blocked_range<Index>& range) {
    std::vector<Vec3d> net, grid;
    for (Index f = range.begin(); f != range.end(); ++f) {
      netOf(f, net);
      const int n = s.patch[f].valence, d = depth[f];
      const Triangle& tri = top.triangle(f);
      for (int c = 0; c < 3; ++c)
        if (s.vertexOwner[tri[static_cast<std::size_t>(c)]] == FaceSide{f, static_cast<std::uint8_t>(c)}) {
          const std::size_t u = c == 1 ? 1 : 0, v = c == 2 ? 1 : 0;
          position[tri[static_cast<std::size_t>(c)]] = TileWeights::get(n, 0).evaluateVertex(net.data(), canonicalVertex(f, 0, u, v));
        }
      for (int side = 0; side < 3; ++side) {
        const Index e = top.edge(f, side);
        if (!(edgeOwner[e].face == f && edgeOwner[e].side == side)) continue;
        const int de = edgeDepth[e];
        const std::size_t ne = std::size_t{1} << de;
        const TileWeights& weights = TileWeights::get(n, de);
        for (std::size_t t = 1; t < ne; ++t) {
          const std::size_t u = side == 0 ? t : side == 1 ? ne - t : 0;
          const std::size_t v = side == 0 ? 0 : side == 1 ? t : ne - t;
          position[edgeOffset[e] + t - 1] = weights.evaluateVertex(net.data(), canonicalVertex(f, de, u, v));
        }
      }
      if (interiorPoints(d) == 0) continue;
      const TileWeights& weights = TileWeights::get(n, d);
      const std::size_t nn = std::size_t{1} << d;
      if (n == kRegularValence) {
        grid.resize(weights.numVertices());
        weights.evaluate(net.data(), grid.data());
      }
      for (std::size_t v = 1; v + 1 < nn; ++v)
        for (std::size_t u = 1; u + v < nn; ++u) {
          const std::size_t index = canonicalVertex(f, d, u, v);
          position[faceOffset[f] + interiorIndex(nn, u, v)] =
              n == kRegularValence ? grid[index] : weights.evaluateVertex(net.data(), index);
        }
    }
  });

  // 4. Triangles.
  std::vector<std::array<bool, 3>> finerSide(numFaces);
  std::vector<std::size_t> triangleOffset(numFaces + 1, 0);
  for (Index f = 0; f < numFaces; ++f) {
    const std::size_t n = std::size_t{1} << depth[f];
    std::size_t count = n * n;
    for (int side = 0; side < 3; ++side) {
      finerSide[f][static_cast<std::size_t>(side)] = depth[top.neighbor(f, side).face] > depth[f];
      if (finerSide[f][static_cast<std::size_t>(side)]) count += n;
    }
    triangleOffset[f + 1] = triangleOffset[f] + count;
  }
  const std::size_t numTriangles = triangleOffset[numFaces];
  result.mesh.triangles.resize(numTriangles);
  result.triangleBound.resize(numTriangles);
  result.triangleLevel.resize(numTriangles);
  if (options.computeDomains) result.triangleDomain.resize(numTriangles);
  tbb::parallel_for(tbb::blocked_range<Index>(0, numFaces, 64), [&](const tbb::blocked_range<Index>& range) {
    for (Index f = range.begin(); f != range.end(); ++f) {
      const int d = depth[f];
      const std::size_t n = std::size_t{1} << d, m = 2 * n;
      const Index parentFace = f / 4;
      const auto& child = kChildCorner[f % 4];
      std::size_t out = triangleOffset[f];
      // (U, V) at scale m.
      auto emit = [&](const std::array<std::array<std::size_t, 2>, 3>& corner, double bound) {
        Triangle& t = result.mesh.triangles[out];
        for (int c = 0; c < 3; ++c)
          t[static_cast<std::size_t>(c)] = vertexId(f, corner[static_cast<std::size_t>(c)][0], corner[static_cast<std::size_t>(c)][1], m);
        result.triangleBound[out] = bound;
        result.triangleLevel[out] = static_cast<std::uint8_t>(1 + d);
        if (options.computeDomains) {
          TriangleDomain& domain = result.triangleDomain[out];
          domain.face = parentFace;
          for (int c = 0; c < 3; ++c) {
            const double a = static_cast<double>(corner[static_cast<std::size_t>(c)][0]) / static_cast<double>(m);
            const double b = static_cast<double>(corner[static_cast<std::size_t>(c)][1]) / static_cast<double>(m);
            domain.uv[static_cast<std::size_t>(c)] = {child[0][0] + a * (child[1][0] - child[0][0]) + b * (child[2][0] - child[0][0]),
                                                      child[0][1] + a * (child[1][1] - child[0][1]) + b * (child[2][1] - child[0][1])};
          }
        }
        ++out;
      };
      const double cell = cellBound[f][static_cast<std::size_t>(d)];
      const double piece = pieceBound[f][static_cast<std::size_t>(d)];
      for (std::size_t j = 0; j < n; ++j)
        for (std::size_t i = 0; i + j < n; ++i) {
          // Up cell (i, j): corners (i, j), (i + 1, j), (i, j + 1), side k from corner k.
          const std::array<std::array<std::size_t, 2>, 3> up{{{2 * i, 2 * j}, {2 * i + 2, 2 * j}, {2 * i, 2 * j + 2}}};
          const std::array<bool, 3> finer{j == 0 && finerSide[f][0], i + j + 1 == n && finerSide[f][1],
                                          i == 0 && finerSide[f][2]};
          const int count = finer[0] + finer[1] + finer[2];
          if (count == 0) {
            emit(up, cell);
          } else {
            // Piece vertex codes (composite_bounds.h): 0..2 the cell's corners, 3 + k the
            // midpoint of its side k.
            auto at = [&](int code) {
              if (code < 3) return up[static_cast<std::size_t>(code)];
              const auto& a = up[static_cast<std::size_t>(code - 3)];
              const auto& b = up[static_cast<std::size_t>((code - 2) % 3)];
              return std::array<std::size_t, 2>{(a[0] + b[0]) / 2, (a[1] + b[1]) / 2};
            };
            auto emitPiece = [&](const detail::Piece& p) { emit({at(p[0]), at(p[1]), at(p[2])}, piece); };
            if (count == 3) {
              for (const detail::Piece& p : detail::kChildPiece) emitPiece(p);
            } else if (count == 1) {
              const int k = finer[0] ? 0 : finer[1] ? 1 : 2;
              for (const detail::Piece& p : detail::piecesOneFinerSide(k)) emitPiece(p);
            } else {
              const int plain = !finer[0] ? 0 : !finer[1] ? 1 : 2;
              for (const detail::Piece& p : detail::piecesTwoFinerSides(plain, 0)) emitPiece(p);
            }
          }
          if (i + j + 1 < n)  // down cell: corners (i + 1, j), (i + 1, j + 1), (i, j + 1)
            emit({{{2 * i + 2, 2 * j}, {2 * i + 2, 2 * j + 2}, {2 * i, 2 * j + 2}}}, cell);
        }
    }
  });

  // Result and counters.
  result.leaves = numFaces;
  result.nodes = numFaces;
  result.wholeTriangles = 0;
  result.met = true;
  for (Index f = 0; f < numFaces; ++f) {
    result.maxLevel = std::max(result.maxLevel, 1 + static_cast<int>(depth[f]));
    if (!(cellBound[f][depth[f]] <= options.eps)) result.met = false;
  }
  for (std::size_t t = 0; t < numTriangles; ++t) {
    result.maxBound = std::max(result.maxBound, result.triangleBound[t]);
    if (!(result.triangleBound[t] <= options.eps)) result.met = false;
  }
  result.levelCapUsed = 1 + maxDepth;
  if (!result.met) {
    result.shortfall = Shortfall::MaxLevel;
    result.reason = "some tile still exceeds eps at level " + std::to_string(1 + maxDepth) + " (largest bound " +
                    formatForMessage(result.maxBound) + "); raise --max-level (at most " +
                    std::to_string(1 + kMaxTileDepth) + " with --tiles) or eps, or refine without --tiles";
  }
  return result;
}

}  // namespace loopbound::refine
