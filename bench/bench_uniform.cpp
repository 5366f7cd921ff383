// Uniform refinement throughput (output triangles per second) of loopbound and of
// OpenSubdiv Far, same meshes, same run (issue 2, "Benchmark").
//
// Both start from the triangle list and end with limit positions of the refined mesh:
//   loopbound   subdiv::refineUniform(levels, projectToLimit)   (TBB-parallel)
//   loopbound1  the same on one thread (tbb::global_control), for a per-core comparison
//   osd_far     Far::TopologyRefinerFactory::Create + RefineUniform
//               + PrimvarRefinerReal<double>::Interpolate per level + Limit   (serial)
//   tiles1      the structure proposed for adaptive refinement's throughput (issue 4,
//               docs/design/regular-tiles.md), one thread: after one Loop step (done once,
//               outside the timing), every regular patch's certified a-priori bound
//               (regularTileBound) and its grid of depth L - 1 from precomputed weights
//               (TileWeights), positions and triangle indices written out. It covers
//               the regular patches only (about 90-97% of level 1) and repeats the vertices
//               that neighbouring tiles share, so it is a ceiling for that structure, not a
//               refiner.
// Meshes: a few closed meshes of LOOPBOUND_SHARED_DATA_DIR when present, else the bundled
// data/ meshes; levels 2..4.
#include <benchmark/benchmark.h>

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <tbb/global_control.h>

#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
#include <opensubdiv/far/primvarRefiner.h>
#include <opensubdiv/far/topologyDescriptor.h>
#include <opensubdiv/far/topologyRefinerFactory.h>
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif

#include "loopbound/bounds/patch.h"
#include "loopbound/bounds/regular_tile.h"
#include "loopbound/mesh/io.h"
#include "loopbound/mesh/topology.h"
#include "loopbound/subdiv/uniform.h"

namespace {

namespace fs = std::filesystem;
namespace Far = OpenSubdiv::Far;
namespace Sdc = OpenSubdiv::Sdc;

struct Point3 {
  double x = 0.0, y = 0.0, z = 0.0;
  void Clear() { x = y = z = 0.0; }
  void AddWithWeight(const Point3& p, double w) {
    x += w * p.x;
    y += w * p.y;
    z += w * p.z;
  }
};

struct BenchMesh {
  std::string name;
  loopbound::TriangleMesh mesh;
  std::vector<int> vertsPerFace;
  std::vector<Far::Index> faceVerts;
  std::vector<Point3> points;
  std::vector<std::array<loopbound::Vec3d, 12>> regularNetsOfLevel1;  ///< for tiles1
};

void setCounters(benchmark::State& state, std::size_t outputTriangles) {
  state.counters["triangles/s"] = benchmark::Counter(static_cast<double>(outputTriangles) *
                                                         static_cast<double>(state.iterations()),
                                                     benchmark::Counter::kIsRate);
  state.counters["out_tris"] = static_cast<double>(outputTriangles);
}

void benchLoopbound(benchmark::State& state, const BenchMesh* m, int levels, bool singleThread) {
  std::unique_ptr<tbb::global_control> limit;
  if (singleThread) limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, 1);
  loopbound::subdiv::UniformOptions options;
  options.levels = levels;
  options.projectToLimit = true;
  std::size_t triangles = 0;
  for (auto _ : state) {
    auto refined = loopbound::subdiv::refineUniform(m->mesh, options);
    if (!refined.ok()) {
      state.SkipWithError(refined.error().what().c_str());
      return;
    }
    triangles = refined->triangles.size();
    benchmark::DoNotOptimize(refined->positions.data());
  }
  setCounters(state, triangles);
}

void benchFar(benchmark::State& state, const BenchMesh* m, int levels) {
  Far::TopologyDescriptor desc;
  desc.numVertices = static_cast<int>(m->mesh.positions.size());
  desc.numFaces = static_cast<int>(m->mesh.triangles.size());
  desc.numVertsPerFace = m->vertsPerFace.data();
  desc.vertIndicesPerFace = m->faceVerts.data();
  Sdc::Options sdcOptions;
  sdcOptions.SetVtxBoundaryInterpolation(Sdc::Options::VTX_BOUNDARY_EDGE_ONLY);
  using Factory = Far::TopologyRefinerFactory<Far::TopologyDescriptor>;
  std::size_t triangles = 0;
  for (auto _ : state) {
    std::unique_ptr<Far::TopologyRefiner> refiner(
        Factory::Create(desc, Factory::Options(Sdc::SCHEME_LOOP, sdcOptions)));
    Far::TopologyRefiner::UniformOptions uniform(levels);
    uniform.fullTopologyInLastLevel = true;  // Limit needs the last level's full topology
    refiner->RefineUniform(uniform);
    std::vector<Point3> src = m->points, dst;
    Far::PrimvarRefinerReal<double> primvar(*refiner);
    for (int l = 1; l <= levels; ++l) {
      dst.resize(refiner->GetLevel(l).GetNumVertices());
      Point3* out = dst.data();
      primvar.Interpolate(l, src.data(), out);
      std::swap(src, dst);
    }
    std::vector<Point3> limit(src.size());
    Point3* out = limit.data();
    primvar.Limit(src.data(), out);
    triangles = static_cast<std::size_t>(refiner->GetLevel(levels).GetNumFaces());
    benchmark::DoNotOptimize(limit.data());
  }
  setCounters(state, triangles);
}

