// Per-valence tables of the patch bound (Wu & Peters Sec. 2.1 and 3; ../shared/PAPER.md).
//
// Conventions (fixed across the project; the generator tools/gen_tables and the reference
// samples in ../shared/reference use the same):
//  * A patch of valence n has n + 6 control points in the order of the paper's Fig. 3:
//    v0 the valence-n corner, v1 and v2 the other two corners (counter-clockwise), v3..v7
//    the outer vertices across the edge v1v2 (v3 adjacent to v1 and to v0's last ring
//    neighbour, v4 on the extension of v0v1, v5 adjacent to v1 and v2, v6 on the extension
//    of v0v2, v7 adjacent to v2 and v8), then the rest of v0's ring v8..v(n+5)
//    counter-clockwise after v2. Regular patches are n = 6 with v0 = the triangle's corner 0.
//  * Domain layout: v0 at the origin, v0's ring a regular unit n-gon with v1 = (1, 0),
//    v2 = (cos 2pi/n, sin 2pi/n); v4 = (1 + k) v1, v6 = (1 + k) v2, v5 = (v4 + v6) / 2,
//    v3 and v7 the reflections of v5 across the lines v0v4 and v0v6.
//    Exact: k = (7 - 6c^2) / (1 + 2c^2), c = cos(pi/n) (PAPER.md); Uniform: k = 1.
//  * Parameter triangle: barycentric (l0, l1, l2) with corners c0, c1, c2 at v0, v1, v2;
//    Loop's 1->4 split of the patch is the midpoint split of the parameter triangle.
//    b_i is the Loop limit function of the net (v_j, delta_ij); L_i its linear interpolant
//    at the three corners; p = sum_j v_j b_j the planar limit map and P its linear
//    interpolant at the corners.
//  * (s_i, t_i): barycentric coordinates of v_i in the triangle v0, v1, v2:
//    v_i = s_i v0 + t_i v1 + (1 - s_i - t_i) v2.
//
// Exact identity used by the estimator (PAPER.md): with l the affine map taking v_j to x_j
// (j = 0, 1, 2), A its linear part, d_i = x_i - l(v_i) and T the triangle through the
// three limit corners,  x - T = sum_i d_i (b_i - L_i) + A (p - P)  on the whole parameter
// triangle. The table holds certified enclosures of both terms' factors.
#pragma once

#include <cstddef>
#include <iosfwd>

namespace loopbound::bounds {

inline constexpr int kMinValence = 3;
/// Valences kMinValence..kMaxTableValence have checked-in tables (tools/gen_tables);
/// kMaxTableValence + 1..kMaxValence are computed on first use by the generator's own code
/// (table_math.cpp, the same settings and the same certified arithmetic; a few hundred
/// milliseconds per valence and parametrization) and kept for the life of the process.
inline constexpr int kMaxTableValence = 64;
inline constexpr int kMaxValence = 128;
inline constexpr int kMaxControlPoints = kMaxValence + 6;

enum class Parametrization {
  Exact,    ///< Sec. 3.1, k_n from the limit-point condition (PAPER.md)
  Uniform,  ///< Sec. 3.2, k_n = 1
};

/// Tables of one valence and parametrization. All arrays have numControlPoints entries.
/// The `deviation*` values are certified: for every point of the parameter triangle,
/// deviationMin[i] <= (b_i - L_i) <= deviationMax[i] (outward rounded, see the generator).
struct ValenceTable {
  int valence;
  int numControlPoints;  ///< valence + 6
  double k;              ///< the layout's k_n
  const double* domainU;  ///< v_i, first component
  const double* domainV;  ///< v_i, second component
  const double* s;
  const double* t;
  const double* deviationMax;
  const double* deviationMin;
  /// Certified enclosure of the planar term p - P over the parameter triangle, per
  /// domain component (u, v); zero for n = 6.
  double planarMin[2];
  double planarMax[2];
};

/// Table for `valence`, or nullptr when the valence is outside [kMinValence, kMaxValence]
/// (callers turn that into an InputError; never an out-of-bounds read). O(1) for the
/// checked-in valences; above kMaxTableValence the first call per (param, valence) computes
/// the table (thread-safe: concurrent callers wait for it), later calls are O(1).
const ValenceTable* findValenceTable(Parametrization param, int valence);

/// Name and settings of the generator that produced the checked-in tables.
const char* tablesProvenance();
/// The same for `valence`: the checked-in provenance, or that of the on-demand computation.
const char* tablesProvenance(int valence);

/// "exact" / "uniform" (the CLI's --param values and the JSON field).
const char* parametrizationName(Parametrization param);

/// Prints the table of one valence for `loopbound tables`: k_n, per control point the domain
/// position, s, t, the certified min/max of b_i - L_i and E_i = max |b_i - L_i|, then the
/// planar term. Returns false (printing nothing) when the valence is outside the tables. O(n).
bool printValenceTable(std::ostream& os, Parametrization param, int valence);
/// The same as one JSON object (numbers with 17 significant digits, so they round-trip):
/// {"valence", "param", "k", "provenance", "points": [{"i", "domain", "s", "t", "min", "max",
/// "E"}...], "planar_min": [u, v], "planar_max": [u, v]}. Returns false when out of range.
bool printValenceTableJson(std::ostream& os, Parametrization param, int valence);

}  // namespace loopbound::bounds
