// Ray-traced images of triangle meshes (issue 6; the paper's Fig. 8): Embree 3 primary rays,
// headlight + key-light Lambert shading, optional wireframe and per-triangle colouring by
// refinement level or certified bound, PNG output. Embree stays behind this header (target
// loopbound_render); nothing here includes it.
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <vector>

#include "loopbound/core/expected.h"
#include "loopbound/mesh/mesh.h"
#include "loopbound/render/camera.h"

namespace loopbound::render {

/// An 8-bit sRGB image, rows top to bottom, 3 bytes per pixel (R, G, B).
struct Image {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> rgb;  ///< width * height * 3 bytes

  [[nodiscard]] std::size_t numPixels() const {
    return static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
  }
  /// Pointer to the 3 bytes of pixel (x, y). Precondition: 0 <= x < width, 0 <= y < height.
  [[nodiscard]] const std::uint8_t* pixel(int x, int y) const {
    return rgb.data() + 3 * (static_cast<std::size_t>(y) * width + x);
  }
};

enum class Shading {
  Flat,    ///< the geometric normal of each triangle
  Smooth,  ///< per-vertex normals interpolated: mesh.normals (limit normals; per corner through
           ///< mesh.normalIndices where split) when present, otherwise area-weighted averages
           ///< of the incident face normals
};

enum class ColorMode {
  None,   ///< one neutral base colour
  Level,  ///< per-triangle refinement level, categorical palette (level mod 10)
  Bound,  ///< per-triangle certified bound, viridis colormap over [boundMin, boundMax]
};

/// An sRGB colour with components in [0, 1].
struct Rgb {
  float r = 0.0f;
  float g = 0.0f;
  float b = 0.0f;
};

struct RenderOptions {
  /// Samples per pixel. 1 traces the pixel centre; N > 1 uses N stratified (N-rooks) jittered
  /// positions from a fixed per-pixel seed, so every run gives identical pixels.
  int samplesPerPixel = 1;
  Shading shading = Shading::Smooth;
  /// Draw triangle edges: a sample is on an edge when its distance to the nearest edge of
  /// the hit triangle, measured in the image (pixels at the hit's depth), is below
  /// wireframeWidthPixels / 2.
  bool wireframe = false;
  double wireframeWidthPixels = 1.0;
  Rgb wireframeColor{0.08f, 0.08f, 0.10f};
  ColorMode colorMode = ColorMode::None;
  /// Range mapped onto the colormap in ColorMode::Bound. When boundMax <= boundMin the
  /// range is [0, max of the bounds].
  double boundMin = 0.0;
  double boundMax = 0.0;
  Rgb baseColor{0.80f, 0.78f, 0.74f};
  Rgb background{1.0f, 1.0f, 1.0f};
  /// Fraction of the light that is ambient (the rest is split between a headlight and a
  /// key light above-left of the camera).
  double ambient = 0.12;
};

/// Per-triangle scalars for ColorMode::Level / ColorMode::Bound. Each span is empty or has
/// one entry per triangle of the rendered mesh.
struct TriangleScalars {
  std::span<const int> levels;
  std::span<const double> bounds;
};

struct RenderStats {
  double bvhBuildSeconds = 0.0;  ///< Embree scene construction and commit
  double traceSeconds = 0.0;     ///< primary rays, shading and tone mapping
  std::uint64_t rays = 0;
  double coverage = 0.0;  ///< fraction of samples that hit the mesh
};

struct RenderResult {
  Image image;
  RenderStats stats;
};

/// Renders `mesh` through `camera`: one Embree scene (O(T log T) build over T triangles),
/// width * height * samplesPerPixel primary rays traced with rtcIntersect1, parallel over
/// 16x16 tiles with TBB. Deterministic: the same inputs give the same bytes, whatever the
/// thread schedule.
///
/// Errors (as InputError naming mesh.sourceName): invalid camera or options, out-of-range
/// vertex indices, span sizes that do not match the triangle count, the colour mode's
/// scalars missing, mesh.normals with a size other than numVertices() or 0 (at least
/// numVertices() with normalIndices, which must be valid), and Embree
/// failures (reported by its error callback).
Expected<RenderResult> renderMesh(const TriangleMesh& mesh, const Camera& camera,
                                  const RenderOptions& options = {},
                                  const TriangleScalars& scalars = {});

/// Writes `image` as an 8-bit RGB PNG through stb_image_write. Atomic: the bytes go to a
/// temporary file in the destination directory, which is then renamed onto `path`; on
/// failure nothing is left behind. O(pixels).
Status writePng(const std::filesystem::path& path, const Image& image);

/// The viridis colormap (a polynomial fit; perceptually uniform), t clamped to [0, 1].
Rgb viridis(double t);
/// The categorical palette used for levels (Tableau 10), index taken mod 10.
Rgb levelColor(int level);

}  // namespace loopbound::render
