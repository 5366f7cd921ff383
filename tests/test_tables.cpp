// Certified per-valence tables (bounds/tables.h, src/bounds/table_math.*): re-derivation of
// checked-in entries, soundness and tightness against an independent dense sampler
// (tests/table_sampler.h: plain mesh subdivision + limit masks), the layout and its k_n, the
// exact Bezier form of the regular patch against OpenSubdiv, and the lookup's range checks.
#include <gtest/gtest.h>

#include <climits>
#include <cmath>
#include <numbers>
#include <random>
#include <sstream>
#include <thread>
#include <vector>

#include <opensubdiv/far/patchMap.h>
#include <opensubdiv/far/patchTable.h>
#include <opensubdiv/far/patchTableFactory.h>
#include <opensubdiv/far/topologyDescriptor.h>
#include <opensubdiv/far/topologyRefinerFactory.h>

#include "bounds/table_math.h"
#include "loopbound/bounds/tables.h"
#include "loopbound/subdiv/loop_rules.h"
#include "table_sampler.h"

namespace {

using loopbound::Interval;
using loopbound::bounds::findValenceTable;
using loopbound::bounds::kMaxTableValence;
using loopbound::bounds::kMaxValence;
using loopbound::bounds::kMinValence;
using loopbound::bounds::Parametrization;
using loopbound::bounds::ValenceTable;
namespace detail = loopbound::bounds::detail;
namespace OSD = OpenSubdiv::Far;

constexpr Parametrization kParams[] = {Parametrization::Exact, Parametrization::Uniform};
constexpr int kRederivedValences[] = {3, 5, 6, 7, 12, 40};

double exactK(Parametrization param, int n) {
  if (param == Parametrization::Uniform) return 1.0;
  const double c = std::cos(std::numbers::pi / n);
  return (7.0 - 6.0 * c * c) / (1.0 + 2.0 * c * c);
}

/// The valences the table tests run over: every checked-in one, and three of those computed
/// on demand (the first, one in the middle, the last), which cost about 0.1 s each.
std::vector<int> testedValences() {
  std::vector<int> valences;
  for (int n = kMinValence; n <= kMaxTableValence; ++n) valences.push_back(n);
  for (int n : {kMaxTableValence + 1, 96, kMaxValence}) valences.push_back(n);
  return valences;
}

TEST(Tables, ValencesOutsideTheTableGiveNull) {
  for (Parametrization param : kParams) {
    for (int n : {INT_MIN, -1, 0, 1, 2, kMaxValence + 1, 1000, INT_MAX})
      EXPECT_EQ(findValenceTable(param, n), nullptr) << n;
    for (int n : testedValences()) {
      const ValenceTable* table = findValenceTable(param, n);
      ASSERT_NE(table, nullptr);
      EXPECT_EQ(table->valence, n);
      EXPECT_EQ(table->numControlPoints, n + 6);
      EXPECT_EQ(findValenceTable(param, n), table);  // cached: the same table every time
    }
    std::ostringstream os;
    EXPECT_FALSE(loopbound::bounds::printValenceTable(os, param, 2));
    EXPECT_FALSE(loopbound::bounds::printValenceTableJson(os, param, kMaxValence + 1));
    EXPECT_TRUE(os.str().empty());
  }
  EXPECT_NE(std::string(loopbound::bounds::tablesProvenance()).find("loopbound_gen_tables"),
            std::string::npos);
  EXPECT_NE(std::string(loopbound::bounds::tablesProvenance(kMaxTableValence + 1)).find("on demand"),
            std::string::npos);
}

// Above the checked-in range the library runs the generator's computation itself: the
// result must be exactly what the generator would write (so the checked-in valences, computed
// the same way now, equal their checked-in tables bit for bit), and concurrent first calls
// must all get the one table.
TEST(Tables, OnDemandTablesAreTheGeneratorsAndThreadSafe) {
  for (Parametrization param : kParams) {
    for (int n : {7, kMaxTableValence}) {
      const detail::ValenceBounds b = detail::computeValenceBounds(param, n);
      const ValenceTable& t = *findValenceTable(param, n);
      EXPECT_EQ(b.kNearest, t.k) << n;
      for (int i = 0; i < n + 6; ++i) {
        ASSERT_EQ(b.deviation[i].lo, t.deviationMin[i]) << n << " " << i;
        ASSERT_EQ(b.deviation[i].hi, t.deviationMax[i]) << n << " " << i;
        ASSERT_EQ(b.s[i], t.s[i]) << n << " " << i;
        ASSERT_EQ(b.t[i], t.t[i]) << n << " " << i;
      }
      EXPECT_EQ(b.planar[0].lo, t.planarMin[0]);
      EXPECT_EQ(b.planar[1].hi, t.planarMax[1]);
    }
  }
  std::vector<std::thread> threads;
  std::array<const ValenceTable*, 4> seen{};
  for (int k = 0; k < 4; ++k)
    threads.emplace_back([&seen, k] { seen[k] = findValenceTable(Parametrization::Uniform, 97); });
  for (std::thread& thread : threads) thread.join();
  for (int k = 1; k < 4; ++k) EXPECT_EQ(seen[k], seen[0]);
  const detail::ValenceBounds b = detail::computeValenceBounds(Parametrization::Uniform, 97);
  for (int i = 0; i < 97 + 6; ++i) ASSERT_EQ(b.deviation[i].hi, seen[0]->deviationMax[i]) << i;
}

TEST(Tables, LayoutFollowsTheConstruction) {
  // Straight from tables.h's words, in double.
  for (Parametrization param : kParams) {
    for (int n : testedValences()) {
      const ValenceTable& t = *findValenceTable(param, n);
      const double k = exactK(param, n);
      EXPECT_NEAR(t.k, k, 1e-14);
      auto at = [&](int i) { return std::array<double, 2>{t.domainU[i], t.domainV[i]}; };
      EXPECT_EQ(at(0)[0], 0.0);
      EXPECT_EQ(at(0)[1], 0.0);
      for (int m = 0; m < n; ++m) {
        const int i = loopbound::testing::sampleRingIndex(n, m);
        // the double argument 2 pi m / n carries up to 1.5 eps * 2 pi = 2e-15 of error
        EXPECT_NEAR(at(i)[0], std::cos(2 * std::numbers::pi * m / n), 4e-15) << n << " " << m;
        EXPECT_NEAR(at(i)[1], std::sin(2 * std::numbers::pi * m / n), 4e-15) << n << " " << m;
      }
      const auto v1 = at(1), v2 = at(2);
      const std::array<double, 2> v4{(1 + k) * v1[0], (1 + k) * v1[1]};
      const std::array<double, 2> v6{(1 + k) * v2[0], (1 + k) * v2[1]};
      const std::array<double, 2> v5{0.5 * (v4[0] + v6[0]), 0.5 * (v4[1] + v6[1])};
      const double dot = v5[0] * v2[0] + v5[1] * v2[1];
      const std::array<double, 2> v3{v5[0], -v5[1]}, v7{2 * dot * v2[0] - v5[0], 2 * dot * v2[1] - v5[1]};
      const std::array<std::array<double, 2>, 5> outer{v3, v4, v5, v6, v7};
      for (int i = 3; i <= 7; ++i) {
        EXPECT_NEAR(at(i)[0], outer[i - 3][0], 1e-14) << n << " v" << i;
        EXPECT_NEAR(at(i)[1], outer[i - 3][1], 1e-14) << n << " v" << i;
      }
      // s, t reproduce v_i: v_i = s v0 + t v1 + (1 - s - t) v2.
      for (int i = 0; i < n + 6; ++i) {
        const double s = t.s[i], tt = t.t[i];
        EXPECT_NEAR(s * at(0)[0] + tt * v1[0] + (1 - s - tt) * v2[0], at(i)[0], 1e-13);
        EXPECT_NEAR(s * at(0)[1] + tt * v1[1] + (1 - s - tt) * v2[1], at(i)[1], 1e-13);
      }
    }
  }
}

TEST(Tables, KnValuesFromPaper) {
  EXPECT_NEAR(exactK(Parametrization::Exact, 3), 11.0 / 3.0, 1e-14);
  EXPECT_NEAR(findValenceTable(Parametrization::Exact, 3)->k, 11.0 / 3.0, 1e-14);
  EXPECT_NEAR(findValenceTable(Parametrization::Exact, 4)->k, 2.0, 1e-14);
  EXPECT_NEAR(findValenceTable(Parametrization::Exact, 5)->k, 1.3308, 1e-4);
  EXPECT_NEAR(findValenceTable(Parametrization::Exact, 6)->k, 1.0, 1e-14);
  EXPECT_NEAR(findValenceTable(Parametrization::Exact, 7)->k, 0.8117, 1e-4);
  EXPECT_NEAR(findValenceTable(Parametrization::Exact, 12)->k, 0.4892, 1e-4);
  const Interval k3 = detail::layoutK(Parametrization::Exact, 3);
  EXPECT_TRUE(k3.lo <= 11.0 / 3.0 && 11.0 / 3.0 <= k3.hi);
  EXPECT_LT(k3.width(), 1e-14);
}

// With the exact k_n the limit points of the planar net at v0, v1, v2 are v0, v1, v2 (the
// condition k_n is derived from); with k = 1 they are not (n != 6).
TEST(Tables, ExactKMakesTheCornersInterpolate) {
  for (int n : testedValences()) {
    for (Parametrization param : kParams) {
      const ValenceTable& t = *findValenceTable(param, n);
      const auto v1Limit = [&](const double* coordinate) {
        const auto mask = loopbound::loop::interiorLimitMask(6);
        const int ring[6] = {0, loopbound::testing::sampleRingIndex(n, n - 1), 3, 4, 5, 2};
        double sum = 0;
        for (int r : ring) sum += coordinate[r];
        return mask.center * coordinate[1] + mask.ring * sum;
      };
      const double du = v1Limit(t.domainU) - t.domainU[1];
      const double dv = v1Limit(t.domainV) - t.domainV[1];
      if (param == Parametrization::Exact || n == 6) {
        EXPECT_NEAR(du, 0.0, 1e-14) << n;
        EXPECT_NEAR(dv, 0.0, 1e-14) << n;
      } else {
        EXPECT_GT(std::hypot(du, dv), 1e-4) << n;
      }
    }
  }
}

// The image of the edge v1v2 under p is curved for n != 6 (PAPER.md): outward for n < 6,
// inward for n > 6, measured in units of the triangle's height over v1v2.
TEST(Tables, PlanarMapBendsTheFarEdge) {
  for (int n : {3, 4, 5, 6, 7, 16}) {
    const ValenceTable& t = *findValenceTable(Parametrization::Exact, n);
    const auto samples = loopbound::testing::samplePatch(t, 5);
    const double v1[2] = {t.domainU[1], t.domainV[1]}, v2[2] = {t.domainU[2], t.domainV[2]};
    // outward unit normal of v1v2 (away from v0) and the height of v0 over it
    double nx = v2[1] - v1[1], ny = v1[0] - v2[0];
    const double len = std::hypot(nx, ny);
    nx /= len;
    ny /= len;
    const double height = nx * v1[0] + ny * v1[1];
    double extreme = 0.0;
    for (std::size_t s = 0; s < samples.parameter.size(); ++s) {
      const auto& p = samples.parameter[s];
      if (p[0] + p[1] != 1.0) continue;  // on the edge v1v2
      const double u = samples.values[s * samples.columns + n + 6];
      const double v = samples.values[s * samples.columns + n + 7];
      const double offset = (nx * u + ny * v - height) / height;
      if (std::fabs(offset) > std::fabs(extreme)) extreme = offset;
    }
    std::printf("n = %2d: largest offset of p(edge v1v2) from the edge: %+.4f heights\n", n, extreme);
    if (n < 6) {
      EXPECT_GT(extreme, 0.02) << n;
    } else if (n == 6) {
      EXPECT_NEAR(extreme, 0.0, 1e-13);
    } else {
      EXPECT_LT(extreme, -0.01) << n;
    }
  }
}

TEST(Tables, LoopWeightEnclosuresContainTheRules) {
  for (int n = 3; n <= kMaxValence; ++n) {
    const detail::LoopWeights w = detail::loopWeights(n);
    const auto vertex = loopbound::loop::interiorVertexMask(n);
    const auto limit = loopbound::loop::interiorLimitMask(n);
    // loop_rules.h rounds in double; the enclosures are of the exact weights.
    EXPECT_LT(w.vertexRing.width(), 1e-15);
    EXPECT_NEAR(0.5 * (w.vertexRing.lo + w.vertexRing.hi), vertex.ring, 1e-16) << n;
    EXPECT_NEAR(0.5 * (w.vertexCenter.lo + w.vertexCenter.hi), vertex.center, 1e-15) << n;
    EXPECT_NEAR(0.5 * (w.limitRing.lo + w.limitRing.hi), limit.ring, 1e-16) << n;
    EXPECT_NEAR(0.5 * (w.limitCenter.lo + w.limitCenter.hi), limit.center, 1e-15) << n;
    // nonnegative weights: the convex-hull argument for the tail needs them
    EXPECT_GT(w.vertexCenter.lo, 0.0);
    EXPECT_GT(w.vertexRing.lo, 0.0);
  }
}

// ---- Bezier form of the regular patch against OpenSubdiv --------------------------------------

TEST(Tables, BoxSplineBezierFormMatchesOpenSubdiv) {
  // A regular torus: vertex (i, j) at lattice position i e1 + j e2, e1 = (1, 0),
  // e2 = (-1/2, sqrt(3)/2), faces (i,j),(i+1,j),(i+1,j+1) and (i,j),(i+1,j+1),(i,j+1).
  constexpr int kSize = 8;
  auto id = [](int i, int j) { return ((i % kSize + kSize) % kSize) * kSize + (j % kSize + kSize) % kSize; };
  std::vector<int> vertsPerFace, indices;
  for (int i = 0; i < kSize; ++i)
    for (int j = 0; j < kSize; ++j) {
      for (int v : {id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j), id(i + 1, j + 1), id(i, j + 1)})
        indices.push_back(v);
      vertsPerFace.push_back(3);
      vertsPerFace.push_back(3);
    }
  OSD::TopologyDescriptor descriptor;
  descriptor.numVertices = kSize * kSize;
  descriptor.numFaces = static_cast<int>(vertsPerFace.size());
  descriptor.numVertsPerFace = vertsPerFace.data();
  descriptor.vertIndicesPerFace = indices.data();
  using Factory = OSD::TopologyRefinerFactory<OSD::TopologyDescriptor>;
  std::unique_ptr<OSD::TopologyRefiner> refiner(Factory::Create(
      descriptor, Factory::Options(OpenSubdiv::Sdc::SCHEME_LOOP, OpenSubdiv::Sdc::Options())));
  ASSERT_TRUE(refiner);
  refiner->RefineAdaptive(OSD::TopologyRefiner::AdaptiveOptions(0));
  OSD::PatchTableFactory::Options options;
  std::unique_ptr<OSD::PatchTable> patches(OSD::PatchTableFactory::Create(*refiner, options));
  ASSERT_TRUE(patches);
  OSD::PatchMap map(*patches);
  // Face 0 = (0,0), (1,0), (1,1): positions (0,0), (1,0), (1/2, sqrt3/2) = the n = 6 layout's
  // v0, v1, v2. Our net order as lattice coordinates (tables.h, n = 6).
  const int net[12][2] = {{0, 0}, {1, 0}, {1, 1}, {1, -1}, {2, 0}, {2, 1},
                          {2, 2}, {1, 2}, {0, 1}, {-1, 0}, {-1, -1}, {0, -1}};
  const auto& bezier = detail::boxSplineBezier();
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  for (int trial = 0; trial < 50; ++trial) {
    double u = uniform(rng), v = uniform(rng);
    if (u + v > 1) {
      u = 1 - u;
      v = 1 - v;
    }
    const OSD::PatchTable::PatchHandle* handle = map.FindPatch(0, u, v);
    ASSERT_NE(handle, nullptr);
    const auto cvs = patches->GetPatchVertices(*handle);
    ASSERT_EQ(cvs.size(), 12);
    double weights[12];
    patches->EvaluateBasis(*handle, u, v, weights);
    // OpenSubdiv's (u, v) on a triangle: corner 1 at (1, 0), corner 2 at (0, 1).
    const std::array<double, 3> bary{1 - u - v, u, v};
    for (int m = 0; m < 12; ++m) {
      detail::BezierNet coefficients;
      for (int r = 0; r < detail::kBezierCoefficients; ++r)
        coefficients[r] = detail::divide(static_cast<double>(bezier.numerator[r][m]),
                                         static_cast<double>(bezier.denominator));
      const Interval ours = detail::evaluateBezier(coefficients, bary);
      double theirs = 0.0;
      for (int c = 0; c < 12; ++c)
        if (cvs[c] == id(net[m][0], net[m][1])) theirs += weights[c];
      EXPECT_NEAR(0.5 * (ours.lo + ours.hi), theirs, 1e-14) << "point " << m << " at " << u << "," << v;
    }
  }
}

