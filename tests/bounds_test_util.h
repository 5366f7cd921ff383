// Helpers shared by the bounds tests (test_patch, test_estimator, test_bounds_soundness*):
// a minimal OBJ reader for the closed test meshes, and OpenSubdiv (Far + Bfr) as the
// independent reference: uniform refinement with Far, child relations from Far's
// TopologyLevel, limit evaluation with Bfr at raised approximation levels.
#pragma once

#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wpedantic"
#include <opensubdiv/bfr/refinerSurfaceFactory.h>
#include <opensubdiv/bfr/surface.h>
#include <opensubdiv/far/primvarRefiner.h>
#include <opensubdiv/far/topologyDescriptor.h>
#include <opensubdiv/far/topologyRefinerFactory.h>
#pragma GCC diagnostic pop

#include "loopbound/core/types.h"
#include "loopbound/mesh/mesh.h"

namespace loopbound::testing {

namespace Far = OpenSubdiv::Far;
namespace Bfr = OpenSubdiv::Bfr;
namespace Sdc = OpenSubdiv::Sdc;

/// Reads `v` and `f` lines (indices before '/', negative indices, polygons fan-split).
/// Returns false if the file cannot be read or has tags/odd content we do not handle.
inline bool readSimpleObj(const std::filesystem::path& path, TriangleMesh& mesh) {
  std::ifstream in(path);
  if (!in) return false;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    if (key == "v") {
      Vec3d p;
      ls >> p.x >> p.y >> p.z;
      mesh.positions.push_back(p);
    } else if (key == "f") {
      std::vector<Index> poly;
      std::string tok;
      while (ls >> tok) {
        const long idx = std::stol(tok.substr(0, tok.find('/')));
        poly.push_back(static_cast<Index>(idx < 0 ? static_cast<long>(mesh.positions.size()) + idx
                                                  : idx - 1));
      }
      for (std::size_t k = 1; k + 1 < poly.size(); ++k)
        mesh.triangles.push_back({poly[0], poly[k], poly[k + 1]});
    } else if (key == "t") {
      std::string tag;
      ls >> tag;
      if (tag != "interpolateboundary") return false;  // creases/corners: not for these tests
    }
  }
  return !mesh.triangles.empty();
}

/// True if every edge has exactly two faces in opposite directions (closed, oriented).
inline bool isClosedOriented(const TriangleMesh& mesh) {
  std::map<std::pair<Index, Index>, int> directed;
  for (const Triangle& t : mesh.triangles)
    for (int k = 0; k < 3; ++k)
      if (++directed[{t[k], t[(k + 1) % 3]}] > 1) return false;
  for (const auto& [e, count] : directed)
    if (!directed.count({e.second, e.first})) return false;
  return true;
}

/// Far refiner of a closed triangle mesh with OpenSubdiv's Loop defaults.
inline std::unique_ptr<Far::TopologyRefiner> makeRefiner(const TriangleMesh& mesh) {
  std::vector<int> vertsPerFace(mesh.triangles.size(), 3);
  std::vector<int> indices;
  indices.reserve(3 * mesh.triangles.size());
  for (const Triangle& t : mesh.triangles)
    for (Index v : t) indices.push_back(static_cast<int>(v));
  Far::TopologyDescriptor desc;
  desc.numVertices = static_cast<int>(mesh.positions.size());
  desc.numFaces = static_cast<int>(mesh.triangles.size());
  desc.numVertsPerFace = vertsPerFace.data();
  desc.vertIndicesPerFace = indices.data();
  Sdc::Options sdcOptions;
  sdcOptions.SetVtxBoundaryInterpolation(Sdc::Options::VTX_BOUNDARY_EDGE_ONLY);
  using Factory = Far::TopologyRefinerFactory<Far::TopologyDescriptor>;
  return std::unique_ptr<Far::TopologyRefiner>(
      Factory::Create(desc, Factory::Options(Sdc::SCHEME_LOOP, sdcOptions)));
}

struct Point3 {
  double p[3];
  void Clear() { p[0] = p[1] = p[2] = 0.0; }
  void AddWithWeight(const Point3& src, double w) {
    p[0] += w * src.p[0];
    p[1] += w * src.p[1];
    p[2] += w * src.p[2];
  }
};

/// Positions of every level 0..levels of a uniform Far refinement (full topology kept).
struct FarLevels {
  std::unique_ptr<Far::TopologyRefiner> refiner;
  std::vector<TriangleMesh> meshes;  ///< meshes[l]: level l, Far's numbering
};

inline FarLevels refineWithFar(const TriangleMesh& base, int levels) {
  FarLevels out;
  out.refiner = makeRefiner(base);
  Far::TopologyRefiner::UniformOptions options(levels);
  options.fullTopologyInLastLevel = true;
  out.refiner->RefineUniform(options);
  out.meshes.push_back(base);
  std::vector<Point3> src(base.positions.size());
  for (std::size_t i = 0; i < src.size(); ++i)
    src[i] = {{base.positions[i].x, base.positions[i].y, base.positions[i].z}};
  Far::PrimvarRefinerReal<double> primvar(*out.refiner);
  for (int l = 1; l <= levels; ++l) {
    const Far::TopologyLevel& level = out.refiner->GetLevel(l);
    std::vector<Point3> dst(static_cast<std::size_t>(level.GetNumVertices()));
    Point3* from = src.data();
    Point3* to = dst.data();
    primvar.Interpolate(l, from, to);
    TriangleMesh mesh;
    for (const Point3& q : dst) mesh.positions.push_back({q.p[0], q.p[1], q.p[2]});
    for (int f = 0; f < level.GetNumFaces(); ++f) {
      const auto fv = level.GetFaceVertices(f);
      mesh.triangles.push_back(
          {static_cast<Index>(fv[0]), static_cast<Index>(fv[1]), static_cast<Index>(fv[2])});
    }
    out.meshes.push_back(std::move(mesh));
    src = std::move(dst);
  }
  return out;
}

