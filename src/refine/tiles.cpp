// Tiled refinement (refine/tiles.h, docs/design/regular-tiles.md).
//
// At build (and setPositions): one Loop step; per level-1 face its patch; the fans (the faces
// around one extraordinary vertex of level 1); the bounds that depend on the positions only:
// every regular face's a-priori constants (regularTileBound), and per fan face its chain
// through State::kPrecomputedChainLevel levels (the table bound of each corner sub-patch T_j
// and the a-priori constants of ring j's regular tiles A, B, M), maximized over the fan.
//
// Pipeline of refine():
//  1. Depths: a regular face's grid depth d, the smallest whose cell bound meets eps; a fan's
//     chain length c and ring depths e_j (settleFan: ring j's cells meet eps, the corner T_c
//     is one triangle meeting eps and ring c is at depth 0, rings differ by at most a level);
//     then raised to a fixed point over the faces and fans: tiles that share a side differ by
//     at most one level, and a coarser tile's crack-free pieces meet eps too. Levels only grow
//     and are capped (a grid has at most kMaxTileDepth levels, a chain kMaxChainLevel, every
//     ring's level at most the cap, so every constraint can be met at the cap too). Every
//     bound gets the adaptive refiner's round-off slack (1e-9 times the largest control-point
//     coordinate: one Loop step and a weight sum of at most 134 non-negative terms are far
//     inside it; adaptive.cpp, "Round-off") and the output rounding.
//  1b. Whole input faces: where all four level-1 faces of an input face are single triangles
//     and its neighbours present level 0, the input face itself (with Fig. 6's pieces towards
//     neighbours that are not whole) when its bound from the children meets eps.
//  2. Vertices: the level-1 mesh's vertices (the tiles' corners; those no triangle uses left out); per level-1 edge the
//     2^D - 1 points of the finer of its two sides (D its level), computed by that face (the
//     lower index on a tie) and read reversed by the other, or between two faces of a fan the
//     chain's graded points (Fan::edgePoints); regular faces' interior points; fan faces'
//     interior points, ring by ring and seam by seam (Fan::numberPoints: the same numbering
//     for every face of a fan, O(1) per point). Every vertex is computed once, from
//     one tile's weights.
//  3. Triangles: every cell of every tile; the up cells along a side whose neighbour is finer
//     are cut into the crack-free pieces (Fig. 6) at that side's midpoints, which are the
//     finer tile's points.
//
// General faces (refine/general_faces.h; open and tagged meshes): a level-1 face at a boundary,
// crease, dart or corner, and every face of a fan that has one, goes through every pass as a
// regular face does (depth, pieces, numbering, templates), with its cells' and pieces' bounds
// from State::GeneralBounds (per pass limit, made where the passes ask) and its points from
// subdividing its net; only these faces have a side on a boundary.
#include "loopbound/refine/tiles.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "loopbound/bounds/estimator.h"
#include "loopbound/bounds/patch.h"
#include "loopbound/bounds/regular_tile.h"
#include "loopbound/bounds/tables.h"
#include "loopbound/bounds/transport.h"
#include "loopbound/core/certified.h"
#include "loopbound/mesh/topology.h"
#include "loopbound/subdiv/crease_rules.h"
#include "loopbound/subdiv/loop_rules.h"
#include "loopbound/subdiv/uniform.h"
#include "refine/composite_bounds.h"
#include "refine/feature_patches.h"
#include "refine/general_faces.h"
#include "refine/refiner_common.h"
#include "refine/smooth_children.h"

namespace loopbound::refine {

using bounds::kMaxTileDepth;
using bounds::kRegularValence;
using bounds::TileShape;
using bounds::TileWeights;

namespace {

/// Deepest chain level around an extraordinary vertex (face-relative; the corner's bound
/// shrinks slowly at high valence, so chains go deeper than tiles: kMaxTileDepth).
constexpr int kMaxChainLevel = 20;
/// A fan face whose points are all on its grid of this depth or coarser evaluates them from
/// its own net (TileWeights of its valence), not from its chain's nets. n + 6 multiply-adds
/// per point against the chain's 12 plus its nets (a childNets per level); measured against
/// 3 (session 14): 8% fewer instructions at 0.1% on koala_600, 13-16% at 0.01% on fuze and
/// bumpy. A table of depth 5 is 561 points (about 0.7 ms to build, once per process).
constexpr int kShallowFanDepth = 5;

/// Parameters of the corners of child k of a face (subdiv/uniform.h: 4f+k), in the face's
/// (u, v): a0 = (0, 0), a1 = (1, 0), a2 = (0, 1), then the side midpoints.
constexpr std::array<std::array<std::array<double, 2>, 3>, 4> kChildCorner{{
    {{{0, 0}, {0.5, 0}, {0, 0.5}}},
    {{{0.5, 0}, {1, 0}, {0.5, 0.5}}},
    {{{0, 0.5}, {0.5, 0.5}, {0, 1}}},
    {{{0.5, 0.5}, {0, 0.5}, {0.5, 0}}},
}};

/// The positions of forEachGridTriangle's vertex codes of a depth-d grid at scale 2^(d + 1): the
/// grid vertices (tileVertex order), then the midpoints of the cells' sides on sides 0, 1, 2.
/// Built once per depth, thread-safe.
const std::vector<std::array<std::size_t, 2>>& codePoints(int d) {
  static std::array<std::once_flag, kMaxTileDepth + 1> once;
  static std::array<std::vector<std::array<std::size_t, 2>>, kMaxTileDepth + 1> points;
  const auto k = static_cast<std::size_t>(d);
  std::call_once(once[k], [&] {
    const std::size_t n = std::size_t{1} << d;
    std::vector<std::array<std::size_t, 2>>& table = points[k];
    for (std::size_t j = 0; j <= n; ++j)
      for (std::size_t i = 0; i + j <= n; ++i) table.push_back({2 * i, 2 * j});
    for (std::size_t i = 0; i < n; ++i) table.push_back({2 * i + 1, 0});              // side 0
    for (std::size_t j = 0; j < n; ++j) table.push_back({2 * (n - j) - 1, 2 * j + 1});  // side 1
    for (std::size_t j = 0; j < n; ++j) table.push_back({0, 2 * j + 1});              // side 2
  });
  return points[k];
}

const std::vector<std::array<std::size_t, 2>> kNoCodePoints;  ///< where no code beyond the grid is read

/// The triangles of a grid of depth d with side flags `finerSides` (side k from corner k; a
/// finer neighbour there cuts the cells along it into Fig. 6 pieces): emit(three vertex
/// codes, piece?) per triangle, cells in order. A code is a grid vertex tileVertex(d, i, j)
/// or, from gridVertices + n k on, the midpoint i of the cells' side on side k (codePoints).
template <class Emit>
void forEachGridTriangle(int d, const std::array<bool, 3>& finerSides, Emit&& emit) {
  const std::size_t n = std::size_t{1} << d, gridVertices = (n + 1) * (n + 2) / 2;
  auto g = [d](std::size_t i, std::size_t j) { return bounds::tileVertex(d, static_cast<int>(i), static_cast<int>(j)); };
  for (std::size_t j = 0; j < n; ++j)
    for (std::size_t i = 0; i + j < n; ++i) {
      const std::array<std::size_t, 3> up{g(i, j), g(i + 1, j), g(i, j + 1)};
      const std::array<bool, 3> finer{j == 0 && finerSides[0], i + j + 1 == n && finerSides[1], i == 0 && finerSides[2]};
      const int count = finer[0] + finer[1] + finer[2];
      if (count == 0) {
        emit(up, false);
      } else {
        // Piece vertex codes (composite_bounds.h): 0..2 the cell's corners, 3 + k the
        // midpoint of its side k (table index gridVertices + n k + the cell's i, j or j).
        const std::array<std::size_t, 3> mid{gridVertices + i, gridVertices + n + j, gridVertices + 2 * n + j};
        auto at = [&](int code) { return code < 3 ? up[static_cast<std::size_t>(code)] : mid[static_cast<std::size_t>(code - 3)]; };
        const detail::PieceSet pieces = detail::piecesForFinerSides((finer[0] ? 1u : 0u) | (finer[1] ? 2u : 0u) | (finer[2] ? 4u : 0u));
        for (std::size_t q = 0; q < pieces.count; ++q) {
          const detail::Piece& p = pieces.piece[q];
          emit({at(p[0]), at(p[1]), at(p[2])}, true);
        }
      }
      if (i + j + 1 < n) emit({g(i + 1, j), g(i + 1, j + 1), g(i, j + 1)}, false);
    }
}

/// The triangles of a regular grid of depth d with finer sides `finerMask` (bit k: side k),
/// forEachGridTriangle's order: vertex codes and whether each is a piece. Built once per
/// depth and mask, thread-safe; a face then only maps codes to its vertex ids.
struct GridTemplate {
  std::vector<std::array<std::uint32_t, 3>> triangle;
  std::vector<std::uint8_t> piece;
};
const GridTemplate& gridTemplate(int d, unsigned finerMask) {
  static std::array<std::array<std::once_flag, 8>, kMaxTileDepth + 1> once;
  static std::array<std::array<GridTemplate, 8>, kMaxTileDepth + 1> templates;
  const auto k = static_cast<std::size_t>(d);
  std::call_once(once[k][finerMask], [&] {
    GridTemplate& t = templates[k][finerMask];
    forEachGridTriangle(d, {(finerMask & 1u) != 0, (finerMask & 2u) != 0, (finerMask & 4u) != 0},
                        [&](const std::array<std::size_t, 3>& code, bool isPiece) {
                          t.triangle.push_back({static_cast<std::uint32_t>(code[0]), static_cast<std::uint32_t>(code[1]), static_cast<std::uint32_t>(code[2])});
                          t.piece.push_back(isPiece ? 1 : 0);
                        });
  });
  return templates[k][finerMask];
}

/// Number of interior points of a depth grid with N = 2^depth: (N - 1)(N - 2) / 2.
std::size_t interiorPoints(int depth) {
  const std::size_t n = std::size_t{1} << depth;
  return n < 3 ? 0 : (n - 1) * (n - 2) / 2;
}
/// Index of interior point (i, j) (i, j >= 1, i + j <= N - 1) among them, j outer.
std::size_t interiorIndex(std::size_t n, std::size_t i, std::size_t j) {
  return (j - 1) * (n - 1) - (j - 1) * j / 2 + (i - 1);
}

/// Canonical grid vertex (tileVertex order of a net whose v0 is triangle corner `rotation`)
/// of triangle point (u, v) / 2^d.
std::size_t canonicalGridVertex(int rotation, int d, std::size_t u, std::size_t v) {
  const std::size_t n = std::size_t{1} << d;
  const std::array<std::size_t, 3> p{n - u - v, u, v};
  return bounds::tileVertex(d, static_cast<int>(p[static_cast<std::size_t>((rotation + 1) % 3)]),
                            static_cast<int>(p[static_cast<std::size_t>((rotation + 2) % 3)]));
}

/// A regular face's output points at depth d as canonical grid vertices, per rotation, in
/// the order they are numbered: side k's points t = 1 .. 2^d - 1 from triangle corner k (an
/// edge its face computes), and the interior points (interiorIndex order). The positions pass
/// evaluates them into consecutive outputs (TileWeights::evaluateVertices) without working
/// out each point's vertex. Built once per depth, thread-safe; 3 (3 2^d + 4^d / 2) entries.
struct RegularFacePoints {
  std::array<std::array<std::vector<std::size_t>, 3>, 3> side;  ///< [rotation][side]
  std::array<std::vector<std::size_t>, 3> interior;             ///< [rotation]
};
const RegularFacePoints& regularFacePoints(int d) {
  static std::array<std::once_flag, kMaxTileDepth + 1> once;
  static std::array<RegularFacePoints, kMaxTileDepth + 1> tables;
  const auto k = static_cast<std::size_t>(d);
  std::call_once(once[k], [&] {
    const std::size_t n = std::size_t{1} << d;
    for (int r = 0; r < 3; ++r) {
      const auto rotation = static_cast<std::size_t>(r);
      for (std::size_t t = 1; t < n; ++t) {
        tables[k].side[rotation][0].push_back(canonicalGridVertex(r, d, t, 0));
        tables[k].side[rotation][1].push_back(canonicalGridVertex(r, d, n - t, t));
        tables[k].side[rotation][2].push_back(canonicalGridVertex(r, d, 0, n - t));
      }
      for (std::size_t v = 1; v + 1 < n; ++v)
        for (std::size_t u = 1; u + v < n; ++u) tables[k].interior[rotation].push_back(canonicalGridVertex(r, d, u, v));
    }
  });
  return tables[k];
}

/// A first-in first-out queue of units 0 .. units - 1 over kept buffers, each unit in it at
/// most once at a time (push skips a queued one), so that a ring of units + 1 slots never
/// fills. Appends without vector::push_back (an out-of-line call per entry). O(1) per step.
class UnitQueue {
 public:
  UnitQueue(std::vector<Index>& ring, std::vector<std::uint8_t>& queued, std::size_t units) {
    ring.resize(units + 1);
    queued.assign(units, 0);
    // (Raw pointers: the vectors' own would be read again after every byte stored.)
    ring_ = ring.data(), queued_ = queued.data(), slots_ = ring.size();
  }
  void push(Index unit) {
    if (queued_[unit]) return;
    queued_[unit] = 1, ring_[tail_] = unit;
    tail_ = tail_ + 1 == slots_ ? 0 : tail_ + 1;
  }
  [[nodiscard]] bool empty() const { return head_ == tail_; }
  Index pop() {
    const Index unit = ring_[head_];
    head_ = head_ + 1 == slots_ ? 0 : head_ + 1;
    queued_[unit] = 0;
    return unit;
  }
  /// The units queued so far, before any pop (to put a first batch in order).
  [[nodiscard]] std::span<Index> firstBatch() { return {ring_, tail_}; }

 private:
  Index* ring_ = nullptr;
  std::uint8_t* queued_ = nullptr;
  std::size_t slots_ = 0, head_ = 0, tail_ = 0;
};

}  // namespace

/// What bounds a fan's tiles (faces around one extraordinary vertex of level 1), per chain
/// level j bounded so far (State::kPrecomputedChainLevel at build, more on demand in
/// refine()): ring j's largest a-priori cell and piece constants (its A, B, M tiles) and the
/// largest table bound of the corner sub-patch T_j, over the fan's faces.
/// Raw: refine() adds the round-off slack and the output rounding.
struct FanBounds {
  std::array<double, kMaxChainLevel + 2> cellConstant{}, pieceConstant{}, corner{};
  /// The larger of this and one fan face's tiles (State::FanTilesThrough) at levels from..to.
  template <class Tiles>
  void maxWithTiles(const Tiles& tiles, int from, int to) {
    for (auto j = static_cast<std::size_t>(from); j <= static_cast<std::size_t>(to); ++j) {
      corner[j] = std::max(corner[j], tiles.corner[j]);
      for (std::size_t kind = 1; j > 0 && kind <= 3; ++kind) {
        const bounds::RegularTileBound& t = tiles.tile[3 * (j - 1) + kind - 1];
        cellConstant[j] = std::max(cellConstant[j], t.cell);
        pieceConstant[j] = std::max(pieceConstant[j], t.piece);
      }
    }
  }
};

namespace {

/// Face coordinates of the tiles are integers at this scale (canonical frame of the face's
/// net: v0 = (0, 0), v1 = (S, 0), v2 = (0, S)); chain level + tile depth + 1 <= 24.
constexpr int kScaleLog = 24;
constexpr std::int64_t kScale = std::int64_t{1} << kScaleLog;

using Point = std::array<std::int64_t, 2>;

/// A tile of a face with an extraordinary corner: ring j's children A (canonical child 1 of
/// the chain's sub-triangle T_{j-1}), B (child 2), M (child 3), or the corner T_c (child 0 of
/// T_{c-1}, the whole face when c = 0), with its corners in the child convention.
struct FanTile {
  int ring = 0;                    ///< j (the corner tile: c)
  int kind = 0;                    ///< 1 = A, 2 = B, 3 = M, 0 = corner
  std::array<Point, 3> corner{};   ///< canonical face coordinates
};

FanTile fanTile(int ring, int kind) {
  const std::int64_t h = kScale >> (kind == 0 ? ring : ring - 1);  // size of T_{j-1} (corner: of T_c)
  FanTile t{ring, kind, {}};
  if (kind == 0) {
    t.corner = {{{0, 0}, {h, 0}, {0, h}}};
    return t;
  }
  const Point m01{h / 2, 0}, a1{h, 0}, m12{h / 2, h / 2}, m20{0, h / 2}, a2{0, h};
  if (kind == 1) t.corner = {m01, a1, m12};
  else if (kind == 2) t.corner = {m20, m12, a2};
  else t.corner = {m12, m20, m01};
  return t;
}

/// Point (i, k) / 2^depth of a tile's own lattice (barycentric on its corners) in face
/// coordinates; exact (ring + depth <= kScaleLog).
Point tilePoint(const FanTile& t, std::int64_t i, std::int64_t k, int depth) {
  const auto& c = t.corner;
  return {c[0][0] + ((i * (c[1][0] - c[0][0]) + k * (c[2][0] - c[0][0])) >> depth),
          c[0][1] + ((i * (c[1][1] - c[0][1]) + k * (c[2][1] - c[0][1])) >> depth)};
}

/// Inverse of tilePoint for a point of the tile's depth grid. Every tile's edge vectors are
/// (+-h, 0) and (0, +-h) (A, B: +; M: -; corner: +), so the inverse is a division.
std::array<std::int64_t, 2> tileLocal(const FanTile& t, const Point& p, int depth) {
  const std::int64_t du = t.corner[1][0] - t.corner[0][0], dv = t.corner[2][1] - t.corner[0][1];
  return {(p[0] - t.corner[0][0]) * (std::int64_t{1} << depth) / du,
          (p[1] - t.corner[0][1]) * (std::int64_t{1} << depth) / dv};
}

/// The chain of a fan (the faces around one extraordinary vertex of level 1): its length c
/// and the depth e_j of ring j's tiles (uniform over the fan, so the sides between its faces
/// match), chosen by settleFan.
struct Fan {
  // (What every pass reads per face first: the chain, the counts of its points.)
  int c = 0;
  std::array<int, kMaxChainLevel + 2> e{};
  std::size_t interiorCount = 0;  ///< interior points of each face of the fan
  std::vector<std::int64_t> edgePoints;  ///< positions from the vertex (face scale) on a side between fan faces
  const std::vector<Index>* faces = nullptr;
  const FanBounds* bounds = nullptr;  ///< the State's, or an extension's (cached or this call's)
  int known = 0;     ///< bounds are known through this chain level
  /// A fan of `fanFaces` without a chain, bounded through level `knownLevel` by `fanBounds`.
  /// The numbering (numberPoints) is left to be made for the chain: only its rings 1..c are
  /// ever read. O(kMaxChainLevel); edgePoints keeps its capacity.
  void reset(const std::vector<Index>* fanFaces, const FanBounds* fanBounds, int knownLevel) {
    faces = fanFaces, bounds = fanBounds, known = knownLevel;
    c = 0;
    e.fill(0);
    edgePoints.clear();
    interiorCount = 0;
  }
  [[nodiscard]] int level(int j) const { return j + e[static_cast<std::size_t>(j)]; }
  /// The uniform level of the tiles along a fan face's opposite side.
  [[nodiscard]] int presented() const { return c == 0 ? 0 : level(1); }

  // The structured numbering of a fan face's points (the same for every face of the fan; see
  // numberPoints). In face coordinates (a, b) at scale S = kScale, ring j (1 <= j <= c) is
  // the region S / 2^j <= a + b <= S / 2^(j - 1) of the tiles A_j, B_j, M_j, whose points
  // form the lattice of spacing S / 2^level(j) there; seam j is the line a + b = S / 2^j
  // between ring j and ring j + 1 (or the corner tile T_c), whose points are the finer
  // side's.
  /// Level of seam j's points: the finer of the two sides (the corner tile, at depth 0, is
  /// at level c).
  [[nodiscard]] int seamLevel(int j) const { return j == c ? std::max(level(c), c) : std::max(level(j), level(j + 1)); }
  /// Per ring j, where its points strictly between seams j - 1 and j (off the face's sides)
  /// start among the face's interior points, and where seam j's start.
  std::array<std::size_t, kMaxChainLevel + 2> ringOffset{}, seamOffset{};
  /// Per ring j, where its points start on a side between fan faces (edgePoints runs from
  /// the vertex outwards: ring c first).
  std::array<std::size_t, kMaxChainLevel + 2> edgeRingOffset{};

