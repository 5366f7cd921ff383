// Throughput of the patch bounds (issue 3): bounds per second per core for n = 6 (target
// >= 50 million) and n = 3, 5, 7, 12, for each estimator; child-net extraction per second;
// the comparison measures. Each iteration bounds a batch of kBatch distinct nets (points on
// paraboloids of different curvature over the tables.h domain layout, jittered), stored
// contiguously (BM_BoundPatches: the batch interface over the same nets): 4096 nets of 12 points are 1.2 MB, so they stay cached (L2) across
// iterations but are not all in L1, and the branch predictor sees no repeated net.
// BM_SignedVsBox runs the signed estimator and the trivial box bound alternately on the same
// batch in one process and reports both rates and their ratio (robust to a busy machine).
#include <benchmark/benchmark.h>

#include <chrono>
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "loopbound/bounds/estimator.h"
#include "loopbound/bounds/patch.h"
#include "loopbound/bounds/tables.h"

namespace {

using loopbound::Vec3d;
using namespace loopbound::bounds;

constexpr int kBatch = 4096;

/// kBatch smooth-looking nets of valence n (points on a paraboloid over the tables.h domain
/// layout, jittered, curvature varying with the net), `stride` points apart.
std::vector<Vec3d> makeNets(int n, int& stride) {
  const int m = n + 6;
  stride = std::max(m, kRegularControlPoints);
  std::vector<Vec3d> nets(static_cast<std::size_t>(kBatch) * stride);
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> jitter(-0.02, 0.02);
  const double theta = 2.0 * std::numbers::pi / n;
  for (int b = 0; b < kBatch; ++b) {
    Vec3d* net = &nets[static_cast<std::size_t>(b) * stride];
    std::vector<std::pair<double, double>> uv(m);
    uv[0] = {0.0, 0.0};
    for (int j = 1; j < m; ++j) {
      // ring points at radius 1 (v1, v2, v8..) and 2 (v3..v7), roughly the layout
      const int ringIndex = j == 1 ? 0 : j == 2 ? 1 : j >= 8 ? j - 6 : -1;
      if (ringIndex >= 0) {
        uv[j] = {std::cos(ringIndex * theta), std::sin(ringIndex * theta)};
      } else {
        const double a = (j - 4) * theta * 0.5;
        uv[j] = {2.0 * std::cos(a), 2.0 * std::sin(a)};
      }
    }
    const double curvature = 0.1 + 0.001 * b;
    for (int j = 0; j < m; ++j) {
      const auto [u, v] = uv[j];
      net[j] = Vec3d(u + jitter(rng), v + jitter(rng), curvature * (u * u + 0.5 * v * v));
    }
  }
  return nets;
}

const ValenceTable* tableOrSkip(benchmark::State& state, Parametrization param, int n) {
  const ValenceTable* table = findValenceTable(param, n);
  if (table == nullptr) state.SkipWithError("no table for this valence");
  return table;
}

template <Estimator kEstimator>
void BM_BoundPatch(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const ValenceTable* table = tableOrSkip(state, Parametrization::Exact, n);
  if (table == nullptr) return;
  int stride = 0;
  const std::vector<Vec3d> nets = makeNets(n, stride);
  double sink = 0.0;
  for (auto _ : state) {
    for (int b = 0; b < kBatch; ++b) {
      const PatchBound bound = boundPatch(*table, &nets[static_cast<std::size_t>(b) * stride], kEstimator);
      sink += bound.norm;
    }
    benchmark::DoNotOptimize(sink);
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK_TEMPLATE(BM_BoundPatch, Estimator::Signed)->Arg(6)->Arg(3)->Arg(5)->Arg(7)->Arg(12);
BENCHMARK_TEMPLATE(BM_BoundPatch, Estimator::Paper)->Arg(6)->Arg(3)->Arg(5)->Arg(7)->Arg(12);
BENCHMARK_TEMPLATE(BM_BoundPatch, Estimator::SignedFrame)->Arg(6)->Arg(3)->Arg(5)->Arg(7)->Arg(12);

/// The batch interface (boundPatches): the whole batch of one valence in one call, and in
/// calls of four (the refiner's path for the children of a regular patch). Items = bounds.
template <Estimator kEstimator>
void BM_BoundPatches(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const int perCall = static_cast<int>(state.range(1));
  const ValenceTable* table = tableOrSkip(state, Parametrization::Exact, n);
  if (table == nullptr) return;
  int stride = 0;
  const std::vector<Vec3d> nets = makeNets(n, stride);
  std::vector<PatchBound> out(kBatch);
  double sink = 0.0;
  for (auto _ : state) {
    for (int b = 0; b < kBatch; b += perCall)
      boundPatches(*table, &nets[static_cast<std::size_t>(b) * stride], static_cast<std::size_t>(stride),
                   static_cast<std::size_t>(perCall), kEstimator, &out[static_cast<std::size_t>(b)]);
    sink += out[static_cast<std::size_t>(state.iterations() % kBatch)].norm;
    benchmark::DoNotOptimize(sink);
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK_TEMPLATE(BM_BoundPatches, Estimator::Signed)
    ->Args({6, kBatch})->Args({3, kBatch})->Args({5, kBatch})->Args({7, kBatch})->Args({12, kBatch})
    ->Args({6, 4});

/// The refiner's path: the four children of a patch bounded in one call (boundPatches4;
/// items = bounds), on the same batch as BM_BoundPatch.
template <Estimator kEstimator>
void BM_BoundFourChildren(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const ValenceTable* table = tableOrSkip(state, Parametrization::Exact, n);
  if (table == nullptr) return;
  int stride = 0;
  const std::vector<Vec3d> nets = makeNets(n, stride);
  const ValenceTable* tables[4] = {table, table, table, table};
  double sink = 0.0;
  for (auto _ : state) {
    for (int b = 0; b < kBatch; b += 4) {
      const Vec3d* four[4];
      for (int k = 0; k < 4; ++k) four[k] = &nets[static_cast<std::size_t>(b + k) * stride];
      PatchBound bound[4];
      boundPatches4(tables, four, kEstimator, bound);
      sink += bound[0].norm + bound[1].norm + bound[2].norm + bound[3].norm;
    }
    benchmark::DoNotOptimize(sink);
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK_TEMPLATE(BM_BoundFourChildren, Estimator::Signed)->Arg(6)->Arg(3)->Arg(5)->Arg(7)->Arg(12);

/// All four children of a patch: items = child nets.
void BM_ChildNets(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const PatchStencils& stencils = PatchStencils::forValence(n);
  int stride = 0;
  const std::vector<Vec3d> nets = makeNets(n, stride);
  std::vector<Vec3d> out(static_cast<std::size_t>(std::max(n + 6, kRegularControlPoints)));
  for (auto _ : state) {
    for (int b = 0; b < kBatch; ++b)
      for (int c = 0; c < 4; ++c) {
        stencils.childNet(c, &nets[static_cast<std::size_t>(b) * stride], out.data());
        benchmark::DoNotOptimize(out.data());
      }
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kBatch * 4);
}
BENCHMARK(BM_ChildNets)->Arg(6)->Arg(3)->Arg(5)->Arg(7)->Arg(12);

/// The four child nets in one call (childNets, the refiner's path: shared rows, and the
/// straight-line form for n = 6): items = child nets.
void BM_ChildNetsAtOnce(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const PatchStencils& stencils = PatchStencils::forValence(n);
  int stride = 0;
  const std::vector<Vec3d> nets = makeNets(n, stride);
  const std::size_t childStride = static_cast<std::size_t>(std::max(n + 6, kRegularControlPoints));
  std::vector<Vec3d> out(4 * childStride);
  for (auto _ : state) {
    for (int b = 0; b < kBatch; ++b) {
      stencils.childNets(&nets[static_cast<std::size_t>(b) * stride], out.data(), childStride);
      benchmark::DoNotOptimize(out.data());
    }
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kBatch * 4);
}
BENCHMARK(BM_ChildNetsAtOnce)->Arg(6)->Arg(3)->Arg(5)->Arg(7)->Arg(12);

/// The comparison measures: the certified box bound and the v-error (not a bound).
void BM_BoxBound(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  int stride = 0;
  const std::vector<Vec3d> nets = makeNets(n, stride);
  double sink = 0.0;
  for (auto _ : state) {
    for (int b = 0; b < kBatch; ++b) sink += boxBound(&nets[static_cast<std::size_t>(b) * stride], n + 6);
    benchmark::DoNotOptimize(sink);
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK(BM_BoxBound)->Arg(6)->Arg(3)->Arg(5)->Arg(7)->Arg(12);

/// Baseline in the same process: per iteration the batch with the signed estimator one by
/// one (boundPatch), with the box bound (a handful of min/max per point, no tables) and with
/// the signed estimator in one boundPatches call, each timed on its own; counters
/// signed_per_s, box_per_s, batch_per_s and the ratios signed_vs_box, batch_vs_box.
void BM_SignedVsBox(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const ValenceTable* table = tableOrSkip(state, Parametrization::Exact, n);
  if (table == nullptr) return;
  int stride = 0;
  const std::vector<Vec3d> nets = makeNets(n, stride);
  std::vector<PatchBound> out(kBatch);
  double sink = 0.0, signedSeconds = 0.0, boxSeconds = 0.0, batchSeconds = 0.0;
  using Clock = std::chrono::steady_clock;
  for (auto _ : state) {
    const auto t0 = Clock::now();
    for (int b = 0; b < kBatch; ++b)
      sink += boundPatch(*table, &nets[static_cast<std::size_t>(b) * stride], Estimator::Signed).norm;
    benchmark::DoNotOptimize(sink);
    const auto t1 = Clock::now();
    for (int b = 0; b < kBatch; ++b) sink += boxBound(&nets[static_cast<std::size_t>(b) * stride], n + 6);
    benchmark::DoNotOptimize(sink);
    const auto t2 = Clock::now();
    boundPatches(*table, nets.data(), static_cast<std::size_t>(stride), kBatch, Estimator::Signed, out.data());
    sink += out[static_cast<std::size_t>(state.iterations() % kBatch)].norm;
    benchmark::DoNotOptimize(sink);
    const auto t3 = Clock::now();
    signedSeconds += std::chrono::duration<double>(t1 - t0).count();
    boxSeconds += std::chrono::duration<double>(t2 - t1).count();
    batchSeconds += std::chrono::duration<double>(t3 - t2).count();
  }
  const double items = static_cast<double>(state.iterations()) * kBatch;
  state.counters["signed_per_s"] = items / signedSeconds;
  state.counters["box_per_s"] = items / boxSeconds;
  state.counters["batch_per_s"] = items / batchSeconds;
  state.counters["signed_vs_box"] = boxSeconds / signedSeconds;
  state.counters["batch_vs_box"] = boxSeconds / batchSeconds;
}
BENCHMARK(BM_SignedVsBox)->Arg(6)->Arg(3)->Arg(5)->Arg(7)->Arg(12);

void BM_VertexError(benchmark::State& state) {
  int stride = 0;
  const std::vector<Vec3d> nets = makeNets(6, stride);
  double sink = 0.0;
  for (auto _ : state) {
    for (int b = 0; b < kBatch; ++b) sink += vertexError(6, &nets[static_cast<std::size_t>(b) * stride]);
    benchmark::DoNotOptimize(sink);
  }
  state.SetItemsProcessed(state.iterations() * kBatch);
}
BENCHMARK(BM_VertexError);

}  // namespace

BENCHMARK_MAIN();
