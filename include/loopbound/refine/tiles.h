// Tiled refinement (docs/design/regular-tiles.md): the throughput form of refinement to a
// certified bound, for renderers and fine eps. After one Loop step every face has at most one
// extraordinary corner; each face of that level is output as a uniform grid of its own depth
// (a tile), the way hardware tessellation outputs a patch, and neighbouring tiles differ by at
// most one level, with the coarser tile's boundary cells cut into the crack-free pieces of
// Fig. 6 (refine/composite_bounds.h). No quadtree node per triangle: the depth of a regular
// tile comes from one a-priori bound (bounds/regular_tile.h), that of a tile with an
// extraordinary corner from the table bounds of the corner's chain of sub-patches and the
// a-priori bounds of the regular sub-patches beside it. At coarse eps an input face whose
// level-1 faces would all be single triangles is output whole (level 0), with Fig. 6's
// pieces towards neighbours that are not, bounded from its children.
//
// Shallow tiles are bounded as the adaptive refiner bounds a leaf: a level-1 face output as
// one triangle (or as its Fig. 6 pieces), a regular face's four cells at depth 1 and a fan
// face's four children (a chain of one level) take the smallest of their a-priori or table
// bound and the adaptive refiner's distance forms (midpoints slid, the grandchildren's grid;
// refine/composite_bounds.h; TileBuildOptions::distanceForms). They are what keeps whole the
// faces that nearly pass: at 0.1% 0.07-0.44x the triangles of OpenSubdiv's uniform refinement
// at the level whose measured error meets eps, without them 0.19-0.93x (README). They depend
// on the positions only, but cost up to about 20 us per level-1 face, so refine() computes
// them where an eps needs them (a regular face, or a fan with all its faces, some of whose
// a-priori bounds fail that eps), each only as far as that eps can tell, and keeps them per
// eps until setPositions.
//
// The guarantee is the adaptive refiner's: for every output triangle t the two-sided distance
// between t and its part of the limit surface is at most triangleBound[t], and
// triangleBound[t] <= eps for all t when `met`. A bound of the distance form (counted in
// RefineResult::distanceFormTriangles) holds between T(phi(u)) and x(u) for a homeomorphism
// phi of the triangle's domain (TriangleDomain) onto itself; every other bound, and every
// bound with TileOptions::parametricBounds, is parametric: |x(u) - T(u)| at equal parameters.
// Output as AdaptiveRefiner's: an indexed mesh at exact limit positions, every vertex
// computed once and shared, orientation as the input, watertight, closed for a closed input
// and with the input's boundary for an open one.
//
// The cost of the uniform structure is triangles: within a tile the depth is that of its worst
// cell, where the adaptive refiner refines each sub-patch only as far as it needs (at 0.01%
// 2.8-4x its triangles). Measured against it in the README (bench_refine).
//
// Open and tagged meshes (boundaries, creases, darts, corners, semi-sharp creases with the
// uniform crease method): a level-1 face at such a feature, and every face of a fan that has
// one, is a general face (docs/design/regular-tiles.md §8): a tile bounded cell by cell with
// the adaptive refiner's certified bounds of feature patches. Smooth boundaries cost little
// (suzanne at 0.1%: 1.8x the adaptive refiner's triangles), sharp creases about 2x
// (cube_sharp at 0.1%); at semi-sharp creases and corner tags a general face takes the
// depth of its corner cell, up to 6x (valence_5 with corner tags at 0.1%). Refused
// with an InputError naming the tag: boundary interpolation "none", and semi-sharp tags with
// Chaikin's crease method. No view-dependent criterion (yet).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>

#include "loopbound/core/expected.h"
#include "loopbound/core/types.h"
#include "loopbound/mesh/mesh.h"
#include "loopbound/refine/adaptive.h"

