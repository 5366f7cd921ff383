// Adaptive refinement of a Loop subdivision surface to a certified distance bound (Wu &
// Peters Sec. 4, Figs. 5 and 6; ../shared/PAPER.md "Triangles that are not whole patches"),
// closed or open, with OpenSubdiv's boundary and crease semantics (Sec. 5.2, issue 5:
// refine/feature_patches.h, docs/design/adaptive-creases.md).
//
// Build once, refine many (STYLE.md #6): AdaptiveRefiner is constructed from a validated
// triangle mesh with its tags (topology, root patches, forced splits of faces with two or
// more extraordinary corners, the configurations of the boundary and crease patches), then
// refine() runs the error-driven splitting, the balancing and
// the crack-free triangulation for one set of options. refine() is const, allocates only
// its own result and touches no global state: independent calls may run concurrently.
//
// The guarantee (two-sided): for every output triangle t, every point of the part of the
// limit surface that t stands for lies within triangleBound[t] of t and every point of t
// within triangleBound[t] of that part of the limit surface; triangleBound[t] <= eps for
// all t when `met` is true. Bounds are certified (outward rounding, core/certified.h) and
// include a documented round-off slack for the floating-point nets and vertex positions.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "loopbound/bounds/estimator.h"
#include "loopbound/bounds/patch.h"
#include "loopbound/bounds/tables.h"
#include "loopbound/core/expected.h"
#include "loopbound/core/types.h"
#include "loopbound/mesh/mesh.h"

