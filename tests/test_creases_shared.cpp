// Creases, corners and boundaries in uniform refinement against OpenSubdiv Far on the real
// meshes of LOOPBOUND_SHARED_DATA_DIR (MANIFEST.md): every tagged or open OpenSubdiv shape
// (opensubdiv/loop_*.obj, with their `t crease` / `t corner` / `t interpolateboundary`
// tags as given) and the open scanned meshes cube_no_bottom, alligator, demosthenes-low-res
// and face, also with EDGE_AND_CORNER and with semi-sharp creases added. Refined and limit
// positions and limit normals to 1e-12 of the bounding-box diagonal, levels 1..4 (fewer for
// large meshes, to keep the program near 30 s). Non-manifold shapes must be refused.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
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

fs::path sharedDir() { return fs::path(LOOPBOUND_SHARED_DATA_DIR); }


using loopbound::testing::expectMatchesOpenSubdiv;
using loopbound::testing::levelsFor;

std::vector<std::array<loopbound::Index, 2>> someEdges(const TriangleMesh& mesh, std::size_t every) {
  std::vector<std::array<loopbound::Index, 2>> edges;
  for (std::size_t f = 0; f < mesh.triangles.size(); f += every) {
    const auto& t = mesh.triangles[f];
    edges.push_back({t[0], t[1]});
  }
  return edges;
}

TEST(CreasesShared, OpenSubdivShapesWithTheirTags) {
  const fs::path dir = sharedDir() / "opensubdiv";
  if (!fs::is_directory(dir)) GTEST_SKIP() << dir << " is missing";
  int tested = 0, tagged = 0, refused = 0;
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(dir))
    if (entry.path().extension() == ".obj") files.push_back(entry.path());
  std::sort(files.begin(), files.end());
  for (const fs::path& path : files) {
    auto mesh = loopbound::readMesh(path);
    ASSERT_TRUE(mesh.ok()) << mesh.error().what();
    const std::string name = "opensubdiv/" + path.filename().string();
    loopbound::subdiv::StepOptions options;
    options.allowBoundary = true;
    auto step = loopbound::subdiv::subdivideOnce(*mesh, options);
    if (!step.ok()) {
      // Only the non-manifold shape may be refused, and with a message naming the element.
      EXPECT_NE(path.filename().string().find("nonman"), std::string::npos) << name << ": " << step.error().what();
      EXPECT_NE(step.error().what().find("non-manifold"), std::string::npos) << step.error().what();
      ++refused;
      continue;
    }
    expectMatchesOpenSubdiv(*mesh, levelsFor(mesh->triangles.size(), 200'000), name);
    ++tested;
    if (!mesh->tags.creases.empty() || !mesh->tags.corners.empty()) ++tagged;
  }
  EXPECT_GE(tested, 14);
  EXPECT_GE(tagged, 5);  // cube_creases0/1, fvar_bound2, icos_infsharp/semisharp, triangle_edgeonly
  EXPECT_EQ(refused, 1);
}

TEST(CreasesShared, OpenScannedMeshes) {
  if (!fs::is_directory(sharedDir())) GTEST_SKIP() << sharedDir() << " is missing";
  struct Case {
    const char* file;
    std::size_t cap;
  };
  for (const Case& c : {Case{"cube_no_bottom.obj", 200'000}, Case{"alligator.obj", 400'000},
                        Case{"demosthenes-low-res.obj", 300'000}, Case{"face.obj", 900'000}}) {
    auto mesh = loopbound::readMesh(sharedDir() / c.file);
    ASSERT_TRUE(mesh.ok()) << mesh.error().what();
    const int levels = levelsFor(mesh->triangles.size(), c.cap);
    expectMatchesOpenSubdiv(*mesh, levels, c.file);
    TriangleMesh corners = *mesh;
    corners.tags.interpolateBoundary = 1;  // EDGE_AND_CORNER
    const std::vector<float> sharpness = {0.5f, 1.5f, 3.0f, 10.0f, 2.25f};
    std::size_t k = 0;
    for (const auto& e : someEdges(*mesh, 7)) corners.tags.creases.push_back({e[0], e[1], sharpness[k++ % sharpness.size()]});
    corners.tags.corners.push_back({corners.triangles[0][2], 1.75f});
    expectMatchesOpenSubdiv(corners, levels, std::string(c.file) + ", EDGE_AND_CORNER + creases");
    if (c.cap <= 400'000) {
      corners.tags.creaseMethod = 1;
      expectMatchesOpenSubdiv(corners, std::max(1, levels - 1), std::string(c.file) + ", ... Chaikin");
    }
  }
}

}  // namespace
