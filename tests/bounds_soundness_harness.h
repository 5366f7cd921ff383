// The soundness proof of the patch bounds (issue 3), shared by test_bounds_soundness and
// test_bounds_soundness_shared. For every patch of a closed mesh at levels 1..L (level 1:
// extractPatch on Far's level 1; deeper: PatchStencils::childNet), the limit surface is
// sampled with OpenSubdiv Bfr (approximation level 10) at every point of a dyadic
// barycentric grid of the base face that lies in the patch's parameter triangle; the base
// face's parameters of the patch corners are tracked through Far's child relations (level 1)
// and the child convention of patch.h (deeper). Each sample checks
//     |x(sample) - T(sample)| <= bound.norm   and   (x - T)_c in bound.component[c],
// T the linear triangle through the patch's three limit corners (cornerLimit).
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "bounds_test_util.h"
#include "loopbound/bounds/estimator.h"
#include "loopbound/bounds/patch.h"
#include "loopbound/bounds/tables.h"
#include "loopbound/mesh/topology.h"

namespace loopbound::bounds::testing_soundness {

using TableLookup = std::function<const ValenceTable*(Parametrization, int)>;

/// One certified measure under test.
struct Measure {
  std::string name;
  Parametrization param;
  Estimator estimator;
  bool certified = true;       ///< false: expected to fail somewhere (reported, not asserted)
  bool dropPlanarTerm = false;  ///< the paper's bound without A (p - P)
  bool box = false;             ///< boxBound instead of boundPatch
};

struct MeasureStats {
  std::vector<double> ratio;  ///< per patch: max over samples of measured / bound
  long violations = 0;        ///< samples with measured > bound (norm or component)
  /// Samples beyond the bound by less than the reference's own rounding (1e-12 of the
  /// bounding-box diagonal: Bfr and T are evaluated in absolute coordinates, the bound is
  /// translation invariant, so exactly flat axis-aligned regions have bounds far below the
  /// reference's rounding). Reported, not counted as violations.
  long withinReferenceRounding = 0;
  double worstExcess = 0.0;  ///< largest amount by which such a sample exceeds its bound
  double worstRatio = 0.0;
  std::map<int, double> worstByValence;
  std::map<int, double> sumNormByValence;  ///< for comparing tightness between measures
};

struct Options {
  int maxLevel = 4;
  int gridLevel = 6;  ///< base-face grid 2^gridLevel; patches at level l see 2^(grid - l)
  int faceStride = 1;
  double relativeSlack = 0.0;  ///< only for sampled (non-certified) tables: rounding slack
};

struct Report {
  std::map<std::string, MeasureStats> stats;
  long patches = 0, samples = 0, skippedFaces = 0;
  std::map<int, long> patchesByValence;
  double worstVError = 0.0, worstVErrorRatio = 0.0;  ///< v-error vs measured (not a bound)

  /// Adds one mesh's report (the per-mesh printout happens before, the totals after).
  void merge(const Report& one) {
    patches += one.patches;
    samples += one.samples;
    skippedFaces += one.skippedFaces;
    worstVErrorRatio = std::max(worstVErrorRatio, one.worstVErrorRatio);
    for (const auto& [n, c] : one.patchesByValence) patchesByValence[n] += c;
    for (const auto& [key, s] : one.stats) {
      MeasureStats& t = stats[key];
      t.ratio.insert(t.ratio.end(), s.ratio.begin(), s.ratio.end());
      t.violations += s.violations;
      t.withinReferenceRounding += s.withinReferenceRounding;
      t.worstExcess = std::max(t.worstExcess, s.worstExcess);
      t.worstRatio = std::max(t.worstRatio, s.worstRatio);
      for (const auto& [n, w] : s.worstByValence) t.worstByValence[n] = std::max(t.worstByValence[n], w);
      for (const auto& [n, w] : s.sumNormByValence) t.sumNormByValence[n] += w;
    }
  }
};

class Harness {
 public:
  Harness(std::vector<Measure> measures, TableLookup lookup, Options options)
      : measures_(std::move(measures)), lookup_(std::move(lookup)), options_(options) {}

