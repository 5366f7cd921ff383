// The balanced linked quadtree forest of the adaptive refiner (Wu & Peters Sec. 4, Fig. 5).
// Private to src/refine.
//
// One quadtree per input face; node f (< numRoots) is the root of input face f. Nodes are
// flat arrays indexed by Index (no pointers); the four children of a node are consecutive
// (firstChild + k, k in the child convention of bounds/patch.h: children k and k+1 touch
// side k, child 3 is the middle one).
//
// Links: per node and side k a half-edge link [node, side] to the node of the SAME level
// across side k, or kNoLink when the region across is covered by a coarser leaf. This is
// the paper's link with the coarser-leaf case left implicit: the coarser leaf is found by
// following parents (side k of child c < 3 lies on side k of its parent, so the side index
// does not change on the way up); in a balanced forest that is one step. The form with
// the coarser leaf filled in (Fig. 5) is produced for introspection (NodeInfo).
// If the linked node is a leaf it is the neighbour across side k; otherwise its children
// j and j+1 (j its side) are, in that order along the edge reversed.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <type_traits>
#include <utility>
#include <vector>

#include "loopbound/bounds/estimator.h"
#include "loopbound/core/expected.h"
#include "loopbound/core/types.h"

namespace loopbound::refine::detail {

/// [node, side] packed into 32 bits (node << 2 | side). At most 2^30 nodes (checked).
using Link = std::uint32_t;
inline constexpr Link kNoLink = ~Link{0};
/// The side lies on the mesh boundary (issue 5): there is nothing across it, at any level.
inline constexpr Link kBoundaryLink = ~Link{0} - 1;
/// A real neighbour (neither kNoLink nor kBoundaryLink).
inline bool isNodeLink(Link l) { return l < kBoundaryLink; }
inline constexpr Index kMaxNodes = Index{1} << 30;

inline Link makeLink(Index node, int side) { return (node << 2) | static_cast<Link>(side); }
inline Index linkNode(Link l) { return l >> 2; }
inline int linkSide(Link l) { return static_cast<int>(l & 3u); }

/// An allocator for arrays that are written before they are read: value-initialization
/// (vector::resize(n), emplace_back()) leaves the elements as allocated instead of
/// zeroing them. The merge of the error pass's chunks writes every node of the forest, and
/// zeroing the 100 bytes per node first was a serial quarter of it (4 of 11 ms on a 400k-
/// node forest: mergeChunks). Construction with arguments (push_back, insert, assign)
/// is unchanged. For trivially copyable element types only (implicit-lifetime: the
/// allocation creates them).
template <class T>
struct OverwriteAllocator : std::allocator<T> {
  static_assert(std::is_trivially_copyable_v<T> && std::is_trivially_destructible_v<T>);
  template <class U>
  struct rebind {
    using other = OverwriteAllocator<U>;
  };
  OverwriteAllocator() = default;
  template <class U>
  OverwriteAllocator(const OverwriteAllocator<U>&) noexcept {}
  template <class U>
  void construct(U*) noexcept {}  // left to the writer
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};
/// A vector whose resize does not initialize (OverwriteAllocator).
template <class T>
using OverwriteVector = std::vector<T, OverwriteAllocator<T>>;

/// Per-node flags.
enum NodeFlag : std::uint8_t {
  kLeafDirty = 1,      ///< leaf whose bound or crack-free pieces must be (re)checked
  kSubtreeDirty = 2,   ///< some leaf in this subtree is dirty
  kLeafUnmet = 4,      ///< leaf at the level cap that still exceeds eps or the criterion
  kEnclosureKnown = 8, ///< leaf whose `enclosure` is its patch's certified bound
  kMidpointsKnown = 16,///< split node whose three side midpoints are in `midpoint`
  /// Leaf whose `enclosure` is of the distance form (Run::wholeTriangleBound: x - T o phi for
  /// a reparametrization phi), not of x - T; its LookaheadRecord holds the parametric one.
  kDistanceForm = 32,
};

/// The limit points of the midpoints of a split node's three sides (side k from corner k to
/// corner k + 1): the output vertices there and the corners of its children. Stored per
/// block of four children (a node's block is (firstChild - numRoots) / 4, as children are
/// allocated four at a time after the roots), so leaves cost nothing.
using SideMidpoints = std::array<Vec3d, 3>;

/// What a lookahead (Run::lookaheadBound) found for a patch that it kept as a leaf: its
/// four children's certified bounds (triangle order), its side midpoints and its own
/// parametric enclosure of x - T. The crack-free pieces need exactly these (a leaf with a
/// record needs no net there), and the parametric enclosure even where the leaf's
/// `enclosure` is of the distance form (kDistanceForm), which says nothing about pieces.
struct LookaheadRecord {
  std::array<bounds::PatchBound, 4> childBound;
  SideMidpoints mid;
  bounds::PatchBound parametric;
};

/// Nodes made by the error pass for one chunk of consecutive roots, before they are merged
/// into the Forest: local indices, the chunk's roots first (local r = root begin + r);
/// child blocks in creation order (block b holds nodes roots + 4 b .. + 3).
struct ChunkNodes {
  std::vector<Index> parent, firstChild;
  std::vector<std::uint8_t> level, flags;
  /// Per node, set for leaves (kEnclosureKnown), indeterminate elsewhere (never read).
  OverwriteVector<bounds::PatchBound> enclosure;
  std::vector<SideMidpoints> midpoint;        ///< per child block
  std::vector<std::pair<Index, LookaheadRecord>> lookahead;  ///< leaves kept by a lookahead