  /// Points of ring j strictly between its seams, off the face's sides: with H = 2^(e_j + 1)
  /// lattice steps across T_{j-1}, the diagonals i + k = s for H/2 < s < H, s - 1 points each.
  static std::size_t ringPoints(int ej) {
    const std::size_t h = std::size_t{2} << ej;
    return (h - 2) * (h - 1) / 2 - (h / 2 - 1) * (h / 2) / 2;
  }
  /// Index among ring j's points of lattice point (i, k), i, k >= 1, H/2 < i + k < H.
  static std::size_t ringIndex(int ej, std::size_t i, std::size_t k) {
    const std::size_t h = std::size_t{2} << ej, sum = i + k;
    return (sum - 2) * (sum - 1) / 2 - (h / 2 - 1) * (h / 2) / 2 + (i - 1);
  }
  /// ringOffset, seamOffset, edgeRingOffset, interiorCount, edgePoints from c and e. O(c + points on a side).
  void numberPoints() {
    std::size_t next = 0;
    for (int j = 1; j <= c; ++j) {
      ringOffset[static_cast<std::size_t>(j)] = next;
      next += ringPoints(e[static_cast<std::size_t>(j)]);
      seamOffset[static_cast<std::size_t>(j)] = next;
      next += (std::size_t{1} << (seamLevel(j) - j)) - 1;
    }
    interiorCount = next;
    edgePoints.clear();
    for (int j = c; j >= 1; --j) {
      edgeRingOffset[static_cast<std::size_t>(j)] = edgePoints.size();
      const std::int64_t start = kScale >> j, step = kScale >> level(j);
      for (std::int64_t m = 0; m < (std::int64_t{1} << e[static_cast<std::size_t>(j)]); ++m) edgePoints.push_back(start + m * step);
    }
  }
};

/// Ring j's interior points of a fan face, as emit(q, i, k): interior point q (numberPoints'
/// numbering) is lattice point (i, k) of ring j across T_{j-1} (H = 2^(e_j + 1) steps; A
/// holds i >= H/2, B k >= H/2, M the rest): the ring's own points, then seam j's if it is
/// the ring's, then seam j - 1's if ring j is finer than ring j - 1. O(ring's points).
template <class Emit>
void forEachRingPoint(const Fan& fan, int j, Emit&& emit) {
  const std::size_t h = std::size_t{2} << fan.e[static_cast<std::size_t>(j)], half = h / 2;
  std::size_t q = fan.ringOffset[static_cast<std::size_t>(j)];
  for (std::size_t sum = half + 1; sum < h; ++sum)
    for (std::size_t i = 1; i < sum; ++i) emit(q++, i, sum - i);
  if (fan.seamLevel(j) == fan.level(j))  // seam j (M_j's side 1) is this ring's
    for (std::size_t i = 1; i < half; ++i) emit(fan.seamOffset[static_cast<std::size_t>(j)] + i - 1, i, half - i);
  if (j > 1 && fan.level(j) > fan.level(j - 1))  // seam j - 1 (A_j's and B_j's side 1) too
    for (std::size_t i = 1; i < h; ++i) emit(fan.seamOffset[static_cast<std::size_t>(j - 1)] + i - 1, i, h - i);
}

/// floor(log2 x) for x > 0.
int floorLog2(std::int64_t x) { return std::bit_width(static_cast<std::uint64_t>(x)) - 1; }

/// A fan face's tiles: 0 .. 3c - 1 the rings' A, B, M, then the corner T_c.
FanTile fanTileAt(int c, std::size_t index) {
  return index == 3 * static_cast<std::size_t>(c) ? fanTile(c, 0)
                                                    : fanTile(static_cast<int>(index / 3) + 1, static_cast<int>(index % 3) + 1);
}

/// A fan tile's grid depth: its ring's (the corner tile is one triangle).
int tileDepth(const Fan& fan, const FanTile& t) { return t.kind == 0 ? 0 : fan.e[static_cast<std::size_t>(t.ring)]; }

/// A point of a fan face (at canonical face coordinates: a point of one of its tiles' grids
/// or a midpoint of a tile side where the neighbour is finer) in terms that are the same for
/// every face of the fan: a canonical corner, a position on one of the two sides between fan
/// faces, on the opposite side (the point's b coordinate), or among the face's interior
/// points.
struct FanPointRef {
  enum Kind : std::uint8_t { Corner, SideZero, SideTwo, Opposite, Interior } kind;
  std::uint32_t value;
};

/// The FanPointRef of point p of a fan of chain `fan`. O(1): the structured numbering of
/// Fan::numberPoints.
FanPointRef fanPointRef(const Fan& fan, const Point& p) {
  if (p[0] == 0 && p[1] == 0) return {FanPointRef::Corner, 0};
  if (p[0] == kScale && p[1] == 0) return {FanPointRef::Corner, 1};
  if (p[0] == 0 && p[1] == kScale) return {FanPointRef::Corner, 2};
  if (p[0] == 0 || p[1] == 0) {  // a side between fan faces: ring j holds [S / 2^j, S / 2^(j - 1))
    const std::int64_t t = p[1] == 0 ? p[0] : p[1];
    const int j = kScaleLog - floorLog2(t);
    return {p[1] == 0 ? FanPointRef::SideZero : FanPointRef::SideTwo,
            static_cast<std::uint32_t>(fan.edgeRingOffset[static_cast<std::size_t>(j)] +
                                       static_cast<std::size_t>((t - (kScale >> j)) >> (kScaleLog - fan.level(j))))};
  }
  if (p[0] + p[1] == kScale) return {FanPointRef::Opposite, static_cast<std::uint32_t>(p[1])};
  const std::int64_t sum = p[0] + p[1];
  const int log = floorLog2(sum), j = kScaleLog - log;
  if (sum == std::int64_t{1} << log)  // seam j
    return {FanPointRef::Interior, static_cast<std::uint32_t>(fan.seamOffset[static_cast<std::size_t>(j)] +
                                                             static_cast<std::size_t>(p[0] >> (kScaleLog - fan.seamLevel(j))) - 1)};
  const int shift = kScaleLog - fan.level(j);
  return {FanPointRef::Interior,
          static_cast<std::uint32_t>(fan.ringOffset[static_cast<std::size_t>(j)] +
                                     Fan::ringIndex(fan.e[static_cast<std::size_t>(j)], static_cast<std::size_t>(p[0] >> shift),
                                                    static_cast<std::size_t>(p[1] >> shift)))};
}

/// The triangles of every face of a fan of one chain (c and e_1..e_c; fans of the same chain
/// share their numbering, Fan::numberPoints), in terms of FanPointRefs, for one of the two
/// cases of the neighbour across the face's opposite side: finer than ring 1 (A_1's and
/// B_1's side 1 cut into pieces) or not. A face then only looks up its vertices (the
/// template's points) and its tiles' bounds.
struct FanTemplate {
  std::vector<FanPointRef> point;
  std::vector<Point> coordinate;                       ///< of each point (for the domains)
  std::vector<std::array<std::uint32_t, 3>> triangle;  ///< into point
  std::vector<std::uint8_t> slot;                      ///< per triangle: 2 tile + (piece ? 1 : 0)
  std::vector<std::uint8_t> level;                     ///< per triangle
  /// The points a face computes when it evaluates them from its own net (the positions
  /// pass, on its grid of depth D <= kShallowFanDepth), as vertices of that grid, per D from
  /// the chain's finest ring level on: the two sides between fan faces (edgePoints order;
  /// canonical side 0, b = 0, and side 2, a = 0) and the interior points (numberPoints').
  struct DirectPoints {
    std::vector<std::size_t> sideZero, sideTwo, interior;
  };
  std::array<DirectPoints, kShallowFanDepth + 1> direct;
};

/// Builds the template of chain `fan` (numbered: numberPoints). O(template log template).
FanTemplate buildFanTemplate(const Fan& fan, bool finerOpposite) {
  FanTemplate tp;
  std::vector<std::uint32_t> local;
  std::vector<Point> all;  // every tile's points, then made unique
  for (std::size_t index = 0; index < 3 * static_cast<std::size_t>(fan.c) + 1; ++index) {
    const FanTile t = fanTileAt(fan.c, index);
    const int d = tileDepth(fan, t);
    // Only side 1 of A, B and M can border a finer tile.
    std::array<bool, 3> finer{false, false, false};
    if (t.kind == 1 || t.kind == 2) finer[1] = t.ring == 1 ? finerOpposite : fan.level(t.ring - 1) > fan.level(t.ring);
    else if (t.kind == 3) finer[1] = t.ring < fan.c && fan.level(t.ring + 1) > fan.level(t.ring);
    const std::vector<std::array<std::size_t, 2>>& points = codePoints(d);
    local.assign(points.size(), 0);
    const std::size_t n = std::size_t{1} << d, gridVertices = (n + 1) * (n + 2) / 2;
    for (std::size_t q = 0; q < points.size(); ++q) {
      if (q >= gridVertices && !finer[(q - gridVertices) / n]) continue;
      local[q] = static_cast<std::uint32_t>(all.size());
      all.push_back(tilePoint(t, static_cast<std::int64_t>(points[q][0]), static_cast<std::int64_t>(points[q][1]), d + 1));
    }
    forEachGridTriangle(d, finer, [&](const std::array<std::size_t, 3>& code, bool isPiece) {
      tp.triangle.push_back({local[code[0]], local[code[1]], local[code[2]]});
      tp.slot.push_back(static_cast<std::uint8_t>(2 * index + (isPiece ? 1 : 0)));
      tp.level.push_back(static_cast<std::uint8_t>(1 + t.ring + d));
    });
  }
  // One point per position: renumber the triangles' corners.
  std::vector<std::pair<std::uint64_t, std::uint32_t>> keyed(all.size());
  for (std::uint32_t q = 0; q < all.size(); ++q)
    keyed[q] = {(static_cast<std::uint64_t>(all[q][0]) << 32) | static_cast<std::uint64_t>(all[q][1]), q};
  std::sort(keyed.begin(), keyed.end());
  local.assign(all.size(), 0);
  for (std::size_t q = 0; q < keyed.size(); ++q) {
    if (q == 0 || keyed[q].first != keyed[q - 1].first) {
      tp.coordinate.push_back(all[keyed[q].second]);
      tp.point.push_back(fanPointRef(fan, all[keyed[q].second]));
    }
    local[keyed[q].second] = static_cast<std::uint32_t>(tp.point.size() - 1);
  }
  for (auto& tri : tp.triangle)
    for (std::uint32_t& point : tri) point = local[point];
  int finestRing = 0;
  for (int j = 1; j <= fan.c; ++j) finestRing = std::max(finestRing, fan.level(j));
  for (int depth = finestRing; depth <= kShallowFanDepth; ++depth) {
    FanTemplate::DirectPoints& direct = tp.direct[static_cast<std::size_t>(depth)];
    const int shift = kScaleLog - depth;
    for (const std::int64_t t : fan.edgePoints) {
      direct.sideZero.push_back(bounds::tileVertex(depth, static_cast<int>(t >> shift), 0));
      direct.sideTwo.push_back(bounds::tileVertex(depth, 0, static_cast<int>(t >> shift)));
    }
    constexpr std::size_t kUnset = ~std::size_t{0};
    direct.interior.assign(fan.interiorCount, kUnset);
    for (int j = 1; j <= fan.c; ++j) {
      const int toDepth = depth - fan.level(j);  // ring j's lattice in the face's grid
      forEachRingPoint(fan, j, [&](std::size_t q, std::size_t i, std::size_t k) {
        direct.interior[q] = bounds::tileVertex(depth, static_cast<int>(i << toDepth), static_cast<int>(k << toDepth));
      });
    }
    LOOPBOUND_CHECK(std::find(direct.interior.begin(), direct.interior.end(), kUnset) == direct.interior.end());
  }
  return tp;
}

/// The fan templates of the chains refined so far, for every refiner of the process (like
/// gridTemplate): a template depends on the chain only, and building one (a sort of its
/// tiles' points) cost a tenth of a refinement at coarse eps (koala_600 at 0.5%: 0.5 of
/// 3.8 M instructions). Nodes of a std::map do not move, so a template's address stays
/// valid; entries are never removed (a few hundred bytes to a few hundred kB each, one per
/// chain and case ever refined).
class FanTemplateCache {
 public:
  /// Variant (finer opposite side), c, e_1..e_c.
  using Key = std::array<std::uint8_t, kMaxChainLevel + 3>;
  static Key keyOf(const Fan& fan, bool finerOpposite) {
    Key key{};
    key[0] = finerOpposite ? 1 : 0;
    key[1] = static_cast<std::uint8_t>(fan.c);
    for (int j = 1; j <= fan.c; ++j) key[static_cast<std::size_t>(j + 1)] = static_cast<std::uint8_t>(fan.e[static_cast<std::size_t>(j)]);
    return key;
  }
  /// The template of chain `fan` (numbered) and case `finerOpposite`, built on first use.
  /// Locks a mutex (no TBB work is done under it). O(log chains) when known.
  static const FanTemplate& get(const Fan& fan, bool finerOpposite) {
    static std::mutex mutex;
    static std::map<Key, FanTemplate> known;
    const Key key = keyOf(fan, finerOpposite);
    const std::lock_guard<std::mutex> lock(mutex);
    const auto found = known.find(key);
    if (found != known.end()) return found->second;
    return known.emplace(key, buildFanTemplate(fan, finerOpposite)).first->second;
  }
};

}  // namespace

struct TileRefiner::State {
  TriangleMesh level1;  ///< after one Loop step (faces 4f + k)
  MeshTopology topology;
  subdiv::StepStencils step;  ///< every level-1 vertex from the input's positions (setPositions)
  subdiv::StepStencils::CombinationBounds stepBounds;  ///< step's, for carrying a fit through it
  std::vector<Vec3d> controlPoints;  ///< the positions level1's were made from (build, setPositions)
  std::vector<Index> usedVertices;  ///< input vertex of each control point (unused ones left out)
  std::size_t numInputVertices = 0;
  /// Per level-1 face its patch: valence n (6 regular), rotation (triangle corner of the net's
  /// v0) and its n + 6 control points at patchVertices[offset ..] (a PatchIndices per face
  /// would be 540 bytes: 190 MB on armadillo's level 1).
  struct Patch {
    std::uint32_t offset = 0;
    std::uint8_t valence = 0;
    std::uint8_t rotation = 0;
    [[nodiscard]] int numControlPoints() const { return valence + 6; }
  };
  std::vector<Patch> patch;
  std::vector<Index> patchVertices;
  /// Loop's limit mask per valence (loop_rules.h): a level-1 vertex's limit position from
  /// its 1-ring, (n + 1) multiply-adds instead of a patch's n + 6.
  std::array<loop::VertexMask, bounds::kMaxValence + 1> limitMask{};
  /// Loop's two limit tangent masks per valence (loop_rules.h interiorTangentWeight).
  std::array<std::array<std::vector<double>, 2>, bounds::kMaxValence + 1> tangentMask{};
  std::vector<Index> fanOfFace;             ///< per level-1 face: its fan, or kInvalidIndex if regular
  /// Per level-1 edge: the fan whose two faces it separates (a side through the fan's
  /// extraordinary vertex; two faces of a fan share no other), or kInvalidIndex.
  std::vector<Index> fanOfEdge;
  std::size_t numInputFaces = 0;
  double bboxDiagonal = 0.0;
  double maxAbsCoordinate = 0.0;
  std::array<const bounds::ValenceTable*, bounds::kMaxValence + 1> tables{};
  // Bounds that depend on the positions only (computeBounds: at build and setPositions).
  std::vector<bounds::RegularTileBound> regularBound;  ///< per regular face
  /// Per level-1 face, the bound of its whole patch (a tile of depth 0), raw. A regular
  /// face's: the smaller of the a-priori cell constant and the regular table's bound, often
  /// tighter (the constant is for every depth; the table bound is for the whole patch only).
  /// A fan face's: its corner tile T_0's (FanFaceTiles::corner[0]), kept here too so that the
  /// passes over many faces without a chain read one compact array.
  std::vector<double> wholePatchBound;
  /// With the distance forms, per regular face its four cells at depth 1 (its children's
  /// patches, each bounded as DistanceForms::wholeTriangleBound is) and, per set of finer
  /// sides, the largest bound of the cells' pieces (a corner child's cell is cut along the
  /// face's sides it lies on: child k along sides k and k - 1), each no larger than the
  /// a-priori constant of depth 1.
  struct Depth1Bounds {
    double cell = 0.0;
    std::array<double, 8> piece{};
    /// The children whose forms were made before one failed both ways (4: none did); the
    /// pieces of those after it keep the a-priori bound (makePieceSet at depth 1, as there),
    /// and below 4 `cell` is the a-priori bound (the children made bound only themselves).
    std::uint8_t children = 4;
    /// Below 4: the largest bound of the children made, the one that failed (carryUnits: made
    /// again at moved positions only where that, shrunk by the motion, could pass).
    double stoppedAt = 0.0;
  };
  /// With the distance forms, per fan face the tiles of a chain of one level (c = 1, ring 1
  /// at depth 0: the face's four children as single triangles): its corner tile T_1
  /// (canonical child 0), its ring-1 tiles A, B, M at depth 0 (children 1, 2, 3) and the
  /// pieces of A and B cut at the face's opposite side, each bounded as wholeTriangleBound
  /// is and no larger than the chain's own bounds.
  struct OneLevelChain {
    double corner = 0.0;
    std::array<double, 3> tile{}, piece{};
  };
  /// With TileBuildOptions::distanceForms (`distanceForms`), the bounds of the shallow tiles
  /// with the adaptive refiner's distance forms (detail::wholeTriangleForms: midpoints slid,
  /// the grandchildren's grid), each the smaller of the form and the a-priori (parametric)
  /// bound it replaces, with the slack. They come in units (a regular face, or a fan with all
  /// its faces: its maxima are over them) and in two parts per unit, kPart0 (the whole
  /// patch and its pieces at depth 0: at most about 5 us per regular face, 2 us per fan
  /// face) and kPart1 (the four children: a regular face's cells and pieces at depth 1, a fan
  /// face's chain of one level: at most about 15 us per face). They are made for one eps at
  /// a time (ensureForms), only where it needs them, and each form only as far as that eps
  /// can tell (`enough` of wholeTriangleForms: a form that passes is not tightened, one that
  /// cannot be read is not made), so a snapshot is a function of the positions and the pass
  /// limit alone; a part not made holds the a-priori bounds. refine() reads them unless
  /// TileOptions::parametricBounds.
  struct DistanceForms {
    /// Per level-1 face, its patch as one output triangle: the whole-patch bound's
    /// replacement (wholePatchBound).
    std::vector<double> wholeTriangleBound;
    /// Per regular face, per set of finer sides (bit k: side k), the largest bound of its
    /// Fig. 6 pieces at depth 0 (RegularTileBound::piece's replacement).
    std::vector<std::array<double, 8>> wholePieceBound;
    std::vector<Depth1Bounds> depth1Bound;  ///< per regular face (C / 4 and C' / 4's replacement)
    std::vector<OneLevelChain> oneLevelChain;  ///< per fan face (fanFaceIndex)
    /// Per level-1 face, which of its bounds are of the distance form (smaller than the
    /// parametric ones they replace; result.distanceFormTriangles), in one compact array for
    /// the numbering pass: bits 0-7 at depth 0 (bit 0 whole, bit m the pieces of finer sides
    /// m), bits 8-15 a regular face's at depth 1 (bit 8 its cells, bit 8 + m its pieces) or a
    /// fan face's chain of one level (bit 8 T_1, bit 8 + kind that tile, bit 11 + kind the
    /// pieces of A or B). 0 where not made.
    std::vector<std::uint16_t> distanceFormBits;
    std::vector<double> fanWholeBound;  ///< per fan: the largest wholeTriangleBound of its faces
    std::vector<OneLevelChain> fanOneLevelChain;  ///< per fan: the largest of its faces'
    /// Per input face, WholeFaceBound::regularChildren of its children's wholeTriangleBound.
    std::vector<double> regularChildrenWhole;
    /// Per regular face, which sets of finer sides of wholePieceBound (bit m: set m) and of
    /// depth1Bound's pieces (bit 8 + m) are final: all where the part is not made (the
    /// a-priori bound) or made complete; where it is made for one eps, none at first, then
    /// each set where refine()'s passes ask for it (makePieceSet: a face at depth 0 or 1
    /// reads one set, or none, of the seven).
    std::vector<std::uint16_t> piecesMade;
    /// Per level-1 face, which parts (bit p: part p) hold forms, made at these positions
    /// (computeUnits) or carried from the rest pose (carryUnits); 0: the a-priori bounds.
    std::vector<std::uint8_t> partsMade;
    /// Level-1 faces with a part made at these positions, and carried (RefineResult's
    /// formFacesMade, formFacesCarried).
    std::size_t facesMade = 0, facesCarried = 0;
  };
  /// Per level-1 face, its unit's formsLowerBounds, [p] for part p (a fan's: the largest
  /// over its faces); {-1, -1} until made (by the first eps that fails a threshold of the
  /// unit). They do not depend on the eps, so every eps shares them.
  using FormsLowerBounds = std::vector<std::array<double, 2>>;
  bool distanceForms = true;
  bool formsAtSetPositions = false;  ///< TileBuildOptions::formsAtSetPositions
  /// The two parts of a unit's DistanceForms: what refine() reads at depth 0 and at depth 1.
  static constexpr int kPart0 = 0, kPart1 = 1;
  /// Per level-1 face, per part, the largest of the a-priori bounds the part's forms replace
  /// (part 0: a regular face's whole patch and its pieces at depth 0, a fan's T_0; part 1: a
  /// regular face's cells and pieces at depth 1, a fan's T_1 and ring-1 tiles; a fan's over
  /// all its faces), NaN if one is: an eps needs the part only when this fails its pass
  /// limit (needsForms). Where it passes, so does every form (never larger), and refine()
  /// decides the same without them.
  std::vector<std::array<double, 2>> formsThreshold;
  /// The forms made at these positions (reset by computeBounds): per pass limit (refine()'s
  /// passLimit) of the kCoveredLimits most recent, its snapshot, so that refining again at
  /// one of them (a new camera, a new frame of a static mesh) makes nothing; and the lower
  /// bounds made so far. A snapshot is never changed once published, so calls in flight
  /// keep reading theirs; two calls at one new limit both make it (the same values) and the
  /// later one's is kept. As ChainCache, the lock is never held during parallel work.
  struct LimitForms {
    double passLimit = 0.0;
    int levelCap = 0;  ///< (the pieces made depend on the depths the passes reach)
    std::shared_ptr<const DistanceForms> forms;
  };
  /// What ensureForms gives a refine() call: the snapshot to read and, for a new limit, the
  /// same snapshot to complete (its piece sets, makePieceSet) and publish (publishForms).
  struct FormsForCall {
    std::shared_ptr<const DistanceForms> forms;
    std::shared_ptr<DistanceForms> fresh;
  };
  /// The general faces' bounds at one pass limit (featureBound splits by the eps, so they
  /// depend on it): per general face, per depth computed so far, its cells' largest bound and
  /// per set of finer sides its pieces' (bit m of `pieces`: set m computed), raw. Made by
  /// refine() where its fixed point asks (in order, so the same at every call with the same
  /// positions and limit) and kept, like the forms, for the last kCoveredLimits limits.
  struct GeneralDepth {
    double cell = 0.0;
    std::array<double, 8> piece{};
    std::uint8_t pieces = 0;
    bool made = false;  ///< `cell` is made (a depth can be skipped: nothing passes)
  };
  struct GeneralBounds {
    std::vector<std::vector<GeneralDepth>> face;  ///< per general face, per depth 0 .. size - 1
  };
  struct GeneralLimit {
    double passLimit = 0.0;
    std::shared_ptr<const GeneralBounds> bounds;
  };
  /// The rest pose (TileRefiner::setRestPose): the level-1 positions the forms of its
  /// snapshots were made at, and the snapshots (those made at it until the next
  /// setPositions; with formsAtSetPositions its complete forms). setPositions with
  /// FormsAtNewPositions::CarryFromRestPose carries them (bounds/transport.h) instead of
  /// making them again.
  struct RestPose {
    std::vector<Vec3d> level1Positions;
    std::vector<LimitForms> covered;  ///< (at most kCoveredLimits, as FormsCache::covered)
    std::shared_ptr<const DistanceForms> complete;  ///< with formsAtSetPositions
    /// The lower bounds known at it (FormsCache::lower): carried too, so that a part the rest
    /// pose ruled out is not made here where the carried lower bound rules it out as well.
    std::shared_ptr<const FormsLowerBounds> lower;
    std::vector<std::array<double, 2>> threshold;  ///< its formsThreshold
    /// Per input face the fit of its control points (bounds/transport.h prepareTransportFit)
    /// that serves the four level-1 patches made from them: carryUnits carries it through
    /// the Loop step (throughLinearStep) and fits a level-1 net only where that loses.
    /// The face's support, fitSupport[fitOffset[i] .. fitOffset[i + 1]), is the control
    /// points its children's nets are made of (only those of its faces that carry: regular
    /// and fan faces); fitPoints and fitWeights are parallel to it.
    std::vector<std::uint32_t> fitOffset;
    std::vector<Index> fitSupport;
    std::vector<Vec3d> fitPoints, fitWeights;
    double maxAbsCoordinate = 0.0;  ///< of its control points (the step's rounding there)
    /// The general faces' bounds made at it (GeneralCache's, at setRestPose and until the
    /// next setPositions): carried per face by the fit of its net (refine()).
    std::vector<GeneralLimit> generalCovered;
  };
  /// Objects of a cache that nothing else holds any more, for reuse (their arrays keep their
  /// capacity). Only the cache hands these pointers out, so a count of one cannot grow
  /// again. Memory: a frame retires what the last one used and takes as much again, so
  /// between frames one object more is kept than before (the next base's); at most kMax.
  /// (The cache's mutex held.)
  template <class T>
  struct Spares {
    static constexpr std::size_t kMax = 6;
    std::vector<std::shared_ptr<T>> items;
    void retire(std::shared_ptr<const T> object) {
      if (object && object.use_count() == 1 && items.size() < kMax) items.push_back(std::const_pointer_cast<T>(std::move(object)));
    }
    /// A spare (its contents those of an earlier use) or a new default-constructed T.
    std::shared_ptr<T> take() {
      if (items.empty()) return std::make_shared<T>();
      std::shared_ptr<T> object = std::move(items.back());
      items.pop_back();
      return object;
    }
  };
  struct FormsCache {
    std::mutex mutex;
    /// The forms of no unit (noFormsYet), every snapshot's start; with
    /// TileBuildOptions::formsAtSetPositions every form, complete, for every limit.
    std::shared_ptr<const DistanceForms> base;
    std::shared_ptr<const FormsLowerBounds> lower;
    std::vector<LimitForms> covered;  ///< the most recent kCoveredLimits
    /// The rest pose, once setRestPose made one (its level1Positions are read without the
    /// lock: only setRestPose, which is not const, makes them; its covered list under it).
    std::shared_ptr<RestPose> rest;
    /// The positions are the rest pose's (setRestPose; cleared by setPositions): refine()'s
    /// new snapshots join rest->covered too.
    bool atRestPose = false;
    /// The positions were set by setPositions with CarryFromRestPose: a new limit's forms
    /// are carried from the rest pose's nearest snapshot where it has them.
    bool carrying = false;
    /// Forms and lower bounds that nothing holds any more (dropped by setPositions or replaced
    /// by a call), kept so that the next ones reuse their arrays: made afresh, fuze's 0.6 MB
    /// of forms had cost about 80 page faults per frame (0.15 ms on the development VM), and
    /// target's lower bounds (0.2 MB each, three per carried frame) 120.
    Spares<DistanceForms> spareForms;
    Spares<FormsLowerBounds> spareLower;
  };
  /// A spare DistanceForms of formsCache (contents unspecified) or a new one.
  [[nodiscard]] std::shared_ptr<DistanceForms> spareForms() const {
    const std::lock_guard<std::mutex> lock(formsCache.mutex);
    return formsCache.spareForms.take();
  }
  /// A copy of `base` for a new limit's snapshot, into a spare's arrays where there is one.
  [[nodiscard]] std::shared_ptr<DistanceForms> copyOfForms(const DistanceForms& base) const {
    std::shared_ptr<DistanceForms> forms = spareForms();
    *forms = base;  // (vectors copy-assigned keep their capacity)
    return forms;
  }
  /// The same for lower bounds.
  [[nodiscard]] std::shared_ptr<FormsLowerBounds> copyOfLower(const FormsLowerBounds& from) const {
    std::shared_ptr<FormsLowerBounds> lower;
    {
      const std::lock_guard<std::mutex> lock(formsCache.mutex);
      lower = formsCache.spareLower.take();
    }
    *lower = from;
    return lower;
  }
  /// About 150 bytes per level-1 face each.
  static constexpr std::size_t kCoveredLimits = 4;
  /// `entry` into a cache's `covered` list (the forms', the general faces'), replacing the
  /// one `sameKey` finds and dropping the oldest beyond kCoveredLimits. (Its mutex held.)
  template <class Entry, class SameKey>
  static void keepRecent(std::vector<Entry>& covered, Entry entry, SameKey&& sameKey) {
    std::erase_if(covered, sameKey);
    if (covered.size() == kCoveredLimits) covered.erase(covered.begin());
    covered.push_back(std::move(entry));
  }
  mutable FormsCache formsCache;
  detail::SmoothPatchAccess smooth;   ///< tables and stencils of the valences present
  /// General faces (refine/general_faces.h; docs/design/regular-tiles.md §8): the level-1
  /// faces with a corner at a boundary, a crease, a dart or a corner tag (feature patches),
  /// and every face of a fan that has such a face (a chain needs the whole fan). Each is a
  /// uniform grid of its own depth like a regular tile, bounded cell by cell (its bounds
  /// depend on the eps: GeneralCache). Their sides are the only ones that can lie on a
  /// boundary.
  struct GeneralFace {
    Index face = kInvalidIndex;
    int code = 0;      ///< valence (smooth) or feature code
    int rotation = 0;  ///< a smooth patch's; 0 for a feature patch
    std::uint32_t netOffset = 0;
    std::uint32_t numPoints = 0;
  };
  std::vector<GeneralFace> general;
  std::vector<Index> generalNet;      ///< level-1 vertices of the general faces' nets
  std::vector<Index> generalOfFace;   ///< per level-1 face: its index in `general`, or kInvalidIndex
  std::vector<std::uint8_t> inputHasGeneral;  ///< per input face: a child is general (never whole)
  detail::FeatureConfigs features;
  detail::GeneralPatchAccess generalAccess;  ///< reads `features` and `smooth` (the State does not move)
  /// Per level-1 vertex that is a corner of a feature face: that face (in `general`) and the
  /// corner whose rows give its limit point and normal (a boundary or crease vertex has no
  /// Loop limit mask); kInvalidIndex elsewhere.
  std::vector<Index> featureSourceFace;
  std::vector<std::uint8_t> featureSourceCorner;
  struct GeneralCache {
    std::mutex mutex;
    std::vector<GeneralLimit> covered;  ///< the most recent kCoveredLimits
  };
  mutable GeneralCache generalCache;
  [[nodiscard]] bool isGeneral(Index f) const { return generalOfFace[f] != kInvalidIndex; }
  /// Neither a fan face nor general: a regular tile (RegularTileBound, the distance forms).
  [[nodiscard]] bool isRegular(Index f) const { return fanOfFace[f] == kInvalidIndex && generalOfFace[f] == kInvalidIndex; }
  /// General face g's net into net[0 ..] (grown when needed).
  void generalNetOf(std::size_t g, std::vector<Vec3d>& net) const { generalNetAt(g, level1.positions, net); }
  /// generalNetOf at the level-1 positions `positions` (the rest pose's).
  void generalNetAt(std::size_t g, const std::vector<Vec3d>& positions, std::vector<Vec3d>& net) const {
    const GeneralFace& face = general[g];
    if (net.size() < generalAccess.stride) net.resize(generalAccess.stride);
    for (std::uint32_t i = 0; i < face.numPoints; ++i) net[i] = positions[generalNet[face.netOffset + i]];
  }
  /// The rest pose's general bounds to carry to `passLimit` (refine()), as restSnapshotFor
  /// chooses the forms' (restPreference); null without a rest pose, when not carrying, or
  /// when it has none. Takes the forms' lock.
  [[nodiscard]] std::shared_ptr<const GeneralBounds> restGeneralFor(double passLimit, std::shared_ptr<const RestPose>& restPose,
                                                                    double& restLimit) const {
    const std::lock_guard<std::mutex> lock(formsCache.mutex);
    if (!formsCache.carrying || formsCache.rest == nullptr || !(passLimit > 0.0)) return nullptr;
    std::shared_ptr<const GeneralBounds> best;
    double bestDistance = kInfinity;
    for (const GeneralLimit& covered : formsCache.rest->generalCovered) {
      if (!(covered.passLimit > 0.0)) continue;
      const double distance = restPreference(covered.passLimit / passLimit);
      if (distance < bestDistance) bestDistance = distance, best = covered.bounds, restLimit = covered.passLimit;
    }
    if (best) restPose = formsCache.rest;
    return best;
  }
  std::vector<std::vector<Index>> fanFaces;  ///< per fan, its faces
  /// Per fan, per face (fanFaces order): the face across its side opposite the fan's vertex.
  std::vector<std::vector<Index>> fanOpposite;
  /// Per input face, the input faces across its sides 0, 1, 2, and the level-1 faces across
  /// them (on side k those of its children k and k + 1: 2k, 2k + 1).
  std::vector<std::array<Index, 3>> inputAcross;
  std::vector<std::array<Index, 6>> inputOutside;
  std::vector<FanBounds> fanBounds;          ///< per fan
  /// Per level-1 vertex its limit position (Loop's limit mask on its 1-ring): the tiles'
  /// corners and the whole input faces' bounds read it.
  std::vector<Vec3d> level1Limit;
  /// Per input face, what bounds it and its Fig. 6 pieces as single triangles (refine()'s
  /// whole input faces; composite_bounds.h pieceNormFromChildren), raw.
  struct WholeFaceBound {
    double uncut = 0.0;                      ///< the face's own bound, with the round-off slack
    std::array<double, 4> childNorm{};       ///< its level-1 faces' whole-patch bounds
    std::array<Vec3d, 3> midpointOffset{};   ///< x(m_k) - T(m_k), T the corners' interpolant
    /// addUp(largest child norm, slack): every Fig. 6 piece overlaps a child and its norm is
    /// at least that child's (pieceNormFromChildren), so when the face is cut into pieces
    /// the largest of their bounds is at least this (test_composite_bounds).
    double cutFloor = 0.0;
    /// Per side k, addUp(the larger norm of children k and k + 1 + |x(m_k) - T(m_k)|, slack):
    /// a side that is not cut is an edge of a piece, which overlaps those two children and
    /// whose interpolant at m_k is T(m_k), so that piece's bound is at least this (the same
    /// sums pieceNormFromChildren rounds; test_composite_bounds).
    std::array<double, 3> uncutSideFloor{};
    /// The largest whole-patch bound of its regular children (0 if none; NaN if one is):
    /// when it passes, they are all at depth 0 (with the distance forms:
    /// DistanceForms::regularChildrenWhole).
    double regularChildren = 0.0;
  };
  std::vector<WholeFaceBound> wholeFaceBound;
  /// Per fan face (fanFaceIndex): the a-priori bounds of ring j's tiles A, B, M at
  /// 3 (j - 1) + kind - 1, and the table bound of each corner sub-patch T_j (raw).
  template <int Levels>
  struct FanTilesThrough {
    std::array<bounds::RegularTileBound, 3 * Levels> tile{};
    std::array<double, Levels + 1> corner{};
  };
  /// Chain levels bounded by build and setPositions: level 1 is what every eps reads (the
  /// thresholds of the distance forms, a chain of one level); a fan's chain at 0.1% of the
  /// diagonal is 1 to 3 levels long, and each further level costs a fan face about 1.3 us
  /// (three a-priori tile bounds, a table bound, one childNets), so refine() bounds them for
  /// the fans that need them (FanExtension, kept). With 2, every setPositions paid level 2
  /// for every fan: fuze 1.65 against 1.05 ms.
  static constexpr int kPrecomputedChainLevel = 1;
  using FanFaceTiles = FanTilesThrough<kPrecomputedChainLevel>;  ///< at build
  using ExtendedFanFaceTiles = FanTilesThrough<kMaxChainLevel>;  ///< in refine(), beyond that
  std::vector<Index> fanFaceIndex;  ///< per level-1 face, into fanFaceTiles (fan faces only)
  std::vector<FanFaceTiles> fanFaceTiles;
  /// A fan's chain bounded beyond kPrecomputedChainLevel (by a refine() call): through
  /// `known`, its bounds and, per face of the fan (fanFaces order), its tiles'.
  struct FanExtension {
    int known = 0;
    FanBounds bounds;
    std::vector<ExtendedFanFaceTiles> tiles;
    /// Per face of the fan (chainStride slots each), the net of T_known, from which the next
    /// extension continues (empty until one has been made: T_1 is not kept by
    /// computeBounds). About 0.3 KB per face.
    std::vector<Vec3d> cornerNets;
  };
  /// The extensions refine() calls made at these positions (reset by computeBounds), so that
  /// refining again at the same eps (a new camera, a new frame of a static mesh) does not
  /// bound them again. A call copies the pointers under the lock and uses its copy, which
  /// keeps the extensions alive; it adds its own under the lock once its output is made. The
  /// lock is never held during the parallel work, so a refine() called from a TBB task,
  /// whose thread may run another such task while it waits, cannot deadlock.
  struct ChainCache {
    std::mutex mutex;
    std::vector<std::shared_ptr<const FanExtension>> fan;  ///< per fan; null: the State's levels only
  };
  mutable ChainCache chainCache;

