// make_data: writes the small bundled meshes of data/ (see data/README.md).
//
// Deterministic (no randomness): the same binary writes byte-identical files, so the checked-in
// output can be regenerated and diffed. Every closed mesh is checked here before it is written:
// each edge used exactly twice in opposite directions (closed, manifold, consistently oriented),
// every vertex a single fan, no degenerate faces, positive enclosed volume (outward, CCW).
// The open/tagged meshes under data/open/ get the same checks minus closedness.
//
// Usage: make_data OUTPUT_DIR     (CMake target `make_data` passes ${PROJECT_SOURCE_DIR}/data)
//
// The generator uses only the standard library on purpose: the data must not depend on the
// code it is used to test.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <set>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

namespace {

using Point = std::array<double, 3>;
using Face = std::array<int, 3>;

Point operator+(const Point& a, const Point& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
Point operator-(const Point& a, const Point& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Point operator*(double s, const Point& a) { return {s * a[0], s * a[1], s * a[2]}; }
double dot(const Point& a, const Point& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Point cross(const Point& a, const Point& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
double norm(const Point& a) { return std::sqrt(dot(a, a)); }
Point normalized(const Point& a) { return (1.0 / norm(a)) * a; }

struct Mesh {
  std::vector<Point> vertices;
  std::vector<Face> faces;
  std::vector<std::string> tagLines;  ///< OpenSubdiv shape tags, written after the faces
  std::vector<std::string> comments;  ///< what the mesh is, written as the header
};

[[noreturn]] void fail(const std::string& name, const std::string& message) {
  std::fprintf(stderr, "make_data: %s: %s\n", name.c_str(), message.c_str());
  std::exit(1);
}

// ---------------------------------------------------------------------------------------------
// Checks

double signedVolume(const Mesh& mesh) {
  double volume = 0.0;
  for (const Face& f : mesh.faces)
    volume += dot(mesh.vertices[f[0]], cross(mesh.vertices[f[1]], mesh.vertices[f[2]]));
  return volume / 6.0;
}

/// Aborts (naming the mesh and element) unless the mesh is manifold, consistently oriented,
/// without degenerate or repeated faces, all vertices referenced; closed and outward if `closed`.
void checkMesh(const std::string& name, const Mesh& mesh, bool closed) {
  const int numVertices = static_cast<int>(mesh.vertices.size());
  std::map<std::pair<int, int>, int> directedEdges;  // (a, b) -> use count
  std::vector<int> faceCount(mesh.vertices.size(), 0);
  double longestEdge = 0.0;
  for (const Face& f : mesh.faces)
    for (int k = 0; k < 3; ++k)
      longestEdge = std::max(longestEdge, norm(mesh.vertices[f[(k + 1) % 3]] - mesh.vertices[f[k]]));
  for (std::size_t i = 0; i < mesh.faces.size(); ++i) {
    const Face& f = mesh.faces[i];
    const std::string where = "face " + std::to_string(i);
    for (int k = 0; k < 3; ++k) {
      if (f[k] < 0 || f[k] >= numVertices) fail(name, where + ": index out of range");
      ++faceCount[f[k]];
    }
    if (f[0] == f[1] || f[1] == f[2] || f[0] == f[2]) fail(name, where + ": repeated index");
    const double area2 = norm(cross(mesh.vertices[f[1]] - mesh.vertices[f[0]],
                                    mesh.vertices[f[2]] - mesh.vertices[f[0]]));
    // Relative to the longest edge squared: rejects slivers, not just exact zeros.
    if (area2 < 1e-6 * longestEdge * longestEdge) fail(name, where + ": (nearly) degenerate");
    for (int k = 0; k < 3; ++k) {
      const int uses = ++directedEdges[{f[k], f[(k + 1) % 3]}];
      if (uses > 1) fail(name, where + ": edge used twice in the same direction");
    }
  }
  for (int v = 0; v < numVertices; ++v)
    if (faceCount[v] == 0) fail(name, "vertex " + std::to_string(v) + ": unreferenced");
  for (const auto& [edge, uses] : directedEdges) {
    (void)uses;
    const bool twin = directedEdges.count({edge.second, edge.first}) != 0;
    if (closed && !twin)
      fail(name, "edge " + std::to_string(edge.first) + "-" + std::to_string(edge.second) +
                     ": boundary edge in a mesh that must be closed");
  }
  // Single fan per vertex: walk the faces around v through shared edges and compare the
  // number reached with the number incident.
  std::vector<std::vector<int>> facesOf(mesh.vertices.size());
  for (std::size_t i = 0; i < mesh.faces.size(); ++i)
    for (int k = 0; k < 3; ++k) facesOf[mesh.faces[i][k]].push_back(static_cast<int>(i));
  for (int v = 0; v < numVertices; ++v) {
    const auto& incident = facesOf[v];
    std::set<int> reached{incident.front()};
    std::vector<int> stack{incident.front()};
    while (!stack.empty()) {
      const Face& f = mesh.faces[stack.back()];
      stack.pop_back();
      for (int g : incident) {
        if (reached.count(g)) continue;
        int shared = 0;
        for (int a : f)
          for (int b : mesh.faces[g]) shared += (a == b);
        if (shared == 2) {
          reached.insert(g);
          stack.push_back(g);
        }
      }
    }
    if (reached.size() != incident.size())
      fail(name, "vertex " + std::to_string(v) + ": non-manifold (more than one fan)");
  }
  if (closed && signedVolume(mesh) <= 0.0) fail(name, "not oriented outward (volume <= 0)");
}

// ---------------------------------------------------------------------------------------------
// Constructions

/// Convex hull of a small point set in general position (no four coplanar points on a face):
/// every triple whose plane has all other points strictly on one side, oriented outward.
/// O(n^4); used for the Platonic solids and bipyramids only.
Mesh convexHull(std::vector<Point> points) {
  Mesh mesh;
  mesh.vertices = std::move(points);
  const int n = static_cast<int>(mesh.vertices.size());
  const auto& p = mesh.vertices;
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j)
      for (int k = j + 1; k < n; ++k) {
        const Point normal = cross(p[j] - p[i], p[k] - p[i]);
        int above = 0, below = 0;
        for (int m = 0; m < n; ++m) {
          if (m == i || m == j || m == k) continue;
          const double side = dot(normal, p[m] - p[i]);
          if (side > 1e-9) ++above;
          else if (side < -1e-9) ++below;
          else above = below = 1;  // coplanar: not in general position, not a face
        }
        // All others below the plane: the normal points outward and (i, j, k) is
        // counter-clockwise seen from outside; all above: the reverse.
        if (above == 0) mesh.faces.push_back({i, j, k});
        else if (below == 0) mesh.faces.push_back({i, k, j});
      }
  return mesh;
}

/// Loop's 1->4 split of the topology (one new vertex per edge, at the edge midpoint, or on
/// the unit sphere when `toSphere`). Old vertices keep their valence, new ones have valence 6.
/// Crease tags are not carried (used on untagged meshes only). O(F log F).
Mesh midpointSplit(const Mesh& mesh, bool toSphere) {
  Mesh out;
  out.vertices = mesh.vertices;
  std::map<std::pair<int, int>, int> edgeVertex;
  auto midpoint = [&](int a, int b) {
    const std::pair<int, int> key{std::min(a, b), std::max(a, b)};
    auto it = edgeVertex.find(key);
    if (it != edgeVertex.end()) return it->second;
    Point m = 0.5 * (mesh.vertices[a] + mesh.vertices[b]);
    if (toSphere) m = normalized(m);
    out.vertices.push_back(m);
    const int index = static_cast<int>(out.vertices.size()) - 1;
    edgeVertex.emplace(key, index);
    return index;
  };
  for (const Face& f : mesh.faces) {
    const int m01 = midpoint(f[0], f[1]), m12 = midpoint(f[1], f[2]), m20 = midpoint(f[2], f[0]);
    out.faces.push_back({f[0], m01, m20});
    out.faces.push_back({f[1], m12, m01});
    out.faces.push_back({f[2], m20, m12});
    out.faces.push_back({m01, m12, m20});
  }
  return out;
}

Mesh tetrahedron() {
  Mesh mesh = convexHull({{1, 1, 1}, {1, -1, -1}, {-1, 1, -1}, {-1, -1, 1}});
  mesh.comments = {"Regular tetrahedron: 4 vertices of valence 3, 4 faces."};
  return mesh;
}

Mesh octahedron() {
  Mesh mesh = convexHull({{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}});
  mesh.comments = {"Regular octahedron: 6 vertices of valence 4, 8 faces."};
  return mesh;
}

Mesh icosahedron() {
  const double phi = std::numbers::phi;
  std::vector<Point> points;
  for (double a : {-1.0, 1.0})
    for (double b : {-phi, phi}) {
      points.push_back({0, a, b});
      points.push_back({a, b, 0});
      points.push_back({b, 0, a});
    }
  Mesh mesh = convexHull(points);
  mesh.comments = {"Regular icosahedron: 12 vertices of valence 5, 20 faces."};
  return mesh;
}

/// Torus of revolution, major radius 1, minor radius 0.4, `around` x `across` vertices; each
/// grid quad split along the same diagonal, so every vertex has valence 6.
Mesh torus(int around, int across) {
  Mesh mesh;
  const double major = 1.0, minor = 0.4;
  for (int i = 0; i < around; ++i)
    for (int j = 0; j < across; ++j) {
      const double u = 2.0 * std::numbers::pi * i / around;
      const double v = 2.0 * std::numbers::pi * j / across;
      mesh.vertices.push_back({(major + minor * std::cos(v)) * std::cos(u),
                               (major + minor * std::cos(v)) * std::sin(u), minor * std::sin(v)});
    }
  auto at = [&](int i, int j) { return (i % around) * across + (j % across); };
  for (int i = 0; i < around; ++i)
    for (int j = 0; j < across; ++j) {
      // (u, v) -> (du, dv) is counter-clockwise seen from outside (d/du x d/dv points out).
      mesh.faces.push_back({at(i, j), at(i + 1, j), at(i + 1, j + 1)});
      mesh.faces.push_back({at(i, j), at(i + 1, j + 1), at(i, j + 1)});
    }
  mesh.comments = {"Torus of revolution (R = 1, r = 0.4), " + std::to_string(around) + " x " +
                   std::to_string(across) + " grid, every vertex valence 6 (regular patches only)."};
  return mesh;
}

/// Bipyramid over a regular n-gon (poles of valence n on the unit sphere), split 1->4 once
/// with the new vertices on the unit sphere: two valence-n poles, n valence-4 equator
/// vertices, all other vertices valence 6. After the split every triangle has at most one
/// extraordinary corner, and each pole's patches are exactly the paper's n + 6 nets.
Mesh refinedBipyramid(int n) {
  std::vector<Point> points{{0, 0, 1}, {0, 0, -1}};
  for (int k = 0; k < n; ++k) {
    const double angle = 2.0 * std::numbers::pi * k / n;
    points.push_back({std::cos(angle), std::sin(angle), 0});
  }
  Mesh base = convexHull(points);
  Mesh mesh = midpointSplit(base, /*toSphere=*/true);
  mesh.comments = {"Bipyramid over a regular " + std::to_string(n) +
                       "-gon, split 1->4 once, new vertices on the unit sphere.",
                   "Valences: 2 poles of valence " + std::to_string(n) + ", " + std::to_string(n) +
                       " equator vertices of valence 4, the rest 6."};
  return mesh;
}

/// Closed genus-2 surface: the boundary of a 7 x 4 x 1 slab of voxels with two 2 x 2 holes,
/// each voxel face split into 2 x 2 quads, smoothed (Taubin lambda/mu, which does not shrink)
/// triangulated along the shorter diagonal of each quad, and deformed (waist, bend). Mixed
/// valences.
Mesh doubleTorus() {
  constexpr int kSubdiv = 2;  // quads per voxel side
  constexpr int nx = 7, ny = 4, nz = 1;
  auto solid = [&](int x, int y, int z) {
    if (x < 0 || y < 0 || z < 0 || x >= nx || y >= ny || z >= nz) return false;
    const bool hole = y >= 1 && y <= 2 && ((x >= 1 && x <= 2) || (x >= 4 && x <= 5));
    return !hole;
  };
  Mesh mesh;
  std::map<std::array<int, 3>, int> latticeIndex;  // lattice point (units of 1/kSubdiv) -> vertex
  auto vertexAt = [&](std::array<int, 3> p) {
    auto it = latticeIndex.find(p);
    if (it != latticeIndex.end()) return it->second;
    mesh.vertices.push_back({double(p[0]) / kSubdiv, double(p[1]) / kSubdiv, double(p[2]) / kSubdiv});
    const int index = static_cast<int>(mesh.vertices.size()) - 1;
    latticeIndex.emplace(p, index);
    return index;
  };
  std::vector<std::array<int, 4>> quads;
  for (int x = 0; x < nx; ++x)
    for (int y = 0; y < ny; ++y)
      for (int z = 0; z < nz; ++z) {
        if (!solid(x, y, z)) continue;
        for (int axis = 0; axis < 3; ++axis)
          for (int sign : {-1, 1}) {
            std::array<int, 3> neighbour{x, y, z};
            neighbour[axis] += sign;
            if (solid(neighbour[0], neighbour[1], neighbour[2])) continue;
            // The face of the voxel on side (axis, sign), as kSubdiv x kSubdiv quads. Tangent
            // axes (a, b) are chosen so that a x b points along +axis; flip for sign < 0.
            const int a = (axis + 1) % 3, b = (axis + 2) % 3;
            std::array<int, 3> base{x * kSubdiv, y * kSubdiv, z * kSubdiv};
            if (sign > 0) base[axis] += kSubdiv;
            for (int i = 0; i < kSubdiv; ++i)
              for (int j = 0; j < kSubdiv; ++j) {
                auto corner = [&](int di, int dj) {
                  std::array<int, 3> p = base;
                  p[a] += i + di;
                  p[b] += j + dj;
                  return vertexAt(p);
                };
                std::array<int, 4> quad{corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)};
                if (sign < 0) std::swap(quad[1], quad[3]);
                quads.push_back(quad);
              }
          }
      }
  // Taubin smoothing over the quad graph (edges of the quads only, so that the result does
  // not depend on the later choice of diagonals).
  std::vector<std::set<int>> neighbours(mesh.vertices.size());
  for (const auto& q : quads)
    for (int k = 0; k < 4; ++k) {
      neighbours[q[k]].insert(q[(k + 1) % 4]);
      neighbours[q[(k + 1) % 4]].insert(q[k]);
    }
  auto laplacianStep = [&](double factor) {
    std::vector<Point> next = mesh.vertices;
    for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
      Point average{0, 0, 0};
      for (int w : neighbours[v]) average = average + mesh.vertices[w];
      average = (1.0 / double(neighbours[v].size())) * average;
      next[v] = mesh.vertices[v] + factor * (average - mesh.vertices[v]);
    }
    mesh.vertices = std::move(next);
  };
  for (int iteration = 0; iteration < 12; ++iteration) {
    laplacianStep(0.6);
    laplacianStep(-0.62);
  }
  for (const auto& q : quads) {
    const auto& p = mesh.vertices;
    if (norm(p[q[0]] - p[q[2]]) <= norm(p[q[1]] - p[q[3]]) + 1e-12) {
      mesh.faces.push_back({q[0], q[1], q[2]});
      mesh.faces.push_back({q[0], q[2], q[3]});
    } else {
      mesh.faces.push_back({q[0], q[1], q[3]});
      mesh.faces.push_back({q[1], q[2], q[3]});
    }
  }
  // Centre at the origin, longest side 2.
  Point lo = mesh.vertices.front(), hi = lo;
  for (const Point& p : mesh.vertices)
    for (int c = 0; c < 3; ++c) {
      lo[c] = std::min(lo[c], p[c]);
      hi[c] = std::max(hi[c], p[c]);
    }
  const Point centre = 0.5 * (lo + hi);
  const double scale = 2.0 / std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});
  for (Point& p : mesh.vertices) p = scale * (p - centre);
  // A smooth deformation makes the boxy slab organic: a pinched waist between the holes,
  // tapered ends, a thicker body, and a gentle bend so that no part of it is flat.
  for (Point& p : mesh.vertices) {
    const double x = p[0];
    p[1] *= (1.0 - 0.3 * std::exp(-(x / 0.22) * (x / 0.22))) * (1.0 - 0.3 * x * x * x * x);
    p[2] = 1.6 * p[2] + 0.25 * x * x;
  }
  mesh.comments = {"Demo: a genus-2 surface (double torus). The boundary of a 7 x 4 x 1 voxel",
                   "slab with two 2 x 2 holes, voxel faces split 2 x 2, Taubin-smoothed (12 x",
                   "lambda 0.6 / mu -0.62), quads split along the shorter diagonal, then",
                   "deformed smoothly (pinched waist, tapered ends, thickened, bent)."};
  return mesh;
}

