// OpenSubdiv as the reference implementation (STYLE.md #13, #15): Far uniform refinement
// with PrimvarRefiner (refined and exact limit positions) and Bfr dense limit evaluation.
// Part of loopbound_verify only; the core library never links OpenSubdiv. OpenSubdiv types
// stay behind a pimpl so users of this header need no OpenSubdiv include paths.
//
// Scheme options match ours: Sdc::SCHEME_LOOP, boundary interpolation VTX_BOUNDARY_EDGE_ONLY
// unless the mesh's tags say otherwise (`t interpolateboundary`), crease method from the
// tags (default uniform), crease and corner sharpness passed through.
//
// Parametrization of a base face (a0, a1, a2) for every evaluation here: Bfr's triangle
// parametrization (bfr/parameterization.h, Parameterization::TRI): corner a0 is
// (u, v) = (0, 0), a1 is (1, 0), a2 is (0, 1); the barycentric weights of (u, v) are
// (1 - u - v, u, v). The subdivision (dyadic) structure matches the child convention of
// subdiv/uniform.h: child 0 of a face is {u + v <= 1/2}, the midpoints m01, m12, m20 are
// (1/2, 0), (1/2, 1/2), (0, 1/2).
//
// Accuracy of Bfr (measured in tests/test_osd_reference.cpp against exact limit points,
// i.e. Far's PrimvarRefiner::Limit at the vertices of a uniform level, which sit at the
// dyadic points of the face). Regular regions are exact: Bfr evaluates the quartic
// box-spline patches (measured 1.7e-16 of the bounding-box diagonal). Around an extraordinary
// vertex Bfr refines adaptively approxLevelSmooth times and closes the remaining corner
// sub-triangle (the one of level approxLevelSmooth at that corner, parameter size
// 2^-approxLevelSmooth) with a Gregory triangle; outside those corner sub-triangles it is
// exact again (at approx level 10, max 1.3e-16 at the level-5 dyadic points of faces with
// valences 3..12). Inside them the error is first order in the region's size: measured
// max |Bfr - exact| / diagonal inside the Gregory region for approx levels 1..5 decays by the
// subdominant eigenvalue lambda_n = 3/8 + cos(2 pi / n) / 4 per level (x0.37 around the
// valence-3/4 vertices, x0.42 valence 5, x0.55 valence 8, x0.59 valence 12); at level 5 it is
// 1.0e-4 (n = 3), 1.1e-4 (5), 3.7e-4 (8), 1.0e-3 (12), which extrapolates to about 8e-7,
// 1.5e-6, 1.9e-5 and 7e-5 of the diagonal at the maximum level 10 (higher valences are
// worse: lambda_n -> 5/8). So Bfr is a reference to rounding everywhere except in tiny corner
// regions (area fraction 4^-10 of a face) at extraordinary vertices, where it can be off by
// up to ~1e-4 of the diagonal; isBfrExact() tells the two apart, and the exact dyadic grids
// of refineUniform (OsdUniformOptions::dyadicGrid) cover those corners exactly.
#pragma once

#include <array>
#include <cstddef>
#include <limits>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "loopbound/core/expected.h"
#include "loopbound/core/types.h"
#include "loopbound/mesh/mesh.h"

