// Tests of the render module: camera projection (against hand-derived pinhole values and
// round trips), projection bounds used by view-dependent refinement, the renderer's image
// statistics (silhouette coverage against the analytic projected disk of a sphere,
// determinism across runs and thread counts), PNG output (read back with stb_image), and
// exact closest-point queries against brute force.
#include <gtest/gtest.h>

#include <stb/stb_image.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <random>
#include <set>

#include "loopbound/mesh/io.h"
#include "loopbound/mesh/validate.h"
#include "loopbound/refine/adaptive.h"
#include "loopbound/render/camera.h"
#include "loopbound/render/closest_point.h"
#include "loopbound/render/render.h"
#include "loopbound/render/view_dependent.h"
#include "loopbound/verify/osd_reference.h"

namespace lb = loopbound;
namespace lr = loopbound::render;
using lb::Vec2d;
using lb::Vec3d;

namespace {

// ---- Meshes built here, independent of the other modules ------------------------------

// Icosahedron refined `levels` times by edge midpoints pushed to the unit sphere: a closed,
// outward-oriented mesh inscribed in the unit sphere.
lb::TriangleMesh icosphere(int levels) {
  const double g = (1.0 + std::sqrt(5.0)) / 2.0;
  lb::TriangleMesh mesh;
  mesh.positions = {{-1, g, 0}, {1, g, 0},  {-1, -g, 0}, {1, -g, 0}, {0, -1, g}, {0, 1, g},
                    {0, -1, -g}, {0, 1, -g}, {g, 0, -1},  {g, 0, 1},  {-g, 0, -1}, {-g, 0, 1}};
  for (auto& p : mesh.positions) p = glm::normalize(p);
  mesh.triangles = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                    {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                    {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                    {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (int level = 0; level < levels; ++level) {
    std::map<std::pair<lb::Index, lb::Index>, lb::Index> midpoints;
    const auto midpoint = [&](lb::Index a, lb::Index b) {
      const auto key = std::minmax(a, b);
      const auto [it, inserted] = midpoints.try_emplace({key.first, key.second}, 0);
      if (inserted) {
        it->second = static_cast<lb::Index>(mesh.positions.size());
        mesh.positions.push_back(glm::normalize(mesh.positions[a] + mesh.positions[b]));
      }
      return it->second;
    };
    std::vector<lb::Triangle> next;
    for (const auto& t : mesh.triangles) {
      const lb::Index m01 = midpoint(t[0], t[1]), m12 = midpoint(t[1], t[2]),
                      m20 = midpoint(t[2], t[0]);
      next.push_back({t[0], m01, m20});
      next.push_back({m01, t[1], m12});
      next.push_back({m20, m12, t[2]});
      next.push_back({m01, m12, m20});
    }
    mesh.triangles = std::move(next);
  }
  return mesh;
}

// Random triangles ("soup") of sizes around `size` scattered in a cube of side `extent`
// centred at `offset`.
lb::TriangleMesh triangleSoup(std::size_t count, double extent, double size, Vec3d offset,
                              std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> unit(-0.5, 0.5);
  lb::TriangleMesh mesh;
  for (std::size_t t = 0; t < count; ++t) {
    const Vec3d centre = offset + extent * Vec3d{unit(rng), unit(rng), unit(rng)};
    const auto base = static_cast<lb::Index>(mesh.positions.size());
    for (int k = 0; k < 3; ++k)
      mesh.positions.push_back(centre + size * Vec3d{unit(rng), unit(rng), unit(rng)});
    mesh.triangles.push_back({base, base + 1, base + 2});
  }
  return mesh;
}

// ---- Independent reference for point-triangle distance ----------------------------------
// Not Ericson's region walk: project onto the plane, accept if inside (barycentric
// coordinates from areas), else the best of the three segments.
Vec3d referenceClosestOnSegment(const Vec3d& p, const Vec3d& a, const Vec3d& b) {
  const Vec3d d = b - a;
  const double t = std::clamp(glm::dot(p - a, d) / glm::dot(d, d), 0.0, 1.0);
  return a + t * d;
}
double referenceDistance(const Vec3d& p, const Vec3d& a, const Vec3d& b, const Vec3d& c) {
  const Vec3d n = glm::normalize(glm::cross(b - a, c - a));
  const Vec3d q = p - glm::dot(p - a, n) * n;
  const double total = glm::dot(glm::cross(b - a, c - a), n);
  const double wa = glm::dot(glm::cross(c - b, q - b), n) / total;
  const double wb = glm::dot(glm::cross(a - c, q - c), n) / total;
  const double wc = 1.0 - wa - wb;
  if (wa >= 0.0 && wb >= 0.0 && wc >= 0.0) return glm::length(p - q);
  return std::min({glm::length(p - referenceClosestOnSegment(p, a, b)),
                   glm::length(p - referenceClosestOnSegment(p, b, c)),
                   glm::length(p - referenceClosestOnSegment(p, c, a))});
}

double bruteForceDistance(const lb::TriangleMesh& mesh, const Vec3d& p) {
  double best = lb::kInfinity;
  for (const auto& t : mesh.triangles)
    best = std::min(best, referenceDistance(p, mesh.positions[t[0]], mesh.positions[t[1]],
                                            mesh.positions[t[2]]));
  return best;
}

lr::Camera testCamera(int width = 64, int height = 48) {
  lr::Camera camera;
  camera.eye = {0.0, 0.0, 4.0};
  camera.target = {0.0, 0.0, 0.0};
  camera.up = {0.0, 1.0, 0.0};
  camera.verticalFovDegrees = 45.0;
  camera.width = width;
  camera.height = height;
  return camera;
}

bool isBackground(const std::uint8_t* px, const lr::Rgb& bg) {
  return px[0] == std::lround(255 * bg.r) && px[1] == std::lround(255 * bg.g) &&
         px[2] == std::lround(255 * bg.b);
}

}  // namespace

// ---- Camera ---------------------------------------------------------------------------

TEST(Camera, ProjectsLikeAHandComputedPinhole) {
  // fov 90° over 100 px: focal length 50 px. Eye on +z looking at the origin.
  lr::Camera camera;
  camera.eye = {0, 0, 5};
  camera.target = {0, 0, 0};
  camera.up = {0, 1, 0};
  camera.verticalFovDegrees = 90.0;
  camera.width = 200;
  camera.height = 100;
  ASSERT_TRUE(camera.valid());
  EXPECT_NEAR(camera.focalLengthPixels(), 50.0, 1e-12);
  const lr::Projection right = camera.project({1, 0, 0});
  EXPECT_NEAR(right.depth, 5.0, 1e-12);
  EXPECT_NEAR(right.pixel.x, 100.0 + 50.0 / 5.0, 1e-12);
  EXPECT_NEAR(right.pixel.y, 50.0, 1e-12);
  const lr::Projection up = camera.project({0, 1, 0});  // image y grows downward
  EXPECT_NEAR(up.pixel.x, 100.0, 1e-12);
  EXPECT_NEAR(up.pixel.y, 50.0 - 10.0, 1e-12);
  EXPECT_LE(camera.project({0, 0, 6}).depth, 0.0);  // behind the eye
  EXPECT_NEAR(camera.pixelSizeAtDepth(5.0), 0.1, 1e-15);
}

TEST(Camera, ProjectAndUnprojectRoundTrip) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 200; ++trial) {
    lr::Camera camera;
    camera.eye = 3.0 * Vec3d{u(rng), u(rng), u(rng)};
    camera.target = Vec3d{u(rng), u(rng), u(rng)};
    camera.up = Vec3d{u(rng), u(rng), u(rng)};
    camera.verticalFovDegrees = 20.0 + 100.0 * (u(rng) + 1.0) / 2.0;
    camera.width = 320 + trial;
    camera.height = 240;
    if (!camera.valid()) continue;
    const Vec2d pixel{(u(rng) + 1.0) * 0.5 * camera.width, (u(rng) + 1.0) * 0.5 * camera.height};
    const double depth = 0.1 + 10.0 * (u(rng) + 1.0);
    const Vec3d world = camera.unproject(pixel, depth);
    const lr::Projection back = camera.project(world);
    EXPECT_NEAR(back.depth, depth, 1e-9 * depth);
    EXPECT_NEAR(back.pixel.x, pixel.x, 1e-8);
    EXPECT_NEAR(back.pixel.y, pixel.y, 1e-8);
    // The primary ray through the pixel passes through the world point.
    const Vec3d dir = camera.rayDirection(pixel);
    const Vec3d along = world - camera.eye;
    EXPECT_NEAR(glm::length(glm::cross(dir, along)), 0.0, 1e-9 * glm::length(along));
    EXPECT_GT(glm::dot(dir, along), 0.0);
  }
}

TEST(Camera, InvalidCamerasAreRecognised) {
  lr::Camera camera = testCamera();
  EXPECT_TRUE(camera.valid());
  lr::Camera same = camera;
  same.target = same.eye;
  EXPECT_FALSE(same.valid());
  lr::Camera parallel = camera;
  parallel.up = camera.target - camera.eye;
  EXPECT_FALSE(parallel.valid());
  lr::Camera fov = camera;
  fov.verticalFovDegrees = 180.0;
  EXPECT_FALSE(fov.valid());
  lr::Camera size = camera;
  size.width = 0;
  EXPECT_FALSE(size.valid());
}

TEST(Camera, LipschitzBoundDominatesMeasuredScreenDistances) {
  const lr::Camera camera = testCamera(800, 600);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 200; ++trial) {
    const Vec3d centre{2.0 * u(rng), 2.0 * u(rng), 1.5 * u(rng)};
    const double radius = 0.3 * (u(rng) + 1.0);
    const double bound = camera.projectionLipschitzBound(centre, radius);
    ASSERT_TRUE(std::isfinite(bound));
    double worst = 0.0;
    for (int k = 0; k < 200; ++k) {
      // Two points of the ball, uniform in its bounding cube, kept when inside.
      Vec3d p{u(rng), u(rng), u(rng)}, q{u(rng), u(rng), u(rng)};
      if (glm::length(p) > 1.0 || glm::length(q) > 1.0) continue;
      p = centre + radius * p;
      q = centre + radius * q;
      const double screen = glm::length(camera.project(p).pixel - camera.project(q).pixel);
      worst = std::max(worst, screen / glm::length(p - q));
    }
    EXPECT_LE(worst, bound);
  }
  // Tight for a tiny ball on the axis: f / depth.
  const double onAxis = camera.projectionLipschitzBound({0, 0, 0}, 1e-6);
  EXPECT_NEAR(onAxis, camera.focalLengthPixels() / 4.0, 1e-3 * onAxis);
  // A ball reaching the eye plane has no finite bound.
  EXPECT_EQ(camera.projectionLipschitzBound({0, 0, 3.5}, 1.0), lb::kInfinity);
}