// ---------------------------------------------------------------------------------------------
// Open and tagged meshes (data/open/): boundaries and OpenSubdiv crease/corner tags.

/// Flat-ish open strip: a 12 x 3 vertex grid, gently bent (z = 0.15 sin), 44 triangles.
Mesh strip() {
  Mesh mesh;
  constexpr int nu = 12, nv = 3;
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      const double x = 3.0 * i / (nu - 1);
      mesh.vertices.push_back({x, 0.5 * j, 0.15 * std::sin(2.0 * x)});
    }
  auto at = [&](int i, int j) { return j * nu + i; };
  for (int j = 0; j + 1 < nv; ++j)
    for (int i = 0; i + 1 < nu; ++i) {
      mesh.faces.push_back({at(i, j), at(i + 1, j), at(i + 1, j + 1)});
      mesh.faces.push_back({at(i, j), at(i + 1, j + 1), at(i, j + 1)});
    }
  mesh.comments = {"Open strip: 12 x 3 grid, one boundary loop, boundary vertices of valence 2..4."};
  return mesh;
}

/// Disc: a hexagon fan split 1->4 twice, lifted onto a dome (z = 0.3 (1 - r^2)).
Mesh disc() {
  Mesh mesh;
  mesh.vertices.push_back({0, 0, 0});
  for (int k = 0; k < 6; ++k) {
    const double angle = std::numbers::pi * k / 3.0;
    mesh.vertices.push_back({std::cos(angle), std::sin(angle), 0});
  }
  for (int k = 0; k < 6; ++k) mesh.faces.push_back({0, 1 + k, 1 + (k + 1) % 6});
  mesh = midpointSplit(midpointSplit(mesh, false), false);
  for (Point& p : mesh.vertices) p[2] = 0.3 * (1.0 - p[0] * p[0] - p[1] * p[1]);
  mesh.comments = {"Open disc: a hexagon fan split 1->4 twice, lifted onto a dome;",
                   "one boundary loop of 24 edges, interior valences 6."};
  return mesh;
}

