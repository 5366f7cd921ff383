// Adaptive refinement to a certified bound (Wu & Peters Sec. 4, Figs. 5, 6).
//
// Pipeline of refine(), for one level cap:
//  1. Error pass: per input face, depth first, the patch nets are computed on the fly from
//     the root net (PatchStencils::childNet, one net per level on a stack, no net stored);
//     a patch is split while its certified bound (or the optional criterion) says so. What
//     later passes would otherwise recompute from nets is kept: each leaf's certified
//     enclosure and each split node's three side midpoints (the output vertices there, and
//     the corners of its children), so every pass takes a patch's triangle from the
//     positions that are output.
//     A face whose patch has two or more extraordinary corners (forced) has no table of its
//     own: its four children (at most one extraordinary corner each) are bounded, and with
//     lookahead the face is kept whole where the bound composed from theirs (the enclosures
//     plus the affine offset, as lookahead) meets eps; else it is split, as the paper's rule
//     always does (Sec. 4).
//  2. Links (Fig. 5), top down from the input topology: O(nodes).
//  3. Balance: every split node must have a same-level neighbour across each side (that is
//     exactly "edge-adjacent leaves differ by at most one level"); where it has none, the
//     coarser leaf across is split, which may propagate. Structural only, no nets.
//  4. Check pass over the dirty leaves (new from balancing, or with a finer neighbour): the
//     crack-free pieces of every leaf (Fig. 6) are certified (see boundPieces); a leaf whose
//     own bound or one of whose pieces exceeds eps is split, then 3 and 4 repeat for what
//     that changed. Nets are recomputed only along the dirty paths; new leaves get their
//     bounds and newly split nodes their midpoints here.
//  5. Output: vertex ids (input vertices, then one per split-node side, owned by the first
//     of the two nodes sharing it) with the stored limit positions (each vertex computed
//     once, at its exact limit position), then one depth-first pass that writes the pieces;
//     it needs nets only for limit normals.
//
// Bounds of two forms (RefineOptions::parametricBounds): every enclosure a pass combines is
// parametric (x - T at equal parameters); an output triangle may instead carry the
// distance form, x - M o phi for a homeomorphism phi of its parameter triangle: a leaf
// output whole (boundFromChildren with slideMidpoints, gridDistanceBound; flagged
// kDistanceForm, its parametric enclosure kept in its LookaheadRecord for the crack-free
// pieces) or a piece (pieceDistanceBounds).
//
// Round-off. Nets of deeper levels are computed in floating point by convex combinations
// (Loop's masks have nonnegative weights summing to one), so after L <= 24 levels each net
// point and each computed limit position is within about (L + 1) * 71 * 2^-53 * maxAbs of
// its exact value (maxAbs = largest absolute control-point coordinate), i.e. below
// 3e-13 * maxAbs. The certified estimator is exact for the net it is given and Lipschitz
// in the net with a constant below a few hundred (sum of |d_i| coefficients times the
// tabulated deviations), so every bound here gets an additive slack of 1e-9 * maxAbs,
// which covers both the net error and the output-vertex error with a wide margin.
#include "loopbound/refine/adaptive.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <sstream>
#include <string>
#include <utility>

#include <unistd.h>

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include "loopbound/mesh/topology.h"
#include "loopbound/mesh/validate.h"
#include "loopbound/subdiv/crease_rules.h"
#include "loopbound/subdiv/uniform.h"
#include "refine/composite_bounds.h"
#include "refine/feature_patches.h"
#include "refine/forest.h"
#include "refine/refiner_common.h"

namespace loopbound::refine {

using bounds::PatchBound;
using bounds::PatchIndices;
using bounds::PatchStencils;
using bounds::ValenceTable;
using detail::Forest;
using detail::Link;
using detail::isFeatureCode;
using detail::isNodeLink;
using detail::kBoundaryLink;
using detail::kFeatureCode;
using detail::kNoLink;
using detail::linkNode;
using detail::linkSide;
using detail::SideMidpoints;
// The composite bounds (refine/composite_bounds.h).
using detail::boundFromChildren;
using detail::gridDistanceBound;
using detail::gridVertex;
using detail::intersectBounds;
using detail::kGrid;
using detail::kWholePiece;
using detail::Piece;
using detail::PieceComplex;
using detail::pieceComplexFor;
using detail::pieceDistanceBounds;
using detail::pieceParam;
using detail::piecesOneFinerSide;
using detail::piecesTwoFinerSides;

namespace {

using detail::kRoundoffSlackRelative;
/// Lookahead is tried only on patches whose direct bound is at most this many times eps:
/// at depth 1 the children's bound was never below 0.6 of the direct one (test
/// Refine.LookaheadTightensBoundsAndStaysCertified prints the ratios), so further out it
/// only costs (measured: the same triangles as with no limit on demo and koala_600 at
/// 0.1%, about 10% fewer instructions per refine). A heuristic: it decides which patches
/// get the extra test, never what is certified.
constexpr double kLookaheadReach = 2.0;
/// With lookahead depth 2, the deeper step is taken only where the depth-1 bound is still
/// within this many times eps (or at the level cap). Measured against depth 1 (demo,
/// koala_600, bumpy at 0.5% and 0.1%): 0.4-2.4% fewer triangles at +13-23% instructions
/// per refine; an unlimited depth 2 gives 0.7-3.9% at +23-76%.
constexpr double kDeeperReach = 1.15;
/// The grid distance form (gridDistanceBound) is tried on a whole patch whose one-level
/// distance form is still within this many times eps (a heuristic, like the two above).
/// Measured against no grid (instructions per refine / triangles; demo, koala_600, bumpy):
/// at 0.1% 1.2 gives 1.17-1.54x / 0.68-0.90x and 1.5 gives 1.26-1.81x / 0.61-0.81x; at 0.2%
/// 1.2 gives 1.30-1.74x / 0.84-0.94x and 1.5 gives 1.74-2.45x / 0.76-0.86x.
constexpr double kGridReach = 1.5;

using detail::canonicalChild;
using detail::canonicalCorner;
using detail::ChildPatch;

/// The crack-free triangulation of a leaf (Fig. 6) and the certified bound of each piece.
struct LeafPieces {
  int count = 0;
  std::array<Piece, 4> piece{};
  std::array<double, 4> bound{};
  std::array<bool, 4> distanceForm{};  ///< the piece's bound is of the distance form
  bool fails = false;  ///< some piece exceeds eps or the criterion
};

struct RunBuffers;

/// The buffers of finished refine() runs, for the next call (RunBuffers). Thread-safe: each
/// call takes a set of its own and gives it back at the end, so concurrent calls never
/// share one, and the pool holds at most as many sets as calls ran at once.
class RunBufferPool {
 public:
  RunBufferPool() = default;
  RunBufferPool(const RunBufferPool&) = delete;
  RunBufferPool& operator=(const RunBufferPool&) = delete;
  ~RunBufferPool();
  /// A kept set, or a new one (netStride: State::netStride). Its `repeatedUse` says whether
  /// the refiner has refined before (the caller refines again and again, like a renderer).
  std::unique_ptr<RunBuffers> take(int netStride);
  /// Keeps `buffers` (emptied, capacity kept; a large run has already freed its own, ~Run).
  void give(std::unique_ptr<RunBuffers> buffers);
  /// Frees every kept set.
  void clear();

 private:
  std::mutex mutex_;
  std::vector<std::unique_ptr<RunBuffers>> free_;
  bool used_ = false;  ///< a set was taken before (guarded by mutex_)
};

}  // namespace

/// A root patch: `valence` is the patch code (a valence for smooth patches, kFeatureCode +
/// configuration for boundary/crease patches, refine/feature_patches.h).
struct RootPatch {
  int valence = bounds::kRegularValence;
  std::uint8_t rotation = 0;
  bool fromLevel1 = false;  ///< its net is made of level-1 points (State::level1Points)
  Index netOffset = 0;      ///< of its points in State::netSource
  int numPoints = 0;
};

struct AdaptiveRefiner::State {
  BuildOptions options;
  std::vector<Vec3d> positions;  ///< the input's control points (its used vertices)
  /// Input vertex of each control point when the input has unused vertices (build leaves
  /// them out); empty when every vertex is used.
  std::vector<Index> usedVertices;
  std::size_t numInputVertices = 0;  ///< of the input, unused ones included (setPositions)
  [[nodiscard]] Index inputVertex(Index v) const {
    return v < usedVertices.size() ? usedVertices[v] : v;
  }
  /// Sharp steps first (Sec. 5.2) on the whole mesh, only for Chaikin's crease method (see
  /// build): the input is refined uniformly `sharpLevels` times until no semi-sharp
  /// feature is left; the forest's roots are the faces of that base mesh (the input itself
  /// when sharpLevels = 0). Base face b lies in input face b >> (2 sharpLevels), at the
  /// dyadic sub-triangle its base-4 digits name.
  TriangleMesh input;  ///< triangles and tags of the input (positions kept in `positions`)
  TriangleMesh base;   ///< the base mesh (semi-sharp tags only with the uniform crease method)
  int sharpLevels = 0;
  Index numInputFaces = 0;
  MeshTopology topology;  ///< of the base mesh
  Index numFaces = 0;     ///< base faces (forest roots)
  Index numVertices = 0;  ///< base vertices
  detail::FeatureConfigs features;
  int netStride = bounds::kMaxControlPoints;  ///< room per net (feature nets can be larger)

  // Faces with two or more extraordinary corners are split once (forced): their children
  // are faces 4f+k of one uniform step; `level1Faces` lists those faces, the patches of
  // their children are facePatch[f] + k.
  bool anyForced = false;
  std::vector<std::uint8_t> forced;  ///< per face
  std::vector<Index> facePatch;      ///< per face: its patch, or the first of 4 (forced)
  std::vector<RootPatch> patches;
  /// Per net point: its base vertex, or (level-1 nets) its slot in level1Points. The nets
  /// themselves are not stored: rootNet gathers one when a pass needs it (12-20 loads from
  /// arrays that stay in cache), so the refiner keeps 4 bytes per net point instead of 24
  /// (on a 100k-face mesh 16 MB instead of 95 MB, which build, setPositions and every
  /// refine() wrote or read).
  std::vector<Index> netSource;
  /// The level-1 points that forced faces' child nets use, and their rules (the points
  /// subdivideOnce(base) would give them, bit for bit): gather() recomputes only these, not
  /// a whole step of the base mesh, when the positions change.
  subdiv::StepStencils level1Stencils;
  std::vector<Vec3d> level1Points;
  std::vector<std::pair<Index, std::uint8_t>> vertexSource;  ///< patch and canonical corner
  /// The base vertices ordered by their vertexSource patch, so that gather() reads the nets
  /// in order (in vertex order the reads jump across all the nets: on a 100k-face mesh the
  /// limits took 40% of setPositions, waiting on memory).
  std::vector<Index> verticesByPatch;
  /// Output positions that depend on the control points only (gather): the limit of every
  /// base vertex (from its vertexSource patch) and, per forced face, the limits of its side
  /// midpoints (corner (k + 1) % 3 of its child patch k). Every pass takes its triangles'
  /// corners from these and from the stored side midpoints, so the bounds are of the very
  /// triangles that are output.
  std::vector<Vec3d> vertexLimit;
  std::vector<detail::SideMidpoints> forcedMidpoints;  ///< per face (forced faces only)

  double bboxDiagonal = 0.0;
  double maxAbsCoordinate = 0.0;

  // Per valence in use (the root patches' valences and 6), filled at build, read-only after:
  std::array<const ValenceTable*, bounds::kMaxValence + 1> tables{};
  std::array<const PatchStencils*, bounds::kMaxValence + 1> stencils{};
  /// Limit of the midpoint of canonical side s (v_s -> v_{s+1}) as weights over the net:
  /// midpointWeights[valence][s * numControlPoints + i]. Derived from childNet and
  /// cornerLimit (both linear) applied to unit nets, so it is exactly their composition.
  std::array<std::vector<double>, bounds::kMaxValence + 1> midpointWeights;

  /// Not part of the refiner's value: memory that refine() reuses between calls.
  mutable RunBufferPool buffers;