  [[nodiscard]] Index size() const { return static_cast<Index>(parent.size()); }
  /// Empty again, capacity kept (the refiner reuses its buffers between calls).
  void clear() {
    parent.clear();
    firstChild.clear();
    level.clear();
    flags.clear();
    enclosure.clear();
    midpoint.clear();
    lookahead.clear();
  }
  Index addNode(Index parentNode, int nodeLevel) {
    const Index index = size();
    parent.push_back(parentNode);
    firstChild.push_back(kInvalidIndex);
    level.push_back(static_cast<std::uint8_t>(nodeLevel));
    flags.push_back(0);
    enclosure.emplace_back();
    return index;
  }
  /// The four children of n in one step per array (one capacity check each instead of
  /// twenty push_backs), with n's side midpoints `mid`.
  Index addChildren(Index n, const SideMidpoints& mid) {
    const auto childLevel = static_cast<std::uint8_t>(level[n] + 1);
    const Index first = size();
    parent.insert(parent.end(), 4, n);
    firstChild.insert(firstChild.end(), 4, kInvalidIndex);
    level.insert(level.end(), 4, childLevel);
    flags.insert(flags.end(), 4, std::uint8_t{0});
    enclosure.resize(enclosure.size() + 4);
    midpoint.push_back(mid);
    firstChild[n] = first;
    flags[n] |= kMidpointsKnown;
    return first;
  }
};

/// The node arrays are OverwriteVectors: Run::mergeChunks sizes them and writes every
/// element once. Nodes appended later (addNode) are initialized as before.
struct Forest {
  OverwriteVector<Index> parent;
  OverwriteVector<Index> firstChild;  ///< kInvalidIndex for leaves
  OverwriteVector<std::uint8_t> level;
  OverwriteVector<std::uint8_t> flags;
  OverwriteVector<Link> link;  ///< 3 per node (same-level links, see above)
  /// Leaves with kEnclosureKnown: the certified bound of the whole patch (with round-off
  /// slack), kept from the pass that computed it so later passes need not redo it. It is
  /// the bound of the leaf output as one triangle: of x - T, or with kDistanceForm of the
  /// distance form (Run::wholeTriangleBound). Indeterminate elsewhere (never read).
  OverwriteVector<bounds::PatchBound> enclosure;
  /// Per child block (blockOf): the split node's side midpoints (kMidpointsKnown).
  OverwriteVector<SideMidpoints> midpoint;
  /// Leaves with a finer neighbour: index of their certified pieces (Run::pieces_).
  OverwriteVector<Index> pieceSlot;
  /// Leaves kept by a lookahead: index into `lookahead`, else kInvalidIndex.
  OverwriteVector<Index> lookaheadSlot;
  std::vector<LookaheadRecord> lookahead;
  Index numRoots = 0;

  [[nodiscard]] Index size() const { return static_cast<Index>(parent.size()); }
  [[nodiscard]] bool isLeaf(Index n) const { return firstChild[n] == kInvalidIndex; }
  /// No nodes, capacity kept (the refiner reuses its buffers between calls).
  void clear() {
    parent.clear();
    firstChild.clear();
    level.clear();
    flags.clear();
    link.clear();
    enclosure.clear();
    midpoint.clear();
    pieceSlot.clear();
    lookaheadSlot.clear();
    lookahead.clear();
    numRoots = 0;
  }
  /// The child block of split node n (index into `midpoint`).
  [[nodiscard]] std::size_t blockOf(Index n) const { return (firstChild[n] - numRoots) / 4; }