namespace loopbound::verify {

/// Far's adaptive refinement (hence Bfr's approximation level) is limited to 10 levels.
inline constexpr int kBfrMaxApproxLevel = 10;

struct OsdReferenceOptions {
  int bfrApproxLevelSmooth = kBfrMaxApproxLevel;  ///< Bfr::SurfaceFactory::Options::SetApproxLevelSmooth
  int bfrApproxLevelSharp = kBfrMaxApproxLevel;   ///< ... SetApproxLevelSharp
};

/// One level of a Far uniform refinement, in OpenSubdiv's own numbering.
struct OsdLevel {
  TriangleMesh mesh;  ///< refined (not limit) positions, Far's vertex and face order
  // Relations to the previous level (empty at level 0), all in the previous level's numbering:
  std::vector<Index> vertexChildVertex;           ///< per previous vertex: its child vertex here
  std::vector<std::array<Index, 2>> edgeVertices;  ///< per previous edge: its endpoints
  std::vector<Index> edgeChildVertex;             ///< per previous edge: its midpoint vertex here
  std::vector<std::array<Index, 4>> faceChildFaces;  ///< per previous face: Far's 4 child faces
};

struct OsdUniformOptions {
  int levels = 1;
  bool limit = true;          ///< PrimvarRefiner::Limit positions of the last level
  bool limitNormals = false;  ///< unit tan1 x tan2 from PrimvarRefiner::Limit (needs limit)
  /// Per base face, the last-level vertex at each dyadic point (i / 2^L, j / 2^L) of the
  /// face (order of dyadicGridCoords). With `limit`, these are limit samples, exact where
  /// OsdUniformResult::limitExact says so.
  bool dyadicGrid = false;
  /// Per base face, its last-level faces with their corners in its (u, v) (descendantFaces).
  bool descendantFaces = false;
  /// Each level's mesh.tags: Far's own sharpness there (edges and vertices above 0: decayed
  /// semi-sharp features, infinitely sharp boundaries and corners) with the input's boundary
  /// interpolation and crease method, so that a level subdivides on as the input does.
  bool sharpnessTags = false;
};

/// A face of the last level inside a base face, with its corners (in its own vertex order)
/// as dyadic grid coordinates (i, j): the base face's (u, v) = (i, j) / 2^levels.
struct DescendantFace {
  Index face = kInvalidIndex;
  std::array<std::array<int, 2>, 3> ij{};
};

struct OsdUniformResult {
  std::vector<OsdLevel> levels;       ///< 0..options.levels
  std::vector<Vec3d> limitPositions;  ///< per last-level vertex (if options.limit)
  /// Per last-level vertex (if options.limit): 1 where Far's vertex limit is the limit
  /// surface. It is not at a vertex still semi-sharp at that level (the vertex or an
  /// incident edge: Far's mask treats the feature as infinitely sharp before it decays,
  /// 0.001 off at level 6 on a crease of sharpness 6.5 whose bound was 0.00024) nor at a
  /// dart (one infinitely sharp or boundary edge, no corner: Far takes the smooth mask).
  std::vector<std::uint8_t> limitExact;
  std::vector<Vec3d> limitNormals;    ///< per last-level vertex (if options.limitNormals)
  /// numBaseFaces x dyadicGridSize(levels) vertex indices of the last level (if dyadicGrid)
  std::vector<Index> dyadicGridVertices;
  /// Per base face, its 4^levels last-level faces (if descendantFaces)
  std::vector<std::vector<DescendantFace>> descendantFaces;
};

/// Number of points of the dyadic barycentric grid of level k: (2^k + 1)(2^k + 2) / 2.
std::size_t dyadicGridSize(int level);
/// The grid's (u, v): for j = 0..N, i = 0..N - j (j outer): (i / N, j / N), N = 2^level.
std::vector<Vec2d> dyadicGridCoords(int level);

/// A limit point with its first derivatives in the face's (u, v) (see header comment).
struct LimitSample {
  Vec3d position{0.0};
  Vec3d du{0.0};
  Vec3d dv{0.0};
};

/// A search for a limit point near `target` (OsdReference::searchNearLimitPoints): from the
/// face parameters `start`, within the parameter triangle `domain` of the same face.
struct NearPointQuery {
  std::array<Vec2d, 3> domain{};
  Vec2d start{0.0};
  Vec3d target{0.0};
};

/// What the search found: a limit point x(uv), so `distance` = |x(uv) - target| bounds the
/// distance from the target to the limit surface from above (with Bfr's accuracy: `exact`
/// is isBfrExact at uv).
struct NearLimitPoint {
  Vec2d uv{0.0};
  Vec3d position{0.0};
  double distance = std::numeric_limits<double>::infinity();
  bool exact = false;
};

/// Built once from a triangle mesh; const methods are thread-safe (Bfr uses a thread-safe
/// topology cache; every evaluation makes its own Bfr::Surface).
class OsdReference {
 public:
  /// Fails (InputError) if OpenSubdiv rejects the topology. O(V + F) plus Far's setup.
  static Expected<OsdReference> build(const TriangleMesh& mesh, const OsdReferenceOptions& options = {});

