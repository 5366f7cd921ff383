// STL input through OpenMesh's reader (ASCII and binary; it welds equal positions, as STL
// stores each triangle's corners separately). OFF and PLY have their own readers
// (io_off_ply.cpp): OpenMesh's are not safe on malformed input.
//
// OpenMesh's importer builds a half-edge mesh and, when a face would make an edge or a
// vertex non-manifold, silently re-adds it on duplicated vertices. That would hide exactly
// the problems validateMesh must report, so the importer below records the vertices and
// faces *as the reader delivers them* and only forwards to OpenMesh's own importer (whose
// mesh is discarded) so that the readers' other callbacks stay valid.
#include <string>
#include <vector>

#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/IO/importer/ImporterT.hh>
#include <OpenMesh/Core/Mesh/PolyMesh_ArrayKernelT.hh>
#include <OpenMesh/Core/System/omstream.hh>

#include "mesh/io_internal.h"
#include "mesh/triangulate.h"

namespace loopbound::mesh_io {
namespace {

struct PolyTraits : OpenMesh::DefaultTraits {
  using Point = OpenMesh::Vec3d;  // keep double coordinates from PLY
};
using PolyMesh = OpenMesh::PolyMesh_ArrayKernelT<PolyTraits>;

class RecordingImporter final : public OpenMesh::IO::ImporterT<PolyMesh> {
 public:
  using Base = OpenMesh::IO::ImporterT<PolyMesh>;
  explicit RecordingImporter(PolyMesh& mesh) : Base(mesh) {}

  OpenMesh::VertexHandle add_vertex(const OpenMesh::Vec3f& p) override {
    return record(Base::add_vertex(p), Vec3d(p[0], p[1], p[2]));
  }
  OpenMesh::VertexHandle add_vertex(const OpenMesh::Vec3d& p) override {
    return record(Base::add_vertex(p), Vec3d(p[0], p[1], p[2]));
  }
  // The PLY reader adds vertices without a point and sets it afterwards (as float:
  // BaseImporter has no double set_point, so PLY coordinates arrive rounded to float).
  OpenMesh::VertexHandle add_vertex() override { return record(Base::add_vertex(), Vec3d(0.0)); }
  void set_point(OpenMesh::VertexHandle vh, const OpenMesh::Vec3f& p) override {
    if (const Index mine = ours(vh); mine != kInvalidIndex) positions[mine] = Vec3d(p[0], p[1], p[2]);
    Base::set_point(vh, p);
  }
  OpenMesh::FaceHandle add_face(const VHandles& corners) override {
    std::vector<Index> face;
    face.reserve(corners.size());
    for (const auto& vh : corners) face.push_back(ours(vh));
    faces.push_back(std::move(face));
    return Base::add_face(corners);
  }

  std::vector<Vec3d> positions;
  std::vector<std::vector<Index>> faces;  ///< kInvalidIndex for a handle the reader never added

 private:
  // OpenMesh's importer adds vertices of its own (duplicates for complex faces), so its
  // handle indices are mapped to the reader's vertex order explicitly.
  OpenMesh::VertexHandle record(OpenMesh::VertexHandle vh, const Vec3d& p) {
    if (vh.idx() >= 0) {
      if (static_cast<std::size_t>(vh.idx()) >= handleToVertex_.size())
        handleToVertex_.resize(static_cast<std::size_t>(vh.idx()) + 1, kInvalidIndex);
      handleToVertex_[static_cast<std::size_t>(vh.idx())] = static_cast<Index>(positions.size());
    }
    positions.push_back(p);
    return vh;
  }
  Index ours(OpenMesh::VertexHandle vh) const {
    return vh.idx() >= 0 && static_cast<std::size_t>(vh.idx()) < handleToVertex_.size()
               ? handleToVertex_[static_cast<std::size_t>(vh.idx())]
               : kInvalidIndex;
  }
  std::vector<Index> handleToVertex_;
};

/// Silences OpenMesh's stderr chatter (complex-edge warnings) while a read runs.
class QuietOpenMesh {
 public:
  QuietOpenMesh() : wasEnabled_(omerr().is_enabled()) { omerr().disable(); }
  ~QuietOpenMesh() {
    if (wasEnabled_) omerr().enable();
  }
  QuietOpenMesh(const QuietOpenMesh&) = delete;
  QuietOpenMesh& operator=(const QuietOpenMesh&) = delete;

 private:
  bool wasEnabled_;
};

}  // namespace

Expected<TriangleMesh> readStlWithOpenMesh(const std::filesystem::path& path) {
  const std::string name = displayName(path);
  {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) return InputError{name, "", "cannot open: no such file"};
  }
  PolyMesh scratch;
  RecordingImporter importer(scratch);
  OpenMesh::IO::Options options;
  bool ok = false;
  {
    QuietOpenMesh quiet;
    ok = OpenMesh::IO::IOManager().read(path.string(), importer, options);
  }
  if (!ok) return InputError{name, "", "OpenMesh could not read the file (malformed or unsupported variant)"};

  TriangleMesh mesh;
  mesh.sourceName = name;
  mesh.positions = std::move(importer.positions);
  mesh_detail::PolygonList polygons;
  for (std::size_t f = 0; f < importer.faces.size(); ++f) {
    const auto& face = importer.faces[f];
    if (face.size() < 3)
      return InputError{name, "face " + std::to_string(f), "face has " + std::to_string(face.size()) + " vertices"};
    for (Index v : face)
      if (v == kInvalidIndex) return InputError{name, "face " + std::to_string(f), "face refers to an unknown vertex"};
    polygons.corners.insert(polygons.corners.end(), face.begin(), face.end());
    polygons.offsets.push_back(polygons.corners.size());
  }
  // OpenMesh's STL reader returns success with nothing read on truncated or foreign data.
  if (polygons.size() == 0) return InputError{name, "", "no triangles read (empty, truncated or not an STL file)"};
  mesh_detail::triangulatePolygons(polygons, mesh);
  return mesh;
}

}  // namespace loopbound::mesh_io
