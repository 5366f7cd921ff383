// Regular tiles (bounds/regular_tile.h, docs/design/regular-tiles.md): the second-difference
// triples against the box spline's supports, the certified maximum of the interpolation
// factor and its interpolation over directions, the grid weights and the a-priori cell and
// piece bounds against OpenSubdiv Bfr limit points, over the regular faces of the closed
// meshes of data/ and jittered copies of them.
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cstdint>
#include <cstdio>
#include <map>
#include <random>
#include <set>

#include "bounds_test_util.h"
#include "loopbound/bounds/patch.h"
#include "loopbound/bounds/regular_tile.h"
#include "loopbound/bounds/tables.h"
#include "loopbound/core/certified.h"
#include "loopbound/mesh/topology.h"
#include "refine/composite_bounds.h"

namespace loopbound::bounds {
namespace {

using Lattice = std::array<int, 2>;
constexpr std::array<Lattice, 3> kDirection{{{1, 0}, {0, 1}, {-1, 1}}};

/// Lattice coordinates (a, b) of the regular net, from the table's domain points.
std::array<Lattice, 12> netLattice() {
  const ValenceTable& table = *findValenceTable(Parametrization::Exact, kRegularValence);
  std::array<Lattice, 12> ab{};
  for (int i = 0; i < 12; ++i) {
    const double b = table.domainV[i] / (std::sqrt(3.0) / 2.0), a = table.domainU[i] - 0.5 * b;
    ab[static_cast<std::size_t>(i)] = {static_cast<int>(std::lround(a)), static_cast<int>(std::lround(b))};
    EXPECT_NEAR(a, std::lround(a), 1e-12);
    EXPECT_NEAR(b, std::lround(b), 1e-12);
  }
  return ab;
}

/// The complete triples (p - e, p, p + e) of `points` along direction d, by index.
std::set<std::array<int, 3>> completeTriples(const std::vector<Lattice>& points, int d) {
  auto find = [&](Lattice p) {
    const auto it = std::find(points.begin(), points.end(), p);
    return it == points.end() ? -1 : static_cast<int>(it - points.begin());
  };
  std::set<std::array<int, 3>> out;
  const Lattice e = kDirection[static_cast<std::size_t>(d)];
  for (const Lattice& p : points) {
    const int before = find({p[0] - e[0], p[1] - e[1]}), middle = find(p), after = find({p[0] + e[0], p[1] + e[1]});
    if (before >= 0 && after >= 0) out.insert({std::min(before, after), middle, std::max(before, after)});
  }
  return out;
}

/// Translates of the support of a box spline (Minkowski sum of [0, xi] over `directions`)
/// whose interior meets the interior of the unit triangle (0,0), (1,0), (0,1): their offsets.
/// Interiors of convex lattice polygons meet iff they share a point of the 1/24 grid (their
/// intersection, if open and non-empty, contains a triangle with vertices of denominator <= 3).
std::vector<Lattice> overlappingTranslates(const std::vector<Lattice>& directions) {
  std::vector<Lattice> corners{{0, 0}};
  for (const Lattice& d : directions) {
    const std::size_t count = corners.size();
    for (std::size_t i = 0; i < count; ++i) corners.push_back({corners[i][0] + d[0], corners[i][1] + d[1]});
  }
  // Point-in-zonotope test by its half-planes: for each direction pair, the generator sums.
  auto inside = [&](double x, double y) {
    for (const Lattice& n0 : directions) {
      const double nx = -n0[1], ny = n0[0];  // normal of the edges parallel to n0
      double lo = kInfinity, hi = -kInfinity;
      for (const Lattice& c : corners) {
        lo = std::min(lo, nx * c[0] + ny * c[1]);
        hi = std::max(hi, nx * c[0] + ny * c[1]);
      }
      const double v = nx * x + ny * y;
      if (v <= lo || v >= hi) return false;
    }
    return true;
  };
  constexpr int kGrid = 24;
  std::vector<Lattice> out;
  for (int a = -6; a <= 6; ++a)
    for (int b = -6; b <= 6; ++b) {
      bool meets = false;
      for (int i = 1; i < kGrid && !meets; ++i)
        for (int j = 1; i + j < kGrid && !meets; ++j)
          meets = inside(double(i) / kGrid - a, double(j) / kGrid - b);
      if (meets) out.push_back({a, b});
    }
  return out;
}

TEST(RegularTiles, SecondDifferencesAreTheContributingTriples) {
  // D_e^2 x = sum_alpha (c_alpha - 2 c_{alpha-e} + c_{alpha-2e}) M'(. - alpha): the alpha whose
  // reduced box spline M' (directions without e, e) meets the patch must have all three points
  // in the net, and their triples must be exactly the net's complete triples along e.
  const std::array<Lattice, 12> net = netLattice();
  std::vector<Lattice> all;
  for (int d = 0; d < 3; ++d) all.insert(all.end(), 2, kDirection[static_cast<std::size_t>(d)]);
  const std::vector<Lattice> full = overlappingTranslates(all);
  ASSERT_EQ(full.size(), 12u);
  std::vector<Lattice> netPoints(net.begin(), net.end());
  // The box spline's coefficients that act on the patch are a translate of the net: find it.
  bool matched = false;
  Lattice offset{};
  for (const Lattice& p : full)
    for (const Lattice& q : net) {
      const Lattice t{q[0] - p[0], q[1] - p[1]};
      bool all12 = true;
      for (const Lattice& r : full) all12 = all12 && std::find(net.begin(), net.end(), Lattice{r[0] + t[0], r[1] + t[1]}) != net.end();
      if (all12) matched = true, offset = t;
    }
  ASSERT_TRUE(matched) << "the box spline's active coefficients are not a translate of the net";
  for (int d = 0; d < 3; ++d) {
    std::vector<Lattice> reduced;
    for (int e = 0; e < 3; ++e)
      if (e != d) reduced.insert(reduced.end(), 2, kDirection[static_cast<std::size_t>(e)]);
    const Lattice xi = kDirection[static_cast<std::size_t>(d)];
    std::set<std::array<int, 3>> contributing;
    for (const Lattice& alpha : overlappingTranslates(reduced)) {
      std::array<int, 3> triple{};
      for (int s = 0; s < 3; ++s) {
        const Lattice p{alpha[0] - s * xi[0] + offset[0], alpha[1] - s * xi[1] + offset[1]};
        const auto it = std::find(netPoints.begin(), netPoints.end(), p);
        ASSERT_NE(it, netPoints.end()) << "direction " << d << ": a contributing triple leaves the net";
        triple[static_cast<std::size_t>(s)] = static_cast<int>(it - netPoints.begin());
      }
      contributing.insert({std::min(triple[0], triple[2]), triple[1], std::max(triple[0], triple[2])});
    }
    EXPECT_EQ(contributing.size(), 4u) << "direction " << d;
    EXPECT_EQ(contributing, completeTriples(netPoints, d)) << "direction " << d;
  }

  // secondDifferenceBounds takes exactly those triples: random nets, against long double.
  std::mt19937_64 random(7);
  std::uniform_real_distribution<double> coordinate(-3.0, 3.0);
  for (int trial = 0; trial < 200; ++trial) {
    std::array<Vec3d, 12> points{};
    for (Vec3d& p : points) p = {coordinate(random), coordinate(random), coordinate(random)};
    const std::array<double, 3> m = secondDifferenceBounds(points.data());
    for (int d = 0; d < 3; ++d) {
      long double largest = 0.0L;
      for (const auto& t : completeTriples(netPoints, d)) {
        long double sum = 0.0L;
        for (int c = 0; c < 3; ++c) {
          const long double s = static_cast<long double>(points[static_cast<std::size_t>(t[0])][c]) -
                                2.0L * points[static_cast<std::size_t>(t[1])][c] + points[static_cast<std::size_t>(t[2])][c];
          sum += s * s;
        }
        largest = std::max(largest, std::sqrt(sum));
      }
      EXPECT_GE(static_cast<long double>(m[static_cast<std::size_t>(d)]), largest);
      EXPECT_LE(static_cast<long double>(m[static_cast<std::size_t>(d)]), largest * (1.0L + 1e-14L));
    }
  }
  std::array<Vec3d, 12> broken{};
  broken[4].x = std::nan("");
  EXPECT_EQ(secondDifferenceBounds(broken.data())[0], kInfinity);
}

/// max_p of 1/2 sum_i lambda_i B(v_i - p) over a barycentric grid (a lower bound of the max).
double sampledFactor(const std::array<Vec2d, 3>& v, const std::array<double, 3>& m, int steps) {
  double largest = 0.0;
  for (int i = 0; i <= steps; ++i)
    for (int j = 0; i + j <= steps; ++j) {
      const double l[3] = {double(i) / steps, double(j) / steps, double(steps - i - j) / steps};
      const Vec2d p = l[0] * v[0] + l[1] * v[1] + l[2] * v[2];
      double sum = 0.0;
      for (int q = 0; q < 3; ++q) {
        const double a = v[static_cast<std::size_t>(q)].x - p.x, b = v[static_cast<std::size_t>(q)].y - p.y;
        sum += l[q] * (std::fabs(a * a + a * b) * m[0] + std::fabs(b * b + a * b) * m[1] + std::fabs(a * b) * m[2]);
      }
      largest = std::max(largest, 0.5 * sum);
    }
  return largest;
}

const std::array<Vec2d, 3> kUpCell{Vec2d(0, 0), Vec2d(1, 0), Vec2d(0, 1)};
const std::array<Vec2d, 3> kDownCell{Vec2d(1, 0), Vec2d(1, 1), Vec2d(0, 1)};

TEST(RegularTiles, MaximumInterpolationFactorIsCertifiedAndTight) {
  // Closed forms: along one direction the 1D bound h^2 / 8 (at a side midpoint); with equal
  // weights 5 / 18 (at the centroid: 1/2 * 1/3 * (5/9) per direction).
  constexpr double kTolerance = 1e-3;
  for (int d = 0; d < 3; ++d) {
    std::array<double, 3> m{};
    m[static_cast<std::size_t>(d)] = 1.0;
    const double value = maximumInterpolationFactor(kUpCell, m, kTolerance);
    EXPECT_GE(value, 0.125);
    EXPECT_LE(value, 0.125 * (1 + kTolerance) + 1e-15);
  }
  const double equal = maximumInterpolationFactor(kUpCell, {1, 1, 1}, kTolerance);
  EXPECT_GE(equal, 5.0 / 18.0);
  EXPECT_LE(equal, 5.0 / 18.0 * (1 + kTolerance) + 1e-15);
  EXPECT_EQ(maximumInterpolationFactor(kUpCell, {0, 0, 0}, kTolerance), 0.0);
  EXPECT_EQ(maximumInterpolationFactor(kUpCell, {1, kInfinity, 0}, kTolerance), kInfinity);

  std::mt19937_64 random(11);
  std::uniform_real_distribution<double> weight(0.0, 1.0);
  const std::array<Vec2d, 3> half{Vec2d(0, 0), Vec2d(0.5, 0), Vec2d(0, 1)};
  for (int trial = 0; trial < 20; ++trial) {
    const std::array<double, 3> m{weight(random), weight(random), trial % 5 == 0 ? 0.0 : weight(random)};
    for (const auto& triangle : {kUpCell, kDownCell, half}) {
      const double sampled = sampledFactor(triangle, m, 300);
      const double value = maximumInterpolationFactor(triangle, m, 1e-2);
      EXPECT_GE(value, sampled);
      EXPECT_LE(value, sampled * (1 + 1e-2) * (1 + 1e-4));  // the grid misses the max by < 1e-4
    }
  }
}

/// Every crack-free piece shape of a unit cell (refine/composite_bounds.h), in lattice
/// coordinates; with the four children if `children`.
std::vector<std::array<Vec2d, 3>> pieceShapes(bool children) {
  std::vector<std::array<Vec2d, 3>> out;
  auto at = [](int code) { return refine::detail::pieceParam(code); };
  for (int k = 0; k < 3; ++k)
    for (const refine::detail::Piece& p : refine::detail::piecesOneFinerSide(k)) out.push_back({at(p[0]), at(p[1]), at(p[2])});
  for (int plain = 0; plain < 3; ++plain)
    for (int diagonal = 0; diagonal < 2; ++diagonal)
      for (const refine::detail::Piece& p : refine::detail::piecesTwoFinerSides(plain, diagonal))
        out.push_back({at(p[0]), at(p[1]), at(p[2])});
  if (children)
    for (const refine::detail::Piece& p : refine::detail::kChildPiece) out.push_back({at(p[0]), at(p[1]), at(p[2])});
  return out;
}

TEST(RegularTiles, InterpolationConstantBoundsEveryDirection) {
  std::mt19937_64 random(13);
  std::uniform_real_distribution<double> weight(0.0, 1.0);
  const std::vector<std::array<Vec2d, 3>> shapes = pieceShapes(/*children=*/true);
  double worstCell = 0.0, worstPiece = 0.0;
  for (int trial = 0; trial < 60; ++trial) {
    std::array<double, 3> m{weight(random), weight(random), weight(random)};
    if (trial % 4 == 1) m[static_cast<std::size_t>(trial % 3)] = 0.0;
    if (trial % 7 == 2) m = {0.0, 0.0, 0.0}, m[static_cast<std::size_t>(trial % 3)] = 1.0;
    const double scale = std::ldexp(1.0, (trial % 9) * 40 - 160);  // homogeneity over 1e-48..1e48
    for (double& x : m) x *= scale;
    // Cell: against a lower bound of the true maximum of both cells (the sampled maximum).
    const double cell = interpolationConstant(TileShape::Cell, m);
    const double cellMax = std::max(sampledFactor(kUpCell, m, 240), sampledFactor(kDownCell, m, 240));
    EXPECT_GE(cell, cellMax) << trial;
    // Tightness against a lower bound of the true maximum (the sampled one).
    worstCell = std::max(worstCell, cell / cellMax);
    double pieceMax = 0.0;
    for (const auto& shape : shapes) pieceMax = std::max(pieceMax, sampledFactor(shape, m, 120));
    const double piece = interpolationConstant(TileShape::Piece, m);
    EXPECT_GE(piece, pieceMax) << trial;
    worstPiece = std::max(worstPiece, piece / pieceMax);
  }
  std::printf("interpolationConstant / sampled maximum: cell <= %.4f, piece <= %.4f\n", worstCell, worstPiece);
  // What regular_tile.h states: linear interpolation over the 45 directions costs at most 1%
  // (cells) and 3.5% (pieces, a maximum over shapes, with kinks between the grid points).
  EXPECT_LT(worstCell, 1.01);
  EXPECT_LT(worstPiece, 1.035);
  EXPECT_EQ(interpolationConstant(TileShape::Cell, {0, 0, 0}), 0.0);
  EXPECT_EQ(interpolationConstant(TileShape::Piece, {std::nan(""), 0, 0}), kInfinity);
}

/// Regular faces of the closed meshes of data/ and of jittered copies: (name, mesh, faces).
struct RegularFaces {
  std::string name;
  TriangleMesh mesh;
  std::vector<std::pair<Index, std::array<Vec3d, 12>>> nets;
};

std::vector<RegularFaces> regularFaceFamily(std::size_t perMesh) {
  std::vector<RegularFaces> out;
  std::mt19937_64 random(17);
  for (auto& [name, mesh] : testing::closedMeshesIn(LOOPBOUND_DATA_DIR)) {
    for (int jittered = 0; jittered < 2; ++jittered) {
      RegularFaces family{name + (jittered ? "+jitter" : ""), mesh, {}};
      if (jittered) {
        Vec3d lo(kInfinity), hi(-kInfinity);
        for (const Vec3d& p : mesh.positions) lo = glm::min(lo, p), hi = glm::max(hi, p);
        std::uniform_real_distribution<double> noise(-0.01 * glm::length(hi - lo), 0.01 * glm::length(hi - lo));
        for (Vec3d& p : family.mesh.positions) p += Vec3d(noise(random), noise(random), noise(random));
      }
      Expected<MeshTopology> topology = MeshTopology::build(family.mesh);
      if (!topology) continue;
      for (Index f = 0; f < topology->numFaces() && family.nets.size() < perMesh; ++f) {
        PatchIndices indices;
        if (extractPatch(*topology, f, indices) != PatchStatus::Ok || indices.valence != kRegularValence) continue;
        std::array<Vec3d, 12> net{};
        for (int i = 0; i < 12; ++i) net[static_cast<std::size_t>(i)] = family.mesh.positions[indices.vertices[static_cast<std::size_t>(i)]];
        family.nets.emplace_back(f, net);
      }
      if (!family.nets.empty()) out.push_back(std::move(family));
    }
  }
  return out;
}

// The batched evaluations (four sums interleaved) must give evaluateVertex's bits: the
// tiled refiner computes each output point by one of them, depending on the path.
TEST(RegularTiles, BatchedEvaluationsAreEvaluateVertexBitForBit) {
  std::mt19937 random(7);
  std::uniform_real_distribution<double> coordinate(-3.0, 3.0);
  for (int n : {3, 5, 6, 7, 12}) {
    std::vector<Vec3d> net(static_cast<std::size_t>(n + 6));
    for (Vec3d& p : net) p = Vec3d(coordinate(random), coordinate(random), coordinate(random));
    for (int depth = 0; depth <= 3; ++depth) {
      const TileWeights& weights = TileWeights::get(n, depth);
      std::vector<Vec3d> grid(weights.numVertices());
      weights.evaluate(net.data(), grid.data());
      // Every vertex once, in a shuffled order (a count that is not a multiple of four too).
      std::vector<std::size_t> vertex(weights.numVertices());
      for (std::size_t v = 0; v < vertex.size(); ++v) vertex[v] = v;
      std::shuffle(vertex.begin(), vertex.end(), random);
      std::vector<Vec3d> batched(vertex.size());
      std::vector<Vec3d*> out(vertex.size());
      for (std::size_t k = 0; k < vertex.size(); ++k) out[k] = &batched[k];
      weights.evaluateVertices(net.data(), vertex, out);
      // Into consecutive outputs, from an offset start (a count not a multiple of four).
      std::vector<Vec3d> consecutive(vertex.size());
      weights.evaluateVertices(net.data(), std::span<const std::size_t>(vertex).subspan(1), consecutive.data() + 1);
      for (std::size_t k = 0; k < vertex.size(); ++k) {
        const Vec3d one = weights.evaluateVertex(net.data(), vertex[k]);
        for (int c = 0; c < 3; ++c) {
          EXPECT_EQ(std::bit_cast<std::uint64_t>(grid[vertex[k]][c]), std::bit_cast<std::uint64_t>(one[c])) << n << " " << depth << " evaluate";
          EXPECT_EQ(std::bit_cast<std::uint64_t>(batched[k][c]), std::bit_cast<std::uint64_t>(one[c])) << n << " " << depth << " evaluateVertices";
          if (k > 0) {
            EXPECT_EQ(std::bit_cast<std::uint64_t>(consecutive[k][c]), std::bit_cast<std::uint64_t>(one[c])) << n << " " << depth << " consecutive";
          }
        }
      }
    }
  }
}

TEST(RegularTiles, BatchedTileBoundsAreRegularTileBoundBitForBit) {
  // Nets of every kind the location distinguishes: random (up and down triangles of the
  // direction grid), curved along one lattice direction only (a grid point), linear (no
  // second difference: the floors alone, the centre direction), far from the origin, tiny
  // and huge (sums that overflow to +inf), and with a NaN or an infinite coordinate (the
  // scalar path's special lanes), in batches of every size 0..9 (the padded remainders).
  std::mt19937 random(11);
  std::uniform_real_distribution<double> coordinate(-1.0, 1.0);
  const std::array<Lattice, 12> ab = netLattice();
  constexpr int kKinds = 10;
  auto makeNet = [&](int kind) {
    std::vector<Vec3d> net(12);
    for (std::size_t i = 0; i < 12; ++i) {
      const double a = ab[i][0], b = ab[i][1];
      Vec3d& p = net[i];
      p = Vec3d(coordinate(random), coordinate(random), coordinate(random));
      if (kind == 1) p = Vec3d(a, b, a * a);                                 // along e1 only
      if (kind == 2) p = Vec3d(a + 2 * b, b, 0.5 * a - b);                   // linear
      if (kind == 3) p = p * 1e-3 + Vec3d(1e6, -2e6, 3e5);                   // far from the origin
      if (kind == 4) p *= 1e-300;
      if (kind == 5) p *= 1e300;
      if (kind == 6 && i == 4) p.y = std::numeric_limits<double>::quiet_NaN();
      if (kind == 7 && i == 7) p.z = kInfinity;
      if (kind == 8) p = Vec3d(a * b, b * b, 0.0) + 1e-9 * p;               // e1 and e2 mixed
    }
    return net;
  };
  std::size_t lanes = 0;
  for (int round = 0; round < 200; ++round)
    for (std::size_t count = 0; count <= 9; ++count) {
      std::vector<std::vector<Vec3d>> nets;
      std::vector<const Vec3d*> pointers;
      for (std::size_t b = 0; b < count; ++b) nets.push_back(makeNet(static_cast<int>((round + b) % kKinds)));
      for (const auto& net : nets) pointers.push_back(net.data());
      std::vector<RegularTileBound> batched(count);
      regularTileBounds(pointers, batched.data());
      for (std::size_t b = 0; b < count; ++b) {
        const RegularTileBound one = regularTileBound(nets[b].data());
        ASSERT_EQ(std::bit_cast<std::uint64_t>(batched[b].cell), std::bit_cast<std::uint64_t>(one.cell))
            << "kind " << (round + b) % kKinds << ": " << batched[b].cell << " against " << one.cell;
        ASSERT_EQ(std::bit_cast<std::uint64_t>(batched[b].piece), std::bit_cast<std::uint64_t>(one.piece))
            << "kind " << (round + b) % kKinds << ": " << batched[b].piece << " against " << one.piece;
        ++lanes;
      }
    }
  EXPECT_EQ(lanes, 200u * 45u);
}

TEST(RegularTiles, GridWeightsAreOpenSubdivLimitPoints) {
  const auto families = regularFaceFamily(12);
  ASSERT_GE(families.size(), 4u);
  for (int depth = 0; depth <= 4; ++depth) {
    const TileWeights& weights = TileWeights::get(kRegularValence, depth);
    const int n = 1 << depth;
    ASSERT_EQ(weights.numVertices(), static_cast<std::size_t>((n + 1) * (n + 2) / 2));
    for (std::size_t v = 0; v < weights.numVertices(); ++v) {
      double sum = 0.0;
      for (int m = 0; m < 12; ++m) {
        EXPECT_GE(weights.weights()[12 * v + static_cast<std::size_t>(m)], -1e-15);
        sum += weights.weights()[12 * v + static_cast<std::size_t>(m)];
      }
      EXPECT_NEAR(sum, 1.0, 1e-14);
    }
  }
  std::size_t faces = 0;
  for (const RegularFaces& family : families) {
    testing::BfrEvaluator bfr(family.mesh);
    for (const auto& [f, net] : family.nets) {
      ASSERT_TRUE(bfr.setFace(static_cast<int>(f)));
      double scale = 0.0;
      for (const Vec3d& p : net) scale = std::max(scale, glm::length(p));
      for (int depth = 0; depth <= 4; ++depth) {
        const TileWeights& weights = TileWeights::get(kRegularValence, depth);
        std::vector<Vec3d> grid(weights.numVertices());
        weights.evaluate(net.data(), grid.data());
        const int n = 1 << depth;
        for (int j = 0; j <= n; ++j)
          for (int i = 0; i + j <= n; ++i) {
            const Vec3d reference = bfr.evaluate(double(i) / n, double(j) / n);
            EXPECT_LE(glm::length(grid[tileVertex(depth, i, j)] - reference), 1e-13 * scale)
                << family.name << " face " << f << " depth " << depth << " (" << i << ", " << j << ")";
          }
      }
      ++faces;
    }
  }
  EXPECT_GE(faces, 40u);

  // Patches with one extraordinary corner (valence n at the net's v0 = triangle corner r):
  // grid (i, j) has barycentric (1 - (i + j) / N, i / N, j / N) of v0, v1, v2.
  std::map<int, int> byValence;
  for (auto& [name, mesh] : testing::closedMeshesIn(LOOPBOUND_DATA_DIR)) {
    Expected<MeshTopology> topology = MeshTopology::build(mesh);
    ASSERT_TRUE(topology.ok());
    testing::BfrEvaluator bfr(mesh);
    int checked = 0;
    for (Index f = 0; f < topology->numFaces() && checked < 4; ++f) {
      PatchIndices indices;
      if (extractPatch(*topology, f, indices) != PatchStatus::Ok || indices.valence == kRegularValence) continue;
      ASSERT_TRUE(bfr.setFace(static_cast<int>(f)));
      std::vector<Vec3d> net(static_cast<std::size_t>(indices.numControlPoints()));
      double scale = 0.0;
      for (int i = 0; i < indices.numControlPoints(); ++i) {
        net[static_cast<std::size_t>(i)] = mesh.positions[indices.vertices[static_cast<std::size_t>(i)]];
        scale = std::max(scale, glm::length(net[static_cast<std::size_t>(i)]));
      }
      for (int depth = 0; depth <= 3; ++depth) {
        const TileWeights& weights = TileWeights::get(indices.valence, depth);
        std::vector<Vec3d> grid(weights.numVertices());
        weights.evaluate(net.data(), grid.data());
        const int n = 1 << depth;
        for (int j = 0; j <= n; ++j)
          for (int i = 0; i + j <= n; ++i) {
            std::array<double, 3> lambda{};
            lambda[indices.rotation] = double(n - i - j) / n;
            lambda[(indices.rotation + 1) % 3] = double(i) / n;
            lambda[(indices.rotation + 2) % 3] = double(j) / n;
            const Vec3d reference = bfr.evaluate(lambda[1], lambda[2]);
            EXPECT_LE(glm::length(grid[tileVertex(depth, i, j)] - reference), 1e-12 * scale)
                << name << " face " << f << " valence " << indices.valence << " depth " << depth << " (" << i << ", " << j << ")";
            EXPECT_EQ(weights.evaluateVertex(net.data(), tileVertex(depth, i, j)), grid[tileVertex(depth, i, j)]);
          }
      }
      ++checked;
      ++byValence[indices.valence];
    }
  }
  EXPECT_GE(byValence.size(), 6u);
}

// The tangent weights (derivatives of the quartic's Lagrange form) are Bfr's derivatives at
// every grid point of depths 0..5 of the regular faces of the data meshes.
TEST(RegularTiles, TangentWeightsAreOpenSubdivDerivatives) {
  std::size_t faces = 0;
  for (const RegularFaces& family : regularFaceFamily(12)) {
    testing::BfrEvaluator bfr(family.mesh);
    for (const auto& [f, net] : family.nets) {
      ASSERT_TRUE(bfr.setFace(static_cast<int>(f)));
      double scale = 0.0;
      for (const Vec3d& p : net) scale = std::max(scale, glm::length(p));
      for (int depth = 0; depth <= 5; ++depth) {
        const RegularTangentWeights& tangents = RegularTangentWeights::get(depth);
        const int n = 1 << depth;
        for (int j = 0; j <= n; ++j)
          for (int i = 0; i + j <= n; ++i) {
            const std::array<Vec3d, 2> reference = bfr.derivatives(double(i) / n, double(j) / n);
            const std::array<Vec3d, 2> ours = tangents.tangents(net.data(), tileVertex(depth, i, j));
            for (int d = 0; d < 2; ++d)
              EXPECT_LE(glm::length(ours[static_cast<std::size_t>(d)] - reference[static_cast<std::size_t>(d)]), 1e-12 * scale)
                  << family.name << " face " << f << " depth " << depth << " (" << i << ", " << j << ") d" << d;
            EXPECT_EQ(tangents.normal(net.data(), tileVertex(depth, i, j)), glm::cross(ours[0], ours[1]));
          }
      }
      ++faces;
    }
  }
  EXPECT_GE(faces, 40u);
}

TEST(RegularTiles, CellAndPieceBoundsHoldAgainstOpenSubdiv) {
  // Every cell of depths 0..3 (and the crack-free pieces of every cell of depths 0..1) of the
  // regular faces: Bfr limit points at its corners and at points inside (a barycentric grid
  // and random points) against the linear interpolant of the corners' limit points.
  const auto families = regularFaceFamily(24);
  std::mt19937_64 random(19);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const std::vector<std::array<Vec2d, 3>> pieces = pieceShapes(/*children=*/false);
  double worstCell = 0.0, worstPiece = 0.0;
  long samples = 0;
  for (const RegularFaces& family : families) {
    testing::BfrEvaluator bfr(family.mesh);
    double diagonal = 0.0;
    {
      Vec3d lo(kInfinity), hi(-kInfinity);
      for (const Vec3d& p : family.mesh.positions) lo = glm::min(lo, p), hi = glm::max(hi, p);
      diagonal = glm::length(hi - lo);
    }
    const double referenceRounding = 1e-12 * diagonal;
    for (const auto& [f, net] : family.nets) {
      ASSERT_TRUE(bfr.setFace(static_cast<int>(f)));
      const RegularTileBound bound = regularTileBound(net.data());
      // |x - L| on triangle `tri` (face parameters) at barycentric points; returns the max.
      auto deviation = [&](const std::array<Vec2d, 3>& tri) {
        const std::array<Vec3d, 3> corner{bfr.evaluate(tri[0].x, tri[0].y), bfr.evaluate(tri[1].x, tri[1].y),
                                          bfr.evaluate(tri[2].x, tri[2].y)};
        double largest = 0.0;
        auto at = [&](double l0, double l1) {
          const double l2 = 1.0 - l0 - l1;
          const Vec2d p = l0 * tri[0] + l1 * tri[1] + l2 * tri[2];
          const Vec3d linear = l0 * corner[0] + l1 * corner[1] + l2 * corner[2];
          largest = std::max(largest, glm::length(bfr.evaluate(p.x, p.y) - linear));
          ++samples;
        };
        constexpr int kSteps = 4;
        for (int i = 0; i <= kSteps; ++i)
          for (int j = 0; i + j <= kSteps; ++j) at(double(i) / kSteps, double(j) / kSteps);
        for (int r = 0; r < 6; ++r) {
          double l0 = unit(random), l1 = unit(random);
          if (l0 + l1 > 1.0) l0 = 1.0 - l0, l1 = 1.0 - l1;
          at(l0, l1);
        }
        return largest;
      };
      for (int depth = 0; depth <= 3; ++depth) {
        const int n = 1 << depth;
        const double h = 1.0 / n;
        const double cellBound = bound.atDepth(TileShape::Cell, depth);
        const double pieceBound = bound.atDepth(TileShape::Piece, depth);
        for (int j = 0; j < n; ++j)
          for (int i = 0; i + j < n; ++i)
            for (int down = 0; down < 2 && (down == 0 || i + j + 1 < n); ++down) {
              const std::array<Vec2d, 3> cell =
                  down ? std::array<Vec2d, 3>{Vec2d((i + 1) * h, j * h), Vec2d((i + 1) * h, (j + 1) * h), Vec2d(i * h, (j + 1) * h)}
                       : std::array<Vec2d, 3>{Vec2d(i * h, j * h), Vec2d((i + 1) * h, j * h), Vec2d(i * h, (j + 1) * h)};
              const double measured = deviation(cell);
              EXPECT_LE(measured, cellBound + referenceRounding)
                  << family.name << " face " << f << " depth " << depth << " cell (" << i << ", " << j << ", " << down << ")";
              if (cellBound > 1e3 * referenceRounding) worstCell = std::max(worstCell, measured / cellBound);
              if (depth > 1) continue;
              for (const auto& piece : pieces) {
                std::array<Vec2d, 3> tri{};
                for (int c = 0; c < 3; ++c)
                  tri[static_cast<std::size_t>(c)] = cell[0] + piece[static_cast<std::size_t>(c)].x * (cell[1] - cell[0]) +
                                                     piece[static_cast<std::size_t>(c)].y * (cell[2] - cell[0]);
                const double pieceMeasured = deviation(tri);
                EXPECT_LE(pieceMeasured, pieceBound + referenceRounding)
                    << family.name << " face " << f << " depth " << depth << " piece";
                if (pieceBound > 1e3 * referenceRounding) worstPiece = std::max(worstPiece, pieceMeasured / pieceBound);
              }
            }
      }
    }
  }
  std::printf("%ld samples; largest measured / a-priori bound: cells %.3f, pieces %.3f\n", samples, worstCell,
              worstPiece);
  EXPECT_GT(samples, 100000);
  // Not a vacuous bound: somewhere it is within 2.5x of what OpenSubdiv measures.
  EXPECT_GT(worstCell, 0.4);
  EXPECT_GT(worstPiece, 0.4);
}

TEST(RegularTiles, DepthForIsTheSmallestDepthMeetingEps) {
  const RegularTileBound bound{1.0, 1.5};
  EXPECT_EQ(bound.depthFor(1.0), 0);
  EXPECT_EQ(bound.depthFor(0.25), 1);
  EXPECT_EQ(bound.depthFor(0.2), 2);
  EXPECT_EQ(bound.depthFor(std::ldexp(1.0, -16)), 8);
  EXPECT_EQ(bound.depthFor(std::ldexp(1.0, -17)), -1);
  EXPECT_EQ(bound.atDepth(TileShape::Piece, 2), 1.5 / 16);
}

}  // namespace
}  // namespace loopbound::bounds
