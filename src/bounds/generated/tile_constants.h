// Declarations of the generated tile constants (hand-written; the definitions in
// tile_constants.cpp are written by loopbound_gen_tile_constants, tools/gen_tables). Private
// to the bounds module.
#pragma once

#include "bounds/tile_math.h"

namespace loopbound::bounds::generated {

/// Certified upper bounds of phi_cell and phi_piece (bounds/regular_tile.h) at the grid
/// directions of tileDirectionIndex.
extern const double kTileCellFactors[kNumTileDirections];
extern const double kTilePieceFactors[kNumTileDirections];
extern const char kTileProvenance[];

}  // namespace loopbound::bounds::generated