  Status gather();
  Status prepareValence(int valence, const std::string& file);
  /// Limit position of triangle corner p of the patch with code `valence` (smooth or
  /// feature), rotation and net. O(n).
  Vec3d cornerLimitAt(int p, int valence, int rotation, const Vec3d* net) const {
    if (isFeatureCode(valence)) return features.config(valence).cornerLimit.apply(p, net);
    return stencils[static_cast<std::size_t>(valence)]->cornerLimit(canonicalCorner(p, rotation), net);
  }
  /// The net of root patch `patch` into `out` (patch.numPoints points). O(numPoints).
  void rootNet(const RootPatch& patch, Vec3d* out) const {
    const Vec3d* source = patch.fromLevel1 ? level1Points.data() : base.positions.data();
    const Index* index = netSource.data() + patch.netOffset;
    for (int i = 0; i < patch.numPoints; ++i) out[i] = source[index[i]];
  }
};

Status AdaptiveRefiner::State::prepareValence(int valence, const std::string& file) {
  if (stencils[valence]) return Status::success();
  tables[valence] = bounds::findValenceTable(options.parametrization, valence);
  if (!tables[valence]) {
    return InputError{file, "", "no bound table for valence " + std::to_string(valence)};
  }
  const PatchStencils& st = PatchStencils::forValence(valence);
  stencils[valence] = &st;
  const int m = valence + 6;
  std::vector<double>& w = midpointWeights[valence];
  w.assign(static_cast<std::size_t>(3 * m), 0.0);
  std::vector<Vec3d> unit(static_cast<std::size_t>(m)), child(bounds::kMaxControlPoints);
  for (int s = 0; s < 3; ++s) {
    const int childValence = s == 0 ? valence : bounds::kRegularValence;
    const PatchStencils& childStencils = PatchStencils::forValence(childValence);
    for (int i0 = 0; i0 < m; i0 += 3) {
      std::fill(unit.begin(), unit.end(), Vec3d(0.0));
      for (int c = 0; c < 3 && i0 + c < m; ++c) unit[static_cast<std::size_t>(i0 + c)][c] = 1.0;
      st.childNet(s, unit.data(), child.data());
      const Vec3d limit = childStencils.cornerLimit((s + 1) % 3, child.data());
      for (int c = 0; c < 3 && i0 + c < m; ++c) w[static_cast<std::size_t>(s * m + i0 + c)] = limit[c];
    }
  }
  return Status::success();
}

namespace {
/// Options of the sharp steps and the forced step: OpenSubdiv's rules from the mesh's tags.
subdiv::StepOptions stepOptions() {
  subdiv::StepOptions options;
  options.allowBoundary = true;
  return options;
}
}  // namespace

Status AdaptiveRefiner::State::gather() {
  if (sharpLevels == 0) {
    base.positions = positions;
  } else {
    TriangleMesh current = input;
    current.positions = positions;
    for (int level = 0; level < sharpLevels; ++level) {
      Expected<subdiv::RefinementStep> step = subdiv::subdivideOnce(current, stepOptions());
      if (!step) return step.error();
      current = std::move(step->child);
    }
    base.positions = std::move(current.positions);
  }
  if (anyForced) {
    level1Points.resize(level1Stencils.size());
    level1Stencils.apply(base.positions, level1Points);
  }
  // Independent per vertex and per face: parallel for large meshes (setPositions runs this
  // every frame).
  const std::size_t grain = 1024;
  vertexLimit.resize(numVertices);
  tbb::parallel_for(tbb::blocked_range<Index>(0, numVertices, grain), [&](const tbb::blocked_range<Index>& r) {
    std::vector<Vec3d> net(static_cast<std::size_t>(netStride));  // one per range of vertices
    Index last = kInvalidIndex;
    for (Index i = r.begin(); i < r.end(); ++i) {
      const Index v = verticesByPatch[i];
      const auto [patch, corner] = vertexSource[v];
      const RootPatch& root = patches[patch];
      if (patch != last) rootNet(root, net.data());
      last = patch;
      // For smooth roots `corner` is canonical, for feature roots (rotation 0) the position.
      vertexLimit[v] = cornerLimitAt((corner + root.rotation) % 3, root.valence, root.rotation, net.data());
    }
  });
  if (anyForced) {
    forcedMidpoints.resize(numFaces);
    tbb::parallel_for(tbb::blocked_range<Index>(0, numFaces, grain), [&](const tbb::blocked_range<Index>& r) {
      std::vector<Vec3d> net(static_cast<std::size_t>(netStride));
      for (Index f = r.begin(); f < r.end(); ++f) {
        if (!forced[f]) continue;
        for (int k = 0; k < 3; ++k) {
          const RootPatch& patch = patches[facePatch[f] + static_cast<Index>(k)];
          rootNet(patch, net.data());
          forcedMidpoints[f][k] = cornerLimitAt((k + 1) % 3, patch.valence, patch.rotation, net.data());
        }
      }
    });
  }
  Vec3d lo(kInfinity), hi(-kInfinity);
  maxAbsCoordinate = 0.0;
  // The base mesh's points too: after semi-sharp (Chaikin) steps they need not lie in the
  // input's box.
  for (const Vec3d& x : base.positions) {
    maxAbsCoordinate = std::max({maxAbsCoordinate, std::fabs(x.x), std::fabs(x.y), std::fabs(x.z)});
  }
  for (const Vec3d& x : positions) {
    lo = glm::min(lo, x);
    hi = glm::max(hi, x);
    maxAbsCoordinate = std::max({maxAbsCoordinate, std::fabs(x.x), std::fabs(x.y), std::fabs(x.z)});
  }
  bboxDiagonal = glm::length(hi - lo);
  return Status::success();
}

AdaptiveRefiner::AdaptiveRefiner(std::unique_ptr<State> state) : state_(std::move(state)) {}
AdaptiveRefiner::AdaptiveRefiner(AdaptiveRefiner&&) noexcept = default;
AdaptiveRefiner& AdaptiveRefiner::operator=(AdaptiveRefiner&&) noexcept = default;
AdaptiveRefiner::~AdaptiveRefiner() = default;

std::size_t AdaptiveRefiner::numInputVertices() const { return state_->numInputVertices; }
std::size_t AdaptiveRefiner::numInputFaces() const { return state_->numInputFaces; }
double AdaptiveRefiner::boundingBoxDiagonal() const { return state_->bboxDiagonal; }

Expected<AdaptiveRefiner> AdaptiveRefiner::build(const TriangleMesh& input, const BuildOptions& options) {
  if (Status usable = detail::checkCoordinates(input.positions, input.sourceName); !usable) return usable.error();
  // Vertices that no face uses are not control points of the surface (OpenSubdiv keeps them
  // as isolated points): the refiner is built on the used ones, in input order, and
  // setPositions skips the others. Messages still name input vertex numbers.
  std::vector<Index> usedVertices;
  TriangleMesh compacted;
  const TriangleMesh& mesh = dropUnusedVertices(input, compacted, &usedVertices) ? compacted : input;
  const std::string& file = mesh.sourceName;
  auto state = std::make_unique<State>();
  state->options = options;
  state->usedVertices = std::move(usedVertices);
  state->numInputVertices = input.positions.size();
  state->positions = mesh.positions;
  state->input.triangles = mesh.triangles;
  state->input.tags = mesh.tags;
  state->input.sourceName = mesh.sourceName;
  state->input.triangleSourceLine = mesh.triangleSourceLine;
  state->input.triangleSourceFace = mesh.triangleSourceFace;
  state->numInputFaces = static_cast<Index>(mesh.triangles.size());
  Expected<MeshTopology> inputTopology = MeshTopology::build(mesh);
  if (!inputTopology) return inputTopology.error();
  {
    bool open = false;
    for (Index e = 0; e < inputTopology->numEdges() && !open; ++e) open = inputTopology->isBoundaryEdge(e);
    if (open && mesh.tags.interpolateBoundary == 0) {
      return InputError{file, "tag interpolateboundary",
                        "boundary interpolation 0 (none) is not supported: OpenSubdiv makes those faces holes"};
    }
  }

  // Sharp steps first (Sec. 5.2). With the uniform crease method the feature
  // configurations decay semi-sharp features locally (the feature walk bounds a patch
  // through its decaying children: refine/feature_patches.h). Chaikin's decay at an edge's
  // far end depends on edges outside a patch's net, so there the whole mesh is refined
  // until no semi-sharp feature is left (Chaikin never raises the local maximum:
  // ceil(max sharpness) steps). Every output then has at least 4^steps triangles per input
  // face: beyond the default triangle budget (what fits in memory) the build refuses at
  // once. (Demo with every edge at sharpness 9 had been killed for memory after 87 s,
  // making its 163M faces.)
  TriangleMesh current = mesh;
  current.normals.clear();
  current.normalIndices.clear();
  const bool chaikin = mesh.tags.creaseMethod == 1;
  if (const float sharpness = subdiv::largestFiniteSharpness(mesh.tags); chaikin && sharpness > 0.0f) {
    const int steps = static_cast<int>(std::ceil(sharpness));
    const double faces = static_cast<double>(mesh.triangles.size()) * std::ldexp(1.0, 2 * steps);
    if (faces > static_cast<double>(defaultTriangleBudget())) {
      std::ostringstream message;
      message << "semi-sharp tags with Chaikin's crease method (largest sharpness " << sharpness << ") need "
              << steps << " uniform steps of the whole mesh first, " << static_cast<std::uint64_t>(faces)
              << " faces, more than fit in memory (" << defaultTriangleBudget()
              << "); use the uniform crease method (t creasemethod 0/0/1 normal) or lower sharpness";
      return InputError{file, "tags", message.str()};
    }
  }
  while (chaikin && subdiv::largestFiniteSharpness(current.tags) > 0.0f) {
    if (state->sharpLevels >= static_cast<int>(loop::kInfiniteSharpness)) {
      return InputError{file, "tags", "semi-sharp features do not decay (internal limit)"};
    }
    Expected<subdiv::RefinementStep> step = subdiv::subdivideOnce(current, stepOptions());
    if (!step) return step.error();
    current = std::move(step->child);
    ++state->sharpLevels;
  }
  if (state->sharpLevels > 0) current.sourceName = mesh.sourceName;
  state->base = std::move(current);
  const TriangleMesh& base = state->base;
  if (state->sharpLevels == 0) {
    state->topology = std::move(*inputTopology);  // the base mesh is the input
  } else {
    Expected<MeshTopology> topology = MeshTopology::build(base);
    if (!topology) return topology.error();
    state->topology = std::move(*topology);
  }
  const MeshTopology& topo = state->topology;
  state->numFaces = topo.numFaces();
  state->numVertices = static_cast<Index>(base.positions.size());
  const Index numFaces = state->numFaces;
  const Index numVertices = state->numVertices;
  // Which name an error about base face f uses: the input face it lies in.
  auto describeFace = [&](Index f) { return mesh.describeTriangle(f >> (2 * state->sharpLevels)); };

  // ---- Features of the base mesh (refine/feature_patches.h).
  const detail::FeatureTopology features(base, topo);

  state->forced.assign(numFaces, 0);
  state->facePatch.assign(numFaces, kInvalidIndex);
  Index netSize = 0;
  auto addPatch = [&](int code, int rotation, std::span<const Index> vertices, bool fromLevel1) {
    RootPatch patch;
    patch.valence = code;
    patch.rotation = static_cast<std::uint8_t>(rotation);
    patch.netOffset = netSize;
    patch.numPoints = static_cast<int>(vertices.size());
    netSize += static_cast<Index>(vertices.size());
    state->patches.push_back(patch);
    state->netSource.insert(state->netSource.end(), vertices.begin(), vertices.end());
    state->patches.back().fromLevel1 = fromLevel1;
    return static_cast<Index>(state->patches.size() - 1);
  };
  std::vector<int> order;
  std::vector<Index> localToGlobal, netVertices;
  PatchIndices indices;  // once: it holds kMaxControlPoints indices
  for (Index f = 0; f < numFaces; ++f) {
    const Triangle& tri = topo.triangle(f);
    if (features.isFeatureFace(f)) {
      // Feature patch: every face at a corner, corners first (refine/feature_patches.h).
      const detail::LocalPatch local = features.localPatch(f, localToGlobal);
      Expected<int> code = state->features.add(local, order);
      if (!code) return InputError{file, describeFace(f), code.error().message};
      netVertices.clear();
      for (int i : order) netVertices.push_back(localToGlobal[i]);
      state->facePatch[f] = addPatch(*code, 0, netVertices, false);
      continue;
    }
    const bounds::PatchStatus status = bounds::extractPatch(topo, f, indices);
    if (status == bounds::PatchStatus::Ok) {
      state->facePatch[f] = addPatch(indices.valence, indices.rotation,
                                     std::span<const Index>(indices.vertices.data(), indices.numControlPoints()), false);
    } else if (status == bounds::PatchStatus::TwoOrMoreExtraordinaryCorners) {
      state->forced[f] = 1;
      state->anyForced = true;
    } else {
      std::string which;
      for (int c = 0; c < 3; ++c) {
        const int n = topo.valence(tri[c]);
        if (n < bounds::kMinValence || n > bounds::kMaxValence) {
          which = "vertex " + std::to_string(state->inputVertex(tri[c])) + " has valence " + std::to_string(n) +
                  ", outside the supported range [" + std::to_string(bounds::kMinValence) + ", " +
                  std::to_string(bounds::kMaxValence) + "]";
          break;
        }
      }
      return InputError{file, describeFace(f), which.empty() ? std::string(bounds::describe(status)) : which};
    }
  }
  if (state->anyForced) {
    // Children of forced faces: faces 4f+k of one uniform step (its numbering is the child
    // convention, subdiv/uniform.h); after one step each has at most one extraordinary corner.
    // Forced faces have no feature corner, so their children are smooth patches. Their nets
    // come from the base topology (bounds::extractChildPatch), their points named by the
    // base vertex or edge they belong to; each point used gets one slot of level1Points,
    // found through dense tables (a vertex's, or an edge's place in its smaller end's ring).
    // No step of the whole mesh and no topology of it: on a 100k-face mesh with 75k forced
    // faces those were 190 of the build's 365 ms.
    std::vector<subdiv::StepPoint> used;
    std::vector<Index> vertexSlot(numVertices, kInvalidIndex);
    std::vector<Index> edgeSlot(topo.numRingEntries(), kInvalidIndex);  // edge {a < b}: at (a, b)
    auto slotOf = [&](const subdiv::StepPoint& point) {
      Index* slot = nullptr;
      if (point.isVertex()) {
        slot = &vertexSlot[point.a];
      } else {
        const std::span<const Index> ring = topo.ring(point.a);
        const auto at = std::find(ring.begin(), ring.end(), point.b);
        LOOPBOUND_CHECK(at != ring.end());
        slot = &edgeSlot[topo.ringOffset(point.a) + static_cast<Index>(at - ring.begin())];
      }
      if (*slot == kInvalidIndex) {
        *slot = static_cast<Index>(used.size());
        used.push_back(point);
      }
      return *slot;
    };
    std::array<Index, bounds::kMaxControlPoints> slots;
    bounds::ChildPatchIndices child;  // once: it holds kMaxControlPoints points (1 KB)
    for (Index f = 0; f < numFaces; ++f) {
      if (!state->forced[f]) continue;
      for (int k = 0; k < 4; ++k) {
        const bounds::PatchStatus status = bounds::extractChildPatch(topo, f, k, child);
        LOOPBOUND_CHECK(status == bounds::PatchStatus::Ok);
        for (int i = 0; i < child.numControlPoints(); ++i) slots[i] = slotOf(child.vertices[i]);
        const Index p = addPatch(child.valence, child.rotation,
                                 std::span<const Index>(slots.data(), child.numControlPoints()), true);
        if (k == 0) state->facePatch[f] = p;
      }
    }
    Expected<subdiv::StepStencils> stencils = subdiv::StepStencils::build(base, stepOptions(), used);
    if (!stencils) return stencils.error();
    state->level1Stencils = std::move(*stencils);
  }
  // Room per net in the passes' scratch: the largest net that can occur below the roots.
  // A smooth patch's children have its own size (child 0) or 12 points; feature patches'
  // children are their configurations (closed at build), whose smooth sub-patches have the
  // valences smoothValences() lists. Kept tight (not kMaxControlPoints) so that the four
  // child nets of a level lie close together.
  state->netStride = std::max(bounds::kRegularControlPoints, state->features.maxPoints());
  for (const RootPatch& patch : state->patches) state->netStride = std::max(state->netStride, patch.numPoints);
  for (int n : state->features.smoothValences()) state->netStride = std::max(state->netStride, n + 6);
  if (Status st = state->prepareValence(bounds::kRegularValence, file); !st) return st.error();
  for (const RootPatch& patch : state->patches) {
    if (isFeatureCode(patch.valence)) continue;
    if (Status st = state->prepareValence(patch.valence, file); !st) return st.error();
  }
  for (int n : state->features.smoothValences()) {
    if (Status st = state->prepareValence(n, file); !st) return st.error();
  }

  // Where each base vertex's limit comes from: the first patch found with it as a corner.
  state->vertexSource.assign(numVertices, {kInvalidIndex, 0});
  for (Index f = 0; f < numFaces; ++f) {
    const Triangle& tri = topo.triangle(f);
    for (int p = 0; p < 3; ++p) {
      auto& source = state->vertexSource[tri[p]];
      if (source.first != kInvalidIndex) continue;
      // Forced: triangle child p of the face keeps corner p at position p.
      const Index patch = state->forced[f] ? state->facePatch[f] + static_cast<Index>(p) : state->facePatch[f];
      source = {patch, static_cast<std::uint8_t>(canonicalCorner(p, state->patches[patch].rotation))};
    }
  }
  state->verticesByPatch.resize(numVertices);
  for (Index v = 0; v < numVertices; ++v) state->verticesByPatch[v] = v;
  std::stable_sort(state->verticesByPatch.begin(), state->verticesByPatch.end(), [&](Index a, Index b) {
    return state->vertexSource[a].first < state->vertexSource[b].first;
  });
  if (Status s = state->gather(); !s) return s.error();
  return AdaptiveRefiner(std::move(state));
}

Status AdaptiveRefiner::setPositions(std::span<const Vec3d> positions) {
  if (Status usable = detail::checkNewPositions(positions, state_->numInputVertices); !usable) return usable;
  if (state_->usedVertices.empty()) {
    state_->positions.assign(positions.begin(), positions.end());
  } else {
    for (std::size_t i = 0; i < state_->usedVertices.size(); ++i) state_->positions[i] = positions[state_->usedVertices[i]];
  }
  return state_->gather();
}

// ---------------------------------------------------------------------------------------
// One refinement run.

namespace {

/// Roots are processed in fixed chunks of consecutive input faces, so node numbering and
/// output order do not depend on the number of threads or on scheduling.
constexpr Index kRootsPerChunk = 32;

/// Per-thread scratch of the depth-first passes: one net per level.
struct Scratch {
  explicit Scratch(int netStride = bounds::kMaxControlPoints)
      : stride(static_cast<std::size_t>(netStride)),
        netStack(std::make_unique_for_overwrite<Vec3d[]>(
            static_cast<std::size_t>(kMaxSupportedLevel + 3 + kMaxLookahead) * 4 * stride)),
        extra(stride) {}
  std::size_t stride;
  /// Four nets per level (the error pass makes all children at once), down to
  /// kMaxLookahead levels below the deepest (lookaheadBound). Never read before written,
  /// so not initialized (it is about 0.2 MB per thread and pass).
  std::unique_ptr<Vec3d[]> netStack;
  std::vector<Vec3d> extra;
  Vec3d* netAt(int level) { return netStack.get() + static_cast<std::size_t>(level) * 4 * stride; }
};

/// A node's net on the current depth-first path of the check pass, computed only when
/// asked for (Run::netOf): from its parent's (itself computed on demand) into `buffer`.
/// Most leaves the check pass visits need none: their bound, corners and midpoints are
/// stored.
struct NetCursor {
  const NetCursor* parent = nullptr;
  int k = 0;  ///< triangle child index in the parent
  int code = 0;
  int rotation = 0;
  mutable const Vec3d* net = nullptr;
  Vec3d* buffer = nullptr;
};

/// What the check pass of one chunk found.
struct CheckOutput {
  std::vector<std::pair<Index, detail::LookaheadRecord>> lookahead;  ///< new leaves kept by a lookahead
  std::vector<Index> toSplit;
  std::vector<std::pair<Index, LeafPieces>> pieces;
  std::size_t pieceSplits = 0;
  void clear() {
    lookahead.clear();
    toSplit.clear();
    pieces.clear();
    pieceSplits = 0;
  }
};

/// Everything of one refine() run that grows with the output, except the output itself:
/// the forest, the per-chunk nodes of the error pass, the check pass's findings, the
/// per-thread scratch and the output pass's vertex ids. A renderer refines the same mesh
/// every frame; allocated afresh, these were about 2 MB of new pages per refinement of
/// demo.obj at 0.1% (490 page faults, a fifth of its time in the kernel zeroing and mapping
/// them), so the refiner keeps them (RunBufferPool) and a run starts from empty vectors
/// with their capacity. About 300-550 bytes per output triangle (demo.obj: 5.4 MB at 11k
/// triangles, 29 MB at 53k, 59 MB at 210k, where the chunks are no longer kept).
struct RunBuffers {
  explicit RunBuffers(int netStride) : scratch([netStride] { return Scratch(netStride); }) {}
  Forest forest;
  std::vector<LeafPieces> pieces;
  std::vector<Index> balanceWork;
  std::vector<Index> midId;         ///< 3 per node: vertex id of each side's midpoint
  std::vector<std::uint8_t> owner;  ///< 3 per node: this node computes that midpoint
  std::vector<std::size_t> rootTriangleOffset;
  std::vector<std::uint32_t> triangleCount;  ///< per node (countTriangles)
  std::vector<detail::ChunkNodes> chunks;    ///< error pass, per chunk
  std::vector<CheckOutput> outputs;          ///< check pass, per chunk
  tbb::enumerable_thread_specific<Scratch> scratch;
  /// Not the refiner's first call (RunBufferPool::take): keep larger runs' buffers too.
  bool repeatedUse = false;

