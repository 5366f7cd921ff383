// The composite bounds (refine/composite_bounds.h), each form on its own against OpenSubdiv.
// The refiner keeps the smallest of several certified bounds per triangle, so a form that
// is too small where another one wins is never seen by the end-to-end tests; here every
// form is checked wherever it can be computed:
//  * the parametric bound of a whole patch from its children (lookahead) and of every
//    crack-free piece (boundPieces' fallback): sup |x - M| at equal parameters, per
//    coordinate and as a norm; and its norm form from the children's norms and the
//    midpoints' offsets (pieceNormFromChildren, the tiled refiner's whole input faces);
//  * the distance forms of a whole patch (midpoints slid; the sixteen grandchildren) and of
//    every piece configuration (from the children and from the grandchildren): two-sided,
//    each limit sample within the bound of the output triangle (exact point-triangle
//    distance), each output point within the bound of the limit over its region (a limit
//    point exhibited by OsdReference::searchNearLimitPoints).
// Patches: every patch at levels 1 and 2 of the closed meshes of data/ (level 1 from Far,
// deeper by childNet, as in the bounds soundness test), with the refiner's round-off slack.
// Samples: a barycentric grid of 16 intervals per side of each region, limit points from
// OpenSubdiv Bfr. Prints, per form, the regions checked and the largest measured / bound
// (distance forms: the limit -> triangle distance and the searched triangle -> limit ones).
// The check is composite_bounds_harness.h; test_composite_bounds_shared.cpp runs it on the
// meshes of ../shared/data.
#include <gtest/gtest.h>

#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "composite_bounds_harness.h"
#include "refine/smooth_children.h"

