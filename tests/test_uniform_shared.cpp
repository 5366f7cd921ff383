// Uniform refinement against OpenSubdiv Far on the real closed meshes of
// LOOPBOUND_SHARED_DATA_DIR (MANIFEST.md): refined and limit positions and limit normals to
// 1e-12 of the bounding-box diagonal, levels 1..4 (fewer for large meshes, to keep the
// program within ~30 s). Every untagged mesh that our refinement accepts (closed, manifold)
// is compared; the closed untagged meshes named in MANIFEST.md must be among them.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <set>
#include <string>
#include <vector>

#include "loopbound/mesh/io.h"
#include "loopbound/subdiv/uniform.h"
#include "loopbound/verify/osd_reference.h"

namespace {

using loopbound::TriangleMesh;
using loopbound::Vec3d;
namespace fs = std::filesystem;

constexpr double kRelativeTolerance = 1e-12;

double boundingBoxDiagonal(const TriangleMesh& mesh) { return loopbound::boundingBoxDiagonal(mesh.positions); }

/// Levels so that the finest level has at most `cap` triangles (keeps the program near 30 s).
int levelsFor(std::size_t triangles, std::size_t cap = 400'000) {
  int levels = 4;
  while (levels > 1 && (triangles << (2 * levels)) > cap) --levels;
  return levels;
}

/// Compares one mesh at levels 1..levels and prints the worst relative errors.
void expectMatchesOpenSubdiv(const TriangleMesh& mesh, int levels, const std::string& name) {
  SCOPED_TRACE(name);
  const auto start = std::chrono::steady_clock::now();
  const double diag = boundingBoxDiagonal(mesh);
  auto comparison = loopbound::verify::compareUniformWithOsd(mesh, levels);
  ASSERT_TRUE(comparison.ok()) << comparison.error().what();
  ASSERT_EQ(comparison->size(), static_cast<std::size_t>(levels));
  double worstRefined = 0.0, worstLimit = 0.0, worstNormal = 0.0, worstScaledNormal = 0.0;
  for (const auto& c : *comparison) {
    SCOPED_TRACE("level " + std::to_string(c.level));
    EXPECT_EQ(c.topologyProblem, "");
    EXPECT_LE(c.maxRefinedError, kRelativeTolerance * diag);
    EXPECT_LE(c.maxLimitError, kRelativeTolerance * diag);
    EXPECT_LE(c.maxScaledNormalError, kRelativeTolerance * diag);  // see UniformLevelComparison
    worstRefined = std::max(worstRefined, c.maxRefinedError / diag);
    worstLimit = std::max(worstLimit, c.maxLimitError / diag);
    worstNormal = std::max(worstNormal, c.maxNormalError);
    worstScaledNormal = std::max(worstScaledNormal, c.maxScaledNormalError / diag);
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("  %-36s %6zu tris, levels 1..%d: rel. error refined %.1e limit %.1e, normal %.1e (scaled %.1e) (%.1f s)\n",
              name.c_str(), mesh.triangles.size(), levels, worstRefined, worstLimit, worstNormal, worstScaledNormal,
              seconds);
}

std::vector<fs::path> sharedObjFiles(const fs::path& dir) {
  std::vector<fs::path> files;
  for (const auto& entry : fs::recursive_directory_iterator(dir))
    if (entry.path().extension() == ".obj") files.push_back(entry.path());
  std::sort(files.begin(), files.end());
  return files;
}

TEST(UniformShared, MatchesOpenSubdivOnClosedRealMeshes) {
  const fs::path dir = LOOPBOUND_SHARED_DATA_DIR;
  if (!fs::is_directory(dir)) GTEST_SKIP() << dir << " is missing";
  std::set<std::string> tested;
  for (const fs::path& file : sharedObjFiles(dir)) {
    const std::string name = fs::relative(file, dir).generic_string();
    auto mesh = loopbound::readMesh(file);
    if (!mesh.ok()) continue;              // the reader's own tests cover its refusals
    if (!mesh->tags.empty()) continue;     // creases/corners: issue 5
    if (!loopbound::subdiv::subdivideOnce(*mesh).ok()) continue;  // open or non-manifold
    expectMatchesOpenSubdiv(*mesh, levelsFor(mesh->triangles.size()), name);
    tested.insert(name);
  }
  // The closed, untagged triangle meshes of MANIFEST.md must all have been compared.
  for (const char* required :
       {"armadillo.obj", "bumpy.obj", "cheburashka.obj", "fandisk.obj", "fuze.obj", "icosphere_1280.obj",
        "koala_600.obj", "koala_low_resolution.obj", "spot_low_resolution.obj", "torus.obj", "wingnut.obj",
        "opensubdiv/loop_cube.obj", "opensubdiv/loop_tetrahedron.obj", "opensubdiv/loop_icosahedron.obj"})
    if (fs::exists(dir / required)) {
      EXPECT_TRUE(tested.count(required)) << required << " was not compared";
    }
}

/// Open meshes (boundary rules VTX_BOUNDARY_EDGE_ONLY, StepOptions::allowBoundary): every
/// untagged manifold one; smaller cap, the closed ones are the main course.
TEST(UniformShared, MatchesOpenSubdivOnOpenRealMeshes) {
  const fs::path dir = LOOPBOUND_SHARED_DATA_DIR;
  if (!fs::is_directory(dir)) GTEST_SKIP() << dir << " is missing";
  loopbound::subdiv::StepOptions open;
  open.allowBoundary = true;
  int tested = 0;
  for (const fs::path& file : sharedObjFiles(dir)) {
    auto mesh = loopbound::readMesh(file);
    if (!mesh.ok() || !mesh->tags.empty()) continue;
    if (loopbound::subdiv::subdivideOnce(*mesh).ok()) continue;  // closed: the test above
    if (!loopbound::subdiv::subdivideOnce(*mesh, open).ok()) continue;  // non-manifold
    expectMatchesOpenSubdiv(*mesh, levelsFor(mesh->triangles.size(), 150'000), fs::relative(file, dir).generic_string());
    ++tested;
  }
  EXPECT_GE(tested, 5) << "expected the open meshes of MANIFEST.md (alligator, face, opensubdiv/loop_pole8, ...)";
}

}  // namespace