  /// Runs every patch of `base` (closed) through every measure; adds to `report`.
  void run(const std::string& name, const TriangleMesh& base, Report& report) {
    const testing::FarLevels levels = testing::refineWithFar(base, 1);
    const TriangleMesh& mesh1 = levels.meshes[1];
    Expected<MeshTopology> topology = MeshTopology::build(mesh1);
    ASSERT_TRUE(topology.ok()) << name;
    testing::BfrEvaluator bfr(base);
    const OpenSubdiv::Far::TopologyLevel& level0 = levels.refiner->GetLevel(0);
    Vec3d boxLo(kInfinity), boxHi(-kInfinity);
    for (const Vec3d& q : base.positions) {
      boxLo = glm::min(boxLo, q);
      boxHi = glm::max(boxHi, q);
    }
    referenceRounding_ = 1e-12 * glm::length(boxHi - boxLo);
    const int grid = 1 << options_.gridLevel;
    grid_ = grid;
    std::vector<Vec3d> samples;
    for (int f = 0; f < static_cast<int>(base.triangles.size()); f += options_.faceStride) {
      if (!bfr.setFace(f)) {
        ++report.skippedFaces;
        continue;
      }
      // Limit samples of the whole base face on the grid (i, j) = grid * (l1, l2).
      samples.assign(static_cast<std::size_t>((grid + 1) * (grid + 1)), Vec3d(0.0));
      for (int j = 0; j <= grid; ++j)
        for (int i = 0; i + j <= grid; ++i)
          samples[j * (grid + 1) + i] = bfr.evaluate(double(i) / grid, double(j) / grid);
      samples_ = &samples;
      // Base-face grid coordinates of the level-1 vertices of f (Far's child relations).
      const auto fv = level0.GetFaceVertices(f);
      const std::array<std::array<int, 2>, 3> corner = {{{0, 0}, {grid, 0}, {0, grid}}};
      std::map<Index, std::array<int, 2>> coords;
      for (int k = 0; k < 3; ++k) {
        coords[static_cast<Index>(level0.GetVertexChildVertex(fv[k]))] = corner[k];
        const int e = level0.FindEdge(fv[k], fv[(k + 1) % 3]);
        coords[static_cast<Index>(level0.GetEdgeChildVertex(e))] = {
            (corner[k][0] + corner[(k + 1) % 3][0]) / 2, (corner[k][1] + corner[(k + 1) % 3][1]) / 2};
      }
      const auto kids = level0.GetFaceChildFaces(f);
      for (int k = 0; k < kids.size(); ++k) {
        PatchIndices idx;
        const PatchStatus status = extractPatch(*topology, static_cast<Index>(kids[k]), idx);
        ASSERT_EQ(status, PatchStatus::Ok) << name << " level-1 face " << kids[k];
        const Triangle& t = mesh1.triangles[kids[k]];
        std::array<std::array<int, 2>, 3> p;
        for (int j = 0; j < 3; ++j) p[j] = coords.at(t[(idx.rotation + j) % 3]);
        std::vector<Vec3d> net;
        for (int i = 0; i < idx.numControlPoints(); ++i) net.push_back(mesh1.positions[idx.vertices[i]]);
        visit(1, idx.valence, net, p, report);
        if (::testing::Test::HasFatalFailure()) return;
      }
    }
    (void)name;
  }