/// Limit positions of the vertices of level `l` of `levels` (Far PrimvarRefiner::Limit).
inline std::vector<Vec3d> farLimitPositions(const FarLevels& levels, int l) {
  const TriangleMesh& mesh = levels.meshes[l];
  std::vector<Point3> src(mesh.positions.size()), dst(mesh.positions.size());
  for (std::size_t i = 0; i < src.size(); ++i)
    src[i] = {{mesh.positions[i].x, mesh.positions[i].y, mesh.positions[i].z}};
  // Limit() works on the last level; refine a fresh refiner to exactly level l.
  std::unique_ptr<Far::TopologyRefiner> refiner = makeRefiner(levels.meshes[0]);
  Far::TopologyRefiner::UniformOptions options(l);
  options.fullTopologyInLastLevel = true;
  refiner->RefineUniform(options);
  Far::PrimvarRefinerReal<double> primvar(*refiner);
  Point3* from = src.data();
  Point3* to = dst.data();
  primvar.Limit(from, to);
  std::vector<Vec3d> out;
  for (const Point3& q : dst) out.push_back({q.p[0], q.p[1], q.p[2]});
  return out;
}

/// Bfr limit evaluation on the faces of a base mesh at the highest approximation level, so
/// that every parameter point off the extraordinary corner is evaluated on exact regular
/// (box-spline) pieces and only a 2^-10 neighbourhood of the corner is approximated.
class BfrEvaluator {
 public:
  explicit BfrEvaluator(const TriangleMesh& base) : base_(base), refiner_(makeRefiner(base)) {
    Bfr::SurfaceFactory::Options options;
    options.SetApproxLevelSmooth(10).SetApproxLevelSharp(10);
    factory_ = std::make_unique<Bfr::RefinerSurfaceFactory<>>(*refiner_, options);
    for (const Vec3d& p : base.positions) points_.insert(points_.end(), {p.x, p.y, p.z});
  }

  /// Prepares face f for evaluate(); false if Bfr has no limit surface there.
  bool setFace(int f) {
    if (!factory_->InitVertexSurface(f, &surface_)) return false;
    patchPoints_.resize(static_cast<std::size_t>(3 * surface_.GetNumPatchPoints()));
    surface_.PreparePatchPoints(points_.data(), 3, patchPoints_.data(), 3);
    return true;
  }

  /// Limit point at barycentric (l0, l1, l2) of the face's corners (Bfr: u = l1, v = l2).
  Vec3d evaluate(double l1, double l2) const {
    const double uv[2] = {l1, l2};
    double p[3];
    surface_.Evaluate(uv, patchPoints_.data(), 3, p);
    return {p[0], p[1], p[2]};
  }
  /// The limit's derivatives d/dl1 and d/dl2 there.
  std::array<Vec3d, 2> derivatives(double l1, double l2) const {
    const double uv[2] = {l1, l2};
    double p[3], du[3], dv[3];
    surface_.Evaluate(uv, patchPoints_.data(), 3, p, du, dv);
    return {Vec3d(du[0], du[1], du[2]), Vec3d(dv[0], dv[1], dv[2])};
  }

 private:
  TriangleMesh base_;
  std::unique_ptr<Far::TopologyRefiner> refiner_;
  std::unique_ptr<Bfr::RefinerSurfaceFactory<>> factory_;
  Bfr::Surface<double> surface_;
  std::vector<double> points_;
  std::vector<double> patchPoints_;
};

/// The real closed meshes of ../shared/data that the *_shared soundness tests run on: names
/// relative to LOOPBOUND_SHARED_DATA_DIR, without ".obj".
inline const std::vector<std::string>& sharedClosedMeshNames() {
  static const std::vector<std::string> names = {
      "armadillo", "bumpy", "cheburashka", "fandisk", "fuze", "icosphere_1280", "koala_600",
      "spot_low_resolution", "torus", "wingnut", "opensubdiv/loop_cube",
      "opensubdiv/loop_tetrahedron", "opensubdiv/loop_icosahedron"};
  return names;
}

/// The meshes of sharedClosedMeshNames() read from `dir`: one that cannot be read, or is not
/// closed and oriented, is a test failure and is left out.
inline std::vector<std::pair<std::string, TriangleMesh>> loadSharedClosedMeshes(const std::filesystem::path& dir) {
  std::vector<std::pair<std::string, TriangleMesh>> out;
  for (const std::string& name : sharedClosedMeshNames()) {
    TriangleMesh mesh;
    if (!readSimpleObj(dir / (name + ".obj"), mesh)) {
      ADD_FAILURE() << "cannot read " << name;
      continue;
    }
    if (!isClosedOriented(mesh)) {
      ADD_FAILURE() << name << " is not closed and oriented";
      continue;
    }
    out.emplace_back(name, std::move(mesh));
  }
  return out;
}

/// The closed meshes of a directory (*.obj, tags and open meshes skipped), sorted by name.
inline std::vector<std::pair<std::string, TriangleMesh>> closedMeshesIn(
    const std::filesystem::path& dir) {
  std::vector<std::pair<std::string, TriangleMesh>> out;
  if (!std::filesystem::is_directory(dir)) return out;
  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(dir))
    if (entry.path().extension() == ".obj") files.push_back(entry.path());
  std::sort(files.begin(), files.end());
  for (const auto& file : files) {
    TriangleMesh mesh;
    if (readSimpleObj(file, mesh) && isClosedOriented(mesh))
      out.emplace_back(file.stem().string(), std::move(mesh));
  }
  return out;
}

}  // namespace loopbound::testing
