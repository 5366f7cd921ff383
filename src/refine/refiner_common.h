// What the adaptive refiner (adaptive.cpp) and the tiled one (tiles.cpp) share. Private to
// src/refine.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <optional>
#include <span>
#include <string>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include "loopbound/core/certified.h"
#include "loopbound/core/expected.h"
#include "loopbound/core/types.h"

namespace loopbound::refine::detail {

/// Round-off slack of every bound, relative to the largest absolute control-point coordinate
/// (the argument is in adaptive.cpp's file comment, "Round-off": nets and limit positions
/// are convex combinations computed in floating point, within about 3e-13 of it).
inline constexpr double kRoundoffSlackRelative = 1e-9;

/// The threads of one refine() call: the caller's alone for threads == 1, else a task arena
/// of that many (0: TBB's default), which limits this call only (a tbb::global_control
/// limited the whole process).
class CallThreads {
 public:
  explicit CallThreads(int threads) {
    if (threads != 1) arena_.emplace(threads > 0 ? threads : int{tbb::task_arena::automatic});  // a prvalue: TBB declares but does not define `automatic`
  }
  /// body(range) over [begin, end): on one thread one plain call (no TBB task, and no scratch
  /// set up per chunk), else tbb::parallel_for in the arena, chunks of at least `grain`.
  template <class I, class Body>
  void forRange(I begin, I end, I grain, const Body& body) {
    if (!arena_) {
      body(tbb::blocked_range<I>(begin, end));
      return;
    }
    arena_->execute([&] { tbb::parallel_for(tbb::blocked_range<I>(begin, end, grain), body); });
  }

 private:
  std::optional<tbb::task_arena> arena_;
};

/// v / |v|, or zero where v is zero (a unit normal where the tangents are parallel).
inline Vec3d safeNormalize(const Vec3d& v) {
  const double length = glm::length(v);
  return length > 0.0 ? v / length : Vec3d(0.0);
}

/// Every coordinate finite and within +-kMaxCoordinateMagnitude, as validateMesh requires:
/// what a refiner's build and setPositions check themselves, so that a caller that skips
/// validation gets an InputError naming the vertex (of `file`) instead of bounds that
/// overflow. O(V).
inline Status checkCoordinates(std::span<const Vec3d> positions, const std::string& file = "") {
  for (std::size_t v = 0; v < positions.size(); ++v) {
    const Vec3d& x = positions[v];
    if (!std::isfinite(x.x) || !std::isfinite(x.y) || !std::isfinite(x.z)) {
      return InputError{file, "vertex " + std::to_string(v), "coordinate is not finite"};
    }
    if (std::max({std::fabs(x.x), std::fabs(x.y), std::fabs(x.z)}) > kMaxCoordinateMagnitude) {
      return InputError{file, "vertex " + std::to_string(v),
                        "coordinate is beyond +-2^500 (3.3e150), where the certified bounds overflow"};
    }
  }
  return Status::success();
}

/// The check of setPositions: `expected` positions, every coordinate finite and within
/// kMaxCoordinateMagnitude (unused vertices too). The error names the vertex. O(V).
inline Status checkNewPositions(std::span<const Vec3d> positions, std::size_t expected) {
  if (positions.size() != expected) {
    return InputError{"", "", "setPositions: expected " + std::to_string(expected) + " positions, got " +
                                  std::to_string(positions.size())};
  }
  return checkCoordinates(positions);
}

}  // namespace loopbound::refine::detail
