// OpenSubdiv reference: Far uniform refinement + PrimvarRefiner, Bfr limit evaluation.
#include "loopbound/verify/osd_reference.h"

#include "loopbound/render/closest_point.h"
#include "loopbound/subdiv/crease_rules.h"
#include "loopbound/subdiv/uniform.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <mutex>
#include <shared_mutex>
#include <string>
#include <unordered_set>
#include <utility>

#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#pragma GCC diagnostic ignored "-Woverloaded-virtual"
#pragma GCC diagnostic ignored "-Wcast-align"
#endif
#include <opensubdiv/bfr/refinerSurfaceFactory.h>
#include <opensubdiv/bfr/surface.h>
#include <opensubdiv/bfr/surfaceFactoryCache.h>
#include <opensubdiv/far/primvarRefiner.h>
#include <opensubdiv/far/stencilTable.h>
#include <opensubdiv/far/stencilTableFactory.h>
#include <opensubdiv/far/topologyDescriptor.h>
#include <opensubdiv/far/topologyRefinerFactory.h>
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif

namespace loopbound::verify {
namespace {

namespace Osd = OpenSubdiv;
using Osd::Far::TopologyDescriptor;
using Osd::Far::TopologyRefiner;
using RefinerFactory = Osd::Far::TopologyRefinerFactory<TopologyDescriptor>;
using ThreadSafeCache = Osd::Bfr::SurfaceFactoryCacheThreaded<std::shared_mutex, std::shared_lock<std::shared_mutex>,
                                                             std::unique_lock<std::shared_mutex>>;
using SurfaceFactory = Osd::Bfr::RefinerSurfaceFactory<ThreadSafeCache>;

/// The primvar type PrimvarRefiner interpolates (it needs Clear and AddWithWeight).
struct Point3 {
  double x = 0.0, y = 0.0, z = 0.0;
  void Clear() { x = y = z = 0.0; }
  void AddWithWeight(const Point3& p, double w) {
    x += w * p.x;
    y += w * p.y;
    z += w * p.z;
  }
  [[nodiscard]] Vec3d vec() const { return {x, y, z}; }
};

Osd::Sdc::Options schemeOptions(const SubdivisionTags& tags) {
  Osd::Sdc::Options options;
  switch (tags.interpolateBoundary) {
    case 0: options.SetVtxBoundaryInterpolation(Osd::Sdc::Options::VTX_BOUNDARY_NONE); break;
    // OpenSubdiv's shape format (regression/common/far_utils.h GetSdcOptions): 1 is
    // EDGE_AND_CORNER, 2 EDGE_ONLY.
    case 1: options.SetVtxBoundaryInterpolation(Osd::Sdc::Options::VTX_BOUNDARY_EDGE_AND_CORNER); break;
    default: options.SetVtxBoundaryInterpolation(Osd::Sdc::Options::VTX_BOUNDARY_EDGE_ONLY); break;
  }
  options.SetCreasingMethod(tags.creaseMethod == 1 ? Osd::Sdc::Options::CREASE_CHAIKIN
                                                   : Osd::Sdc::Options::CREASE_UNIFORM);
  return options;
}

}  // namespace

/// searchNearLimitPoints' second look: the mesh after kLevels Far steps and, per base face,
/// its level-kLevels faces with their corners in the base face's (u, v).
struct OsdReference::Finer {
  static constexpr int kLevels = 2;
  std::unique_ptr<OsdReference> reference;
  std::vector<std::vector<DescendantFace>> facesOf;  ///< per base face
  /// visit(fineFace, local uv, toBase) for each level-2 face of `face` holding `uv`, until it
  /// returns false.
  template <class Visit>
  void forFacesHolding(Index face, const Vec2d& uv, double tolerance, const Visit& visit) const;
};

struct OsdReference::Impl {
  std::unique_ptr<TopologyRefiner> base;  // never refined: Bfr and refineUniform share it
  std::unique_ptr<SurfaceFactory> factory;
  std::vector<double> basePositions;  // xyz per vertex, Bfr's mesh points
  std::vector<std::uint8_t> irregularVertex;  // not a regular smooth vertex (isBfrExact)
  std::vector<Triangle> triangles;
  double gregoryRegion = 0.0;  // parameter size of Bfr's corner region, 2^-approxLevel
  OsdReferenceOptions options;
  int interpolateBoundary = -1;  // the mesh's tags, for the finer mesh
  int creaseMethod = -1;
  /// Per vertex, how exactLimitPosition knows its limit point (classifyFarVertices; empty
  /// on untagged meshes: Far's level-0 vertex limit everywhere). At smooth, crease (two
  /// infinitely sharp or boundary edges) and corner vertices Far's masks are exact; not at a
  /// dart (one infinitely sharp edge: Far's Limit takes the smooth mask, which is not the
  /// limit of the dart's rules, docs/design/adaptive-creases.md: dartLimit) nor next to a
  /// semi-sharp tag (before it decays Far's level-0 "limit" is not the limit surface,
  /// subdiv/uniform.h: decayedVertexLimit).
  std::vector<std::uint8_t> farVertex;
  bool mayRefine = false;  // not itself a Finer reference
  std::once_flag finerOnce;
  std::unique_ptr<Finer> finer;  // built by OsdReference::finer()
  std::once_flag vertexLimitOnce;
  std::vector<Vec3d> vertexLimit;  // Far's exact limit of every base vertex (exactLimitPosition)
  /// The largest finite sharpness of the tags (0 if none): after its ceiling in Far steps
  /// every semi-sharp tag has decayed, and a vertex's limit is Far's vertex limit at that
  /// level wherever it is kExact there (decayedVertexLimit).
  float maxFiniteSharpness = 0.0f;
  std::once_flag decayedOnce;
  std::vector<std::uint8_t> decayedExact;  // per base vertex: decayedLimit is its limit
  std::vector<Vec3d> decayedLimit;
  std::once_flag dartOnce;
  std::vector<std::uint8_t> dartKnown;  // per base vertex: dartLimits holds its limit
  std::vector<Vec3d> dartLimits;
};

std::size_t dyadicGridSize(int level) {
  const std::size_t n = std::size_t{1} << level;
  return (n + 1) * (n + 2) / 2;
}

std::vector<Vec2d> dyadicGridCoords(int level) {
  const int n = 1 << level;
  std::vector<Vec2d> uv;
  uv.reserve(dyadicGridSize(level));
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n - j; ++i) uv.emplace_back(static_cast<double>(i) / n, static_cast<double>(j) / n);
  return uv;
}

