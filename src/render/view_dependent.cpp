// Screen-space error bounds for view-dependent refinement (Sec. 5.1).
#include "loopbound/render/view_dependent.h"

#include <algorithm>
#include <cmath>

namespace loopbound::render {

namespace {

// Upper bound of max |d . axis| over the box {|d_c| <= magnitude_c} (symmetric enclosure of
// the component intervals): sum_c |axis_c| magnitude_c, rounded up.
double boxSupport(const Vec3d& axis, const double magnitude[3]) {
  double sum = 0.0;
  for (int c = 0; c < 3; ++c) sum = addUp(sum, mulUp(std::fabs(axis[c]), magnitude[c]));
  return sum;
}

}  // namespace

double screenSpaceErrorBound(const Camera& camera, const bounds::PatchBound& bound,
                             const std::array<Vec3d, 3>& triangle) {
  if (!(bound.norm < kInfinity)) return kInfinity;  // also NaN

  const Vec3d centroid = (triangle[0] + triangle[1] + triangle[2]) / 3.0;
  double reach = 0.0;
  for (const Vec3d& p : triangle) reach = std::max(reach, glm::length(p - centroid));
  // The centroid and the distances carry round-off far below this relative slack.
  const double radius = addUp(reach * (1.0 + 1e-12), bound.norm);
  if (camera.ballOutsideFrustum(centroid, radius)) return 0.0;

  const CameraSpacePoint c = camera.toCameraSpace(centroid);
  const double slack = 1e-12 * (glm::length(centroid - camera.eye) + radius);
  const double nearestDepth = roundDown(c.depth - radius - slack);
  if (!(nearestDepth > 0.0)) return kInfinity;
  const double lateralReach = addUp(glm::length(c.lateral), radius + slack);
  const double wMax = roundUp(lateralReach / nearestDepth);

  // The error vector: box of the component magnitudes plus a ball of the norm's excess.
  double magnitude[3];
  double squares = 0.0;
  for (int k = 0; k < 3; ++k) {
    magnitude[k] = bound.component[k].magnitude();
    squares += magnitude[k] * magnitude[k];
  }
  const double boxNorm = roundDown(std::sqrt(squares) * (1.0 - 1e-15));
  const double excess = std::max(0.0, roundUp(bound.norm - std::max(0.0, boxNorm)));
  const CameraFrame frame = camera.frame();
  // The frame vectors are unit up to ~1e-16; a 1e-12 relative widening covers that.
  const double alongRight = boxSupport(frame.right, magnitude) * (1.0 + 1e-12);
  const double alongDown = boxSupport(frame.down, magnitude) * (1.0 + 1e-12);
  const double alongView = boxSupport(frame.forward, magnitude) * (1.0 + 1e-12);
  const double lateral =
      std::min(bound.norm, addUp(roundUp(std::hypot(alongRight, alongDown)), excess));
  const double depthwise = std::min(bound.norm, addUp(alongView, excess));

  const double f = roundUp(camera.focalLengthPixels() * (1.0 + 1e-14));
  const double perUnit = roundUp(f / nearestDepth);
  return mulUp(perUnit, addUp(lateral, mulUp(wMax, depthwise)));
}

refine::SplitCriterion screenSpaceCriterion(const Camera& camera, double maxPixels) {
  LOOPBOUND_CHECK(camera.valid());
  LOOPBOUND_CHECK(maxPixels > 0.0);
  return [camera, maxPixels](const bounds::PatchBound& bound,
                             const std::array<Vec3d, 3>& triangle) {
    return !(screenSpaceErrorBound(camera, bound, triangle) <= maxPixels);
  };
}

}  // namespace loopbound::render