namespace loopbound::refine {

/// Settings fixed when the refiner is built.
struct BuildOptions {
  bounds::Parametrization parametrization = bounds::Parametrization::Exact;
};

/// Optional extra split criterion (view dependence, issue 6): called with the certified
/// bound of a triangle about to be output (a whole patch or a crack-free piece of one) and
/// the triangle's three vertices (limit positions, counter-clockwise). Returns true when the
/// triangle must be refined further. Must be thread-safe (called concurrently when
/// RefineOptions::threads != 1) and deterministic.
using SplitCriterion =
    std::function<bool(const bounds::PatchBound& bound, const std::array<Vec3d, 3>& triangle)>;

struct RefineOptions {
  /// Absolute bound on the two-sided distance (same units as the positions). +inf is allowed
  /// when only `criterion` decides; zero, negative or NaN gives an empty result, met = false.
  double eps = 0.0;
  /// Deepest quadtree level (input faces are level 0). At most kMaxSupportedLevel.
  int maxLevel = 12;
  /// Cap on output triangles; 0 = defaultTriangleBudget() (what fits in about the machine's
  /// memory, at most 2^28). When the eps-driven refinement would exceed it, the result is
  /// the refinement with the largest level cap that fits (only the forced splits of level 0
  /// cannot be undone), found in about twice the time of that result, and `met` is false.
  std::size_t maxTriangles = 0;
  bounds::Estimator estimator = bounds::Estimator::Signed;
  /// Lookahead depth: a smooth patch whose bound exceeds eps is bounded once more from its
  /// four children (their certified bounds plus the affine offset between their triangles
  /// and its own) before it is split; with depth 2 the children's bounds are themselves
  /// tightened from theirs. Certified and never looser. Depth 1 costs the four child
  /// bounds (which a split needs anyway) and three midpoint limits per failing patch, and
  /// gives 5-25% fewer triangles with parametric bounds (the distance form, see
  /// parametricBounds, builds on it); depth 2 (its deeper step only within 1.15 eps)
  /// another 0.4-2.4% with parametric bounds at +13-23% instructions, under 1% with the
  /// distance form. A face with two or more extraordinary corners (no table of its own)
  /// is bounded from its four children the same way and output whole where that meets eps
  /// (RefineResult::forcedKeptWhole).
  /// 0 = off (the paper's rule: split while the patch's own bound exceeds eps, and every
  /// face with two or more extraordinary corners before bounding). Clamped to
  /// [0, kMaxLookahead].
  int lookahead = 1;
  /// What a triangle's bound bounds. false (default): the two-sided distance between the
  /// triangle and its part of the limit surface. A triangle whose patch was bounded from its
  /// children (lookahead, or a crack-free piece's fallback) may then carry the distance form:
  /// |x(u) - M(phi(u))| <= bound, M the triangle's affine map, for a homeomorphism phi of its
  /// parameter triangle onto itself, affine on cells: the children (side midpoints slid
  /// along the sides), the sixteen grandchildren where that still fails within 1.5 eps
  /// (interior points moved freely), or for crack-free pieces the parts of the children (or
  /// grandchildren) inside each piece. So the tangential part of the parametric error is
  /// not paid for at those points (src/refine/composite_bounds.h proves it, and
  /// tests/test_composite_bounds.cpp checks each form against OpenSubdiv). At 0.1%: 32-46% fewer triangles than
  /// parametric bounds at 1.2-2.1x the instructions; at 0.2% 24-51% at 1.6-2.8x (README).
  /// true: every bound is parametric, |x(u) - T(u)| at equal parameters (TriangleDomain),
  /// which texture or displacement lookups through the parameters need.
  bool parametricBounds = false;
  /// Worker threads: 0 = TBB's default, 1 = serial. The result is identical for any value.
  int threads = 0;
  /// Compute unit limit normals (mesh.normals) too, split where the limit surface has
  /// several (mesh.normalIndices): on an infinitely sharp crease one per side, at a corner one
  /// per face (its two edges' there), as a renderer's smooth shading needs; normals[v] is of
  /// OpenSubdiv's side there (its crease and corner tangents are of one side). Checked
  /// against Bfr's one-sided derivatives (test_refine's SplitNormalsAreEachSidesLimitNormal).
  bool computeNormals = false;
  /// Fill RefineResult::triangleDomain (what `verify` needs: 52 bytes per triangle).
  bool computeDomains = true;
  /// Extra split criterion, e.g. a screen-space bound; empty = none.
  SplitCriterion criterion;
  /// Upper bound on how far the consumer will move each output vertex before the triangles
  /// are used (e.g. float32RoundingBound, mesh/io.h, for a glTF file, whose positions are
  /// float32). Moving a triangle's vertices by at most r moves each of its points by at most
  /// r, so every bound is raised by r: patches are split until bound + r <= eps, the
  /// criterion sees the bound widened by r in each coordinate, and triangleBound / maxBound
  /// include r. 0 = the double positions are used as they are. Negative or NaN gives an
  /// empty result, met = false.
  double outputRounding = 0.0;
};

/// The triangle cap used when RefineOptions::maxTriangles is 0: physical memory /
/// `bytesPerTriangle` (a refinement peaks at about 250 bytes per output triangle; 400 leaves
/// the caller room), at most 2^28 and at least 10^6. O(1).
std::size_t defaultTriangleBudget(std::size_t bytesPerTriangle = 400);

inline constexpr int kMaxSupportedLevel = 24;
inline constexpr int kMaxLookahead = 2;

/// Why a refinement did not meet eps.
enum class Shortfall : std::uint8_t {
  None,          ///< every triangle's certified bound <= eps and no criterion asked for more
  MaxLevel,      ///< some triangle at maxLevel still exceeds eps (or the criterion)
  MaxTriangles,  ///< the triangle cap forced a lower level cap
};

/// Where an output triangle lies on the limit surface: its input face and the surface
/// parameters of its three vertices in that face, in Bfr's triangle parametrization
/// (verify/osd_reference.h: a0 = (0, 0), a1 = (1, 0), a2 = (0, 1)). Dyadic, exact in double.
/// With RefineOptions::parametricBounds the triangle's bound holds between T(u, v) (the
/// affine map of these parameters onto the triangle) and the limit point x(u, v) at the same
/// parameters. Without it (the default) a triangle counted in distanceFormTriangles has a
/// bound of the distance form instead: between T(phi(u, v)) and x(u, v) for a homeomorphism
/// phi of these parameters' triangle onto itself, which implies the two-sided distance.
struct TriangleDomain {
  Index face = kInvalidIndex;
  std::array<Vec2d, 3> uv{};
};

struct RefineResult {
  /// Indexed triangle mesh at exact limit positions (each vertex computed once, shared by
  /// all its triangles); orientation as the input; normals when requested.
  TriangleMesh mesh;
  std::vector<std::uint8_t> triangleLevel;  ///< quadtree level of the leaf each triangle is from
  std::vector<double> triangleBound;        ///< certified two-sided distance bound per triangle
  std::vector<TriangleDomain> triangleDomain;  ///< per triangle (if options.computeDomains)
  int maxLevel = 0;                         ///< deepest leaf level
  double maxBound = 0.0;                    ///< max of triangleBound
  bool met = false;                         ///< all bounds <= eps and criterion satisfied
  Shortfall shortfall = Shortfall::None;
  std::string reason;  ///< human-readable explanation when !met
  int levelCapUsed = 0;  ///< the level cap the output was made with (< maxLevel after a cap retry)

