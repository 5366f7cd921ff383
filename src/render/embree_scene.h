// RAII wrappers around Embree 3 (private to loopbound_render; STYLE.md #8): a device that
// installs an error callback recording the errors, and a committed scene of one triangle
// geometry whose vertex and index buffers are owned by the wrapper and shared with Embree.
#pragma once

#include <embree3/rtcore.h>

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "loopbound/core/expected.h"
#include "loopbound/core/types.h"

namespace loopbound::render::detail {

/// An Embree device. Its error callback records every error message (and prints it to
/// stderr, so that failures deep inside Embree are never silent); takeErrors() hands them
/// to the caller, who turns them into an InputError. Not movable: Embree keeps a pointer to
/// it as the callback's user data.
class EmbreeDevice {
 public:
  EmbreeDevice();
  ~EmbreeDevice();
  EmbreeDevice(const EmbreeDevice&) = delete;
  EmbreeDevice& operator=(const EmbreeDevice&) = delete;

  /// Null if rtcNewDevice failed (then takeErrors() says why).
  [[nodiscard]] RTCDevice get() const { return device_; }
  /// The errors recorded since the last call, joined by "; " (empty if none). Thread-safe.
  std::string takeErrors();

 private:
  static void onError(void* self, RTCError code, const char* message);
  RTCDevice device_ = nullptr;
  std::mutex mutex_;
  std::string errors_;
};

/// A committed Embree scene with one triangle geometry (geomID 0, primID = triangle index).
/// The float vertex buffer (padded by one float, as Embree reads vertices as 16 bytes) and
/// the index buffer live here; the positions' float rounding is what the BVH sees.
class TriangleScene {
 public:
  /// Copies positions (rounded to float) and triangles, builds and commits the BVH:
  /// O(T log T). Preconditions (checked by the callers, who name the element in their
  /// errors): every index < positions.size(), positions finite. Errors: Embree failures.
  static Expected<std::unique_ptr<TriangleScene>> build(const std::vector<Vec3d>& positions,
                                                        const std::vector<Triangle>& triangles,
                                                        RTCBuildQuality quality,
                                                        const std::string& sourceName);
  ~TriangleScene();
  TriangleScene(const TriangleScene&) = delete;
  TriangleScene& operator=(const TriangleScene&) = delete;

  [[nodiscard]] RTCScene scene() const { return scene_; }

 private:
  TriangleScene() = default;
  EmbreeDevice device_;
  RTCScene scene_ = nullptr;
  std::vector<float> vertices_;   // 3 per vertex + 1 padding float
  std::vector<unsigned> indices_;  // 3 per triangle
};

/// Checks that every index of `triangles` is below numVertices and every position is
/// finite; the error names the first offending triangle or vertex. O(T + V).
Status checkIndexedMesh(const std::vector<Vec3d>& positions,
                        const std::vector<Triangle>& triangles, const std::string& sourceName);

}  // namespace loopbound::render::detail
