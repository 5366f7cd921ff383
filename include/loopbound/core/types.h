// Small value types shared by every layer. GLM does the arithmetic; these aliases give
// it the project's names at the API so that a later switch of vector library (or to
// strong Point/Vector types) touches one file.
#pragma once

#include <array>
#include <cstdint>

#include <glm/vec2.hpp>
#include <glm/vec3.hpp>
#include <glm/geometric.hpp>

namespace loopbound {

using Vec2d = glm::dvec2;
using Vec3d = glm::dvec3;
using Vec3f = glm::vec3;

/// Index of a vertex, face or edge in a mesh. 32 bits: meshes above 4 G elements are out
/// of scope (and checked where they could arise).
using Index = std::uint32_t;
inline constexpr Index kInvalidIndex = ~Index{0};

/// A triangle as three vertex indices, counter-clockwise seen from outside.
using Triangle = std::array<Index, 3>;

}  // namespace loopbound