  /// Empty, capacity kept. O(chunks).
  void clear() {
    forest.clear();
    pieces.clear();
    balanceWork.clear();
    midId.clear();
    owner.clear();
    rootTriangleOffset.clear();
    triangleCount.clear();
    for (detail::ChunkNodes& c : chunks) c.clear();
    for (CheckOutput& o : outputs) o.clear();
  }
  /// Frees everything (a set too large to keep, ~Run). O(chunks).
  void release() {
    forest = Forest{};
    pieces = {};
    balanceWork = {};
    midId = {};
    owner = {};
    rootTriangleOffset = {};
    triangleCount = {};
    chunks = {};
    outputs = {};
  }
  /// Bytes held by the per-chunk nodes of the error pass.
  [[nodiscard]] std::size_t chunkBytes() const {
    std::size_t total = 0;
    for (const detail::ChunkNodes& c : chunks)
      total += held(c.parent) + held(c.firstChild) + held(c.level) + held(c.flags) + held(c.enclosure) +
               held(c.midpoint) + held(c.lookahead);
    return total;
  }
  /// Bytes held by the vectors' capacity (the scratch's few hundred kB per thread aside).
  [[nodiscard]] std::size_t bytes() const {
    std::size_t total = chunkBytes() + held(forest.parent) + held(forest.firstChild) + held(forest.level) + held(forest.flags) +
                        held(forest.link) + held(forest.enclosure) + held(forest.midpoint) +
                        held(forest.pieceSlot) + held(forest.lookaheadSlot) + held(forest.lookahead) +
                        held(pieces) + held(balanceWork) + held(midId) + held(owner) + held(rootTriangleOffset) +
                        held(triangleCount);
    for (const CheckOutput& o : outputs) total += held(o.lookahead) + held(o.toSplit) + held(o.pieces);
    return total;
  }

 private:
  template <class T, class Allocator>
  static std::size_t held(const std::vector<T, Allocator>& v) { return v.capacity() * sizeof(T); }
};

/// Larger sets are freed after the run: a one-off refinement to millions of triangles should
/// not hold its forest for the rest of the refiner's life.
constexpr std::size_t kMaxRetainedBytes = std::size_t{256} << 20;
/// The error pass's per-chunk nodes are kept only up to this on a refiner's first call
/// (Run::mergeChunks), and up to half of kMaxRetainedBytes on its later calls.
constexpr std::size_t kMaxRetainedChunkBytes = std::size_t{16} << 20;

RunBufferPool::~RunBufferPool() = default;

std::unique_ptr<RunBuffers> RunBufferPool::take(int netStride) {
  std::unique_ptr<RunBuffers> buffers;
  bool repeated = false;
  {
    const std::lock_guard lock(mutex_);
    repeated = used_;
    used_ = true;
    if (!free_.empty()) {
      buffers = std::move(free_.back());
      free_.pop_back();
    }
  }
  if (!buffers) buffers = std::make_unique<RunBuffers>(netStride);
  buffers->repeatedUse = repeated;
  return buffers;
}

void RunBufferPool::give(std::unique_ptr<RunBuffers> buffers) {
  buffers->clear();
  const std::lock_guard lock(mutex_);
  free_.push_back(std::move(buffers));
}

void RunBufferPool::clear() {
  std::vector<std::unique_ptr<RunBuffers>> kept;
  {
    const std::lock_guard lock(mutex_);
    kept.swap(free_);
  }  // freed outside the lock
}

using detail::safeNormalize;

using detail::childDomain;


/// Vertex ids of triangle child k from the parent's corners and side midpoints.
std::array<Index, 3> childIds(int k, const std::array<Index, 3>& ids, const Index* mid) {
  switch (k) {
    case 0: return {ids[0], mid[0], mid[2]};
    case 1: return {mid[0], ids[1], mid[1]};
    case 2: return {mid[2], mid[1], ids[2]};
    default: return {mid[1], mid[2], mid[0]};
  }
}

/// Corners of triangle child k from the parent's corners and side midpoints (as childIds).
std::array<Vec3d, 3> childCorners(int k, const std::array<Vec3d, 3>& tri, const SideMidpoints& mid) {
  switch (k) {
    case 0: return {tri[0], mid[0], mid[2]};
    case 1: return {mid[0], tri[1], mid[1]};
    case 2: return {mid[2], mid[1], tri[2]};
    default: return {mid[1], mid[2], mid[0]};
  }
}

/// One refine() run for one level cap: the forest and the passes over it. The const
/// methods are safe to run concurrently on different roots (each writes only its own
/// subtree's per-node entries, reads the structure of others, which no pass changes).
class Run {
 public:
  /// `buffers` (emptied here) hold everything the run grows; the output mesh is the
  /// caller's.
  Run(const AdaptiveRefiner::State& state, const RefineOptions& options, int levelCap, std::size_t budget,
      RunBuffers& buffers)
      : state_(state), options_(options), levelCap_(levelCap), deepestLevel_(std::max(levelCap, state.anyForced ? 1 : 0)),
        budget_(budget),
        slack_(kRoundoffSlackRelative * state.maxAbsCoordinate),
        lookahead_(std::clamp(options.lookahead, 0, kMaxLookahead)),
        numChunks_((state.numFaces + kRootsPerChunk - 1) / kRootsPerChunk), threads_(options.threads), buffers_(buffers) {
    buffers.clear();
    // Held by value while the run lasts (a member access, not one through a reference, in
    // the passes' inner loops), given back to `buffers` by the destructor.
    forest_ = std::move(buffers.forest);
    pieces_ = std::move(buffers.pieces);
    balanceWork_ = std::move(buffers.balanceWork);
    midId_ = std::move(buffers.midId);
    owner_ = std::move(buffers.owner);
    rootTriangleOffset_ = std::move(buffers.rootTriangleOffset);
    smooth_.tables = state.tables;
    smooth_.stencils = state.stencils;
    smooth_.estimator = options.estimator;
  }

  Run(const Run&) = delete;
  Run& operator=(const Run&) = delete;
  ~Run() {
    buffers_.forest = std::move(forest_);
    buffers_.pieces = std::move(pieces_);
    buffers_.balanceWork = std::move(balanceWork_);
    buffers_.midId = std::move(midId_);
    buffers_.owner = std::move(owner_);
    buffers_.rootTriangleOffset = std::move(rootTriangleOffset_);
    // The one place where a large run's memory goes: before the next attempt (one over the
    // triangle cap is large by definition) or the next call.
    if (!keepBuffers_ || buffers_.bytes() > kMaxRetainedBytes) buffers_.release();
  }

  /// Steps 1-4. Returns false if the triangle cap was exceeded.
  bool buildForest();
  /// Step 5.
  void output(RefineResult& result, std::vector<NodeInfo>* forestOut);

  std::size_t balanceSplits = 0;
  std::size_t pieceSplits = 0;

 private:
  const ValenceTable& table(int valence) const { return *state_.tables[static_cast<std::size_t>(valence)]; }
  const PatchStencils& stencils(int valence) const { return *state_.stencils[static_cast<std::size_t>(valence)]; }

  const detail::FeatureConfig& feature(int code) const { return state_.features.config(code); }