  /// refine()'s working arrays (RefineBuffers), kept between calls: allocated afresh they
  /// were mapped and zeroed by the kernel on every call (a fifth of a refinement's time at
  /// coarse eps, where the arrays are per level-1 face and edge but the output is small).
  /// About 75 bytes per level-1 face, per concurrent call; a call takes a set or makes one,
  /// and gives it back. Thread-safe; the lock is held only to move a pointer.
  struct RefineBuffers;
  class RefineBufferPool {
   public:
    std::unique_ptr<RefineBuffers> take();
    void give(std::unique_ptr<RefineBuffers> buffers) noexcept;

   private:
    std::mutex mutex_;
    std::vector<std::unique_ptr<RefineBuffers>> free_;
  };
  mutable RefineBufferPool bufferPool;

  [[nodiscard]] bool isFanFace(Index f) const { return fanOfFace[f] != kInvalidIndex; }
  /// An input face's level-1 vertices by piece vertex code (composite_bounds.h): its corners
  /// 0..2, then the midpoints of its sides; child 0 = (a0, m01, m20), child 1 = (m01, a1, m12),
  /// child 2 = (m20, m12, a2) (subdiv/uniform.h's child order).
  [[nodiscard]] std::array<Index, 6> inputFaceVertices(Index input) const {
    const Triangle &t0 = topology.triangle(4 * input), &t1 = topology.triangle(4 * input + 1), &t2 = topology.triangle(4 * input + 2);
    return std::array<Index, 6>{t0[0], t1[1], t2[2], t0[1], t1[2], t0[2]};
  }
  /// The round-off slack every bound gets (refine(), adaptive.cpp "Round-off"): 1e-9 times
  /// the largest control-point coordinate.
  [[nodiscard]] double roundoffSlack() const { return detail::kRoundoffSlackRelative * maxAbsCoordinate; }
  /// maxAbsCoordinate and bboxDiagonal of controlPoints. O(V).
  void setScale() {
    maxAbsCoordinate = 0.0;
    for (const Vec3d& x : controlPoints) maxAbsCoordinate = std::max({maxAbsCoordinate, std::fabs(x.x), std::fabs(x.y), std::fabs(x.z)});
    bboxDiagonal = loopbound::boundingBoxDiagonal(controlPoints);
  }
  /// Face f's n + 6 control points into net[0 ..] (net grows when needed and is not shrunk:
  /// the slots past them are never read).
  void netOf(Index f, std::vector<Vec3d>& net) const { netAt(f, level1.positions, net); }
  /// netOf at the level-1 positions `positions` (the rest pose's: carryUnits).
  void netAt(Index f, const std::vector<Vec3d>& positions, std::vector<Vec3d>& net) const {
    const auto count = static_cast<std::size_t>(patch[f].numControlPoints());
    if (net.size() < count) net.resize(count);
    netInto(f, positions, net.data());
  }
  /// Face f's n + 6 control points at `positions` into out[0 .. n + 6).
  void netInto(Index f, const std::vector<Vec3d>& positions, Vec3d* out) const {
    const Patch& p = patch[f];
    const auto count = static_cast<std::size_t>(p.numControlPoints());
    const Index* index = patchVertices.data() + p.offset;
    const Vec3d* position = positions.data();
    for (std::size_t i = 0; i < count; ++i) out[i] = position[index[i]];
  }
  /// The nets of a fan face's chain: T_0 = the face at ring 0 child 0, then per ring j the four
  /// children of T_{j-1} (corner, A, B, M), `stride` points apart. O(levels (n + 6)).
  /// With `start` (T_startRing's n + 6 points, as an earlier call left them), the chain from
  /// there: rings startRing + 1 .. levels only, O((levels - startRing) (n + 6)).
  void chainNets(Index f, int levels, std::vector<Vec3d>& nets, std::size_t& stride, int startRing = 0,
                 const Vec3d* start = nullptr) const {
    const int n = patch[f].valence;
    stride = chainStride(f);
    nets.resize(stride * 4 * static_cast<std::size_t>(levels + 1));  // slots past a net's points are never read
    const Patch& p = patch[f];
    if (start != nullptr) {
      std::copy_n(start, p.numControlPoints(), nets.data() + 4 * stride * static_cast<std::size_t>(startRing));
    } else {
      startRing = 0;
      netInto(f, level1.positions, nets.data());
    }
    const bounds::PatchStencils& stencils = bounds::PatchStencils::forValence(n);
    for (int j = startRing + 1; j <= levels; ++j)
      stencils.childNets(nets.data() + 4 * stride * static_cast<std::size_t>(j - 1), nets.data() + 4 * stride * static_cast<std::size_t>(j), stride);
  }
  /// The slots per net of fan face f's chain: max(n + 6, 12).
  [[nodiscard]] std::size_t chainStride(Index f) const {
    return static_cast<std::size_t>(std::max(patch[f].valence + 6, bounds::kRegularControlPoints));
  }
  static const Vec3d* ringNet(const std::vector<Vec3d>& nets, std::size_t stride, int ring, int kind) {
    return nets.data() + stride * (4 * static_cast<std::size_t>(ring) + static_cast<std::size_t>(kind));
  }
  /// Fan face f's chain levels from..to into `tiles` (raw bounds). O(to (n + 6)).
  /// computeBounds precomputes kPrecomputedChainLevel levels; refine() extends a fan beyond
  /// them on demand, for that call only (fine eps at high valence).
  /// With `corner` (chainStride(f) slots): T_{from - 1}'s net on entry if `cornerKnown`
  /// (the chain continues from it), T_to's on return, so that a later call extends the chain
  /// without making its nets again.
  template <class Tiles>
  void boundFanFace(Index f, int from, int to, Tiles& tiles, std::vector<Vec3d>& nets, Vec3d* corner = nullptr,
                    bool cornerKnown = false) const {
    std::size_t stride = 0;
    chainNets(f, to, nets, stride, from - 1, cornerKnown ? corner : nullptr);
    if (corner != nullptr) std::copy_n(ringNet(nets, stride, to, 0), patch[f].numControlPoints(), corner);
    const bounds::ValenceTable& table = *tables[static_cast<std::size_t>(patch[f].valence)];
    // The rings' three regular tiles (kinds 1..3 of rings max(from, 1)..to, consecutive in
    // tiles.tile) in one batch.
    std::array<const Vec3d*, 3 * kMaxChainLevel> regular{};
    std::size_t count = 0;
    for (int j = from; j <= to; ++j) {
      tiles.corner[static_cast<std::size_t>(j)] = bounds::boundPatch(table, ringNet(nets, stride, j, 0)).norm;
      if (j == 0) continue;
      for (int kind = 1; kind <= 3; ++kind) regular[count++] = ringNet(nets, stride, j, kind);
    }
    if (count > 0)
      bounds::regularTileBounds(std::span(regular.data(), count), tiles.tile.data() + 3 * (std::max(from, 1) - 1));
  }
  /// regularBound and the fans' bounds from level1.positions, and no distance forms yet
  /// (noFormsYet). Parallel over faces; about 0.3 us per regular face and 3 us per fan face
  /// (its chain through kPrecomputedChainLevel).
  void computeBounds(bool carry = false) {
    const Index numFaces = topology.numFaces();
    computeLimitPoints();  // (the distance forms' corners)
    regularBound.assign(numFaces, {});
    wholePatchBound.assign(numFaces, 0.0);
    fanFaceTiles.assign(fanFaceTiles.size(), {});
    tbb::parallel_for(tbb::blocked_range<Index>(0, numFaces, 64), [&](const tbb::blocked_range<Index>& range) {
      // The regular faces in batches: their nets side by side, then both bounds of the batch
      // in one call each (regularTileBounds four at a time, boundPatches in one loop).
      constexpr std::size_t kBatch = 16;
      std::array<Vec3d, kBatch * bounds::kRegularControlPoints> batchNets;
      std::array<const Vec3d*, kBatch> batchNet{};
      std::array<Index, kBatch> batchFace{};
      std::array<bounds::RegularTileBound, kBatch> tileBound;
      std::array<bounds::PatchBound, kBatch> patchBound;
      std::size_t batched = 0;
      auto flush = [&] {
        bounds::regularTileBounds(std::span(batchNet.data(), batched), tileBound.data());
        bounds::boundPatches(*tables[kRegularValence], batchNets.data(), bounds::kRegularControlPoints, batched,
                             bounds::Estimator::Signed, patchBound.data());
        for (std::size_t b = 0; b < batched; ++b) {
          regularBound[batchFace[b]] = tileBound[b];
          wholePatchBound[batchFace[b]] = std::min(tileBound[b].cell, patchBound[b].norm);
        }
        batched = 0;
      };
      std::vector<Vec3d> nets;
      for (Index f = range.begin(); f != range.end(); ++f) {
        if (isGeneral(f)) {
          wholePatchBound[f] = std::numeric_limits<double>::quiet_NaN();  // (never read: refine() bounds them itself)
          continue;
        }
        if (!isFanFace(f)) {
          Vec3d* net = batchNets.data() + batched * bounds::kRegularControlPoints;
          netInto(f, level1.positions, net);
          batchNet[batched] = net;
          batchFace[batched++] = f;
          if (batched == kBatch) flush();
        } else {
          boundFanFace(f, 0, kPrecomputedChainLevel, fanFaceTiles[fanFaceIndex[f]], nets);
          wholePatchBound[f] = fanFaceTiles[fanFaceIndex[f]].corner[0];
        }
      }
      flush();
    });
    fanBounds.assign(fanFaces.size(), {});
    for (std::size_t i = 0; i < fanFaces.size(); ++i)
      for (Index f : fanFaces[i]) fanBounds[i].maxWithTiles(fanFaceTiles[fanFaceIndex[f]], 0, kPrecomputedChainLevel);
    chainCache.fan.assign(fanFaces.size(), nullptr);
    {
      const std::lock_guard<std::mutex> lock(generalCache.mutex);
      generalCache.covered.clear();
    }
    computeWholeFaceBounds();
    if (distanceForms) computeFormsThresholds();
    std::shared_ptr<DistanceForms> forms = distanceForms ? noFormsYet() : nullptr;
    if (forms && formsAtSetPositions) {
      std::vector<Index> every;
      for (Index f = 0; f < numFaces; ++f)
        if (isRegular(f)) every.push_back(f);
      for (std::size_t i = 0; i < fanFaces.size(); ++i) every.push_back(numFaces + static_cast<Index>(i));
      detail::CallThreads threads(0);
      const RestPose* rest = carry ? formsCache.rest.get() : nullptr;
      std::vector<std::uint8_t> keep;
      if (rest != nullptr && rest->complete) {
        const std::vector<std::pair<Index, std::uint8_t>> remaining =
            carryUnits(every, *rest->complete, kEveryForm, *rest, kEveryForm, *forms, threads);
        every.clear();
        for (const auto& [unit, carried] : remaining) every.push_back(unit), keep.push_back(carried);
      }
      computeUnits(every, kEveryForm, {}, nullptr, *forms, threads, keep.empty() ? nullptr : &keep);
    }
    const std::lock_guard<std::mutex> lock(formsCache.mutex);
    formsCache.spareForms.retire(std::exchange(formsCache.base, std::move(forms)));
    std::shared_ptr<FormsLowerBounds> lower;
    if (distanceForms) {
      lower = formsCache.spareLower.take();
      lower->assign(numFaces, std::array<double, 2>{-1.0, -1.0});
    }
    formsCache.spareLower.retire(std::exchange(formsCache.lower, std::move(lower)));
    for (LimitForms& covered : formsCache.covered) formsCache.spareForms.retire(std::move(covered.forms));
    formsCache.covered.clear();
    formsCache.atRestPose = false;
    formsCache.carrying = carry && formsCache.rest != nullptr;
  }
  /// Which of the rest pose's snapshots a new limit carries, by the ratio of its limit to
  /// this one (smaller is preferred): at or below it, down to half, the finest (its bounds
  /// were tightened furthest: a rest refined also at 0.9 of a frame's eps keeps a margin
  /// for the motion's stretch, and far fewer forms are made again under a bend), a limit
  /// within 1% counting as the same (the round-off slack in it moves with the positions'
  /// magnitude, by far less); else the nearest in ratio.
  static double restPreference(double ratio) {
    return ratio <= 1.01 && ratio >= 0.5 ? std::min(ratio, 1.0) : 1.0 + std::fabs(std::log(ratio));
  }
  /// The rest pose's snapshot to carry to a new pass limit, and its limit into `restLimit`:
  /// with formsAtSetPositions its complete forms, else, of the same level cap, the one whose
  /// limit is the finest at or below this one (down to half of it: restPreference), or else
  /// nearest in ratio (any is valid). Null if none. `sameLimit`: the snapshot at this limit
  /// (within 1%) where the chosen one is finer, else null (carryUnits takes its parts and
  /// piece sets where the finer lacks them). (formsCache.mutex held.)
  [[nodiscard]] std::shared_ptr<const DistanceForms> restSnapshotFor(double passLimit, int levelCap, double& restLimit,
                                                                     std::shared_ptr<const DistanceForms>* sameLimit = nullptr) const {
    restLimit = kEveryForm;
    if (!formsCache.carrying || formsCache.rest == nullptr) return nullptr;
    if (formsAtSetPositions) return formsCache.rest->complete;
    std::shared_ptr<const DistanceForms> best, same;
    double bestDistance = kInfinity;
    for (const LimitForms& covered : formsCache.rest->covered) {
      if (covered.levelCap != levelCap || !(covered.passLimit > 0.0) || !(passLimit > 0.0)) continue;
      const double ratio = covered.passLimit / passLimit;
      const double distance = restPreference(ratio);
      if (distance < bestDistance) bestDistance = distance, best = covered.forms, restLimit = covered.passLimit;
      if (ratio >= 0.99 && ratio <= 1.01) same = covered.forms;
    }
    if (sameLimit != nullptr) *sameLimit = same != best ? same : nullptr;
    return best;
  }
  /// The DistanceForms of no unit: every bound the a-priori one it would replace (what a
  /// unit keeps where its form is not smaller). O(F).
  std::shared_ptr<DistanceForms> noFormsYet() const {
    const Index numFaces = topology.numFaces();
    // Every member written (a spare's arrays hold an earlier pose's values).
    std::shared_ptr<DistanceForms> forms = spareForms();
    forms->wholeTriangleBound = wholePatchBound;
    forms->wholePieceBound.assign(numFaces, {});
    forms->depth1Bound.assign(numFaces, {});
    for (Index f = 0; f < numFaces; ++f) {
      if (!isRegular(f)) continue;
      forms->wholePieceBound[f].fill(regularBound[f].piece);
      forms->wholePieceBound[f][0] = 0.0;
      forms->depth1Bound[f].cell = 0.25 * regularBound[f].cell;  // (exact, as refine()'s C / 4^1)
      forms->depth1Bound[f].piece.fill(0.25 * regularBound[f].piece);
      forms->depth1Bound[f].piece[0] = 0.0;
    }
    forms->oneLevelChain.assign(fanFaceTiles.size(), {});
    for (std::size_t i = 0; i < fanFaceTiles.size(); ++i) {
      const FanFaceTiles& chain = fanFaceTiles[i];
      OneLevelChain& one = forms->oneLevelChain[i];
      one.corner = chain.corner[1];
      for (std::size_t kind = 0; kind < 3; ++kind) one.tile[kind] = chain.tile[kind].cell, one.piece[kind] = chain.tile[kind].piece;
    }
    forms->distanceFormBits.assign(numFaces, 0);
    forms->fanWholeBound.assign(fanFaces.size(), 0.0);
    forms->fanOneLevelChain.assign(fanFaces.size(), {});
    for (std::size_t i = 0; i < fanFaces.size(); ++i) fanMaxima(*forms, i);
    forms->regularChildrenWhole.resize(numInputFaces);
    for (std::size_t input = 0; input < numInputFaces; ++input) forms->regularChildrenWhole[input] = wholeFaceBound[input].regularChildren;
    forms->piecesMade.assign(numFaces, 0xFEFE);
    forms->partsMade.assign(numFaces, 0);
    forms->facesMade = forms->facesCarried = 0;
    return forms;
  }
  /// Fan i's DistanceForms::fanWholeBound and fanOneLevelChain from its faces'. A NaN fails
  /// the fan (detail::largerBound). O(faces of the fan).
  void fanMaxima(DistanceForms& forms, std::size_t i) const {
    auto largest = [](double& into, double x) { into = detail::largerBound(into, x); };
    forms.fanWholeBound[i] = 0.0;
    forms.fanOneLevelChain[i] = {};
    for (Index f : fanFaces[i]) {
      largest(forms.fanWholeBound[i], forms.wholeTriangleBound[f]);
      const OneLevelChain& face = forms.oneLevelChain[fanFaceIndex[f]];
      OneLevelChain& fan = forms.fanOneLevelChain[i];
      largest(fan.corner, face.corner);
      for (std::size_t kind = 0; kind < 3; ++kind) largest(fan.tile[kind], face.tile[kind]), largest(fan.piece[kind], face.piece[kind]);
    }
  }
  /// The largest of `bound` over input face `input`'s regular children (0 if none; a NaN
  /// passes down as it is, where std::max would drop it): WholeFaceBound::regularChildren
  /// of wholePatchBound, DistanceForms::regularChildrenWhole of its wholeTriangleBound. O(1).
  double largestRegularChild(const std::vector<double>& bound, Index input) const {
    double largest = 0.0;
    for (Index f = 4 * input; f < 4 * input + 4; ++f)
      if (isRegular(f) && !std::isnan(largest)) largest = std::isnan(bound[f]) ? bound[f] : std::max(largest, bound[f]);
    return largest;
  }
  /// Whether an eps whose raw pass limit is `passLimit` (refine()) needs part `part` of face
  /// f's unit: some a-priori bound it replaces fails (formsThreshold; NaN fails), and its
  /// forms could pass (the part's lower bound in `lower` does not fail: an unknown one, -1,
  /// rules out nothing). Where they cannot, every test at that depth fails with them as
  /// without. O(1).
  [[nodiscard]] bool needsForms(Index f, int part, double passLimit, const FormsLowerBounds& lower) const {
    const auto p = static_cast<std::size_t>(part);
    return !(formsThreshold[f][p] <= passLimit) && !(lower[f][p] > passLimit);
  }
  /// Whether some a-priori bound of face f's unit fails `passLimit` (before the lower bounds).
  [[nodiscard]] bool failsThreshold(Index f, double passLimit) const {
    return !(formsThreshold[f][kPart0] <= passLimit) || !(formsThreshold[f][kPart1] <= passLimit);
  }
  /// detail::wholeTriangleLowerBounds of face f's patch (net `net`) as output, and of its
  /// children as computeChildForms makes them. About 2 us.
  std::array<double, 2> formsLowerBounds(Index f, const Vec3d* net, double slack) const {
    const Triangle& t = topology.triangle(f);
    return detail::wholeTriangleLowerBounds(smooth, slack, patch[f].valence, patch[f].rotation, net,
                                            {level1Limit[t[0]], level1Limit[t[1]], level1Limit[t[2]]});
  }
  /// formsThreshold from the a-priori bounds. O(F).
  void computeFormsThresholds() {
    // (A NaN passes down: detail::largerBound.)
    formsThreshold.assign(topology.numFaces(), {});
    for (Index f = 0; f < topology.numFaces(); ++f) {
      if (!isRegular(f)) continue;  // (a general face's {0, 0}: it never needs forms)
      const bounds::RegularTileBound& b = regularBound[f];
      formsThreshold[f] = {detail::largerBound(wholePatchBound[f], b.piece), detail::largerBound(0.25 * b.cell, 0.25 * b.piece)};
    }
    for (std::size_t i = 0; i < fanFaces.size(); ++i) {
      std::array<double, 2> largest{};
      for (Index f : fanFaces[i]) {
        const FanFaceTiles& chain = fanFaceTiles[fanFaceIndex[f]];
        largest[kPart0] = detail::largerBound(largest[kPart0], chain.corner[0]);
        largest[kPart1] = detail::largerBound(largest[kPart1], chain.corner[1]);
        for (std::size_t kind = 0; kind < 3; ++kind)
          largest[kPart1] = detail::largerBound(largest[kPart1], detail::largerBound(chain.tile[kind].cell, chain.tile[kind].piece));
      }
      for (Index f : fanFaces[i]) formsThreshold[f] = largest;
    }
  }
  /// The forms this pass limit needs (refine() with the distance forms): the snapshot made
  /// for it if the cache has it, else one made now from FormsCache::base, on `threads`, for
  /// the units whose thresholds fail and whose lower bounds (made first where unknown) do not
  /// rule their parts out, and published. With formsAtSetPositions the complete forms. Cost,
  /// one thread, of a new limit: O(F) to find the units and copy the base (about 150 bytes
  /// per level-1 face), about 2 us per face of a unit for its lower bounds (once per
  /// positions), and at most 5 and 15 us per face for its parts 0 and 1 (less where a cheap
  /// form passes already).
  FormsForCall ensureForms(double passLimit, int levelCap, detail::CallThreads& threads) const {
    std::shared_ptr<const DistanceForms> base, rest, restSame;
    double restLimit = kEveryForm;  // (the pass limit `rest` was made for)
    std::shared_ptr<const FormsLowerBounds> known;
    std::shared_ptr<const RestPose> restPose;
    std::shared_ptr<const FormsLowerBounds> restLower;
    {
      const std::lock_guard<std::mutex> lock(formsCache.mutex);
      if (formsAtSetPositions && !formsCache.carrying) return {formsCache.base, nullptr};
      for (const LimitForms& covered : formsCache.covered)
        if (covered.passLimit == passLimit && covered.levelCap == levelCap) return {covered.forms, nullptr};
      base = formsCache.base;
      known = formsCache.lower;
      rest = restSnapshotFor(passLimit, levelCap, restLimit, &restSame);
      restPose = formsCache.rest;
      if (restPose) restLower = restPose->lower;  // (replaced under the lock by calls at the rest pose)
    }
    const Index numFaces = topology.numFaces();
    std::shared_ptr<DistanceForms> fresh;
    if (rest && formsAtSetPositions) {
      // Every form was carried by setPositions: made here (complete) for the units where a
      // carried bound fails this limit and the rest's passes it.
      // (As carryUnits decides: the rest's passed, or the motion flattened the patch.)
      auto loses = [&](Index f) {
        return (partsFailing(f, *base, *rest, passLimit) & ~restPartsFailing(f, *rest, &restPose->threshold, passLimit)) != 0;
      };
      std::vector<Index> losing;
      for (Index f = 0; f < numFaces; ++f)
        if (isRegular(f) && loses(f)) losing.push_back(f);
      for (std::size_t i = 0; i < fanFaces.size(); ++i)
        if (std::any_of(fanFaces[i].begin(), fanFaces[i].end(), loses)) losing.push_back(numFaces + static_cast<Index>(i));
      if (losing.empty()) {
        const std::lock_guard<std::mutex> lock(formsCache.mutex);
        coverLimit(passLimit, levelCap, base);
        return {base, nullptr};
      }
      fresh = copyOfForms(*base);
      computeUnits(losing, kEveryForm, {}, nullptr, *fresh, threads);
      return {fresh, fresh};
    }
    // The units (regular faces f, fans as numFaces + i) whose thresholds fail.
    std::vector<Index> units;
    for (Index f = 0; f < numFaces; ++f)
      if (isRegular(f) && failsThreshold(f, passLimit)) units.push_back(f);
    for (std::size_t i = 0; i < fanFaces.size(); ++i)
      if (failsThreshold(fanFaces[i][0], passLimit)) units.push_back(numFaces + static_cast<Index>(i));
    std::vector<std::uint8_t> keep;  // (per unit: its parts carried, not to make)
    // This call's lower bounds: the published ones (`known`) and those it adds, the rest's
    // carried where this pose has none and those computeUnits makes (it reads and writes
    // this one array: a unit reads and writes only its own faces).
    std::shared_ptr<FormsLowerBounds> lower;
    if (rest && !units.empty()) {
      // Carried from the rest pose where it made them, made here where it did not or where
      // the carried bounds lose what the rest's passed (carryUnits): those units only.
      fresh = copyOfForms(*base);
      lower = copyOfLower(*known);
      const std::vector<std::pair<Index, std::uint8_t>> toMake =
          carryUnits(units, *rest, restLimit, *restPose, passLimit, *fresh, threads, restLower.get(), lower.get(),
                     &restPose->threshold, restSame.get());
      units.clear();
      for (const auto& [unit, carried] : toMake) units.push_back(unit), keep.push_back(carried);
    } else {
      bool lowerMissing = false;
      for (const Index& unit : units) lowerMissing |= (*known)[unitFaces(unit)[0]][0] < 0.0;
      if (lowerMissing) lower = copyOfLower(*known);
    }
    if (!units.empty()) {
      if (!fresh) fresh = copyOfForms(*base);
      computeUnits(units, passLimit, lower ? *lower : *known, lower.get(), *fresh, threads, keep.empty() ? nullptr : &keep);
    }
    const std::lock_guard<std::mutex> lock(formsCache.mutex);
    if (lower) {
      if (formsCache.lower != known) {
        // Another call published lower bounds meanwhile: its and ours (O(F) under the lock,
        // no parallel work; a unit's are the same whoever made them).
        std::shared_ptr<FormsLowerBounds> merged = formsCache.spareLower.take();
        *merged = *formsCache.lower;
        for (Index f = 0; f < numFaces; ++f)
          if ((*merged)[f][0] < 0.0) (*merged)[f] = (*lower)[f];
        formsCache.spareLower.retire(std::exchange(lower, std::move(merged)));
      }
      std::shared_ptr<const FormsLowerBounds> replaced = std::exchange(formsCache.lower, std::move(lower));
      if (formsCache.atRestPose) formsCache.rest->lower = formsCache.lower;
      known.reset();  // (the replaced one, unless another call had replaced it)
      formsCache.spareLower.retire(std::move(replaced));
    }
    if (!fresh) {  // (nothing to complete: publish the base for this limit now)
      coverLimit(passLimit, levelCap, base);
      return {base, nullptr};
    }
    return {fresh, fresh};
  }
  /// The snapshot of a new limit, completed by its refine() call, into the cache (the later of
  /// two calls at one limit replaces the earlier's: the same values). Under the lock, O(1).
  void publishForms(double passLimit, int levelCap, std::shared_ptr<const DistanceForms> forms) const {
    const std::lock_guard<std::mutex> lock(formsCache.mutex);
    coverLimit(passLimit, levelCap, std::move(forms));
  }
  /// (formsCache.mutex held.)
  void coverLimit(double passLimit, int levelCap, std::shared_ptr<const DistanceForms> forms) const {
    auto same = [&](const LimitForms& covered) { return covered.passLimit == passLimit && covered.levelCap == levelCap; };
    if (formsCache.atRestPose) keepRecent(formsCache.rest->covered, LimitForms{passLimit, levelCap, forms}, same);
    keepRecent(formsCache.covered, LimitForms{passLimit, levelCap, std::move(forms)}, same);
  }
  /// Set `finer` (1..7) of regular face f's pieces at `depth` (0 or 1) in `into`, whose part
  /// was made for `passLimit` without them (DistanceForms::piecesMade): the value and
  /// distance-form bit that making every set gives, bit for bit (each set is made on its own:
  /// wholeTriangleForms, childBounds). About 1.5 us (the face's children and grandchildren
  /// again; at depth 1 up to three children's) and the set's forms.
  void makePieceSet(Index f, int depth, unsigned finer, double passLimit, DistanceForms& into) const {
    std::vector<Vec3d> net;
    netOf(f, net);
    const double slack = roundoffSlack();
    if (depth == 1) {
      const unsigned bit = childBounds(f, net.data(), slack, into, passLimit, ChildPieces::One, finer);
      into.distanceFormBits[f] = static_cast<std::uint16_t>(into.distanceFormBits[f] | bit << 8);
      into.piecesMade[f] = static_cast<std::uint16_t>(into.piecesMade[f] | 1u << (8 + finer));
      return;
    }
    const Triangle& t = topology.triangle(f);
    const detail::WholeTriangleForms forms = detail::wholeTriangleForms(
        smooth, slack, patch[f].valence, patch[f].rotation, net.data(), {level1Limit[t[0]], level1Limit[t[1]], level1Limit[t[2]]},
        1u << finer, wholePatchBound[f], passLimit);
    const double apriori = regularBound[f].piece;
    into.wholePieceBound[f][finer] = detail::smallerBound(forms.piece[finer], apriori);
    if (forms.piece[finer] < apriori) into.distanceFormBits[f] = static_cast<std::uint16_t>(into.distanceFormBits[f] | (forms.distanceForm & (1u << finer)));
    into.piecesMade[f] = static_cast<std::uint16_t>(into.piecesMade[f] | 1u << finer);
  }
  /// computeUnits' pass limit that makes every part of every unit, complete
  /// (TileBuildOptions::formsAtSetPositions; `enough` of wholeTriangleForms).
  static constexpr double kEveryForm = -1.0;
  /// Per unit of `units` (as ensureForms lists them) into `forms`, in parallel: with
  /// passLimit >= 0 its lower bounds where `known` lacks them (into `lower`, a copy of it,
  /// which is then non-null), then the parts passLimit needs (needsForms), each as far as
  /// passLimit can tell (wholeTriangleForms' `enough`); with kEveryForm both parts complete.
  /// Each unit writes its own faces' entries (a fan its own maxima); the input faces'
  /// maxima after. `keep`: per unit, parts not to make (carried from the rest pose).
  void computeUnits(const std::vector<Index>& units, double passLimit, const FormsLowerBounds& known, FormsLowerBounds* lower,
                    DistanceForms& forms, detail::CallThreads& threads, const std::vector<std::uint8_t>* keep = nullptr) const {
    const Index numFaces = topology.numFaces();
    const double slack = roundoffSlack();
    const bool everyPart = passLimit == kEveryForm;
    std::vector<std::uint8_t> madePart0(units.size(), 0);
    std::vector<std::uint32_t> madeFaces(units.size(), 0);
    threads.forRange(std::size_t{0}, units.size(), std::size_t{4}, [&](const tbb::blocked_range<std::size_t>& range) {
      std::vector<Vec3d> net;
      for (std::size_t u = range.begin(); u != range.end(); ++u) {
        const Index unit = units[u];
        const std::span<const Index> faces = unitFaces(units[u]);
        unsigned parts = 3u;
        if (!everyPart) {
          const FormsLowerBounds* read = &known;
          if (known[faces[0]][0] < 0.0) {
            std::array<double, 2> bound{0.0, 0.0};
            for (Index f : faces) {
              netOf(f, net);
              const std::array<double, 2> face = formsLowerBounds(f, net.data(), slack);
              bound = {std::max(bound[0], face[0]), std::max(bound[1], face[1])};
            }
            for (Index f : faces) (*lower)[f] = bound;
            read = lower;
          }
          parts = 0;
          for (int part : {kPart0, kPart1})
            if (needsForms(faces[0], part, passLimit, *read)) parts |= 1u << part;
        }
        if (keep != nullptr) parts &= ~static_cast<unsigned>((*keep)[u]);  // (carried: carryUnits)
        if (parts == 0) continue;
        for (Index f : faces) {
          netOf(f, net);
          if (parts >> kPart0 & 1u) computeFaceForms(f, net.data(), slack, forms, passLimit);
          if (parts >> kPart1 & 1u) computeChildForms(f, net.data(), slack, forms, passLimit);
          forms.partsMade[f] = static_cast<std::uint8_t>(forms.partsMade[f] | parts);
        }
        madeFaces[u] = static_cast<std::uint32_t>(faces.size());
        if (unit >= numFaces) fanMaxima(forms, unit - numFaces);
        madePart0[u] = static_cast<std::uint8_t>(parts & 1u);
      }
    });
    for (std::size_t u = 0; u < units.size(); ++u) {
      if (units[u] < numFaces && madePart0[u]) forms.regularChildrenWhole[units[u] / 4] = largestRegularChild(forms.wholeTriangleBound, units[u] / 4);
      forms.facesMade += madeFaces[u];
    }
  }
  /// The faces of unit `unit` (a regular face f < numFaces, or fan numFaces + i), as
  /// computeUnits reads them (a regular face's span is `unit` itself: keep it alive).
  [[nodiscard]] std::span<const Index> unitFaces(const Index& unit) const {
    const Index numFaces = topology.numFaces();
    return unit < numFaces ? std::span<const Index>(&unit, 1) : std::span<const Index>(fanFaces[unit - numFaces]);
  }
  /// RestPose's per-input-face fits at the current positions (setRestPose). O(F (n + 6)):
  /// the union of the supports, then a 3x3 inverse and 15 flops per point.
  void prepareInputFaceFits(RestPose& rest) const {
    rest.maxAbsCoordinate = maxAbsCoordinate;
    rest.fitOffset.assign(numInputFaces + 1, 0);
    std::vector<std::pair<Index, double>> terms;
    std::vector<Index> support, all;
    for (std::size_t input = 0; input < numInputFaces; ++input) {
      terms.clear();
      for (Index f = 4 * static_cast<Index>(input); f < 4 * static_cast<Index>(input) + 4; ++f) {
        if (isGeneral(f)) continue;
        const Patch& p = patch[f];
        for (int i = 0; i < p.numControlPoints(); ++i) step.appendTerms(patchVertices[p.offset + static_cast<std::uint32_t>(i)], terms);
      }
      support.clear();
      for (const auto& term : terms) support.push_back(term.first);
      std::sort(support.begin(), support.end());
      support.erase(std::unique(support.begin(), support.end()), support.end());
      all.insert(all.end(), support.begin(), support.end());
      rest.fitOffset[input + 1] = static_cast<std::uint32_t>(all.size());
    }
    rest.fitPoints.resize(all.size());
    rest.fitWeights.resize(all.size());
    for (std::size_t j = 0; j < all.size(); ++j) rest.fitPoints[j] = controlPoints[all[j]];
    rest.fitSupport = std::move(all);
    detail::CallThreads threads(0);
    threads.forRange(std::size_t{0}, numInputFaces, std::size_t{64}, [&](const tbb::blocked_range<std::size_t>& range) {
      for (std::size_t input = range.begin(); input != range.end(); ++input) {
        const std::size_t first = rest.fitOffset[input], count = rest.fitOffset[input + 1] - first;
        if (count != 0)
          bounds::prepareTransportFit(std::span<const Vec3d>(rest.fitPoints.data() + first, count),
                                      std::span<Vec3d>(rest.fitWeights.data() + first, count));
      }
    });
  }
  /// Per input face with a face in `units`, the transport of its fit (RestPose::fitWeights)
  /// from the rest pose to here, carried through the Loop step to the level-1 points made
  /// from its support (bounds/transport.h throughLinearStep): a transport of each of its
  /// level-1 patches' nets, as stored here and at the rest. The others are left at +inf.
  /// About 0.15 us per input face.
  [[nodiscard]] std::vector<bounds::BoundTransport> inputFaceTransports(const std::vector<Index>& units, const RestPose& rest,
                                                                        detail::CallThreads& threads) const {
    const bounds::BoundTransport none{kInfinity, kInfinity, 0.0, kInfinity};
    std::vector<bounds::BoundTransport> out(numInputFaces, none);
    std::vector<std::uint8_t> wanted(numInputFaces, 0);
    for (const Index& unit : units)
      for (Index f : unitFaces(unit)) wanted[f / 4] = 1;
    std::vector<Index> inputs;
    for (std::size_t i = 0; i < numInputFaces; ++i)
      if (wanted[i] != 0) inputs.push_back(static_cast<Index>(i));
    // The step's rounding at either pose: per coordinate at most relativeRounding times the
    // largest control-point coordinate (subdiv::StepStencils::combinationBounds).
    const double roundingBefore = mulUp(stepBounds.relativeRounding, rest.maxAbsCoordinate);
    const double roundingAfter = mulUp(stepBounds.relativeRounding, maxAbsCoordinate);
    threads.forRange(std::size_t{0}, inputs.size(), std::size_t{32}, [&](const tbb::blocked_range<std::size_t>& range) {
      std::vector<Vec3d> after;
      for (std::size_t k = range.begin(); k != range.end(); ++k) {
        const Index input = inputs[k];
        const std::size_t first = rest.fitOffset[input], count = rest.fitOffset[input + 1] - first;
        after.resize(count);
        for (std::size_t j = 0; j < count; ++j) after[j] = controlPoints[rest.fitSupport[first + j]];
        const bounds::BoundTransport parents =
            bounds::preparedBoundTransport(std::span<const Vec3d>(rest.fitPoints.data() + first, count), after,
                                           std::span<const Vec3d>(rest.fitWeights.data() + first, count));
        out[input] = bounds::throughLinearStep(parents, stepBounds.absWeightSum, stepBounds.weightSumError, roundingBefore, roundingAfter);
      }
    });
    return out;
  }
  /// Bound transport (bounds/transport.h) of the units of `units` (as ensureForms lists
  /// them) from snapshot `finest`, made for pass limit `restLimit` at the rest pose
  /// `restPose` (per unit the rest's snapshot at this limit, `restSame`, where that one made
  /// a part `finest` did not or has depth-1 cells it stopped, and its piece sets that pass
  /// where `finest` lacks them: carryMissingPieceSets), into `forms` (a copy of the base:
  /// the a-priori bounds at these positions), in parallel: per face a transport of its net from the rest pose to here (its input
  /// face's fit through the Loop step, inputFaceTransports; where that makes a part fail
  /// that could pass, the fit of its own level-1 net as well, each bound the smaller of the
  /// two), and every bound of the rest's snapshot (a form where the rest made one, else the
  /// rest's a-priori bound: either is a bound at the rest pose), each the smaller of the
  /// carried one and the a-priori one here (its distance-form bit the rest's where the
  /// carried one is smaller: the same phi serves, so the form is kept). The piece sets the
  /// rest has are carried; the others are made here where refine()'s passes ask
  /// (makePieceSet). With `restLower` (the rest's lower bounds) and `lowerHere` (this pose's,
  /// to complete): the rest's carried where this pose has none and the motion kept them
  /// nearly as strong. Returns the units with a part to make here (computeUnits) and the
  /// parts carried (its `keep`). A part is made here where it is needed (its a-priori bound
  /// here fails passLimit and no lower bound rules it out), its carried bounds fail
  /// passLimit (some whole-triangle, cell or piece bound of it) and making it could pass:
  /// the rest's passed (the motion cost more than the margin), or the rest had no forms for
  /// it (or stopped a face's depth-1 cells at one that failed), or they were made for a
  /// coarser limit (tightened only as far as that limit could tell) or the motion flattened
  /// the patch (its a-priori bound here is below the rest's,
  /// `restThreshold`, by a factor that would make the rest's forms pass). For passLimit =
  /// kEveryForm (every form, setPositions) every part is carried.
  /// Cost: about 0.15 us per input face (its fit), 0.3 us per face whose own fit is needed
  /// (on the bench's bends about 3% of the units), and O(1) per bound.
  std::vector<std::pair<Index, std::uint8_t>> carryUnits(const std::vector<Index>& units, const DistanceForms& finest, double restLimit,
                                                         const RestPose& restPose, double passLimit,
                                                         DistanceForms& forms, detail::CallThreads& threads,
                                                         const FormsLowerBounds* restLower = nullptr,
                                                         FormsLowerBounds* lowerHere = nullptr,
                                                         const std::vector<std::array<double, 2>>* restThreshold = nullptr,
                                                         const DistanceForms* restSame = nullptr) const {
    const Index numFaces = topology.numFaces();
    const double slack = roundoffSlack();
    // (A limit within 1% counts as the same: the round-off slack in it moves with the
    // positions' magnitude, by far less.)
    const bool finerCoarser = !(restLimit <= 1.01 * passLimit);
    const std::vector<bounds::BoundTransport> coarse = inputFaceTransports(units, restPose, threads);
    std::vector<std::uint8_t> carried(units.size(), 0), make(units.size(), 0);
    threads.forRange(std::size_t{0}, units.size(), std::size_t{8}, [&](const tbb::blocked_range<std::size_t>& range) {
      std::vector<Vec3d> before, after;
      std::vector<bounds::BoundTransport> transport;
      for (std::size_t u = range.begin(); u != range.end(); ++u) {
        const std::span<const Index> faces = unitFaces(units[u]);
        // The snapshot carried: the finer `rest`, unless the snapshot at this limit made a
        // part of the unit it did not (a lower bound ruled it out at the finer limit) or has
        // all four depth-1 cells where the finer's stopped at one that failed: carried from
        // the finer, those parts would be made again even under a rigid motion.
        auto stopped = [&](const DistanceForms& snapshot) { return !isFanFace(faces[0]) && snapshot.depth1Bound[faces[0]].children < 4; };
        const bool useSame = restSame != nullptr && ((restSame->partsMade[faces[0]] & ~finest.partsMade[faces[0]]) != 0 ||
                                                     (stopped(finest) && !stopped(*restSame)));
        const DistanceForms& rest = useSame ? *restSame : finest;
        const bool restCoarser = useSame ? false : finerCoarser;
        // The rest's lower bounds of the unit, where this pose has none yet: each part's is
        // that of one of its faces, so the smallest carried over the faces bounds it. (Less
        // this pose's round-off, as wholeTriangleLowerBounds takes off its own; kept only
        // where nearly as strong: a weak carried bound would stand in the way of the fresh
        // one, about 2 us, that could rule a part out.)
        const bool lowerMissing =
            lowerHere != nullptr && restLower != nullptr && (*lowerHere)[faces[0]][0] < 0.0 && (*restLower)[faces[0]][0] >= 0.0;
        std::array<double, 2> lower{0.0, 0.0};
        const unsigned restParts = rest.partsMade[faces[0]];
        // A regular face's depth-1 cells stopped at one that failed (Depth1Bounds::children):
        // the others were never bounded at the rest, so made here they could pass, unless
        // the one that failed would fail here too, even shrunk as far as the motion shrinks
        // (else a rigid motion made them again every frame: valence_9 at 0.2%, 18 faces).
        const Depth1Bounds& restCells = rest.depth1Bound[faces[0]];
        const bool stoppedFailsHere = passLimit >= 0.0 && coarse[faces[0] / 4].shrink * restCells.stoppedAt > passLimit;
        const unsigned restIncomplete = !isFanFace(faces[0]) && restCells.children < 4 && !stoppedFailsHere ? 1u << kPart1 : 0u;
        unsigned restFails = 0;
        if (passLimit >= 0.0)
          for (Index f : faces) restFails |= restPartsFailing(f, rest, restThreshold, passLimit);
        const unsigned couldPass = ~restFails | ~restParts | restIncomplete | (restCoarser ? 3u : 0u);
        // Every bound carried with `transport` (per face; the smaller of it and what `forms`
        // holds), then the parts to make. Twice at most: with the input faces' fits, and
        // where those lose what could pass, with each level-1 net's own fit, tighter where
        // the motion bends (residuals over a smaller net) and about 4x the cost.
        auto carryWith = [&]() -> unsigned {
          if (lowerMissing) {
            const std::array<double, 2>& restBound = (*restLower)[faces[0]];
            std::array<double, 2> here{kInfinity, kInfinity};
            for (const bounds::BoundTransport& t : transport)
              for (std::size_t p = 0; p < 2; ++p)
                here[p] = std::min(here[p], std::max(0.0, bounds::carriedLowerBound(t, restBound[p]) * (1.0 - 1e-6) - 2.0 * slack));
            for (std::size_t p = 0; p < 2; ++p) lower[p] = std::max(lower[p], here[p]);
            if (lower[0] >= 0.9 * restBound[0] && lower[1] >= 0.9 * restBound[1])
              for (Index f : faces) (*lowerHere)[f] = lower;
          }
          unsigned carriedFails = 0;
          for (std::size_t k = 0; k < faces.size(); ++k) {
            carryFaceForms(faces[k], rest, transport[k], restParts, forms);
            if (restSame != nullptr && !useSame && passLimit >= 0.0) carryMissingPieceSets(faces[k], *restSame, transport[k], passLimit, forms);
            if (passLimit >= 0.0) carriedFails |= partsFailing(faces[k], forms, rest, passLimit);
          }
          if (units[u] >= numFaces) fanMaxima(forms, units[u] - numFaces);
          unsigned needed = 0;
          if (passLimit >= 0.0)
            for (int part : {kPart0, kPart1}) {
              const bool fails = lowerHere != nullptr ? needsForms(faces[0], part, passLimit, *lowerHere)
                                                      : !(formsThreshold[faces[0]][static_cast<std::size_t>(part)] <= passLimit);
              if (fails) needed |= 1u << part;
            }
          return needed & carriedFails & couldPass & 3u;
        };
        transport.clear();
        for (Index f : faces) transport.push_back(coarse[f / 4]);
        unsigned parts = carryWith();
        if (parts != 0) {
          transport.clear();
          for (Index f : faces) {
            netOf(f, after);
            netAt(f, restPose.level1Positions, before);
            const auto count = static_cast<std::size_t>(patch[f].numControlPoints());
            transport.push_back(bounds::boundTransport(std::span<const Vec3d>(before.data(), count), std::span<const Vec3d>(after.data(), count)));
          }
          parts = carryWith();
        }
        make[u] = static_cast<std::uint8_t>(parts);
        carried[u] = static_cast<std::uint8_t>(restParts & ~make[u]);
      }
    });
    std::vector<std::pair<Index, std::uint8_t>> makeHere;
    for (std::size_t u = 0; u < units.size(); ++u) {
      // (Every part not made here keeps its carried bounds: computeUnits' `keep`.)
      if (make[u] != 0) makeHere.emplace_back(units[u], static_cast<std::uint8_t>(3u & ~make[u]));
      if (carried[u] != 0) forms.facesCarried += unitFaces(units[u]).size();
      if (units[u] < numFaces && !(make[u] >> kPart0 & 1u))
        forms.regularChildrenWhole[units[u] / 4] = largestRegularChild(forms.wholeTriangleBound, units[u] / 4);
    }
    return makeHere;
  }
  /// carryUnits for face f: every bound of `rest` carried into `out` (the parts `made` were
  /// made at the rest pose, the others hold its a-priori bounds: both bound it). O(1).
  /// `carried` (a bound carried from a snapshot whose distance-form bits are `fromBits`) into
  /// `into`, which holds a bound here (the a-priori one, or one carried before): the smaller
  /// is kept (a NaN counting as +inf), with the snapshot's bit `bit` where the carried one
  /// is smaller. O(1).
  static void takeCarried(double carried, std::uint16_t fromBits, unsigned bit, double& into, std::uint16_t& bits) {
    if (!(into <= carried)) bits = static_cast<std::uint16_t>((bits & ~bit) | (fromBits & bit));
    into = detail::smallerBound(carried, into);
  }
  void carryFaceForms(Index f, const DistanceForms& rest, const bounds::BoundTransport& transport, unsigned made,
                      DistanceForms& out) const {
    const std::uint16_t restBits = rest.distanceFormBits[f];
    std::uint16_t bits = out.distanceFormBits[f];
    auto carry = [&](double& into, double restBound, unsigned bit) {
      takeCarried(bounds::carriedBound(transport, restBound), restBits, bit, into, bits);
    };
    carry(out.wholeTriangleBound[f], rest.wholeTriangleBound[f], 1u);
    if (!isFanFace(f)) {
      for (unsigned m = 1; m < 8; ++m)
        if (rest.piecesMade[f] >> m & 1u) carry(out.wholePieceBound[f][m], rest.wholePieceBound[f][m], 1u << m);
      Depth1Bounds& into = out.depth1Bound[f];
      const Depth1Bounds& from = rest.depth1Bound[f];
      carry(into.cell, from.cell, 1u << 8);
      for (unsigned m = 1; m < 8; ++m)
        if (rest.piecesMade[f] >> (8 + m) & 1u) carry(into.piece[m], from.piece[m], 1u << (8 + m));
      into.children = from.children;
      into.stoppedAt = from.stoppedAt;
      out.piecesMade[f] = rest.piecesMade[f];
    } else {
      OneLevelChain& into = out.oneLevelChain[fanFaceIndex[f]];
      const OneLevelChain& from = rest.oneLevelChain[fanFaceIndex[f]];
      carry(into.corner, from.corner, 1u << 8);
      for (unsigned kind = 1; kind <= 3; ++kind) {
        carry(into.tile[kind - 1], from.tile[kind - 1], 1u << (8 + kind));
        if (kind < 3) carry(into.piece[kind - 1], from.piece[kind - 1], 1u << (11 + kind));
      }
    }
    out.distanceFormBits[f] = bits;
    out.partsMade[f] = static_cast<std::uint8_t>(out.partsMade[f] | made);
  }
  /// The piece sets of regular face f that `other` (the rest's snapshot at the frame's own
  /// limit) has and `out` lacks after carryFaceForms from a finer snapshot, carried from
  /// `other` too: a set's value does not depend on the limit it was made for (makePieceSet),
  /// and the frame's passes ask for the sets its own limit asked for at the rest, which a
  /// finer snapshot need not have (made again per frame, they had cost more than the
  /// margin saved). Only where the carried value passes `passLimit`: one that fails is made
  /// when a pass asks for it, as it would have been (carried, the motion's stretch would
  /// have cost triangles). O(1).
  void carryMissingPieceSets(Index f, const DistanceForms& other, const bounds::BoundTransport& transport, double passLimit,
                             DistanceForms& out) const {
    if (isFanFace(f)) return;
    const unsigned missing = other.piecesMade[f] & ~out.piecesMade[f] & ~0x101u;  // (bits 0 and 8 are no sets)
    if (missing == 0) return;
    const std::uint16_t otherBits = other.distanceFormBits[f];
    std::uint16_t bits = out.distanceFormBits[f], taken = 0;
    for (unsigned m = 1; m < 16; ++m) {
      if (!(missing >> m & 1u)) continue;
      double& into = m < 8 ? out.wholePieceBound[f][m] : out.depth1Bound[f].piece[m - 8];
      const double from = m < 8 ? other.wholePieceBound[f][m] : other.depth1Bound[f].piece[m - 8];
      const double carried = bounds::carriedBound(transport, from);
      if (!(carried <= passLimit)) continue;
      takeCarried(carried, otherBits, 1u << m, into, bits);
      taken = static_cast<std::uint16_t>(taken | 1u << m);
    }
    out.distanceFormBits[f] = bits;
    out.piecesMade[f] = static_cast<std::uint16_t>(out.piecesMade[f] | taken);
  }
  /// How much a motion flattened a part, from its a-priori bounds here and at the rest pose:
  /// their ratio where below 0.8, else 1 (the a-priori bounds of a rotated patch differ by
  /// 10-20%: the table's per-axis enclosures are not rotation-invariant). carryUnits' estimate
  /// of how far the rest's forms, made here again, would shrink. O(1).
  static double flattening(double here, double rest) {
    const double ratio = here / rest;
    return ratio < 0.8 ? ratio : 1.0;  // (NaN: 1)
  }
  /// Per part of face f, its largest bound in `forms` that refine() tests: a whole triangle,
  /// a cell, a fan's tile, or a piece set that `sets` has (piecesMade: the others are not
  /// read yet). O(1).
  [[nodiscard]] std::array<double, 2> partLargest(Index f, const DistanceForms& forms, const DistanceForms& sets) const {
    std::array<double, 2> largest{forms.wholeTriangleBound[f], 0.0};
    auto take = [&](int part, double bound) { largest[static_cast<std::size_t>(part)] = detail::largerBound(largest[static_cast<std::size_t>(part)], bound); };
    if (!isFanFace(f)) {
      const Depth1Bounds& depth1 = forms.depth1Bound[f];
      take(kPart1, depth1.cell);
      for (unsigned m = 1; m < 8; ++m) {
        if (sets.piecesMade[f] >> m & 1u) take(kPart0, forms.wholePieceBound[f][m]);
        if (sets.piecesMade[f] >> (8 + m) & 1u) take(kPart1, depth1.piece[m]);
      }
    } else {
      const OneLevelChain& chain = forms.oneLevelChain[fanFaceIndex[f]];
      take(kPart1, chain.corner);
      for (std::size_t k = 0; k < 3; ++k) take(kPart1, chain.tile[k]), take(kPart1, k < 2 ? chain.piece[k] : 0.0);
    }
    return largest;
  }
  /// The parts of face f whose largest bound in the rest's snapshot `rest` (partLargest)
  /// fails passLimit even shrunk by how much the motion flattened the part (`flattening` of
  /// the a-priori bounds here against the rest's, `restThreshold`; none where null): made
  /// again here, those would fail too, as far as that estimate tells (carryUnits, and
  /// ensureForms with formsAtSetPositions). O(1).
  [[nodiscard]] unsigned restPartsFailing(Index f, const DistanceForms& rest, const std::vector<std::array<double, 2>>* restThreshold,
                                          double passLimit) const {
    const std::array<double, 2> largest = partLargest(f, rest, rest);
    unsigned failing = 0;
    for (std::size_t p = 0; p < 2; ++p) {
      const double shrink = restThreshold != nullptr ? flattening(formsThreshold[f][p], (*restThreshold)[f][p]) : 1.0;
      if (!(largest[p] * shrink <= passLimit)) failing |= 1u << p;
    }
    return failing;
  }
  /// The parts of face f with a bound in `forms` above passLimit (partLargest). O(1).
  [[nodiscard]] unsigned partsFailing(Index f, const DistanceForms& forms, const DistanceForms& sets, double passLimit) const {
    const std::array<double, 2> largest = partLargest(f, forms, sets);
    return (!(largest[0] <= passLimit) ? 1u << kPart0 : 0u) | (!(largest[1] <= passLimit) ? 1u << kPart1 : 0u);
  }

