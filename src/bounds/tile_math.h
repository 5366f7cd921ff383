// The branch and bound behind the tile constants (bounds/regular_tile.h), private to the
// bounds module and the generator tools/gen_tables (loopbound_gen_tile_constants), which
// compiles it without the library, as it does table_math.cpp.
#pragma once

#include <array>
#include <cstddef>
#include <vector>

#include "loopbound/bounds/regular_tile.h"

namespace loopbound::bounds {

/// The grid of directions M / |M|_1 on the simplex: kTileDirectionSteps intervals per side,
/// direction (i, j, steps - i - j) / steps at tileDirectionIndex(i, j) (j outer).
inline constexpr int kTileDirectionSteps = 8;
inline constexpr int kNumTileDirections = (kTileDirectionSteps + 1) * (kTileDirectionSteps + 2) / 2;
constexpr std::size_t tileDirectionIndex(int i, int j) {
  return static_cast<std::size_t>(j * (kTileDirectionSteps + 1) - j * (j - 1) / 2 + i);
}

/// The triangles of a shape in lattice coordinates of the unit up cell (0,0), (1,0), (0,1):
/// the cell itself, or every crack-free piece (refine/composite_bounds.h: the halves of
/// piecesOneFinerSide, the three pieces of piecesTwoFinerSides with either diagonal, the four
/// children). A down cell is the up cell's point reflection, which maps pieces to pieces and
/// leaves B (even in w) unchanged, so the same values hold for it.
std::vector<std::array<Vec2d, 3>> tileShapes(TileShape shape);

/// maximumInterpolationFactor at every direction of the grid, the largest over tileShapes.
/// About 20 s for the pieces at relative tolerance 1e-3 (generator only).
std::array<double, kNumTileDirections> tileDirectionFactors(TileShape shape, double relativeTolerance);

}  // namespace loopbound::bounds