TEST(Tables, BezierSplitReproducesTheSameQuartic) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  detail::BezierNet net;
  for (auto& c : net) c = uniform(rng);
  const auto children = detail::splitBezier(net);
  // child k of the midpoint split (patch.h convention) maps its barycentrics to the parent's
  const std::array<std::array<std::array<double, 3>, 3>, 4> corners = {{
      {{{1, 0, 0}, {0.5, 0.5, 0}, {0.5, 0, 0.5}}},
      {{{0.5, 0.5, 0}, {0, 1, 0}, {0, 0.5, 0.5}}},
      {{{0.5, 0, 0.5}, {0, 0.5, 0.5}, {0, 0, 1}}},
      {{{0, 0.5, 0.5}, {0.5, 0, 0.5}, {0.5, 0.5, 0}}}}};
  for (int k = 0; k < 4; ++k) {
    for (int trial = 0; trial < 10; ++trial) {
      double a = 0.5 * (uniform(rng) + 1), b = 0.5 * (uniform(rng) + 1);
      if (a + b > 1) { a = 1 - a; b = 1 - b; }
      const std::array<double, 3> local{1 - a - b, a, b};
      std::array<double, 3> global{};
      for (int c = 0; c < 3; ++c)
        for (int d = 0; d < 3; ++d) global[d] += local[c] * corners[k][c][d];
      const Interval x = detail::evaluateBezier(children[k], local);
      const Interval y = detail::evaluateBezier(net, global);
      EXPECT_NEAR(x.lo, y.lo, 1e-14);
    }
  }
}