TEST(Camera, FrustumTestIsConservative) {
  const lr::Camera camera = testCamera(640, 480);
  EXPECT_TRUE(camera.ballOutsideFrustum({0, 0, 6}, 1.0));   // behind the eye
  EXPECT_FALSE(camera.ballOutsideFrustum({0, 0, 0}, 0.5));  // at the target
  EXPECT_TRUE(camera.ballOutsideFrustum({50, 0, 0}, 1.0));  // far to the right
  EXPECT_TRUE(camera.ballOutsideFrustum({0, -50, 0}, 1.0));
  // Whenever a ball is declared outside, no point of it projects into the image.
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int outside = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const Vec3d centre{6.0 * u(rng), 6.0 * u(rng), 6.0 * u(rng)};
    const double radius = 0.5 * (u(rng) + 1.0);
    if (!camera.ballOutsideFrustum(centre, radius)) continue;
    ++outside;
    for (int k = 0; k < 100; ++k) {
      Vec3d d{u(rng), u(rng), u(rng)};
      if (glm::length(d) > 1.0) continue;
      const lr::Projection p = camera.project(centre + radius * d);
      const bool inImage = p.depth > 0.0 && p.pixel.x >= 0.0 && p.pixel.x <= camera.width &&
                           p.pixel.y >= 0.0 && p.pixel.y <= camera.height;
      EXPECT_FALSE(inImage) << "centre " << centre.x << " " << centre.y << " " << centre.z;
    }
  }
  EXPECT_GT(outside, 50);
}