 private:
  void visit(int level, int valence, const std::vector<Vec3d>& net,
             const std::array<std::array<int, 2>, 3>& p, Report& report) {
    const PatchStencils& stencils = PatchStencils::forValence(valence);
    ++report.patches;
    ++report.patchesByValence[valence];
    Vec3d limit[3];
    for (int j = 0; j < 3; ++j) limit[j] = stencils.cornerLimit(j, net.data());

    // Bounds of every measure.
    struct Computed {
      PatchBound bound;
      double ratio = 0.0;
      bool componentsValid = true;
    };
    std::vector<Computed> computed(measures_.size());
    for (std::size_t k = 0; k < measures_.size(); ++k) {
      const Measure& m = measures_[k];
      if (m.box) {
        computed[k].bound.norm = boxBound(net.data(), stencils.numControlPoints());
        computed[k].componentsValid = false;
        continue;
      }
      const ValenceTable* table = lookup_(m.param, valence);
      ASSERT_NE(table, nullptr) << "no table for valence " << valence;
      ValenceTable copy = *table;
      if (m.dropPlanarTerm) copy.planarMin[0] = copy.planarMin[1] = copy.planarMax[0] = copy.planarMax[1] = 0.0;
      computed[k].bound = boundPatch(copy, net.data(), m.estimator);
      computed[k].componentsValid = m.estimator != Estimator::SignedFrame;
    }

    // Samples: every base-grid point in the patch's parameter triangle.
    const int span = p[1][0] - p[0][0] != 0 || p[1][1] - p[0][1] != 0
                         ? std::max(std::abs(p[1][0] - p[0][0]), std::abs(p[1][1] - p[0][1]))
                         : 0;
    const int steps = span;  // grid points along a patch edge
    double worstMeasured = 0.0;
    for (int b = 0; b <= steps; ++b)
      for (int a = 0; a + b <= steps; ++a) {
        const int c0 = steps - a - b;
        const int gi = (c0 * p[0][0] + a * p[1][0] + b * p[2][0]) / steps;
        const int gj = (c0 * p[0][1] + a * p[1][1] + b * p[2][1]) / steps;
        const Vec3d x = (*samples_)[gj * (grid_ + 1) + gi];
        const double l0 = double(c0) / steps, l1 = double(a) / steps, l2 = double(b) / steps;
        const Vec3d triangle = l0 * limit[0] + l1 * limit[1] + l2 * limit[2];
        const Vec3d error = x - triangle;
        const double measured = glm::length(error);
        worstMeasured = std::max(worstMeasured, measured);
        ++report.samples;
        for (std::size_t k = 0; k < measures_.size(); ++k) {
          Computed& comp = computed[k];
          auto holds = [&](double slack) {
            bool ok = measured <= comp.bound.norm + slack;
            if (comp.componentsValid)
              for (int c = 0; c < 3; ++c)
                ok = ok && comp.bound.component[c].lo - slack <= error[c] &&
                     error[c] <= comp.bound.component[c].hi + slack;
            return ok;
          };
          const double slack = options_.relativeSlack * comp.bound.norm;
          if (!holds(slack)) {
            if (holds(slack + referenceRounding_)) {
              MeasureStats& st = report.stats[measures_[k].name];
              ++st.withinReferenceRounding;
              double excess = measured - comp.bound.norm;
              if (comp.componentsValid)
                for (int c = 0; c < 3; ++c)
                  excess = std::max({excess, comp.bound.component[c].lo - error[c],
                                     error[c] - comp.bound.component[c].hi});
              st.worstExcess = std::max(st.worstExcess, excess);
            }
            else
              ++report.stats[measures_[k].name].violations;
          }
          comp.ratio = std::max(comp.ratio, comp.bound.norm > 0 ? measured / comp.bound.norm
                                                                : (measured > 0 ? kInfinity : 0.0));
        }
      }
    for (std::size_t k = 0; k < measures_.size(); ++k) {
      MeasureStats& s = report.stats[measures_[k].name];
      s.ratio.push_back(computed[k].ratio);
      s.worstRatio = std::max(s.worstRatio, computed[k].ratio);
      s.worstByValence[valence] = std::max(s.worstByValence[valence], computed[k].ratio);
      s.sumNormByValence[valence] += computed[k].bound.norm;
    }
    // The v-error (not a bound): how it compares with the measured deviation.
    const double vError = vertexError(valence, net.data());
    report.worstVError = std::max(report.worstVError, vError);
    if (vError > 0) report.worstVErrorRatio = std::max(report.worstVErrorRatio, worstMeasured / vError);

    if (level >= options_.maxLevel) return;
    std::vector<Vec3d> child(std::max<std::size_t>(net.size(), kRegularControlPoints));
    auto mid = [](const std::array<int, 2>& u, const std::array<int, 2>& v) {
      return std::array<int, 2>{(u[0] + v[0]) / 2, (u[1] + v[1]) / 2};
    };
    const auto m01 = mid(p[0], p[1]), m12 = mid(p[1], p[2]), m20 = mid(p[2], p[0]);
    const std::array<std::array<std::array<int, 2>, 3>, 4> kids = {{{p[0], m01, m20},
                                                                    {m01, p[1], m12},
                                                                    {m20, m12, p[2]},
                                                                    {m12, m20, m01}}};
    for (int c = 0; c < 4; ++c) {
      stencils.childNet(c, net.data(), child.data());
      const int childValence = c == 0 ? valence : kRegularValence;
      std::vector<Vec3d> childNet(child.begin(), child.begin() + childValence + 6);
      visit(level + 1, childValence, childNet, kids[c], report);
    }
  }