  // Counters (for --stats and benchmarks).
  std::size_t leaves = 0;         ///< quadtree leaves
  std::size_t nodes = 0;          ///< quadtree nodes (all levels)
  std::size_t balanceSplits = 0;  ///< splits made only to keep neighbours within one level
  std::size_t pieceSplits = 0;    ///< splits because a crack-free piece exceeded eps
  /// Base faces whose patch has two or more extraordinary corners (no table: their four
  /// children are bounded), and how many of them are output whole, bounded from those
  /// children (with RefineOptions::lookahead >= 1; the paper's rule splits them all).
  std::size_t forcedFaces = 0;
  std::size_t forcedKeptWhole = 0;
  std::size_t wholeTriangles = 0; ///< leaves output as one triangle
  /// Triangles (whole or pieces) whose bound is of the distance form (RefineOptions::parametricBounds).
  std::size_t distanceFormTriangles = 0;
  std::size_t distanceFormPieces = 0;  ///< those of them that are crack-free pieces
  bool parametricBounds = false;  ///< RefineOptions::parametricBounds of the refinement
  /// TileRefiner: the level-1 faces with distance forms in the snapshot this call read, made
  /// at these positions, and carried from the rest pose (TileRefiner::setPositions with
  /// FormsAtNewPositions::CarryFromRestPose); whichever call made the snapshot. 0 otherwise.
  std::size_t formFacesMade = 0;
  std::size_t formFacesCarried = 0;
  /// TileRefiner: the general faces (boundaries, creases, corners) whose bounds this call
  /// carried from the rest pose (CarryFromRestPose) rather than made. 0 otherwise.
  std::size_t generalFacesCarried = 0;
};

/// One quadtree node as seen by tests and tools (forest introspection).
struct NodeInfo {
  Index parent = kInvalidIndex;      ///< kInvalidIndex for roots (node f = input face f)
  Index firstChild = kInvalidIndex;  ///< children are firstChild + 0..3; kInvalidIndex for leaves
  int level = 0;
  /// Per side k: the node linked across side k (paper Fig. 5) and its side; for a leaf
  /// this is the neighbour at the same level or, if there is none, the coarser leaf.
  std::array<Index, 3> linkNode{};
  std::array<std::uint8_t, 3> linkSide{};
};

class AdaptiveRefiner {
 public:
  /// O(V + F) plus the configurations of the feature patches. Precondition:
  /// validateMesh(mesh) succeeded. Open meshes and crease/corner tags follow OpenSubdiv (the
  /// boundary mode and crease method from mesh.tags). Errors (as InputError naming the face,
  /// vertex or tag): smooth corners of valence outside [kMinValence, kMaxValence],
  /// `interpolateboundary` 0 (none) on an open mesh, invalid tags, a coordinate that is not
  /// finite or beyond kMaxCoordinateMagnitude (checked here too, as by setPositions).
  /// Vertices that no face uses are left out (dropUnusedVertices, mesh.h): they are not
  /// control points and do not count in boundingBoxDiagonal; setPositions still takes one
  /// position per input vertex.
  static Expected<AdaptiveRefiner> build(const TriangleMesh& mesh, const BuildOptions& options = {});

  AdaptiveRefiner(AdaptiveRefiner&&) noexcept;
  AdaptiveRefiner& operator=(AdaptiveRefiner&&) noexcept;
  ~AdaptiveRefiner();

  /// New positions for the same topology (animation): re-gathers the root nets. O(V + F).
  /// Error if positions.size() differs from the input's vertex count (unused vertices
  /// included) or a value is not finite.
  Status setPositions(std::span<const Vec3d> positions);

  /// Refines to options.eps (Sec. 4): splits every patch whose certified bound exceeds eps,
  /// balances (edge-adjacent leaves differ by at most one level, also across input faces),
  /// triangulates crack-free (Fig. 6) and certifies every output piece, splitting where a
  /// piece exceeds eps. Cost O(output) plus O(F). Thread-safe.
  ///
  /// Memory: the refiner keeps the working buffers of a call (the forest and the passes'
  /// records, about 300-550 bytes per output triangle) for the next call, one set per call
  /// running at once, none larger than 256 MB, freed with the refiner or by releaseBuffers().
  /// Refining the same mesh again (a new frame) then maps no new pages for them.
  [[nodiscard]] RefineResult refine(const RefineOptions& options) const;

  /// refine(options) into `result`, reusing the capacity of its arrays (mesh, per-triangle
  /// levels, bounds and domains): a renderer that keeps one result per view refines every
  /// frame without new pages for the output either. `result` is replaced entirely.
  void refine(const RefineOptions& options, RefineResult& result) const;

  /// Frees the working buffers refine() kept for the next call (a tool that refines once
  /// frees them before writing its output). Thread-safe; calls still running keep theirs.
  void releaseBuffers() const;

  /// Like refine() and also returns the final forest (node f = input face f; for tests).
  [[nodiscard]] RefineResult refine(const RefineOptions& options, std::vector<NodeInfo>* forest) const;

  [[nodiscard]] std::size_t numInputVertices() const;
  [[nodiscard]] std::size_t numInputFaces() const;
  /// Diagonal of the axis-aligned bounding box of the current control points (for eps in %).
  [[nodiscard]] double boundingBoxDiagonal() const;

  struct State;  ///< opaque (src/refine/adaptive.cpp)

 private:
  explicit AdaptiveRefiner(std::unique_ptr<State> state);
  std::unique_ptr<State> state_;
};

/// Convenience: validate, build, refine in one call from in-memory arrays.
Expected<RefineResult> refineMesh(std::span<const Vec3d> positions, std::span<const Triangle> triangles,
                                  const RefineOptions& options, const BuildOptions& build = {});

}  // namespace loopbound::refine