// ---- the tables themselves ---------------------------------------------------------------------

TEST(Tables, RegularPlanarTermIsExactlyZeroByLinearPrecision) {
  // For n = 6 the stored layout is an exact lattice and the box spline reproduces it, so
  // p - P vanishes identically and the tables say [0, 0] (the estimator then skips it).
  for (Parametrization param : kParams) {
    const ValenceTable& t = *findValenceTable(param, 6);
    const std::vector<double> u(t.domainU, t.domainU + 12), v(t.domainV, t.domainV + 12);
    EXPECT_TRUE(detail::regularPlanarTermVanishes(u, v));
    for (int c = 0; c < 2; ++c) {
      EXPECT_EQ(t.planarMin[c], 0.0);
      EXPECT_EQ(t.planarMax[c], 0.0);
    }
    // The check can fail: a point one ulp off the lattice, and two points swapped (still
    // lattice points, but no longer the box spline's: linear precision breaks).
    std::vector<double> off = v;
    off[5] = std::nextafter(off[5], 10.0);
    EXPECT_FALSE(detail::regularPlanarTermVanishes(u, off));
    std::vector<double> su = u, sv = v;
    std::swap(su[4], su[9]);
    std::swap(sv[4], sv[9]);
    EXPECT_FALSE(detail::regularPlanarTermVanishes(su, sv));
    // Other valences keep a real planar term.
    const ValenceTable& t7 = *findValenceTable(param, 7);
    EXPECT_GT(t7.planarMax[0] - t7.planarMin[0], 1e-3);
  }
}

