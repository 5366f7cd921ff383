// A pinhole camera and its projection helpers. Header-only and free of Embree, so that the
// core library can use it for view-dependent refinement (paper Sec. 5.1) without linking the
// renderer.
//
// Conventions. World space is right-handed. The camera looks from `eye` toward `target`;
// `up` fixes the roll (it need not be orthogonal to the view direction, only not parallel to
// it). Image coordinates are continuous pixel coordinates: x grows to the right, y grows
// downward, pixel (i, j) covers [i, i+1] x [j, j+1], so its centre is (i + 0.5, j + 0.5) and
// the image spans [0, width] x [0, height]. `verticalFovDegrees` is the full opening angle
// between the top and the bottom edge of the image; pixels are square.
#pragma once

#include <algorithm>
#include <cmath>
#include <numbers>
#include <optional>

#include "loopbound/core/certified.h"
#include "loopbound/core/types.h"

namespace loopbound::render {

/// Orthonormal camera frame: `forward` points from the eye into the scene, `right` and
/// `down` span the image plane in the directions of growing pixel x and y.
struct CameraFrame {
  Vec3d forward{0.0, 0.0, -1.0};
  Vec3d right{1.0, 0.0, 0.0};
  Vec3d down{0.0, -1.0, 0.0};
};

/// A point in camera space: `lateral` along (right, down), `depth` along forward (> 0 in
/// front of the eye).
struct CameraSpacePoint {
  Vec2d lateral{0.0, 0.0};
  double depth = 0.0;
};

/// A world point projected into the image. `pixel` is meaningful only when depth > 0.
struct Projection {
  Vec2d pixel{0.0, 0.0};
  double depth = 0.0;
};

struct Camera {
  Vec3d eye{0.0, 0.0, 3.0};
  Vec3d target{0.0, 0.0, 0.0};
  Vec3d up{0.0, 1.0, 0.0};
  double verticalFovDegrees = 40.0;
  int width = 800;
  int height = 600;

  /// True if the camera defines a projection: positive size, 0 < fov < 180, eye != target,
  /// up not parallel to the view direction, all finite. O(1).
  [[nodiscard]] bool valid() const {
    const Vec3d view = target - eye;
    const Vec3d side = glm::cross(view, up);
    const bool finite = std::isfinite(eye.x) && std::isfinite(eye.y) && std::isfinite(eye.z) &&
                        std::isfinite(target.x) && std::isfinite(target.y) &&
                        std::isfinite(target.z) && std::isfinite(up.x) && std::isfinite(up.y) &&
                        std::isfinite(up.z);
    return finite && width > 0 && height > 0 && verticalFovDegrees > 0.0 &&
           verticalFovDegrees < 180.0 && glm::length(view) > 0.0 &&
           glm::length(side) > 1e-12 * glm::length(view) * glm::length(up);
  }

  /// The orthonormal frame. Precondition: valid(). O(1).
  [[nodiscard]] CameraFrame frame() const {
    CameraFrame f;
    f.forward = glm::normalize(target - eye);
    f.right = glm::normalize(glm::cross(f.forward, up));
    // Image y grows downward, i.e. opposite to the (orthogonalised) up vector.
    f.down = glm::cross(f.forward, f.right);
    return f;
  }

  /// Focal length in pixels: a unit lateral offset at unit depth moves this many pixels.
  [[nodiscard]] double focalLengthPixels() const {
    const double halfFov = 0.5 * verticalFovDegrees * std::numbers::pi / 180.0;
    return 0.5 * static_cast<double>(height) / std::tan(halfFov);
  }

  /// Principal point (the image centre) in pixel coordinates.
  [[nodiscard]] Vec2d imageCentre() const {
    return {0.5 * static_cast<double>(width), 0.5 * static_cast<double>(height)};
  }

  /// World point to camera space. Precondition: valid(). O(1).
  [[nodiscard]] CameraSpacePoint toCameraSpace(const Vec3d& world) const {
    const CameraFrame f = frame();
    const Vec3d d = world - eye;
    return {{glm::dot(d, f.right), glm::dot(d, f.down)}, glm::dot(d, f.forward)};
  }

  /// World point to continuous pixel coordinates and depth along the view axis. Points with
  /// depth <= 0 are behind the eye; their `pixel` is left at (0, 0). Precondition: valid().
  [[nodiscard]] Projection project(const Vec3d& world) const {
    const CameraSpacePoint c = toCameraSpace(world);
    Projection p;
    p.depth = c.depth;
    if (c.depth > 0.0) p.pixel = imageCentre() + (focalLengthPixels() / c.depth) * c.lateral;
    return p;
  }

  /// Inverse of project: the world point at `depth` (along the view axis) that projects to
  /// `pixel`. Precondition: valid(). O(1).
  [[nodiscard]] Vec3d unproject(const Vec2d& pixel, double depth) const {
    const CameraFrame f = frame();
    const Vec2d lateral = (pixel - imageCentre()) * (depth / focalLengthPixels());
    return eye + depth * f.forward + lateral.x * f.right + lateral.y * f.down;
  }

  /// Unit direction of the primary ray through continuous pixel coordinates `pixel`.
  /// Precondition: valid(). O(1).
  [[nodiscard]] Vec3d rayDirection(const Vec2d& pixel) const {
    return glm::normalize(unproject(pixel, 1.0) - eye);
  }

  /// World length of one pixel at `depth` along the view axis, on the image axis (the
  /// lateral footprint of a pixel there). O(1).
  [[nodiscard]] double pixelSizeAtDepth(double depth) const { return depth / focalLengthPixels(); }