  /// Part 0 of face f (DistanceForms): wholeTriangleBound[f], wholePieceBound[f] (regular
  /// faces) and distanceFormBits[f]'s bits 0-7 from
  /// detail::wholeTriangleForms on face f's net (canonical order), its corners the level-1
  /// limit points (the output vertices; the forms' side midpoints, computed from the
  /// children, are the finer neighbours' edge points there up to round-off within the
  /// slack). Each is the smaller of the form and the a-priori (parametric) bound, so never
  /// looser. `enough`: computeUnits' pass limit (wholeTriangleForms). At most about 5 us per
  /// regular face and 2 us per fan face.
  void computeFaceForms(Index f, const Vec3d* net, double slack, DistanceForms& out, double enough) const {
    const Triangle& t = topology.triangle(f);
    const bool fan = isFanFace(f);
    // (For one eps the pieces are made where its passes ask: makePieceSet.)
    const bool everySet = !fan && enough == kEveryForm;
    const detail::WholeTriangleForms forms = detail::wholeTriangleForms(
        smooth, slack, patch[f].valence, patch[f].rotation, net, {level1Limit[t[0]], level1Limit[t[1]], level1Limit[t[2]]},
        everySet ? detail::kAllPieceSets : 0u, wholePatchBound[f], enough);
    out.wholeTriangleBound[f] = detail::smallerBound(forms.whole, wholePatchBound[f]);
    unsigned mask = forms.whole < wholePatchBound[f] ? (forms.distanceForm & 1u) : 0u;
    if (everySet) {
      const double apriori = regularBound[f].piece;
      for (std::size_t finer = 1; finer < 8; ++finer) {
        out.wholePieceBound[f][finer] = detail::smallerBound(forms.piece[finer], apriori);
        if (forms.piece[finer] < apriori) mask |= forms.distanceForm & (1u << finer);
      }
    } else if (!fan) {
      out.piecesMade[f] = static_cast<std::uint16_t>(out.piecesMade[f] & 0xFF00u);
    }
    out.distanceFormBits[f] = static_cast<std::uint16_t>((out.distanceFormBits[f] & 0xFF00u) | mask);
  }
  /// Part 1 of face f (DistanceForms): childBounds, and which of them are of the distance
  /// form into distanceFormBits[f]'s bits 8-15.
  void computeChildForms(Index f, const Vec3d* net, double slack, DistanceForms& into, double enough) const {
    // (For one eps a regular face's pieces are made where the passes ask: makePieceSet.)
    const bool everySet = enough == kEveryForm;
    if (!everySet && !isFanFace(f)) into.piecesMade[f] = static_cast<std::uint16_t>(into.piecesMade[f] & 0x00FFu);
    const unsigned bits = childBounds(f, net, slack, into, enough, everySet || isFanFace(f) ? ChildPieces::All : ChildPieces::None);
    into.distanceFormBits[f] = static_cast<std::uint16_t>((into.distanceFormBits[f] & 0xFFu) | bits << 8);
  }
  /// depth1Bound[f] (a regular face) or oneLevelChain (a fan face) from
  /// detail::wholeTriangleForms on face f's four children; returns which are of the distance
  /// form (distanceFormBits' bits 8-15, shifted down). `enough`: computeUnits' pass limit
  /// (wholeTriangleForms). At most about 15 us per face.
  /// Which of a regular face's depth-1 pieces childBounds makes: every set, none (the cells
  /// only; refine() asks for the sets), or the one set `finer` (the pieces only).
  enum class ChildPieces { All, None, One };
  unsigned childBounds(Index f, const Vec3d* net, double slack, DistanceForms& into, double enough,
                       ChildPieces pieces = ChildPieces::All, unsigned onlySet = 0) const {
    const int n = patch[f].valence, r = patch[f].rotation;
    const Triangle& t = topology.triangle(f);
    const std::array<Vec3d, 3> tri{level1Limit[t[0]], level1Limit[t[1]], level1Limit[t[2]]};
    constexpr std::size_t kStride = bounds::kMaxControlPoints;
    std::array<Vec3d, 4 * kStride> children;
    smooth.stencil(n).childNets(net, children.data(), kStride);
    const std::array<Vec3d, 3> mid = detail::midpointsFromChildren(smooth, n, r, children.data(), kStride);
    // Triangle child k (kChildPiece order) and its corners, as the adaptive refiner's.
    // `cutSides`: the child's sides that a finer neighbour can cut (its pieces are bounded for
    // every non-empty subset of them); `apriori`: the bound of its cell that the caller has.
    auto childForms = [&](int k, unsigned cutSides, double apriori) {
      unsigned sets = 0;
      for (unsigned m = 1; m < 8; ++m) sets |= (m & ~cutSides) == 0 ? 1u << m : 0u;
      if (pieces == ChildPieces::None) sets = 0;
      if (pieces == ChildPieces::One) sets = (onlySet & cutSides) != 0 ? 1u << (onlySet & cutSides) : 0u;
      const int c = detail::canonicalChild(k, r);
      return detail::wholeTriangleForms(smooth, slack, c == 0 ? n : kRegularValence, r,
                                        children.data() + static_cast<std::size_t>(c) * kStride,
                                        detail::childTriangle(k, tri, mid), sets, apriori, enough);
    };
    if (!isFanFace(f)) {
      Depth1Bounds& out = into.depth1Bound[f];
      const double cellApriori = 0.25 * regularBound[f].cell, pieceApriori = 0.25 * regularBound[f].piece;
      // Child k's cell lies on the face's sides k and k - 1: its own sides k and k - 1.
      constexpr std::array<unsigned, 4> kOnFaceSides{0b101u, 0b011u, 0b110u, 0u};
      std::array<detail::WholeTriangleForms, 4> forms;
      if (pieces == ChildPieces::One) {
        // One set of pieces for a face whose cells were made (out.children: those made
        // before one failed both ways; the later ones' pieces stay a-priori, as there).
        double worst = 0.0;
        for (int k = 0; k < 3; ++k) {
          const unsigned cut = onlySet & kOnFaceSides[static_cast<std::size_t>(k)];
          if (cut == 0) continue;
          worst = detail::largerBound(worst, k < out.children ? childForms(k, kOnFaceSides[static_cast<std::size_t>(k)], cellApriori).piece[cut] : kInfinity);
        }
        out.piece[onlySet] = detail::smallerBound(worst, pieceApriori);
        return worst < pieceApriori ? 1u << onlySet : 0u;
      }
      double cells = 0.0;
      out.children = 4;
      out.stoppedAt = 0.0;
      for (int k = 0; k < 4; ++k) {
        forms[static_cast<std::size_t>(k)] = childForms(k, kOnFaceSides[static_cast<std::size_t>(k)], cellApriori);
        cells = detail::largerBound(cells, forms[static_cast<std::size_t>(k)].whole);
        // A cell that fails both ways fails the depth (the largest of the four): the other
        // cells and every piece (read only where the cells pass) decide nothing then.
        if (enough >= 0.0 && !(cells <= enough) && !(cellApriori <= enough)) {
          for (int j = k + 1; j < 4; ++j) forms[static_cast<std::size_t>(j)].piece.fill(kInfinity);
          out.children = static_cast<std::uint8_t>(k + 1);
          out.stoppedAt = cells;
          break;
        }
      }
      // The largest over the children made is no bound of the cells where some were not
      // made: the a-priori one then (it fails `enough` too, so every test decides the same;
      // but a face raised to depth 1 at the level cap reports its cells' bound, and carryUnits
      // reads the value at other limits).
      if (out.children < 4) cells = kInfinity;
      out.cell = detail::smallerBound(cells, cellApriori);
      unsigned bits = cells < cellApriori ? 1u : 0u;
      if (pieces == ChildPieces::None) return bits;
      for (unsigned finer = 1; finer < 8; ++finer) {
        double worst = 0.0;
        for (std::size_t k = 0; k < 3; ++k)
          if (const unsigned cut = finer & kOnFaceSides[k]; cut != 0) worst = detail::largerBound(worst, forms[k].piece[cut]);
        out.piece[finer] = detail::smallerBound(worst, pieceApriori);
        if (worst < pieceApriori) bits |= 1u << finer;
      }
      return bits;
    }
    // A fan face: T_1 is canonical child 0 (triangle child r), A, B canonical 1 and 2
    // (triangle children r + 1, r + 2), M the middle one. A and B are cut at the face's
    // opposite side s = r + 1, which is side s of both in triangle order.
    const FanFaceTiles& chain = fanFaceTiles[fanFaceIndex[f]];
    OneLevelChain& out = into.oneLevelChain[fanFaceIndex[f]];
    const detail::WholeTriangleForms corner = childForms(r, 0u, chain.corner[1]);
    out.corner = detail::smallerBound(corner.whole, chain.corner[1]);
    unsigned bits = corner.whole < chain.corner[1] ? 1u : 0u;
    const unsigned opposite = 1u << ((r + 1) % 3);
    for (int kind = 1; kind <= 3; ++kind) {
      const bounds::RegularTileBound& apriori = chain.tile[static_cast<std::size_t>(kind - 1)];  // ring 1, depth 0
      const detail::WholeTriangleForms tile = childForms(kind == 3 ? 3 : (r + kind) % 3, kind < 3 ? opposite : 0u, apriori.cell);
      auto& cell = out.tile[static_cast<std::size_t>(kind - 1)];
      auto& piece = out.piece[static_cast<std::size_t>(kind - 1)];
      cell = detail::smallerBound(tile.whole, apriori.cell);
      if (tile.whole < apriori.cell) bits |= 1u << kind;
      piece = kind < 3 ? detail::smallerBound(tile.piece[opposite], apriori.piece) : apriori.piece;
      if (kind < 3 && tile.piece[opposite] < apriori.piece) bits |= 1u << (3 + kind);
    }
    return bits;
  }
  /// level1Limit. O(V (n + 1)).
  void computeLimitPoints() {
    level1Limit.resize(topology.numVertices());
    tbb::parallel_for(tbb::blocked_range<Index>(0, topology.numVertices(), 256), [&](const tbb::blocked_range<Index>& range) {
      for (Index v = range.begin(); v != range.end(); ++v) {
        if (featureSourceFace[v] != kInvalidIndex) continue;  // (below)
        const std::span<const Index> ring = topology.ring(v);
        const loop::VertexMask& mask = limitMask[ring.size()];
        Vec3d sum = level1.positions[ring[0]];
        for (std::size_t k = 1; k < ring.size(); ++k) sum += level1.positions[ring[k]];
        level1Limit[v] = mask.center * level1.positions[v] + mask.ring * sum;
      }
    });
    // Vertices of feature faces: their configuration's corner rows (a boundary or crease
    // vertex has no Loop limit mask; at a smooth corner the rows are that mask).
    if (!general.empty()) {
      std::vector<Vec3d> net;
      for (Index v = 0; v < topology.numVertices(); ++v) {
        if (featureSourceFace[v] == kInvalidIndex) continue;
        const GeneralFace& face = general[featureSourceFace[v]];
        generalNetOf(featureSourceFace[v], net);
        level1Limit[v] = generalAccess.cornerLimit(featureSourceCorner[v], face.code, face.rotation, net.data());
      }
    }
  }
  /// wholeFaceBound: the four children's whole-patch bounds and the midpoints' offsets from
  /// the linear interpolant of the face's corners, at the level-1 vertices' limit points.
  /// O(F): a few dozen flops per input face.
  void computeWholeFaceBounds() {
    const double slack = roundoffSlack();
    wholeFaceBound.assign(numInputFaces, {});
    tbb::parallel_for(tbb::blocked_range<Index>(0, static_cast<Index>(numInputFaces), 256), [&](const tbb::blocked_range<Index>& range) {
      for (Index input = range.begin(); input != range.end(); ++input) {
        WholeFaceBound& out = wholeFaceBound[input];
        for (Index k = 0; k < 4; ++k) out.childNorm[k] = wholePatchBound[4 * input + k];
        out.regularChildren = largestRegularChild(wholePatchBound, input);
        if (inputHasGeneral[input]) {  // never whole (refine() does not try): no bound
          out.uncut = out.cutFloor = std::numeric_limits<double>::quiet_NaN();
          out.uncutSideFloor.fill(out.uncut);
          continue;
        }
        const std::array<Index, 6> vertex = inputFaceVertices(input);
        for (std::size_t k = 0; k < 3; ++k)
          out.midpointOffset[k] = level1Limit[vertex[3 + k]] - 0.5 * (level1Limit[vertex[k]] + level1Limit[vertex[(k + 1) % 3]]);
        out.uncut = detail::pieceNormFromChildren(out.childNorm, out.midpointOffset, detail::kWholePiece, slack);
        const auto& child = out.childNorm;
        out.cutFloor = addUp(std::max({child[0], child[1], child[2], child[3]}), slack);
        for (std::size_t k = 0; k < 3; ++k) {
          const Vec3d& offset = out.midpointOffset[k];
          out.uncutSideFloor[k] = addUp(std::max(child[k], child[(k + 1) % 3]) + std::sqrt(glm::dot(offset, offset)), slack);
        }
      }
    });
  }
};

/// The arrays of one refine() call that are not its output (State::RefineBufferPool). Each is
/// given its size and contents where refine() starts using it; only the capacity carries
/// over. The extension pointers are dropped when the set is given back, so a kept set does
/// not keep the chain cache's old entries alive.
struct TileRefiner::State::RefineBuffers {
  std::vector<std::shared_ptr<const FanExtension>> cached;
  std::vector<std::shared_ptr<FanExtension>> boundedNow;
  std::vector<Fan> fans;
  std::vector<const ExtendedFanFaceTiles*> extendedTiles;
  std::vector<Vec3d> extensionNets;
  std::vector<Vec3d> generalNet;
  std::vector<int> depth;
  std::vector<std::uint8_t> presentedLevel;
  std::vector<Index> risen;
  std::vector<Index> work;
  std::vector<std::uint8_t> queued;
  std::vector<std::uint8_t> whole, wholeFiner;
  std::vector<std::array<double, 3>> wholeBound;
  std::vector<Index> cornerId, cornerVertex;
  std::vector<int> edgeDepth;
  std::vector<FaceSide> edgeOwner;
  std::vector<std::size_t> edgeOffset, faceOffset;
  std::vector<std::uint8_t> busy;
  std::vector<Index> busyFaces;
  std::vector<std::uint8_t> busyFinest;
  std::vector<const FanTemplate*> faceTemplate;
  std::vector<std::uint8_t> finerSides;
  std::vector<std::size_t> triangleOffset;
};

std::unique_ptr<TileRefiner::State::RefineBuffers> TileRefiner::State::RefineBufferPool::take() {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    if (!free_.empty()) {
      std::unique_ptr<RefineBuffers> buffers = std::move(free_.back());
      free_.pop_back();
      return buffers;
    }
  }
  return std::make_unique<RefineBuffers>();
}