TEST(Camera, DefaultCameraFramesTheWholeBox) {
  for (const Vec3d up : {Vec3d{0, 1, 0}, Vec3d{0, 0, 1}, Vec3d{1, 0, 0}}) {
    const Vec3d lo{-1.0, 2.0, 0.5}, hi{3.0, 2.5, 4.0};
    const lr::Camera camera = lr::frameBoundingBox(lo, hi, 320, 200, 40.0, up);
    ASSERT_TRUE(camera.valid());
    double minX = 1e9, maxX = -1e9, minY = 1e9, maxY = -1e9;
    for (int corner = 0; corner < 8; ++corner) {
      const Vec3d p{corner & 1 ? hi.x : lo.x, corner & 2 ? hi.y : lo.y, corner & 4 ? hi.z : lo.z};
      const lr::Projection proj = camera.project(p);
      ASSERT_GT(proj.depth, 0.0);
      EXPECT_GE(proj.pixel.x, 0.0);
      EXPECT_LE(proj.pixel.x, camera.width);
      EXPECT_GE(proj.pixel.y, 0.0);
      EXPECT_LE(proj.pixel.y, camera.height);
      minX = std::min(minX, proj.pixel.x);
      maxX = std::max(maxX, proj.pixel.x);
      minY = std::min(minY, proj.pixel.y);
      maxY = std::max(maxY, proj.pixel.y);
    }
    // Not a speck either: the box fills a reasonable part of the frame.
    EXPECT_GT(std::max((maxX - minX) / camera.width, (maxY - minY) / camera.height), 0.4);
  }
}

// ---- Colour maps ------------------------------------------------------------------------

TEST(ColorMap, ViridisMatchesMatplotlibSamples) {
  // matplotlib's viridis table at 0, 0.5 and 1.
  const struct { double t; float r, g, b; } samples[] = {{0.0, 0.267004f, 0.004874f, 0.329415f},
                                                        {0.5, 0.127568f, 0.566949f, 0.550556f},
                                                        {1.0, 0.993248f, 0.906157f, 0.143936f}};
  for (const auto& s : samples) {
    const lr::Rgb c = lr::viridis(s.t);
    EXPECT_NEAR(c.r, s.r, 0.02f) << s.t;
    EXPECT_NEAR(c.g, s.g, 0.02f) << s.t;
    EXPECT_NEAR(c.b, s.b, 0.02f) << s.t;
  }
  // Monotone in lightness (a perceptual map): green channel rises over the whole range.
  for (double t = 0.0; t < 1.0; t += 0.05) EXPECT_LT(lr::viridis(t).g, lr::viridis(t + 0.05).g);
}

TEST(ColorMap, LevelPaletteIsCategorical) {
  std::set<std::tuple<float, float, float>> colours;
  for (int level = 0; level < 10; ++level) {
    const lr::Rgb c = lr::levelColor(level);
    colours.insert({c.r, c.g, c.b});
  }
  EXPECT_EQ(colours.size(), 10u);
  const lr::Rgb a = lr::levelColor(3), b = lr::levelColor(13);
  EXPECT_EQ(a.r, b.r);
  EXPECT_EQ(a.g, b.g);
  EXPECT_EQ(a.b, b.b);
}

// ---- Renderer ---------------------------------------------------------------------------

TEST(Render, SphereSilhouetteCoversTheAnalyticDisk) {
  const lb::TriangleMesh sphere = icosphere(4);  // 5120 triangles, inscribed in r = 1
  const lr::Camera camera = testCamera(64, 48);
  lr::RenderOptions options;
  const auto result = lr::renderMesh(sphere, camera, options);
  ASSERT_TRUE(result.ok()) << result.error().what();
  const lr::Image& image = result->image;
  ASSERT_EQ(image.width, 64);
  ASSERT_EQ(image.height, 48);
  ASSERT_EQ(image.rgb.size(), 64u * 48u * 3u);

  // The unit sphere seen from distance 4 has a circular silhouette of angular radius
  // asin(1/4); in the image its radius is f tan(asin(1/4)) pixels.
  const double radiusPixels = camera.focalLengthPixels() * std::tan(std::asin(0.25));
  const double expected = std::numbers::pi * radiusPixels * radiusPixels / (64.0 * 48.0);
  std::size_t covered = 0;
  double brightness = 0.0;
  for (int y = 0; y < image.height; ++y)
    for (int x = 0; x < image.width; ++x) {
      const std::uint8_t* px = image.pixel(x, y);
      if (isBackground(px, options.background)) continue;
      ++covered;
      brightness += (px[0] + px[1] + px[2]) / 3.0;
      // Every covered pixel is the (grey) base colour shaded: channels in the base's order.
      EXPECT_GE(px[0], px[2]) << x << "," << y;
      // Inside the analytic disk (allow one pixel of rasterisation).
      const double dx = x + 0.5 - 32.0, dy = y + 0.5 - 24.0;
      EXPECT_LE(std::sqrt(dx * dx + dy * dy), radiusPixels + 1.0);
    }
  const double coverage = static_cast<double>(covered) / (64.0 * 48.0);
  EXPECT_GT(coverage, 0.93 * expected);
  EXPECT_LT(coverage, 1.03 * expected);
  EXPECT_DOUBLE_EQ(result->stats.coverage, coverage);
  EXPECT_EQ(result->stats.rays, 64u * 48u);
  const double meanBrightness = brightness / static_cast<double>(covered);
  EXPECT_GT(meanBrightness, 60.0);
  EXPECT_LT(meanBrightness, 235.0);
  // Lit from the front: the centre is brighter than the rim.
  const std::uint8_t* centre = image.pixel(32, 24);
  const std::uint8_t* rim = image.pixel(32 + static_cast<int>(radiusPixels) - 1, 24);
  EXPECT_GT(centre[1], rim[1]);
  EXPECT_GE(result->stats.bvhBuildSeconds, 0.0);
  EXPECT_GT(result->stats.traceSeconds, 0.0);
}

