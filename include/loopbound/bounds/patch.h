// Patches with at most one extraordinary corner (Wu & Peters Sec. 2, Fig. 3): their control
// nets, extraction from a mesh, per-valence child stencils, corner limits.
//
// Canonical order of a net: tables.h. Child convention (used by the quadtree too): for a
// triangle with corners (a0, a1, a2) and edge midpoints m01, m12, m20,
//   child 0 = (a0, m01, m20), child 1 = (m01, a1, m12), child 2 = (m20, m12, a2),
//   child 3 = (m12, m20, m01);
// so children k and k+1 touch side k (the edge a_k -> a_{k+1}), and child k < 3 keeps a_k at
// its own position k (paper Fig. 5). `rotation` r of a patch: triangle corner r is the
// canonical v0 (the extraordinary corner), r+1 is v1, r+2 is v2 (mod 3). Every child inherits
// its parent's rotation; triangle child k is canonical child (k - r) mod 3 for k < 3 and the
// middle child 3 is canonical child 3. Regular patches (n = 6) may have any rotation.
#pragma once

#include <array>
#include <cstddef>
#include <span>

#include "loopbound/bounds/tables.h"
#include "loopbound/core/types.h"
#include "loopbound/mesh/topology.h"
#include "loopbound/subdiv/uniform.h"

namespace loopbound::bounds {

inline constexpr int kRegularValence = 6;
inline constexpr int kRegularControlPoints = 12;

/// Which mesh vertices form the net of a patch (canonical order). Stored by the refiner so
/// that new vertex positions (animation) only need a gather, not a new topology pass.
struct PatchIndices {
  int valence = kRegularValence;
  std::uint8_t rotation = 0;
  std::array<Index, kMaxControlPoints> vertices{};
  [[nodiscard]] int numControlPoints() const { return valence + 6; }
};

/// Why a face has no patch of its own (it must be split once before bounding).
enum class PatchStatus {
  Ok,
  TwoOrMoreExtraordinaryCorners,  ///< split 1->4 first (PAPER.md: after one step at most one)
  TouchesBoundary,                 ///< boundary/crease handling: issue 5
  ValenceOutOfRange,               ///< above kMaxValence (or below kMinValence)
};

/// Net of face `f`: O(n). Precondition: topology of a validated mesh. The rotation is the
/// extraordinary corner's position in the triangle, 0 for regular faces. A status other
/// than Ok leaves `out` unspecified. The corners must be interior; the outer vertices of the
/// net may lie on the boundary (only the corners' vertex rules and the edge rules of edges
/// with two faces in the net enter the patch).
PatchStatus extractPatch(const MeshTopology& topology, Index f, PatchIndices& out);

/// Net of face `f` with triangle corner `rotation` (0..2) as v0, whatever the valences: the
/// corners v1, v2 must be regular (else TwoOrMoreExtraordinaryCorners). Used by the tests and
/// by callers that need a regular patch in a given rotation (children inherit rotations). O(n).
PatchStatus extractPatchWithRotation(const MeshTopology& topology, Index f, int rotation,
                                     PatchIndices& out);

/// A patch of the child mesh of one Loop step, its control points named by their parent
/// elements (subdiv::StepPoint, edges as {min, max}).
struct ChildPatchIndices {
  int valence = kRegularValence;
  std::uint8_t rotation = 0;
  std::array<subdiv::StepPoint, kMaxControlPoints> vertices{};
  [[nodiscard]] int numControlPoints() const { return valence + 6; }
};

/// The patch of child k of face f after one Loop step (child face 4f + k, numbering of
/// subdiv/uniform.h), from the parent's topology alone: what extractPatch returns for that
/// face of the child mesh, with the same control points in the same order (tested against
/// it on every child of the faces that need it), but without building the child mesh and its
/// topology. The adaptive refiner's forced faces use it. Precondition: f's corners are
/// interior (CHECK). O(n).
PatchStatus extractChildPatch(const MeshTopology& parent, Index f, int k, ChildPatchIndices& out);

/// Human-readable name of a status ("two or more extraordinary corners", ...).
const char* describe(PatchStatus status);

/// Per-valence stencils of a patch (build once, immutable, thread-safe).
class PatchStencils {
 public:
  /// Cached per valence (first call builds it, later calls O(1)); thread-safe.
  /// Precondition kMinValence <= valence <= kMaxValence.
  static const PatchStencils& forValence(int valence);

  [[nodiscard]] int valence() const { return valence_; }
  [[nodiscard]] int numControlPoints() const { return valence_ + 6; }

  /// Control net of canonical child c of the patch with net `parent` (canonical order):
  /// c = 0 is the child at v0 (valence n, numControlPoints() points written), c = 1, 2 the
  /// children at v1, v2 and c = 3 the middle one (regular: 12 points, order of tables.h with
  /// v0, v1, v2 the child's corners 0, 1, 2 in the child convention above).
  /// O((n + 6) * out) flops (sparse rows: about 5 terms per point, n + 1 for the vertex
  /// point of v0), no allocation. `parent` and `out` must not alias; `out` must hold
  /// max(numControlPoints(), 12) points (children 1..3 of a valence-3..5 patch have more
  /// points than the parent). Stencils are derived once per valence from the Loop masks by
  /// a symbolic refinement of the net (patch.cpp); tests/test_patch.cpp checks them against
  /// OpenSubdiv Far to 1e-13 down to level 4.
  void childNet(int c, const Vec3d* parent, Vec3d* out) const;

  /// All four canonical children at once: child c into out + c * stride (stride >=
  /// max(numControlPoints(), 12)); results identical to four childNet calls. For n <= 10
  /// the n + 12 distinct refined points are computed once; otherwise it makes the four
  /// calls. n = 6 (the regular patch, most patches below level 1) has its own straight-line
  /// form from Loop's masks (15 four-point edge points and 3 seven-point vertex points,
  /// then the copies), in childNet too.
  void childNets(const Vec3d* parent, Vec3d* out, std::size_t stride) const;

  /// Limit position of patch corner j (0, 1, 2 = v0, v1, v2) from the net. O(n).
  [[nodiscard]] Vec3d cornerLimit(int j, const Vec3d* net) const;
  /// Limit normal (tangent1 x tangent2, not normalized, outward for CCW nets) at corner j.
  [[nodiscard]] Vec3d cornerNormal(int j, const Vec3d* net) const;
  /// Net indices of the ring of corner j, counter-clockwise (v0: v1, v2, v8, ..., v(n+5);
  /// v1: v0, v(n+5), v3, v4, v5, v2; v2: v0, v1, v5, v6, v7, v8).
  [[nodiscard]] std::span<const int> cornerRing(int j) const;

 private:
  explicit PatchStencils(int valence);
  int valence_;
  // stencil storage is private to the implementation (src/bounds/patch.cpp)
  struct Data;
  const Data* data_ = nullptr;
};

}  // namespace loopbound::bounds