void TileRefiner::State::RefineBufferPool::give(std::unique_ptr<RefineBuffers> buffers) noexcept {
  buffers->cached.clear();
  buffers->boundedNow.clear();
  const std::lock_guard<std::mutex> lock(mutex_);
  try {
    free_.push_back(std::move(buffers));
  } catch (const std::bad_alloc&) {
    // Not kept (the set is freed): the next call makes one.
  }
}

TileRefiner::TileRefiner(std::unique_ptr<State> state) : state_(std::move(state)) {}
TileRefiner::TileRefiner(TileRefiner&&) noexcept = default;
TileRefiner& TileRefiner::operator=(TileRefiner&&) noexcept = default;
TileRefiner::~TileRefiner() = default;

std::size_t TileRefiner::numInputFaces() const { return state_->numInputFaces; }
double TileRefiner::boundingBoxDiagonal() const { return state_->bboxDiagonal; }

Expected<TileRefiner> TileRefiner::build(const TriangleMesh& input) { return build(input, TileBuildOptions{}); }

Expected<TileRefiner> TileRefiner::build(const TriangleMesh& input, const TileBuildOptions& options) {
  const std::string file = input.sourceName;
  if (Status usable = detail::checkCoordinates(input.positions, file); !usable) return usable.error();
  TriangleMesh compacted;
  std::vector<Index> used;
  const bool dropped = dropUnusedVertices(input, compacted, &used);
  const TriangleMesh& mesh = dropped ? compacted : input;
  if (!dropped) {
    used.resize(input.positions.size());
    for (Index v = 0; v < used.size(); ++v) used[v] = v;
  }
  Expected<MeshTopology> base = MeshTopology::build(mesh);
  if (!base) return base.error();
  // Messages name input vertices (`used` maps the compacted mesh's back).
  bool open = false;
  for (Index e = 0; e < base->numEdges() && !open; ++e) open = base->isBoundaryEdge(e);
  if (open && mesh.tags.interpolateBoundary == 0)
    return InputError{file, "tag interpolateboundary", "boundary interpolation 0 (none) is not supported: OpenSubdiv makes those faces holes"};
  for (Index v = 0; v < base->numVertices(); ++v)
    if (!base->isBoundaryVertex(v) && (base->valence(v) > bounds::kMaxValence || base->valence(v) < bounds::kMinValence))
      return InputError{file, "vertex " + std::to_string(used[v]),
                        "valence " + std::to_string(base->valence(v)) + " is outside [" +
                            std::to_string(bounds::kMinValence) + ", " + std::to_string(bounds::kMaxValence) + "]"};

  auto state = std::make_unique<State>();
  state->usedVertices = std::move(used);
  state->numInputVertices = input.positions.size();
  state->numInputFaces = mesh.triangles.size();
  state->controlPoints = mesh.positions;
  state->setScale();
  subdiv::StepOptions stepOptions;
  stepOptions.allowBoundary = true;  // (OpenSubdiv's boundary rules; crease rules from the tags)
  Expected<subdiv::RefinementStep> step = subdiv::subdivideOnce(mesh, stepOptions);
  if (!step) return step.error();
  state->level1 = std::move(step->child);
  // Chaikin's decay at an edge's far end depends on edges outside a patch's net, so the
  // feature configurations decay semi-sharp features locally only with the uniform method
  // (the adaptive refiner refines the whole mesh first, which a tile's structure does not).
  if (state->level1.tags.creaseMethod == 1) {
    for (const EdgeSharpness& e : state->level1.tags.creases)
      if (loop::isSemiSharp(e.sharpness))
        return InputError{file, "tags", "semi-sharp creases with Chaikin's crease method are not supported by tiled refinement; refine without --tiles"};
    for (const VertexSharpness& v : state->level1.tags.corners)
      if (loop::isSemiSharp(v.sharpness))
        return InputError{file, "tags", "semi-sharp corners with Chaikin's crease method are not supported by tiled refinement; refine without --tiles"};
  }
  {
    std::vector<Index> all(state->level1.positions.size());
    for (Index v = 0; v < all.size(); ++v) all[v] = v;
    Expected<subdiv::StepStencils> stencils = subdiv::StepStencils::build(mesh, stepOptions, all);
    if (!stencils) return stencils.error();
    state->step = std::move(*stencils);
    state->stepBounds = state->step.combinationBounds();
  }
  Expected<MeshTopology> topology = MeshTopology::build(state->level1);
  if (!topology) return topology.error();
  state->topology = std::move(*topology);
  const MeshTopology& top = state->topology;
  state->patch.resize(top.numFaces());
  state->patchVertices.reserve(12 * std::size_t{top.numFaces()});
  for (int n = 3; n <= bounds::kMaxValence; ++n) {
    state->limitMask[static_cast<std::size_t>(n)] = loop::interiorLimitMask(n);
    for (int which = 0; which < 2; ++which)
      for (int k = 0; k < n; ++k) state->tangentMask[static_cast<std::size_t>(n)][static_cast<std::size_t>(which)].push_back(loop::interiorTangentWeight(n, k, which));
  }
  auto prepareValence = [&](int n, Index f) -> Status {
    if (!state->tables[static_cast<std::size_t>(n)]) {
      state->tables[static_cast<std::size_t>(n)] = bounds::findValenceTable(bounds::Parametrization::Exact, n);
      if (!state->tables[static_cast<std::size_t>(n)])
        return InputError{file, mesh.describeTriangle(f / 4), "no table for valence " + std::to_string(n)};
    }
    return {};
  };
  // Feature faces (a corner at a boundary, a crease, a dart or a corner tag) are general
  // faces with their feature configuration's net; every other face is a smooth patch.
  const detail::FeatureTopology featureTopology(state->level1, top);
  state->generalOfFace.assign(top.numFaces(), kInvalidIndex);
  std::vector<Index> localToGlobal;
  std::vector<int> order;
  auto addGeneral = [&](Index f, int code, int rotation, std::span<const Index> net) {
    state->generalOfFace[f] = static_cast<Index>(state->general.size());
    state->general.push_back({f, code, rotation, static_cast<std::uint32_t>(state->generalNet.size()), static_cast<std::uint32_t>(net.size())});
    state->generalNet.insert(state->generalNet.end(), net.begin(), net.end());
  };
  bounds::PatchIndices indices;
  for (Index f = 0; f < top.numFaces(); ++f) {
    if (featureTopology.isFeatureFace(f)) {
      const detail::LocalPatch local = featureTopology.localPatch(f, localToGlobal);
      Expected<int> code = state->features.add(local, order);
      if (!code) return InputError{file, mesh.describeTriangle(f / 4), code.error().message};
      std::vector<Index> net;
      for (int i : order) net.push_back(localToGlobal[static_cast<std::size_t>(i)]);
      addGeneral(f, *code, 0, net);
      continue;
    }
    const bounds::PatchStatus status = bounds::extractPatch(top, f, indices);
    if (status != bounds::PatchStatus::Ok)  // after one step: only a valence out of range
      return InputError{file, mesh.describeTriangle(f / 4), bounds::describe(status)};
    const int n = indices.valence;
    state->patch[f] = {static_cast<std::uint32_t>(state->patchVertices.size()), static_cast<std::uint8_t>(n), indices.rotation};
    state->patchVertices.insert(state->patchVertices.end(), indices.vertices.begin(), indices.vertices.begin() + (n + 6));
    if (Status st = prepareValence(n, f); !st) return st.error();
  }
  for (int n : state->features.smoothValences())
    if (Status st = prepareValence(n, 0); !st) return st.error();
  // The distance forms' children are regular whatever the faces are.
  if (!state->tables[kRegularValence]) state->tables[kRegularValence] = bounds::findValenceTable(bounds::Parametrization::Exact, kRegularValence);
  state->smooth.tables = state->tables;
  for (int n = bounds::kMinValence; n <= bounds::kMaxValence; ++n)
    if (state->tables[static_cast<std::size_t>(n)]) state->smooth.stencils[static_cast<std::size_t>(n)] = &bounds::PatchStencils::forValence(n);
  state->distanceForms = options.distanceForms;
  state->formsAtSetPositions = options.formsAtSetPositions;
  // The fans: one per level-1 vertex that is the extraordinary corner of its smooth faces. A
  // fan missing a face (a feature face at that vertex) is made of general faces instead.
  state->fanOfFace.assign(top.numFaces(), kInvalidIndex);
  {
    std::vector<Index> fanOfVertex(top.numVertices(), kInvalidIndex);
    std::vector<std::vector<Index>> fanFaces;
    std::vector<Index> fanVertex;
    for (Index f = 0; f < top.numFaces(); ++f) {
      if (state->isGeneral(f) || state->patch[f].valence == kRegularValence) continue;
      const Index v = top.triangle(f)[state->patch[f].rotation];
      if (fanOfVertex[v] == kInvalidIndex) fanOfVertex[v] = static_cast<Index>(fanFaces.size()), fanFaces.emplace_back(), fanVertex.push_back(v);
      fanFaces[fanOfVertex[v]].push_back(f);
    }
    for (std::size_t i = 0; i < fanFaces.size(); ++i) {
      if (fanFaces[i].size() == static_cast<std::size_t>(top.valence(fanVertex[i]))) {
        for (Index f : fanFaces[i]) state->fanOfFace[f] = static_cast<Index>(state->fanFaces.size());
        state->fanFaces.push_back(std::move(fanFaces[i]));
        continue;
      }
      for (Index f : fanFaces[i]) {
        const State::Patch& p = state->patch[f];
        addGeneral(f, p.valence, p.rotation, std::span<const Index>(state->patchVertices.data() + p.offset, static_cast<std::size_t>(p.numControlPoints())));
      }
    }
  }
  state->generalAccess.features = &state->features;
  state->generalAccess.smooth = &state->smooth;
  state->generalAccess.stride = static_cast<std::size_t>(std::max(bounds::kMaxControlPoints, state->features.maxPoints()));
  state->inputHasGeneral.assign(state->numInputFaces, 0);
  state->featureSourceFace.assign(top.numVertices(), kInvalidIndex);
  state->featureSourceCorner.assign(top.numVertices(), 0);
  for (std::size_t g = 0; g < state->general.size(); ++g) {
    const State::GeneralFace& face = state->general[g];
    state->inputHasGeneral[face.face / 4] = 1;
    if (!detail::isFeatureCode(face.code)) continue;
    for (int p = 0; p < 3; ++p) {
      const Index v = top.triangle(face.face)[static_cast<std::size_t>(p)];
      if (state->featureSourceFace[v] == kInvalidIndex) state->featureSourceFace[v] = static_cast<Index>(g), state->featureSourceCorner[v] = static_cast<std::uint8_t>(p);
    }
  }
  state->fanOpposite.resize(state->fanFaces.size());
  for (std::size_t i = 0; i < state->fanFaces.size(); ++i)
    for (Index f : state->fanFaces[i]) state->fanOpposite[i].push_back(top.neighbor(f, (state->patch[f].rotation + 1) % 3).face);
  // Across a boundary: kInvalidIndex (only faces with a general child have such a side, and
  // those are never whole).
  state->inputAcross.resize(state->numInputFaces);
  state->inputOutside.resize(state->numInputFaces);
  for (Index face = 0; face < static_cast<Index>(state->numInputFaces); ++face)
    for (int k = 0; k < 3; ++k) {
      const Index across = top.neighbor(4 * face + static_cast<Index>(k), k).face;
      state->inputAcross[face][static_cast<std::size_t>(k)] = across == kInvalidIndex ? kInvalidIndex : across / 4;
      for (int c = 0; c < 2; ++c)
        state->inputOutside[face][static_cast<std::size_t>(2 * k + c)] = top.neighbor(4 * face + static_cast<Index>((k + c) % 3), k).face;
    }
  state->fanOfEdge.assign(top.numEdges(), kInvalidIndex);
  for (Index e = 0; e < top.numEdges(); ++e) {
    const auto [f, g] = top.edgeFaces(e);
    if (g != kInvalidIndex && state->fanOfFace[f] != kInvalidIndex && state->fanOfFace[f] == state->fanOfFace[g]) state->fanOfEdge[e] = state->fanOfFace[f];
  }
  state->fanFaceIndex.assign(top.numFaces(), kInvalidIndex);
  Index fanFaces = 0;
  for (Index f = 0; f < top.numFaces(); ++f)
    if (state->fanOfFace[f] != kInvalidIndex) state->fanFaceIndex[f] = fanFaces++;
  state->fanFaceTiles.resize(fanFaces);
  state->computeBounds();
  return TileRefiner(std::move(state));
}