/// Cube [-1,1]^3 with a centre vertex on each face (24 triangles, corners of valence 6,
/// face centres of valence 4). Returns the mesh and the 12 cube edges (vertex pairs).
std::pair<Mesh, std::vector<std::array<int, 3>>> centredCube() {
  Mesh mesh;
  for (int i = 0; i < 8; ++i)
    mesh.vertices.push_back({(i & 1) ? 1.0 : -1.0, (i & 2) ? 1.0 : -1.0, (i & 4) ? 1.0 : -1.0});
  std::vector<std::array<int, 3>> cubeEdges;  // (a, b, axis)
  for (int i = 0; i < 8; ++i)
    for (int axis = 0; axis < 3; ++axis)
      if (!(i & (1 << axis))) cubeEdges.push_back({i, i | (1 << axis), axis});
  for (int axis = 0; axis < 3; ++axis)
    for (int sign : {0, 1}) {
      const int a = (axis + 1) % 3, b = (axis + 2) % 3;
      auto corner = [&](int da, int db) {
        return (sign << axis) | (da << a) | (db << b);
      };
      // Counter-clockwise seen from outside: a x b is +axis, so (0,0)->(1,0)->(1,1)->(0,1)
      // is counter-clockwise on the + side and clockwise on the - side.
      std::array<int, 4> ring{corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)};
      if (!sign) std::swap(ring[1], ring[3]);
      Point centre{0, 0, 0};
      for (int c : ring) centre = centre + 0.25 * mesh.vertices[c];
      mesh.vertices.push_back(centre);
      const int middle = static_cast<int>(mesh.vertices.size()) - 1;
      for (int k = 0; k < 4; ++k) mesh.faces.push_back({middle, ring[k], ring[(k + 1) % 4]});
    }
  return {mesh, cubeEdges};
}

