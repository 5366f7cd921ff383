// Declarations of the generated tables (hand-written; the definitions in loop_tables.cpp are
// written by tools/gen_tables, see its header comment). Private to the bounds module.
#pragma once

#include "loopbound/bounds/tables.h"

namespace loopbound::bounds::generated {

inline constexpr int kNumTableValences = kMaxValence - kMinValence + 1;

/// Tables for valences kMinValence..kMaxValence, entry v - kMinValence for valence v.
extern const ValenceTable kExactTables[kNumTableValences];
extern const ValenceTable kUniformTables[kNumTableValences];
/// Generator, settings and date of the tables.
extern const char kProvenance[];

}  // namespace loopbound::bounds::generated