namespace loopbound::refine {

struct TileOptions {
  /// Absolute bound on |x - T| per triangle; zero, negative or NaN gives an empty result,
  /// met = false.
  double eps = 0.0;
  /// Deepest output level (input faces are level 0, output whole at coarse eps; the tiles
  /// start at level 1), at most 21:
  /// a tile's grid has at most bounds::kMaxTileDepth = 8 levels, the chains around
  /// extraordinary vertices go on to this cap.
  int maxLevel = 12;
  /// Cap on output triangles; 0 = defaultTriangleBudget() (what fits in about the machine's
  /// memory, at most 2^28). The count is known once the depths are chosen, before the output
  /// is made: over the cap the result is empty, `met` false, shortfall MaxTriangles.
  std::size_t maxTriangles = 0;
  /// Worker threads: 0 = TBB's default, 1 = serial. The result is identical for any value.
  int threads = 0;
  /// Fill RefineResult::triangleDomain (what `verify` needs).
  bool computeDomains = true;
  /// Unit limit normals (mesh.normals; split where the surface has several, mesh.normalIndices,
  /// as RefineOptions::computeNormals's: one per side of an infinitely sharp crease, one per
  /// face at a corner, from the general faces' cells there): tangents of the regular tiles'
  /// patches (bounds::RegularTangentWeights) and Loop's tangent masks at level-1 vertices.
  /// About 80 flops per vertex, and the faces around extraordinary vertices then always
  /// evaluate from their chains' nets.
  bool computeNormals = false;
  /// As RefineOptions::outputRounding: raises every bound by this much (float32 output).
  double outputRounding = 0.0;
  /// What a triangle's bound bounds (as RefineOptions::parametricBounds). false (default):
  /// the two-sided distance; a level-1 face output whole (depth 0, or a face around an
  /// extraordinary vertex without a chain) and its crack-free pieces may then carry the
  /// adaptive refiner's distance form (TileBuildOptions::distanceForms; counted in
  /// RefineResult::distanceFormTriangles). true: every bound is parametric, |x(u) - T(u)|
  /// at equal parameters (TriangleDomain).
  bool parametricBounds = false;
};

/// What TileRefiner::setPositions does with the distance forms (TileBuildOptions::
/// distanceForms) of the positions it replaces.
enum class FormsAtNewPositions : std::uint8_t {
  /// Dropped: refine() makes them again at the new positions where an eps needs them. The
  /// result of refine() is then a function of the positions and the options alone.
  Recompute,
  /// Carried from the rest pose (TileRefiner::setRestPose; Recompute if there is none) by
  /// bound transport (bounds/transport.h): an affine fit (A, t) from the rest pose to the
  /// new positions gives carried = ||A|| bound + 2 max |r_i|, which holds at the new
  /// positions as it held at the rest pose, in the same form. One fit per input face, over
  /// the control points its level-1 patches are made of, serves its four patches through
  /// the Loop step; a level-1 net's own fit is made where that one loses. Where the rest
  /// pose has no forms for an eps, or a carried bound fails where the rest's passed, that
  /// unit's forms are made at the new positions as with Recompute. The general faces'
  /// bounds (boundaries, creases, corners; open and tagged meshes) are carried by the fit of
  /// each face's net, and made again where a carried one fails where the rest's passed. For
  /// animation near a rest pose (skinning, rigid parts): a fit is about 0.15 us per input
  /// face against up to 20 us per level-1 face for the forms. The result then depends on
  /// the rest pose too (its bounds are carried, looser by the motion's non-affine part), and
  /// its triangles may differ from a Recompute's; every bound holds all the same
  /// (RefineResult::formFacesCarried and generalFacesCarried count the faces carried).
  CarryFromRestPose,
};

/// What a TileRefiner bounds besides the a-priori constants.
struct TileBuildOptions {
  /// The distance forms of the shallow tiles (refine/smooth_children.h wholeTriangleForms:
  /// the adaptive refiner's bounds of a whole leaf, from its children and grandchildren):
  /// every level-1 patch as one triangle and as its crack-free pieces, a regular face's four
  /// cells at depth 1, a fan face's four children, so that refine() keeps whole about the
  /// faces the adaptive refiner keeps whole (at 0.1%: bumpy 33,072 -> 13,056 triangles, demo
  /// 37,072 -> 17,376). At most about 5 us per level-1 face for what is read at depth 0 and
  /// 15 us for depth 1, on one thread, paid by the first refine() at an eps, for the faces it
  /// needs them on (not where the a-priori bounds they would replace pass, nor where the face
  /// cannot pass at that depth by lower bounds of its limit points' distances), and each form
  /// only as far as that eps can tell (a bound that passes is not tightened further; about
  /// half the cost). The forms of the last four eps are kept until setPositions (about 150
  /// bytes per level-1 face each). false: every bound a-priori or the table's (as
  /// TileOptions::parametricBounds), and nothing of this cost.
  bool distanceForms = true;
  /// With distanceForms: compute every face's forms, complete, in build and in every
  /// setPositions, about 20 us per level-1 face there, instead of in the first refine() at
  /// each eps; for a static mesh refined at many eps, whose first frame at a new eps should
  /// cost no more than the others. The triangles are the same either way; a triangle then
  /// reports its tightest bound (every form, not only as far as its eps needs).
  bool formsAtSetPositions = false;
};

class TileRefiner {
 public:
  /// One Loop step, the patches of its faces, their adjacency and the bounds that depend on
  /// the positions only (the a-priori constants of every regular face, the chains of the
  /// faces around extraordinary vertices through their first two levels, the level-1 limit
  /// points and what bounds each input face as one triangle; refine() bounds further chain
  /// levels and the distance forms when an eps needs them, and keeps them until
  /// setPositions). O(V + F).
  /// Precondition: validateMesh(mesh) succeeded. Errors (InputError naming the element or
  /// tag): boundary interpolation "none" on an open mesh, semi-sharp tags with Chaikin's
  /// crease method, an interior vertex of valence outside [kMinValence, kMaxValence], a
  /// feature configuration beyond its safety cap, a coordinate that is not finite or beyond
  /// kMaxCoordinateMagnitude (checked here too, as by setPositions).
  static Expected<TileRefiner> build(const TriangleMesh& mesh);
  static Expected<TileRefiner> build(const TriangleMesh& mesh, const TileBuildOptions& options);