namespace loopbound::refine::detail {
namespace {

using namespace testing_composite;

TEST(CompositeBounds, EveryFormEnclosesTheLimitAgainstOsd) {
  const auto meshes = testing::closedMeshesIn(LOOPBOUND_DATA_DIR);
  ASSERT_FALSE(meshes.empty());
  checkMeshes(meshes, /*patchesPerMesh=*/60, /*facesPerMesh=*/100000, /*maxLevel=*/2);
}

// The tiled refiner skips the distance forms of a face whose lower bounds
// (wholeTriangleLowerBounds) fail eps at both depths they serve: sound for its decisions
// only if each is below every bound the forms could give and below the true distance. On
// the patches of the closed meshes of data/ (levels 1 and 2, rotation 0, corners and side
// midpoints the limit points): [0] at most wholeTriangleForms' bounds of the whole triangle
// and the largest exact distance of its limit samples (OpenSubdiv Bfr, the grid of 32
// intervals) to the triangle; [1] the same for the largest over the four children, each
// against its triangle of corner and midpoint limits.
TEST(CompositeBounds, LowerBoundsOfTheWholeTriangleFormsAreBelowTheDistance) {
  SmoothPatchAccess smooth;
  for (int n = bounds::kMinValence; n <= bounds::kMaxValence; ++n) {
    smooth.tables[static_cast<std::size_t>(n)] = bounds::findValenceTable(bounds::Parametrization::Exact, n);
    if (smooth.tables[static_cast<std::size_t>(n)]) smooth.stencils[static_cast<std::size_t>(n)] = &PatchStencils::forValence(n);
  }
  const auto meshes = testing::closedMeshesIn(LOOPBOUND_DATA_DIR);
  ASSERT_FALSE(meshes.empty());
  long patches = 0, positive = 0;
  double tightest = 0.0;  // the largest lower bound / measured distance
  for (const auto& [name, base] : meshes) {
    SCOPED_TRACE(name);
    Expected<verify::OsdReference> reference = verify::OsdReference::build(base);
    ASSERT_TRUE(reference.ok());
    double maxAbs = 0.0;
    for (const Vec3d& q : base.positions) maxAbs = std::max({maxAbs, std::fabs(q.x), std::fabs(q.y), std::fabs(q.z)});
    const double slack = kSlackRelative * maxAbs;
    const std::vector<Patch> all = patchesOf(base, 2, 1);
    const std::size_t step = std::max<std::size_t>(1, all.size() / 20);
    for (std::size_t i = 0; i < all.size(); i += step) {
      const Patch& patch = all[i];
      const PatchData data = patchData(patch, slack);
      const std::array<Vec3d, 3> tri{data.position[0], data.position[1], data.position[2]};
      const std::array<Vec3d, 3> mid{data.position[3], data.position[4], data.position[5]};
      const std::array<double, 2> lower = wholeTriangleLowerBounds(smooth, slack, patch.valence, 0, patch.net.data(), tri);
      // The forms, and the measured distances, of the whole triangle and of each child.
      const std::array<std::array<Vec2d, 3>, 5> region{{{Vec2d(0, 0), Vec2d(1, 0), Vec2d(0, 1)},
                                                        {Vec2d(0, 0), Vec2d(0.5, 0), Vec2d(0, 0.5)},
                                                        {Vec2d(0.5, 0), Vec2d(1, 0), Vec2d(0.5, 0.5)},
                                                        {Vec2d(0, 0.5), Vec2d(0.5, 0.5), Vec2d(0, 1)},
                                                        {Vec2d(0.5, 0.5), Vec2d(0, 0.5), Vec2d(0.5, 0)}}};
      const std::array<std::array<Vec3d, 3>, 5> output{
          {tri, {tri[0], mid[0], mid[2]}, {mid[0], tri[1], mid[1]}, {mid[2], mid[1], tri[2]}, {mid[1], mid[2], mid[0]}}};
      std::array<double, 5> form{}, measured{};
      for (int r = 0; r < 5; ++r) {
        const int valence = r == 0 ? patch.valence : childValence(patch.valence, r - 1);
        const Vec3d* net = r == 0 ? patch.net.data() : data.childNets.data() + static_cast<std::size_t>(r - 1) * data.stride;
        const WholeTriangleForms forms = wholeTriangleForms(smooth, slack, valence, 0, net, output[r], 0u);
        form[r] = std::min(forms.whole, forms.parametric);
        constexpr int m = 16;
        std::vector<Vec2d> uv;
        for (int b = 0; b <= m; ++b)
          for (int c = 0; b + c <= m; ++c) {
            const double la = double(m - b - c) / m, lb = double(b) / m, lc = double(c) / m;
            uv.push_back(faceParams(patch, la * region[r][0] + lb * region[r][1] + lc * region[r][2]));
          }
        std::vector<verify::LimitSample> limit(uv.size());
        ASSERT_TRUE(reference->sampleFace(patch.face, uv, limit));
        for (const verify::LimitSample& x : limit)
          measured[r] = std::max(measured[r], glm::length(x.position - render::closestPointOnTriangle(x.position, output[r][0], output[r][1], output[r][2])));
      }
      const double childForm = std::max({form[1], form[2], form[3], form[4]});
      const double childMeasured = std::max({measured[1], measured[2], measured[3], measured[4]});
      EXPECT_GE(lower[0], 0.0);
      EXPECT_LE(lower[0], form[0]) << "patch " << i;
      EXPECT_LE(lower[0], measured[0]) << "patch " << i;
      EXPECT_LE(lower[1], childForm) << "patch " << i;
      EXPECT_LE(lower[1], childMeasured) << "patch " << i;
      ++patches;
      if (lower[0] > 0.0 && lower[1] > 0.0) ++positive;
      if (measured[0] > 0.0) tightest = std::max(tightest, lower[0] / measured[0]);
    }
  }
  std::printf("%ld patches, %ld with both lower bounds positive; largest lower bound / measured %.3f\n", patches, positive,
              tightest);
  EXPECT_GT(positive, patches / 2) << "the lower bounds should say something";
}

// The tiled refiner rejects a cut whole input face when the largest of its children's norms
// (plus the slack) fails eps, without bounding its pieces (State::WholeFaceBound::cutFloor).
// That is sound only if every cut has a piece at least that large: every child overlaps a
// piece of every cut. One child at a time carries a large norm; some piece must see it.
TEST(CompositeBounds, EveryCutOfAFaceHasAPieceAtLeastItsLargestChild) {
  const double slack = 1e-12;
  std::mt19937 random(7);
  std::uniform_real_distribution<double> small(-1e-4, 1e-4);
  std::vector<std::vector<Piece>> cuts;
  for (int k = 0; k < 3; ++k) {
    const auto one = piecesOneFinerSide(k);
    cuts.emplace_back(one.begin(), one.end());
    for (int diagonal = 0; diagonal < 2; ++diagonal) {
      const auto two = piecesTwoFinerSides(k, diagonal);
      cuts.emplace_back(two.begin(), two.end());
    }
  }
  for (const std::vector<Piece>& cut : cuts)
    for (int c = 0; c < 4; ++c)
      for (int trial = 0; trial < 20; ++trial) {
        std::array<double, 4> norms{};
        for (double& n : norms) n = 1e-6 * (1.0 + std::abs(small(random)) * 1e4);
        norms[static_cast<std::size_t>(c)] = 1.0;
        std::array<Vec3d, 3> offset{};
        for (Vec3d& o : offset) o = Vec3d(small(random), small(random), small(random));
        double largest = 0.0;
        for (const Piece& q : cut) largest = std::max(largest, pieceNormFromChildren(norms, offset, q, slack));
        EXPECT_GE(largest, addUp(1.0, slack)) << "child " << c << ", a cut of " << cut.size() << " pieces";
      }
}

// And its second floor (State::WholeFaceBound::uncutSideFloor): a side k that is not cut is
// an edge of a piece, which overlaps children k and k + 1 and interpolates the corners at
// m_k, so some piece is at least the larger of those children's norms plus |x(m_k) - T(m_k)|
// (summed as pieceNormFromChildren sums). A large offset at the uncut midpoint must show.
TEST(CompositeBounds, EveryCutHasAPieceAtLeastEachUncutSidesFloor) {
  const double slack = 1e-12;
  std::mt19937 random(11);
  std::uniform_real_distribution<double> small(-1e-4, 1e-4);
  struct Cut {
    std::vector<Piece> pieces;
    unsigned finer;  // bit k: side k cut
  };
  std::vector<Cut> cuts;
  for (int k = 0; k < 3; ++k) {
    const auto one = piecesOneFinerSide(k);
    cuts.push_back({{one.begin(), one.end()}, 1u << k});
    for (int diagonal = 0; diagonal < 2; ++diagonal) {
      const auto two = piecesTwoFinerSides(k, diagonal);
      cuts.push_back({{two.begin(), two.end()}, 7u & ~(1u << k)});
    }
  }
  for (const Cut& cut : cuts)
    for (std::size_t side = 0; side < 3; ++side) {
      if (cut.finer & (1u << side)) continue;
      for (int trial = 0; trial < 20; ++trial) {
        std::array<double, 4> norms{};
        for (double& n : norms) n = 1e-3 * (1.0 + std::abs(small(random)) * 1e4);
        std::array<Vec3d, 3> offset{};
        for (Vec3d& o : offset) o = Vec3d(small(random), small(random), small(random));
        offset[side] = Vec3d(0.3 + small(random), small(random), 0.4);
        double largest = 0.0;
        for (const Piece& q : cut.pieces) largest = std::max(largest, pieceNormFromChildren(norms, offset, q, slack));
        const double floor =
            addUp(std::max(norms[side], norms[(side + 1) % 3]) + std::sqrt(glm::dot(offset[side], offset[side])), slack);
        EXPECT_GE(largest, floor) << "side " << side << " of a cut of " << cut.pieces.size() << " pieces";
      }
    }
}

// A cell whose enclosure is NaN (the bound of a net that overflowed) must make the composite
// norm infinite: a union that skipped it would certify the other cells' bound for a region
// that includes it.
TEST(CompositeBounds, ANanCellGivesAnInfiniteNorm) {
  PatchBound cell;
  for (Interval& c : cell.component) c = Interval(-1e-3, 1e-3);
  cell.norm = 2e-3;
  std::array<PatchBound, 4> children{cell, cell, cell, cell};
  const std::array<Vec3d, 6> position{Vec3d(0, 0, 0), Vec3d(1, 0, 0), Vec3d(0, 1, 0),
                                      Vec3d(0.5, 0, 0), Vec3d(0.5, 0.5, 0), Vec3d(0, 0.5, 0)};
  const double slack = 1e-12;
  for (bool slide : {false, true}) {
    EXPECT_LT(boundFromChildren(children, position, kWholePiece, slack, slide).norm, 3e-3);
    for (int k = 0; k < 4; ++k) {
      std::array<PatchBound, 4> poisoned = children;
      poisoned[k].component[k % 3].hi = std::numeric_limits<double>::quiet_NaN();
      EXPECT_EQ(boundFromChildren(poisoned, position, kWholePiece, slack, slide).norm, kInfinity)
          << "child " << k << (slide ? ", midpoints slid" : "");
    }
  }
  // The norm form too: a NaN child norm or midpoint offset, in any child the piece overlaps.
  const std::array<Vec3d, 3> offset{Vec3d(0, 0, 1e-4), Vec3d(0, 1e-4, 0), Vec3d(1e-4, 0, 0)};
  EXPECT_LT(pieceNormFromChildren({2e-3, 2e-3, 2e-3, 2e-3}, offset, kWholePiece, slack), 3e-3);
  for (int k = 0; k < 4; ++k) {
    std::array<double, 4> norms{2e-3, 2e-3, 2e-3, 2e-3};
    norms[k] = std::numeric_limits<double>::quiet_NaN();
    EXPECT_EQ(pieceNormFromChildren(norms, offset, kWholePiece, slack), kInfinity) << "child " << k;
  }
  for (int k = 0; k < 3; ++k) {
    std::array<Vec3d, 3> poisoned = offset;
    poisoned[k].y = std::numeric_limits<double>::quiet_NaN();
    EXPECT_EQ(pieceNormFromChildren({2e-3, 2e-3, 2e-3, 2e-3}, poisoned, kWholePiece, slack), kInfinity) << "midpoint " << k;
    // Also in a piece that has the midpoint as a vertex (its own shift there is left out).
    for (int side = 0; side < 3; ++side)
      for (const Piece& q : piecesOneFinerSide(side)) {
        const bool vertex = q[0] == 3 + k || q[1] == 3 + k || q[2] == 3 + k;
        if (vertex) {
          EXPECT_EQ(pieceNormFromChildren({2e-3, 2e-3, 2e-3, 2e-3}, poisoned, q, slack), kInfinity) << "midpoint " << k << " of a piece";
        }
      }
  }
  std::array<std::array<PatchBound, 4>, 4> grand;
  for (auto& g : grand) g = children;
  std::array<Vec3d, 15> grid;
  for (int v = 0; v < 15; ++v) grid[v] = Vec3d(kGrid.coord[v][0] / 4.0, kGrid.coord[v][1] / 4.0, 0.0);
  EXPECT_LT(gridDistanceBound(grand, grid, slack).norm, 3e-3);
  grand[2][1].component[1].lo = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(gridDistanceBound(grand, grid, slack).norm, kInfinity);
  // The intersection of two enclosures ignores one with a NaN component, whichever side
  // of which coordinate it is in; its narrower components must not leak through.
  PatchBound wide = cell;
  for (Interval& c : wide.component) c = Interval(-5e-3, 5e-3);
  wide.norm = 9e-3;
  for (int d = 0; d < 6; ++d) {
    PatchBound poisoned = cell;
    (d % 2 ? poisoned.component[d / 2].hi : poisoned.component[d / 2].lo) = std::numeric_limits<double>::quiet_NaN();
    for (bool first : {false, true}) {
      const PatchBound both = first ? intersectBounds(poisoned, wide, slack) : intersectBounds(wide, poisoned, slack);
      EXPECT_EQ(both.norm, wide.norm) << "component " << d / 2 << (d % 2 ? " hi" : " lo");
      for (int c = 0; c < 3; ++c) EXPECT_EQ(both.component[c].lo, -5e-3);
    }
  }
}

// The cells' union has a portable and an AVX version (the refiner takes the AVX one where the
// CPU has it): both must give the same bits, on ordinary values and on the awkward ones
// (signed zeros, infinities, NaN, ties), or outputs would depend on the machine.
TEST(CompositeBounds, BothVersionsOfTheCellUnionAgreeBitForBit) {
  std::mt19937_64 random(20261223);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  const std::array<double, 7> awkward{0.0, -0.0, kInfinity, -kInfinity, std::numeric_limits<double>::quiet_NaN(),
                                      1e-300, 0.25};
  auto value = [&](bool special) {
    return special ? awkward[random() % awkward.size()] : std::ldexp(unit(random), -static_cast<int>(random() % 40));
  };
  auto bits = [](double x) { return std::bit_cast<std::uint64_t>(x); };
  int compared = 0;
  for (int trial = 0; trial < 4000; ++trial) {
    const bool special = trial % 4 == 3;
    const std::size_t count = 1 + random() % 16;
    std::vector<PatchBound> cells(count);
    std::vector<std::array<Vec3d, 3>> shifts(count);
    for (std::size_t c = 0; c < count; ++c) {
      for (Interval& i : cells[c].component) {
        const double a = value(special && random() % 3 == 0), b = value(false);
        i = Interval(std::min(a, b), std::max(a, b));
      }
      cells[c].norm = std::fabs(value(special && random() % 3 == 0));
      for (Vec3d& v : shifts[c]) v = Vec3d(value(special && random() % 5 == 0), value(false), value(false));
    }
    const auto both = cellUnionBothWays(cells, shifts, 0x1p-40);
    for (int d = 0; d < 3; ++d) {
      EXPECT_EQ(bits(both[0].component[d].lo), bits(both[1].component[d].lo)) << trial;
      EXPECT_EQ(bits(both[0].component[d].hi), bits(both[1].component[d].hi)) << trial;
    }
    EXPECT_EQ(bits(both[0].norm), bits(both[1].norm)) << trial;
    ++compared;
  }
  EXPECT_EQ(compared, 4000);
}

}  // namespace
}  // namespace loopbound::refine::detail
