// Closest-point queries: Embree's BVH for culling, exact double distances per triangle.
#include "loopbound/render/closest_point.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cfloat>
#include <cmath>

#include "render/embree_scene.h"

namespace loopbound::render {

namespace {

Vec3d closestPointOnSegment(const Vec3d& p, const Vec3d& a, const Vec3d& b) {
  const Vec3d ab = b - a;
  const double lengthSquared = glm::dot(ab, ab);
  if (!(lengthSquared > 0.0)) return a;
  const double t = std::clamp(glm::dot(p - a, ab) / lengthSquared, 0.0, 1.0);
  return a + t * ab;
}

double distanceSquared(const Vec3d& p, const Vec3d& q) {
  const Vec3d d = p - q;
  return glm::dot(d, d);
}

double maxAbsCoordinate(const Vec3d& p) {
  return std::max({std::fabs(p.x), std::fabs(p.y), std::fabs(p.z)});
}

}  // namespace

Vec3d closestPointOnTriangle(const Vec3d& p, const Vec3d& a, const Vec3d& b, const Vec3d& c) {
  const Vec3d ab = b - a, ac = c - a;
  const Vec3d normal = glm::cross(ab, ac);
  // Degenerate (or nearly so): the barycentric solve below would divide by ~0. The closest
  // point of a segment-like triangle is on one of its edges.
  if (!(glm::dot(normal, normal) > 1e-28 * glm::dot(ab, ab) * glm::dot(ac, ac))) {
    const Vec3d candidates[3] = {closestPointOnSegment(p, a, b), closestPointOnSegment(p, b, c),
                                 closestPointOnSegment(p, c, a)};
    const Vec3d* best = &candidates[0];
    for (const Vec3d& q : candidates)
      if (distanceSquared(p, q) < distanceSquared(p, *best)) best = &q;
    return *best;
  }
  // Ericson, Real-Time Collision Detection, 5.1.5: test the Voronoi regions of a, b, the
  // edge ab, c, the edge ac, the edge bc, then the face.
  const Vec3d ap = p - a;
  const double d1 = glm::dot(ab, ap), d2 = glm::dot(ac, ap);
  if (d1 <= 0.0 && d2 <= 0.0) return a;
  const Vec3d bp = p - b;
  const double d3 = glm::dot(ab, bp), d4 = glm::dot(ac, bp);
  if (d3 >= 0.0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) return a + (d1 / (d1 - d3)) * ab;
  const Vec3d cp = p - c;
  const double d5 = glm::dot(ab, cp), d6 = glm::dot(ac, cp);
  if (d6 >= 0.0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) return a + (d2 / (d2 - d6)) * ac;
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0)
    return b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b);
  const double denominator = 1.0 / (va + vb + vc);
  return a + (vb * denominator) * ab + (vc * denominator) * ac;
}

struct ClosestPointQuery::Impl {
  std::vector<Vec3d> positions;
  std::vector<Triangle> triangles;
  std::unique_ptr<detail::TriangleScene> scene;
  double sceneMagnitude = 0.0;  // max |coordinate| over the vertices
};

namespace {

struct QueryState {
  const std::vector<Vec3d>* positions;
  const std::vector<Triangle>* triangles;
  Vec3d point;
  double slack;  // absolute culling slack for this query (float rounding of scene + point)
  ClosestPoint best;
};

// The culling radius for Embree: the exact distance inflated so that float rounding of the
// vertices (Embree's copy and its box bounds), of the query point and of the sphere-box test
// cannot cull a triangle whose double distance is below `distance`. Each of those errors is
// a few float ulps of the magnitude of the coordinates involved; `slack` is 64 ulps of it.
float cullingRadius(double distance, double slack) {
  const float r = static_cast<float>(distance * (1.0 + 64.0 * FLT_EPSILON) + slack);
  return std::nextafter(r, std::numeric_limits<float>::infinity());
}

bool visitTriangle(RTCPointQueryFunctionArguments* args) {
  auto* state = static_cast<QueryState*>(args->userPtr);
  const Index t = args->primID;
  const Triangle& tri = (*state->triangles)[t];
  const auto& positions = *state->positions;
  const Vec3d q = closestPointOnTriangle(state->point, positions[tri[0]], positions[tri[1]],
                                         positions[tri[2]]);
  const double distance = std::sqrt(distanceSquared(state->point, q));
  if (distance < state->best.distance ||
      (distance == state->best.distance && t < state->best.triangle)) {
    state->best = {distance, t, q};
    const float radius = cullingRadius(distance, state->slack);
    if (radius < args->query->radius) {
      args->query->radius = radius;
      return true;  // the radius shrank: Embree may cull more
    }
  }
  return false;
}

}  // namespace

ClosestPointQuery::ClosestPointQuery(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
ClosestPointQuery::ClosestPointQuery(ClosestPointQuery&&) noexcept = default;
ClosestPointQuery& ClosestPointQuery::operator=(ClosestPointQuery&&) noexcept = default;
ClosestPointQuery::~ClosestPointQuery() = default;

Expected<ClosestPointQuery> ClosestPointQuery::build(const TriangleMesh& mesh) {
  if (Status status = detail::checkIndexedMesh(mesh.positions, mesh.triangles, mesh.sourceName);
      !status.ok())
    return status.error();
  auto impl = std::make_unique<Impl>();
  impl->positions = mesh.positions;
  impl->triangles = mesh.triangles;
  for (const Vec3d& p : impl->positions)
    impl->sceneMagnitude = std::max(impl->sceneMagnitude, maxAbsCoordinate(p));
  if (!(impl->sceneMagnitude < 0.25 * FLT_MAX))
    return InputError{mesh.sourceName, "", "coordinates too large for Embree's float BVH"};
  // High quality: built once, queried by millions of samples in `verify`.
  auto scene = detail::TriangleScene::build(impl->positions, impl->triangles,
                                            RTC_BUILD_QUALITY_HIGH, mesh.sourceName);
  if (!scene.ok()) return scene.error();
  impl->scene = std::move(scene.value());
  return ClosestPointQuery(std::move(impl));
}

std::size_t ClosestPointQuery::numTriangles() const { return impl_->triangles.size(); }

ClosestPoint ClosestPointQuery::closest(const Vec3d& p) const {
  QueryState state{&impl_->positions, &impl_->triangles, p,
                   64.0 * FLT_EPSILON * (impl_->sceneMagnitude + maxAbsCoordinate(p)), {}};
  RTCPointQuery query;
  query.x = static_cast<float>(p.x);
  query.y = static_cast<float>(p.y);
  query.z = static_cast<float>(p.z);
  query.time = 0.0f;
  query.radius = std::numeric_limits<float>::infinity();
  RTCPointQueryContext context;
  rtcInitPointQueryContext(&context);
  rtcPointQuery(impl_->scene->scene(), &query, &context, &visitTriangle, &state);
  return state.best;
}

void ClosestPointQuery::closest(std::span<const Vec3d> points, std::span<ClosestPoint> out) const {
  LOOPBOUND_CHECK(points.size() == out.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, points.size(), 256), [&](const auto& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) out[i] = closest(points[i]);
  });
}

}  // namespace loopbound::render