Mesh sharpCube() {
  auto [mesh, cubeEdges] = centredCube();
  for (const auto& e : cubeEdges)
    mesh.tagLines.push_back("t crease 2/1/0 " + std::to_string(e[0]) + " " + std::to_string(e[1]) +
                            " 10");
  for (int v = 0; v < 8; ++v) mesh.tagLines.push_back("t corner 1/1/0 " + std::to_string(v) + " 10");
  mesh.comments = {"Cube with face centres (24 triangles); its 12 edges infinitely sharp",
                   "(t crease ... 10) and its 8 corners tagged as corners (t corner ... 10)."};
  return mesh;
}

Mesh semiSharpCube() {
  auto [mesh, cubeEdges] = centredCube();
  const char* sharpness[3] = {"0.5", "1.5", "3"};  // by the axis the edge runs along
  for (const auto& e : cubeEdges)
    mesh.tagLines.push_back("t crease 2/1/0 " + std::to_string(e[0]) + " " + std::to_string(e[1]) +
                            " " + sharpness[e[2]]);
  mesh.comments = {"Cube with face centres (24 triangles); semi-sharp edges: the 4 edges along x",
                   "have sharpness 0.5, along y 1.5, along z 3."};
  return mesh;
}

/// Open cylinder (tube): 16 x 5 vertices, two boundary loops.
Mesh tube() {
  Mesh mesh;
  constexpr int around = 16, along = 5;
  for (int j = 0; j < along; ++j)
    for (int i = 0; i < around; ++i) {
      const double angle = 2.0 * std::numbers::pi * i / around;
      mesh.vertices.push_back({std::cos(angle), std::sin(angle), 0.5 * j});
    }
  auto at = [&](int i, int j) { return j * around + (i % around); };
  for (int j = 0; j + 1 < along; ++j)
    for (int i = 0; i < around; ++i) {
      mesh.faces.push_back({at(i, j), at(i + 1, j), at(i + 1, j + 1)});
      mesh.faces.push_back({at(i, j), at(i + 1, j + 1), at(i, j + 1)});
    }
  mesh.comments = {"Open tube: 16 x 5 vertices, two boundary loops of 16 edges, interior valence 6."};
  return mesh;
}

