// Uniform Loop refinement of a triangle mesh (closed, or open with opt-in boundary rules),
// with OpenSubdiv's rules (loop_rules.h): one step (subdivideOnce) for the adaptive refiner
// and the tests, and whole refinements to a level with limit projection and limit normals
// (refineUniform).
//
// Numbering convention of one step (fixed; the adaptive refiner and bounds/patch.h rely on
// it). For parent face f = (a0, a1, a2) with edge midpoints m01, m12, m20:
//   child face 4f+0 = (a0, m01, m20), 4f+1 = (m01, a1, m12), 4f+2 = (m20, m12, a2),
//   4f+3 = (m12, m20, m01);
// child vertices: first the parent vertices (same indices, moved by the vertex rule), then
// one vertex per parent edge: edge e is child vertex numParentVertices + e. Edges are
// numbered in order of first appearance in the face list (face f ascending, then side
// k = 0, 1, 2, side k being tri[k] -> tri[k+1]). refineUniform(levels = L) therefore numbers
// exactly as L calls of subdivideOnce.
//
// Vertices that no face uses are kept where they are (as OpenSubdiv does), normal zero.
//
// Scope: manifold, consistently oriented meshes; closed unless allowBoundary is set.
// Boundaries follow OpenSubdiv's VTX_BOUNDARY_EDGE_ONLY by default (boundary edges
// infinitely sharp: edge midpoint (1/2, 1/2), every boundary vertex a crease vertex
// (3/4, 1/8, 1/8), crease limit (2/3, 1/6, 1/6) and crease tangent masks) or
// VTX_BOUNDARY_EDGE_AND_CORNER (boundary vertices of one face are corners). Crease and corner
// tags (issue 5): any sharpness (>= 10 infinitely sharp), semi-sharp decay per level with the
// uniform or Chaikin method, vertex rules smooth/dart/crease/corner by the number of sharp
// edges, and the fractional blend of the parent's and the child's vertex masks when a
// feature decays (OpenSubdiv's Sdc::Scheme::ComputeVertexVertexMask / ComputeEdgeVertexMask);
// limit positions and normals use the rule of the last level (PrimvarRefiner::Limit). So, as
// in OpenSubdiv, the "limit" of fewer than ceil(max sharpness) levels is not the limit
// surface where semi-sharp features have not decayed yet (measured: up to 4% of the diagonal
// at level 1 on data/open/cube_semisharp.obj, 1.7% at levels 1-2 on OpenSubdiv's
// loop_icos_semisharp); from ceil(max sharpness) levels on it is (tests/test_creases.cpp).
// Boundaries stay opt-in (the adaptive refiner does not handle them yet); a tag naming a
// missing edge or vertex, or a non-finite sharpness, is an InputError naming the tag.
//
// Normals at interior crease and corner vertices are one-sided: OpenSubdiv's crease tangent
// masks take the side between the two crease ends in the vertex's edge order, and its corner
// masks edges 0 and 1. We track OpenSubdiv's first edge of every vertex through the levels
// (Vtr's child edge order), so these normals (normals[v]) equal Far's too
// (tests/test_creases.cpp). The other sides' (and faces') are split normals, per triangle
// corner through normalIndices: the same masks over each corner's own side.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#include "loopbound/core/expected.h"
#include "loopbound/core/types.h"
#include "loopbound/mesh/mesh.h"