TEST(Render, DeterministicAcrossRunsAndThreadCounts) {
  const lb::TriangleMesh sphere = icosphere(3);
  const lr::Camera camera = testCamera(64, 48);
  lr::RenderOptions options;
  options.samplesPerPixel = 5;
  options.wireframe = true;
  const auto first = lr::renderMesh(sphere, camera, options);
  const auto second = lr::renderMesh(sphere, camera, options);
  ASSERT_TRUE(first.ok() && second.ok());
  EXPECT_EQ(first->image.rgb, second->image.rgb);
  {
    const tbb::global_control serial(tbb::global_control::max_allowed_parallelism, 1);
    const auto third = lr::renderMesh(sphere, camera, options);
    ASSERT_TRUE(third.ok());
    EXPECT_EQ(first->image.rgb, third->image.rgb);
  }
  // Jittered supersampling softens the silhouette: some pixels are partial mixes.
  const auto single = lr::renderMesh(sphere, camera, lr::RenderOptions{});
  ASSERT_TRUE(single.ok());
  EXPECT_NE(first->image.rgb, single->image.rgb);
  EXPECT_EQ(first->stats.rays, 64u * 48u * 5u);
}

TEST(Render, WireframeFlatAndColourModesChangeOnlyTheSurface) {
  const lb::TriangleMesh sphere = icosphere(2);  // 320 triangles: visible edges at 64x48
  const lr::Camera camera = testCamera(64, 48);
  lr::RenderOptions plain;
  const auto base = lr::renderMesh(sphere, camera, plain);
  ASSERT_TRUE(base.ok());

  lr::RenderOptions wire = plain;
  wire.wireframe = true;
  const auto wired = lr::renderMesh(sphere, camera, wire);
  ASSERT_TRUE(wired.ok());
  std::size_t wirePixels = 0;
  for (std::size_t i = 0; i < base->image.numPixels(); ++i) {
    const std::uint8_t* a = base->image.rgb.data() + 3 * i;
    const std::uint8_t* b = wired->image.rgb.data() + 3 * i;
    if (isBackground(a, plain.background)) {
      EXPECT_TRUE(isBackground(b, plain.background));  // wires only on the surface
      continue;
    }
    if (std::memcmp(a, b, 3) != 0) {
      ++wirePixels;
      // The (dark) wire colour is blended in: every channel gets darker.
      for (int k = 0; k < 3; ++k) EXPECT_LT(b[k], a[k]);
    }
  }
  EXPECT_GT(wirePixels, 20u);
  EXPECT_LT(wirePixels, static_cast<std::size_t>(0.8 * base->stats.coverage * 64 * 48));

  lr::RenderOptions flat = plain;
  flat.shading = lr::Shading::Flat;
  const auto faceted = lr::renderMesh(sphere, camera, flat);
  ASSERT_TRUE(faceted.ok());
  EXPECT_NE(faceted->image.rgb, base->image.rgb);
  EXPECT_DOUBLE_EQ(faceted->stats.coverage, base->stats.coverage);

  // Level colours: alternate two levels; both hues appear.
  std::vector<int> levels(sphere.numTriangles());
  for (std::size_t t = 0; t < levels.size(); ++t) levels[t] = static_cast<int>(t % 2);
  lr::RenderOptions byLevel = plain;
  byLevel.colorMode = lr::ColorMode::Level;
  const auto levelled = lr::renderMesh(sphere, camera, byLevel, {levels, {}});
  ASSERT_TRUE(levelled.ok()) << levelled.error().what();
  std::size_t bluish = 0, orangish = 0;  // Tableau 10 level 0 is blue, level 1 orange
  for (std::size_t i = 0; i < levelled->image.numPixels(); ++i) {
    const std::uint8_t* px = levelled->image.rgb.data() + 3 * i;
    if (isBackground(px, plain.background)) continue;
    if (px[2] > px[0]) ++bluish;
    if (px[0] > px[2]) ++orangish;
  }
  EXPECT_GT(bluish, 50u);
  EXPECT_GT(orangish, 50u);

  std::vector<double> bounds(sphere.numTriangles());
  for (std::size_t t = 0; t < bounds.size(); ++t) bounds[t] = 1e-3 * static_cast<double>(t);
  lr::RenderOptions byBound = plain;
  byBound.colorMode = lr::ColorMode::Bound;
  const auto bounded = lr::renderMesh(sphere, camera, byBound, {{}, bounds});
  ASSERT_TRUE(bounded.ok()) << bounded.error().what();
  EXPECT_NE(bounded->image.rgb, base->image.rgb);
}