  /// Upper bound of how many pixels apart any two world points p, q of the ball
  /// (centre, radius) can project, per unit of |p − q|: the Lipschitz constant of the
  /// perspective projection over the ball. For view-dependent refinement (Sec. 5.1): if a
  /// ball contains both an output triangle and the limit patch it approximates within e, the
  /// screen-space error is at most e times this. Returns +inf when the ball reaches the eye
  /// plane (depth <= 0 somewhere in it), where no finite bound exists.
  ///
  /// Derivation: the projection pi(x) = f (x_r, x_d) / x_z has Jacobian (f / z)[I | -w] with
  /// w = (x_r, x_d) / z, whose largest singular value is (f / z) sqrt(1 + |w|^2). Over the
  /// ball z >= z_c − r and |(x_r, x_d)| <= |lateral_c| + r, so |w| <= (|lateral_c| + r) /
  /// (z_c − r); the segment p q lies in the ball (convex), so the bound integrates along it.
  /// Rounded up conservatively (each operation one step, see core/certified.h). O(1).
  [[nodiscard]] double projectionLipschitzBound(const Vec3d& centre, double radius) const {
    const CameraSpacePoint c = toCameraSpace(centre);
    // Camera-space coordinates come from a few dot products: allow a relative slack far
    // above their rounding error, both on the radius and on the depth.
    const double slack = 1e-12 * (glm::length(centre - eye) + radius);
    const double r = radius + slack;
    const double nearestDepth = roundDown(c.depth - r);
    if (!(nearestDepth > 0.0)) return kInfinity;
    const double lateral = addUp(glm::length(c.lateral), r);
    const double w = roundUp(lateral / nearestDepth);
    const double secant = roundUp(std::sqrt(addUp(1.0, mulUp(w, w))));
    const double f = roundUp(focalLengthPixels() * (1.0 + 1e-14));
    return mulUp(roundUp(f / nearestDepth), secant);
  }

  /// True if the ball (centre, radius) lies entirely outside the view frustum (behind the
  /// eye or beyond one of the four side planes): nothing in it can be visible, so
  /// view-dependent refinement may leave it coarse. Conservative: false when unsure. O(1).
  [[nodiscard]] bool ballOutsideFrustum(const Vec3d& centre, double radius) const {
    const CameraSpacePoint c = toCameraSpace(centre);
    const double r = radius * (1.0 + 1e-9) + 1e-12 * glm::length(centre - eye);
    if (c.depth + r <= 0.0) return true;  // wholly behind the eye plane
    // Side planes through the eye: x_r = ±tx z, x_d = ±ty z, with tx, ty the half extents of
    // the image at unit depth. Signed distance of the centre to a plane with inward normal
    // n = (∓1, tx) / sqrt(1 + tx^2) in the (lateral, depth) plane.
    const double f = focalLengthPixels();
    const double tx = 0.5 * static_cast<double>(width) / f;
    const double ty = 0.5 * static_cast<double>(height) / f;
    const auto outside = [&](double lateral, double t) {
      const double norm = std::sqrt(1.0 + t * t);
      return (t * c.depth - lateral) / norm < -r || (t * c.depth + lateral) / norm < -r;
    };
    return outside(c.lateral.x, tx) || outside(c.lateral.y, ty);
  }
};

/// A camera that frames the axis-aligned box [lo, hi]: it looks at the box centre from a
/// 3/4 view (from the front-right and above, with `up` as the vertical), far enough that the
/// box's bounding sphere fits inside both the vertical and the horizontal field of view with
/// a 5% margin. A degenerate box (a point) gets a unit-size sphere. O(1).
inline Camera frameBoundingBox(const Vec3d& lo, const Vec3d& hi, int width, int height,
                               double verticalFovDegrees = 40.0,
                               const Vec3d& up = Vec3d{0.0, 1.0, 0.0}) {
  Camera camera;
  camera.width = width;
  camera.height = height;
  camera.verticalFovDegrees = verticalFovDegrees;
  camera.up = up;
  const Vec3d centre = 0.5 * (lo + hi);
  double radius = 0.5 * glm::length(hi - lo);
  if (!(radius > 0.0)) radius = 1.0;

  // A 3/4 view relative to `up`: the front is +z for y-up (and x-up) models and -y for z-up
  // ones (made orthogonal to up); come from 35° to its side and 25° above.
  const Vec3d u = glm::normalize(up);
  Vec3d reference{0.0, 0.0, 1.0};
  if (std::fabs(u.z) > std::fabs(u.x) && std::fabs(u.z) > std::fabs(u.y))
    reference = Vec3d{0.0, -1.0, 0.0};  // z-up models: look from -y (their usual "front")
  const Vec3d front = glm::normalize(reference - glm::dot(reference, u) * u);
  const Vec3d side = glm::cross(u, front);
  const double azimuth = 35.0 * std::numbers::pi / 180.0;
  const double elevation = 25.0 * std::numbers::pi / 180.0;
  const Vec3d direction = std::cos(elevation) * (std::cos(azimuth) * front +
                                                 std::sin(azimuth) * side) +
                          std::sin(elevation) * u;

  const double halfFovY = 0.5 * verticalFovDegrees * std::numbers::pi / 180.0;
  const double halfFovX =
      std::atan(std::tan(halfFovY) * static_cast<double>(width) / static_cast<double>(height));
  const double halfFov = std::min(halfFovY, halfFovX);
  const double distance = 1.05 * radius / std::sin(halfFov);
  camera.target = centre;
  camera.eye = centre + distance * direction;
  return camera;
}

}  // namespace loopbound::render
