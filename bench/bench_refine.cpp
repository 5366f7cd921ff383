// Whole adaptive refine path (bounds, tree, balance, crack-free pieces, limit vertices) in
// output triangles per second per core, against OpenSubdiv uniform refinement with limit
// projection (Far::TopologyRefiner + PrimvarRefinerReal<double> + Limit) in the same run, at
// the first uniform level whose *measured* error meets the same eps (the strongest honest
// baseline, issue 4). The measured error of uniform level L: the largest distance between
// exact limit points (Far limit positions at the dyadic points of level L + 2 of every input
// face) and the level-L limit mesh at the same parameters.
//
// Run: bench_refine [--no-table] [--benchmark_filter=...]. A table of triangle and time
// ratios (single-threaded, CPU time, each the fastest of kRepeats calls) is printed first
// (stderr); the Google Benchmark entries follow.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <array>
#include <cstdlib>
#include <ctime>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <glm/geometric.hpp>
#include <opensubdiv/far/primvarRefiner.h>
#include <opensubdiv/far/topologyDescriptor.h>
#include <opensubdiv/far/topologyRefinerFactory.h>

#include "loopbound/mesh/io.h"
#include "loopbound/mesh/validate.h"
#include "loopbound/refine/adaptive.h"
#include "loopbound/refine/tiles.h"
#include "loopbound/verify/osd_reference.h"