// ---------------------------------------------------------------------------------------------
// Output

/// Shortest decimal that reads back as the same double would be max_digits10; 10 significant
/// digits keep the files small and make the output independent of last-ulp differences of
/// libm's sin/cos across platforms. The file, not this program's doubles, is the definition.
std::string formatCoordinate(double x) {
  if (std::fabs(x) < 1e-12) x = 0.0;  // no "-0" or 1e-17 noise from cos(pi/2)
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.10g", x);
  return buffer;
}

void writeObj(const std::filesystem::path& path, const Mesh& mesh) {
  std::ostringstream text;
  text << "# Generated by tools/make_data (cmake --build <build> --target make_data); do not edit.\n";
  for (const std::string& line : mesh.comments) text << "# " << line << "\n";
  text << "# " << mesh.vertices.size() << " vertices, " << mesh.faces.size() << " triangles\n";
  for (const Point& p : mesh.vertices)
    text << "v " << formatCoordinate(p[0]) << " " << formatCoordinate(p[1]) << " "
         << formatCoordinate(p[2]) << "\n";
  for (const Face& f : mesh.faces) text << "f " << f[0] + 1 << " " << f[1] + 1 << " " << f[2] + 1 << "\n";
  for (const std::string& line : mesh.tagLines) text << line << "\n";
  std::filesystem::create_directories(path.parent_path());
  // Write to a temporary name and rename, so an interrupted run leaves the old file intact.
  const std::filesystem::path temporary = path.string() + ".tmp";
  {
    std::ofstream file(temporary, std::ios::binary);
    file << text.str();
    if (!file.flush()) fail(path.string(), "write failed");
  }
  std::filesystem::rename(temporary, path);
  std::printf("wrote %s (%zu vertices, %zu triangles)\n", path.string().c_str(), mesh.vertices.size(),
              mesh.faces.size());
}