namespace loopbound::subdiv {

/// The result of one Loop step: the child mesh (numbering in the header comment) and the
/// parent edges, so callers can map midpoints back to the edge they split.
struct RefinementStep {
  TriangleMesh child;  ///< positions after one step (not at the limit), triangles 4f+k
  /// Endpoints of parent edge e, oriented as in the face where e first appears
  /// (child vertex parentVertices + e is its midpoint vertex).
  std::vector<std::array<Index, 2>> edgeVertices;
  Index parentVertices = 0;
};

/// One Loop subdivision step of a manifold triangle mesh (closed, or open if allowed), with
/// its crease and corner tags (mesh.tags: sharpness per edge and vertex, decayed per level as
/// OpenSubdiv does; see crease_rules.h). The child mesh carries the child level's tags
/// (decayed sharpness of its sharp non-boundary edges and sharp vertices, and the resolved
/// boundary interpolation and crease method), so repeated calls equal refineUniform.
/// Precondition: none beyond the type (the mesh is checked: out-of-range or repeated
/// indices, boundary edges (unless allowed), non-manifold edges and vertices, inconsistent orientation,
/// tags, and 32-bit index overflow are InputErrors naming the element, never aborts).
/// Cost O(V + F * valence) for the topology pass plus O(V + E + F) for the rules;
/// parallel over vertices, edges and faces (TBB) for large meshes.
/// Sdc::Options::VtxBoundaryInterpolation. FromTags reads the mesh's `t interpolateboundary`
/// (OpenSubdiv's shape format: 1 EDGE_AND_CORNER, 2 EDGE_ONLY, absent EDGE_ONLY; 0 NONE is
/// refused on open meshes: OpenSubdiv turns those faces into holes, which we do not model).
enum class BoundaryInterpolation { FromTags, EdgeOnly, EdgeAndCorner };

/// Sdc::Options::CreasingMethod. FromTags reads `t creasemethod` (absent: uniform).
enum class CreaseMethodChoice { FromTags, Uniform, Chaikin };

struct StepOptions {
  /// Refine open meshes with OpenSubdiv's boundary rules (boundary edges infinitely sharp;
  /// with EDGE_AND_CORNER also every boundary vertex with a single face is a corner) instead
  /// of refusing them (tested against Far like the closed case).
  bool allowBoundary = false;
  BoundaryInterpolation boundaryInterpolation = BoundaryInterpolation::FromTags;
  CreaseMethodChoice creaseMethod = CreaseMethodChoice::FromTags;
};

Expected<RefinementStep> subdivideOnce(const TriangleMesh& mesh, const StepOptions& options = {});

/// The largest finite (semi-sharp) sharpness of the tags' creases and corners, 0 if none:
/// after ceil of it steps no semi-sharp feature is left (the uniform method decays by one
/// per step, and Chaikin's never raises the local maximum). O(tags).
float largestFiniteSharpness(const SubdivisionTags& tags);

/// Some child positions of one subdivideOnce step, for new positions of the same mesh: the
/// rules of the chosen child vertices are prepared once from the mesh's topology and tags,
/// then applied to any parent positions, bit for bit the values subdivideOnce gives those
/// vertices (the same operations in the same order; test_uniform checks every child vertex
/// of open, closed, tagged and Chaikin meshes). For a caller that needs a few child points
/// per frame, e.g. the adaptive refiner's forced faces (refine/adaptive.h setPositions),
/// instead of a whole step.
/// A vertex of one step's child mesh named by its parent element: the point of parent
/// vertex `a` (b = kInvalidIndex), or the midpoint vertex of parent edge {a, b}.
struct StepPoint {
  Index a = kInvalidIndex;
  Index b = kInvalidIndex;
  [[nodiscard]] bool isVertex() const { return b == kInvalidIndex; }
  friend bool operator==(const StepPoint&, const StepPoint&) = default;
};

class StepStencils {
 public:
  StepStencils() = default;
  /// `childVertices`: indices into subdivideOnce(mesh, options).child.positions (parent
  /// vertices 0..V-1 keep their index, the point of parent edge e is V + e in
  /// RefinementStep::edgeVertices order). Errors: as subdivideOnce, and an index past the
  /// child's vertices. Cost: O(V + F) for the connectivity, O(valence) per vertex chosen.
  static Expected<StepStencils> build(const TriangleMesh& mesh, const StepOptions& options,
                                      std::span<const Index> childVertices);
  /// The same with the child vertices named by their parents (no numbering of the child
  /// needed). Errors also for an edge {a, b} the mesh does not have.
  static Expected<StepStencils> build(const TriangleMesh& mesh, const StepOptions& options,
                                      std::span<const StepPoint> childVertices);
  /// out[i] = the child position of childVertices[i] for `parentPositions` (one per vertex
  /// of the mesh given to build). O(sum of the rules' sizes); parallel (TBB) when large.
  void apply(std::span<const Vec3d> parentPositions, std::span<Vec3d> out) const;
  [[nodiscard]] std::size_t size() const { return rules_.size(); }
  [[nodiscard]] std::size_t numParentVertices() const { return numParentVertices_; }
  /// Child point i as the linear combination apply evaluates, sum_j S_ij p_j: its terms
  /// (parent vertex j, weight S_ij) appended to `out`, one per point apply reads (a vertex
  /// may appear twice). O(its rule's size).
  void appendTerms(std::size_t i, std::vector<std::pair<Index, double>>& out) const;
  /// The step as a linear map S, child i = sum_j S_ij p_j, bounded over every rule: what
  /// carries an affine fit of the parents to the children (bounds/transport.h
  /// throughLinearStep). All three are upper bounds, rounded up.
  struct CombinationBounds {
    double absWeightSum = 1.0;      ///< max_i sum_j |S_ij| (1 up to rounding: Loop's rules are convex)
    double weightSumError = 0.0;    ///< max_i |sum_j S_ij - 1| (the stored weights' own rounding)
    double relativeRounding = 0.0;  ///< per coordinate |apply's value - exact S_i p| <= this * max_j |p_j|
  };
  /// O(sum of the rules' sizes).
  [[nodiscard]] CombinationBounds combinationBounds() const;

