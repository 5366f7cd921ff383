// Uniform refinement throughput (output triangles per second) of loopbound and of
// OpenSubdiv Far, same meshes, same run (issue 2, "Benchmark").
//
// Both start from the triangle list and end with limit positions of the refined mesh:
//   loopbound   subdiv::refineUniform(levels, projectToLimit)   (TBB-parallel)
//   loopbound1  the same on one thread (tbb::global_control), for a per-core comparison
//   osd_far     Far::TopologyRefinerFactory::Create + RefineUniform
//               + PrimvarRefinerReal<double>::Interpolate per level + Limit   (serial)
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

#include "loopbound/mesh/io.h"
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
    }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