TEST(Tables, RederivedValencesMatchTheCheckedInTables) {
  for (Parametrization param : kParams) {
    for (int n : kRederivedValences) {
      const ValenceTable& table = *findValenceTable(param, n);
      const detail::ValenceBounds b = detail::computeValenceBounds(param, n);
      EXPECT_EQ(table.k, b.kNearest);
      for (int i = 0; i < n + 6; ++i) {
        EXPECT_EQ(table.domainU[i], b.domainU[i]);
        EXPECT_EQ(table.domainV[i], b.domainV[i]);
        EXPECT_EQ(table.s[i], b.s[i]);
        EXPECT_EQ(table.t[i], b.t[i]);
        // the generator is deterministic; allow only last-bit differences between compilers
        EXPECT_NEAR(table.deviationMax[i], b.deviation[i].hi, 1e-15) << n << " " << i;
        EXPECT_NEAR(table.deviationMin[i], b.deviation[i].lo, 1e-15) << n << " " << i;
      }
      for (int c = 0; c < 2; ++c) {
        EXPECT_NEAR(table.planarMin[c], b.planar[c].lo, 1e-15);
        EXPECT_NEAR(table.planarMax[c], b.planar[c].hi, 1e-15);
      }
      EXPECT_LT(b.maxCoefficientWidth, 1e-11);  // rounding growth is negligible
    }
  }
}