  /// Certified bound of a whole patch, with the round-off slack. `tight`: the bound is kept
  /// although it may exceed eps (a leaf at the level cap), see detail::featureBound.
  PatchBound patchBound(int valence, const Vec3d* net, bool tight = false) const {
    PatchBound b;
    if (isFeatureCode(valence)) {
      detail::AffineTarget target{{Vec2d(0.0, 0.0), Vec2d(1.0, 0.0), Vec2d(0.0, 1.0)}, corners(valence, 0, net)};
      b = detail::featureBound(state_.features, smooth_, valence, net, target, options_.eps, tight);
    } else {
      b = bounds::boundPatch(table(valence), net, options_.estimator);
    }
    b.norm = addUp(b.norm, slack_);
    return b;
  }
  /// The four child nets of a smooth patch into `children` (canonical order, `stride`
  /// apart; bounds/patch.h childNets, from their shared rows) and their certified bounds
  /// with the slack into `childBound` (triangle order). O(n).
  void smoothChildBounds(int valence, int rotation, const Vec3d* net, Vec3d* children, std::size_t stride,
                         std::array<PatchBound, 4>& childBound) const {
    detail::smoothChildBounds(smooth_, slack_, valence, rotation, net, children, stride, childBound);
  }
  /// Lookahead (RefineOptions::lookahead) for a smooth patch whose `direct` bound fails
  /// (`tri` its corners as output; its side midpoints go to `mid`):
  /// boundFromChildren over the whole patch, intersected with `direct` (both enclose the
  /// same x - T, so the result is certified and never looser). With depth > 1 each
  /// child's bound is first tightened the same way from its own children, unless it is
  /// already below eps / 4 (then it hardly limits the parent's). The four child nets go
  /// to `children` (canonical order, `stride` apart; deeper levels use the nets after
  /// them) and their bounds to `childBound` (triangle order), for the split that may
  /// follow. Cost per level: one childNets, four patch bounds, three midpoint limits.
  PatchBound lookaheadBound(int valence, int rotation, const Vec3d* net, const PatchBound& direct,
                            const std::array<Vec3d, 3>& tri, SideMidpoints& mid, Vec3d* children,
                            std::size_t stride, std::array<PatchBound, 4>& childBound, int depth) const {
    smoothChildBounds(valence, rotation, net, children, stride, childBound);
    mid = midpointsFromChildren(valence, rotation, children, stride);
    for (int k = 0; k < 4 && depth > 1; ++k) {
      const int c = canonicalChild(k, rotation);
      const int code = c == 0 ? valence : bounds::kRegularValence;
      const Vec3d* childNetOf = children + static_cast<std::size_t>(c) * stride;
      if (!(childBound[k].norm <= 0.25 * options_.eps)) {
        std::array<PatchBound, 4> grandchildBound;
        SideMidpoints childMid;
        childBound[k] = lookaheadBound(code, rotation, childNetOf, childBound[k], childCorners(k, tri, mid),
                                       childMid, children + 4 * stride, stride, grandchildBound, depth - 1);
      }
    }
    const std::array<Vec3d, 6> position{tri[0], tri[1], tri[2], mid[0], mid[1], mid[2]};
    return intersectBounds(direct, boundFromChildren(childBound, position, kWholePiece, slack_), slack_);
  }
  /// The lookahead of errorNode and checkNode for a failing smooth patch: depth 1, then,
  /// with RefineOptions::lookahead 2, depth 2 where the patch still fails within
  /// kDeeperReach (or at the level cap). Outputs as lookaheadBound.
  PatchBound tightenByLookahead(int valence, int rotation, const Vec3d* net, const PatchBound& direct,
                                const std::array<Vec3d, 3>& tri, SideMidpoints& mid, int level,
                                Vec3d* children, std::size_t stride, std::array<PatchBound, 4>& childBound) const {
    PatchBound b = lookaheadBound(valence, rotation, net, direct, tri, mid, children, stride, childBound, 1);
    if (lookahead_ > 1 && exceeds(b, tri) && (b.norm <= kDeeperReach * options_.eps || level >= levelCap_))
      b = lookaheadBound(valence, rotation, net, b, tri, mid, children, stride, childBound, lookahead_);
    return b;
  }
  /// The bound of a leaf kept whole, from the lookahead that bounded it (`parametric` its
  /// result, `childBound` and `mid` its children's bounds and the side midpoints,
  /// `children` their nets): with RefineOptions::parametricBounds that result, else the
  /// smallest of it, the distance form of boundFromChildren and, where that still fails
  /// within kGridReach, the grid's (gridBound); `distanceForm` says
  /// whether a distance form won. The distance form bounds only the whole triangle: pieces
  /// take the parametric one (LookaheadRecord). O(1), the grid O(n).
  PatchBound wholeTriangleBound(const PatchBound& parametric, const std::array<Vec3d, 3>& tri,
                                const SideMidpoints& mid, const std::array<PatchBound, 4>& childBound,
                                int valence, int rotation, Vec3d* children, std::size_t stride,
                                bool& distanceForm) const {
    distanceForm = false;
    if (options_.parametricBounds) return parametric;
    const std::array<Vec3d, 6> position{tri[0], tri[1], tri[2], mid[0], mid[1], mid[2]};
    const PatchBound slid = boundFromChildren(childBound, position, kWholePiece, slack_, /*slideMidpoints=*/true);
    return smallestWholeBound(
        parametric, slid, tri, [&] { return gridBound(valence, rotation, tri, mid, children, stride); }, distanceForm);
  }
  /// The smaller of `parametric` and `slid` (its distance form) and, where that still fails
  /// within kGridReach, the grid's bound from `grid()`; `distanceForm` says whether a
  /// distance form won. (wholeTriangleBound, forcedRootBound.)
  template <class Grid>
  PatchBound smallestWholeBound(const PatchBound& parametric, const PatchBound& slid, const std::array<Vec3d, 3>& tri,
                                const Grid& grid, bool& distanceForm) const {
    PatchBound best = parametric;
    distanceForm = false;
    if (slid.norm < best.norm) {
      best = slid;
      distanceForm = true;
    }
    if (exceeds(best, tri) && best.norm <= kGridReach * options_.eps) {
      const PatchBound gridForm = grid();
      if (gridForm.norm < best.norm) {
        best = gridForm;
        distanceForm = true;
      }
    }
    return best;
  }
  /// The bound of a forced root kept whole (corners `tri`, side midpoints `mid`), from its
  /// four child patches (`child`, `childNetOf`, triangle order) and their certified bounds
  /// `childBound`: the children's enclosures plus the affine offset between their
  /// triangles and the face's (boundFromChildren; the argument of lookaheadBound, which
  /// needs no patch of the face itself). Unless RefineOptions::parametricBounds, its
  /// distance form (midpoints slid) first: where that meets eps it is the bound (the
  /// parametric one was smaller on under 1.5% of forced faces, and decided at most two of
  /// the scans' 49k-75k; not computing it saves a sixth of a scan's refinement). Else as
  /// wholeTriangleBound: the smaller of both and, within kGridReach, the grid's (the
  /// children's children go to `grandchildren`, four nets `stride` apart). `distanceForm`
  /// says whether a distance form won. O(1), the grid O(n).
  PatchBound forcedRootBound(const std::array<Vec3d, 3>& tri, const SideMidpoints& mid,
                             const std::array<ChildPatch, 4>& child, const std::array<const Vec3d*, 4>& childNetOf,
                             const std::array<PatchBound, 4>& childBound, Vec3d* grandchildren, std::size_t stride,
                             bool& distanceForm) const {
    const std::array<Vec3d, 6> position{tri[0], tri[1], tri[2], mid[0], mid[1], mid[2]};
    distanceForm = false;
    if (options_.parametricBounds) return boundFromChildren(childBound, position, kWholePiece, slack_);
    const PatchBound slid = boundFromChildren(childBound, position, kWholePiece, slack_, /*slideMidpoints=*/true);
    if (!exceeds(slid, tri)) {
      distanceForm = true;
      return slid;
    }
    const PatchBound parametric = boundFromChildren(childBound, position, kWholePiece, slack_);
    auto grid = [&] {
      std::array<std::array<PatchBound, 4>, 4> grandBound;
      std::array<Vec3d, 15> gridPosition;
      gridDataOf(tri, mid, child, childNetOf, grandchildren, stride, grandBound, gridPosition);
      return gridDistanceBound(grandBound, gridPosition, slack_);
    };
    return smallestWholeBound(parametric, slid, tri, grid, distanceForm);
  }
  /// gridDistanceBound for a smooth patch whose four child nets are at `children`
  /// (canonical order, `stride` apart; the grandchildren's go after them). Cost: four
  /// childNets, sixteen patch bounds and twelve midpoint limits.
  PatchBound gridBound(int valence, int rotation, const std::array<Vec3d, 3>& tri, const SideMidpoints& mid,
                       Vec3d* children, std::size_t stride) const {
    std::array<std::array<PatchBound, 4>, 4> grandBound;
    std::array<Vec3d, 15> position;
    gridData(valence, rotation, tri, mid, children, stride, grandBound, position);
    return gridDistanceBound(grandBound, position, slack_);
  }
  /// The grandchildren's certified parametric enclosures (grid cell 4 k + j, with the
  /// slack) and the limit points of the fifteen grid vertices (kGrid), from the four child
  /// nets at `children` (their children go after them). Cost: four childNets, sixteen patch
  /// bounds, twelve midpoint limits (the three interior grid points come out twice, from a
  /// corner child and from the middle one; the middle child's are kept).
  void gridData(int valence, int rotation, const std::array<Vec3d, 3>& tri, const SideMidpoints& mid,
                Vec3d* children, std::size_t stride, std::array<std::array<PatchBound, 4>, 4>& grandBound,
                std::array<Vec3d, 15>& position) const {
    detail::gridData(smooth_, slack_, valence, rotation, tri, mid, children, stride, grandBound, position);
  }
  /// gridData from the four children themselves (triangle order: smooth patches, their
  /// codes, rotations and nets), for a forced root, whose children are root patches; their
  /// children go to `grandchildren` (four nets, `stride` apart).
  void gridDataOf(const std::array<Vec3d, 3>& tri, const SideMidpoints& mid, const std::array<ChildPatch, 4>& child,
                  const std::array<const Vec3d*, 4>& childNetOf, Vec3d* grandchildren, std::size_t stride,
                  std::array<std::array<PatchBound, 4>, 4>& grandBound, std::array<Vec3d, 15>& position) const {
    detail::gridDataOf(smooth_, slack_, tri, mid, child, childNetOf, grandchildren, stride, grandBound, position);
  }
  /// Node is a forced root (a base face with two or more extraordinary corners: no net of
  /// its own; its children are root patches). O(1).
  bool isForcedRoot(Index node) const { return node < state_.numFaces && state_.forced[node] != 0; }
  /// The four child patches of forced root f (triangle order; they are root patches) and
  /// their nets, gathered into `nets` (`stride` apart). O(n).
  void forcedChildren(Index f, Vec3d* nets, std::size_t stride, std::array<ChildPatch, 4>& child,
                      std::array<const Vec3d*, 4>& childNetOf) const {
    for (Index k = 0; k < 4; ++k) {
      const RootPatch& patch = state_.patches[state_.facePatch[f] + k];
      state_.rootNet(patch, nets + k * stride);
      child[k] = {patch.valence, patch.rotation};
      childNetOf[k] = nets + k * stride;
    }
  }
  /// Whether lookahead is tried on a failing patch with bound b: a smooth patch, within
  /// kLookaheadReach. At the level cap the patch stays a leaf anyway, so its reported bound is
  /// always made as tight as it can be.
  bool tryLookahead(const PatchBound& b, int valence, int level) const {
    return lookahead_ > 0 && !isFeatureCode(valence) &&
           (b.norm <= kLookaheadReach * options_.eps || level >= levelCap_);
  }
  bool exceeds(const PatchBound& b, const std::array<Vec3d, 3>& tri) const {
    if (!(b.norm <= options_.eps)) return true;
    return options_.criterion && options_.criterion(b, tri);
  }
  /// Limit positions of the three corners, triangle order. O(n).
  std::array<Vec3d, 3> corners(int valence, int rotation, const Vec3d* net) const {
    return {state_.cornerLimitAt(0, valence, rotation, net), state_.cornerLimitAt(1, valence, rotation, net),
            state_.cornerLimitAt(2, valence, rotation, net)};
  }
  /// Code and rotation of triangle child k (what childNet returns), without the net. O(1).
  ChildPatch childPatch(int k, int valence, int rotation) const {
    if (isFeatureCode(valence)) {
      const detail::FeatureChild& child = feature(valence).child[k];
      return {child.code, child.rotation};
    }
    const int c = canonicalChild(k, rotation);
    return {c == 0 ? valence : bounds::kRegularValence, rotation};
  }
  /// The cursor of triangle child k of the node at `parent` (at level `level`).
  NetCursor childCursor(const NetCursor& parent, int k, int level, Scratch& scratch) const {
    const ChildPatch c = childPatch(k, parent.code, parent.rotation);
    return {&parent, k, c.code, c.rotation, nullptr, scratch.netAt(level)};
  }
  /// The cursor's net, computed (with its missing ancestors') on first use. O(n) per level.
  const Vec3d* netOf(const NetCursor& c) const {
    if (c.net == nullptr) {
      LOOPBOUND_CHECK(c.parent != nullptr);  // a forced root kept whole has no net (forDirtyRoots)
      childNet(c.k, c.parent->code, c.parent->rotation, netOf(*c.parent), c.buffer);
      c.net = c.buffer;
    }
    return c.net;
  }
  /// Net of triangle child k into `out`; returns the child's code and rotation.
  ChildPatch childNet(int k, int valence, int rotation, const Vec3d* net, Vec3d* out) const {
    if (isFeatureCode(valence)) {
      const detail::FeatureChild& child = feature(valence).child[k];
      child.net.applyAll(net, out);
      return {child.code, child.rotation};
    }
    const int c = canonicalChild(k, rotation);
    stencils(valence).childNet(c, net, out);
    return {c == 0 ? valence : bounds::kRegularValence, rotation};
  }
  /// Unnormalized limit normal at triangle corner p.
  Vec3d cornerNormal(int p, int valence, int rotation, const Vec3d* net) const {
    if (isFeatureCode(valence)) {
      const detail::FeatureConfig& cfg = feature(valence);
      return glm::cross(cfg.cornerTangent.apply(2 * p, net), cfg.cornerTangent.apply(2 * p + 1, net));
    }
    return stencils(valence).cornerNormal(canonicalCorner(p, rotation), net);
  }
  /// Limit of the midpoint of triangle side k from the patch's net. O(n).
  Vec3d midpointLimit(int k, int valence, int rotation, const Vec3d* net) const {
    if (isFeatureCode(valence)) return feature(valence).midpointLimit.apply(k, net);
    const int m = valence + 6;
    const double* w = state_.midpointWeights[static_cast<std::size_t>(valence)].data() +
                      static_cast<std::size_t>(((k - rotation + 3) % 3) * m);
    Vec3d x(0.0);
    for (int i = 0; i < m; ++i) x += w[i] * net[i];
    return x;
  }
  /// The limit of the midpoint of side k is the limit of corner (k + 1) % 3 of triangle
  /// child k: from the four child nets of a smooth patch (canonical order, `stride` apart)
  /// that is three corner masks of at most n + 1 points, against 3 (n + 6) weights from the
  /// patch's own net (midpoints). Also an exact limit point (the children's nets are one more
  /// level of convex combinations: the same round-off argument, file comment). O(n).
  SideMidpoints midpointsFromChildren(int valence, int rotation, const Vec3d* children, std::size_t stride) const {
    return detail::midpointsFromChildren(smooth_, valence, rotation, children, stride);
  }
  /// The three side midpoints' limits, triangle order, from the patch's net. O(n).
  SideMidpoints midpoints(int valence, int rotation, const Vec3d* net) const {
    return {midpointLimit(0, valence, rotation, net), midpointLimit(1, valence, rotation, net),
            midpointLimit(2, valence, rotation, net)};
  }
  /// The crack-free pieces of leaf `node` (Fig. 6) and their certified bounds. `enclosure`:
  /// the leaf's (Forest::enclosure; the parametric one is taken from its record); `tri`: its
  /// corners as output; `finer`: the sides with a finer neighbour (whose
  /// stored midpoints are the output vertices there). `tight`: see patchBound (pieces of a
  /// leaf at the level cap are kept whatever their bound). The leaf's net (from `cursor`)
  /// is computed only for feature patches and for a piece fallback without a lookahead
  /// record.
  LeafPieces boundPieces(Index node, const NetCursor& cursor, const PatchBound& enclosure,
                         const std::array<Vec3d, 3>& tri, int finer, bool tight) const;

  template <class Body>
  void forChunks(const Body& body) {
    threads_.forRange(Index{0}, numChunks_, Index{1}, [&](const tbb::blocked_range<Index>& r) {
      for (Index c = r.begin(); c != r.end(); ++c) body(c);
    });
  }
  Index chunkBegin(Index c) const { return c * kRootsPerChunk; }
  Index chunkEnd(Index c) const { return std::min(state_.numFaces, (c + 1) * kRootsPerChunk); }

  /// `tri`: the patch's corners as output. `known`: the patch's bound when the caller has it
  /// (from the parent's lookahead).
  void errorNode(detail::ChunkNodes& nodes, Index local, int valence, int rotation, const Vec3d* net,
                 const std::array<Vec3d, 3>& tri, Scratch& scratch, std::size_t& leaves,
                 const PatchBound* known = nullptr) const;
  void errorChunk(Index chunk, detail::ChunkNodes& nodes, Scratch& scratch) ;
  void mergeChunks(std::vector<detail::ChunkNodes>& chunks);
  void linkPass();
  void split(Index node);
  void balance();
  /// Check pass, first phase, over the dirty subtrees: bounds of new leaves and midpoints of
  /// newly split nodes (from nets), so that the second phase finds every one stored.
  void prepareNode(Index node, const NetCursor& cursor, const std::array<Vec3d, 3>& tri, Scratch& scratch,
                   CheckOutput& out);
  /// Second phase: the dirty leaves' pieces; what fails goes to `out`.
  void checkNode(Index node, const NetCursor& cursor, const std::array<Vec3d, 3>& tri, Scratch& scratch,
                 CheckOutput& out);
  /// Runs `visit(node, cursor, tri)` on the chunk's dirty roots (for forced roots, on their
  /// dirty children).
  template <class Visit>
  void forDirtyRoots(Index chunk, Scratch& scratch, const Visit& visit);
  /// Triangles per root, from one backward sweep over the nodes. O(nodes).
  void countTriangles();
  struct Emit {
    RefineResult& result;
    std::size_t cursor;
    Index face;
    std::size_t whole = 0;
    std::size_t distanceForm = 0;  ///< triangles whose bound is of the distance form
    std::size_t distanceFormPieces = 0;  ///< those of them that are pieces
    bool unmet = false;
    /// Per triangle its corners' own normals where a corner has several (split normals:
    /// FeatureConfig::severalNormals), NaN elsewhere; null when none are made.
    std::array<Vec3d, 3>* cornerNormals = nullptr;
  };
  /// Where a leaf's split normals come from: its own net (patch code[0]), or for a forced
  /// root kept whole (`forced`) the nets of its triangle children 0-2 (its corner k is corner
  /// k of child k, the midpoint of its side k corner (k + 1) % 3 of child k); `buffer` has
  /// room for one net.
  struct LeafNormalSource {
    std::array<const Vec3d*, 3> net{};
    std::array<int, 3> code{};
    bool forced = false;
    Vec3d* buffer = nullptr;
  };
  /// Writes leaf `node`'s triangle or pieces; with emit.cornerNormals and `normals`, the
  /// split normals of its corners and side midpoints that have several.
  void emitLeaf(Index node, const std::array<Index, 3>& ids, const std::array<Vec2d, 3>& uv, Emit& emit,
                const LeafNormalSource* normals = nullptr) const;
  /// The split normals of one leaf's triangle t (emitLeaf): `local` its corners' places in
  /// the leaf (0-2 corners, 3 + k the midpoint of side k).
  void leafCornerNormals(std::size_t t, const std::array<int, 3>& local, const LeafNormalSource& source, Emit& emit) const;
  /// Writes the triangles of split node `node`'s subtree. `net`: the node's net, only when
  /// normals are computed (positions are all known: State::vertexLimit, Forest::midpoint).
  void outputNode(Index node, int valence, int rotation, const Vec3d* net, const std::array<Index, 3>& ids,
                  const std::array<Vec2d, 3>& uv, Scratch& scratch, Emit& emit);