void benchTiles(benchmark::State& state, const BenchMesh* m, int levels) {
  const int depth = levels - 1;
  const loopbound::bounds::TileWeights& weights = loopbound::bounds::TileWeights::get(loopbound::bounds::kRegularValence, depth);
  const int n = 1 << depth;
  const std::size_t tiles = m->regularNetsOfLevel1.size(), perTile = std::size_t{1} << (2 * depth);
  std::vector<loopbound::Vec3d> positions(tiles * weights.numVertices());
  std::vector<std::array<loopbound::Index, 3>> triangles(tiles * perTile);
  std::vector<double> bound(tiles);
  for (auto _ : state) {
    std::size_t t = 0;
    for (std::size_t p = 0; p < tiles; ++p) {
      const loopbound::Vec3d* net = m->regularNetsOfLevel1[p].data();
      bound[p] = loopbound::bounds::regularTileBound(net).atDepth(loopbound::bounds::TileShape::Cell, depth);
      const std::size_t first = p * weights.numVertices();
      weights.evaluate(net, positions.data() + first);
      for (int j = 0; j < n; ++j)
        for (int i = 0; i + j < n; ++i) {
          auto at = [&](int a, int b) { return static_cast<loopbound::Index>(first + loopbound::bounds::tileVertex(depth, a, b)); };
          triangles[t++] = {at(i, j), at(i + 1, j), at(i, j + 1)};
          if (i + j + 1 < n) triangles[t++] = {at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)};
        }
    }
    benchmark::DoNotOptimize(positions.data());
    benchmark::DoNotOptimize(triangles.data());
    benchmark::DoNotOptimize(bound.data());
  }
  setCounters(state, tiles * perTile);
}

std::vector<BenchMesh> loadMeshes() {
  std::vector<fs::path> files;
  const fs::path shared = LOOPBOUND_SHARED_DATA_DIR;
  for (const char* name : {"icosphere_1280.obj", "spot_low_resolution.obj", "bumpy.obj", "armadillo.obj"})
    if (fs::exists(shared / name)) files.push_back(shared / name);
  if (files.empty()) {
    const fs::path bundled = LOOPBOUND_DATA_DIR;
    for (const char* name : {"icosahedron.obj", "torus.obj", "demo.obj"})
      if (fs::exists(bundled / name)) files.push_back(bundled / name);
  }
  std::vector<BenchMesh> meshes;
  for (const fs::path& file : files) {
    auto mesh = loopbound::readMesh(file);
    if (!mesh.ok() || !loopbound::subdiv::subdivideOnce(*mesh).ok()) continue;  // closed meshes only
    BenchMesh m;
    m.name = file.stem().string();
    m.mesh = std::move(*mesh);
    m.vertsPerFace.assign(m.mesh.triangles.size(), 3);
    for (const auto& t : m.mesh.triangles)
      for (auto v : t) m.faceVerts.push_back(static_cast<Far::Index>(v));
    for (const auto& p : m.mesh.positions) m.points.push_back({p.x, p.y, p.z});
    auto level1 = loopbound::subdiv::subdivideOnce(m.mesh);
    auto topology = loopbound::MeshTopology::build(level1->child);
    if (topology.ok())
      for (loopbound::Index f = 0; f < topology->numFaces(); ++f) {
        loopbound::bounds::PatchIndices indices;
        if (loopbound::bounds::extractPatch(*topology, f, indices) != loopbound::bounds::PatchStatus::Ok ||
            indices.valence != loopbound::bounds::kRegularValence)
          continue;
        std::array<loopbound::Vec3d, 12> net{};
        for (int i = 0; i < 12; ++i) net[static_cast<std::size_t>(i)] = level1->child.positions[indices.vertices[static_cast<std::size_t>(i)]];
        m.regularNetsOfLevel1.push_back(net);
      }
    meshes.push_back(std::move(m));
  }
  return meshes;
}

}  // namespace

int main(int argc, char** argv) {
  static const std::vector<BenchMesh> meshes = loadMeshes();
  for (const BenchMesh& m : meshes)
    for (int levels = 2; levels <= 4; ++levels) {
      // Keep the finest level below ~8 M triangles (memory on a shared machine).
      if ((m.mesh.triangles.size() << (2 * levels)) > 8'000'000) continue;
      const std::string suffix = "/" + m.name + "/L" + std::to_string(levels);
      benchmark::RegisterBenchmark(("loopbound" + suffix).c_str(), benchLoopbound, &m, levels, false)
          ->Unit(benchmark::kMillisecond)
          ->UseRealTime();
      benchmark::RegisterBenchmark(("loopbound1" + suffix).c_str(), benchLoopbound, &m, levels, true)
          ->Unit(benchmark::kMillisecond)
          ->UseRealTime();
      benchmark::RegisterBenchmark(("osd_far" + suffix).c_str(), benchFar, &m, levels)
          ->Unit(benchmark::kMillisecond)
          ->UseRealTime();
      benchmark::RegisterBenchmark(("tiles1" + suffix).c_str(), benchTiles, &m, levels)
          ->Unit(benchmark::kMillisecond)
          ->UseRealTime();
    }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