Status TileRefiner::setPositions(std::span<const Vec3d> positions, FormsAtNewPositions forms) {
  State& s = *state_;
  if (Status usable = detail::checkNewPositions(positions, s.numInputVertices); !usable) return usable;
  std::vector<Vec3d>& controlPoints = s.controlPoints;
  for (std::size_t v = 0; v < s.usedVertices.size(); ++v) controlPoints[v] = positions[s.usedVertices[v]];
  s.step.apply(controlPoints, s.level1.positions);
  s.setScale();
  s.computeBounds(forms == FormsAtNewPositions::CarryFromRestPose);
  return {};
}

void TileRefiner::setRestPose() {
  State& s = *state_;
  auto rest = std::make_shared<State::RestPose>();
  rest->level1Positions = s.level1.positions;
  rest->threshold = s.formsThreshold;
  s.prepareInputFaceFits(*rest);
  {
    const std::lock_guard<std::mutex> lock(s.generalCache.mutex);
    rest->generalCovered = s.generalCache.covered;
  }
  const std::lock_guard<std::mutex> lock(s.formsCache.mutex);
  rest->covered = s.formsCache.covered;
  rest->lower = s.formsCache.lower;
  if (s.formsAtSetPositions) rest->complete = s.formsCache.base;
  s.formsCache.rest = std::move(rest);
  s.formsCache.atRestPose = true;
}


RefineResult TileRefiner::refine(const TileOptions& options) const {
  RefineResult result;
  refine(options, result);
  return result;
}