  const AdaptiveRefiner::State& state_;
  const RefineOptions& options_;
  const int levelCap_;
  /// No node is deeper: the level cap, or 1 when forced roots (split before bounding) go
  /// past a cap of 0.
  const int deepestLevel_;
  const std::size_t budget_;  ///< most leaves allowed (the triangle cap)
  const double slack_;
  const int lookahead_;  ///< RefineOptions::lookahead, clamped
  const Index numChunks_;
  detail::SmoothPatchAccess smooth_;
  detail::CallThreads threads_;
  std::atomic<std::size_t> leafTotal_{0};  ///< leaves of the error pass flushed so far (errorChunk)
  mutable std::atomic<bool> overBudget_{false};  ///< set by errorNode (const) at the split that passes the budget
  RunBuffers& buffers_;
  /// The run is small enough to keep its intermediate buffers for the next call; a large one
  /// frees each as soon as it is done with it (set in mergeChunks).
  bool keepBuffers_ = true;
  // The parts of buffers_ every pass uses (RunBuffers documents them), taken for the run.
  Forest forest_;
  std::vector<LeafPieces> pieces_;
  std::vector<Index> balanceWork_;
  std::vector<Index> midId_;
  std::vector<std::uint8_t> owner_;
  std::vector<std::size_t> rootTriangleOffset_;
  std::vector<Vec3d> outPositions_, outNormals_;  ///< the result's, during output()
};

void Run::leafCornerNormals(std::size_t t, const std::array<int, 3>& local, const LeafNormalSource& source,
                            Emit& emit) const {
  std::array<Vec3d, 3>& out = emit.cornerNormals[t];
  auto sectorNormal = [&](int code, int corner, const Vec3d* net) {
    const detail::FeatureConfig& cfg = feature(code);
    return safeNormalize(glm::cross(cfg.sectorTangent.apply(2 * corner, net), cfg.sectorTangent.apply(2 * corner + 1, net)));
  };
  auto several = [&](int code, int corner) {
    return isFeatureCode(code) && feature(code).severalNormals[static_cast<std::size_t>(corner)];
  };
  for (std::size_t j = 0; j < 3; ++j) {
    const int q = local[j];
    // Corner q of the leaf, or the midpoint of side k = q - 3: corner (k + 1) % 3 of
    // triangle child k. A forced root's corner q is corner q of its child q.
    const int k = q < 3 ? q : q - 3, corner = q < 3 ? q : (k + 1) % 3;
    if (source.forced) {
      const auto kk = static_cast<std::size_t>(k);
      if (several(source.code[kk], corner)) out[j] = sectorNormal(source.code[kk], corner, source.net[kk]);
      continue;
    }
    const int code = source.code[0];
    if (!isFeatureCode(code)) return;
    if (q < 3) {
      if (several(code, q)) out[j] = sectorNormal(code, q, source.net[0]);
      continue;
    }
    const detail::FeatureChild& child = feature(code).child[static_cast<std::size_t>(k)];
    if (!several(child.code, corner)) continue;
    child.net.applyAll(source.net[0], source.buffer);
    out[j] = sectorNormal(child.code, corner, source.buffer);
  }
}

void Run::errorNode(detail::ChunkNodes& nodes, Index local, int valence, int rotation, const Vec3d* net,
                    const std::array<Vec3d, 3>& tri, Scratch& scratch, std::size_t& leaves,
                    const PatchBound* known) const {
  const int level = nodes.level[local];
  PatchBound b = known != nullptr ? *known : patchBound(valence, net);
  bool bad = exceeds(b, tri);
  // A smooth patch that fails is first bounded from its children (lookaheadBound); when it
  // still fails, the children's nets and bounds and its midpoints are the ones the split needs.
  Vec3d* children = scratch.netAt(level + 1);
  std::array<PatchBound, 4> childBound{};
  SideMidpoints mid;
  PatchBound parametric;
  bool distanceForm = false;
  const bool lookahead = bad && tryLookahead(b, valence, level) && !overBudget_.load(std::memory_order_relaxed);
  if (lookahead) {
    parametric = tightenByLookahead(valence, rotation, net, b, tri, mid, level, children, scratch.stride, childBound);
    b = wholeTriangleBound(parametric, tri, mid, childBound, valence, rotation, children, scratch.stride, distanceForm);
    bad = exceeds(b, tri);
  }
  if (!bad || level >= levelCap_ || overBudget_.load(std::memory_order_relaxed)) {
    if (bad && isFeatureCode(valence)) b = patchBound(valence, net, /*tight=*/true);
    nodes.enclosure[local] = b;
    nodes.flags[local] |= detail::kEnclosureKnown;
    if (distanceForm) nodes.flags[local] |= detail::kDistanceForm;
    if (bad) nodes.flags[local] |= detail::kLeafUnmet;
    // The record serves the leaf's crack-free pieces (boundPieces). A leaf at the deepest
    // level never has any, since no neighbour is finer. Not keeping it there saves 360 bytes
    // per leaf where it matters most: when eps is out of reach, every leaf of a capped
    // attempt is at the cap.
    if (lookahead && level < deepestLevel_)
      nodes.lookahead.push_back({local, detail::LookaheadRecord{childBound, mid, parametric}});
    return;
  }
  // One leaf becomes four. `leaves` is the chunk's running count since its last flush into
  // leafTotal_ (each root enters as its leaves, errorChunk), so the budget is checked at
  // every split: a single root cannot grow past it (a root at level cap 24 could make 4^24).
  leaves += 3;
  if (leafTotal_.load(std::memory_order_relaxed) + leaves > budget_) overBudget_.store(true, std::memory_order_relaxed);
  // All four child nets at once (shared rows, bounds/patch.h childNets), then depth first.
  std::array<ChildPatch, 4> child{};
  std::array<const Vec3d*, 4> childNetOf{};
  if (isFeatureCode(valence)) {
    for (int k = 0; k < 4; ++k) {
      child[k] = childNet(k, valence, rotation, net, children + k * scratch.stride);
      childNetOf[k] = children + k * scratch.stride;
    }
    for (int k = 0; k < 3; ++k)  // corner (k + 1) % 3 of child k, as in midpointsFromChildren
      mid[k] = state_.cornerLimitAt((k + 1) % 3, child[k].code, child[k].rotation, childNetOf[k]);
  } else {
    if (!lookahead) {
      stencils(valence).childNets(net, children, scratch.stride);
      mid = midpointsFromChildren(valence, rotation, children, scratch.stride);
    }
    for (int k = 0; k < 4; ++k) {
      const int c = canonicalChild(k, rotation);
      child[k] = {c == 0 ? valence : bounds::kRegularValence, rotation};
      childNetOf[k] = children + static_cast<std::size_t>(c) * scratch.stride;
    }
  }
  const Index first = nodes.addChildren(local, mid);
  for (int k = 0; k < 4; ++k) {
    errorNode(nodes, first + static_cast<Index>(k), child[k].code, child[k].rotation, childNetOf[k],
              childCorners(k, tri, mid), scratch, leaves, lookahead ? &childBound[k] : nullptr);
  }
}

void Run::errorChunk(Index chunk, detail::ChunkNodes& nodes, Scratch& scratch) {
  const Index begin = chunkBegin(chunk), end = chunkEnd(chunk);
  for (Index f = begin; f < end; ++f) nodes.addNode(kInvalidIndex, 0);
  std::size_t leaves = 0;
  for (Index f = begin; f < end; ++f) {
    const Index root = f - begin;
    const Triangle& face = state_.topology.triangle(f);
    const std::array<Vec3d, 3> tri{state_.vertexLimit[face[0]], state_.vertexLimit[face[1]],
                                   state_.vertexLimit[face[2]]};
    if (state_.forced[f]) {
      // The four child patches' nets and bounds (their own tables), then the face whole when
      // their composed bound passes (forcedRootBound), else split with those bounds.
      const SideMidpoints& mid = state_.forcedMidpoints[f];
      Vec3d* childNets = scratch.netAt(1);
      std::array<ChildPatch, 4> child;
      std::array<const Vec3d*, 4> childNetOf;
      forcedChildren(f, childNets, scratch.stride, child, childNetOf);
      // Initialized from the bounds (a default-constructed array was zeroed first: rep stos
      // of 224 bytes per forced face, 3% of a scan's refinement).
      std::array<PatchBound, 4> childBound{
          patchBound(child[0].code, childNetOf[0]), patchBound(child[1].code, childNetOf[1]),
          patchBound(child[2].code, childNetOf[2]), patchBound(child[3].code, childNetOf[3])};
      bool whole = false;
      if (lookahead_ > 0 && !overBudget_.load(std::memory_order_relaxed)) {
        bool distanceForm = false;
        const PatchBound b = forcedRootBound(tri, mid, child, childNetOf, childBound, scratch.netAt(2), scratch.stride,
                                             distanceForm);
        whole = !exceeds(b, tri);
        if (whole) {
          nodes.enclosure[root] = b;
          nodes.flags[root] |= detail::kEnclosureKnown;
          if (distanceForm) nodes.flags[root] |= detail::kDistanceForm;
        }
      }
      if (whole) {
        leaves += 1;
      } else {
        leaves += 4;  // the root's leaves before the error pass splits them
        const Index first = nodes.addChildren(root, mid);
        for (int k = 0; k < 4; ++k) {
          errorNode(nodes, first + static_cast<Index>(k), child[k].code, child[k].rotation, childNetOf[k],
                    childCorners(k, tri, mid), scratch, leaves, &childBound[k]);
        }
      }
    } else {
      leaves += 1;  // the root's leaf before the error pass splits it
      const RootPatch& patch = state_.patches[state_.facePatch[f]];
      Vec3d* net = scratch.netAt(0);
      state_.rootNet(patch, net);
      errorNode(nodes, root, patch.valence, patch.rotation, net, tri, scratch, leaves);
    }
    if (leafTotal_.fetch_add(leaves, std::memory_order_relaxed) + leaves > budget_)
      overBudget_.store(true, std::memory_order_relaxed);
    leaves = 0;
  }
}

void Run::mergeChunks(std::vector<detail::ChunkNodes>& chunks) {
  const Index numRoots = state_.numFaces;
  std::vector<Index> base(numChunks_ + 1);
  base[0] = numRoots;
  for (Index c = 0; c < numChunks_; ++c) {
    const std::uint64_t next = std::uint64_t{base[c]} + chunks[c].size() - (chunkEnd(c) - chunkBegin(c));
    LOOPBOUND_CHECK(next < detail::kMaxNodes);
    base[c + 1] = static_cast<Index>(next);
  }
  const Index total = base[numChunks_];
  // Room for the balance and piece splits that follow, so they do not reallocate (reserved
  // while the arrays are still empty: nothing is copied).
  const std::size_t capacity = total + total / 4 + 64;
  forest_.parent.reserve(capacity);
  forest_.firstChild.reserve(capacity);
  forest_.level.reserve(capacity);
  forest_.flags.reserve(capacity);
  forest_.enclosure.reserve(capacity);
  forest_.midpoint.reserve(capacity / 4 + 1);
  forest_.link.reserve(3 * capacity);
  forest_.pieceSlot.reserve(capacity);
  // Sized without initialization (OverwriteVector): the chunks' copy below writes every
  // node, in parallel, instead of a serial pass zeroing them first.
  forest_.parent.resize(total);
  forest_.firstChild.resize(total);
  forest_.level.resize(total);
  forest_.flags.resize(total);
  forest_.enclosure.resize(total);
  forest_.midpoint.resize((total - numRoots) / 4);
  forest_.numRoots = numRoots;
  forest_.link.resize(3 * static_cast<std::size_t>(total));
  forest_.pieceSlot.resize(total);
  forest_.lookaheadSlot.reserve(capacity);
  forest_.lookaheadSlot.resize(total);
  std::vector<Index> lookaheadBase(numChunks_ + 1, 0);
  for (Index c = 0; c < numChunks_; ++c)
    lookaheadBase[c + 1] = lookaheadBase[c] + static_cast<Index>(chunks[c].lookahead.size());
  forest_.lookahead.resize(lookaheadBase[numChunks_]);
  // Kept, the chunks' capacity adds to the peak of the passes that follow (the forest and
  // the output). A refiner that refines again and again (a renderer's frames) keeps them up
  // to half of kMaxRetainedBytes: freed and mapped anew, a refinement of face.obj (51k
  // faces) to 0.2% spent a quarter of its time in the kernel (6,800 page faults). On a
  // refiner's first call, the one-shot CLI's only one, they are kept only up to
  // kMaxRetainedChunkBytes (a refinement to about 150k triangles); above, they go now, as
  // each is merged, and the peak is the forest plus what is not merged yet.
  keepBuffers_ = buffers_.chunkBytes() <= (buffers_.repeatedUse ? kMaxRetainedBytes / 2 : kMaxRetainedChunkBytes);
  const bool releaseChunks = !keepBuffers_;
  forChunks([&](Index c) {
    const detail::ChunkNodes& nodes = chunks[c];
    const Index begin = chunkBegin(c), roots = chunkEnd(c) - begin;
    auto global = [&](Index local) {
      return local == kInvalidIndex ? kInvalidIndex : local < roots ? begin + local : base[c] + (local - roots);
    };
    for (Index i = 0; i < nodes.size(); ++i) {
      const Index g = global(i);
      forest_.parent[g] = global(nodes.parent[i]);
      forest_.firstChild[g] = global(nodes.firstChild[i]);
      forest_.level[g] = nodes.level[i];
      forest_.flags[g] = nodes.flags[i];
      if (nodes.flags[i] & detail::kEnclosureKnown) forest_.enclosure[g] = nodes.enclosure[i];
      forest_.pieceSlot[g] = kInvalidIndex;
      forest_.lookaheadSlot[g] = kInvalidIndex;
      for (Index k = 0; k < 3; ++k) forest_.link[3 * g + k] = kNoLink;
    }
    std::copy(nodes.midpoint.begin(), nodes.midpoint.end(),
              forest_.midpoint.begin() + static_cast<std::ptrdiff_t>((base[c] - numRoots) / 4));
    Index slot = lookaheadBase[c];
    for (const auto& [local, record] : nodes.lookahead) {
      forest_.lookaheadSlot[global(local)] = slot;
      forest_.lookahead[slot++] = record;
    }
    if (releaseChunks)
      chunks[c] = detail::ChunkNodes{};
    else
      chunks[c].clear();  // capacity kept for the next run (RunBuffers)
  });
}

void Run::linkPass() {
  const MeshTopology& topo = state_.topology;
  for (Index f = 0; f < state_.numFaces; ++f) {
    for (int k = 0; k < 3; ++k) {
      const FaceSide across = topo.neighbor(f, k);
      forest_.link[3 * f + k] = across.valid() ? detail::makeLink(across.face, across.side) : kBoundaryLink;
    }
  }
  // Parents before children: every node's parent has a smaller index (roots first, then
  // each chunk's nodes in creation order), and the structure across each side is complete.
  for (Index n = 0; n < forest_.size(); ++n) {
    if (!forest_.isLeaf(n)) forest_.linkChildren(n, false);
  }
}

void Run::split(Index node) {
  const Index first = forest_.addChildren(node);
  if (isForcedRoot(node)) {
    // A forced root kept whole: its midpoints are its child patches' (there is no net of
    // its own for prepareNode to compute them from).
    forest_.midpoint[forest_.blockOf(node)] = state_.forcedMidpoints[node];
    forest_.flags[node] |= detail::kMidpointsKnown;
  }
  forest_.linkChildren(node, true);
  for (Index k = 0; k < 4; ++k) forest_.markDirty(first + k);
  // Leaves across the sides now have a finer neighbour: their pieces change.
  for (int k = 0; k < 3; ++k) {
    const Link l = forest_.link[3 * node + k];
    if (isNodeLink(l) && forest_.isLeaf(linkNode(l))) forest_.markDirty(linkNode(l));
  }
  balanceWork_.push_back(node);
}

void Run::balance() {
  while (!balanceWork_.empty()) {
    const Index q = balanceWork_.back();
    balanceWork_.pop_back();
    for (int k = 0; k < 3; ++k) {
      while (forest_.link[3 * q + k] == kNoLink) {
        // Side k of child c < 3 lies on side k of its parent: walk up to the coarser leaf.
        Index a = forest_.parent[q];
        while (forest_.link[3 * a + k] == kNoLink) a = forest_.parent[a];
        const Index coarse = linkNode(forest_.link[3 * a + k]);
        LOOPBOUND_CHECK(forest_.isLeaf(coarse));
        split(coarse);
        ++balanceSplits;
      }
    }
  }
}

LeafPieces Run::boundPieces(Index node, const NetCursor& cursor, const PatchBound& enclosure,
                            const std::array<Vec3d, 3>& tri, int finer, bool tight) const {
  LeafPieces out;
  const int valence = cursor.code, rotation = cursor.rotation;
  const bool forcedRoot = isForcedRoot(node);
  const Index lookaheadSlot = forest_.lookaheadSlot[node];
  const detail::LookaheadRecord* record =
      lookaheadSlot != kInvalidIndex ? &forest_.lookahead[lookaheadSlot] : nullptr;
  // A forced root kept whole has no record (most have no finer neighbour, and the records
  // were 352 bytes per face of a scan): what its bound was made of is made again here, as
  // errorChunk made it, from its four child patches, whose nets the grid fallback reuses
  // (their children go after them).
  constexpr std::size_t kStride = bounds::kMaxControlPoints;
  std::array<Vec3d, 8 * kStride> nets;
  std::array<ChildPatch, 4> forcedChild;
  std::array<const Vec3d*, 4> forcedNetOf;
  detail::LookaheadRecord forcedRecord;
  if (forcedRoot) {
    forcedChildren(node, nets.data(), kStride, forcedChild, forcedNetOf);
    for (int k = 0; k < 4; ++k) forcedRecord.childBound[k] = patchBound(forcedChild[k].code, forcedNetOf[k]);
    forcedRecord.mid = state_.forcedMidpoints[node];
    const SideMidpoints& m = forcedRecord.mid;
    forcedRecord.parametric = boundFromChildren(forcedRecord.childBound, {tri[0], tri[1], tri[2], m[0], m[1], m[2]},
                                                kWholePiece, slack_);
    record = &forcedRecord;
  }
  // The pieces need the parametric enclosure of x - T: a distance-form one bounds only the
  // whole triangle (wholeTriangleBound), and such a leaf always has its record.
  LOOPBOUND_CHECK(!(forest_.flags[node] & detail::kDistanceForm) || record != nullptr);
  const PatchBound& bound = record != nullptr ? record->parametric : enclosure;
  // Pieces are not whole patches (PAPER.md). On a piece Q with vertices w, T_Q - T is
  // affine in the parameters (T the patch's triangle through its limit corners), equal at
  // each vertex w to x(w) - T(w): zero at the patch corners and D_k = x(m_k) - (P_k +
  // P_{k+1}) / 2 at the midpoint m_k of side k (the exact limit of the midpoint vertex).
  // An affine function on a triangle takes values in the hull of its vertex values, so per
  // coordinate c, (x - T_Q)_c = (x - T)_c - (T_Q - T)_c lies in
  //   [lo_c - max_w D_w,c, hi_c - min_w D_w,c]
  // over Q's parameter triangle (a subset of the patch's, where lo_c <= (x - T)_c <= hi_c).
  // T_Q maps Q's parameter triangle onto the output piece, so this is the two-sided bound
  // of the piece. The slack (see the file comment) covers round-off in D and in these few
  // round-to-nearest operations, whose errors are a few ulps of quantities of the size of
  // the patch, i.e. below 1e-15 * maxAbs.
  std::array<Vec3d, 6> value{};  // per vertex code: x(w) - T(w)
  std::array<Vec3d, 6> position{};
  // Fallback for a piece that fails the bound above: boundFromChildren, the same argument
  // on each child patch whose parameter triangle overlaps Q's, with the child's own
  // certified enclosure (a quarter-size patch, much tighter). Computed only on demand
  // (four child nets and bounds), or from the leaf's lookahead record.
  std::array<PatchBound, 4> childBound{};
  bool haveChildren = false;
  auto childrenBound = [&](const Piece& q) {
    if (!haveChildren) {
      if (record != nullptr) {
        childBound = record->childBound;
        for (int k = 0; k < 3; ++k) {
          if (!(finer & (1 << k))) position[3 + k] = record->mid[k];
        }
      } else {
        const Vec3d* net = netOf(cursor);
        std::array<Vec3d, 4 * bounds::kMaxControlPoints> childNetBuffer;
        if (isFeatureCode(valence)) {
          for (int c = 0; c < 4; ++c) {
            const ChildPatch child = childNet(c, valence, rotation, net, childNetBuffer.data());
            childBound[c] = patchBound(child.code, childNetBuffer.data());
          }
        } else {
          smoothChildBounds(valence, rotation, net, childNetBuffer.data(), bounds::kMaxControlPoints, childBound);
        }
        for (int k = 0; k < 3; ++k) {
          if (!(finer & (1 << k))) position[3 + k] = midpointLimit(k, valence, rotation, net);
        }
      }
      haveChildren = true;
    }
    return boundFromChildren(childBound, position, q, slack_).norm;
  };
  for (int p = 0; p < 3; ++p) position[p] = tri[p];
  for (int k = 0; k < 3; ++k) {
    if (!(finer & (1 << k))) continue;
    // The output vertex there: the finer neighbour's stored midpoint of the shared side
    // (the same limit point; it owns that vertex, Run::output).
    const Link l = forest_.link[3 * node + static_cast<Index>(k)];
    const Vec3d m = forest_.midpoint[forest_.blockOf(linkNode(l))][linkSide(l)];
    position[3 + k] = m;
    value[3 + k] = m - 0.5 * (tri[k] + tri[(k + 1) % 3]);
  }
  auto pieceBound = [&](const Piece& q, double& norm) {
    if (isFeatureCode(valence)) {
      // Feature patch: the local certified bound for the piece's own affine map over the
      // piece (refine/feature_patches.h), with the slack.
      detail::AffineTarget target;
      for (int i = 0; i < 3; ++i) {
        target.domain[i] = pieceParam(q[i]);
        target.position[i] = position[q[i]];
      }
      PatchBound b = detail::featureBound(state_.features, smooth_, valence, netOf(cursor), target, options_.eps,
                                          tight);
      b.norm = addUp(b.norm, slack_);
      norm = b.norm;
      return exceeds(b, target.position);
    }
    PatchBound b;
    double sum = 0.0, widths = 0.0;
    for (int c = 0; c < 3; ++c) {
      double vmin = value[q[0]][c], vmax = vmin;
      for (int i = 1; i < 3; ++i) {
        vmin = std::min(vmin, value[q[i]][c]);
        vmax = std::max(vmax, value[q[i]][c]);
      }
      // Round-to-nearest here: each result is within a few ulps (relative) of its exact
      // value, i.e. far below the slack added to the norm and to the components.
      const double lo = bound.component[c].lo - vmax, hi = bound.component[c].hi - vmin;
      b.component[c] = Interval(lo - slack_, hi + slack_);
      const double mag = std::max(std::fabs(lo), std::fabs(hi));
      sum += mag * mag;
      widths += hi - lo;  // NaN if lo or hi is (mag may drop a NaN)
    }
    if (std::isnan(widths)) sum = kInfinity;  // an overflowed enclosure: no per-axis form
    // Second certified form, by the triangle inequality and convexity of the norm:
    // |x - T_Q| <= |x - T| + max_w |D_w| (tighter when the estimator's per-axis boxes are
    // loose, e.g. Estimator::SignedFrame). Take the smaller.
    double maxShift = 0.0;
    for (int i = 0; i < 3; ++i) maxShift = std::max(maxShift, glm::length(value[q[i]]));
    b.norm = addUp(std::min(std::sqrt(sum), bound.norm + maxShift), slack_);
    if (!(b.norm <= options_.eps)) b.norm = std::min(b.norm, childrenBound(q));
    norm = b.norm;
    return exceeds(b, {position[q[0]], position[q[1]], position[q[2]]});
  };
  // The grandchild data of the last fallback (gridData), made on first use.
  bool haveGrid = false;
  std::array<PatchBound, 16> cellBound;
  std::array<Vec3d, 15> gridPosition;
  auto setPieces = [&](std::span<const Piece> list) {
    out.count = 0;
    out.fails = false;
    std::array<bool, 4> fails{};
    for (const Piece& q : list) {
      out.piece[out.count] = q;
      out.distanceForm[out.count] = false;
      fails[out.count] = pieceBound(q, out.bound[out.count]);
      out.fails |= fails[out.count];
      ++out.count;
    }
    // Pieces that fail parametrically: the distance form of all of them at once (one phi
    // maps every piece onto itself; pieceDistanceBounds), from the children's enclosures.
    if (!out.fails || options_.parametricBounds || isFeatureCode(valence)) return;
    const PieceComplex* complex = pieceComplexFor(out.piece, out.count, 1);
    if (complex == nullptr) return;  // the four children as pieces: nothing to move
    childrenBound(out.piece[0]);     // the children's bounds and the plain sides' midpoints
    auto adopt = [&](const std::array<PatchBound, 4>& distance) {
      out.fails = false;
      for (int i = 0; i < out.count; ++i) {
        const Piece& q = out.piece[i];
        if (fails[i] && distance[i].norm < out.bound[i]) {
          out.bound[i] = distance[i].norm;
          out.distanceForm[i] = true;
          fails[i] = exceeds(distance[i], {position[q[0]], position[q[1]], position[q[2]]});
        }
        out.fails |= fails[i];
      }
    };
    std::array<PatchBound, 4> distance;
    pieceDistanceBounds(*complex, out.piece, out.count, childBound, position, position, slack_, distance);
    adopt(distance);
    // Still failing: the same on the sixteen grandchildren (smooth patches; their nets and
    // bounds computed here, from the leaf's net, once for both diagonals of two finer sides).
    if (!out.fails || isFeatureCode(valence)) return;
    const PieceComplex* fine = pieceComplexFor(out.piece, out.count, 2);
    if (fine == nullptr) return;
    if (!haveGrid) {
      const SideMidpoints ownMid{position[3], position[4], position[5]};
      std::array<std::array<PatchBound, 4>, 4> grandBound;
      if (forcedRoot) {  // no net of its own: its children's, gathered above
        gridDataOf(tri, ownMid, forcedChild, forcedNetOf, nets.data() + 4 * kStride, kStride, grandBound, gridPosition);
      } else {
        stencils(valence).childNets(netOf(cursor), nets.data(), kStride);
        gridData(valence, rotation, tri, ownMid, nets.data(), kStride, grandBound, gridPosition);
      }
      for (int c = 0; c < 16; ++c) cellBound[c] = grandBound[c / 4][c % 4];
      haveGrid = true;
    }
    pieceDistanceBounds(*fine, out.piece, out.count, cellBound, gridPosition, position, slack_, distance);
    adopt(distance);
  };
  const int numFiner = std::popcount(static_cast<unsigned>(finer));
  if (numFiner == 1) {
    setPieces(piecesOneFinerSide(std::countr_zero(static_cast<unsigned>(finer))));
  } else if (numFiner == 2) {
    // The corner cut, and the quad split along the diagonal whose worse piece is better.
    const int plain = std::countr_zero(static_cast<unsigned>(~finer & 7));
    setPieces(piecesTwoFinerSides(plain, 0));
    const LeafPieces first = out;
    setPieces(piecesTwoFinerSides(plain, 1));
    const double worstFirst = std::max({first.bound[0], first.bound[1], first.bound[2]});
    const double worstSecond = std::max({out.bound[0], out.bound[1], out.bound[2]});
    if ((first.fails ? 1 : 0) < (out.fails ? 1 : 0) || (first.fails == out.fails && worstFirst <= worstSecond)) {
      out = first;
    }
  } else {
    // Finer on all three sides: the four pieces of the midpoint split (their triangles are
    // the children's, bounded here as pieces of this patch).
    setPieces(detail::kChildPiece);
  }
  return out;
}

void Run::prepareNode(Index node, const NetCursor& cursor, const std::array<Vec3d, 3>& tri, Scratch& scratch,
                      CheckOutput& out) {
  std::uint8_t& flags = forest_.flags[node];
  const int level = forest_.level[node];
  const int valence = cursor.code, rotation = cursor.rotation;
  if (forest_.isLeaf(node)) {
    if (!(flags & detail::kLeafDirty) || (flags & detail::kEnclosureKnown)) return;
    // A new leaf (from balancing or a split of the last check pass): bounded as in errorNode.
    const Vec3d* net = netOf(cursor);
    PatchBound b = patchBound(valence, net);
    if (exceeds(b, tri) && tryLookahead(b, valence, level)) {
      detail::LookaheadRecord record;
      record.parametric = tightenByLookahead(valence, rotation, net, b, tri, record.mid, level,
                                             scratch.netAt(level + 1), scratch.stride, record.childBound);
      bool distanceForm = false;
      b = wholeTriangleBound(record.parametric, tri, record.mid, record.childBound, valence, rotation,
                             scratch.netAt(level + 1), scratch.stride, distanceForm);
      if (distanceForm) flags |= detail::kDistanceForm;
      // The leaf stays (checkNode) when it passes or at the level cap; a distance-form
      // enclosure must then have its record (boundPieces reads the parametric one there),
      // except at the deepest level, where the leaf has no pieces (errorNode).
      if ((!exceeds(b, tri) || level >= levelCap_) && level < deepestLevel_) out.lookahead.emplace_back(node, record);
    }
    if (exceeds(b, tri) && level >= levelCap_ && isFeatureCode(valence)) b = patchBound(valence, net, /*tight=*/true);
    forest_.enclosure[node] = b;
    flags |= detail::kEnclosureKnown;
    return;
  }
  // A node split by balancing or by the last check pass: its midpoints from its net (this
  // subtree's own entry; chunks do not share it).
  SideMidpoints& mid = forest_.midpoint[forest_.blockOf(node)];
  if (!(flags & detail::kMidpointsKnown)) {
    mid = midpoints(valence, rotation, netOf(cursor));
    flags |= detail::kMidpointsKnown;
  }
  const Index first = forest_.firstChild[node];
  for (int k = 0; k < 4; ++k) {
    const Index child = first + static_cast<Index>(k);
    if (!(forest_.flags[child] & detail::kSubtreeDirty)) continue;
    prepareNode(child, childCursor(cursor, k, level + 1, scratch), childCorners(k, tri, mid), scratch, out);
  }
}

void Run::checkNode(Index node, const NetCursor& cursor, const std::array<Vec3d, 3>& tri, Scratch& scratch,
                    CheckOutput& out) {
  std::uint8_t& flags = forest_.flags[node];
  flags = static_cast<std::uint8_t>(flags & ~detail::kSubtreeDirty);
  const int level = forest_.level[node];
  if (forest_.isLeaf(node)) {
    if (!(flags & detail::kLeafDirty)) return;
    flags = static_cast<std::uint8_t>(flags & ~(detail::kLeafDirty | detail::kLeafUnmet));
    LOOPBOUND_CHECK(flags & detail::kEnclosureKnown);  // prepareNode
    const PatchBound& b = forest_.enclosure[node];
    bool fails = exceeds(b, tri);
    bool pieceFail = false;
    // A leaf at the level cap stays a leaf even when it fails (the result is then marked
    // unmet), so it still needs its crack-free pieces for the output pass. A forced root
    // kept whole may always be split, as forced roots are at a cap of 0 (deepestLevel_).
    const int cap = isForcedRoot(node) ? std::max(levelCap_, 1) : levelCap_;
    if (!fails || level >= cap) {
      const int finer = forest_.finerSides(node);
      if (finer != 0) {
        LeafPieces pieces = boundPieces(node, cursor, b, tri, finer, level >= cap);
        if (!fails) pieceFail = fails = pieces.fails;
        out.pieces.emplace_back(node, pieces);
      }
    }
    if (fails) {
      if (level < cap) {
        out.toSplit.push_back(node);
        if (pieceFail) ++out.pieceSplits;
      } else {
        flags |= detail::kLeafUnmet;
      }
    }
    return;
  }
  LOOPBOUND_CHECK(flags & detail::kMidpointsKnown);  // prepareNode
  const SideMidpoints& mid = forest_.midpoint[forest_.blockOf(node)];
  const Index first = forest_.firstChild[node];
  for (int k = 0; k < 4; ++k) {
    const Index child = first + static_cast<Index>(k);
    if (!(forest_.flags[child] & detail::kSubtreeDirty)) continue;
    checkNode(child, childCursor(cursor, k, level + 1, scratch), childCorners(k, tri, mid), scratch, out);
  }
}

template <class Visit>
void Run::forDirtyRoots(Index chunk, Scratch& scratch, const Visit& visit) {
  for (Index f = chunkBegin(chunk); f < chunkEnd(chunk); ++f) {
    if (!(forest_.flags[f] & detail::kSubtreeDirty)) continue;
    const Triangle& face = state_.topology.triangle(f);
    const std::array<Vec3d, 3> tri{state_.vertexLimit[face[0]], state_.vertexLimit[face[1]],
                                   state_.vertexLimit[face[2]]};
    if (state_.forced[f] && forest_.isLeaf(f)) {
      // Kept whole: its bound is stored (enclosure), its pieces' data come from its child
      // patches (boundPieces), and it has no net (code: a smooth patch, which it is made of).
      const NetCursor cursor{nullptr, 0, bounds::kRegularValence, 0, nullptr, nullptr};
      visit(f, cursor, tri);
    } else if (state_.forced[f]) {
      const Index first = forest_.firstChild[f];
      for (Index k = 0; k < 4; ++k) {
        if (!(forest_.flags[first + k] & detail::kSubtreeDirty)) continue;
        const RootPatch& patch = state_.patches[state_.facePatch[f] + k];
        state_.rootNet(patch, scratch.netAt(1));
        const NetCursor cursor{nullptr, 0, patch.valence, patch.rotation, scratch.netAt(1), nullptr};
        visit(first + k, cursor, childCorners(static_cast<int>(k), tri, state_.forcedMidpoints[f]));
      }
    } else {
      const RootPatch& patch = state_.patches[state_.facePatch[f]];
      state_.rootNet(patch, scratch.netAt(0));
      const NetCursor cursor{nullptr, 0, patch.valence, patch.rotation, scratch.netAt(0), nullptr};
      visit(f, cursor, tri);
    }
  }
}

bool Run::buildForest() {
  // 1. Error pass, in parallel over chunks of roots, then merged in chunk order.
  {
    std::vector<detail::ChunkNodes>& chunks = buffers_.chunks;
    chunks.resize(numChunks_);
    tbb::enumerable_thread_specific<Scratch>& scratch = buffers_.scratch;
    forChunks([&](Index c) { errorChunk(c, chunks[c], scratch.local()); });
    if (overBudget_) return false;
    mergeChunks(chunks);
  }
  // 2.-3. Links and balance.
  linkPass();
  for (Index n = 0; n < forest_.size(); ++n) {
    if (!forest_.isLeaf(n)) balanceWork_.push_back(n);
  }
  balance();
  // Leaves next to a finer neighbour need their pieces certified.
  for (Index n = 0; n < forest_.size(); ++n) {
    if (forest_.isLeaf(n) && forest_.finerSides(n) != 0) forest_.markDirty(n);
  }
  // 4. Check pass over dirty leaves until nothing more is split.
  tbb::enumerable_thread_specific<Scratch>& scratch = buffers_.scratch;
  std::vector<CheckOutput>& outputs = buffers_.outputs;
  outputs.resize(numChunks_);
  for (;;) {
    // Two phases, each in parallel over chunks: the second reads the finer neighbours'
    // midpoints, which the first may write (in other chunks).
    forChunks([&](Index c) {
      outputs[c].clear();
      Scratch& local = scratch.local();
      forDirtyRoots(c, local, [&](Index node, const NetCursor& cursor, const std::array<Vec3d, 3>& tri) {
        prepareNode(node, cursor, tri, local, outputs[c]);
      });
    });
    for (CheckOutput& out : outputs) {
      for (auto& [node, record] : out.lookahead) {
        forest_.lookaheadSlot[node] = static_cast<Index>(forest_.lookahead.size());
        forest_.lookahead.push_back(record);
      }
    }
    forChunks([&](Index c) {
      Scratch& local = scratch.local();
      forDirtyRoots(c, local, [&](Index node, const NetCursor& cursor, const std::array<Vec3d, 3>& tri) {
        checkNode(node, cursor, tri, local, outputs[c]);
      });
      // Split forced roots are not visited themselves (forDirtyRoots): their flag is cleared here.
      for (Index f = chunkBegin(c); f < chunkEnd(c); ++f) {
        if (state_.forced[f]) forest_.flags[f] = static_cast<std::uint8_t>(forest_.flags[f] & ~detail::kSubtreeDirty);
      }
    });
    std::size_t numSplits = 0;
    for (CheckOutput& out : outputs) {
      for (auto& [node, pieces] : out.pieces) {
        forest_.pieceSlot[node] = static_cast<Index>(pieces_.size());
        pieces_.push_back(pieces);
      }
      pieceSplits += out.pieceSplits;
      numSplits += out.toSplit.size();
    }
    if (numSplits == 0) break;
    for (const CheckOutput& out : outputs) {
      for (Index n : out.toSplit) {
        if (forest_.isLeaf(n)) split(n);
      }
    }
    balance();
    std::size_t leaves = 0;
    for (Index n = 0; n < forest_.size(); ++n) leaves += forest_.isLeaf(n) ? 1 : 0;
    if (leaves > budget_) return false;
  }
  if (!keepBuffers_) outputs = {};  // a large run: freed before the output (mergeChunks)
  return true;
}

void Run::countTriangles() {
  // Children have larger indices than their parents (roots first, then blocks of four in
  // creation order), so one sweep from the back sums every subtree.
  std::vector<std::uint32_t>& count = buffers_.triangleCount;
  count.assign(forest_.size(), 0);
  for (Index n = forest_.size(); n-- > 0;) {
    if (forest_.isLeaf(n)) {
      count[n] = forest_.finerSides(n) == 0 ? 1 : static_cast<std::uint32_t>(pieces_[forest_.pieceSlot[n]].count);
    } else {
      const Index c = forest_.firstChild[n];
      count[n] = count[c] + count[c + 1] + count[c + 2] + count[c + 3];
    }
  }
  rootTriangleOffset_.assign(state_.numFaces + 1, 0);
  for (Index f = 0; f < state_.numFaces; ++f) rootTriangleOffset_[f + 1] = rootTriangleOffset_[f] + count[f];
  if (!keepBuffers_) count = {};  // a large run: freed before the output (mergeChunks)
}

void Run::emitLeaf(Index node, const std::array<Index, 3>& ids, const std::array<Vec2d, 3>& uv, Emit& emit,
                   const LeafNormalSource* normals) const {
  const bool splitNormals = emit.cornerNormals != nullptr && normals != nullptr;
  RefineResult& result = emit.result;
  const std::uint8_t level = forest_.level[node];
  const Index face = emit.face;
  if (forest_.flags[node] & detail::kLeafUnmet) emit.unmet = true;
  const int finer = forest_.finerSides(node);
  if (finer == 0) {
    const std::size_t t = emit.cursor++;
    result.mesh.triangles[t] = ids;
    result.triangleLevel[t] = static_cast<std::uint8_t>(level + state_.sharpLevels);
    result.triangleBound[t] = forest_.enclosure[node].norm;
    if (options_.computeDomains) result.triangleDomain[t] = {face, uv};
    if (splitNormals) leafCornerNormals(t, {0, 1, 2}, *normals, emit);
    ++emit.whole;
    if (forest_.flags[node] & detail::kDistanceForm) ++emit.distanceForm;
    return;
  }
  LOOPBOUND_CHECK(forest_.pieceSlot[node] != kInvalidIndex);
  const LeafPieces& pieces = pieces_[forest_.pieceSlot[node]];
  if (pieces.fails) emit.unmet = true;
  std::array<Index, 6> vertex{ids[0], ids[1], ids[2], kInvalidIndex, kInvalidIndex, kInvalidIndex};
  const std::array<Vec2d, 6> param{uv[0], uv[1], uv[2], 0.5 * (uv[0] + uv[1]), 0.5 * (uv[1] + uv[2]),
                                   0.5 * (uv[2] + uv[0])};
  for (int k = 0; k < 3; ++k) {
    if (!(finer & (1 << k))) continue;
    const Link l = forest_.link[3 * node + k];
    vertex[3 + k] = midId_[3 * linkNode(l) + static_cast<Index>(linkSide(l))];
  }
  for (int i = 0; i < pieces.count; ++i) {
    const Piece& q = pieces.piece[i];
    const std::size_t t = emit.cursor++;
    result.mesh.triangles[t] = {vertex[q[0]], vertex[q[1]], vertex[q[2]]};
    result.triangleLevel[t] = static_cast<std::uint8_t>(level + state_.sharpLevels);
    result.triangleBound[t] = pieces.bound[i];
    if (pieces.distanceForm[i]) {
      ++emit.distanceForm;
      ++emit.distanceFormPieces;
    }
    if (options_.computeDomains) result.triangleDomain[t] = {face, {param[q[0]], param[q[1]], param[q[2]]}};
    if (splitNormals) leafCornerNormals(t, {q[0], q[1], q[2]}, *normals, emit);
  }
}

void Run::outputNode(Index node, int valence, int rotation, const Vec3d* net, const std::array<Index, 3>& ids,
                     const std::array<Vec2d, 3>& uv, Scratch& scratch, Emit& emit) {
  const Index* mid = midId_.data() + 3 * static_cast<std::size_t>(node);
  if (net != nullptr) {  // normals: at the midpoint of side k, corner (k + 1) % 3 of triangle child k
    for (int k = 0; k < 3; ++k) {
      if (!owner_[3 * static_cast<std::size_t>(node) + k]) continue;
      const ChildPatch c = childNet(k, valence, rotation, net, scratch.extra.data());
      outNormals_[mid[k]] = safeNormalize(cornerNormal((k + 1) % 3, c.code, c.rotation, scratch.extra.data()));
    }
  }
  const Index first = forest_.firstChild[node];
  for (int k = 0; k < 4; ++k) {
    const Index child = first + static_cast<Index>(k);
    const std::array<Index, 3> childVertices = childIds(k, ids, mid);
    const std::array<Vec2d, 3> childUv = options_.computeDomains ? childDomain(k, uv) : uv;  // else unused
    if (forest_.isLeaf(child)) {
      if (emit.cornerNormals != nullptr && net != nullptr && isFeatureCode(valence)) {
        Vec3d* leafNet = scratch.netAt(forest_.level[child]);
        const ChildPatch c = childNet(k, valence, rotation, net, leafNet);
        const LeafNormalSource source{{leafNet}, {c.code}, false, scratch.extra.data()};
        emitLeaf(child, childVertices, childUv, emit, &source);
      } else {
        emitLeaf(child, childVertices, childUv, emit);
      }
    } else if (net != nullptr) {
      Vec3d* childNetBuffer = scratch.netAt(forest_.level[child]);
      const ChildPatch c = childNet(k, valence, rotation, net, childNetBuffer);
      outputNode(child, c.code, c.rotation, childNetBuffer, childVertices, childUv, scratch, emit);
    } else {
      outputNode(child, 0, 0, nullptr, childVertices, childUv, scratch, emit);
    }
  }
}

void Run::output(RefineResult& result, std::vector<NodeInfo>* forestOut) {
  const Index numNodes = forest_.size();
  // Into the arrays `result` brings (refine(options, result): their capacity is reused).
  outPositions_ = std::move(result.mesh.positions);
  outPositions_.clear();
  outNormals_ = std::move(result.mesh.normals);
  outNormals_.clear();
  // Vertex ids: input vertices keep theirs; each midpoint of a split node's side gets one,
  // allocated by the first (in index order) of the two same-level nodes sharing that side.
  // Positions: the base vertices' limits, then the owner's stored midpoint per new vertex.
  midId_.assign(3 * static_cast<std::size_t>(numNodes), kInvalidIndex);
  owner_.assign(3 * static_cast<std::size_t>(numNodes), 0);
  outPositions_.reserve(state_.vertexLimit.size() + numNodes);  // at most 3 per split node
  outPositions_.assign(state_.vertexLimit.begin(), state_.vertexLimit.end());
  Index nextId = state_.numVertices;
  for (Index n = 0; n < numNodes; ++n) {
    if (forest_.isLeaf(n)) continue;
    LOOPBOUND_CHECK(forest_.flags[n] & detail::kMidpointsKnown);
    const SideMidpoints& position = forest_.midpoint[forest_.blockOf(n)];
    for (int k = 0; k < 3; ++k) {
      if (midId_[3 * n + k] != kInvalidIndex) continue;
      LOOPBOUND_CHECK(nextId != kInvalidIndex);
      midId_[3 * n + k] = nextId;
      owner_[3 * n + k] = 1;
      outPositions_.push_back(position[k]);
      const Link l = forest_.link[3 * n + k];
      LOOPBOUND_CHECK(l != kNoLink);  // balanced: a split node has all same-level neighbours
      if (l == kBoundaryLink) {
        ++nextId;
        continue;
      }
      const Index across = linkNode(l);
      if (!forest_.isLeaf(across)) midId_[3 * across + static_cast<Index>(linkSide(l))] = nextId;
      ++nextId;
    }
  }
  LOOPBOUND_CHECK(outPositions_.size() == nextId);
  if (options_.computeNormals) {
    outNormals_.assign(nextId, Vec3d(0.0));
    std::vector<Vec3d> rootNet(static_cast<std::size_t>(state_.netStride));
    for (Index v = 0; v < state_.numVertices; ++v) {
      const auto [patch, corner] = state_.vertexSource[v];
      const RootPatch& root = state_.patches[patch];
      // For smooth roots `corner` is canonical, for feature roots (rotation 0) the position.
      const int position = (corner + root.rotation) % 3;
      state_.rootNet(root, rootNet.data());
      outNormals_[v] = safeNormalize(cornerNormal(position, root.valence, root.rotation, rootNet.data()));
    }
  }
  // Triangle ranges per root, then all roots in parallel into their ranges.
  countTriangles();
  const std::size_t numTriangles = rootTriangleOffset_[state_.numFaces];
  result.mesh.triangles.resize(numTriangles);
  result.triangleLevel.resize(numTriangles);
  result.triangleBound.resize(numTriangles);
  if (options_.computeDomains) result.triangleDomain.resize(numTriangles);
  std::atomic<std::size_t> whole{0}, distanceForm{0}, distanceFormPieces{0};
  std::atomic<bool> unmet{false};
  // Split normals: only a mesh with a corner of several normals (infinitely sharp creases,
  // corners) has any to make.
  std::vector<std::array<Vec3d, 3>> cornerNormals;
  if (options_.computeNormals && state_.features.anySeveralNormals()) {
    const Vec3d unset(std::numeric_limits<double>::quiet_NaN());
    cornerNormals.assign(numTriangles, {unset, unset, unset});
  }
  std::array<Vec3d, 3>* cornerNormalsData = cornerNormals.empty() ? nullptr : cornerNormals.data();
  tbb::enumerable_thread_specific<Scratch>& scratchPerThread = buffers_.scratch;
  forChunks([&](Index c) {
    Scratch& scratch = scratchPerThread.local();
    for (Index f = chunkBegin(c); f < chunkEnd(c); ++f) {
      // The root's place in its input face: the base-4 digits of f below the input face
      // index name the child taken at each sharp step (subdiv/uniform.h numbering).
      std::array<Vec2d, 3> faceDomain{Vec2d(0.0, 0.0), Vec2d(1.0, 0.0), Vec2d(0.0, 1.0)};
      for (int l = state_.sharpLevels - 1; l >= 0; --l) faceDomain = childDomain(static_cast<int>((f >> (2 * l)) & 3u), faceDomain);
      Emit emit{result, rootTriangleOffset_[f], f >> (2 * state_.sharpLevels)};
      emit.cornerNormals = cornerNormalsData;
      const Triangle& tri = state_.topology.triangle(f);
      const std::array<Index, 3> ids{tri[0], tri[1], tri[2]};
      if (state_.forced[f] && !forest_.isLeaf(f)) {
        // The forced root has no net of its own: its midpoints come from its children's
        // patches (corner (k + 1) % 3 of child k).
        const Index first = forest_.firstChild[f];
        const Index* mid = midId_.data() + 3 * static_cast<std::size_t>(f);
        for (Index k = 0; k < 4; ++k) {
          const RootPatch& patch = state_.patches[state_.facePatch[f] + k];
          Vec3d* rootNet = scratch.netAt(1);
          if (options_.computeNormals) state_.rootNet(patch, rootNet);
          const int kk = static_cast<int>(k);
          if (k < 3 && options_.computeNormals && owner_[3 * static_cast<std::size_t>(f) + k]) {
            const int j = canonicalCorner((kk + 1) % 3, patch.rotation);
            outNormals_[mid[k]] = safeNormalize(stencils(patch.valence).cornerNormal(j, rootNet));
          }
          const Index child = first + k;
          const std::array<Index, 3> cids = childIds(kk, ids, mid);
          const std::array<Vec2d, 3> cuv = childDomain(kk, faceDomain);
          if (forest_.isLeaf(child)) {
            const LeafNormalSource source{{rootNet}, {patch.valence}, false, scratch.extra.data()};
            emitLeaf(child, cids, cuv, emit, options_.computeNormals ? &source : nullptr);
          } else if (options_.computeNormals) {
            outputNode(child, patch.valence, patch.rotation, rootNet, cids, cuv, scratch, emit);
          } else {
            outputNode(child, 0, 0, nullptr, cids, cuv, scratch, emit);
          }
        }
      } else if (forest_.isLeaf(f)) {
        // A forced root kept whole has its children's patches (facePatch[f] + k), else its own.
        LeafNormalSource source;
        source.forced = state_.forced[f];
        source.buffer = scratch.extra.data();
        bool feature = false;
        if (emit.cornerNormals != nullptr) {
          for (std::size_t k = 0; k < (source.forced ? 3u : 1u); ++k) {
            const RootPatch& patch = state_.patches[state_.facePatch[f] + k];
            source.code[k] = patch.valence;
            if (!isFeatureCode(patch.valence)) continue;
            feature = true;
            Vec3d* net = scratch.netAt(0) + k * scratch.stride;
            state_.rootNet(patch, net);
            source.net[k] = net;
          }
        }
        emitLeaf(f, ids, faceDomain, emit, feature ? &source : nullptr);
      } else if (options_.computeNormals) {
        const RootPatch& patch = state_.patches[state_.facePatch[f]];
        Vec3d* net = scratch.netAt(0);
        state_.rootNet(patch, net);
        outputNode(f, patch.valence, patch.rotation, net, ids, faceDomain, scratch, emit);
      } else {
        outputNode(f, 0, 0, nullptr, ids, faceDomain, scratch, emit);
      }
      LOOPBOUND_CHECK(emit.cursor == rootTriangleOffset_[f + 1]);
      whole += emit.whole;
      distanceForm += emit.distanceForm;
      distanceFormPieces += emit.distanceFormPieces;
      if (emit.unmet) unmet = true;
    }
  });
  result.met = !unmet;
  result.wholeTriangles = whole;
  result.distanceFormTriangles = distanceForm;
  result.distanceFormPieces = distanceFormPieces;
  result.parametricBounds = options_.parametricBounds;
  result.mesh.positions = std::move(outPositions_);
  result.mesh.normals = std::move(outNormals_);  // empty unless computeNormals
  setCornerNormals(result.mesh, cornerNormals);
  result.nodes = numNodes;
  result.forcedFaces = 0;
  result.forcedKeptWhole = 0;
  for (Index f = 0; f < state_.numFaces; ++f) {
    if (!state_.forced[f]) continue;
    ++result.forcedFaces;
    if (forest_.isLeaf(f)) ++result.forcedKeptWhole;
  }
  result.leaves = 0;
  result.maxLevel = 0;
  for (Index n = 0; n < numNodes; ++n) {
    if (!forest_.isLeaf(n)) continue;
    ++result.leaves;
    result.maxLevel = std::max(result.maxLevel, static_cast<int>(forest_.level[n]) + state_.sharpLevels);
  }
  result.maxBound = 0.0;
  for (double b : result.triangleBound) result.maxBound = std::max(result.maxBound, b);
  if (forestOut) {
    forestOut->assign(numNodes, NodeInfo{});
    for (Index n = 0; n < numNodes; ++n) {
      NodeInfo& info = (*forestOut)[n];
      info.parent = forest_.parent[n];
      info.firstChild = forest_.firstChild[n];
      info.level = forest_.level[n];
      for (int k = 0; k < 3; ++k) {
        Index a = n;
        while (forest_.link[3 * a + k] == kNoLink) a = forest_.parent[a];
        if (forest_.link[3 * a + k] == kBoundaryLink) {
          info.linkNode[k] = kInvalidIndex;  // on the mesh boundary
          info.linkSide[k] = 0;
          continue;
        }
        info.linkNode[k] = linkNode(forest_.link[3 * a + k]);
        info.linkSide[k] = static_cast<std::uint8_t>(linkSide(forest_.link[3 * a + k]));
      }
    }
  }
}

}  // namespace

std::size_t defaultTriangleBudget(std::size_t bytesPerTriangle) {
  // A refinement peaks at about 250 bytes per output triangle (forest, per-chunk nodes while
  // they are merged, the output mesh; measured: 193 MB for 697k triangles of demo.obj at
  // 0.003%, OBJ text included), and so does one stopped by the cap, whose leaves at the level
  // cap keep no lookahead records (720 MB for demo.obj at an unreachable eps with a cap of
  // 2.6M triangles, whose capped attempt outputs 2.56M; it was 2.6 GB while they kept them,
  // which made this default cap run a 24 GB machine out of memory). 400 leaves room for the
  // caller's own copy, so the default cap stops with a clear shortfall well before the
  // machine runs out of memory.
  std::size_t budget = std::size_t{1} << 28;  // and far inside 32-bit indices
  const long pages = ::sysconf(_SC_PHYS_PAGES), pageSize = ::sysconf(_SC_PAGE_SIZE);
  if (pages > 0 && pageSize > 0 && bytesPerTriangle > 0)
    budget = std::min(budget, static_cast<std::size_t>(pages) / bytesPerTriangle * static_cast<std::size_t>(pageSize));
  return std::max<std::size_t>(budget, 1'000'000);
}

RefineResult AdaptiveRefiner::refine(const RefineOptions& options) const { return refine(options, nullptr); }

namespace {

/// An empty result that holds `old`'s arrays (their capacity). O(1).
RefineResult recycled(RefineResult&& old) {
  RefineResult result;
  auto keep = [](auto& to, auto& from) {
    to = std::move(from);
    to.clear();
  };
  keep(result.mesh.positions, old.mesh.positions);
  keep(result.mesh.triangles, old.mesh.triangles);
  keep(result.mesh.normals, old.mesh.normals);
  keep(result.mesh.normalIndices, old.mesh.normalIndices);
  keep(result.triangleLevel, old.triangleLevel);
  keep(result.triangleBound, old.triangleBound);
  keep(result.triangleDomain, old.triangleDomain);
  return result;
}

/// AdaptiveRefiner::refine, with `storage` lending its arrays to the result.
RefineResult refineWith(const AdaptiveRefiner::State& state, const RefineOptions& options,
                        std::vector<NodeInfo>* forest, RefineResult&& storage) {
  auto refused = [&](std::string reason) {
    RefineResult result;
    result.met = false;
    result.shortfall = Shortfall::MaxLevel;
    result.reason = std::move(reason);
    if (forest) forest->clear();
    return result;
  };
  if (!(options.eps > 0.0))  // NaN, zero or negative: nothing can be certified
    return refused("eps must be positive (or +inf with a criterion), got " + formatForMessage(options.eps));
  if (!(options.outputRounding >= 0.0 && options.outputRounding < kInfinity))
    return refused("outputRounding must be finite and >= 0, got " + formatForMessage(options.outputRounding));
  if (options.outputRounding > 0.0) {
    // The rounding r is added to every bound: refine to eps - r (rounded down, so that
    // bound <= eps' implies bound + r <= eps exactly), widen what the criterion sees, and
    // report bound + r (the smallest double above it, so it stays <= eps where met).
    const double r = options.outputRounding;
    RefineOptions inner = options;
    inner.outputRounding = 0.0;
    inner.eps = options.eps < kInfinity ? subtractDown(options.eps, r) : kInfinity;
    if (!(inner.eps > 0.0))
      return refused("the output rounding " + formatForMessage(r) + " leaves nothing of eps " +
                     formatForMessage(options.eps));
    if (options.criterion)
      inner.criterion = [r, criterion = options.criterion](const PatchBound& bound, const std::array<Vec3d, 3>& tri) {
        PatchBound moved = bound;
        for (Interval& c : moved.component) c = {roundDown(c.lo - r), roundUp(c.hi + r)};
        moved.norm = bound.norm < kInfinity ? addTightUp(bound.norm, r) : bound.norm;
        return criterion(moved, tri);
      };
    RefineResult result = refineWith(state, inner, forest, std::move(storage));
    for (double& b : result.triangleBound) b = b < kInfinity ? addTightUp(b, r) : b;
    result.maxBound = result.triangleBound.empty() ? 0.0 : result.maxBound < kInfinity ? addTightUp(result.maxBound, r) : result.maxBound;
    if (!result.reason.empty()) result.reason += " (before the output rounding " + std::to_string(r) + " is added)";
    return result;
  }
  const int requestedCap = std::clamp(options.maxLevel, 0, kMaxSupportedLevel);
  const std::size_t budget = options.maxTriangles != 0 ? options.maxTriangles : defaultTriangleBudget();
  // One refinement with level cap `cap` (the sharp steps, State::sharpLevels, count towards
  // the level; the forest lies below them). Empty when its output would exceed the budget;
  // cap 0 always gives a result (its forced splits cannot be undone).
  std::vector<NodeInfo> keptForest, attemptForest;
  // Taken from the refiner's pool and given back (also on an exception), so a renderer's
  // next call finds the memory mapped (RunBuffers).
  const auto giveBack = [&state](RunBuffers* b) { state.buffers.give(std::unique_ptr<RunBuffers>(b)); };
  const std::unique_ptr<RunBuffers, decltype(giveBack)> buffers(state.buffers.take(state.netStride).release(),
                                                                giveBack);
  auto attempt = [&](int cap) -> std::optional<RefineResult> {
    Run run(state, options, std::max(0, cap - state.sharpLevels), budget, *buffers);
    if (!run.buildForest() && cap != 0) return std::nullopt;
    RefineResult result = recycled(std::move(storage));  // the caller's arrays on the first attempt
    run.output(result, forest != nullptr ? &attemptForest : nullptr);
    if (result.mesh.triangles.size() > budget && cap != 0) return std::nullopt;
    result.levelCapUsed = cap;
    result.balanceSplits = run.balanceSplits;
    result.pieceSplits = run.pieceSplits;
    keptForest.swap(attemptForest);
    return result;
  };
  std::optional<RefineResult> best = attempt(requestedCap);
  const bool capped = !best;
  if (capped) {
    // Over the budget: find the largest cap that fits. A cap c certainly fits when
    // roots * 4^(c - sharpLevels) <= budget (a leaf at level l outputs at most 4 <= 4^(c - l)
    // triangles, crack-free pieces included; forced roots count as level 1). Start there and
    // go up while the next cap fits: the attempts that fit grow 4x per level, so the search
    // costs about 1.3x the result plus one attempt stopped at the budget, instead of one
    // budget-sized attempt per level below the requested cap.
    int cap = 0;
    const double roots = static_cast<double>(state.numFaces);
    for (int c = 1; c < requestedCap; ++c)
      if (roots * std::ldexp(1.0, 2 * std::max(1, c - state.sharpLevels)) <= static_cast<double>(budget)) cap = c;
    best = attempt(cap);
    while (!best) best = attempt(--cap);  // only if the estimate were wrong; cap 0 always returns
    for (int c = cap + 1; c < requestedCap; ++c) {
      // A leaf at the cap whose bound exceeds eps is split at the next cap, and nothing else
      // is undone there: when that alone passes the budget, the next attempt cannot fit.
      std::size_t unmetAtCap = 0;
      for (std::size_t t = 0; t < best->triangleLevel.size(); ++t)
        unmetAtCap += best->triangleLevel[t] == c - 1 && !(best->triangleBound[t] <= options.eps) ? 1 : 0;
      if (best->leaves + 3 * unmetAtCap > budget) break;
      std::optional<RefineResult> next = attempt(c);
      if (!next) break;
      best = std::move(next);
    }
  }
  RefineResult& result = *best;
  if (capped || result.mesh.triangles.size() > budget) {
    result.met = false;
    result.shortfall = Shortfall::MaxTriangles;
    result.reason = "the triangle cap " + std::to_string(budget) + " forced the level cap down to " +
                    std::to_string(result.levelCapUsed) + "; largest certified bound " + formatForMessage(result.maxBound);
  } else if (!result.met) {
    result.shortfall = Shortfall::MaxLevel;
    result.reason = "eps not met at the level cap " + std::to_string(result.levelCapUsed) +
                    "; largest certified bound " + formatForMessage(result.maxBound);
  }
  if (forest != nullptr) *forest = std::move(keptForest);
  return std::move(result);
}

}  // namespace

RefineResult AdaptiveRefiner::refine(const RefineOptions& options, std::vector<NodeInfo>* forest) const {
  return refineWith(*state_, options, forest, RefineResult{});
}

void AdaptiveRefiner::refine(const RefineOptions& options, RefineResult& result) const {
  result = refineWith(*state_, options, nullptr, std::move(result));
}

void AdaptiveRefiner::releaseBuffers() const { state_->buffers.clear(); }

Expected<RefineResult> refineMesh(std::span<const Vec3d> positions, std::span<const Triangle> triangles,
                                  const RefineOptions& options, const BuildOptions& build) {
  TriangleMesh mesh;
  mesh.positions.assign(positions.begin(), positions.end());
  mesh.triangles.assign(triangles.begin(), triangles.end());
  if (Status s = validateMesh(mesh); !s) return s.error();
  Expected<AdaptiveRefiner> refiner = AdaptiveRefiner::build(mesh, build);
  if (!refiner) return refiner.error();
  return refiner->refine(options);
}

}  // namespace loopbound::refine
