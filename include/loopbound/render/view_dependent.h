// View-dependent refinement (paper Sec. 5.1): refine until the error vector, projected into
// the image, is at most a given number of pixels. Plugs into the adaptive refiner through
// refine::RefineOptions::criterion; the refiner keeps the output watertight and balanced.
#pragma once

#include <array>

#include "loopbound/bounds/estimator.h"
#include "loopbound/refine/adaptive.h"
#include "loopbound/render/camera.h"

namespace loopbound::render {

/// Certified upper bound, in pixels, of how far apart in the image a point of an output
/// triangle and its limit-surface counterpart can project.
///
/// Model of the bound (what the refiner certifies): for every parameter point u, the error
/// vector d = x(u) − T(u) (for a distance-form bound x(u) − T(phi(u)), phi a homeomorphism
/// of the triangle's parameters, refine/adaptive.h; the counterpart is then T(phi(u)))
/// lies in the box of bound.component enlarged by a ball of radius
/// bound.norm − |(magnitude_c)_c| (the round-off slack the refiner adds to the norm only).
/// Hence T and x lie in the ball B centred at the triangle's centroid with radius
/// max |corner − centroid| + bound.norm, and with the camera-space split d = (d_lat, d_z),
///   |pi(x) − pi(T)| <= (f / z_min) (|d_lat| + w_max |d_z|)
/// (Jacobian of the projection, camera.h), with z_min, w_max over B and |d_lat|, |d_z|
/// bounded by the box's support along the camera axes (never above bound.norm). This is the
/// paper's "projected error vector": an error along the view ray costs only w_max |d_z|.
///
/// Returns 0 when B is outside the view frustum (nothing there can be seen, so such
/// triangles may stay coarse) and +inf when B reaches the eye plane (no finite bound; the
/// refiner's level cap then stops). Rounded up (core/certified.h). O(1).
double screenSpaceErrorBound(const Camera& camera, const bounds::PatchBound& bound,
                             const std::array<Vec3d, 3>& triangle);

/// The split criterion "screen-space error > maxPixels" for refine::RefineOptions::criterion
/// (use it with eps = +inf for purely view-dependent refinement, or with a finite eps for
/// both). Thread-safe and deterministic, as the refiner requires; captures the camera by
/// value. Precondition: camera.valid(), maxPixels > 0.
refine::SplitCriterion screenSpaceCriterion(const Camera& camera, double maxPixels);

}  // namespace loopbound::render