TEST(Render, WiresOfLargeTrianglesHaveTheWireColour) {
  // Two triangles filling much of the image: their diagonal and border are drawn opaque
  // in the wire colour, the interior is untouched.
  lb::TriangleMesh square;
  square.positions = {{-1, -1, 0}, {1, -1, 0}, {1, 1, 0}, {-1, 1, 0}};
  square.triangles = {{0, 1, 2}, {0, 2, 3}};
  lr::Camera camera = testCamera(64, 48);
  camera.eye = {0, 0, 3};
  lr::RenderOptions options;
  options.wireframe = true;
  const auto result = lr::renderMesh(square, camera, options);
  ASSERT_TRUE(result.ok());
  const lr::Rgb wire = options.wireframeColor;
  std::size_t opaque = 0;
  for (std::size_t i = 0; i < result->image.numPixels(); ++i) {
    const std::uint8_t* px = result->image.rgb.data() + 3 * i;
    if (std::abs(px[0] - std::lround(255 * wire.r)) <= 1 &&
        std::abs(px[1] - std::lround(255 * wire.g)) <= 1 &&
        std::abs(px[2] - std::lround(255 * wire.b)) <= 1)
      ++opaque;
  }
  // The diagonal alone crosses ~27 pixel rows of the square (side 2 at depth 3: 2 f / 3 px).
  EXPECT_GT(opaque, 27u);
  EXPECT_LT(opaque, 400u);
  // The pixel a quarter along the other diagonal is inside a triangle, far from every edge.
  const lr::Projection inside = camera.project({-0.4, -0.4 + 0.8, 0});
  const std::uint8_t* px = result->image.pixel(static_cast<int>(inside.pixel.x),
                                               static_cast<int>(inside.pixel.y));
  EXPECT_GT(px[1], 100);
}

TEST(Render, UsesGivenVertexNormalsForSmoothShading) {
  // A flat square whose given normals tilt away from the viewer on one side: the smooth
  // shading must follow them (darker there), flat shading must not.
  lb::TriangleMesh square;
  square.positions = {{-1, -1, 0}, {1, -1, 0}, {1, 1, 0}, {-1, 1, 0}};
  square.triangles = {{0, 1, 2}, {0, 2, 3}};
  const Vec3d tilted = glm::normalize(Vec3d{1.0, 0.0, 0.3});
  square.normals = {{0, 0, 1}, tilted, tilted, {0, 0, 1}};
  lr::Camera camera = testCamera(64, 48);
  camera.eye = {0, 0, 3};
  lr::RenderOptions smooth;
  smooth.ambient = 0.0;
  const auto a = lr::renderMesh(square, camera, smooth);
  ASSERT_TRUE(a.ok());
  const std::uint8_t* left = a->image.pixel(24, 24);
  const std::uint8_t* right = a->image.pixel(40, 24);
  EXPECT_GT(left[1], right[1] + 10);
  lr::RenderOptions flat = smooth;
  flat.shading = lr::Shading::Flat;
  const auto b = lr::renderMesh(square, camera, flat);
  ASSERT_TRUE(b.ok());
  EXPECT_NEAR(b->image.pixel(24, 24)[1], b->image.pixel(40, 24)[1], 3);
}

TEST(Render, BadInputIsAnErrorNotACrash) {
  lb::TriangleMesh sphere = icosphere(1);
  sphere.sourceName = "sphere.obj";
  const lr::Camera camera = testCamera();
  lr::Camera broken = camera;
  broken.target = broken.eye;
  EXPECT_FALSE(lr::renderMesh(sphere, broken).ok());

  lr::RenderOptions byLevel;
  byLevel.colorMode = lr::ColorMode::Level;
  EXPECT_FALSE(lr::renderMesh(sphere, camera, byLevel).ok());  // no levels given
  const std::vector<int> tooFew(3, 0);
  EXPECT_FALSE(lr::renderMesh(sphere, camera, byLevel, {tooFew, {}}).ok());

  lr::RenderOptions zeroSamples;
  zeroSamples.samplesPerPixel = 0;
  EXPECT_FALSE(lr::renderMesh(sphere, camera, zeroSamples).ok());

  lb::TriangleMesh outOfRange = sphere;
  outOfRange.triangles[7][1] = 1000;
  const auto error = lr::renderMesh(outOfRange, camera);
  ASSERT_FALSE(error.ok());
  EXPECT_NE(error.error().what().find("sphere.obj"), std::string::npos);
  EXPECT_NE(error.error().what().find("triangle 7"), std::string::npos);

  lb::TriangleMesh badNormals = sphere;
  badNormals.normals.resize(2);
  EXPECT_FALSE(lr::renderMesh(badNormals, camera).ok());

  lb::TriangleMesh nan = sphere;
  nan.positions[4].y = std::nan("");
  const auto nanError = lr::renderMesh(nan, camera);
  ASSERT_FALSE(nanError.ok());
  EXPECT_NE(nanError.error().what().find("vertex 4"), std::string::npos);

  EXPECT_FALSE(lr::renderMesh(lb::TriangleMesh{}, camera).ok());
}

// ---- PNG --------------------------------------------------------------------------------