void TileRefiner::refine(const TileOptions& options, RefineResult& result) const {
  const State& s = *state_;
  const MeshTopology& top = s.topology;
  const bool valid = options.eps > 0.0 && options.outputRounding >= 0.0;
  {
    // Replaced entirely, but the arrays keep their capacity: a renderer refining every frame
    // into the same result maps no new pages for the output. Their contents are kept too
    // and resized below, every element then written (a vertex by the face that computes it,
    // a triangle in its face's slots), so that refining again to the same size fills nothing.
    std::vector<Vec3d> positions = std::move(result.mesh.positions);
    std::vector<Triangle> triangles = std::move(result.mesh.triangles);
    std::vector<std::uint8_t> levels = std::move(result.triangleLevel);
    std::vector<double> bounds = std::move(result.triangleBound);
    std::vector<TriangleDomain> domains = std::move(result.triangleDomain);
    std::vector<Vec3d> normals = std::move(result.mesh.normals);
    result = RefineResult{};
    if (!valid) positions.clear(), triangles.clear(), levels.clear(), bounds.clear();
    if (!valid || !options.computeDomains) domains.clear();
    if (!valid || !options.computeNormals) normals.clear();
    result.mesh.normals = std::move(normals);
    result.mesh.positions = std::move(positions);
    result.mesh.triangles = std::move(triangles);
    result.triangleLevel = std::move(levels);
    result.triangleBound = std::move(bounds);
    result.triangleDomain = std::move(domains);
  }
  result.parametricBounds = options.parametricBounds || !s.distanceForms;
  if (!valid) {
    result.reason = "eps must be positive and the output rounding non-negative";
    return;
  }
  // This call's working arrays (State::RefineBufferPool), given back however it ends.
  struct Lease {
    const State& state;
    std::unique_ptr<State::RefineBuffers> held;
    Lease(const State& owner, std::unique_ptr<State::RefineBuffers> buffers) : state(owner), held(std::move(buffers)) {}
    Lease(const Lease&) = delete;
    Lease& operator=(const Lease&) = delete;
    ~Lease() { state.bufferPool.give(std::move(held)); }
  } lease{s, s.bufferPool.take()};
  State::RefineBuffers& buffers = *lease.held;
  // Face-relative caps: levelCap for the chains, maxDepth for any tile's grid.
  const int levelCap = std::clamp(options.maxLevel - 1, 0, kMaxChainLevel);
  const int maxDepth = std::min(levelCap, kMaxTileDepth);
  const double eps = options.eps;
  const Index numFaces = top.numFaces();
  const double slack = s.roundoffSlack();
  // A raw bound plus the round-off slack and the output rounding, rounded up: one addition
  // (addUp(b, addUp(slack, r)) >= b + slack + r exactly).
  const double roundingSlack = addUp(slack, options.outputRounding);
  // (Branch-free: a raw bound is >= 0 or NaN, and roundingSlack > 0, so the sum is > 0.)
  auto certified = [roundingSlack](double bound) { return nextUpNonNegative(bound + roundingSlack); };
  // constant / 4^depth: a multiplication by an exact power of two, rounded as ldexp is.
  static constexpr auto kQuarterPower = [] {
    std::array<double, kMaxTileDepth + 1> power{};
    for (std::size_t d = 0; d < power.size(); ++d) power[d] = d == 0 ? 1.0 : power[d - 1] / 4.0;
    return power;
  }();
  auto scaled = [&](double constant, int depth) { return certified(constant * kQuarterPower[static_cast<std::size_t>(depth)]); };
  // certified(b) <= eps exactly when b <= passLimit: certified is monotone (so are rounded
  // sums and nextUp), so the largest raw bound that passes, found once by bisection on the
  // ordered bit patterns of the non-negative doubles, decides every test without rounding
  // (NaN passes neither). A test of constant c at depth d is c 4^-d <= passLimit.
  const double passLimit = [&] {
    if (!(certified(0.0) <= eps)) return -1.0;
    std::uint64_t pass = 0, fail = std::bit_cast<std::uint64_t>(kInfinity);  // certified(inf) = inf > eps
    while (fail - pass > 1) {
      const std::uint64_t mid = pass + (fail - pass) / 2;
      (certified(std::bit_cast<double>(mid)) <= eps ? pass : fail) = mid;
    }
    return std::bit_cast<double>(pass);
  }();
  // The parallel passes (detail::CallThreads: one thread runs each as one plain loop).
  detail::CallThreads threads(options.threads);

  // The distance forms this eps needs, computed where missing (State::ensureForms; none
  // where nothing can pass). A unit without them holds its a-priori bounds, which then pass
  // (State::formsThreshold), so every test below decides as it would with them.
  const bool useForms = s.distanceForms && !options.parametricBounds && passLimit >= 0.0;
  const State::FormsForCall formsHeld = useForms ? s.ensureForms(passLimit, levelCap, threads) : State::FormsForCall{};
  static const State::DistanceForms kNoForms;  // (read only with useForms)
  const State::DistanceForms& forms = useForms ? *formsHeld.forms : kNoForms;
  result.formFacesMade = forms.facesMade;
  result.formFacesCarried = forms.facesCarried;
  // A regular face's pieces at depth d (0 or 1) with finer sides `finer`, made first where this eps's
  // snapshot is new and lacks them (DistanceForms::piecesMade; the serial passes only). A
  // cached snapshot has every set its eps and level cap ask for: the passes ask the same.
  auto needPieces = [&](Index f, int d, unsigned finer) {
    if (!useForms || (forms.piecesMade[f] >> (8 * d + static_cast<int>(finer)) & 1u)) return;
    LOOPBOUND_CHECK(formsHeld.fresh != nullptr);
    s.makePieceSet(f, d, finer, passLimit, *formsHeld.fresh);
  };
  // The bounds of whole level-1 patches at depth 0: with the distance forms (DistanceForms::
  // wholeTriangleBound) unless the caller needs parametric bounds, else State::
  // wholePatchBound. (cellBound and cellPasses below, and pieceBound and the depth pass's
  // piecesPass, make the same choice of bound, one certified, the other against passLimit:
  // derived from one function they measured 1-2% slower, the large body's code generation.)
  const double* whole0 = useForms ? forms.wholeTriangleBound.data() : s.wholePatchBound.data();
  // The largest bound of a regular face's Fig. 6 pieces at depth 0 with finer sides `finer`.
  auto pieces0 = [&](Index f, unsigned finer) { return useForms ? forms.wholePieceBound[f][finer] : s.regularBound[f].piece; };
  // A regular face's cells at depth d: at depth 0 its whole patch, at depth 1 with the
  // distance forms its children's patches bounded whole (DistanceForms::depth1Bound), else C / 4^d;
  // each form no larger than the a-priori bound it replaces.
  auto cellBound = [&](Index f, int d) {
    return d == 0 ? certified(whole0[f]) : d == 1 && useForms ? certified(forms.depth1Bound[f].cell) : scaled(s.regularBound[f].cell, d);
  };
  // The bound of a regular face's pieces at depth d with finer sides `finer`.
  auto pieceBound = [&](Index f, int d, unsigned finer) {
    return d == 0 ? certified(pieces0(f, finer)) : d == 1 && useForms ? certified(forms.depth1Bound[f].piece[finer]) : scaled(s.regularBound[f].piece, d);
  };
  auto passes = [&](double constant, int depth) { return constant * kQuarterPower[static_cast<std::size_t>(depth)] <= passLimit; };
  auto cellPasses = [&](Index f, int d) {
    return d == 0 ? whole0[f] <= passLimit : d == 1 && useForms ? forms.depth1Bound[f].cell <= passLimit : passes(s.regularBound[f].cell, d);
  };

  // The general faces' bounds at this pass limit (State::GeneralBounds): the cache's, or a
  // copy this call adds to where its passes ask for more (published at the end). Each value
  // depends on the positions, the limit, the face, the depth and the finer sides only.
  const std::vector<State::GeneralFace>& general = s.general;
  std::shared_ptr<const State::GeneralBounds> generalHeld;
  std::shared_ptr<State::GeneralBounds> generalMade;
  if (!general.empty()) {
    const std::lock_guard<std::mutex> lock(s.generalCache.mutex);
    for (const State::GeneralLimit& covered : s.generalCache.covered)
      if (covered.passLimit == passLimit) generalHeld = covered.bounds;
  }
  std::vector<Vec3d>& generalNet = buffers.generalNet;
  auto writableGeneral = [&]() -> State::GeneralBounds& {
    if (!generalMade) {
      generalMade = generalHeld ? std::make_shared<State::GeneralBounds>(*generalHeld) : std::make_shared<State::GeneralBounds>();
      generalMade->face.resize(general.size());
    }
    return *generalMade;
  };
  auto generalTable = [&]() -> const State::GeneralBounds* { return generalMade ? generalMade.get() : generalHeld.get(); };
  // General face g's cells at depth d into `into` (its own vector; no other is touched, so
  // faces can be made in parallel).
  auto makeGeneralCells = [&](std::size_t g, int d, std::vector<State::GeneralDepth>& into, std::vector<Vec3d>& net) {
    const auto at = static_cast<std::size_t>(d);
    if (into.size() <= at) into.resize(at + 1);
    if (into[at].made) return;
    const State::GeneralFace& face = general[g];
    s.generalNetOf(g, net);
    into[at].cell = detail::generalCellBound(s.generalAccess, face.code, face.rotation, net.data(), d, passLimit);
    into[at].made = true;
  };
  auto generalMadeAt = [&](const State::GeneralBounds* table, std::size_t g, int d) {
    return table && table->face[g].size() > static_cast<std::size_t>(d) && table->face[g][static_cast<std::size_t>(d)].made;
  };
  // The raw bounds of general face g at depth d: its cells', and its pieces' with finer sides
  // `finer` (made here if missing: the serial passes).
  auto generalCell = [&](std::size_t g, int d) {
    const State::GeneralBounds* table = generalTable();
    if (!generalMadeAt(table, g, d)) makeGeneralCells(g, d, writableGeneral().face[g], generalNet), table = generalTable();
    return table->face[g][static_cast<std::size_t>(d)].cell;
  };
  auto generalPieces = [&](std::size_t g, int d, unsigned finer) {
    (void)generalCell(g, d);
    const State::GeneralBounds* table = generalTable();
    if (!(table->face[g][static_cast<std::size_t>(d)].pieces >> finer & 1u)) {
      State::GeneralDepth& at = writableGeneral().face[g][static_cast<std::size_t>(d)];
      const State::GeneralFace& face = general[g];
      s.generalNetOf(g, generalNet);
      at.piece[finer] = detail::generalPieceBound(s.generalAccess, face.code, face.rotation, generalNet.data(), d, finer, passLimit);
      at.pieces = static_cast<std::uint8_t>(at.pieces | 1u << finer);
      table = generalTable();
    }
    return table->face[g][static_cast<std::size_t>(d)].piece[finer];
  };
  // Each general face's cells up to the depth where they pass, in parallel, when this limit
  // is new (the first pass below then finds them). Where nothing can pass (an eps below the
  // round-off slack) every face goes to the cap, and only that depth is bounded, once the
  // output is known to fit (the triangle cap, below).
  const int firstGeneralDepth = passLimit < 0.0 ? maxDepth : 0;
  if (!general.empty() && !generalHeld && passLimit >= 0.0) {
    State::GeneralBounds& made = writableGeneral();
    // Carried from the rest pose (setPositions with CarryFromRestPose): its bounds at the
    // nearest limit (State::restGeneralFor), each carried by the fit of its face's net
    // (bounds/transport.h; every general bound is of the form it carries: the feature
    // patches' basis functions and limit rows are convex too, and the hull bounds bound the
    // same difference).
    double restLimit = 0.0;
    std::shared_ptr<const State::RestPose> restPose;
    const std::shared_ptr<const State::GeneralBounds> restGeneral = s.restGeneralFor(passLimit, restPose, restLimit);
    std::vector<std::uint8_t> carriedHere(restGeneral ? general.size() : 0, 0);
    threads.forRange(std::size_t{0}, general.size(), std::size_t{4}, [&](const tbb::blocked_range<std::size_t>& range) {
      std::vector<Vec3d> net, restNet;
      for (std::size_t g = range.begin(); g != range.end(); ++g) {
        std::vector<State::GeneralDepth>& into = made.face[g];
        bounds::BoundTransport transport{kInfinity, kInfinity, 0.0, kInfinity};
        if (restGeneral) {
          s.generalNetOf(g, net);
          s.generalNetAt(g, restPose->level1Positions, restNet);
          const State::GeneralFace& face = general[g];
          transport = bounds::boundTransport(std::span<const Vec3d>(restNet.data(), face.numPoints), std::span<const Vec3d>(net.data(), face.numPoints));
        }
        const std::vector<State::GeneralDepth>* rest = restGeneral ? &restGeneral->face[g] : nullptr;
        for (int d = firstGeneralDepth; d <= maxDepth; ++d) {
          const auto at = static_cast<std::size_t>(d);
          if (rest != nullptr && rest->size() > at && (*rest)[at].made) {
            const State::GeneralDepth& from = (*rest)[at];
            const double carried = bounds::carriedBound(transport, from.cell);
            // Kept where it passes, and where it fails but the rest's failed too, even
            // shrunk as far as the motion shrinks (made here it would most likely fail
            // too); else made here, the smaller of the two kept.
            const bool keep = carried <= passLimit || (!(from.cell <= restLimit) && !(transport.shrink * from.cell <= passLimit));
            if (into.size() <= at) into.resize(at + 1);
            if (!keep) makeGeneralCells(g, d, into, net);
            State::GeneralDepth& here = into[at];
            here.cell = keep ? carried : detail::smallerBound(carried, here.cell);
            here.made = true;
            if (keep) {
              // The piece sets the rest made, where they pass carried (the others are made
              // here when a pass asks).
              for (unsigned m = 0; m < 8; ++m) {
                if (!(from.pieces >> m & 1u)) continue;
                const double piece = bounds::carriedBound(transport, from.piece[m]);
                if (piece <= passLimit) here.piece[m] = piece, here.pieces = static_cast<std::uint8_t>(here.pieces | 1u << m);
              }
              carriedHere[g] = 1;
            }
            if (here.cell <= passLimit) break;
            continue;
          }
          makeGeneralCells(g, d, into, net);
          if (into[at].cell <= passLimit) break;
        }
      }
    });
    result.generalFacesCarried = static_cast<std::size_t>(std::count(carriedHere.begin(), carriedHere.end(), std::uint8_t{1}));
  }

  const auto isFanFace = [&](Index f) { return s.isFanFace(f); };
  const std::vector<Index>& fanOfFace = s.fanOfFace;
  const std::vector<bounds::RegularTileBound>& regularBound = s.regularBound;
  // Per fan, this refinement's chain (settleFan), starting from the levels bounded so far:
  // the State's, or the cached extension (a copy of the pointers, taken under the lock).
  std::vector<std::shared_ptr<const State::FanExtension>>& cached = buffers.cached;
  {
    const std::lock_guard<std::mutex> lock(s.chainCache.mutex);
    cached = s.chainCache.fan;
  }
  std::vector<Fan>& fans = buffers.fans;
  fans.resize(s.fanFaces.size());
  // Per fan face, its tiles' bounds beyond kPrecomputedChainLevel if its fan has them.
  std::vector<const State::ExtendedFanFaceTiles*>& extendedTiles = buffers.extendedTiles;
  extendedTiles.assign(s.fanFaceTiles.size(), nullptr);
  auto useExtension = [&](Fan& fan, const State::FanExtension& extension) {
    fan.bounds = &extension.bounds;
    fan.known = extension.known;
    for (std::size_t p = 0; p < fan.faces->size(); ++p) extendedTiles[s.fanFaceIndex[(*fan.faces)[p]]] = &extension.tiles[p];
  };
  for (std::size_t i = 0; i < fans.size(); ++i) {
    fans[i].reset(&s.fanFaces[i], &s.fanBounds[i], State::kPrecomputedChainLevel);
    if (cached[i]) useExtension(fans[i], *cached[i]);
  }
  // The extensions this call makes (extendFan: fine eps at high valence), for the cache.
  std::vector<std::shared_ptr<State::FanExtension>>& boundedNow = buffers.boundedNow;
  boundedNow.assign(fans.size(), nullptr);
  std::vector<Vec3d>& extensionNets = buffers.extensionNets;
  auto extendFan = [&](Fan& fan, int to) {
    const auto i = static_cast<std::size_t>(&fan - fans.data());
    std::shared_ptr<State::FanExtension>& extension = boundedNow[i];
    if (!extension) {
      if (cached[i]) {
        extension = std::make_shared<State::FanExtension>(*cached[i]);
      } else {
        extension = std::make_shared<State::FanExtension>();
        extension->known = State::kPrecomputedChainLevel;
        extension->bounds = s.fanBounds[i];
        extension->tiles.resize(fan.faces->size());
        for (std::size_t p = 0; p < fan.faces->size(); ++p) {
          const State::FanFaceTiles& built = s.fanFaceTiles[s.fanFaceIndex[(*fan.faces)[p]]];
          std::copy(built.tile.begin(), built.tile.end(), extension->tiles[p].tile.begin());
          std::copy(built.corner.begin(), built.corner.end(), extension->tiles[p].corner.begin());
        }
      }
    }
    // Each face's chain continues from its last corner net (made again from the face's own
    // net the first time), one level at a time as the fan's settling asks (it had been three
    // levels ahead, each extension making the chain from ring 0: at 0.1% about a quarter of
    // the tiles' refine time on bumpy).
    const std::size_t stride = fan.faces->empty() ? 0 : s.chainStride(fan.faces->front());
    const bool cornerKnown = !extension->cornerNets.empty();
    extension->cornerNets.resize(stride * fan.faces->size());
    for (std::size_t p = 0; p < fan.faces->size(); ++p) {
      s.boundFanFace((*fan.faces)[p], extension->known + 1, to, extension->tiles[p], extensionNets,
                     extension->cornerNets.data() + p * stride, cornerKnown);
      extension->bounds.maxWithTiles(extension->tiles[p], extension->known + 1, to);
    }
    extension->known = to;
    useExtension(fan, *extension);
  };

  // 1. Depths: regular faces' d and the fans' chains, raised to a fixed point.
  // presentedLevel: the level a face presents to its neighbours (its depth, or its fan's
  // presented()), kept current while the depths settle.
  std::vector<int>& depth = buffers.depth;
  depth.assign(numFaces, 0);
  std::vector<std::uint8_t>& presentedLevel = buffers.presentedLevel;
  presentedLevel.assign(numFaces, 0);  // (a fan starts without a chain: 0)
  const auto numInput = static_cast<Index>(s.numInputFaces);
  // The regular faces above depth 0 (in order); an input face whose regular children all
  // pass at depth 0 (WholeFaceBound::regularChildren; most at coarse eps) is skipped.
  std::vector<Index>& risen = buffers.risen;
  risen.clear();
  const std::vector<Index>& generalOfFace = s.generalOfFace;
  for (Index input = 0; input < numInput; ++input) {
    if (!s.inputHasGeneral[input] && (useForms ? forms.regularChildrenWhole[input] : s.wholeFaceBound[input].regularChildren) <= passLimit) continue;
    for (Index f = 4 * input; f < 4 * input + 4; ++f) {
      if (isFanFace(f)) continue;
      if (const Index g = generalOfFace[f]; g != kInvalidIndex) {
        depth[f] = firstGeneralDepth;
        while (depth[f] < maxDepth && !(generalCell(g, depth[f]) <= passLimit)) ++depth[f];
      } else {
        while (depth[f] < maxDepth && !cellPasses(f, depth[f])) ++depth[f];
      }
      presentedLevel[f] = static_cast<std::uint8_t>(depth[f]);
      if (depth[f] > 0) risen.push_back(f);
    }
  }
  // The side of fan face f opposite its extraordinary corner (triangle side r + 1).
  auto oppositeSide = [&](Index f) { return (s.patch[f].rotation + 1) % 3; };
  auto settleFan = [&](Fan& fan, int outside) {
    // outside: the largest level presented across the fan faces' opposite sides.
    // A chain of one level (c = 1, ring 1 at depth 0) with the distance forms: the face's
    // four children bounded whole (State::fanOneLevelChain).
    const State::OneLevelChain* oneLevel = useForms ? &forms.fanOneLevelChain[static_cast<std::size_t>(&fan - fans.data())] : nullptr;
    auto okCell = [&](int j, int e) {
      if (oneLevel && fan.c == 1 && j == 1 && e == 0) return std::max({oneLevel->tile[0], oneLevel->tile[1], oneLevel->tile[2]}) <= passLimit;
      return passes(fan.bounds->cellConstant[static_cast<std::size_t>(j)], e);
    };
    auto okPiece = [&](int j, int e) {
      if (oneLevel && fan.c == 1 && j == 1 && e == 0) return std::max(oneLevel->piece[0], oneLevel->piece[1]) <= passLimit;
      return passes(fan.bounds->pieceConstant[static_cast<std::size_t>(j)], e);
    };
    auto okCorner = [&](int j) {
      if (j == 0 && useForms) return forms.fanWholeBound[static_cast<std::size_t>(&fan - fans.data())] <= passLimit;
      if (j == 1 && oneLevel && fan.c == 1) return oneLevel->corner <= passLimit;
      return fan.bounds->corner[static_cast<std::size_t>(j)] <= passLimit;
    };
    for (bool changed = true; changed;) {
      changed = false;
      // Every ring's level stays <= levelCap (e_j <= levelCap - j), so each "at least the
      // neighbour's level - 1" can be met, also at the cap, where ring c is at depth 0 and
      // the corner tile is as fine as it: the output stays balanced and crack-free.
      auto raise = [&](int j, int value) {
        value = std::min({value, maxDepth, levelCap - j});
        if (value > fan.e[static_cast<std::size_t>(j)]) fan.e[static_cast<std::size_t>(j)] = value, changed = true;
      };
      if (fan.c == 0) {
        if ((okCorner(0) && outside <= 0) || levelCap == 0) break;
        fan.c = 1, fan.e[1] = 0, changed = true;
        continue;
      }
      for (int j = 1; j <= fan.c; ++j)
        while (fan.e[static_cast<std::size_t>(j)] < std::min(maxDepth, levelCap - j) && !okCell(j, fan.e[static_cast<std::size_t>(j)]))
          raise(j, fan.e[static_cast<std::size_t>(j)] + 1);
      // The corner tile T_c is one triangle: it must meet eps, and ring c must be at depth 0
      // (the corner is as fine as its neighbour M_c: it has no crack-free pieces).
      if ((!okCorner(fan.c) || fan.e[static_cast<std::size_t>(fan.c)] > 0) &&
          fan.c < levelCap) {
        ++fan.c;
        fan.e[static_cast<std::size_t>(fan.c)] = 0;
        if (fan.c > fan.known) extendFan(fan, fan.c);
        changed = true;
        continue;
      }
      for (int j = 1; j < fan.c; ++j) {
        raise(j, fan.level(j + 1) - 1 - j);
        raise(j + 1, fan.level(j) - 1 - (j + 1));
      }
      raise(1, outside - 1 - 1);
      if (outside > fan.level(1) && !okPiece(1, fan.e[1])) raise(1, fan.e[1] + 1);
      for (int j = 2; j <= fan.c; ++j)
        if (fan.level(j - 1) > fan.level(j) && !okPiece(j, fan.e[static_cast<std::size_t>(j)]))
          raise(j, fan.e[static_cast<std::size_t>(j)] + 1);
      for (int j = 1; j < fan.c; ++j)
        if (fan.level(j + 1) > fan.level(j) && !okPiece(j, fan.e[static_cast<std::size_t>(j)]))
          raise(j, fan.e[static_cast<std::size_t>(j)] + 1);
    }
  };
  {
    // Units: regular faces f, fans numFaces + index.
    UnitQueue work(buffers.work, buffers.queued, numFaces + fans.size());
    // A regular face rises only next to a face that presents more than its depth: at first
    // those, in order (at coarse eps few: every face of bumpy at 0.5% is at depth 0), then
    // every fan.
    for (Index g : risen)
      for (int side = 0; side < 3; ++side)
        if (const Index f = top.neighbor(g, side).face; f != kInvalidIndex && !isFanFace(f) && depth[f] < depth[g]) work.push(f);
    std::sort(work.firstBatch().begin(), work.firstBatch().end());
    for (Index i = 0; i < fans.size(); ++i) work.push(numFaces + i);
    auto push = [&](Index f) { work.push(isFanFace(f) ? numFaces + fanOfFace[f] : f); };
    while (!work.empty()) {
      const Index unit = work.pop();
      if (unit < numFaces) {
        const Index f = unit;
        // (Only a general face has a side on a boundary: no neighbour, no constraint.)
        const Index g = generalOfFace[f];
        auto across = [&](int side) { return top.neighbor(f, side).face; };
        auto levelAcross = [&](int side) {
          const Index other = across(side);
          return g == kInvalidIndex || other != kInvalidIndex ? static_cast<int>(presentedLevel[other]) : 0;
        };
        int need = depth[f];
        int finest = 0;
        for (int side = 0; side < 3; ++side) {
          const int other = levelAcross(side);
          need = std::max(need, other - 1);
          finest = std::max(finest, other);
        }
        need = std::min(need, maxDepth);
        // (At depths 0 and 1 the pieces' bound depends on which sides are finer: those
        // presenting level d + 1, as need is at least every neighbour's level - 1. A general
        // face's pieces are bounded per set of finer sides at every depth.)
        auto finerAt = [&](int d) {
          unsigned finer = 0;
          for (int side = 0; side < 3; ++side) finer |= levelAcross(side) > d ? 1u << side : 0u;
          return finer;
        };
        auto piecesPass = [&](int d) {
          if (g != kInvalidIndex) return generalPieces(g, d, finerAt(d)) <= passLimit;
          if (d > 1 || (d == 1 && !useForms)) return passes(regularBound[f].piece, d);
          const unsigned finer = finerAt(d);
          needPieces(f, d, finer);
          return (d == 0 ? pieces0(f, finer) : forms.depth1Bound[f].piece[finer]) <= passLimit;
        };
        auto cellsPass = [&](int d) { return g != kInvalidIndex ? generalCell(g, d) <= passLimit : cellPasses(f, d); };
        // The cells are tested again at a raised depth: a face that passes at depth 0 by its
        // whole patch's bound (the table's, or a distance form) may fail at depth 1, where
        // the a-priori constant bounds its cells. The bound is not monotone in the depth.
        while (need < maxDepth && (!cellsPass(need) || (finest > need && !piecesPass(need)))) ++need;
        if (need > depth[f]) {
          depth[f] = need;
          presentedLevel[f] = static_cast<std::uint8_t>(need);
          for (int side = 0; side < 3; ++side)
            if (across(side) != kInvalidIndex) push(across(side));
        }
        continue;
      }
      Fan& fan = fans[unit - numFaces];
      int outside = -1;
      const std::vector<Index>& opposite = s.fanOpposite[unit - numFaces];
      for (Index g : opposite) outside = std::max(outside, static_cast<int>(presentedLevel[g]));
      const int before = fan.presented();
      settleFan(fan, outside);
      if (fan.presented() != before) {
        for (Index f : *fan.faces) presentedLevel[f] = static_cast<std::uint8_t>(fan.presented());
        for (Index g : opposite) push(g);
      }
    }
  }
  for (Fan& fan : fans) fan.numberPoints();
  auto presented = [&](Index f) -> int { return presentedLevel[f]; };

  const Index numLevel1Vertices = top.numVertices();

  // 1b. Whole input faces (level 0): an input face whose four level-1 faces are single
  // triangles (depth 0, or a fan face without a chain) and whose neighbours present level
  // 0 along its sides is output as itself, cut into Fig. 6's pieces at the midpoints of the
  // sides whose neighbour is not whole, when every piece meets eps. A piece Q's bound comes
  // from the four children's (composite_bounds.h pieceNormFromChildren, the lookahead
  // argument: on child c, x - T_Q = (x - T_c) - (T_Q - T_c), the second affine there with
  // values at c's corners; State::wholeFaceBound holds what it needs), parametric like every
  // tile bound. Removing a face makes its neighbours' sides finer, so the whole set is a
  // shrinking fixed point.
  std::vector<std::uint8_t>& whole = buffers.whole;
  whole.assign(numInput, 0);
  // Per whole input face: which sides are cut, and each piece's bound.
  std::vector<std::uint8_t>& wholeFiner = buffers.wholeFiner;
  wholeFiner.assign(numInput, 0);
  std::vector<std::array<double, 3>>& wholeBound = buffers.wholeBound;
  wholeBound.resize(numInput);  // (written before it is read: settleWhole)
  auto inputNeighbor = [&](Index input, int k) { return s.inputAcross[input][static_cast<std::size_t>(k)]; };
  // An input face's pieces by its cut sides (bit k: side k; 7, every side, is not whole): at
  // most three.
  static constexpr std::array<detail::PieceSet, 7> kWholePieces = [] {
    std::array<detail::PieceSet, 7> table{};
    table[0].piece[0] = detail::kWholePiece, table[0].count = 1;
    for (unsigned finer = 1; finer < 7; ++finer) table[finer] = detail::piecesForFinerSides(finer);
    return table;
  }();
  auto wholePieces = [](std::uint8_t finer) -> const detail::PieceSet& { return kWholePieces[finer]; };
  // Whether input face `input` can stay whole with the current set; sets its pieces' bounds.
  auto settleWhole = [&](Index input) {
    std::uint8_t finer = 0;
    for (int k = 0; k < 3; ++k)
      if (!whole[inputNeighbor(input, k)]) finer = static_cast<std::uint8_t>(finer | (1 << k));
    if (finer == 7) return false;  // its four children
    const State::WholeFaceBound& face = s.wholeFaceBound[input];
    // A cut face whose floor fails has a piece that fails (the same decisions, fewer pieces
    // bounded; a NaN is left to the pieces).
    if (finer != 0) {
      double floor = face.cutFloor;
      for (std::size_t k = 0; k < 3; ++k)
        if (!(finer & (1u << k))) floor = std::max(floor, face.uncutSideFloor[k]);
      if (!(addUp(floor, options.outputRounding) <= eps)) return false;
    }
    const detail::PieceSet& pieces = wholePieces(finer);
    for (std::size_t q = 0; q < pieces.count; ++q) {
      const double raw = finer == 0 ? face.uncut : detail::pieceNormFromChildren(face.childNorm, face.midpointOffset, pieces.piece[q], slack);
      wholeBound[input][q] = addUp(raw, options.outputRounding);
      if (!(wholeBound[input][q] <= eps)) return false;
    }
    wholeFiner[input] = finer;
    return true;
  };
  {
    UnitQueue work(buffers.work, buffers.queued, numInput);
    for (Index input = 0; input < numInput; ++input) {
      if (s.inputHasGeneral[input]) continue;  // (never whole; its neighbours see it cut)
      // (A level-1 face presents 0 exactly when it is one triangle: depth 0, or no chain.)
      const std::uint8_t* children = presentedLevel.data() + 4 * input;
      const std::array<Index, 6>& outside = s.inputOutside[input];
      const unsigned levels = children[0] | children[1] | children[2] | children[3] | presentedLevel[outside[0]] |
                              presentedLevel[outside[1]] | presentedLevel[outside[2]] | presentedLevel[outside[3]] |
                              presentedLevel[outside[4]] | presentedLevel[outside[5]];
      whole[input] = levels == 0 ? 1 : 0;
      if (levels == 0) work.push(input);
    }
    while (!work.empty()) {
      const Index input = work.pop();
      if (!whole[input] || settleWhole(input)) continue;
      whole[input] = 0;
      for (int k = 0; k < 3; ++k)
        if (const Index g = inputNeighbor(input, k); whole[g]) work.push(g);
    }
  }
  auto isWhole = [&](Index f) { return whole[f / 4] != 0; };

  // The output triangles' count per face (triangleOffset, summed in the numbering pass),
  // and per regular face that is not whole which sides are finer.
  auto triangleCount = [](int d, unsigned finer) {
    const std::size_t n = std::size_t{1} << d;
    return n * n + n * ((finer & 1u) + ((finer >> 1) & 1u) + (finer >> 2));  // (std::popcount is a call without -mpopcnt)
  };
  // The faces of a fan share their tiles, and fans of the same chain share their triangles:
  // one template per chain and case of the opposite side (FanTemplateCache, made once per
  // process), so a face only looks up its vertices and its tiles' bounds.
  // Per fan face (fanFaceIndex) with a chain, its template, for the counts and the triangles;
  // the faces of fans without one (they present level 0) share noChain and are not listed.
  std::vector<const FanTemplate*>& faceTemplate = buffers.faceTemplate;
  faceTemplate.resize(s.fanFaceTiles.size());
  const FanTemplate* noChain = nullptr;  // c = 0 (at coarse eps most fans): one triangle
  {
    std::map<FanTemplateCache::Key, const FanTemplate*> inUse;  // this call's chains (a handful): one lock each
    for (std::size_t i = 0; i < fans.size(); ++i) {
      const Fan& fan = fans[i];
      if (fan.c == 0) {
        if (!noChain) noChain = &FanTemplateCache::get(fan, false);
        continue;
      }
      const std::vector<Index>& opposite = s.fanOpposite[i];
      std::array<const FanTemplate*, 2> ofFan{};  // the fan's, per case
      for (std::size_t p = 0; p < fan.faces->size(); ++p) {
        // The neighbour across the face's opposite side finer than ring 1 (A_1's and B_1's
        // side 1 cut into pieces)?
        const bool finerOpposite = presented(opposite[p]) > fan.level(1);
        const FanTemplate*& slot = ofFan[finerOpposite ? 1 : 0];
        if (!slot) {
          const auto [it, added] = inUse.try_emplace(FanTemplateCache::keyOf(fan, finerOpposite), nullptr);
          if (added) it->second = &FanTemplateCache::get(fan, finerOpposite);
          slot = it->second;
        }
        faceTemplate[s.fanFaceIndex[(*fan.faces)[p]]] = slot;
      }
    }
  }
  auto templateOf = [&](Index f) -> const FanTemplate& { return presentedLevel[f] == 0 ? *noChain : *faceTemplate[s.fanFaceIndex[f]]; };
  // A fan face without a chain is its template's one triangle: per rotation r, the triangle
  // corners of its vertices (its canonical corner k is triangle corner r + k).
  std::array<std::array<std::size_t, 3>, 3> noChainCorner{};
  std::uint8_t noChainLevel = 0;
  if (noChain) {
    LOOPBOUND_CHECK(noChain->triangle.size() == 1);
    for (std::size_t r = 0; r < 3; ++r)
      for (std::size_t k = 0; k < 3; ++k) noChainCorner[r][k] = (r + noChain->point[noChain->triangle[0][k]].value) % 3;
    noChainLevel = noChain->level[0];
  }
  // Per level-1 face, bit k: its side k's neighbour presents a finer level.
  std::vector<std::uint8_t>& finerSides = buffers.finerSides;
  finerSides.resize(numFaces);  // (set below for every regular face that is not whole, the only ones read)
  std::vector<std::size_t>& triangleOffset = buffers.triangleOffset;
  triangleOffset.resize(numFaces + 1);  // (every entry set below)
  triangleOffset[0] = 0;

  std::size_t distanceFormTriangles = 0, distanceFormPieces = 0;  // (counted by the numbering pass)
  // The triangles of level-1 face f (presenting `level`, finer on sides `finer`, `count`
  // triangles) whose bounds are of the distance form (State::distanceFormBits: whole level-1
  // faces and their pieces, a regular face's cells and pieces at depth 1, a fan face's chain
  // of one level).
  auto countDistanceForms = [&](Index f, int level, unsigned finer, std::size_t count) {
    const unsigned bits = forms.distanceFormBits[f];
    if (bits == 0) return;
    auto add = [&](std::size_t triangles, bool pieces) {
      distanceFormTriangles += triangles;
      if (pieces) distanceFormPieces += triangles;
    };
    if (isFanFace(f)) {
      if (level == 0) {
        if (bits & 1u) add(1, false);
        return;
      }
      if ((bits >> 8) == 0 || fans[fanOfFace[f]].c != 1) return;
      const bool cut = (finer >> oppositeSide(f)) & 1u;  // A and B in two pieces each
      if (bits & (1u << 8)) add(1, false);
      for (unsigned kind = 1; kind <= 3; ++kind) {
        if (cut && kind < 3) {
          if (bits & (1u << (11 + kind))) add(2, true);
        } else if (bits & (1u << (8 + kind))) {
          add(1, false);
        }
      }
      return;
    }
    if (level == 0) {
      if (bits & (1u << finer)) add(count, finer != 0);
      return;
    }
    if (level != 1) return;
    // Child k's cell is cut when a finer side is one of its sides k and k - 1.
    std::size_t uncut = 1;
    for (unsigned k = 0; k < 3; ++k) uncut += (finer & ((1u << k) | (1u << ((k + 2) % 3)))) == 0 ? 1 : 0;
    if (bits & (1u << 8)) add(uncut, false);
    if (finer != 0 && (bits & (1u << (8 + finer)))) add(count - uncut, true);
  };
  // The pieces the triangles will read (a regular face at depth 0 or 1 beside a finer one) that the
  // fixed point did not ask for, where this eps's snapshot is new (a cached one has them).
  if (formsHeld.fresh)
    for (Index f = 0; f < numFaces; ++f) {
      if (!s.isRegular(f) || depth[f] > 1 || isWhole(f)) continue;
      unsigned finer = 0;
      for (int side = 0; side < 3; ++side) finer |= presentedLevel[top.neighbor(f, side).face] > depth[f] ? 1u << side : 0u;
      if (finer != 0) needPieces(f, depth[f], finer);
    }

  // 2. Vertex numbering, in one pass over the input faces in order, each vertex numbered
  // where it is first met (no pass over every level-1 vertex, edge or face: at coarse eps
  // most are never used): a face's level-1 vertices (its corners, and the midpoints of its
  // sides unless it is whole and uncut there), then per level-1 face its interior points
  // and the points of the edges it decides. An edge's points, and a face's interior points,
  // are consecutive.
  std::vector<Index>& cornerId = buffers.cornerId;
  cornerId.assign(numLevel1Vertices, kInvalidIndex);
  std::vector<Index>& cornerVertex = buffers.cornerVertex;  // the level-1 vertices used, as numbered
  cornerVertex.resize(numLevel1Vertices);  // (the first numUsed entries written below)
  std::size_t numUsed = 0, numVertices = 0;
  auto useVertex = [&](Index v) {
    if (cornerId[v] == kInvalidIndex) cornerId[v] = static_cast<Index>(numVertices++), cornerVertex[numUsed++] = v;
  };
  auto corner = [&](Index v) { return cornerId[v]; };
  const Index numEdges = top.numEdges();
  // Per level-1 edge (only those of faces that are not whole are set, and no other is read):
  // its depth (0 between two faces of a fan, which State::fanOfEdge marks), the face side
  // that computes its points, and where they start.
  std::vector<int>& edgeDepth = buffers.edgeDepth;
  edgeDepth.resize(numEdges);
  std::vector<FaceSide>& edgeOwner = buffers.edgeOwner;
  edgeOwner.resize(numEdges);
  std::vector<std::size_t>& edgeOffset = buffers.edgeOffset;
  edgeOffset.resize(numEdges);
  std::vector<std::size_t>& faceOffset = buffers.faceOffset;  // (of the faces that are not whole)
  faceOffset.resize(numFaces);
  // Faces that compute output points (positions below): fan faces with a chain, regular
  // faces with interior points, and the owners of edges with points; at coarse eps few.
  // Listed as found (each face computes its own points: the order changes no bit).
  std::vector<std::uint8_t>& busy = buffers.busy;
  busy.assign(numFaces, 0);
  std::vector<Index>& busyFaces = buffers.busyFaces;
  busyFaces.clear();
  auto markBusy = [&](Index f) {
    if (!busy[f]) busy[f] = 1, busyFaces.push_back(f);
  };
  // Whether face f computes the points of edge e, its side `side`.
  auto ownsEdge = [&](Index f, int side, Index e) { return edgeOwner[e] == FaceSide{f, static_cast<std::uint8_t>(side)}; };
  // Each edge once, from its face of the lower index (or from the other where that one is in
  // a whole input face, whose level-1 edges have no points: those between two whole faces
  // are never read, and at coarse eps most are): between two faces of a fan its chain's
  // graded points, computed by the lower face; else the points of the finer side, computed
  // by it (the lower index on a tie).
  for (Index input = 0; input < numInput; ++input) {
    const std::array<Index, 6> vertex = s.inputFaceVertices(input);
    const unsigned cut = whole[input] ? wholeFiner[input] : 7u;
    for (std::size_t code = 0; code < 6; ++code)
      if (code < 3 || (cut & (1u << (code - 3)))) useVertex(vertex[code]);
    if (whole[input]) {  // the input face's pieces, in its child 0's slot
      const std::size_t start = triangleOffset[4 * input], count = wholePieces(wholeFiner[input]).count;
      for (Index k = 1; k <= 4; ++k) triangleOffset[4 * input + k] = start + count;
      continue;
    }
    for (Index f = 4 * input; f < 4 * input + 4; ++f) {
      // (A fan face presents level 0 exactly when its fan has no chain: one triangle, no
      // points of its own; at coarse eps most, whose Fan is then not read.)
      const int level = presentedLevel[f];
      const bool fanFace = isFanFace(f), chain = fanFace && level > 0;
      const std::size_t interior = fanFace ? (chain ? fans[fanOfFace[f]].interiorCount : 0) : interiorPoints(depth[f]);
      faceOffset[f] = numVertices;
      numVertices += interior;
      if (fanFace ? chain : interior > 0) markBusy(f);
      unsigned finer = 0;  // (read for regular faces only)
      for (int side = 0; side < 3; ++side) {
        const FaceSide across = top.neighbor(f, side);
        // (A boundary side, of a general face: no neighbour, f owns it.)
        const bool boundary = across.face == kInvalidIndex;
        const int other = boundary ? 0 : presentedLevel[across.face];
        finer |= other > level ? 1u << side : 0u;
        const bool lower = f < across.face;
        if (!lower && !isWhole(across.face)) continue;  // the lower face's
        // Between two faces presenting level 0 an edge has no points, and no pass reads it
        // (a face reads the edges of its finer sides at depth 0, all three from depth 1 or
        // with a chain, and those have points): at coarse eps most edges.
        if ((level | other) == 0) continue;
        const FaceSide here{f, static_cast<std::uint8_t>(side)};
        const Index e = top.edge(f, side);
        edgeOffset[e] = numVertices;
        if (s.fanOfEdge[e] != kInvalidIndex) {
          edgeOwner[e] = lower ? here : across;
          edgeDepth[e] = 0;
          numVertices += chain ? fans[fanOfFace[f]].edgePoints.size() : 0;  // (the edge's fan is f's)
          continue;
        }
        // The finer side owns the edge, the lower face on a tie.
        const bool mine = lower ? level >= other : level > other;
        edgeOwner[e] = mine ? here : across;
        edgeDepth[e] = std::max(level, other);
        numVertices += (std::size_t{1} << edgeDepth[e]) - 1;
        if (edgeDepth[e] > 0) markBusy(mine ? f : across.face);
      }
      finerSides[f] = static_cast<std::uint8_t>(finer);
      triangleOffset[f + 1] = triangleOffset[f] + (!fanFace ? triangleCount(level, finer) : chain ? templateOf(f).triangle.size() : 1);
      if (useForms) countDistanceForms(f, level, finer, triangleOffset[f + 1] - triangleOffset[f]);
    }
  }

  // The snapshot of a new eps, complete for these passes, for the next calls.
  if (formsHeld.fresh) s.publishForms(passLimit, levelCap, formsHeld.fresh);

  // The triangle cap (TileOptions::maxTriangles), known here before anything of the output is
  // allocated or evaluated: over it, no output.
  if (const std::size_t budget = options.maxTriangles != 0 ? options.maxTriangles : defaultTriangleBudget();
      triangleOffset[numFaces] > budget) {
    result.mesh.positions.clear(), result.mesh.triangles.clear(), result.mesh.normals.clear(), result.mesh.normalIndices.clear();
    result.triangleLevel.clear(), result.triangleBound.clear(), result.triangleDomain.clear();
    result.met = false;
    result.shortfall = Shortfall::MaxTriangles;
    result.levelCapUsed = 1 + levelCap;
    result.reason = "the output would have " + std::to_string(triangleOffset[numFaces]) + " triangles, above the cap of " +
                    std::to_string(budget) + "; raise --max-triangles or eps, or lower --max-level";
    return;
  }

  // The general faces' bounds the triangles read (their depth, their finer sides), made
  // here where the fixed point did not (at the depth cap it stops before testing): the
  // triangle pass only reads.
  for (std::size_t g = 0; g < general.size(); ++g) {
    const Index f = general[g].face;
    if (finerSides[f] != 0) (void)generalPieces(g, depth[f], finerSides[f]);
    else (void)generalCell(g, depth[f]);
  }

  // What the output vertices of fan face f's points depend on, looked up once per face: its
  // canonical corners' ids, where its sides' and interior points start, and its opposite
  // side's edge, whose point t / kScale from the face's corner r + 1 is its point t 2^D / kScale.
  struct FanFaceVertices {
    std::array<Index, 3> corner;
    std::size_t sideZero, sideTwo, interior, opposite, oppositePoints;
    int oppositeDepth;
    bool ownsOpposite;
    [[nodiscard]] Index operator()(const FanPointRef& ref) const {
      switch (ref.kind) {
        case FanPointRef::Corner: return corner[ref.value];
        case FanPointRef::SideZero: return static_cast<Index>(sideZero + ref.value);
        case FanPointRef::SideTwo: return static_cast<Index>(sideTwo + ref.value);
        case FanPointRef::Opposite: {
          const std::size_t along = (std::size_t{ref.value} << oppositeDepth) >> kScaleLog;
          return static_cast<Index>(opposite + (ownsOpposite ? along - 1 : oppositePoints - along - 1));
        }
        case FanPointRef::Interior: break;
      }
      return static_cast<Index>(interior + ref.value);
    }
  };
  auto fanFaceVertices = [&](Index f) {
    const int r = s.patch[f].rotation;
    const Triangle& tri = top.triangle(f);
    const int side = (r + 1) % 3;
    const Index e = top.edge(f, side);
    return FanFaceVertices{{corner(tri[static_cast<std::size_t>(r)]), corner(tri[static_cast<std::size_t>((r + 1) % 3)]),
                            corner(tri[static_cast<std::size_t>((r + 2) % 3)])},
                           edgeOffset[top.edge(f, r)],
                           edgeOffset[top.edge(f, (r + 2) % 3)],
                           faceOffset[f],
                           edgeOffset[e],
                           std::size_t{1} << edgeDepth[e],
                           edgeDepth[e],
                           ownsEdge(f, side, e)};
  };
  // The regular weights of every depth, fetched once (TileWeights::get locks).
  std::array<const TileWeights*, kMaxTileDepth + 1> regularWeights{};
  for (int d = 0; d <= maxDepth; ++d) regularWeights[static_cast<std::size_t>(d)] = &TileWeights::get(kRegularValence, d);

  // Positions.
  result.mesh.positions.resize(numVertices);
  std::vector<Vec3d>& position = result.mesh.positions;
  // Unit limit normals (on request): cross products of the limit tangents, where each
  // position is computed, from the same net.
  const bool wantNormals = options.computeNormals;
  if (wantNormals) result.mesh.normals.resize(numVertices);
  std::vector<Vec3d>& normal = result.mesh.normals;
  std::array<const bounds::RegularTangentWeights*, kMaxTileDepth + 1> tangentWeights{};
  if (wantNormals)
    for (int d = 0; d <= maxDepth; ++d) tangentWeights[static_cast<std::size_t>(d)] = &bounds::RegularTangentWeights::get(d);
  // The level-1 vertices (the tiles' corners): the limit masks on their 1-rings (and the
  // tangent masks, counter-clockwise rings: outward normals).
  threads.forRange(std::size_t{0}, numUsed, std::size_t{256}, [&](const tbb::blocked_range<std::size_t>& range) {
    std::vector<Vec3d> net;  // (a feature vertex's face)
    for (std::size_t i = range.begin(); i != range.end(); ++i) {
      const Index v = cornerVertex[i];
      position[cornerId[v]] = s.level1Limit[v];
      if (!wantNormals) continue;
      if (const Index g = s.featureSourceFace[v]; g != kInvalidIndex) {  // (a feature face's corner rows)
        s.generalNetOf(g, net);
        normal[cornerId[v]] = detail::safeNormalize(s.generalAccess.cornerNormal(s.featureSourceCorner[v], general[g].code, general[g].rotation, net.data()));
        continue;
      }
      const std::span<const Index> ring = top.ring(v);
      const auto& tangent = s.tangentMask[ring.size()];
      Vec3d t0(0.0), t1(0.0);
      for (std::size_t k = 0; k < ring.size(); ++k) {
        t0 += tangent[0][k] * s.level1.positions[ring[k]];
        t1 += tangent[1][k] * s.level1.positions[ring[k]];
      }
      normal[cornerId[v]] = detail::safeNormalize(glm::cross(t0, t1));
    }
  });
  // The finest level of a fan face's points (its chain's rings, its opposite side's points):
  // all of them lie on its own grid of that depth.
  auto finestLevel = [&](Index f) {
    const Fan& fan = fans[fanOfFace[f]];
    const int side = oppositeSide(f);
    const Index opposite = top.edge(f, side);
    int finest = ownsEdge(f, side, opposite) ? edgeDepth[opposite] : 0;
    for (int j = 1; j <= fan.c; ++j) finest = std::max(finest, fan.level(j));
    return finest;
  };
  // Each busy fan face's finest level (busyFaces order), and the valence weights of the
  // depths that fan faces evaluate from their own nets, each fetched once (TileWeights::get
  // locks; a depth-5 table takes about 0.7 ms to build, once per process, so only those in
  // use).
  std::array<std::array<const TileWeights*, kShallowFanDepth + 1>, bounds::kMaxValence + 1> faceWeights{};
  std::vector<std::uint8_t>& busyFinest = buffers.busyFinest;
  busyFinest.resize(busyFaces.size());
  for (std::size_t busyIndex = 0; busyIndex < busyFaces.size(); ++busyIndex) {
    const Index f = busyFaces[busyIndex];
    if (!isFanFace(f)) continue;
    const int finest = finestLevel(f);
    busyFinest[busyIndex] = static_cast<std::uint8_t>(finest);
    if (finest <= kShallowFanDepth && !wantNormals) {
      const TileWeights*& weights = faceWeights[s.patch[f].valence][static_cast<std::size_t>(finest)];
      if (!weights) weights = &TileWeights::get(s.patch[f].valence, finest);
    }
  }
  threads.forRange(std::size_t{0}, busyFaces.size(), std::size_t{64}, [&](const tbb::blocked_range<std::size_t>& range) {
    std::vector<Vec3d> net, nets;
    std::array<std::vector<std::size_t>, 3> ringVertex;  // a fan ring's points per tile A, B, M
    std::array<std::vector<Vec3d*>, 3> ringOut;
    std::vector<std::size_t> pendingVertex;  // a direct fan face's opposite side's grid vertices
    std::vector<Vec3d> gridPosition, gridNormal;  // a general face's grid
    for (std::size_t busyIndex = range.begin(); busyIndex != range.end(); ++busyIndex) {
      const Index f = busyFaces[busyIndex];
      // The face's net, gathered when first needed (a face at depth 0 often computes nothing).
      bool gathered = false;
      auto faceNet = [&] {
        if (!gathered) s.netOf(f, net), gathered = true;
        return net.data();
      };
      const int n = s.patch[f].valence;
      if (const Index g = generalOfFace[f]; g != kInvalidIndex) {
        // A general face: its whole grid of depth d by subdivision (its owned edges are at
        // its depth: the finer side owns an edge), then its owned edges' points and its
        // interior points in the regular faces' order (triangle frame: rotation 0).
        const int d = depth[f];
        const std::size_t side = std::size_t{1} << d, count = (side + 1) * (side + 2) / 2;
        gridPosition.resize(count);
        if (wantNormals) gridNormal.resize(count);
        s.generalNetOf(g, net);
        detail::generalGridPoints(s.generalAccess, general[g].code, general[g].rotation, net.data(), d, gridPosition.data(),
                                  wantNormals ? gridNormal.data() : nullptr);
        auto copy = [&](const std::vector<std::size_t>& vertex, std::size_t out) {
          for (std::size_t q = 0; q < vertex.size(); ++q) {
            position[out + q] = gridPosition[vertex[q]];
            if (wantNormals) normal[out + q] = gridNormal[vertex[q]];
          }
        };
        const RegularFacePoints& points = regularFacePoints(d);
        for (int k = 0; k < 3; ++k) {
          const Index e = top.edge(f, k);
          if (!ownsEdge(f, k, e) || edgeDepth[e] == 0) continue;
          LOOPBOUND_CHECK(edgeDepth[e] == d);
          copy(points.side[0][static_cast<std::size_t>(k)], edgeOffset[e]);
        }
        copy(points.interior[0], faceOffset[f]);
        continue;
      }
      if (!isFanFace(f)) {
        // Its owned edges' points and its interior points, each run from its table
        // (regularFacePoints) into consecutive outputs.
        const auto r = static_cast<std::size_t>(s.patch[f].rotation);
        for (int side = 0; side < 3; ++side) {
          const Index e = top.edge(f, side);
          if (!ownsEdge(f, side, e)) continue;
          const int de = edgeDepth[e];
          if (de == 0) continue;
          const std::vector<std::size_t>& vertex = regularFacePoints(de).side[r][static_cast<std::size_t>(side)];
          regularWeights[static_cast<std::size_t>(de)]->evaluateVertices(faceNet(), vertex, &position[edgeOffset[e]]);
          if (wantNormals)
            for (std::size_t q = 0; q < vertex.size(); ++q)
              normal[edgeOffset[e] + q] = detail::safeNormalize(tangentWeights[static_cast<std::size_t>(de)]->normal(faceNet(), vertex[q]));
        }
        const int d = depth[f];
        if (interiorPoints(d) == 0) continue;
        // (Evaluating the whole grid computed the 3 2^d boundary points again: 12 of 15 at
        // depth 2.)
        const std::vector<std::size_t>& vertex = regularFacePoints(d).interior[r];
        regularWeights[static_cast<std::size_t>(d)]->evaluateVertices(faceNet(), vertex, &position[faceOffset[f]]);
        if (wantNormals)
          for (std::size_t q = 0; q < vertex.size(); ++q)
            normal[faceOffset[f] + q] = detail::safeNormalize(tangentWeights[static_cast<std::size_t>(d)]->normal(faceNet(), vertex[q]));
        continue;
      }
      // A fan face: when all its points are on its own grid of depth D <= kShallowFanDepth
      // (most fans), from its own net with the valence's weights of depth D, without the
      // chain's nets (a few childNets per face); else every point from the regular tile (A,
      // B or M) it lies in.
      const Fan& fan = fans[fanOfFace[f]];
      const int r = s.patch[f].rotation;
      const int finest = busyFinest[busyIndex];
      // (Normals need the chain: tangent weights are the regular tiles'.)
      const TileWeights* direct = finest <= kShallowFanDepth && !wantNormals ? faceWeights[static_cast<std::size_t>(n)][static_cast<std::size_t>(finest)] : nullptr;
      if (direct) {
        // The chain's lists of grid vertices (FanTemplate::direct) and the opposite side's
        // uniform points, each run evaluated into consecutive outputs.
        const FanTemplate::DirectPoints& points = templateOf(f).direct[static_cast<std::size_t>(finest)];
        for (int side = 0; side < 3; ++side) {
          const Index e = top.edge(f, side);
          if (!ownsEdge(f, side, e)) continue;
          if (s.fanOfEdge[e] != kInvalidIndex) {
            direct->evaluateVertices(faceNet(), side == r ? points.sideZero : points.sideTwo, &position[edgeOffset[e]]);
            continue;
          }
          // The opposite side (a + b = S), uniform at depth de <= finest: point t is grid
          // vertex (2^de - t, t) 2^(finest - de).
          const int de = edgeDepth[e], toFinest = finest - de;
          const std::size_t ne = std::size_t{1} << de;
          pendingVertex.clear();
          for (std::size_t t = 1; t < ne; ++t)
            pendingVertex.push_back(bounds::tileVertex(finest, static_cast<int>((ne - t) << toFinest), static_cast<int>(t << toFinest)));
          direct->evaluateVertices(faceNet(), pendingVertex, &position[edgeOffset[e]]);
        }
        direct->evaluateVertices(faceNet(), points.interior, position.data() + faceOffset[f]);
        continue;
      }
      std::size_t stride = 0;
      s.chainNets(f, fan.c, nets, stride);
      // Point p (face coordinates) of tile t's grid of depth d (tileLocal).
      auto evaluateAt = [&](const FanTile& t, const Point& p, int d) {
        const auto local = tileLocal(t, p, d);
        return regularWeights[static_cast<std::size_t>(d)]->evaluateVertex(State::ringNet(nets, stride, t.ring, t.kind), bounds::tileVertex(d, static_cast<int>(local[0]), static_cast<int>(local[1])));
      };
      auto normalIn = [&](const FanTile& t, const Point& p, int d) {
        const auto local = tileLocal(t, p, d);
        return detail::safeNormalize(tangentWeights[static_cast<std::size_t>(d)]->normal(State::ringNet(nets, stride, t.ring, t.kind),
                                                                        bounds::tileVertex(d, static_cast<int>(local[0]), static_cast<int>(local[1]))));
      };
      for (int side = 0; side < 3; ++side) {
        const Index e = top.edge(f, side);
        if (!ownsEdge(f, side, e)) continue;
        if (s.fanOfEdge[e] != kInvalidIndex) {  // canonical side 0 (b = 0) or 2 (a = 0), from the vertex
          const bool sideZero = side == r;
          for (std::size_t q = 0; q < fan.edgePoints.size(); ++q) {
            const std::int64_t t = fan.edgePoints[q];
            const int ring = kScaleLog - floorLog2(t);  // t in [S / 2^ring, S / 2^(ring - 1)), ring <= c
            const FanTile tile = fanTile(ring, sideZero ? 1 : 2);
            position[edgeOffset[e] + q] = evaluateAt(tile, sideZero ? Point{t, 0} : Point{0, t}, tileDepth(fan, tile));
            if (wantNormals) normal[edgeOffset[e] + q] = normalIn(tile, sideZero ? Point{t, 0} : Point{0, t}, tileDepth(fan, tile));
          }
          continue;
        }
        // The opposite side, uniform at depth de: A_1's half, then B_1's.
        const int de = edgeDepth[e];
        const std::int64_t ne = std::int64_t{1} << de;
        for (std::int64_t t = 1; t < ne; ++t) {
          const Point p{kScale - t * (kScale >> de), t * (kScale >> de)};
          const FanTile tile = fanTile(1, p[1] <= kScale / 2 ? 1 : 2);
          position[edgeOffset[e] + static_cast<std::size_t>(t) - 1] = evaluateAt(tile, p, de - 1);
          if (wantNormals) normal[edgeOffset[e] + static_cast<std::size_t>(t) - 1] = normalIn(tile, p, de - 1);
        }
      }
      // Interior points, ring by ring (Fan::numberPoints' order), collected per tile (A, B,
      // M) and evaluated after the ring from that tile's net (evaluateVertices; the tiles'
      // whole grids would recompute their boundary points).
      Vec3d* interior = position.data() + faceOffset[f];
      for (int j = 1; j <= fan.c; ++j) {
        const int e = fan.e[static_cast<std::size_t>(j)];
        const std::size_t half = std::size_t{1} << e;  // H / 2
        // The tile (0 = A, 1 = B, 2 = M) and grid vertex of lattice point (i, k).
        auto locate = [&](std::size_t i, std::size_t k) -> std::pair<std::size_t, std::size_t> {
          if (i >= half) return {0, bounds::tileVertex(e, static_cast<int>(i - half), static_cast<int>(k))};
          if (k >= half) return {1, bounds::tileVertex(e, static_cast<int>(i), static_cast<int>(k - half))};
          return {2, bounds::tileVertex(e, static_cast<int>(half - i), static_cast<int>(half - k))};
        };
        for (int kind = 0; kind < 3; ++kind) ringVertex[kind].clear(), ringOut[kind].clear();
        forEachRingPoint(fan, j, [&](std::size_t q, std::size_t i, std::size_t k) {
          const auto [kind, vertex] = locate(i, k);
          ringVertex[kind].push_back(vertex), ringOut[kind].push_back(&interior[q]);
          if (wantNormals)
            normal[faceOffset[f] + q] = detail::safeNormalize(tangentWeights[static_cast<std::size_t>(e)]->normal(State::ringNet(nets, stride, j, static_cast<int>(kind) + 1), vertex));
        });
        for (int kind = 0; kind < 3; ++kind)
          if (!ringVertex[kind].empty())
            regularWeights[static_cast<std::size_t>(e)]->evaluateVertices(State::ringNet(nets, stride, j, kind + 1), ringVertex[kind], ringOut[kind]);
      }
    }
  });

  // 3. Triangles: every tile's cells (forEachGridTriangle), per regular face from its depth
  // and finer sides' template (gridTemplate), per fan face from its chain's.
  const std::size_t numTriangles = triangleOffset[numFaces];
  result.mesh.triangles.resize(numTriangles);
  result.triangleBound.resize(numTriangles);
  result.triangleLevel.resize(numTriangles);
  if (options.computeDomains) result.triangleDomain.resize(numTriangles);
  threads.forRange(Index{0}, numInput, Index{16}, [&](const tbb::blocked_range<Index>& range) {
    std::vector<Index> ids;
    std::vector<std::array<double, 2>> faceUv;
    std::array<double, 2 * (3 * kMaxChainLevel + 1)> slotBound{};  // a fan face's: per tile its cell and piece bounds
    for (Index input = range.begin(); input != range.end(); ++input) {
      if (whole[input]) {
        std::size_t out = triangleOffset[4 * input];
        const std::array<Index, 6> vertex = s.inputFaceVertices(input);
        const detail::PieceSet& pieces = wholePieces(wholeFiner[input]);
        for (std::size_t q = 0; q < pieces.count; ++q, ++out) {
          const detail::Piece& piece = pieces.piece[q];
          result.mesh.triangles[out] = {corner(vertex[static_cast<std::size_t>(piece[0])]), corner(vertex[static_cast<std::size_t>(piece[1])]),
                                        corner(vertex[static_cast<std::size_t>(piece[2])])};
          result.triangleBound[out] = wholeBound[input][q];
          result.triangleLevel[out] = 0;
          if (options.computeDomains) {
            TriangleDomain& domain = result.triangleDomain[out];
            domain.face = input;
            for (std::size_t c = 0; c < 3; ++c) domain.uv[c] = detail::pieceParam(piece[c]);
          }
        }
        continue;
      }
      for (Index f = 4 * input; f < 4 * input + 4; ++f) {
        std::size_t out = triangleOffset[f];
        const auto& child = kChildCorner[f % 4];
        // Writes one triangle: its vertices, bound, level and (from triangle-frame parameters
        // uv in [0, 1]^2 of face f) its domain in the input face.
        auto write = [&](const std::array<Index, 3>& vertex, const std::array<std::array<double, 2>, 3>& uv, double bound, int level) {
          result.mesh.triangles[out] = {vertex[0], vertex[1], vertex[2]};
          result.triangleBound[out] = bound;
          result.triangleLevel[out] = static_cast<std::uint8_t>(level);
          if (options.computeDomains) {
            TriangleDomain& domain = result.triangleDomain[out];
            domain.face = f / 4;
            for (int c = 0; c < 3; ++c) {
              const double a = uv[static_cast<std::size_t>(c)][0], b = uv[static_cast<std::size_t>(c)][1];
              domain.uv[static_cast<std::size_t>(c)] = {child[0][0] + a * (child[1][0] - child[0][0]) + b * (child[2][0] - child[0][0]),
                                                        child[0][1] + a * (child[1][1] - child[0][1]) + b * (child[2][1] - child[0][1])};
            }
          }
          ++out;
        };
        // A regular face's triangles of depth d from its template (no domains): corners by
        // code from vertexOf, each a cell's bound or a piece's.
        auto writeCells = [&](const GridTemplate& grid, const Index* vertexOf, double cell, double piece, int d) {
          Triangle* tri = result.mesh.triangles.data() + out;
          double* bound = result.triangleBound.data() + out;
          for (std::size_t t = 0; t < grid.triangle.size(); ++t) {
            const auto& code = grid.triangle[t];
            tri[t] = {vertexOf[code[0]], vertexOf[code[1]], vertexOf[code[2]]};
            bound[t] = grid.piece[t] ? piece : cell;
          }
          std::fill_n(result.triangleLevel.data() + out, grid.triangle.size(), static_cast<std::uint8_t>(1 + d));
          out += grid.triangle.size();
        };
        if (!isFanFace(f)) {
          const int d = depth[f];
          const std::size_t m = std::size_t{2} << d, n = std::size_t{1} << d;
          const unsigned finer = finerSides[f];
          const bool anyFiner = finer != 0;
          const Index g = generalOfFace[f];
          const State::GeneralDepth* at = g != kInvalidIndex ? &generalTable()->face[g][static_cast<std::size_t>(d)] : nullptr;
          const double cell = at ? certified(at->cell) : cellBound(f, d);
          const double piece = !anyFiner ? 0.0 : at ? certified(at->piece[finer]) : pieceBound(f, d, finer);
          if (d == 0 && !anyFiner && !options.computeDomains) {  // the level-1 face itself
            const Triangle& tri = top.triangle(f);
            result.mesh.triangles[out] = {corner(tri[0]), corner(tri[1]), corner(tri[2])};
            result.triangleBound[out] = cell;
            result.triangleLevel[out] = 1;
            continue;
          }
          if (d == 0 && !options.computeDomains) {
            // One cell with pieces (common at coarse eps): its corners and the midpoints of its
            // finer sides (codes 0 .. 2 and 3 + side of gridTemplate(0, ...); the midpoint of an
            // edge of depth D >= 1 is its point 2^(D - 1) from either end).
            const Triangle& tri = top.triangle(f);
            std::array<Index, 6> ids0{corner(tri[0]), corner(tri[1]), corner(tri[2]), kInvalidIndex, kInvalidIndex, kInvalidIndex};
            for (std::size_t side = 0; side < 3; ++side) {
              if (!(finer & (1u << side))) continue;
              const Index e = top.edge(f, static_cast<int>(side));
              ids0[3 + side] = static_cast<Index>(edgeOffset[e] + (std::size_t{1} << (edgeDepth[e] - 1)) - 1);
            }
            writeCells(gridTemplate(0, finer), ids0.data(), cell, piece, 0);
            continue;
          }
          const std::vector<std::array<std::size_t, 2>>& points = anyFiner || options.computeDomains ? codePoints(d) : kNoCodePoints;
          // Vertex ids by code: the grid (interior points by index arithmetic), then the
          // midpoints on the finer sides.
          const std::size_t gridVertices = (n + 1) * (n + 2) / 2;
          ids.assign(gridVertices + (anyFiner ? 3 * n : 0), kInvalidIndex);
          auto gridId = [&](std::size_t i, std::size_t j) -> Index& { return ids[bounds::tileVertex(d, static_cast<int>(i), static_cast<int>(j))]; };
          const Triangle& corners = top.triangle(f);
          gridId(0, 0) = corner(corners[0]), gridId(n, 0) = corner(corners[1]), gridId(0, n) = corner(corners[2]);
          // Side k's points run along its edge (the edge looked up once): point t from
          // triangle corner k is the edge's point t 2^(D - d), D the edge's depth. On a finer
          // side also the midpoints of the cells' sides (codePoints: entry i at t = 2i + 1
          // halves of a cell from corner k on sides 0 and 1, from the far corner on side 2),
          // on the edge's grid, which is finer than the face's.
          for (int side = 0; side < 3; ++side) {
            if (n == 1 && !(finer & (1u << side))) continue;  // (depth 0: no points on this side)
            const Index e = top.edge(f, side);
            const std::size_t ne = std::size_t{1} << edgeDepth[e], step = ne >> d;
            const bool owner = ownsEdge(f, side, e);
            auto edgePoint = [&](std::size_t along) { return static_cast<Index>(edgeOffset[e] + (owner ? along - 1 : ne - along - 1)); };
            for (std::size_t t = 1; t < n; ++t) {
              const Index id = edgePoint(t * step);
              if (side == 0) gridId(t, 0) = id;
              else if (side == 1) gridId(n - t, t) = id;
              else gridId(0, n - t) = id;
            }
            if (!(finer & (1u << side))) continue;
            const int toEdge = edgeDepth[e] - (d + 1);
            Index* mid = ids.data() + gridVertices + n * static_cast<std::size_t>(side);
            for (std::size_t i = 0; i < n; ++i) mid[i] = edgePoint((side == 2 ? 2 * (n - i) - 1 : 2 * i + 1) << toEdge);
          }
          for (std::size_t j = 1; j + 1 < n; ++j) {
            const std::size_t row = bounds::tileVertex(d, 0, static_cast<int>(j));
            const std::size_t first = faceOffset[f] + interiorIndex(n, 1, j);  // consecutive along the row
            for (std::size_t i = 1; i + j < n; ++i) ids[row + i] = static_cast<Index>(first + i - 1);
          }
          const GridTemplate& grid = gridTemplate(d, finer);  // (without finer sides: whole cells only)
          if (!options.computeDomains) {
            writeCells(grid, ids.data(), cell, piece, d);
            continue;
          }
          for (std::size_t t = 0; t < grid.triangle.size(); ++t) {
            const auto& code = grid.triangle[t];
            std::array<std::array<double, 2>, 3> uv{};
            for (std::size_t c = 0; c < 3; ++c) uv[c] = {double(points[code[c]][0]) / double(m), double(points[code[c]][1]) / double(m)};
            write({ids[code[0]], ids[code[1]], ids[code[2]]}, uv, grid.piece[t] ? piece : cell, 1 + d);
          }
          continue;
        }
        // A fan face: its template's vertices and its tiles' bounds.
        const int r = s.patch[f].rotation;
        if (presentedLevel[f] == 0 && !options.computeDomains) {
          // The common case at coarse eps: no chain, the face is its corner tile T_0, one
          // triangle of corners (its template's, in the template's order), bounded by its
          // corner[0] (State::wholePatchBound; an extension's is the same).
          const Triangle& tri = top.triangle(f);
          const std::array<std::size_t, 3>& order = noChainCorner[static_cast<std::size_t>(r)];
          result.mesh.triangles[out] = {corner(tri[order[0]]), corner(tri[order[1]]), corner(tri[order[2]])};
          result.triangleBound[out] = certified(whole0[f]);
          result.triangleLevel[out] = noChainLevel;
          continue;
        }
        const Fan& fan = fans[fanOfFace[f]];
        const FanTemplate& tp = templateOf(f);
        const Index fanFace = s.fanFaceIndex[f];
        const State::ExtendedFanFaceTiles* extended = extendedTiles[fanFace];
        const State::FanFaceTiles& built = s.fanFaceTiles[fanFace];
        for (std::size_t index = 0; index < 3 * static_cast<std::size_t>(fan.c); ++index) {
          const auto ring = static_cast<std::size_t>(index / 3 + 1);
          const bounds::RegularTileBound& b = extended ? extended->tile[index] : built.tile[index];
          slotBound[2 * index] = scaled(b.cell, fan.e[ring]);
          slotBound[2 * index + 1] = scaled(b.piece, fan.e[ring]);
        }
        slotBound[2 * 3 * static_cast<std::size_t>(fan.c)] =
            certified(fan.c == 0 ? whole0[f] : extended ? extended->corner[static_cast<std::size_t>(fan.c)] : built.corner[static_cast<std::size_t>(fan.c)]);
        if (fan.c == 1 && useForms) {  // the face's four children bounded whole (State::OneLevelChain)
          const State::OneLevelChain& one = forms.oneLevelChain[fanFace];
          for (std::size_t kind = 0; kind < 3; ++kind) slotBound[2 * kind] = certified(one.tile[kind]), slotBound[2 * kind + 1] = certified(one.piece[kind]);
          slotBound[6] = certified(one.corner);
        }
        ids.resize(tp.point.size());
        const FanFaceVertices vertexOf = fanFaceVertices(f);
        for (std::size_t q = 0; q < tp.point.size(); ++q) ids[q] = vertexOf(tp.point[q]);
        if (options.computeDomains) {
          faceUv.resize(tp.point.size());
          for (std::size_t q = 0; q < tp.point.size(); ++q) {
            const Point& p = tp.coordinate[q];
            std::array<double, 3> lambda{};  // triangle-frame barycentric from canonical (v0 = corner r)
            lambda[static_cast<std::size_t>(r)] = double(kScale - p[0] - p[1]) / double(kScale);
            lambda[static_cast<std::size_t>((r + 1) % 3)] = double(p[0]) / double(kScale);
            lambda[static_cast<std::size_t>((r + 2) % 3)] = double(p[1]) / double(kScale);
            faceUv[q] = {lambda[1], lambda[2]};
          }
          for (std::size_t t = 0; t < tp.triangle.size(); ++t) {
            const auto& c = tp.triangle[t];
            write({ids[c[0]], ids[c[1]], ids[c[2]]}, {faceUv[c[0]], faceUv[c[1]], faceUv[c[2]]}, slotBound[tp.slot[t]], tp.level[t]);
          }
          continue;
        }
        Triangle* tri = result.mesh.triangles.data() + out;
        double* bound = result.triangleBound.data() + out;
        for (std::size_t t = 0; t < tp.triangle.size(); ++t) {
          const auto& c = tp.triangle[t];
          tri[t] = {ids[c[0]], ids[c[1]], ids[c[2]]};
          bound[t] = slotBound[tp.slot[t]];
        }
        std::copy(tp.level.begin(), tp.level.end(), result.triangleLevel.begin() + static_cast<std::ptrdiff_t>(out));
      }
    }
  });

  // 4. Split normals (on request): where the surface has several normals at a vertex (an
  // infinitely sharp crease, a corner; only general faces touch those, and only on their
  // sides), each triangle corner takes its own side's, from a cell of its general face that
  // has the corner (detail::generalSideNormals). The faces' triangles are their templates'
  // (gridTemplate, codePoints) in order.
  if (wantNormals && s.features.anySeveralNormals()) {
    const Vec3d unset(std::numeric_limits<double>::quiet_NaN());
    std::vector<std::array<Vec3d, 3>> cornerNormals(numTriangles, {unset, unset, unset});
    threads.forRange(std::size_t{0}, general.size(), std::size_t{16}, [&](const tbb::blocked_range<std::size_t>& range) {
      std::vector<Vec3d> net, sideNormal;
      for (std::size_t g = range.begin(); g != range.end(); ++g) {
        const Index f = general[g].face;
        const int d = depth[f];
        // The side points of the face's grid, of depth d + 1 where a finer side's cells are
        // cut at their midpoints (pieces), one normal each.
        const int sideDepth = finerSides[f] != 0 ? d + 1 : d, shift = d + 1 - sideDepth;
        sideNormal.resize(3 * (std::size_t{1} << sideDepth));
        s.generalNetOf(g, net);
        detail::generalSideNormals(s.generalAccess, general[g].code, general[g].rotation, net.data(), sideDepth, sideNormal.data());
        const std::size_t n = std::size_t{2} << d;  // codePoints' scale
        const GridTemplate& grid = gridTemplate(d, finerSides[f]);
        const std::vector<std::array<std::size_t, 2>>& points = codePoints(d);
        for (std::size_t tri = 0; tri < grid.triangle.size(); ++tri)
          for (std::size_t c = 0; c < 3; ++c) {
            const auto& q = points[grid.triangle[tri][c]];
            if (q[1] != 0 && q[0] != 0 && q[0] + q[1] != n) continue;  // inside the face: one normal
            cornerNormals[triangleOffset[f] + tri][c] =
                sideNormal[detail::sidePointIndex(sideDepth, static_cast<int>(q[0] >> shift), static_cast<int>(q[1] >> shift))];
          }
      }
    });
    setCornerNormals(result.mesh, cornerNormals);
  } else {
    result.mesh.normalIndices.clear();
  }


  // The general faces' bounds this call made, for the next calls at this limit (and, at the
  // rest pose, for the frames that carry them).
  if (generalMade) {
    auto same = [&](const State::GeneralLimit& covered) { return covered.passLimit == passLimit; };
    {
      const std::lock_guard<std::mutex> lock(s.formsCache.mutex);
      if (s.formsCache.atRestPose) State::keepRecent(s.formsCache.rest->generalCovered, State::GeneralLimit{passLimit, generalMade}, same);
    }
    const std::lock_guard<std::mutex> lock(s.generalCache.mutex);
    State::keepRecent(s.generalCache.covered, State::GeneralLimit{passLimit, std::move(generalMade)}, same);
  }

  // The chain levels this call bounded, for the next calls (unless one bounded more first).
  if (std::any_of(boundedNow.begin(), boundedNow.end(), [](const auto& extension) { return extension != nullptr; })) {
    const std::lock_guard<std::mutex> lock(s.chainCache.mutex);
    for (std::size_t i = 0; i < fans.size(); ++i)
      if (boundedNow[i] && (!s.chainCache.fan[i] || s.chainCache.fan[i]->known < boundedNow[i]->known))
        s.chainCache.fan[i] = std::move(boundedNow[i]);
  }

  // Result and counters.
  const auto wholeFaces = static_cast<std::size_t>(std::count(whole.begin(), whole.end(), std::uint8_t{1}));
  result.leaves = numFaces - 4 * wholeFaces + wholeFaces;  // tiles and whole input faces
  result.nodes = result.leaves;
  result.wholeTriangles = wholeFaces;
  result.distanceFormTriangles = distanceFormTriangles;
  result.distanceFormPieces = distanceFormPieces;
  result.met = true;
  {
    // Branch-free loops over the output; `met` also catches a NaN bound, which std::max
    // would pass over. Four running maxima (the same largest, in any order: a NaN is passed
    // over by each), so that each step does not wait for the previous one.
    const double* bound = result.triangleBound.data();
    std::array<double, 4> largest{result.maxBound, result.maxBound, result.maxBound, result.maxBound};
    std::array<bool, 4> allMet{true, true, true, true};
    std::size_t first = 0;
    for (; first + 4 <= numTriangles; first += 4)
      for (std::size_t k = 0; k < 4; ++k) {
        largest[k] = std::max(largest[k], bound[first + k]);
        allMet[k] &= bound[first + k] <= eps;
      }
    for (; first < numTriangles; ++first) {
      largest[0] = std::max(largest[0], bound[first]);
      allMet[0] &= bound[first] <= eps;
    }
    const double largestBound = std::max({largest[0], largest[1], largest[2], largest[3]});
    const bool everyMet = allMet[0] && allMet[1] && allMet[2] && allMet[3];
    std::uint8_t deepest = 0;
    for (std::size_t t = 0; t < numTriangles; ++t) deepest = std::max(deepest, result.triangleLevel[t]);
    result.maxBound = largestBound;
    result.met = everyMet;
    result.maxLevel = std::max(result.maxLevel, static_cast<int>(deepest));
  }
  result.levelCapUsed = 1 + levelCap;
  if (!result.met) {
    result.shortfall = Shortfall::MaxLevel;
    result.reason = "some tile still exceeds eps at level " + std::to_string(1 + levelCap) + " (largest bound " +
                    formatForMessage(result.maxBound) + "); raise --max-level (at most " +
                    std::to_string(1 + kMaxChainLevel) + " with --tiles) or eps, or refine without --tiles";
  }
}


}  // namespace loopbound::refine