  OsdReference(OsdReference&&) noexcept;
  OsdReference& operator=(OsdReference&&) noexcept;
  ~OsdReference();

  [[nodiscard]] std::size_t numBaseFaces() const;
  [[nodiscard]] std::size_t numBaseVertices() const;

  /// Far::TopologyRefiner::RefineUniform to options.levels, then PrimvarRefinerReal<double>
  /// Interpolate per level and Limit at the last. Builds a fresh refiner from the stored base
  /// level each call. Cost O(4^L F).
  [[nodiscard]] OsdUniformResult refineUniform(const OsdUniformOptions& options) const;

  /// Bfr limit position (and derivatives) at (u, v) of base face `face`. Builds a Surface
  /// per call (O(patch setup)); use sampleFace for many points of one face.
  /// Precondition face < numBaseFaces(), u, v >= 0, u + v <= 1.
  [[nodiscard]] LimitSample evaluate(Index face, double u, double v) const;

  /// Bfr limit samples of one base face at the given (u, v), into `out` (same size as uv).
  /// One Surface for all points. Returns false if Bfr has no limit surface for the face.
  bool sampleFace(Index face, std::span<const Vec2d> uv, std::span<LimitSample> out) const;

  /// For each query, a limit point near its target: descents from the start and from the
  /// four nearest points of a barycentric grid of the domain (16 intervals per side, 153
  /// points), each by Gauss-Newton steps on |x(u) - target|^2 with Bfr's first derivatives
  /// (along a side of the domain when the point is on one, else in the plane), projected
  /// back into the domain, with backtracking; the nearest point met. A local search, so not
  /// necessarily the nearest limit point (one start only once missed a bound by 1.26x on a
  /// 3%-jittered mesh, against a brute-force 80,000-point scan of the domain; with five
  /// starts it matched), but what it returns is always a limit point. One Surface for all
  /// queries of the face, at most 153 + 5 (1 + 16 `iterations`) evaluations per query.
  /// When the nearest point met lies in a Gregory corner (not isBfrExact), the search is
  /// repeated on the mesh after two Far steps (the same limit surface, whose corner regions
  /// are 16 times smaller; built on first need, with Far's decayed sharpness as its tags), in
  /// the level-2 face holding that point, and an exact point found there is returned instead:
  /// near high-valence vertices the nearest limit point of an output triangle's sample can lie
  /// that deep in the corner (a valence-32 pole at level 8: parameter 6e-4, inside Bfr's
  /// 2^-10 corner).
  /// Returns false if Bfr has no limit surface for the face. Precondition: each domain lies
  /// in the face.
  bool searchNearLimitPoints(Index face, std::span<const NearPointQuery> queries, std::span<NearLimitPoint> out,
                             int iterations = 16) const;

  /// The limit position at (u, v) of a face, exactly where possible: at a corner Far's limit
  /// of that vertex, except at a dart (one infinitely sharp edge: Far takes the smooth mask
  /// there), whose limit comes from the eigenvector of its ring under Far's own weights
  /// (to rounding); at a vertex with a semi-sharp tag Far's limit after the tags have decayed
  /// (ceil of the largest finite sharpness Far steps, if the mesh then has at most 4M faces),
  /// unless the vertex is a dart there; elsewhere Bfr on this mesh where isBfrExact,
  /// else Bfr on the finer mesh of searchNearLimitPoints (two Far steps: the same surface and
  /// parametrization, corners 16 times smaller), in the level-2 face holding the point.
  /// False when none is exact there (at a dart whose Far stencils reach outside its ring or
  /// whose weights do not converge, at a semi-sharp corner beyond the budget or a dart after
  /// decay, within 2^-12 of an extraordinary or tagged corner, in parameter) or Bfr has no
  /// surface for the face; `out` is then unspecified. What it needs
  /// is built on the first call that needs it.
  bool exactLimitPosition(Index face, const Vec2d& uv, Vec3d& out) const;