  /// Appends a node; returns its index. O(1) amortized.
  Index addNode(Index parentNode, int nodeLevel) {
    const Index index = size();
    LOOPBOUND_CHECK(index < kMaxNodes);
    parent.push_back(parentNode);
    firstChild.push_back(kInvalidIndex);
    level.push_back(static_cast<std::uint8_t>(nodeLevel));
    flags.push_back(0);
    link.insert(link.end(), {kNoLink, kNoLink, kNoLink});
    enclosure.push_back(bounds::PatchBound{});
    pieceSlot.push_back(kInvalidIndex);
    lookaheadSlot.push_back(kInvalidIndex);
    return index;
  }

  /// Appends the four children of leaf n (links not set; midpoints not known yet: the
  /// check pass computes them from n's net). Returns the first child.
  Index addChildren(Index n) {
    LOOPBOUND_CHECK(isLeaf(n));
    const int childLevel = level[n] + 1;
    const Index first = addNode(n, childLevel);
    for (int k = 1; k < 4; ++k) addNode(n, childLevel);
    firstChild[n] = first;
    LOOPBOUND_CHECK(midpoint.size() == (first - numRoots) / 4);
    midpoint.push_back(SideMidpoints{});
    flags[n] = static_cast<std::uint8_t>(flags[n] & ~(kEnclosureKnown | kMidpointsKnown | kDistanceForm));
    return first;
  }

  /// Links of the children of split node n from n's links and the structure across its
  /// sides (Fig. 5): interior sides to the siblings, outer halves to the children of the
  /// same-level neighbour when that is split. With `reverse`, also writes the neighbours'
  /// children's links back (needed when n is split after its neighbours). O(1).
  void linkChildren(Index n, bool reverse) {
    const Index c = firstChild[n];
    // Middle child 3, side k, is shared with child (k + 2) % 3, side k.
    for (int k = 0; k < 3; ++k) {
      const Index other = c + static_cast<Index>((k + 2) % 3);
      link[3 * (c + 3) + k] = makeLink(other, k);
      link[3 * other + k] = makeLink(c + 3, k);
    }
    for (int k = 0; k < 3; ++k) {
      const Index firstHalf = c + static_cast<Index>(k);            // starts at corner k
      const Index secondHalf = c + static_cast<Index>((k + 1) % 3); // ends at corner k+1
      const Link across = link[3 * n + k];
      if (across == kBoundaryLink) {
        link[3 * firstHalf + k] = kBoundaryLink;
        link[3 * secondHalf + k] = kBoundaryLink;
        continue;
      }
      if (across == kNoLink || isLeaf(linkNode(across))) {
        link[3 * firstHalf + k] = kNoLink;
        link[3 * secondHalf + k] = kNoLink;
        continue;
      }
      const Index neighbor = linkNode(across);
      const int j = linkSide(across);
      const Index nc = firstChild[neighbor];
      // The shared edge runs the other way in the neighbour: our first half is its second.
      const Index neighborFirst = nc + static_cast<Index>(j);
      const Index neighborSecond = nc + static_cast<Index>((j + 1) % 3);
      link[3 * firstHalf + k] = makeLink(neighborSecond, j);
      link[3 * secondHalf + k] = makeLink(neighborFirst, j);
      if (reverse) {
        link[3 * neighborSecond + j] = makeLink(firstHalf, k);
        link[3 * neighborFirst + j] = makeLink(secondHalf, k);
      }
    }
  }

  /// Sets kLeafDirty on leaf n and kSubtreeDirty on it and its ancestors. O(depth) worst,
  /// O(1) amortized (stops at the first ancestor already marked).
  void markDirty(Index n) {
    flags[n] |= kLeafDirty;
    for (Index a = n; a != kInvalidIndex && !(flags[a] & kSubtreeDirty); a = parent[a]) {
      flags[a] |= kSubtreeDirty;
    }
  }

  /// Bitmask of the sides of leaf n across which the neighbour is one level finer (the
  /// same-level neighbour exists and is split). O(1).
  [[nodiscard]] int finerSides(Index n) const {
    int mask = 0;
    for (int k = 0; k < 3; ++k) {
      const Link l = link[3 * n + k];
      if (isNodeLink(l) && !isLeaf(linkNode(l))) mask |= 1 << k;
    }
    return mask;
  }
};

}  // namespace loopbound::refine::detail
