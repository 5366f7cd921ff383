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

#include "osd_compare_util.h"
#include "loopbound/mesh/io.h"
#include "loopbound/subdiv/uniform.h"
#include "loopbound/verify/osd_reference.h"

namespace {

using loopbound::TriangleMesh;
using loopbound::Vec3d;
namespace fs = std::filesystem;


/// Levels so that the finest level has at most `cap` triangles (keeps the program near 30 s).
int levelsFor(std::size_t triangles, std::size_t cap = 400'000) { return loopbound::testing::levelsFor(triangles, cap); }

using loopbound::testing::expectMatchesOpenSubdiv;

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