  TileRefiner(TileRefiner&&) noexcept;
  TileRefiner& operator=(TileRefiner&&) noexcept;
  ~TileRefiner();

  /// New positions for the same topology (animation): one per input vertex (unused ones
  /// included: checked, then ignored). Redoes the Loop step's positions and the bounds,
  /// O(V + F) plus the fans' chains. Error (nothing changed), as AdaptiveRefiner's, if the
  /// count differs or a coordinate is not finite or beyond kMaxCoordinateMagnitude.
  /// With FormsAtNewPositions::CarryFromRestPose the distance forms are carried from the
  /// rest pose instead (see there; about 0.3 us per face where an eps needs them, or in
  /// setPositions with TileBuildOptions::formsAtSetPositions).
  Status setPositions(std::span<const Vec3d> positions, FormsAtNewPositions forms = FormsAtNewPositions::Recompute);
  /// Makes the current positions the rest pose whose distance forms
  /// setPositions(..., CarryFromRestPose) carries: the forms made at them so far, those
  /// refine() makes at them until the next setPositions, and with formsAtSetPositions every
  /// form. A typical animation builds at the rest pose, refines there at the eps it will
  /// use (or builds with formsAtSetPositions), calls setRestPose, and then per frame
  /// setPositions(frame, CarryFromRestPose) and refine(). A frame carries the rest's finest
  /// snapshot at or below its eps (down to half): refined at the rest also at 0.9 eps, the
  /// tighter bounds leave a margin for a motion that stretches, and far fewer are made again
  /// (fuze at 0.2% under a bend: 89 faces instead of 877). O(V) (a copy of the level-1
  /// positions); replaces an earlier rest pose. Not thread-safe against refine().
  void setRestPose();

  /// Refines to options.eps: per tile the smallest depth whose bound meets it, raised until
  /// neighbours differ by at most one level (a tile with an extraordinary corner at least as
  /// deep as each neighbour, as it has no piece bounds) and the crack-free pieces of every
  /// coarser tile meet it too. The result depends on the positions and the options only, not
  /// on the calls before it. const and thread-safe (the chain levels and distance forms it
  /// bounds are kept for later calls, under a lock). Cost: O(F) to choose the depths, then
  /// about 40 flops per output vertex and a few per triangle; the first call at an eps also
  /// computes the distance forms it needs (at most about 20 us per face, on
  /// options.threads; TileBuildOptions::distanceForms) and scans the faces for them (O(F),
  /// once per eps: the last four are remembered).
  [[nodiscard]] RefineResult refine(const TileOptions& options) const;
  /// refine(options) into `result`, reusing the capacity of its arrays (as
  /// AdaptiveRefiner's): `result` is replaced entirely, and a renderer that refines every
  /// frame into the same result maps no new pages for the output.
  void refine(const TileOptions& options, RefineResult& result) const;

  [[nodiscard]] std::size_t numInputFaces() const;
  [[nodiscard]] double boundingBoxDiagonal() const;  ///< of the input's control points

 private:
  struct State;
  explicit TileRefiner(std::unique_ptr<State> state);
  std::unique_ptr<State> state_;
};

}  // namespace loopbound::refine