TEST(Png, WrittenAtomicallyAndReadsBack) {
  const auto rendered = lr::renderMesh(icosphere(2), testCamera(64, 48));
  ASSERT_TRUE(rendered.ok());
  const std::filesystem::path dir =
      std::filesystem::path(LOOPBOUND_BINARY_DIR) / "test_render_png";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::filesystem::path path = dir / "sphere.png";
  ASSERT_TRUE(lr::writePng(path, rendered->image).ok());

  // Only the PNG is left in the directory (the temporary was renamed).
  std::size_t entries = 0;
  for ([[maybe_unused]] const auto& entry : std::filesystem::directory_iterator(dir)) ++entries;
  EXPECT_EQ(entries, 1u);

  std::ifstream in(path, std::ios::binary);
  std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(in)),
                                   std::istreambuf_iterator<char>());
  ASSERT_GT(bytes.size(), 33u);
  const unsigned char signature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  EXPECT_EQ(std::memcmp(bytes.data(), signature, 8), 0);
  EXPECT_EQ(std::memcmp(bytes.data() + 12, "IHDR", 4), 0);
  const auto be32 = [&](std::size_t at) {
    return (std::uint32_t{bytes[at]} << 24) | (std::uint32_t{bytes[at + 1]} << 16) |
           (std::uint32_t{bytes[at + 2]} << 8) | std::uint32_t{bytes[at + 3]};
  };
  EXPECT_EQ(be32(16), 64u);
  EXPECT_EQ(be32(20), 48u);

  int width = 0, height = 0, channels = 0;
  unsigned char* decoded = stbi_load(path.c_str(), &width, &height, &channels, 3);
  ASSERT_NE(decoded, nullptr);
  EXPECT_EQ(width, 64);
  EXPECT_EQ(height, 48);
  EXPECT_EQ(std::memcmp(decoded, rendered->image.rgb.data(), rendered->image.rgb.size()), 0);
  stbi_image_free(decoded);

  // Overwriting replaces the file; a missing directory is an error and creates nothing.
  ASSERT_TRUE(lr::writePng(path, rendered->image).ok());
  const auto missing = lr::writePng(dir / "no_such_dir" / "x.png", rendered->image);
  EXPECT_FALSE(missing.ok());
  EXPECT_FALSE(std::filesystem::exists(dir / "no_such_dir"));
  EXPECT_FALSE(lr::writePng(dir / "empty.png", lr::Image{}).ok());
  EXPECT_FALSE(std::filesystem::exists(dir / "empty.png"));
  std::filesystem::remove_all(dir);
}

// ---- Closest points ---------------------------------------------------------------------

TEST(ClosestPoint, TriangleRegionsMatchTheReference) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 20000; ++trial) {
    const Vec3d a{u(rng), u(rng), u(rng)}, b{u(rng), u(rng), u(rng)}, c{u(rng), u(rng), u(rng)};
    if (glm::length(glm::cross(b - a, c - a)) < 1e-3) continue;
    const Vec3d p = 2.0 * Vec3d{u(rng), u(rng), u(rng)};
    const Vec3d q = lr::closestPointOnTriangle(p, a, b, c);
    EXPECT_NEAR(glm::length(p - q), referenceDistance(p, a, b, c), 1e-12);
    // q lies on the triangle: its barycentric coordinates are in [0, 1].
    const Vec3d n = glm::cross(b - a, c - a);
    EXPECT_NEAR(glm::dot(q - a, n), 0.0, 1e-12 * glm::length(n));
  }
  // Degenerate triangles: a segment, and a point.
  const Vec3d p{0.3, 1.0, 0.0};
  EXPECT_NEAR(glm::length(p - lr::closestPointOnTriangle(p, {0, 0, 0}, {1, 0, 0}, {2, 0, 0})),
              1.0, 1e-15);
  EXPECT_NEAR(glm::length(p - lr::closestPointOnTriangle(p, {1, 1, 1}, {1, 1, 1}, {1, 1, 1})),
              glm::length(p - Vec3d{1, 1, 1}), 1e-15);
}

TEST(ClosestPoint, QueryMatchesBruteForce) {
  struct Case {
    const char* name;
    lb::TriangleMesh mesh;
    double pointSpread;
    Vec3d centre;
  };
  std::vector<Case> cases;
  cases.push_back({"icosphere", icosphere(3), 1.5, {0, 0, 0}});
  cases.push_back({"soup", triangleSoup(2000, 2.0, 0.2, {0, 0, 0}, 17), 2.0, {0, 0, 0}});
  // Tiny triangles far from the origin: float rounding of Embree's copy is comparable to
  // the triangle size, which the culling slack must absorb.
  cases.push_back({"far tiny soup", triangleSoup(1000, 0.05, 0.002, {1e4, -2e4, 3e4}, 23), 0.05,
                   {1e4, -2e4, 3e4}});
  std::mt19937 rng(29);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (const Case& c : cases) {
    const auto query = lr::ClosestPointQuery::build(c.mesh);
    ASSERT_TRUE(query.ok()) << c.name << ": " << query.error().what();
    EXPECT_EQ(query->numTriangles(), c.mesh.numTriangles());
    std::vector<Vec3d> points;
    for (int k = 0; k < 400; ++k)
      points.push_back(c.centre + c.pointSpread * Vec3d{u(rng), u(rng), u(rng)});
    // Points on the surface too (distance 0).
    for (std::size_t t = 0; t < c.mesh.numTriangles(); t += c.mesh.numTriangles() / 50) {
      const auto& tri = c.mesh.triangles[t];
      points.push_back((c.mesh.positions[tri[0]] + c.mesh.positions[tri[1]] +
                        c.mesh.positions[tri[2]]) / 3.0);
    }
    std::vector<lr::ClosestPoint> batch(points.size());
    query->closest(points, batch);
    const double scale = glm::length(c.centre) + c.pointSpread;
    for (std::size_t k = 0; k < points.size(); ++k) {
      const double expected = bruteForceDistance(c.mesh, points[k]);
      const lr::ClosestPoint single = query->closest(points[k]);
      ASSERT_LT(single.triangle, c.mesh.numTriangles());
      EXPECT_NEAR(single.distance, expected, 1e-12 * scale) << c.name << " point " << k;
      EXPECT_EQ(batch[k].distance, single.distance);
      EXPECT_EQ(batch[k].triangle, single.triangle);
      // The reported point is at the reported distance and on the reported triangle.
      EXPECT_NEAR(glm::length(points[k] - single.point), single.distance, 1e-12 * scale);
      const auto& tri = c.mesh.triangles[single.triangle];
      EXPECT_NEAR(referenceDistance(single.point, c.mesh.positions[tri[0]],
                                    c.mesh.positions[tri[1]], c.mesh.positions[tri[2]]),
                  0.0, 1e-12 * scale);
    }
  }
}

TEST(ClosestPoint, BadMeshesAreErrors) {
  lb::TriangleMesh empty;
  EXPECT_FALSE(lr::ClosestPointQuery::build(empty).ok());
  lb::TriangleMesh broken = icosphere(0);
  broken.triangles[2][0] = 99;
  broken.sourceName = "broken.obj";
  const auto result = lr::ClosestPointQuery::build(broken);
  ASSERT_FALSE(result.ok());
  EXPECT_NE(result.error().what().find("triangle 2"), std::string::npos);
}

