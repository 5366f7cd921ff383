// Exact closest-point queries against a triangle mesh, for `verify` (issue 4): the distance
// from dense limit-surface samples to the refined output. Embree's BVH culls with a query
// sphere (rtcPointQuery); each candidate triangle is measured exactly in double precision
// (Ericson, Real-Time Collision Detection, 5.1.5) against the caller's double positions.
//
// Why the float BVH cannot lose the true nearest triangle: Embree stores the vertices and
// box bounds in float and tests the sphere in float. The culling radius handed to Embree is
// therefore the exact double distance inflated by a slack of many float ulps of the scene's
// magnitude (vertex rounding, query-point rounding, box-test rounding are each below a few
// ulps), so a triangle within the current best distance is never culled; the reported
// distance is always the double distance to a real triangle.
#pragma once

#include <memory>
#include <span>

#include "loopbound/core/certified.h"
#include "loopbound/core/expected.h"
#include "loopbound/mesh/mesh.h"

namespace loopbound::render {

/// The closest point of a triangle (a, b, c) to p, in double (Ericson 5.1.5, Voronoi regions
/// of the vertices and edges, then the face). Degenerate triangles (collinear or coincident
/// corners) fall back to the closest point of their three edges. O(1).
Vec3d closestPointOnTriangle(const Vec3d& p, const Vec3d& a, const Vec3d& b, const Vec3d& c);

struct ClosestPoint {
  double distance = kInfinity;   ///< |p − point|, double precision
  Index triangle = kInvalidIndex;  ///< a triangle attaining it
  Vec3d point{0.0, 0.0, 0.0};    ///< the closest point on that triangle
};

/// Built once from a mesh (a copy of its positions and triangles is kept, so the mesh may
/// go away), then queried many times. Queries are const and thread-safe. Move-only.
class ClosestPointQuery {
 public:
  /// Builds the BVH: O(T log T). Errors: empty mesh, out-of-range indices, non-finite
  /// positions or Embree failures, as InputError naming mesh.sourceName and the element.
  static Expected<ClosestPointQuery> build(const TriangleMesh& mesh);

  ClosestPointQuery(ClosestPointQuery&&) noexcept;
  ClosestPointQuery& operator=(ClosestPointQuery&&) noexcept;
  ClosestPointQuery(const ClosestPointQuery&) = delete;
  ClosestPointQuery& operator=(const ClosestPointQuery&) = delete;
  ~ClosestPointQuery();

  /// The closest point of the mesh to p. Expected O(log T) for well-distributed meshes.
  /// Precondition: p finite.
  [[nodiscard]] ClosestPoint closest(const Vec3d& p) const;

  /// closest() for many points, in parallel (TBB). Precondition: out.size() == points.size().
  void closest(std::span<const Vec3d> points, std::span<ClosestPoint> out) const;

  [[nodiscard]] std::size_t numTriangles() const;

 private:
  struct Impl;
  explicit ClosestPointQuery(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace loopbound::render
