// Independent reference for the table tests: dense exact limit values of the basis functions of
// a patch, by plain Loop subdivision of the patch's neighbourhood as a little triangle mesh
// (masks from subdiv/loop_rules.h, valences counted from the mesh) and the limit masks at the
// vertices inside the centre triangle. Shares no code with src/bounds/table_math.cpp: it knows
// the net only as the faces around v0, v1, v2 (tables.h order), not as stencils.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <map>
#include <utility>
#include <vector>

#include "loopbound/bounds/tables.h"
#include "loopbound/subdiv/loop_rules.h"

namespace loopbound::testing {

/// Limit values of all columns (n + 6 basis functions, then the planar u and v) at the dyadic
/// points of level `levels` of the parameter triangle (l1, l2 its barycentrics of v1, v2).
struct PatchSamples {
  int columns = 0;
  std::vector<std::array<double, 2>> parameter;
  std::vector<double> values;  ///< parameter.size() x columns
  /// Linear interpolant at the corners of column c at sample s.
  [[nodiscard]] double linear(std::size_t s, int c) const {
    return corner[0][c] + parameter[s][0] * (corner[1][c] - corner[0][c]) +
           parameter[s][1] * (corner[2][c] - corner[0][c]);
  }
  std::array<std::vector<double>, 3> corner;  ///< limit values at v0, v1, v2
};

inline int sampleRingIndex(int n, int m) {
  m = ((m % n) + n) % n;
  return m == 0 ? 1 : m == 1 ? 2 : m + 6;
}

/// O(4^levels * n) time and memory. Precondition: table of valence n (domain positions used
/// for the planar columns).
inline PatchSamples samplePatch(const bounds::ValenceTable& table, int levels) {
  const int n = table.valence;
  const int points = n + 6;
  const int columns = n + 8;
  // Faces around v0 (its fan), around v1 (fan v4, v5, v2, v0, v(n+5), v3) and around v2
  // (fan v5, v6, v7, v8, v0, v1): the 1-ring of the centre triangle.
  std::vector<std::array<int, 3>> faces;
  for (int m = 0; m < n; ++m) faces.push_back({0, sampleRingIndex(n, m), sampleRingIndex(n, m + 1)});
  const int last = sampleRingIndex(n, n - 1), v8 = sampleRingIndex(n, 2);
  for (auto f : std::vector<std::array<int, 3>>{{1, 4, 5}, {1, 5, 2}, {1, last, 3}, {1, 3, 4},
                                                {2, 5, 6}, {2, 6, 7}, {2, 7, v8}})
    faces.push_back(f);
  std::vector<double> values(static_cast<std::size_t>(points) * columns, 0.0);
  for (int p = 0; p < points; ++p) {
    values[p * columns + p] = 1.0;
    values[p * columns + n + 6] = table.domainU[p];
    values[p * columns + n + 7] = table.domainV[p];
  }
  std::vector<char> central(points, 0);
  std::vector<std::array<double, 2>> param(points, {0.0, 0.0});
  central[0] = central[1] = central[2] = 1;
  param[1] = {1.0, 0.0};
  param[2] = {0.0, 1.0};

  auto neighbourLists = [&](int vertexCount) {
    std::vector<std::vector<int>> nb(vertexCount);
    for (const auto& f : faces)
      for (int e = 0; e < 3; ++e) {
        nb[f[e]].push_back(f[(e + 1) % 3]);
        nb[f[e]].push_back(f[(e + 2) % 3]);
      }
    for (auto& list : nb) {
      std::sort(list.begin(), list.end());
      list.erase(std::unique(list.begin(), list.end()), list.end());
    }
    return nb;
  };

  for (int level = 0; level < levels; ++level) {
    const int vertexCount = static_cast<int>(central.size());
    const auto nb = neighbourLists(vertexCount);
    std::map<std::pair<int, int>, std::vector<int>> opposite;
    for (const auto& f : faces)
      for (int e = 0; e < 3; ++e) {
        const int a = f[e], b = f[(e + 1) % 3];
        opposite[{std::min(a, b), std::max(a, b)}].push_back(f[(e + 2) % 3]);
      }
    std::vector<double> next(static_cast<std::size_t>(vertexCount) * columns, 0.0);
    std::vector<char> nextCentral(central);
    std::vector<std::array<double, 2>> nextParam(param);
    for (int v = 0; v < vertexCount; ++v) {
      const int valence = static_cast<int>(nb[v].size());
      if (!central[v] || valence < 3) {  // outside: never used by what follows
        std::copy_n(&values[v * columns], columns, &next[v * columns]);
        continue;
      }
      const auto mask = loop::interiorVertexMask(valence);
      for (int c = 0; c < columns; ++c) {
        double sum = 0.0;
        for (int w : nb[v]) sum += values[w * columns + c];
        next[v * columns + c] = mask.center * values[v * columns + c] + mask.ring * sum;
      }
    }
    std::map<std::pair<int, int>, int> edgeVertex;
    for (const auto& [edge, opp] : opposite) {
      const int id = static_cast<int>(nextCentral.size());
      edgeVertex[edge] = id;
      next.resize(next.size() + columns, 0.0);
      const auto [a, b] = edge;
      const auto em = loop::interiorEdgeMask();
      for (int c = 0; c < columns; ++c) {
        double value = em.endpoint * (values[a * columns + c] + values[b * columns + c]);
        if (opp.size() == 2)
          value += em.opposite * (values[opp[0] * columns + c] + values[opp[1] * columns + c]);
        next[static_cast<std::size_t>(id) * columns + c] = value;
      }
      nextCentral.push_back(central[a] && central[b]);
      nextParam.push_back({0.5 * (param[a][0] + param[b][0]), 0.5 * (param[a][1] + param[b][1])});
    }
    std::vector<std::array<int, 3>> fineFaces;
    auto ev = [&](int a, int b) { return edgeVertex.at({std::min(a, b), std::max(a, b)}); };
    for (const auto& f : faces) {
      const int a = f[0], b = f[1], c = f[2];
      const int ab = ev(a, b), bc = ev(b, c), ca = ev(c, a);
      for (auto g : {std::array<int, 3>{a, ab, ca}, {ab, b, bc}, {ca, bc, c}, {ab, bc, ca}})
        if (nextCentral[g[0]] || nextCentral[g[1]] || nextCentral[g[2]]) fineFaces.push_back(g);
    }
    // Compact to the vertices of the kept faces.
    std::vector<int> remap(nextCentral.size(), -1);
    int kept = 0;
    for (auto& f : fineFaces)
      for (int& v : f) {
        if (remap[v] < 0) remap[v] = kept++;
        v = remap[v];
      }
    values.assign(static_cast<std::size_t>(kept) * columns, 0.0);
    central.assign(kept, 0);
    param.assign(kept, {0.0, 0.0});
    for (std::size_t v = 0; v < remap.size(); ++v) {
      if (remap[v] < 0) continue;
      std::copy_n(&next[v * columns], columns, &values[static_cast<std::size_t>(remap[v]) * columns]);
      central[remap[v]] = nextCentral[v];
      param[remap[v]] = nextParam[v];
    }
    faces = std::move(fineFaces);
  }

  PatchSamples out;
  out.columns = columns;
  const auto nb = neighbourLists(static_cast<int>(central.size()));
  for (auto& c : out.corner) c.assign(columns, 0.0);
  for (std::size_t v = 0; v < central.size(); ++v) {
    if (!central[v]) continue;
    const auto mask = loop::interiorLimitMask(static_cast<int>(nb[v].size()));
    out.parameter.push_back(param[v]);
    for (int c = 0; c < columns; ++c) {
      double sum = 0.0;
      for (int w : nb[v]) sum += values[w * columns + c];
      const double limit = mask.center * values[v * columns + c] + mask.ring * sum;
      out.values.push_back(limit);
      const auto& p = param[v];
      if (p[0] == 0.0 && p[1] == 0.0) out.corner[0][c] = limit;
      if (p[0] == 1.0 && p[1] == 0.0) out.corner[1][c] = limit;
      if (p[0] == 0.0 && p[1] == 1.0) out.corner[2][c] = limit;
    }
  }
  return out;
}

/// Sampled [min, max] of column c minus its corner interpolant.
inline std::pair<double, double> sampledRange(const PatchSamples& s, int c) {
  double lo = 0.0, hi = 0.0;
  for (std::size_t i = 0; i < s.parameter.size(); ++i) {
    const double d = s.values[i * s.columns + c] - s.linear(i, c);
    lo = std::min(lo, d);
    hi = std::max(hi, d);
  }
  return {lo, hi};
}

}  // namespace loopbound::testing