  std::vector<Measure> measures_;
  TableLookup lookup_;
  Options options_;
  const std::vector<Vec3d>* samples_ = nullptr;
  int grid_ = 0;
  double referenceRounding_ = 0.0;
};

inline double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * (v.size() - 1))];
}

/// Prints the distribution of measured / bound per measure, and the per-valence worst.
inline void print(const Report& report, const std::vector<Measure>& measures) {
  std::printf("patches %ld, samples %ld, base faces skipped %ld\n", report.patches,
              report.samples, report.skippedFaces);
  std::printf("%-26s %10s %10s %10s %10s %12s %10s\n", "measure (measured/bound)", "min",
              "median", "p99", "max", "violations", "ref-round");
  for (const Measure& m : measures) {
    const MeasureStats& s = report.stats.at(m.name);
    std::printf("%-26s %10.4f %10.4f %10.4f %10.4f %12ld %10ld%s\n", m.name.c_str(),
                percentile(s.ratio, 0.0), percentile(s.ratio, 0.5), percentile(s.ratio, 0.99),
                s.worstRatio, s.violations, s.withinReferenceRounding,
                m.certified ? "" : "  (not certified)");
  }
  for (const Measure& m : measures)
    if (report.stats.at(m.name).withinReferenceRounding > 0)
      std::printf("%s: %ld samples exceed the bound by at most %.2e (reference rounding "
                  "allowance 1e-12 x diagonal)\n", m.name.c_str(),
                  report.stats.at(m.name).withinReferenceRounding, report.stats.at(m.name).worstExcess);
  std::printf("worst measured/bound per valence (patches):\n%-26s", "valence");
  for (const auto& [n, count] : report.patchesByValence) std::printf(" %7d", n);
  std::printf("\n%-26s", "patches");
  for (const auto& [n, count] : report.patchesByValence) std::printf(" %7ld", count);
  std::printf("\n");
  for (const Measure& m : measures) {
    std::printf("%-26s", m.name.c_str());
    for (const auto& [n, worst] : report.stats.at(m.name).worstByValence) std::printf(" %7.3f", worst);
    std::printf("\n");
  }
  std::printf("mean bound relative to %s per valence:\n", measures.front().name.c_str());
  for (const Measure& m : measures) {
    std::printf("%-26s", m.name.c_str());
    for (const auto& [n, sum] : report.stats.at(m.name).sumNormByValence)
      std::printf(" %7.3f", sum / report.stats.at(measures.front().name).sumNormByValence.at(n));
    std::printf("\n");
  }
  std::printf("v-error (NOT a bound): worst measured / v-error over patches = %.2f\n",
              report.worstVErrorRatio);
}

}  // namespace loopbound::bounds::testing_soundness