// Soundness and tightness against the independent dense sampler (level-7 dyadic points).
TEST(Tables, CertifiedEnclosesSampledAndIsTight) {
  for (Parametrization param : kParams) {
    for (int n : kRederivedValences) {
      const ValenceTable& t = *findValenceTable(param, n);
      const auto samples = loopbound::testing::samplePatch(t, 7);
      double worst = 0.0;
      for (int i = 0; i < n + 6; ++i) {
        const auto [lo, hi] = loopbound::testing::sampledRange(samples, i);
        EXPECT_GE(t.deviationMax[i], hi) << n << " i = " << i;
        EXPECT_LE(t.deviationMin[i], lo) << n << " i = " << i;
        const double ratio = (t.deviationMax[i] - t.deviationMin[i]) / (hi - lo);
        EXPECT_LE(ratio, 1.02) << n << " i = " << i;
        worst = std::max(worst, ratio);
      }
      for (int c = 0; c < 2; ++c) {
        const auto [lo, hi] = loopbound::testing::sampledRange(samples, n + 6 + c);
        if (n == 6) {
          // p is affine, so p - P is exactly 0 (RegularPlanarTermIsExactlyZeroByLinearPrecision
          // proves it in integers) and the table says [0, 0]; the sampler's double values of
          // it are its own rounding, a few ulps of the unit-sized domain coordinates.
          EXPECT_EQ(t.planarMin[c], 0.0);
          EXPECT_EQ(t.planarMax[c], 0.0);
          EXPECT_LT(std::max(-lo, hi), 1e-14) << "the sampler's p - P is not rounding noise";
        } else {
          EXPECT_GE(t.planarMax[c], hi) << n;
          EXPECT_LE(t.planarMin[c], lo) << n;
          EXPECT_LE((t.planarMax[c] - t.planarMin[c]) / (hi - lo), 1.02) << n;
        }
      }
      std::printf("%s n = %2d: worst certified/sampled width %.5f (%zu samples)\n",
                  loopbound::bounds::parametrizationName(param), n, worst,
                  samples.parameter.size());
    }
  }
}