  /// How one child point is made from the parent positions (uniform.cpp: each kind is the
  /// expression subdivideOnce evaluates for it). Public for the implementation only.
  enum class Kind : std::uint8_t {
    Copy,        ///< an unused vertex: p[v]
    CenterRing,  ///< smooth interior vertex: a p[v] + b (sum of the ring, in order)
    CenterEnds,  ///< boundary vertex, untagged mesh: a p[v] + b (p[first] + p[last])
    Weighted,    ///< tagged mesh: a p[v], then + w_i p[n_i] in ring order (w_i != 0)
    EdgeEnds,    ///< sharp or boundary edge: a (p[e0] + p[e1])
    EdgeSmooth,  ///< a (p[e0] + p[e1]) + b (p[o0] + p[o1])
    EdgeBlend,   ///< semi-sharp edge: a p[e0] + a p[e1] + b p[o0] + b p[o1]
  };
  struct Rule {
    Kind kind = Kind::Copy;
    Index center = 0;         ///< the parent vertex (vertex kinds)
    std::uint32_t first = 0;  ///< its points in index_ (and weight_ for Weighted)
    std::uint32_t count = 0;
    double a = 0.0, b = 0.0;
  };

 private:
  /// What a requested child vertex is: the point of parent vertex `vertex`, or else of the
  /// parent edge whose own (smaller) half-edge is `halfedge`.
  struct ChildSource {
    Index vertex = kInvalidIndex;
    Index halfedge = kInvalidIndex;
  };
  template <class Resolve>
  static Expected<StepStencils> buildWith(const TriangleMesh& mesh, const StepOptions& options, std::size_t count,
                                          const Resolve& resolve);
  std::vector<Rule> rules_;
  std::vector<Index> index_;
  std::vector<double> weight_;  ///< Weighted only, parallel to index_
  std::size_t numParentVertices_ = 0;
};

struct UniformOptions {
  int levels = 1;               ///< number of Loop steps (0 allowed: only the projection)
  bool projectToLimit = true;   ///< move every output vertex to its limit position
  /// Fill `normals` with unit limit normals (tangent masks), and split them where the surface
  /// has several (`normalIndices`; tagged meshes and EDGE_AND_CORNER corners): at an interior
  /// crease vertex each side's, at a corner of several faces each face's.
  bool computeNormals = false;
  bool allowBoundary = false;   ///< as StepOptions::allowBoundary
  BoundaryInterpolation boundaryInterpolation = BoundaryInterpolation::FromTags;
  CreaseMethodChoice creaseMethod = CreaseMethodChoice::FromTags;
};

/// `options.levels` Loop steps, then (optionally) limit positions and limit normals of the
/// final control net (loop_rules.h interiorLimitMask / interiorTangentWeight). Output
/// numbering: as that many subdivideOnce calls. Normals are limit-surface normals
/// (outward for counter-clockwise input) also when projectToLimit is false.
/// Errors: as subdivideOnce, plus levels < 0 or an output that would exceed 32-bit indices.
/// Cost O(4^L F); the topology of levels >= 1 is derived from the parent's in O(F) per
/// level without searching (the half-edge twins of children follow from the parent's).
/// Without normals the last level's limit positions are computed from the level before it
/// (parent vertices keep their limit point; midpoints are regular), which spares the last
/// level's connectivity; values agree with the limit mask on the last level to rounding.
/// Measured (bench/bench_uniform.cpp, one thread, limit projection, levels 2..4 of four
/// shared meshes): 3.2-7.9x (median ~4.3x) the throughput of OpenSubdiv Far
/// (TopologyRefinerFactory + RefineUniform + PrimvarRefiner Interpolate + Limit).
/// Tagged meshes and EDGE_AND_CORNER boundaries take a general path (per-vertex rings with
/// sharpness, last-level connectivity for the limit) about 2x slower than the untagged one
/// (face.obj, 51,712 triangles, level 3: 0.58 s vs 0.31 s refine on a shared 2-core machine).
Expected<TriangleMesh> refineUniform(const TriangleMesh& mesh, const UniformOptions& options = {});

}  // namespace loopbound::subdiv
