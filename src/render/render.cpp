// The renderer: Embree primary rays, Lambert shading, wireframe and per-triangle colours.
#include "loopbound/render/render.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>

#include "render/embree_scene.h"

namespace loopbound::render {

namespace {

using Clock = std::chrono::steady_clock;

double secondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// sRGB transfer functions (IEC 61966-2-1). Shading happens in linear light.
float srgbToLinear(float c) {
  return c <= 0.04045f ? c / 12.92f : std::pow((c + 0.055f) / 1.055f, 2.4f);
}
float linearToSrgb(float c) {
  c = std::clamp(c, 0.0f, 1.0f);
  return c <= 0.0031308f ? 12.92f * c : 1.055f * std::pow(c, 1.0f / 2.4f) - 0.055f;
}
Vec3f toLinear(const Rgb& c) { return {srgbToLinear(c.r), srgbToLinear(c.g), srgbToLinear(c.b)}; }
std::uint8_t toByte(float linear) {
  return static_cast<std::uint8_t>(std::lround(255.0f * linearToSrgb(linear)));
}

// SplitMix64: a tiny, well-mixed generator; one stream per pixel keeps the image
// independent of how TBB schedules the tiles.
struct SplitMix64 {
  std::uint64_t state;
  std::uint64_t next() {
    std::uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }
};
constexpr std::uint64_t kJitterSeed = 0x6C6F6F70626F756Eull;  // "loopboun"
constexpr int kTileSize = 16;
constexpr int kMaxSamplesPerPixel = 4096;
constexpr int kMaxImageSide = 32768;

// Everything the shading of a hit needs, precomputed per triangle / vertex: O(T + V).
struct ShadingData {
  std::vector<Vec3f> faceNormals;    // unit, from the double positions
  std::vector<Vec3f> vertexNormals;  // unit; empty for flat shading
  std::vector<Vec3f> altitudes;      // altitude from vertex k onto the opposite edge
  std::vector<Vec3f> albedo;         // linear RGB per triangle; empty: baseColor
};

ShadingData prepareShading(const TriangleMesh& mesh, const RenderOptions& options,
                           const TriangleScalars& scalars) {
  ShadingData data;
  const std::size_t numTriangles = mesh.numTriangles();
  data.faceNormals.resize(numTriangles);
  data.altitudes.resize(numTriangles);
  std::vector<Vec3d> accumulated;
  const bool computeVertexNormals = options.shading == Shading::Smooth && mesh.normals.empty();
  if (computeVertexNormals) accumulated.assign(mesh.numVertices(), Vec3d{0.0});
  for (std::size_t t = 0; t < numTriangles; ++t) {
    const Triangle& tri = mesh.triangles[t];
    const Vec3d& a = mesh.positions[tri[0]];
    const Vec3d& b = mesh.positions[tri[1]];
    const Vec3d& c = mesh.positions[tri[2]];
    const Vec3d areaVector = glm::cross(b - a, c - a);  // 2 * area * unit normal
    const double twiceArea = glm::length(areaVector);
    data.faceNormals[t] = twiceArea > 0.0 ? Vec3f(areaVector / twiceArea) : Vec3f(0.0f);
    const double edges[3] = {glm::length(c - b), glm::length(a - c), glm::length(b - a)};
    for (int k = 0; k < 3; ++k)
      data.altitudes[t][k] = edges[k] > 0.0 ? static_cast<float>(twiceArea / edges[k]) : 0.0f;
    if (computeVertexNormals)
      for (const Index v : tri) accumulated[v] += areaVector;  // area-weighted
  }
  if (options.shading == Shading::Smooth) {
    data.vertexNormals.resize(computeVertexNormals ? mesh.numVertices() : mesh.normals.size());
    for (std::size_t v = 0; v < data.vertexNormals.size(); ++v) {
      const Vec3d n = computeVertexNormals ? accumulated[v] : mesh.normals[v];
      const double length = glm::length(n);
      data.vertexNormals[v] = length > 0.0 ? Vec3f(n / length) : Vec3f(0.0f);
    }
  }
  if (options.colorMode == ColorMode::Level) {
    data.albedo.resize(numTriangles);
    for (std::size_t t = 0; t < numTriangles; ++t)
      data.albedo[t] = toLinear(levelColor(scalars.levels[t]));
  } else if (options.colorMode == ColorMode::Bound) {
    double lo = options.boundMin, hi = options.boundMax;
    if (!(hi > lo)) {
      lo = 0.0;
      hi = 0.0;
      for (const double bound : scalars.bounds)
        if (std::isfinite(bound)) hi = std::max(hi, bound);
    }
    data.albedo.resize(numTriangles);
    for (std::size_t t = 0; t < numTriangles; ++t) {
      const double bound = scalars.bounds[t];
      // Infinite (unbounded) triangles saturate at the top of the map.
      const double x = hi > lo ? (std::isfinite(bound) ? (bound - lo) / (hi - lo) : 1.0) : 0.0;
      data.albedo[t] = toLinear(viridis(x));
    }
  }
  return data;
}

Status checkInputs(const TriangleMesh& mesh, const Camera& camera, const RenderOptions& options,
                   const TriangleScalars& scalars) {
  const std::string& file = mesh.sourceName;
  if (!camera.valid())
    return InputError{file, "camera",
                      "invalid camera (needs eye != target, up not parallel to the view, "
                      "0 < fov < 180, positive size)"};
  if (camera.width > kMaxImageSide || camera.height > kMaxImageSide)
    return InputError{file, "camera", "image larger than 32768 pixels on a side"};
  if (options.samplesPerPixel < 1 || options.samplesPerPixel > kMaxSamplesPerPixel)
    return InputError{file, "options", "samples per pixel must be in 1..4096"};
  if (!(options.wireframeWidthPixels > 0.0) || !std::isfinite(options.wireframeWidthPixels))
    return InputError{file, "options", "wireframe width must be positive"};
  if (!(options.ambient >= 0.0 && options.ambient <= 1.0))
    return InputError{file, "options", "ambient must be in [0, 1]"};
  if (!mesh.normals.empty() && (mesh.normalIndices.empty() ? mesh.normals.size() != mesh.numVertices()
                                                            : mesh.normals.size() < mesh.numVertices()))
    return InputError{file, "normals", "expected one normal per vertex"};
  if (!mesh.normalIndices.empty()) {
    if (mesh.normalIndices.size() != mesh.numTriangles() || mesh.normals.empty())
      return InputError{file, "normals", "expected one normal index triple per triangle, and the normals"};
    for (std::size_t t = 0; t < mesh.normalIndices.size(); ++t)
      for (Index n : mesh.normalIndices[t])
        if (n >= mesh.normals.size()) return InputError{file, "triangle " + std::to_string(t), "normal index out of range"};
  }
  const std::size_t numTriangles = mesh.numTriangles();
  if (!scalars.levels.empty() && scalars.levels.size() != numTriangles)
    return InputError{file, "levels", "expected one level per triangle"};
  if (!scalars.bounds.empty() && scalars.bounds.size() != numTriangles)
    return InputError{file, "bounds", "expected one bound per triangle"};
  if (options.colorMode == ColorMode::Level && scalars.levels.empty())
    return InputError{file, "levels", "colouring by level needs per-triangle levels"};
  if (options.colorMode == ColorMode::Bound && scalars.bounds.empty())
    return InputError{file, "bounds", "colouring by bound needs per-triangle bounds"};
  return detail::checkIndexedMesh(mesh.positions, mesh.triangles, file);
}

}  // namespace

Rgb viridis(double t) {
  // Polynomial fit of matplotlib's viridis (degree 6, by Matt Zucker, public domain).
  t = std::clamp(t, 0.0, 1.0);
  static constexpr double c[7][3] = {
      {0.2777273272234177, 0.005407344544966578, 0.3340998053353061},
      {0.1050930431085774, 1.404613529898575, 1.384590162594685},
      {-0.3308618287255563, 0.214847559468213, 0.09509516302823659},
      {-4.634230498983486, -5.799100973351585, -19.33244095627987},
      {6.228269936347081, 14.17993336680509, 56.69055260068105},
      {4.776384997670288, -13.74514537774601, -65.35303263337234},
      {-5.435455855934631, 4.645852612178535, 26.3124352495832}};
  double rgb[3];
  for (int k = 0; k < 3; ++k) {
    double v = c[6][k];
    for (int d = 5; d >= 0; --d) v = v * t + c[d][k];  // Horner
    rgb[k] = std::clamp(v, 0.0, 1.0);
  }
  return {static_cast<float>(rgb[0]), static_cast<float>(rgb[1]), static_cast<float>(rgb[2])};
}

Rgb levelColor(int level) {
  // Tableau 10: distinct hues of similar lightness, so levels read as categories.
  static constexpr std::array<std::array<int, 3>, 10> palette = {{{78, 121, 167},
                                                                  {242, 142, 43},
                                                                  {225, 87, 89},
                                                                  {118, 183, 178},
                                                                  {89, 161, 79},
                                                                  {237, 201, 72},
                                                                  {176, 122, 161},
                                                                  {255, 157, 167},
                                                                  {156, 117, 95},
                                                                  {186, 176, 172}}};
  const auto& c = palette[static_cast<std::size_t>(((level % 10) + 10) % 10)];
  return {c[0] / 255.0f, c[1] / 255.0f, c[2] / 255.0f};
}

Expected<RenderResult> renderMesh(const TriangleMesh& mesh, const Camera& camera,
                                  const RenderOptions& options, const TriangleScalars& scalars) {
  if (Status status = checkInputs(mesh, camera, options, scalars); !status.ok())
    return status.error();

  RenderResult result;
  const Clock::time_point buildStart = Clock::now();
  auto scene = detail::TriangleScene::build(mesh.positions, mesh.triangles,
                                            RTC_BUILD_QUALITY_MEDIUM, mesh.sourceName);
  if (!scene.ok()) return scene.error();
  result.stats.bvhBuildSeconds = secondsSince(buildStart);

  const Clock::time_point traceStart = Clock::now();
  const ShadingData shading = prepareShading(mesh, options, scalars);
  const CameraFrame frame = camera.frame();
  const Vec3f forward(frame.forward);
  // Key light from above-left and slightly behind the camera; the headlight follows the
  // view ray. Both two-sided, so back faces (open meshes) are lit too.
  const Vec3f keyLight = glm::normalize(Vec3f(-0.45f * Vec3f(frame.right) -
                                              0.75f * Vec3f(frame.down) - 0.5f * forward));
  const float ambient = static_cast<float>(options.ambient);
  const float headWeight = 0.55f * (1.0f - ambient);
  const float keyWeight = 0.45f * (1.0f - ambient);
  const Vec3f base = toLinear(options.baseColor);
  const Vec3f background = toLinear(options.background);
  const Vec3f wireColor = toLinear(options.wireframeColor);
  const float halfWire = static_cast<float>(0.5 * options.wireframeWidthPixels);
  const float inverseFocal = static_cast<float>(1.0 / camera.focalLengthPixels());
  const Vec3f eye(camera.eye);
  const int spp = options.samplesPerPixel;
  RTCScene rtcScene = scene.value()->scene();

  result.image.width = camera.width;
  result.image.height = camera.height;
  result.image.rgb.assign(result.image.numPixels() * 3, 0);
  const int tilesX = (camera.width + kTileSize - 1) / kTileSize;
  const int tilesY = (camera.height + kTileSize - 1) / kTileSize;
  std::atomic<std::uint64_t> hits{0};

  tbb::parallel_for(tbb::blocked_range<int>(0, tilesX * tilesY), [&](const auto& range) {
    std::vector<int> permutation(static_cast<std::size_t>(spp));
    std::uint64_t tileHits = 0;
    RTCIntersectContext context;
    for (int tile = range.begin(); tile != range.end(); ++tile) {
      const int x0 = (tile % tilesX) * kTileSize, y0 = (tile / tilesX) * kTileSize;
      const int x1 = std::min(x0 + kTileSize, camera.width);
      const int y1 = std::min(y0 + kTileSize, camera.height);
      for (int y = y0; y < y1; ++y) {
        for (int x = x0; x < x1; ++x) {
          const std::uint64_t pixelIndex = static_cast<std::uint64_t>(y) * camera.width + x;
          SplitMix64 rng{kJitterSeed ^ (pixelIndex * 0xD1B54A32D192ED03ull)};
          // N-rooks stratification: one sample per column and per row of an N x N grid.
          for (int k = 0; k < spp; ++k) permutation[k] = k;
          for (int k = spp - 1; k > 0; --k)
            std::swap(permutation[k], permutation[rng.next() % static_cast<std::uint64_t>(k + 1)]);
          Vec3f sum(0.0f);
          for (int s = 0; s < spp; ++s) {
            Vec2d offset{0.5, 0.5};
            if (spp > 1)
              offset = {(s + rng.uniform()) / spp, (permutation[s] + rng.uniform()) / spp};
            const Vec3f dir(camera.rayDirection(Vec2d{x, y} + offset));

            RTCRayHit rayHit;
            rayHit.ray.org_x = eye.x;
            rayHit.ray.org_y = eye.y;
            rayHit.ray.org_z = eye.z;
            rayHit.ray.dir_x = dir.x;
            rayHit.ray.dir_y = dir.y;
            rayHit.ray.dir_z = dir.z;
            rayHit.ray.tnear = 0.0f;
            rayHit.ray.tfar = std::numeric_limits<float>::infinity();
            rayHit.ray.time = 0.0f;
            rayHit.ray.mask = ~0u;
            rayHit.ray.id = 0;
            rayHit.ray.flags = 0;
            rayHit.hit.geomID = RTC_INVALID_GEOMETRY_ID;
            rayHit.hit.primID = RTC_INVALID_GEOMETRY_ID;
            rayHit.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
            rtcInitIntersectContext(&context);
            rtcIntersect1(rtcScene, &context, &rayHit);
            if (rayHit.hit.geomID == RTC_INVALID_GEOMETRY_ID) {
              sum += background;
              continue;
            }
            ++tileHits;
            const Index t = rayHit.hit.primID;
            // Embree's barycentrics: hit = (1 - u - v) p0 + u p1 + v p2.
            const float b1 = rayHit.hit.u, b2 = rayHit.hit.v, b0 = 1.0f - b1 - b2;
            Vec3f normal = shading.faceNormals[t];
            if (!shading.vertexNormals.empty()) {
              // Per corner where the mesh has split normals (sharp creases, corners).
              const Triangle& tri = mesh.normalIndices.empty() ? mesh.triangles[t] : mesh.normalIndices[t];
              const Vec3f n = b0 * shading.vertexNormals[tri[0]] +
                              b1 * shading.vertexNormals[tri[1]] +
                              b2 * shading.vertexNormals[tri[2]];
              const float length = glm::length(n);
              if (length > 0.0f) normal = n / length;
            }
            if (glm::dot(normal, dir) > 0.0f) normal = -normal;  // face the viewer
            const float head = std::max(0.0f, -glm::dot(normal, dir));
            const float key = std::max(0.0f, glm::dot(normal, keyLight));
            const Vec3f albedo = shading.albedo.empty() ? base : shading.albedo[t];
            Vec3f color = albedo * (ambient + headWeight * head + keyWeight * key);
            if (options.wireframe) {
              // Distance to the nearest edge in world units, then in pixels at the hit's
              // depth (along the view axis).
              const Vec3f& h = shading.altitudes[t];
              const float edgeDistance = std::min({b0 * h[0], b1 * h[1], b2 * h[2]});
              const float depth = rayHit.ray.tfar * glm::dot(dir, forward);
              const float halfWireWorld = halfWire * depth * inverseFocal;
              if (edgeDistance < halfWireWorld) {
                // Triangles only a few wire widths tall would be all wire: fade their
                // wires so dense regions read as darker, not as solid ink.
                const float smallestAltitude = std::min({h[0], h[1], h[2]});
                const float alpha =
                    std::clamp(smallestAltitude / (12.0f * halfWireWorld), 0.3f, 1.0f);
                color = alpha * wireColor + (1.0f - alpha) * color;
              }
            }
            sum += color;
          }
          const Vec3f mean = sum / static_cast<float>(spp);
          std::uint8_t* out = result.image.rgb.data() + 3 * pixelIndex;
          out[0] = toByte(mean.x);
          out[1] = toByte(mean.y);
          out[2] = toByte(mean.z);
        }
      }
    }
    hits += tileHits;
  });

  result.stats.traceSeconds = secondsSince(traceStart);
  result.stats.rays = static_cast<std::uint64_t>(result.image.numPixels()) * spp;
  result.stats.coverage =
      static_cast<double>(hits.load()) / static_cast<double>(result.stats.rays);
  return result;
}

}  // namespace loopbound::render
