#include "render/embree_scene.h"

#include <cmath>
#include <cstdio>

namespace loopbound::render::detail {

namespace {

const char* errorName(RTCError code) {
  switch (code) {
    case RTC_ERROR_NONE: return "no error";
    case RTC_ERROR_UNKNOWN: return "unknown error";
    case RTC_ERROR_INVALID_ARGUMENT: return "invalid argument";
    case RTC_ERROR_INVALID_OPERATION: return "invalid operation";
    case RTC_ERROR_OUT_OF_MEMORY: return "out of memory";
    case RTC_ERROR_UNSUPPORTED_CPU: return "unsupported CPU";
    case RTC_ERROR_CANCELLED: return "cancelled";
  }
  return "unrecognised error code";
}

}  // namespace

EmbreeDevice::EmbreeDevice() {
  device_ = rtcNewDevice(nullptr);
  if (device_ == nullptr) {
    // No device, so no callback: fetch the code of the failed creation directly.
    errors_ = std::string("embree: rtcNewDevice failed: ") + errorName(rtcGetDeviceError(nullptr));
    std::fprintf(stderr, "loopbound: %s\n", errors_.c_str());
    return;
  }
  rtcSetDeviceErrorFunction(device_, &EmbreeDevice::onError, this);
}

EmbreeDevice::~EmbreeDevice() {
  if (device_ != nullptr) rtcReleaseDevice(device_);
}

void EmbreeDevice::onError(void* self, RTCError code, const char* message) {
  auto* device = static_cast<EmbreeDevice*>(self);
  const std::string text =
      std::string("embree: ") + errorName(code) + (message ? std::string(": ") + message : "");
  std::fprintf(stderr, "loopbound: %s\n", text.c_str());
  const std::lock_guard<std::mutex> lock(device->mutex_);
  if (!device->errors_.empty()) device->errors_ += "; ";
  device->errors_ += text;
}

std::string EmbreeDevice::takeErrors() {
  const std::lock_guard<std::mutex> lock(mutex_);
  std::string out;
  out.swap(errors_);
  return out;
}

Status checkIndexedMesh(const std::vector<Vec3d>& positions,
                        const std::vector<Triangle>& triangles, const std::string& sourceName) {
  if (triangles.empty()) return InputError{sourceName, "", "the mesh has no triangles"};
  if (triangles.size() >= static_cast<std::size_t>(kInvalidIndex))
    return InputError{sourceName, "", "too many triangles for a 32-bit primitive id"};
  for (std::size_t v = 0; v < positions.size(); ++v) {
    const Vec3d& p = positions[v];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
      return InputError{sourceName, "vertex " + std::to_string(v), "non-finite position"};
  }
  for (std::size_t t = 0; t < triangles.size(); ++t)
    for (const Index v : triangles[t])
      if (v >= positions.size())
        return InputError{sourceName, "triangle " + std::to_string(t),
                          "vertex index " + std::to_string(v) + " out of range (" +
                              std::to_string(positions.size()) + " vertices)"};
  return Status::success();
}

Expected<std::unique_ptr<TriangleScene>> TriangleScene::build(
    const std::vector<Vec3d>& positions, const std::vector<Triangle>& triangles,
    RTCBuildQuality quality, const std::string& sourceName) {
  std::unique_ptr<TriangleScene> self(new TriangleScene());
  RTCDevice device = self->device_.get();
  if (device == nullptr) return InputError{sourceName, "", self->device_.takeErrors()};

  self->vertices_.resize(3 * positions.size() + 1, 0.0f);
  for (std::size_t v = 0; v < positions.size(); ++v) {
    self->vertices_[3 * v + 0] = static_cast<float>(positions[v].x);
    self->vertices_[3 * v + 1] = static_cast<float>(positions[v].y);
    self->vertices_[3 * v + 2] = static_cast<float>(positions[v].z);
  }
  self->indices_.resize(3 * triangles.size());
  for (std::size_t t = 0; t < triangles.size(); ++t)
    for (int k = 0; k < 3; ++k) self->indices_[3 * t + k] = triangles[t][k];

  self->scene_ = rtcNewScene(device);
  if (self->scene_ != nullptr) {
    rtcSetSceneBuildQuality(self->scene_, quality);
    RTCGeometry geometry = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
    if (geometry != nullptr) {
      rtcSetGeometryBuildQuality(geometry, quality);
      rtcSetSharedGeometryBuffer(geometry, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                 self->vertices_.data(), 0, 3 * sizeof(float), positions.size());
      rtcSetSharedGeometryBuffer(geometry, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                 self->indices_.data(), 0, 3 * sizeof(unsigned),
                                 triangles.size());
      rtcCommitGeometry(geometry);
      rtcAttachGeometryByID(self->scene_, geometry, 0);
      rtcReleaseGeometry(geometry);  // the scene holds its own reference
      rtcCommitScene(self->scene_);
    }
  }
  if (std::string errors = self->device_.takeErrors(); !errors.empty())
    return InputError{sourceName, "", std::move(errors)};
  if (self->scene_ == nullptr) return InputError{sourceName, "", "embree: rtcNewScene failed"};
  return self;
}

TriangleScene::~TriangleScene() {
  if (scene_ != nullptr) rtcReleaseScene(scene_);
}

}  // namespace loopbound::render::detail