// The on-demand tables (above kMaxTableValence) hold the same guarantees as the checked-in
// ones: they contain the sampled limit values, and are within 2% of their width. High
// valences need denser samples to find the true extremes (the corner rings shrink only by
// the subdominant eigenvalue, 5/8 at most), hence level 8 here.
TEST(Tables, OnDemandTablesEncloseSampledAndAreTight) {
  for (Parametrization param : kParams) {
    for (int n : {kMaxTableValence + 1, kMaxValence}) {
      const ValenceTable& t = *findValenceTable(param, n);
      const auto samples = loopbound::testing::samplePatch(t, 8);
      double worst = 0.0;
      for (int i = 0; i < n + 6 + 2; ++i) {
        const auto [lo, hi] = loopbound::testing::sampledRange(samples, i);
        const double tableMax = i < n + 6 ? t.deviationMax[i] : t.planarMax[i - n - 6];
        const double tableMin = i < n + 6 ? t.deviationMin[i] : t.planarMin[i - n - 6];
        EXPECT_GE(tableMax, hi) << n << " i = " << i;
        EXPECT_LE(tableMin, lo) << n << " i = " << i;
        worst = std::max(worst, (tableMax - tableMin) / (hi - lo));
      }
      EXPECT_LE(worst, 1.02) << n;
      std::printf("on demand, %s n = %3d: worst certified/sampled width %.5f\n",
                  loopbound::bounds::parametrizationName(param), n, worst);
    }
  }
}