/// Per vertex of a tagged mesh, how its limit point is known (OsdReference::Impl::farVertex):
/// kExact where Far's vertex limit is the limit surface (no semi-sharp tag on the vertex or
/// its edges, and a corner or not exactly one infinitely sharp or boundary edge); kDart at
/// one such edge and no semi-sharp tag (Far's Limit takes the smooth mask there, which is
/// not the limit of the dart's rules: dartLimit); kSemiSharp next to a semi-sharp tag
/// (decayedVertexLimit). O(V + F).
enum FarVertex : std::uint8_t { kExact, kDart, kSemiSharp };
std::vector<std::uint8_t> classifyFarVertices(const TriangleMesh& mesh) {
  const std::size_t numVertices = mesh.positions.size();
  auto key = [](Index a, Index b) { return (static_cast<std::uint64_t>(a) << 32) | b; };
  std::unordered_set<std::uint64_t> directed;
  for (const Triangle& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) directed.insert(key(t[k], t[(k + 1) % 3]));
  // Sharp edges per vertex: the infinitely sharp tags (each edge once) and the boundary.
  std::vector<int> sharpEdges(numVertices, 0);
  std::vector<std::uint8_t> semiSharp(numVertices, 0), corner(numVertices, 0);
  std::unordered_set<std::uint64_t> tagged;
  for (const EdgeSharpness& c : mesh.tags.creases) {
    if (c.v0 >= numVertices || c.v1 >= numVertices || c.sharpness <= 0.0f) continue;
    if (!tagged.insert(key(std::min(c.v0, c.v1), std::max(c.v0, c.v1))).second) continue;
    for (Index v : {c.v0, c.v1}) {
      if (loop::isInfinite(c.sharpness)) ++sharpEdges[v];
      else semiSharp[v] = 1;
    }
  }
  for (const Triangle& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) {
      const Index a = t[k], b = t[(k + 1) % 3];
      if (!directed.count(key(b, a)) && !tagged.count(key(std::min(a, b), std::max(a, b))))
        ++sharpEdges[a], ++sharpEdges[b];  // a boundary edge, seen once (from its only face)
    }
  for (const VertexSharpness& c : mesh.tags.corners) {
    if (c.vertex >= numVertices || c.sharpness <= 0.0f) continue;
    if (loop::isInfinite(c.sharpness)) corner[c.vertex] = 1;
    else semiSharp[c.vertex] = 1;
  }
  std::vector<std::uint8_t> kind(numVertices);
  for (std::size_t v = 0; v < numVertices; ++v)
    kind[v] = semiSharp[v] ? kSemiSharp : corner[v] || sharpEdges[v] != 1 ? kExact : kDart;
  return kind;
}

namespace {
/// Per vertex of a Far level, whether Far's vertex limit there is the limit surface
/// (OsdUniformResult::limitExact): no finite sharpness left on the vertex or its edges, and
/// not a dart. classifyFarVertices's rule, on Far's own tags of the level. O(V + E).
std::vector<std::uint8_t> farLimitExact(const Osd::Far::TopologyLevel& level) {
  std::vector<std::uint8_t> exact(static_cast<std::size_t>(level.GetNumVertices()), 1);
  for (int v = 0; v < level.GetNumVertices(); ++v) {
    const float vertexSharpness = level.GetVertexSharpness(v);
    bool semiSharp = vertexSharpness > 0.0f && !loop::isInfinite(vertexSharpness);
    int sharpEdges = 0;
    for (const int e : level.GetVertexEdges(v)) {
      const float sharpness = level.GetEdgeSharpness(e);
      semiSharp = semiSharp || (sharpness > 0.0f && !loop::isInfinite(sharpness) && !level.IsEdgeBoundary(e));
      sharpEdges += level.IsEdgeBoundary(e) || loop::isInfinite(sharpness) ? 1 : 0;
    }
    const bool dart = sharpEdges == 1 && !loop::isInfinite(vertexSharpness);
    exact[static_cast<std::size_t>(v)] = semiSharp || dart ? 0 : 1;
  }
  return exact;
}
}  // namespace