namespace {

using namespace loopbound;
namespace Far = OpenSubdiv::Far;
namespace Sdc = OpenSubdiv::Sdc;

struct Point {
  double x = 0, y = 0, z = 0;
  void Clear(void* = nullptr) { x = y = z = 0; }
  void AddWithWeight(const Point& p, double w) {
    x += w * p.x;
    y += w * p.y;
    z += w * p.z;
  }
};

struct BenchMesh {
  std::string name;
  TriangleMesh mesh;
  double diagonal = 0.0;
};

BenchMesh loadBenchMesh(const std::filesystem::path& p, bool& ok) {
  BenchMesh b;
  ok = false;
  if (!std::filesystem::exists(p)) return b;
  Expected<TriangleMesh> m = readMesh(p);
  if (!m || !validateMesh(*m)) return b;
  b.name = p.stem().string();
  b.mesh = std::move(*m);
  Vec3d lo(kInfinity), hi(-kInfinity);
  for (const Vec3d& x : b.mesh.positions) {
    lo = glm::min(lo, x);
    hi = glm::max(hi, x);
  }
  b.diagonal = glm::length(hi - lo);
  ok = true;
  return b;
}

/// Large scans (51k and 100k faces, most of them with two or more extraordinary corners, so
/// split once before bounding), for the build-once case only: FrameUpdate/face, .../nefertiti.
std::vector<BenchMesh>& largeMeshes() {
  static std::vector<BenchMesh> list = [] {
    std::vector<BenchMesh> out;
    for (const char* name : {"face.obj", "nefertiti.obj"}) {
      bool ok = false;
      BenchMesh b = loadBenchMesh(std::filesystem::path(LOOPBOUND_SHARED_DATA_DIR) / name, ok);
      if (ok) out.push_back(std::move(b));
    }
    return out;
  }();
  return list;
}

std::vector<BenchMesh>& meshes() {
  static std::vector<BenchMesh> list = [] {
    std::vector<BenchMesh> out;
    const std::vector<std::filesystem::path> paths = {
        std::filesystem::path(LOOPBOUND_DATA_DIR) / "demo.obj",
        std::filesystem::path(LOOPBOUND_SHARED_DATA_DIR) / "fuze.obj",
        std::filesystem::path(LOOPBOUND_SHARED_DATA_DIR) / "koala_600.obj",
        std::filesystem::path(LOOPBOUND_SHARED_DATA_DIR) / "bumpy.obj",
        // open meshes (boundaries, issue 5; no tags, so OpenSubdiv's default boundary rules)
        std::filesystem::path(LOOPBOUND_SHARED_DATA_DIR) / "suzanne.obj",
        std::filesystem::path(LOOPBOUND_SHARED_DATA_DIR) / "target.obj",
    };
    for (const auto& p : paths) {
      bool ok = false;
      BenchMesh b = loadBenchMesh(p, ok);
      if (!ok) continue;
      out.push_back(std::move(b));
    }
    return out;
  }();
  return list;
}

const double kEpsPercent[] = {0.5, 0.2, 0.1};

std::unique_ptr<Far::TopologyRefiner> makeOsdRefiner(const TriangleMesh& mesh, int level) {
  std::vector<int> counts(mesh.triangles.size(), 3);
  std::vector<int> indices;
  for (const Triangle& t : mesh.triangles) indices.insert(indices.end(), {int(t[0]), int(t[1]), int(t[2])});
  Far::TopologyDescriptor desc;
  desc.numVertices = static_cast<int>(mesh.positions.size());
  desc.numFaces = static_cast<int>(mesh.triangles.size());
  desc.numVertsPerFace = counts.data();
  desc.vertIndicesPerFace = indices.data();
  Sdc::Options sdc;
  sdc.SetVtxBoundaryInterpolation(Sdc::Options::VTX_BOUNDARY_EDGE_ONLY);
  using Factory = Far::TopologyRefinerFactory<Far::TopologyDescriptor>;
  std::unique_ptr<Far::TopologyRefiner> refiner(Factory::Create(desc, Factory::Options(Sdc::SCHEME_LOOP, sdc)));
  Far::TopologyRefiner::UniformOptions uniform(level);
  uniform.fullTopologyInLastLevel = true;
  refiner->RefineUniform(uniform);
  return refiner;
}

/// OSD uniform refinement to `level` with limit projection; returns output triangles.
/// Buffers are allocated per call, as refine() allocates its result per call.
std::size_t osdUniform(const TriangleMesh& mesh, int level, bool includeTopology,
                       Far::TopologyRefiner* prebuilt, std::vector<Point>& limit) {
  std::vector<Point> buffer;
  std::unique_ptr<Far::TopologyRefiner> owned;
  Far::TopologyRefiner* refiner = prebuilt;
  if (includeTopology || !refiner) {
    owned = makeOsdRefiner(mesh, level);
    refiner = owned.get();
  }
  buffer.resize(static_cast<std::size_t>(refiner->GetNumVerticesTotal()));
  for (std::size_t v = 0; v < mesh.positions.size(); ++v)
    buffer[v] = {mesh.positions[v].x, mesh.positions[v].y, mesh.positions[v].z};
  Far::PrimvarRefinerReal<double> primvar(*refiner);
  Point* src = buffer.data();
  for (int l = 1; l <= level; ++l) {
    Point* dst = src + refiner->GetLevel(l - 1).GetNumVertices();
    primvar.Interpolate(l, src, dst);  // (pointers as OSD tutorials do)
    src = dst;
  }
  const Far::TopologyLevel& last = refiner->GetLevel(level);
  limit = std::vector<Point>(static_cast<std::size_t>(last.GetNumVertices()));
  Point* limitOut = limit.data();
  primvar.Limit(src, limitOut);
  return static_cast<std::size_t>(last.GetNumFaces());
}

/// Measured same-parameter error of uniform level L (see header comment).
double measuredUniformError(const verify::OsdReference& reference, std::size_t numFaces, int level) {
  const int extra = 2;
  verify::OsdUniformOptions options;
  options.levels = level + extra;
  options.limit = true;
  options.dyadicGrid = true;
  const verify::OsdUniformResult dense = reference.refineUniform(options);
  const long N = 1L << options.levels, step = 1L << extra;
  const std::size_t gridSize = verify::dyadicGridSize(options.levels);
  auto at = [&](std::size_t f, long i, long j) {
    return dense.limitPositions[dense.dyadicGridVertices[f * gridSize + static_cast<std::size_t>(j * (N + 1) - j * (j - 1) / 2 + i)]];
  };
  double worst = 0.0;
  for (std::size_t f = 0; f < numFaces; ++f) {
    // Every level-L triangle of the face: "up" (i, j), (i+1, j), (i, j+1) and "down" ones.
    for (long J = 0; J < N; J += step) {
      for (long I = 0; I + J < N; I += step) {
        for (int down = 0; down < 2; ++down) {
          std::array<std::array<long, 2>, 3> c;
          if (!down) c = {{{I, J}, {I + step, J}, {I, J + step}}};
          else if (I + J + 2 * step <= N) c = {{{I + step, J}, {I + step, J + step}, {I, J + step}}};
          else continue;
          const Vec3d p0 = at(f, c[0][0], c[0][1]), p1 = at(f, c[1][0], c[1][1]), p2 = at(f, c[2][0], c[2][1]);
          for (long b = 0; b <= step; ++b) {
            for (long d = 0; b + d <= step; ++d) {
              const long a = step - b - d;
              const long i = (a * c[0][0] + b * c[1][0] + d * c[2][0]) / step;
              const long j = (a * c[0][1] + b * c[1][1] + d * c[2][1]) / step;
              const Vec3d t = (double(a) * p0 + double(b) * p1 + double(d) * p2) / double(step);
              worst = std::max(worst, glm::length(at(f, i, j) - t));
            }
          }
        }
      }
    }
  }
  return worst;
}

/// Process CPU time: the machine may be shared, and every run in the table is
/// single-threaded, so CPU seconds are per-core seconds.
double cpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

double secondsOf(const auto& fn, int repeats) {
  double best = 1e300;
  for (int r = 0; r < repeats; ++r) {
    const double t0 = cpuSeconds();
    fn();
    best = std::min(best, cpuSeconds() - t0);
  }
  return best;
}

/// Every timing in the table is the fastest of this many calls (the VM is noisy: with 5, one
/// of ten runs in session 14 had a row whose calls all fell in a slow spell, 0.9x for 1.5x).
constexpr int kRepeats = 9;

/// One row of the animation table (printComparisonTable): per motion, a frame (new positions
/// and one refinement into a kept result, one thread) with the distance forms made anew
/// (FormsAtNewPositions::Recompute) and carried from the rest pose (CarryFromRestPose, the
/// rest's forms made by one refinement at this eps before setRestPose; "margin": by one at
/// this eps and one at 0.9 of it). Every call is a new
/// frame: rigid, a rotation by 0.05 k rad and a translation by k % of the diagonal; bend, the
/// same and a bend of up to 2% of the diagonal (y += 0.02 k / kRepeats d sin(3 x / d)). And
/// the adaptive refiner's frame (setPositions + refine into a kept result) on the same frames.
std::string animationRow(const BenchMesh& m, double pct, double eps, double osdRate) {
  refine::TileOptions options;
  options.eps = eps;
  options.threads = 1;
  options.computeDomains = false;
  std::string row;
  char cell[200];
  std::snprintf(cell, sizeof cell, "%-12s %4.1f", m.name.c_str(), pct);
  row += cell;
  for (bool bend : {false, true}) {
    std::vector<std::vector<Vec3d>> frames(kRepeats, m.mesh.positions);
    const glm::dvec3 axis = glm::normalize(glm::dvec3(1, 2, 3));
    for (int k = 0; k < kRepeats; ++k) {
      const double angle = 0.05 * (k + 1), amplitude = bend ? 0.02 * m.diagonal * (k + 1) / kRepeats : 0.0;
      const double c = std::cos(angle), sn = std::sin(angle);
      for (Vec3d& p : frames[static_cast<std::size_t>(k)]) {
        Vec3d q = p;
        q.y += amplitude * std::sin(3.0 * q.x / m.diagonal);
        // Rodrigues' rotation about `axis`, then the translation.
        q = q * c + glm::cross(axis, q) * sn + axis * glm::dot(axis, q) * (1.0 - c);
        p = q + Vec3d(0.01 * m.diagonal * (k + 1));
      }
    }
    // carry 0: the forms made anew; 1: carried from a rest pose refined at this eps; 2: the
    // same, the rest also refined at 0.9 eps (the margin for the motion's stretch: tiles.h
    // setRestPose).
    std::array<double, 3> seconds{};
    std::array<refine::RefineResult, 3> last;
    for (int carry = 0; carry < 3; ++carry) {
      Expected<refine::TileRefiner> tiler = refine::TileRefiner::build(m.mesh);
      if (!tiler) return row + "  (no tiles)";
      refine::RefineResult& kept = last[static_cast<std::size_t>(carry)];
      tiler->refine(options, kept);  // (the rest pose's forms at this eps)
      if (carry == 2) {
        refine::TileOptions margin = options;
        margin.eps *= 0.9;
        (void)tiler->refine(margin);
      }
      tiler->setRestPose();
      const auto how = carry ? refine::FormsAtNewPositions::CarryFromRestPose : refine::FormsAtNewPositions::Recompute;
      std::size_t frame = 0;
      seconds[static_cast<std::size_t>(carry)] = secondsOf(
          [&] {
            if (!tiler->setPositions(frames[frame++ % frames.size()], how)) std::abort();
            tiler->refine(options, kept);
          },
          kRepeats);
    }
    // The adaptive refiner on the same frames (setPositions re-gathers its nets; it carries
    // nothing), into a kept result.
    double adaptiveSeconds = 0.0;
    std::size_t adaptiveTriangles = 0;
    if (Expected<refine::AdaptiveRefiner> adaptive = refine::AdaptiveRefiner::build(m.mesh)) {
      refine::RefineOptions adaptiveOptions;
      adaptiveOptions.eps = eps;
      adaptiveOptions.threads = 1;
      adaptiveOptions.computeDomains = false;
      refine::RefineResult kept = adaptive->refine(adaptiveOptions);
      std::size_t frame = 0;
      adaptiveSeconds = secondsOf(
          [&] {
            if (!adaptive->setPositions(frames[frame++ % frames.size()])) std::abort();
            adaptive->refine(adaptiveOptions, kept);
          },
          kRepeats);
      adaptiveTriangles = kept.mesh.triangles.size();
    }
    const double rate = double(last[1].mesh.triangles.size()) / seconds[1];
    std::snprintf(cell, sizeof cell, " | %8.2f  %8.2f  %7.2f  %8.2f  %10.3f  %8zu  %8zu  %7zu  %6zu  %8.2f  %6zu  %8.2f  %8zu",
                  1e3 * seconds[0], 1e3 * seconds[1], seconds[0] / seconds[1], rate / 1e6, rate / osdRate, last[0].mesh.triangles.size(),
                  last[1].mesh.triangles.size(), last[1].formFacesCarried, last[1].formFacesMade, 1e3 * seconds[2],
                  last[2].formFacesMade, 1e3 * adaptiveSeconds, adaptiveTriangles);
    row += cell;
  }
  return row;
}

std::vector<std::string> animationRows;

void printComparisonTable() {
  std::fprintf(stderr,
               "mesh         eps%%  adaptive_tris  max_lvl  adaptive_ms  Mtris/s | osd_level  osd_measured/eps  osd_tris  "
               "osd_ms(topo+limit)  osd_ms(limit)  tri_ratio  speed_ratio(tris/s, vs topo+limit) | no_lookahead_tris  "
               "no_lookahead_ms | parametric_tris | lookahead2_tris  lookahead2_ms | tiles_tris  tiles_ms  tiles_Mtris/s  "
               "tiles_speed_ratio(vs topo+limit)  tiles_time/adaptive_time | kept_ms  kept_Mtris/s  kept_speed_ratio | "
               "new_positions_ms  new_positions_Mtris/s  new_positions_speed_ratio | a_priori_tris  a_priori_new_positions_ms  "
               "a_priori_Mtris/s  a_priori_speed_ratio\n");
  for (const BenchMesh& m : meshes()) {
    Expected<refine::AdaptiveRefiner> refiner = refine::AdaptiveRefiner::build(m.mesh);
    if (!refiner) {
      std::fprintf(stderr, "%s: %s\n", m.name.c_str(), refiner.error().what().c_str());
      continue;
    }
    Expected<verify::OsdReference> reference = verify::OsdReference::build(m.mesh);
    if (!reference) continue;
    Expected<refine::TileRefiner> tiler = refine::TileRefiner::build(m.mesh);
    // The tiles without the distance forms (a-priori and table bounds only): more triangles,
    // but every bound of a frame is a few dozen flops per face (TileBuildOptions).
    refine::TileBuildOptions aPrioriOnly;
    aPrioriOnly.distanceForms = false;
    Expected<refine::TileRefiner> aPrioriTiler = refine::TileRefiner::build(m.mesh, aPrioriOnly);
    std::vector<double> levelError;
    for (double pct : kEpsPercent) {
      const double eps = pct / 100.0 * m.diagonal;
      refine::RefineOptions options;
      options.eps = eps;
      options.threads = 1;
      options.computeDomains = false;  // the mesh only, as OpenSubdiv produces
      refine::RefineResult result;
      const double adaptiveSeconds = secondsOf([&] { result = refiner->refine(options); }, kRepeats);
      refine::RefineOptions noLookahead = options;
      noLookahead.lookahead = 0;
      refine::RefineResult paperRule;
      const double paperRuleSeconds = secondsOf([&] { paperRule = refiner->refine(noLookahead); }, kRepeats);
      refine::RefineOptions parametricOptions = options;
      parametricOptions.parametricBounds = true;
      const std::size_t parametricTris = refiner->refine(parametricOptions).mesh.triangles.size();
      refine::RefineOptions deeper = options;
      deeper.lookahead = 2;
      refine::RefineResult grid;
      const double gridSeconds = secondsOf([&] { grid = refiner->refine(deeper); }, kRepeats);
      int level = 0;
      for (;; ++level) {
        if (static_cast<int>(levelError.size()) <= level)
          levelError.push_back(measuredUniformError(*reference, m.mesh.triangles.size(), level));
        if (levelError[level] <= eps || level >= 6) break;
      }
      std::vector<Point> limit;
      std::size_t osdTris = 0;
      const double osdFull = secondsOf([&] { osdTris = osdUniform(m.mesh, level, true, nullptr, limit); }, kRepeats);
      std::unique_ptr<Far::TopologyRefiner> pre = makeOsdRefiner(m.mesh, level);
      const double osdLimit = secondsOf([&] { osdUniform(m.mesh, level, false, pre.get(), limit); }, kRepeats);
      const double adaptiveRate = double(result.mesh.triangles.size()) / adaptiveSeconds;
      const double osdRate = double(osdTris) / osdFull;
      char tiles[480] =
          " |          -         -              -                                 -                         - |       -             -                 - |"
          "                -                      -                          - |             -                          -"
          "                 -                     -";
      if (tiler && aPrioriTiler) {
        refine::TileOptions tileOptions;
        tileOptions.eps = eps;
        tileOptions.threads = 1;
        tileOptions.computeDomains = false;
        refine::RefineResult tiled;
        // From fresh positions, as a refiner used at this eps only (a renderer at a fixed
        // eps): its first call makes this eps's distance forms, the timed ones read them.
        if (!tiler->setPositions(m.mesh.positions)) std::abort();
        const double tileSeconds = secondsOf([&] { tiled = tiler->refine(tileOptions); }, kRepeats);
        const double tileRate = double(tiled.mesh.triangles.size()) / tileSeconds;
        // Into a kept result, as a renderer refines every frame (TileRefiner::refine(options,
        // result)): the output's pages are mapped once. A fresh result per call (the columns
        // before) maps them every call: at 0.2% about 150 pages, a fifth of the time in this VM.
        refine::RefineResult kept = tiler->refine(tileOptions);
        const double keptSeconds = secondsOf([&] { tiler->refine(tileOptions, kept); }, kRepeats);
        const double keptRate = double(kept.mesh.triangles.size()) / keptSeconds;
        // New positions, then one refinement (an animation's frame): setPositions drops
        // every bound that depends on them, so the refinement bounds what its eps needs anew
        // (the distance forms; the chains beyond the build's levels). As OpenSubdiv's
        // topology + limit, which also starts from the control points.
        auto newPositionsSecondsOf = [&](refine::TileRefiner& refiner, refine::RefineResult& into) {
          return secondsOf(
              [&] {
                if (!refiner.setPositions(m.mesh.positions)) std::abort();
                refiner.refine(tileOptions, into);
              },
              kRepeats);
        };
        const double newPositionsSeconds = newPositionsSecondsOf(*tiler, kept);
        const double newPositionsRate = double(kept.mesh.triangles.size()) / newPositionsSeconds;
        // The same frame without the distance forms: each new pose's bounds are the a-priori
        // and table bounds, made in setPositions and (the chains a fan's eps needs) refine.
        refine::RefineResult aPrioriKept = aPrioriTiler->refine(tileOptions);
        const double aPrioriSeconds = newPositionsSecondsOf(*aPrioriTiler, aPrioriKept);
        const double aPrioriRate = double(aPrioriKept.mesh.triangles.size()) / aPrioriSeconds;
        animationRows.push_back(animationRow(m, pct, eps, osdRate));
        std::snprintf(tiles, sizeof tiles,
                      " | %10zu  %8.2f  %13.2f  %32.3f  %24.3f | %7.2f  %12.2f  %16.3f | %16.2f  %21.3f  %25.4f | %13zu  %25.2f  %16.2f  "
                      "%20.3f",
                      tiled.mesh.triangles.size(), 1e3 * tileSeconds, tileRate / 1e6, tileRate / osdRate,
                      tileSeconds / adaptiveSeconds, 1e3 * keptSeconds, keptRate / 1e6, keptRate / osdRate,
                      1e3 * newPositionsSeconds, newPositionsRate / 1e6, newPositionsRate / osdRate, aPrioriKept.mesh.triangles.size(),
                      1e3 * aPrioriSeconds, aPrioriRate / 1e6, aPrioriRate / osdRate);
      }
      std::fprintf(stderr,
                   "%-12s %4.1f  %13zu  %7d  %11.2f  %7.2f | %9d  %16.3f  %8zu  %18.2f  %13.2f  %9.3f  %9.3f | %17zu  "
                   "%15.2f | %15zu | %15zu  %13.2f%s\n",
                   m.name.c_str(), pct, result.mesh.triangles.size(), result.maxLevel, 1e3 * adaptiveSeconds,
                   adaptiveRate / 1e6, level, levelError[level] / eps, osdTris, 1e3 * osdFull, 1e3 * osdLimit,
                   double(result.mesh.triangles.size()) / double(osdTris), adaptiveRate / osdRate,
                   paperRule.mesh.triangles.size(), 1e3 * paperRuleSeconds, parametricTris, grid.mesh.triangles.size(),
                   1e3 * gridSeconds, tiles);
    }
  }
  std::fprintf(stderr,
               "\nAnimation (tiles, new positions + one refinement per frame; recompute = the forms made anew, carried = "
               "carried from the rest pose; speed ratio of carried vs OpenSubdiv topo+limit at the row's level):\n"
               "mesh         eps%%  | rigid: recompute_ms  carried_ms  speedup  Mtris/s  speed_ratio  tris(recompute)  "
               "tris(carried)  faces_carried  faces_made  margin_ms  margin_made  adaptive_ms  adaptive_tris | bend 2%%: the same "
               "(margin = carried from a rest also refined at 0.9 eps)\n");
  for (const std::string& row : animationRows) std::fprintf(stderr, "%s\n", row.c_str());
}

void BM_AdaptiveRefine(benchmark::State& state) {
  const BenchMesh& m = meshes()[static_cast<std::size_t>(state.range(0))];
  const double pct = kEpsPercent[state.range(1)];
  Expected<refine::AdaptiveRefiner> refiner = refine::AdaptiveRefiner::build(m.mesh);
  if (!refiner) {
    state.SkipWithError(refiner.error().what().c_str());
    return;
  }
  refine::RefineOptions options;
  options.eps = pct / 100.0 * m.diagonal;
  options.threads = static_cast<int>(state.range(2));
  options.computeDomains = false;
  std::size_t triangles = 0;
  for (auto _ : state) {
    refine::RefineResult r = refiner->refine(options);
    triangles = r.mesh.triangles.size();
    benchmark::DoNotOptimize(r.mesh.positions.data());
  }
  state.SetLabel(m.name + " eps " + std::to_string(pct) + "%");
  state.counters["triangles"] = double(triangles);
  state.counters["tris_per_s"] =
      benchmark::Counter(double(triangles) * double(state.iterations()), benchmark::Counter::kIsRate);
}

void BM_OsdUniformLimit(benchmark::State& state) {
  const BenchMesh& m = meshes()[static_cast<std::size_t>(state.range(0))];
  const int level = static_cast<int>(state.range(1));
  std::vector<Point> limit;
  std::size_t triangles = 0;
  for (auto _ : state) {
    triangles = osdUniform(m.mesh, level, true, nullptr, limit);
    benchmark::DoNotOptimize(limit.data());
  }
  state.SetLabel(m.name + " level " + std::to_string(level));
  state.counters["triangles"] = double(triangles);
  state.counters["tris_per_s"] =
      benchmark::Counter(double(triangles) * double(state.iterations()), benchmark::Counter::kIsRate);
}

/// Build once, refine many, as a renderer does per frame: new positions (setPositions) and a
/// refinement to 0.2%, against building the refiner anew from the moved mesh every frame.
/// range(1) = 0: setPositions + refine into the previous frame's result (its arrays and the
/// refiner's buffers reused); 1: build + refine. Two frames alternate, so every iteration
/// really has new positions.
/// range(2) = 1: the mesh is largeMeshes()[range(0)].
/// The frame loop of FrameUpdate and TileFrameUpdate: per iteration the other of two frames'
/// positions, then setPositions + refine into the previous frame's result, or (rebuild) a new
/// refiner from the moved mesh.
template <class Refiner, class Options, class Build>
void runFrames(benchmark::State& state, const BenchMesh& m, const Options& options, bool rebuild, const std::string& label,
               const Build& build) {
  Expected<Refiner> refiner = build(m.mesh);
  if (!refiner) {
    state.SkipWithError(refiner.error().what().c_str());
    return;
  }
  std::array<TriangleMesh, 2> frames{m.mesh, m.mesh};
  for (std::size_t v = 0; v < frames[1].positions.size(); ++v)
    frames[1].positions[v].z += 0.003 * m.diagonal * std::sin(static_cast<double>(v));
  std::size_t frame = 0, triangles = 0;
  refine::RefineResult r;  // one result per view, refined into every frame
  for (auto _ : state) {
    const TriangleMesh& next = frames[++frame % 2];
    if (rebuild) {
      Expected<Refiner> fresh = build(next);
      r = fresh->refine(options);
    } else {
      if (!refiner->setPositions(next.positions)) state.SkipWithError("setPositions failed");
      refiner->refine(options, r);
    }
    triangles = r.mesh.triangles.size();
    benchmark::DoNotOptimize(r.mesh.positions.data());
  }
  state.SetLabel(m.name + (rebuild ? ": build + refine" : ": setPositions + refine") + label);
  state.counters["triangles"] = double(triangles);
}

void BM_FrameUpdate(benchmark::State& state) {
  const BenchMesh& m = (state.range(2) != 0 ? largeMeshes() : meshes())[static_cast<std::size_t>(state.range(0))];
  refine::RefineOptions options;
  options.eps = 0.002 * m.diagonal;
  options.threads = 1;
  options.computeDomains = false;
  runFrames<refine::AdaptiveRefiner>(state, m, options, state.range(1) != 0, "",
                                     [](const TriangleMesh& mesh) { return refine::AdaptiveRefiner::build(mesh); });
}

/// FrameUpdate for the tiled refiner (closed meshes): range(2) = 0 at 0.2% (as FrameUpdate),
/// 1 at 0.01%, 2 at 0.5%; range(3) = 1: with the distance forms (TileBuildOptions::
/// distanceForms, the default: each frame's refine computes those its eps needs), 0: without
/// (a-priori and table bounds only).
void BM_TileFrameUpdate(benchmark::State& state) {
  const BenchMesh& m = meshes()[static_cast<std::size_t>(state.range(0))];
  constexpr std::array<double, 3> kRelativeEps{0.002, 0.0001, 0.005};
  constexpr std::array<const char*, 3> kEpsLabel{", 0.2%", ", 0.01%", ", 0.5%"};
  const auto which = static_cast<std::size_t>(state.range(2));
  refine::TileOptions options;
  options.eps = kRelativeEps[which] * m.diagonal;
  options.threads = 1;
  options.computeDomains = false;
  refine::TileBuildOptions buildOptions;
  buildOptions.distanceForms = state.range(3) != 0;
  runFrames<refine::TileRefiner>(state, m, options, state.range(1) != 0,
                                 std::string(kEpsLabel[which]) + (buildOptions.distanceForms ? ", distance forms" : ""),
                                 [&](const TriangleMesh& mesh) { return refine::TileRefiner::build(mesh, buildOptions); });
}

void registerBenchmarks() {
  for (std::size_t i = 0; i < largeMeshes().size(); ++i) {
    for (int rebuild : {0, 1})
      benchmark::RegisterBenchmark(("FrameUpdate/" + largeMeshes()[i].name).c_str(), BM_FrameUpdate)
          ->Args({static_cast<long>(i), rebuild, 1})
          ->Unit(benchmark::kMillisecond);
  }
  for (std::size_t i = 0; i < meshes().size(); ++i) {
    for (int e = 0; e < 3; ++e) {
      for (int threads : {1, 2}) {
        benchmark::RegisterBenchmark(("AdaptiveRefine/" + meshes()[i].name).c_str(), BM_AdaptiveRefine)
            ->Args({static_cast<long>(i), e, threads})
            ->Unit(benchmark::kMillisecond);
      }
    }
    for (int rebuild : {0, 1})
      benchmark::RegisterBenchmark(("FrameUpdate/" + meshes()[i].name).c_str(), BM_FrameUpdate)
          ->Args({static_cast<long>(i), rebuild, 0})
          ->Unit(benchmark::kMillisecond);
    if (refine::TileRefiner::build(meshes()[i].mesh))
      for (int forms : {0, 1})
        for (int eps : {2, 0, 1})
          for (int rebuild : {0, 1})
            benchmark::RegisterBenchmark(("TileFrameUpdate/" + meshes()[i].name).c_str(), BM_TileFrameUpdate)
                ->Args({static_cast<long>(i), rebuild, eps, forms})
                ->Unit(benchmark::kMillisecond);
    for (int level : {3, 4}) {
      benchmark::RegisterBenchmark(("OsdUniformLimit/" + meshes()[i].name).c_str(), BM_OsdUniformLimit)
          ->Args({static_cast<long>(i), level})
          ->Unit(benchmark::kMillisecond);
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  // --no-table skips the comparison table (removed before Google Benchmark parses flags).
  bool table = true;
  int kept = 1;
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--no-table") table = false;
    else argv[kept++] = argv[i];
  }
  argc = kept;
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  if (table) printComparisonTable();
  registerBenchmarks();
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