// ---- View-dependent refinement (Sec. 5.1) -------------------------------------------------

namespace {

// A bound whose component box is [-m_c, m_c] and whose norm exceeds the box's by `excess`
// (the refiner's round-off slack goes to the norm only).
lb::bounds::PatchBound makeBound(Vec3d magnitude, double excess) {
  lb::bounds::PatchBound b;
  for (int c = 0; c < 3; ++c) b.component[c] = lb::Interval(-magnitude[c], magnitude[c]);
  b.norm = glm::length(magnitude) + excess;
  return b;
}

}  // namespace

TEST(ViewDependent, ScreenBoundDominatesProjectedErrorVectors) {
  const lr::Camera camera = lr::frameBoundingBox({-1, -1, -1}, {1, 1, 1}, 320, 240);
  std::mt19937 rng(41);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int checked = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const Vec3d centre{u(rng), u(rng), u(rng)};
    const double size = 0.2 * (u(rng) + 1.1);
    const std::array<Vec3d, 3> tri = {centre + size * Vec3d{u(rng), u(rng), u(rng)},
                                      centre + size * Vec3d{u(rng), u(rng), u(rng)},
                                      centre + size * Vec3d{u(rng), u(rng), u(rng)}};
    const Vec3d magnitude = 0.05 * Vec3d{u(rng) + 1.0, u(rng) + 1.0, u(rng) + 1.0};
    const double excess = 0.01 * (u(rng) + 1.0);
    const lb::bounds::PatchBound bound = makeBound(magnitude, excess);
    const double pixels = lr::screenSpaceErrorBound(camera, bound, tri);
    ASSERT_TRUE(std::isfinite(pixels));
    // Points of the triangle moved by error vectors the bound allows (box corners and
    // random box points, plus a ball of the excess): their image moves at most `pixels`.
    for (int k = 0; k < 60; ++k) {
      double a = (u(rng) + 1.0) / 2.0, b = (u(rng) + 1.0) / 2.0;
      if (a + b > 1.0) {
        a = 1.0 - a;
        b = 1.0 - b;
      }
      const Vec3d q = tri[0] + a * (tri[1] - tri[0]) + b * (tri[2] - tri[0]);
      Vec3d d = k < 8 ? Vec3d{k & 1 ? 1.0 : -1.0, k & 2 ? 1.0 : -1.0, k & 4 ? 1.0 : -1.0}
                      : Vec3d{u(rng), u(rng), u(rng)};
      d *= magnitude;
      Vec3d ball{u(rng), u(rng), u(rng)};
      if (glm::length(ball) > 0.0) d += excess * glm::normalize(ball);
      const lr::Projection from = camera.project(q), to = camera.project(q + d);
      ASSERT_GT(from.depth, 0.0);
      ASSERT_GT(to.depth, 0.0);
      const bool visible = from.pixel.x >= 0 && from.pixel.x <= camera.width &&
                           from.pixel.y >= 0 && from.pixel.y <= camera.height;
      if (pixels == 0.0) {
        EXPECT_FALSE(visible);  // declared invisible: really outside the image
        continue;
      }
      EXPECT_LE(glm::length(to.pixel - from.pixel), pixels);
      ++checked;
    }
  }
  EXPECT_GT(checked, 10000);
}

TEST(ViewDependent, ErrorAlongTheViewRayCostsLittle) {
  // A small triangle at the image centre facing the camera: an error purely along the view
  // direction barely moves its image, an error across it moves it fully (the paper's
  // projection of (e_x, e_y, e_z) into the view plane).
  lr::Camera camera = testCamera(800, 600);  // eye (0, 0, 4), looking down -z
  const std::array<Vec3d, 3> tri = {Vec3d{-0.01, -0.01, 0}, Vec3d{0.01, -0.01, 0},
                                    Vec3d{0, 0.01, 0}};
  const double e = 0.01;
  const double along = lr::screenSpaceErrorBound(camera, makeBound({0, 0, e}, 0.0), tri);
  const double across = lr::screenSpaceErrorBound(camera, makeBound({e, 0, 0}, 0.0), tri);
  const double lipschitz = e * camera.focalLengthPixels() / 4.0;  // |d| f / z at the centre
  EXPECT_NEAR(across, lipschitz, 0.02 * lipschitz);
  EXPECT_LT(along, 0.05 * across);
  EXPECT_GT(along, 0.0);

  // Outside the frustum: may stay coarse (0); reaching the eye plane: no finite bound.
  const std::array<Vec3d, 3> behind = {Vec3d{0, 0, 6}, Vec3d{0.1, 0, 6}, Vec3d{0, 0.1, 6}};
  EXPECT_EQ(lr::screenSpaceErrorBound(camera, makeBound({e, e, e}, 0.0), behind), 0.0);
  const std::array<Vec3d, 3> crossing = {Vec3d{0, 0, 3.95}, Vec3d{0.1, 0, 4.05},
                                         Vec3d{0, 0.1, 4.0}};
  EXPECT_EQ(lr::screenSpaceErrorBound(camera, makeBound({e, e, e}, 0.0), crossing),
            lb::kInfinity);
  lb::bounds::PatchBound unbounded = makeBound({e, e, e}, 0.0);
  unbounded.norm = lb::kInfinity;
  EXPECT_EQ(lr::screenSpaceErrorBound(camera, unbounded, tri), lb::kInfinity);

  // The criterion splits exactly when the bound exceeds the pixel budget.
  const auto criterion = lr::screenSpaceCriterion(camera, 0.5 * (along + across));
  EXPECT_FALSE(criterion(makeBound({0, 0, e}, 0.0), tri));
  EXPECT_TRUE(criterion(makeBound({e, 0, 0}, 0.0), tri));
}