OsdReference::OsdReference(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
OsdReference::OsdReference(OsdReference&&) noexcept = default;
OsdReference& OsdReference::operator=(OsdReference&&) noexcept = default;
OsdReference::~OsdReference() = default;

Expected<OsdReference> OsdReference::build(const TriangleMesh& mesh, const OsdReferenceOptions& options) {
  const std::size_t numVertices = mesh.positions.size(), numFaces = mesh.triangles.size();
  if (numFaces == 0) return InputError{mesh.sourceName, "", "the mesh has no faces"};
  std::vector<int> vertsPerFace(numFaces, 3);
  std::vector<Osd::Far::Index> faceVerts;
  faceVerts.reserve(3 * numFaces);
  for (const Triangle& t : mesh.triangles)
    for (Index v : t) faceVerts.push_back(static_cast<Osd::Far::Index>(v));
  std::vector<Osd::Far::Index> creasePairs, cornerVerts;
  std::vector<float> creaseWeights, cornerWeights;
  for (const EdgeSharpness& c : mesh.tags.creases) {
    creasePairs.push_back(static_cast<Osd::Far::Index>(c.v0));
    creasePairs.push_back(static_cast<Osd::Far::Index>(c.v1));
    creaseWeights.push_back(c.sharpness);
  }
  for (const VertexSharpness& c : mesh.tags.corners) {
    cornerVerts.push_back(static_cast<Osd::Far::Index>(c.vertex));
    cornerWeights.push_back(c.sharpness);
  }

  TopologyDescriptor desc;
  desc.numVertices = static_cast<int>(numVertices);
  desc.numFaces = static_cast<int>(numFaces);
  desc.numVertsPerFace = vertsPerFace.data();
  desc.vertIndicesPerFace = faceVerts.data();
  desc.numCreases = static_cast<int>(creaseWeights.size());
  desc.creaseVertexIndexPairs = creasePairs.data();
  desc.creaseWeights = creaseWeights.data();
  desc.numCorners = static_cast<int>(cornerWeights.size());
  desc.cornerVertexIndices = cornerVerts.data();
  desc.cornerWeights = cornerWeights.data();

  auto impl = std::make_unique<Impl>();
  RefinerFactory::Options factoryOptions(Osd::Sdc::SCHEME_LOOP, schemeOptions(mesh.tags));
  factoryOptions.validateFullTopology = false;
  impl->base.reset(RefinerFactory::Create(desc, factoryOptions));
  if (!impl->base) return InputError{mesh.sourceName, "", "OpenSubdiv rejected the mesh topology"};

  SurfaceFactory::Options surfaceOptions;
  surfaceOptions.SetApproxLevelSmooth(options.bfrApproxLevelSmooth);
  surfaceOptions.SetApproxLevelSharp(options.bfrApproxLevelSharp);
  impl->factory = std::make_unique<SurfaceFactory>(*impl->base, surfaceOptions);
  impl->basePositions.reserve(3 * numVertices);
  for (const Vec3d& p : mesh.positions) {
    impl->basePositions.push_back(p.x);
    impl->basePositions.push_back(p.y);
    impl->basePositions.push_back(p.z);
  }
  // Regular smooth vertex: six faces, not on the boundary (an edge without its reverse), no tag.
  std::vector<int> faces(numVertices, 0);
  std::unordered_set<std::uint64_t> directed;
  auto key = [](Index a, Index b) { return (static_cast<std::uint64_t>(a) << 32) | b; };
  for (const Triangle& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) {
      ++faces[t[k]];
      directed.insert(key(t[k], t[(k + 1) % 3]));
    }
  impl->irregularVertex.resize(numVertices);
  for (std::size_t v = 0; v < numVertices; ++v) impl->irregularVertex[v] = faces[v] != 6;
  for (const Triangle& t : mesh.triangles)
    for (int k = 0; k < 3; ++k)
      if (!directed.count(key(t[(k + 1) % 3], t[k]))) impl->irregularVertex[t[k]] = impl->irregularVertex[t[(k + 1) % 3]] = 1;
  for (const EdgeSharpness& c : mesh.tags.creases)
    for (Index v : {c.v0, c.v1})
      if (v < numVertices && c.sharpness > 0.0f) impl->irregularVertex[v] = 1;
  for (const VertexSharpness& c : mesh.tags.corners)
    if (c.vertex < numVertices && c.sharpness > 0.0f) impl->irregularVertex[c.vertex] = 1;
  impl->triangles = mesh.triangles;
  impl->gregoryRegion = std::ldexp(1.0, -std::min(options.bfrApproxLevelSmooth, options.bfrApproxLevelSharp));
  impl->options = options;
  impl->interpolateBoundary = mesh.tags.interpolateBoundary;
  impl->creaseMethod = mesh.tags.creaseMethod;
  if (!mesh.tags.empty()) {
    impl->farVertex = classifyFarVertices(mesh);
    impl->maxFiniteSharpness = subdiv::largestFiniteSharpness(mesh.tags);
  }
  impl->mayRefine = true;
  return OsdReference(std::move(impl));
}

const OsdReference::Finer* OsdReference::finer() const {
  if (!impl_->mayRefine) return nullptr;
  std::call_once(impl_->finerOnce, [this] {
    OsdUniformOptions uniform;
    uniform.levels = Finer::kLevels;
    uniform.limit = false;
    uniform.descendantFaces = true;
    uniform.sharpnessTags = true;  // so that the finer mesh subdivides on as the input did
    OsdUniformResult refined = refineUniform(uniform);
    Expected<OsdReference> reference = build(refined.levels[Finer::kLevels].mesh, impl_->options);
    if (!reference) return;  // Far's own refinement: does not happen; then no second look
    auto finer = std::make_unique<Finer>();
    finer->reference = std::make_unique<OsdReference>(std::move(*reference));
    finer->reference->impl_->mayRefine = false;
    finer->facesOf = std::move(refined.descendantFaces);
    impl_->finer = std::move(finer);
  });
  return impl_->finer.get();
}

/// The level-2 faces of base face `face` that hold its point `uv`, with uv in each one's own
/// (u, v) (exact: their corners are dyadic); `tolerance` widens "holds" on their sides.
template <class Visit>
void OsdReference::Finer::forFacesHolding(Index face, const Vec2d& uv, double tolerance, const Visit& visit) const {
  constexpr double kScale = 1.0 / (1 << kLevels);
  for (const DescendantFace& d : facesOf[face]) {
    const Vec2d c0 = kScale * Vec2d(d.ij[0][0], d.ij[0][1]);
    const Vec2d e1 = kScale * Vec2d(d.ij[1][0], d.ij[1][1]) - c0, e2 = kScale * Vec2d(d.ij[2][0], d.ij[2][1]) - c0;
    const Vec2d r = uv - c0;
    const double det = e1.x * e2.y - e1.y * e2.x;
    const Vec2d local((r.x * e2.y - r.y * e2.x) / det, (e1.x * r.y - e1.y * r.x) / det);
    if (local.x < -tolerance || local.y < -tolerance || local.x + local.y > 1.0 + tolerance) continue;
    // Back from the face's (u, v) to the base face's.
    auto toBase = [c0, e1, e2](const Vec2d& w) { return c0 + w.x * e1 + w.y * e2; };
    if (!visit(d.face, local, toBase)) return;
  }
}

bool OsdReference::isBfrExact(Index face, double u, double v) const {
  LOOPBOUND_CHECK(face < impl_->triangles.size());
  const Triangle& t = impl_->triangles[face];
  const double weight[3] = {1.0 - u - v, u, v};  // barycentric weight of corner a0, a1, a2
  for (int k = 0; k < 3; ++k)
    if (impl_->irregularVertex[t[k]] && weight[k] > 1.0 - impl_->gregoryRegion) return false;
  return true;
}

std::size_t OsdReference::numBaseFaces() const {
  return static_cast<std::size_t>(impl_->base->GetLevel(0).GetNumFaces());
}
std::size_t OsdReference::numBaseVertices() const {
  return static_cast<std::size_t>(impl_->base->GetLevel(0).GetNumVertices());
}

OsdUniformResult OsdReference::refineUniform(const OsdUniformOptions& options) const {
  LOOPBOUND_CHECK(options.levels >= 0 && options.levels <= kBfrMaxApproxLevel);
  std::unique_ptr<TopologyRefiner> refiner(RefinerFactory::Create(*impl_->base));
  LOOPBOUND_CHECK(refiner != nullptr);
  TopologyRefiner::UniformOptions uniformOptions(options.levels);
  uniformOptions.fullTopologyInLastLevel = true;  // Limit and FindEdge need it
  refiner->RefineUniform(uniformOptions);

  OsdUniformResult result;
  result.levels.resize(options.levels + 1);
  std::vector<std::vector<Point3>> points(options.levels + 1);
  points[0].resize(numBaseVertices());
  for (std::size_t v = 0; v < points[0].size(); ++v)
    points[0][v] = {impl_->basePositions[3 * v], impl_->basePositions[3 * v + 1], impl_->basePositions[3 * v + 2]};
  Osd::Far::PrimvarRefinerReal<double> primvar(*refiner);
  for (int l = 1; l <= options.levels; ++l) {
    points[l].resize(refiner->GetLevel(l).GetNumVertices());
    Point3* dst = points[l].data();
    primvar.Interpolate(l, points[l - 1].data(), dst);
  }
  for (int l = 0; l <= options.levels; ++l) {
    const Osd::Far::TopologyLevel& level = refiner->GetLevel(l);
    OsdLevel& out = result.levels[l];
    out.mesh.positions.reserve(points[l].size());
    for (const Point3& p : points[l]) out.mesh.positions.push_back(p.vec());
    out.mesh.triangles.resize(level.GetNumFaces());
    for (int f = 0; f < level.GetNumFaces(); ++f) {
      const auto fv = level.GetFaceVertices(f);
      LOOPBOUND_CHECK(fv.size() == 3);
      out.mesh.triangles[f] = {static_cast<Index>(fv[0]), static_cast<Index>(fv[1]), static_cast<Index>(fv[2])};
    }
    if (options.sharpnessTags) {
      out.mesh.tags.interpolateBoundary = impl_->interpolateBoundary;
      out.mesh.tags.creaseMethod = impl_->creaseMethod;
      for (int e = 0; e < level.GetNumEdges(); ++e) {
        const float sharpness = level.GetEdgeSharpness(e);
        if (!(sharpness > 0.0f)) continue;
        const auto ev = level.GetEdgeVertices(e);
        out.mesh.tags.creases.push_back({static_cast<Index>(ev[0]), static_cast<Index>(ev[1]), sharpness});
      }
      for (int v = 0; v < level.GetNumVertices(); ++v) {
        const float sharpness = level.GetVertexSharpness(v);
        if (sharpness > 0.0f) out.mesh.tags.corners.push_back({static_cast<Index>(v), sharpness});
      }
    }
    if (l == 0) continue;
    const Osd::Far::TopologyLevel& parent = refiner->GetLevel(l - 1);
    out.vertexChildVertex.resize(parent.GetNumVertices());
    for (int v = 0; v < parent.GetNumVertices(); ++v)
      out.vertexChildVertex[v] = static_cast<Index>(parent.GetVertexChildVertex(v));
    out.edgeVertices.resize(parent.GetNumEdges());
    out.edgeChildVertex.resize(parent.GetNumEdges());
    for (int e = 0; e < parent.GetNumEdges(); ++e) {
      const auto ev = parent.GetEdgeVertices(e);
      out.edgeVertices[e] = {static_cast<Index>(ev[0]), static_cast<Index>(ev[1])};
      out.edgeChildVertex[e] = static_cast<Index>(parent.GetEdgeChildVertex(e));
    }
    out.faceChildFaces.resize(parent.GetNumFaces());
    for (int f = 0; f < parent.GetNumFaces(); ++f) {
      const auto cf = parent.GetFaceChildFaces(f);
      LOOPBOUND_CHECK(cf.size() == 4);
      for (int k = 0; k < 4; ++k) out.faceChildFaces[f][k] = static_cast<Index>(cf[k]);
    }
  }

  const std::vector<Point3>& last = points[options.levels];
  if (options.limit || options.limitNormals) {
    std::vector<Point3> limit(last.size()), tan1, tan2;
    if (options.limitNormals) {
      tan1.resize(last.size());
      tan2.resize(last.size());
      Point3 *pos = limit.data(), *t1 = tan1.data(), *t2 = tan2.data();
      primvar.Limit(last.data(), pos, t1, t2);
      result.limitNormals.resize(last.size());
      for (std::size_t v = 0; v < last.size(); ++v) {
        const Vec3d n = glm::cross(tan1[v].vec(), tan2[v].vec());
        const double length = glm::length(n);
        result.limitNormals[v] = length > 0.0 ? n / length : Vec3d(0.0);
      }
    } else {
      Point3* pos = limit.data();
      primvar.Limit(last.data(), pos);
    }
    if (options.limit) {
      result.limitPositions.reserve(last.size());
      for (const Point3& p : limit) result.limitPositions.push_back(p.vec());
      result.limitExact = farLimitExact(refiner->GetLevel(options.levels));
    }
  }

  if (options.dyadicGrid || options.descendantFaces) {
    // Follow each base face down the hierarchy, carrying the integer grid coordinates
    // (i, j) in units of 2^-L of every vertex of every descendant face: a child of a vertex
    // keeps them, the child of an edge gets the midpoint.
    const int n = 1 << options.levels;
    const std::size_t numFaces = numBaseFaces();
    std::vector<std::vector<DescendantFace>> descendants(numFaces);
    std::vector<DescendantFace> next;
    for (std::size_t f0 = 0; f0 < numFaces; ++f0) {
      std::vector<DescendantFace>& current = descendants[f0];
      current.assign(1, DescendantFace{static_cast<Index>(f0), {{{0, 0}, {n, 0}, {0, n}}}});
      for (int l = 0; l < options.levels; ++l) {
        const Osd::Far::TopologyLevel& parent = refiner->GetLevel(l);
        const Osd::Far::TopologyLevel& child = refiner->GetLevel(l + 1);
        next.clear();
        for (const DescendantFace& fc : current) {
          const auto fv = parent.GetFaceVertices(static_cast<int>(fc.face));
          // The six child vertices of this face with their coordinates.
          std::array<std::pair<int, std::array<int, 2>>, 6> known;
          for (int k = 0; k < 3; ++k) {
            known[k] = {parent.GetVertexChildVertex(fv[k]), fc.ij[k]};
            const int e = parent.FindEdge(fv[k], fv[(k + 1) % 3]);
            const auto& a = fc.ij[k];
            const auto& b = fc.ij[(k + 1) % 3];
            known[3 + k] = {parent.GetEdgeChildVertex(e), {(a[0] + b[0]) / 2, (a[1] + b[1]) / 2}};
          }
          for (int cf : parent.GetFaceChildFaces(static_cast<int>(fc.face))) {
            DescendantFace childCoords{static_cast<Index>(cf), {}};
            const auto cv = child.GetFaceVertices(cf);
            for (int k = 0; k < 3; ++k) {
              const auto it = std::find_if(known.begin(), known.end(),
                                           [&](const auto& entry) { return entry.first == cv[k]; });
              LOOPBOUND_CHECK(it != known.end());
              childCoords.ij[k] = it->second;
            }
            next.push_back(childCoords);
          }
        }
        std::swap(current, next);
      }
    }
    if (options.dyadicGrid) {
      const std::size_t gridSize = dyadicGridSize(options.levels);
      result.dyadicGridVertices.assign(numFaces * gridSize, kInvalidIndex);
      for (std::size_t f0 = 0; f0 < numFaces; ++f0) {
        for (const DescendantFace& fc : descendants[f0]) {
          const auto fv = refiner->GetLevel(options.levels).GetFaceVertices(static_cast<int>(fc.face));
          for (int k = 0; k < 3; ++k) {
            const int i = fc.ij[k][0], j = fc.ij[k][1];
            // Index of (i, j) in dyadicGridCoords order: rows j' < j hold (N + 1 - j') points.
            const std::size_t row = static_cast<std::size_t>(j) * (n + 1) - static_cast<std::size_t>(j) * (j - 1) / 2;
            result.dyadicGridVertices[f0 * gridSize + row + i] = static_cast<Index>(fv[k]);
          }
        }
      }
    }
    if (options.descendantFaces) result.descendantFaces = std::move(descendants);
  }
  return result;
}

LimitSample OsdReference::evaluate(Index face, double u, double v) const {
  const Vec2d uv(u, v);
  LimitSample sample;
  const bool ok = sampleFace(face, std::span<const Vec2d>(&uv, 1), std::span<LimitSample>(&sample, 1));
  LOOPBOUND_CHECK(ok);
  return sample;
}

namespace {
/// One base face's Bfr surface with its patch points prepared: evaluate() many times.
struct FaceSurface {
  Osd::Bfr::Surface<double> surface;
  std::vector<double> patchPoints;
  Osd::Bfr::Surface<double>::PointDescriptor xyz{3};
  /// False if Bfr has no limit surface for the face.
  bool init(const SurfaceFactory& factory, const std::vector<double>& basePositions, Index face) {
    if (!factory.InitVertexSurface<double>(static_cast<Osd::Far::Index>(face), &surface)) return false;
    if (!surface.IsValid()) return false;
    patchPoints.resize(3 * static_cast<std::size_t>(surface.GetNumPatchPoints()));
    surface.PreparePatchPoints(basePositions.data(), xyz, patchPoints.data(), xyz);
    return true;
  }
  LimitSample evaluate(const Vec2d& uv) const {
    const double st[2] = {uv.x, uv.y};
    double p[3], du[3], dv[3];
    surface.Evaluate(st, patchPoints.data(), xyz, p, du, dv);
    return {{p[0], p[1], p[2]}, {du[0], du[1], du[2]}, {dv[0], dv[1], dv[2]}};
  }
};
}  // namespace

bool OsdReference::sampleFace(Index face, std::span<const Vec2d> uv, std::span<LimitSample> out) const {
  LOOPBOUND_CHECK(face < numBaseFaces() && uv.size() == out.size());
  FaceSurface surface;
  if (!surface.init(*impl_->factory, impl_->basePositions, face)) return false;
  for (std::size_t i = 0; i < uv.size(); ++i) out[i] = surface.evaluate(uv[i]);
  return true;
}

bool OsdReference::dartLimit(Index vertex, Vec3d& out) const {
  std::call_once(impl_->dartOnce, [this] {
    impl_->dartKnown.assign(numBaseVertices(), 0);
    impl_->dartLimits.assign(numBaseVertices(), Vec3d(0.0));
    // One Far step, and Far's stencils of the level-1 points in terms of level 0.
    std::unique_ptr<TopologyRefiner> refiner(RefinerFactory::Create(*impl_->base));
    LOOPBOUND_CHECK(refiner != nullptr);
    TopologyRefiner::UniformOptions uniformOptions(1);
    uniformOptions.fullTopologyInLastLevel = true;
    refiner->RefineUniform(uniformOptions);
    Osd::Far::StencilTableFactoryReal<double>::Options stencilOptions;
    stencilOptions.maxLevel = 1;
    stencilOptions.generateIntermediateLevels = false;
    stencilOptions.generateOffsets = true;
    std::unique_ptr<const Osd::Far::StencilTableReal<double>> stencils(
        Osd::Far::StencilTableFactoryReal<double>::Create(*refiner, stencilOptions));
    LOOPBOUND_CHECK(stencils != nullptr);
    const Osd::Far::TopologyLevel& level0 = refiner->GetLevel(0);
    for (std::size_t v = 0; v < numBaseVertices(); ++v) {
      if (impl_->farVertex[v] != kDart) continue;
      // The ring: the dart and its neighbours; after a step, the dart's child and its
      // edges' children, the same ring one level finer under the same rules (the sharp edge
      // stays infinitely sharp). S[i][j]: weight of ring point j in level-1 ring point i.
      const auto edges = level0.GetVertexEdges(static_cast<int>(v));
      const std::size_t n = edges.size();
      std::vector<int> ring{static_cast<int>(v)}, fine{level0.GetVertexChildVertex(static_cast<int>(v))};
      for (int e : edges) {
        const auto ev = level0.GetEdgeVertices(e);
        ring.push_back(ev[0] == static_cast<int>(v) ? ev[1] : ev[0]);
        fine.push_back(level0.GetEdgeChildVertex(e));
      }
      std::vector<double> matrix((n + 1) * (n + 1), 0.0);
      bool closed = true;
      for (std::size_t i = 0; i <= n && closed; ++i) {
        const auto stencil = stencils->GetStencil(fine[i]);  // level-1 vertex numbers
        for (int k = 0; k < stencil.GetSize(); ++k) {
          const auto at = std::find(ring.begin(), ring.end(), stencil.GetVertexIndices()[k]);
          if (at == ring.end()) {
            closed = false;  // a point outside the ring: not the dart's rules alone
            break;
          }
          matrix[i * (n + 1) + static_cast<std::size_t>(at - ring.begin())] += stencil.GetWeights()[k];
        }
      }
      if (!closed) continue;
      // The limit mask: the dart's weights over the ring after k steps, w_k = e_0 S^k, tend
      // to the dominant left eigenvector (eigenvalue 1, the others below 1 in magnitude);
      // iterated until no weight changes by more than 1e-17.
      std::vector<double> w(n + 1, 0.0), next(n + 1);
      w[0] = 1.0;
      bool converged = false;
      for (int step = 0; step < 10000 && !converged; ++step) {
        for (std::size_t j = 0; j <= n; ++j) {
          double sum = 0.0;
          for (std::size_t i = 0; i <= n; ++i) sum += w[i] * matrix[i * (n + 1) + j];
          next[j] = sum;
        }
        double change = 0.0;
        for (std::size_t j = 0; j <= n; ++j) change = std::max(change, std::fabs(next[j] - w[j]));
        w.swap(next);
        converged = change <= 1e-17;
      }
      if (!converged) continue;
      Vec3d limit(0.0);
      for (std::size_t j = 0; j <= n; ++j) {
        const std::size_t r = static_cast<std::size_t>(ring[j]);
        limit += w[j] * Vec3d(impl_->basePositions[3 * r], impl_->basePositions[3 * r + 1], impl_->basePositions[3 * r + 2]);
      }
      impl_->dartKnown[v] = 1;
      impl_->dartLimits[v] = limit;
    }
  });
  if (!impl_->dartKnown[vertex]) return false;
  out = impl_->dartLimits[vertex];
  return true;
}

bool OsdReference::decayedVertexLimit(Index vertex, Vec3d& out) const {
  std::call_once(impl_->decayedOnce, [this] {
    // Far steps until every semi-sharp tag is 0 (sharpness decays by one per step, also
    // with Chaikin's averaging), within a budget of four million faces.
    const int levels = static_cast<int>(std::ceil(impl_->maxFiniteSharpness));
    constexpr std::size_t kMaxFaces = std::size_t{1} << 22;
    if (levels == 0 || levels > kBfrMaxApproxLevel || (numBaseFaces() << (2 * levels)) > kMaxFaces) return;
    OsdUniformOptions uniform;
    uniform.levels = levels;
    uniform.limit = true;
    uniform.sharpnessTags = true;
    const OsdUniformResult refined = refineUniform(uniform);
    const std::vector<std::uint8_t> kindThere = classifyFarVertices(refined.levels[levels].mesh);
    impl_->decayedExact.assign(numBaseVertices(), 0);
    impl_->decayedLimit.assign(numBaseVertices(), Vec3d(0.0));
    for (std::size_t v = 0; v < numBaseVertices(); ++v) {
      Index child = static_cast<Index>(v);
      for (int l = 1; l <= levels && child != kInvalidIndex; ++l) child = refined.levels[l].vertexChildVertex[child];
      if (child == kInvalidIndex || kindThere[child] != kExact) continue;
      impl_->decayedExact[v] = 1;
      impl_->decayedLimit[v] = refined.limitPositions[child];
    }
  });
  if (impl_->decayedExact.empty() || !impl_->decayedExact[vertex]) return false;
  out = impl_->decayedLimit[vertex];
  return true;
}

bool OsdReference::exactLimitPosition(Index face, const Vec2d& uv, Vec3d& out) const {
  LOOPBOUND_CHECK(face < numBaseFaces());
  // At a corner: the vertex's own limit (Far's limit mask, exact), also where Bfr is not;
  // at darts and semi-sharp tags as Impl::farVertex says.
  const std::array<Vec2d, 3> cornerParam{Vec2d(0.0, 0.0), Vec2d(1.0, 0.0), Vec2d(0.0, 1.0)};
  for (int k = 0; k < 3; ++k) {
    if (uv != cornerParam[k]) continue;
    const Index vertex = impl_->triangles[face][k];
    if (!impl_->farVertex.empty() && impl_->farVertex[vertex] != kExact) {
      const bool known = impl_->farVertex[vertex] == kDart ? dartLimit(vertex, out) : decayedVertexLimit(vertex, out);
      if (!known) break;
      return true;
    }
    std::call_once(impl_->vertexLimitOnce, [this] {
      OsdUniformOptions level0;
      level0.levels = 0;
      level0.limit = true;
      impl_->vertexLimit = refineUniform(level0).limitPositions;
    });
    out = impl_->vertexLimit[vertex];
    return true;
  }
  if (isBfrExact(face, uv.x, uv.y)) {
    LimitSample sample;
    if (!sampleFace(face, std::span<const Vec2d>(&uv, 1), std::span<LimitSample>(&sample, 1))) return false;
    out = sample.position;
    return true;
  }
  const Finer* look = finer();
  if (look == nullptr) return false;
  bool exact = false;
  look->forFacesHolding(face, uv, 0.0, [&](Index fineFace, const Vec2d& local, const auto&) {
    LimitSample sample;
    exact = look->reference->isBfrExact(fineFace, local.x, local.y) &&
            look->reference->sampleFace(fineFace, std::span<const Vec2d>(&local, 1), std::span<LimitSample>(&sample, 1));
    if (exact) out = sample.position;
    return false;  // the first face holding the point decides
  });
  return exact;
}

bool OsdReference::searchNearLimitPoints(Index face, std::span<const NearPointQuery> queries,
                                         std::span<NearLimitPoint> out, int iterations) const {
  LOOPBOUND_CHECK(face < numBaseFaces() && queries.size() == out.size());
  FaceSurface surface;
  if (!surface.init(*impl_->factory, impl_->basePositions, face)) return false;
  for (std::size_t q = 0; q < queries.size(); ++q) {
    const NearPointQuery& query = queries[q];
    const std::array<Vec2d, 3>& domain = query.domain;
    // The parameter point of the domain nearest to uv (the 2-d closest point, in the plane z = 0).
    auto intoDomain = [&](const Vec2d& uv) {
      const Vec3d c = render::closestPointOnTriangle(Vec3d(uv, 0.0), Vec3d(domain[0], 0.0), Vec3d(domain[1], 0.0),
                                                     Vec3d(domain[2], 0.0));
      return Vec2d(c.x, c.y);
    };
    const double size = std::max({glm::length(domain[1] - domain[0]), glm::length(domain[2] - domain[1]),
                                  glm::length(domain[0] - domain[2])});
    // One descent from `start`: Gauss-Newton steps (J^T J delta = J^T r), and along each
    // side of the domain the point lies on (where the projection of the full step would
    // stall: the nearest point is often across that side, the paired one on it), with
    // backtracking; the nearest point met.
    auto descend = [&](const Vec2d& start) {
      NearLimitPoint best;
      Vec3d du(0.0), dv(0.0);
      auto tryPoint = [&](const Vec2d& uv) {  // evaluates; true (and the derivatives) if nearer
        const LimitSample sample = surface.evaluate(uv);
        const double distance = glm::length(sample.position - query.target);
        if (!(distance < best.distance)) return false;
        best = {uv, sample.position, distance, false};
        du = sample.du;
        dv = sample.dv;
        return true;
      };
      tryPoint(start);
      for (int step = 0; step < iterations && best.distance > 0.0; ++step) {
        const Vec3d r = query.target - best.position;
        std::array<Vec2d, 4> delta{};
        int numDeltas = 0;
        const double a = glm::dot(du, du), b = glm::dot(du, dv), c = glm::dot(dv, dv);
        const double det = a * c - b * b;
        const double ru = glm::dot(du, r), rv = glm::dot(dv, r);
        for (int k = 0; k < 3; ++k) {
          const Vec2d from = domain[k], along = domain[(k + 1) % 3] - domain[k];
          const Vec2d offset = best.uv - from;
          const double cross = along.x * offset.y - along.y * offset.x;
          if (!(std::fabs(cross) <= 1e-12 * size * size)) continue;  // not on side k
          const Vec3d g = along.x * du + along.y * dv;  // derivative along the side
          const double gg = glm::dot(g, g);
          if (gg > 0.0) delta[numDeltas++] = (glm::dot(g, r) / gg) * along;
        }
        // Tried after the side steps: from a side, the full step mostly leaves the domain.
        if (det > 0.0) delta[numDeltas++] = Vec2d(c * ru - b * rv, a * rv - b * ru) / det;
        const Vec2d from = best.uv;
        bool improved = false;
        for (int d = 0; d < numDeltas; ++d) {
          for (double t = 1.0; t >= 0.125 && !improved; t *= 0.5) {
            const Vec2d next = intoDomain(from + t * delta[d]);
            if (next != from) improved = tryPoint(next);
          }
        }
        if (!improved) break;
      }
      return best;
    };
    // Starts: the given point and the four nearest points of a barycentric grid of the
    // domain (16 intervals per side), so that a descent does not only begin in the basin of
    // a farther local minimum (they occur along the sides near high-valence vertices and on
    // bumpy surfaces: a single start missed the bound on a jittered spot_quadrangulated).
    constexpr int kGrid = 16;
    std::array<std::pair<double, Vec2d>, 4> nearest;
    nearest.fill({kInfinity, Vec2d(0.0)});
    for (int i = 0; i <= kGrid; ++i)
      for (int j = 0; i + j <= kGrid; ++j) {
        const Vec2d uv = domain[0] + (double(i) / kGrid) * (domain[1] - domain[0]) + (double(j) / kGrid) * (domain[2] - domain[0]);
        const double distance = glm::length(surface.evaluate(uv).position - query.target);
        if (!(distance < nearest.back().first)) continue;
        nearest.back() = {distance, uv};
        std::sort(nearest.begin(), nearest.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
      }
    NearLimitPoint best = descend(intoDomain(query.start));
    for (const auto& [distance, uv] : nearest) {
      if (distance == kInfinity) continue;
      const NearLimitPoint found = descend(uv);
      if (found.distance < best.distance) best = found;
    }
    best.exact = isBfrExact(face, best.uv.x, best.uv.y);
    if (!best.exact) {
      // In a Gregory corner: look again on the finer mesh, in the faces holding that point.
      if (const Finer* look = finer()) {
        const Vec2d from = best.uv;  // the search's point, found in every face holding it
        look->forFacesHolding(face, from, 1e-12, [&](Index fineFace, const Vec2d& local, const auto& toBase) {
          const NearPointQuery again{{Vec2d(0.0, 0.0), Vec2d(1.0, 0.0), Vec2d(0.0, 1.0)},
                                     glm::clamp(local, Vec2d(0.0), Vec2d(1.0)), query.target};
          NearLimitPoint found;
          if (look->reference->searchNearLimitPoints(fineFace, std::span<const NearPointQuery>(&again, 1),
                                                     std::span<NearLimitPoint>(&found, 1), iterations) &&
              found.exact && (!best.exact || found.distance < best.distance))
            best = {toBase(found.uv), found.position, found.distance, true};
          return true;
        });
      }
    }
    if (!best.exact) {
      // Still inexact: the point met itself, exactly where that is known (exactLimitPosition:
      // at a base corner Far's vertex limit). The search often ends on an extraordinary
      // corner of the face (the domain's corner, projected onto), where the finer mesh's
      // faces have that corner too: on a thin output triangle of a face with two such
      // corners, the nearest limit point of a sample was the corner vertex, 0.39 of the way
      // to the bound, and the check counted a violation (koala.obj at 0.2%).
      if (Vec3d position(0.0); exactLimitPosition(face, best.uv, position))
        best = {best.uv, position, glm::length(position - query.target), true};
    }
    out[q] = best;
  }
  return true;
}

}  // namespace loopbound::verify