  /// False if (u, v) lies in the Gregory corner region that Bfr approximates (see the header
  /// comment): the corner sub-triangle of level approxLevel at a corner that is not a regular
  /// smooth vertex (valence 6, no boundary, no crease or corner tag). True means Bfr is exact
  /// to rounding there (for semi-sharp creases: if their sharpness is below approxLevelSharp).
  /// O(1).
  [[nodiscard]] bool isBfrExact(Index face, double u, double v) const;

 private:
  struct Impl;
  struct Finer;
  explicit OsdReference(std::unique_ptr<Impl> impl);
  /// The level-2 reference of searchNearLimitPoints, or nullptr (when this is one).
  const Finer* finer() const;
  /// Far's limit of base vertex `vertex` once every semi-sharp tag has decayed, where its
  /// masks are the limit there (exactLimitPosition); false elsewhere. Built on first use.
  bool decayedVertexLimit(Index vertex, Vec3d& out) const;
  /// The limit of dart `vertex` (one infinitely sharp edge, no semi-sharp tag): the dominant
  /// left eigenvector of its ring matrix, whose weights are Far's own (the stencils of one
  /// Far step), applied to the ring; false where the stencils reach outside the ring.
  /// Built for every dart on first use.
  bool dartLimit(Index vertex, Vec3d& out) const;
  std::unique_ptr<Impl> impl_;
};

/// Our uniform refinement against Far's at one level (absolute errors; divide by the
/// bounding-box diagonal for relative ones).
struct UniformLevelComparison {
  int level = 0;
  std::size_t vertices = 0, triangles = 0;
  double maxRefinedError = 0.0;  ///< max |ours - Far| of refined (Interpolate) positions
  double maxLimitError = 0.0;    ///< max |ours - Far| of limit positions (Limit), with and without normals
  double maxNormalError = 0.0;   ///< max |ours - Far| of unit limit normals (tan1 x tan2)
  /// max over vertices of |ours - Far| (unit normals) times the mean length of the vertex's
  /// edges at this level: the normal's rounding error scales like eps |p| / |tangent| and the
  /// tangent masks scale with the local edge length, so this is the quantity to compare with
  /// a tolerance relative to the bounding-box diagonal (like positions).
  double maxScaledNormalError = 0.0;
  /// Empty if the vertex correspondence is a bijection and maps our triangles onto Far's
  /// with the same orientation; otherwise what differs.
  std::string topologyProblem;
};

/// Compares subdiv::subdivideOnce / subdiv::refineUniform (levels 1..maxLevel, limit
/// positions and normals) with Far on `mesh`. The vertex correspondence is exact, not by
/// nearest position: level 0 is the identity; at each step a parent vertex maps to Far's
/// child of its image (TopologyLevel::GetVertexChildVertex) and our midpoint of edge (a, b)
/// to Far's child of the edge between the images of a and b (FindEdge, GetEdgeChildVertex).
/// Open and tagged meshes are compared with the boundary mode and crease method of their tags
/// (OpenSubdiv's defaults otherwise: VTX_BOUNDARY_EDGE_ONLY, uniform crease decay).
/// Errors: our refinement's InputError (e.g. tags), or Far rejecting the mesh.
/// Cost O(4^maxLevel F) time and memory, a few times a single refinement.
Expected<std::vector<UniformLevelComparison>> compareUniformWithOsd(const TriangleMesh& mesh, int maxLevel);

}  // namespace loopbound::verify