TEST(ViewDependent, RefinedOutputIsWithinPixelsOfOpenSubdivLimitSamples) {
  // End to end (issue 6): refine data/demo.obj with only the screen-space criterion, then
  // project exact OpenSubdiv limit points (Far uniform level 4 + PrimvarRefiner::Limit)
  // through the same camera: each visible one lies within P pixels of the projected output.
  // (The nearest projected output triangle is measured, a lower bound of the deviation from
  // the sample's own triangle: a refinement too coarse at the silhouette still fails.)
  auto input = lb::readMesh(std::filesystem::path(LOOPBOUND_DATA_DIR) / "demo.obj");
  ASSERT_TRUE(input.ok()) << input.error().what();
  ASSERT_TRUE(lb::validateMesh(*input).ok());
  auto refiner = lb::refine::AdaptiveRefiner::build(*input);
  ASSERT_TRUE(refiner.ok()) << refiner.error().what();
  auto reference = lb::verify::OsdReference::build(*input);
  ASSERT_TRUE(reference.ok()) << reference.error().what();
  lb::verify::OsdUniformOptions sampling;
  sampling.levels = 4;
  const std::vector<Vec3d> samples = reference->refineUniform(sampling).limitPositions;
  ASSERT_GT(samples.size(), 10000u);

  Vec3d lo(lb::kInfinity), hi(-lb::kInfinity);
  for (const Vec3d& p : input->positions) {
    lo = glm::min(lo, p);
    hi = glm::max(hi, p);
  }
  lr::Camera overview = lr::frameBoundingBox(lo, hi, 240, 180);
  lr::Camera closeUp = overview;  // half the model off screen, the rest close
  closeUp.eye = overview.target + 0.45 * (overview.eye - overview.target);
  closeUp.target = overview.target + 0.3 * (hi - lo) * Vec3d{1, 0, 0};
  for (const auto& [name, camera, pixels] :
       {std::tuple{"overview", overview, 0.5}, std::tuple{"close-up", closeUp, 1.0}}) {
    lb::refine::RefineOptions options;
    options.eps = lb::kInfinity;
    options.maxLevel = 10;
    options.criterion = lr::screenSpaceCriterion(camera, pixels);
    const lb::refine::RefineResult result = refiner->refine(options);
    ASSERT_TRUE(result.met) << name << ": " << result.reason;

    // Projected output triangles, bucketed by 4-pixel cells over their expanded boxes.
    constexpr int kCell = 4;
    const int cellsX = camera.width / kCell + 2, cellsY = camera.height / kCell + 2;
    std::vector<std::vector<std::array<Vec3d, 3>>> cells(static_cast<std::size_t>(cellsX) * cellsY);
    const double reach = pixels + 0.01;
    for (const lb::Triangle& t : result.mesh.triangles) {
      std::array<Vec3d, 3> screen;
      bool front = true;
      for (int k = 0; k < 3; ++k) {
        const lr::Projection p = camera.project(result.mesh.positions[t[k]]);
        front = front && p.depth > 0.0;
        screen[k] = {p.pixel.x, p.pixel.y, 0.0};
      }
      if (!front) continue;
      const double x0 = std::min({screen[0].x, screen[1].x, screen[2].x}) - reach;
      const double x1 = std::max({screen[0].x, screen[1].x, screen[2].x}) + reach;
      const double y0 = std::min({screen[0].y, screen[1].y, screen[2].y}) - reach;
      const double y1 = std::max({screen[0].y, screen[1].y, screen[2].y}) + reach;
      if (x1 < 0 || y1 < 0 || x0 > camera.width || y0 > camera.height) continue;
      for (int cy = std::max(0, static_cast<int>(y0 / kCell)); cy <= std::min(cellsY - 1, static_cast<int>(y1 / kCell)); ++cy)
        for (int cx = std::max(0, static_cast<int>(x0 / kCell)); cx <= std::min(cellsX - 1, static_cast<int>(x1 / kCell)); ++cx)
          cells[static_cast<std::size_t>(cy) * cellsX + cx].push_back(screen);
    }
    std::size_t visible = 0;
    double worst = 0.0;
    for (const Vec3d& sample : samples) {
      const lr::Projection p = camera.project(sample);
      if (!(p.depth > 0.0) || p.pixel.x < 0 || p.pixel.y < 0 || p.pixel.x >= camera.width ||
          p.pixel.y >= camera.height)
        continue;
      ++visible;
      const Vec3d point{p.pixel.x, p.pixel.y, 0.0};
      double nearest = lb::kInfinity;
      for (const auto& tri : cells[static_cast<std::size_t>(p.pixel.y / kCell) * cellsX +
                                   static_cast<std::size_t>(p.pixel.x / kCell)]) {
        const double twiceArea = std::fabs((tri[1].x - tri[0].x) * (tri[2].y - tri[0].y) -
                                           (tri[2].x - tri[0].x) * (tri[1].y - tri[0].y));
        const double d =
            twiceArea > 1e-12 ? referenceDistance(point, tri[0], tri[1], tri[2])
                              : std::min({glm::length(point - referenceClosestOnSegment(point, tri[0], tri[1])),
                                          glm::length(point - referenceClosestOnSegment(point, tri[1], tri[2])),
                                          glm::length(point - referenceClosestOnSegment(point, tri[2], tri[0]))});
        nearest = std::min(nearest, d);
      }
      worst = std::max(worst, nearest);
    }
    std::printf("[ view-dependent %s: %zu triangles, max level %d, %zu visible limit samples, "
                "max screen deviation %.4f px (bound %.2f px) ]\n",
                name, result.mesh.numTriangles(), result.maxLevel, visible, worst, pixels);
    EXPECT_GT(visible, 1000u) << name;
    EXPECT_LE(worst, pixels) << name;
  }
}