/// Rounds the coordinates the way writeObj prints them, so the checks see the written mesh.
Mesh asWritten(Mesh mesh) {
  for (Point& p : mesh.vertices)
    for (double& c : p) c = std::stod(formatCoordinate(c));
  return mesh;
}

void emit(const std::filesystem::path& directory, const std::string& name, const Mesh& mesh,
          bool closed) {
  const Mesh written = asWritten(mesh);
  checkMesh(name, written, closed);
  writeObj(directory / name, mesh);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: make_data OUTPUT_DIR\n");
    return 2;
  }
  const std::filesystem::path out = argv[1];
  emit(out, "tetrahedron.obj", tetrahedron(), true);
  emit(out, "octahedron.obj", octahedron(), true);
  emit(out, "icosahedron.obj", icosahedron(), true);
  emit(out, "torus.obj", torus(24, 12), true);
  for (int n = 3; n <= 12; ++n)
    emit(out, "valence_" + std::to_string(n) + ".obj", refinedBipyramid(n), true);
  Mesh pole = refinedBipyramid(32);
  pole.comments.insert(pole.comments.begin(), "High-valence pole (valence 32).");
  emit(out, "pole_32.obj", pole, true);
  emit(out, "demo.obj", doubleTorus(), true);

  emit(out / "open", "strip.obj", strip(), false);
  emit(out / "open", "disc.obj", disc(), false);
  emit(out / "open", "tube.obj", tube(), false);
  emit(out / "open", "cube_sharp.obj", sharpCube(), true);
  emit(out / "open", "cube_semisharp.obj", semiSharpCube(), true);
  return 0;
}
