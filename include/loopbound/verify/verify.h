// Independent check of an adaptive refinement against OpenSubdiv (issue 4, `loopbound
// verify`). Nothing here trusts the bound code: the limit surface comes from OpenSubdiv
// (Far limit positions at dyadic points, Bfr at arbitrary parameters), distances from exact
// closest-point queries (render/closest_point.h), topology from the output mesh itself.
//
// Checks, all of which must hold for `passed`:
//  1. limit -> output: every exact limit sample (Far, all dyadic points of level
//     `sampleLevel` of every input face) lies within eps of the output mesh (closest point);
//  2. output -> limit: for every output triangle, points of a barycentric grid of the
//     triangle are compared with the limit point at the same surface parameter (Bfr on the
//     input face), which bounds their distance to the limit surface from above; each must be
//     within the triangle's certified bound, and that bound within eps. Where a point is
//     farther than the bound from that limit point and the bounds are not parametric
//     (RefineOptions::parametricBounds; a distance-form bound pairs T(phi(u)) with x(u)), a
//     local search (OsdReference::searchNearLimitPoints, within the triangle's parameter
//     domain, where the paired limit point lies) looks for a nearer limit point, and the
//     nearer distance counts: still an upper bound of the distance to the limit surface.
//     Points where Bfr is only approximate (a 4^-10 corner region at extraordinary
//     vertices) are skipped and counted; check 1 covers them with exact samples;
//  3. the output is a 2-manifold with the input's Euler characteristic: every edge used
//     once in each direction, except edges on the input's boundary (issue 5: an edge with no
//     reverse must lie, by its triangle's parameters, on a boundary side of the input face),
//     so closed input gives closed output and open input has no crack anywhere else; every
//     vertex is used;
//  4. balance: leaves linked across a side differ by at most one level (paper Sec. 4); sides
//     on the mesh boundary have no link.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "loopbound/core/expected.h"
#include "loopbound/mesh/mesh.h"
#include "loopbound/refine/adaptive.h"

namespace loopbound::verify {

struct VerifyOptions {
  double eps = 0.0;  ///< absolute; the refinement's target
  /// Dyadic level of the limit samples per input face (check 1); -1 chooses the largest level
  /// <= 7 whose sample count stays within maxLimitSamples.
  int sampleLevel = -1;
  std::size_t maxLimitSamples = 4'000'000;
  /// Level of the barycentric grid per output triangle for check 2 ((2^k+1)(2^k+2)/2 points).
  int triangleSampleLevel = 2;
  int threads = 0;  ///< 0: TBB default
};

struct VerifyReport {
  double eps = 0.0;
  double bboxDiagonal = 0.0;
  // check 1
  int sampleLevel = 0;
  std::size_t limitSamples = 0;
  /// Samples where Far's vertex limit is not the limit surface (OsdUniformResult::limitExact:
  /// darts, semi-sharp features not decayed by sampleLevel), skipped.
  std::size_t limitSamplesSkipped = 0;
  double limitToOutputMax = 0.0;  ///< max over samples of distance to the output
  // check 2
  std::size_t outputSamples = 0;
  /// Samples in the corner regions where Bfr is only approximate (isBfrExact false), skipped.
  std::size_t outputSamplesSkipped = 0;
  /// Samples farther than their bound from the limit point at equal parameters, searched.
  std::size_t outputSamplesSearched = 0;
  /// max over samples of the distance to the nearest limit point known (equal parameters,
  /// or the search's): an upper bound of the distance to the limit surface
  double outputToLimitMax = 0.0;
  double outputToLimitParametricMax = 0.0;  ///< max |T(u,v) - x(u,v)| at equal parameters
  double measuredOverBoundMax = 0.0;   ///< max over triangles of measured / certified bound
  double measuredOverBoundMedian = 0.0;
  std::size_t boundViolations = 0;     ///< samples whose distance exceeds their triangle's bound
  double maxCertifiedBound = 0.0;
  // check 3
  bool watertight = false;        ///< no crack (edges without reverse only on the input's boundary)
  std::size_t boundaryEdges = 0;  ///< output edges on the input's boundary
  long eulerInput = 0, eulerOutput = 0;
  std::string topologyProblem;
  // check 4
  bool balanced = false;
  std::string balanceProblem;

  bool passed = false;
  std::vector<std::string> failures;  ///< human-readable, one per failed check

  /// JSON object with every field above.
  [[nodiscard]] std::string toJson() const;
};

/// Runs the four checks. `forest` is the forest refine() returned with the result (for
/// check 4; may be empty, then check 4 uses the output's triangle levels across edges).
/// Cost: O(4^sampleLevel F log T) closest-point queries plus Bfr evaluations.
Expected<VerifyReport> verifyRefinement(const TriangleMesh& input, const refine::RefineResult& result,
                                        const std::vector<refine::NodeInfo>& forest,
                                        const VerifyOptions& options);

}  // namespace loopbound::verify