TEST(Tables, RegularPatchKnownValues) {
  const ValenceTable& t = *findValenceTable(Parametrization::Exact, 6);
  // v4-type points (distance 2 along a lattice axis): max 0, min -0.039370..;
  // v5-type (across an edge): 5/96 and -5/192, width 0.078125 (5/64).
  for (int i : {3, 4, 6, 7, 9, 10}) {
    EXPECT_GE(t.deviationMax[i] - t.deviationMin[i], 0.039368) << i;
    EXPECT_LE(t.deviationMax[i] - t.deviationMin[i], 0.0393709 * 1.02) << i;
    EXPECT_NEAR(t.deviationMax[i], 0.0, 1e-12) << i;
  }
  for (int i : {5, 8, 11}) {
    EXPECT_GE(t.deviationMax[i], 5.0 / 96.0) << i;
    EXPECT_LE(t.deviationMin[i], -5.0 / 192.0) << i;
    EXPECT_LE(t.deviationMax[i] - t.deviationMin[i], 0.078125 * 1.02) << i;
  }
  // The generic ring route (treating n = 6 like any valence) agrees with the one-piece form:
  // a check of all four child stencils and of the tail.
  detail::TableSettings ring;
  ring.regularAsOnePiece = false;
  const detail::ValenceBounds b = detail::computeValenceBounds(Parametrization::Exact, 6, ring);
  for (int i = 0; i < 12; ++i) {
    const double width = t.deviationMax[i] - t.deviationMin[i];
    EXPECT_NEAR(b.deviation[i].hi, t.deviationMax[i], 2e-3 * width) << i;
    EXPECT_NEAR(b.deviation[i].lo, t.deviationMin[i], 2e-3 * width) << i;
  }
}

TEST(Tables, MirrorSymmetricLayoutGivesMirrorSymmetricBounds) {
  for (Parametrization param : kParams) {
    for (int n : {3, 5, 8, 13, 64}) {
      const ValenceTable& t = *findValenceTable(param, n);
      // the reflection across the bisector of v1, v2: v1 <-> v2, v3 <-> v7, v4 <-> v6,
      // ring m <-> 1 - m
      std::vector<int> mirror(n + 6);
      mirror[0] = 0;
      mirror[3] = 7, mirror[7] = 3, mirror[4] = 6, mirror[6] = 4, mirror[5] = 5;
      for (int m = 0; m < n; ++m)
        mirror[loopbound::testing::sampleRingIndex(n, m)] = loopbound::testing::sampleRingIndex(n, 1 - m);
      for (int i = 0; i < n + 6; ++i) {
        const int j = mirror[i];
        const double width = t.deviationMax[i] - t.deviationMin[i];
        EXPECT_NEAR(t.deviationMax[i], t.deviationMax[j], 1.5e-3 * width) << n << " " << i;
        EXPECT_NEAR(t.deviationMin[i], t.deviationMin[j], 1.5e-3 * width) << n << " " << i;
      }
    }
  }
}

// b_i are functions of the parameter triangle alone (the Loop limit of the unit nets): the
// layout only enters s_i, t_i and the planar term. So both parametrizations share deviations.
TEST(Tables, DeviationsDoNotDependOnTheLayout) {
  for (int n : testedValences()) {
    const ValenceTable& exact = *findValenceTable(Parametrization::Exact, n);
    const ValenceTable& uniform = *findValenceTable(Parametrization::Uniform, n);
    for (int i = 0; i < n + 6; ++i) {
      EXPECT_EQ(exact.deviationMax[i], uniform.deviationMax[i]) << n << " " << i;
      EXPECT_EQ(exact.deviationMin[i], uniform.deviationMin[i]) << n << " " << i;
    }
    if (n != 6) {
      EXPECT_NE(exact.planarMax[0], uniform.planarMax[0]) << n;
    }
  }
}

TEST(Tables, PrintersShowTheTable) {
  std::ostringstream text, json;
  ASSERT_TRUE(loopbound::bounds::printValenceTable(text, Parametrization::Exact, 5));
  ASSERT_TRUE(loopbound::bounds::printValenceTableJson(json, Parametrization::Uniform, 7));
  EXPECT_NE(text.str().find("valence 5"), std::string::npos);
  EXPECT_NE(text.str().find("planar term"), std::string::npos);
  EXPECT_NE(json.str().find("\"valence\": 7"), std::string::npos);
  EXPECT_NE(json.str().find("\"param\": \"uniform\""), std::string::npos);
  EXPECT_NE(json.str().find("\"planar_max\""), std::string::npos);
}

}  // namespace
