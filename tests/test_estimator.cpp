// The estimator (issue 3, "Estimator"): planar nets, invariances, Signed <= Paper, the
// frame variant, degenerate and non-finite nets, the comparison measures. The identity is
// valid for any table values, so most properties are checked on synthetic tables with the
// tables.h layout (exact and uniform k_n); the checked-in tables are used by
// test_bounds_soundness.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include <glm/mat3x2.hpp>
#include <glm/mat3x3.hpp>

#include "loopbound/bounds/estimator.h"
#include "loopbound/bounds/patch.h"

namespace loopbound::bounds {
namespace {

/// A ValenceTable with the tables.h layout and made-up deviation / planar enclosures.
struct SyntheticTable {
  std::vector<double> u, v, s, t, dmax, dmin;
  ValenceTable table{};

  SyntheticTable(int n, bool exact, double planarScale = 1.0) {
    const int m = n + 6;
    const double c = std::cos(std::numbers::pi / n);
    const double k = exact ? (7.0 - 6.0 * c * c) / (1.0 + 2.0 * c * c) : 1.0;
    const double theta = 2.0 * std::numbers::pi / n;
    std::vector<Vec2d> p(m);
    p[0] = {0.0, 0.0};
    p[1] = {1.0, 0.0};
    p[2] = {std::cos(theta), std::sin(theta)};
    for (int j = 8; j < m; ++j) p[j] = {std::cos((j - 6) * theta), std::sin((j - 6) * theta)};
    p[4] = (1.0 + k) * p[1];
    p[6] = (1.0 + k) * p[2];
    p[5] = 0.5 * (p[4] + p[6]);
    p[3] = {p[5].x, -p[5].y};  // reflection across the line v0 v4 (the u axis)
    const Vec2d axis = glm::normalize(p[6]);  // reflection across the line v0 v6
    p[7] = 2.0 * glm::dot(p[5], axis) * axis - p[5];
    for (int i = 0; i < m; ++i) {
      u.push_back(p[i].x);
      v.push_back(p[i].y);
      // barycentric in (v0, v1, v2): v_i = s v0 + t v1 + (1 - s - t) v2
      const double w2 = p[i].y / p[2].y;
      const double w1 = p[i].x - w2 * p[2].x;
      t.push_back(w1);
      s.push_back(1.0 - w1 - w2);
      dmax.push_back(i < 3 ? 0.0 : 0.02 + 0.003 * i);
      dmin.push_back(i < 3 ? 0.0 : -0.01 - 0.001 * (i % 5));
    }
    table.valence = n;
    table.numControlPoints = m;
    table.k = k;
    table.domainU = u.data();
    table.domainV = v.data();
    table.s = s.data();
    table.t = t.data();
    table.deviationMax = dmax.data();
    table.deviationMin = dmin.data();
    const double planar = n == 6 ? 0.0 : planarScale;
    table.planarMin[0] = -0.05 * planar;
    table.planarMax[0] = 0.11 * planar;
    table.planarMin[1] = -0.07 * planar;
    table.planarMax[1] = 0.03 * planar;
  }
};

constexpr int kValences[] = {3, 4, 5, 6, 7, 8, 12, 64};

std::vector<Vec3d> randomNet(int m, std::mt19937& rng, double bump) {
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::vector<Vec3d> net(m);
  for (Vec3d& p : net) p = Vec3d(unit(rng), unit(rng), unit(rng)) * bump;
  return net;
}

std::vector<Vec3d> planarNet(const ValenceTable& table, const glm::dmat3x2& linear,
                             const Vec3d& offset) {
  std::vector<Vec3d> net(table.numControlPoints);
  for (int i = 0; i < table.numControlPoints; ++i) {
    const Vec2d d(table.domainU[i], table.domainV[i]);
    net[i] = offset + Vec3d(glm::dot(linear[0], d), glm::dot(linear[1], d), glm::dot(linear[2], d));
  }
  return net;
}

TEST(Estimator, PlanarNetsGiveOnlyThePlanarTerm) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  for (const bool exact : {true, false})
    for (const int n : kValences) {
      const SyntheticTable synthetic(n, exact);
      const ValenceTable& table = synthetic.table;
      for (int trial = 0; trial < 20; ++trial) {
        // x = M v + b with M's rows (A_c1, A_c2).
        glm::dmat3x2 linear;
        for (int c = 0; c < 3; ++c) linear[c] = Vec2d(unit(rng), unit(rng));
        const Vec3d offset(unit(rng) * 10, unit(rng) * 10, unit(rng) * 10);
        const std::vector<Vec3d> net = planarNet(table, linear, offset);
        const PatchBound bound = boundPatch(table, net.data());
        const double scale = 30.0;  // |x| <= ~ 10 + 5 |v|
        if (n == 6) {
          EXPECT_LE(bound.norm, 1e-13 * scale) << "n = 6 planar net is exact";
          EXPECT_GE(bound.norm, 0.0);
          continue;
        }
        for (int c = 0; c < 3; ++c) {
          const double a1 = linear[c][0], a2 = linear[c][1];
          const double lo = std::min(a1 * table.planarMin[0], a1 * table.planarMax[0]) +
                            std::min(a2 * table.planarMin[1], a2 * table.planarMax[1]);
          const double hi = std::max(a1 * table.planarMin[0], a1 * table.planarMax[0]) +
                            std::max(a2 * table.planarMin[1], a2 * table.planarMax[1]);
          EXPECT_LE(bound.component[c].lo, lo) << n << " " << c;
          EXPECT_GE(bound.component[c].hi, hi) << n << " " << c;
          EXPECT_NEAR(bound.component[c].lo, lo, 1e-13 * scale) << n << " " << c;
          EXPECT_NEAR(bound.component[c].hi, hi, 1e-13 * scale) << n << " " << c;
        }
      }
    }
}

TEST(Estimator, EnclosureContainsTheSTFormInLongDouble) {
  // The paper's d_i = x_i - (s_i x0 + t_i x1 + (1 - s_i - t_i) x2), evaluated in long
  // double from independently computed s_i, t_i: the certified enclosure contains it.
  std::mt19937 rng(11);
  for (const int n : kValences) {
    const SyntheticTable synthetic(n, true);
    const ValenceTable& table = synthetic.table;
    for (int trial = 0; trial < 50; ++trial) {
      const std::vector<Vec3d> net = randomNet(n + 6, rng, 1.0);
      const PatchBound bound = boundPatch(table, net.data());
      for (int c = 0; c < 3; ++c) {
        long double lo = 0, hi = 0;
        for (int i = 3; i < n + 6; ++i) {
          const long double s = table.s[i], t = table.t[i];
          const long double d = net[i][c] - (s * net[0][c] + t * net[1][c] + (1 - s - t) * net[2][c]);
          lo += std::min(d * table.deviationMax[i], d * table.deviationMin[i]);
          hi += std::max(d * table.deviationMax[i], d * table.deviationMin[i]);
        }
        const long double a1 = net[1][c] - net[0][c];
        const long double a2 = (net[2][c] - net[0][c] - table.domainU[2] * a1) / table.domainV[2];
        lo += std::min(a1 * table.planarMin[0], a1 * table.planarMax[0]) +
              std::min(a2 * table.planarMin[1], a2 * table.planarMax[1]);
        hi += std::max(a1 * table.planarMin[0], a1 * table.planarMax[0]) +
              std::max(a2 * table.planarMin[1], a2 * table.planarMax[1]);
        // s_i, t_i are rounded to double in the table, so allow their 1e-16-level effect.
        EXPECT_LE(bound.component[c].lo, static_cast<double>(lo) + 1e-14);
        EXPECT_GE(bound.component[c].hi, static_cast<double>(hi) - 1e-14);
        // ... and the rounding term is a relative 1e-11 at most.
        const double size = 1.0 + std::fabs(static_cast<double>(lo)) + std::fabs(static_cast<double>(hi));
        EXPECT_NEAR(bound.component[c].lo, static_cast<double>(lo), 1e-11 * size);
        EXPECT_NEAR(bound.component[c].hi, static_cast<double>(hi), 1e-11 * size);
      }
    }
  }
}

glm::dmat3 randomRotation(std::mt19937& rng) {
  std::normal_distribution<double> normal;
  const Vec3d a = glm::normalize(Vec3d(normal(rng), normal(rng), normal(rng)));
  Vec3d b = Vec3d(normal(rng), normal(rng), normal(rng));
  b = glm::normalize(b - glm::dot(a, b) * a);
  return glm::dmat3(a, b, glm::cross(a, b));
}

TEST(Estimator, InvarianceUnderTranslationsAxisSymmetriesAndFrameRotations) {
  std::mt19937 rng(3);
  for (const int n : kValences) {
    const SyntheticTable synthetic(n, true);
    const ValenceTable& table = synthetic.table;
    for (int trial = 0; trial < 30; ++trial) {
      const std::vector<Vec3d> net = randomNet(n + 6, rng, 1.0);
      const double signedNorm = boundPatch(table, net.data()).norm;
      const double frameNorm = boundPatch(table, net.data(), Estimator::SignedFrame).norm;
      // Translation: every estimator; only rounding of the shifted coordinates changes.
      std::vector<Vec3d> moved(net);
      for (Vec3d& p : moved) p += Vec3d(10.0, -20.0, 30.0);
      EXPECT_NEAR(boundPatch(table, moved.data()).norm, signedNorm, 1e-12);
      EXPECT_NEAR(boundPatch(table, moved.data(), Estimator::SignedFrame).norm, frameNorm, 1e-12);
      // Axis permutation with sign flips (the symmetries of the per-axis box): Signed.
      std::vector<Vec3d> permuted(net);
      for (Vec3d& p : permuted) p = Vec3d(-p.z, p.x, -p.y);
      EXPECT_NEAR(boundPatch(table, permuted.data()).norm, signedNorm, 1e-13);
      // Any rotation: the frame estimator is invariant (the frame turns with the net).
      const glm::dmat3 rotation = randomRotation(rng);
      std::vector<Vec3d> rotated(net);
      for (Vec3d& p : rotated) p = rotation * p;
      EXPECT_NEAR(boundPatch(table, rotated.data(), Estimator::SignedFrame).norm, frameNorm,
                  1e-12);
    }
  }
}

TEST(Estimator, SignedIsInsidePaper) {
  std::mt19937 rng(5);
  for (const int n : kValences) {
    const SyntheticTable synthetic(n, false);
    for (int trial = 0; trial < 50; ++trial) {
      const std::vector<Vec3d> net = randomNet(n + 6, rng, 0.5);
      const PatchBound s = boundPatch(synthetic.table, net.data(), Estimator::Signed);
      const PatchBound p = boundPatch(synthetic.table, net.data(), Estimator::Paper);
      EXPECT_LE(s.norm, p.norm);
      for (int c = 0; c < 3; ++c) {
        EXPECT_LE(p.component[c].lo, s.component[c].lo);
        EXPECT_GE(p.component[c].hi, s.component[c].hi);
        EXPECT_LE(s.component[c].lo, 0.0);  // the error is 0 at the corners
        EXPECT_GE(s.component[c].hi, 0.0);
      }
    }
  }
}

TEST(Estimator, FourAtOnceEqualFourCalls) {
  // boundPatches4 (the refiner's path for the four children of a patch) must give bit for
  // bit what boundPatch gives, for the generated tables of every valence (mixed in one
  // call, as child 0 of an extraordinary patch has valence n and the others 6), both
  // layouts and every estimator, and for a table that is not a generated one.
  std::mt19937 rng(21);
  const SyntheticTable synthetic(5, true);
  for (const Parametrization param : {Parametrization::Exact, Parametrization::Uniform}) {
    std::vector<int> valences;  // the checked-in ones, and two computed on demand (no cached constants)
    for (int n = kMinValence; n <= kMaxTableValence; ++n) valences.push_back(n);
    for (int n : {kMaxTableValence + 1, kMaxValence}) valences.push_back(n);
    for (int n : valences) {
      for (const Estimator estimator : {Estimator::Signed, Estimator::Paper, Estimator::SignedFrame}) {
        const ValenceTable* table[4] = {findValenceTable(param, n), findValenceTable(param, 6),
                                        n % 7 == 0 ? &synthetic.table : findValenceTable(param, 6),
                                        findValenceTable(param, n)};
        std::vector<Vec3d> nets[4];
        const Vec3d* net[4];
        for (int k = 0; k < 4; ++k) {
          nets[k] = randomNet(table[k]->numControlPoints, rng, 0.01 + 0.1 * k);
          net[k] = nets[k].data();
        }
        PatchBound together[4];
        boundPatches4(table, net, estimator, together);
        for (int k = 0; k < 4; ++k) {
          const PatchBound single = boundPatch(*table[k], net[k], estimator);
          ASSERT_EQ(together[k].norm, single.norm) << "valence " << n << " net " << k;
          for (int c = 0; c < 3; ++c) {
            ASSERT_EQ(together[k].component[c].lo, single.component[c].lo);
            ASSERT_EQ(together[k].component[c].hi, single.component[c].hi);
          }
        }
      }
    }
  }
}

TEST(Estimator, BatchEqualsOneByOne) {
  // boundPatches (many nets of one table in one loop) must give bit for bit what boundPatch
  // gives: every valence with stored constants, two computed on demand (none stored), a
  // table that is not a generated one, both layouts, every estimator; strides above the
  // net size, and counts 0, 1 and more (the refiner's 4 among them).
  std::mt19937 rng(22);
  const SyntheticTable synthetic(5, true);
  for (const Parametrization param : {Parametrization::Exact, Parametrization::Uniform}) {
    std::vector<const ValenceTable*> tables{&synthetic.table};
    for (int n = kMinValence; n <= kMaxTableValence; ++n) tables.push_back(findValenceTable(param, n));
    for (int n : {kMaxTableValence + 1, kMaxValence}) tables.push_back(findValenceTable(param, n));
    for (const ValenceTable* table : tables) {
      const int m = table->numControlPoints;
      for (const Estimator estimator : {Estimator::Signed, Estimator::Paper, Estimator::SignedFrame}) {
        for (const std::size_t count : {std::size_t{0}, std::size_t{1}, std::size_t{4}, std::size_t{9}}) {
          const std::size_t stride = static_cast<std::size_t>(m) + count % 3;
          std::vector<Vec3d> nets(std::max<std::size_t>(count * stride, 1));
          for (std::size_t b = 0; b < count; ++b) {
            const std::vector<Vec3d> net = randomNet(m, rng, 0.01 + 0.05 * static_cast<double>(b));
            std::copy(net.begin(), net.end(), nets.begin() + static_cast<std::ptrdiff_t>(b * stride));
          }
          std::vector<PatchBound> batch(count + 1);
          batch[count].norm = -1.0;  // must stay untouched
          boundPatches(*table, nets.data(), stride, count, estimator, batch.data());
          ASSERT_EQ(batch[count].norm, -1.0) << "wrote past count";
          for (std::size_t b = 0; b < count; ++b) {
            const PatchBound single = boundPatch(*table, nets.data() + b * stride, estimator);
            ASSERT_EQ(batch[b].norm, single.norm) << "valence " << table->valence << " net " << b;
            for (int c = 0; c < 3; ++c) {
              ASSERT_EQ(batch[b].component[c].lo, single.component[c].lo);
              ASSERT_EQ(batch[b].component[c].hi, single.component[c].hi);
            }
          }
        }
      }
    }
  }
}

TEST(Estimator, DegenerateAndNonFiniteNetsGiveNoNaN) {
  for (const int n : {3, 6, 12}) {
    const SyntheticTable synthetic(n, true);
    const int m = n + 6;
    for (const Estimator estimator : {Estimator::Signed, Estimator::Paper, Estimator::SignedFrame}) {
      // All points equal: exactly representable zero error, a tiny bound.
      std::vector<Vec3d> same(m, Vec3d(0.3, -0.2, 7.0));
      const PatchBound zero = boundPatch(synthetic.table, same.data(), estimator);
      EXPECT_GE(zero.norm, 0.0);
      EXPECT_LE(zero.norm, 1e-250);
      // Collinear points (no frame): finite.
      std::vector<Vec3d> line(m);
      for (int i = 0; i < m; ++i) line[i] = Vec3d(i, 2.0 * i, -i);
      EXPECT_TRUE(std::isfinite(boundPatch(synthetic.table, line.data(), estimator).norm));
      // Huge, infinite and NaN coordinates: +inf or finite, never NaN.
      for (const double bad : {1e300, kInfinity, -kInfinity, std::nan("")}) {
        std::vector<Vec3d> net(m, Vec3d(0.0));
        for (int i = 0; i < m; ++i) net[i] = Vec3d(0.1 * i, 0.2, 0.0);
        net[n + 2] = Vec3d(bad, 0.0, 1.0);
        const PatchBound bound = boundPatch(synthetic.table, net.data(), estimator);
        EXPECT_FALSE(std::isnan(bound.norm)) << bad;
        for (const Interval& c : bound.component) {
          EXPECT_FALSE(std::isnan(c.lo));
          EXPECT_FALSE(std::isnan(c.hi));
        }
        if (!std::isfinite(bad)) {
          EXPECT_EQ(bound.norm, kInfinity);
        }
      }
    }
  }
}

TEST(Estimator, ComparisonMeasures) {
  std::mt19937 rng(9);
  for (const int n : kValences) {
    // v-error of a planar net: zero at v0 for every layout (symmetric ring), and zero at
    // v1, v2 exactly when k_n is the exact one (PAPER.md: that is how k_n is defined).
    for (const bool exact : {true, false}) {
      const SyntheticTable synthetic(n, exact);
      glm::dmat3x2 linear(Vec2d(1.0, 0.0), Vec2d(0.0, 1.0), Vec2d(0.3, -0.2));
      const std::vector<Vec3d> net = planarNet(synthetic.table, linear, Vec3d(0.0));
      const double error = vertexError(n, net.data());
      if (exact || n == 6) {
        EXPECT_LE(error, 1e-14) << n;
      } else {
        EXPECT_GT(error, 1e-3) << n;
      }
    }
    // The box bound is the diagonal of the net's box (rounded up).
    const std::vector<Vec3d> net = randomNet(n + 6, rng, 1.0);
    Vec3d lo = net[0], hi = net[0];
    for (const Vec3d& p : net) {
      lo = glm::min(lo, p);
      hi = glm::max(hi, p);
    }
    const double box = boxBound(net.data(), n + 6);
    EXPECT_GE(box, glm::length(hi - lo));
    EXPECT_NEAR(box, glm::length(hi - lo), 1e-14);
  }
}

}  // namespace
}  // namespace loopbound::bounds
