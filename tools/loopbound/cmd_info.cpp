// `loopbound info IN [--json]`: counts, valence histogram, boundary / non-manifold / crease
// counts, components, Euler characteristic, bounding box, and whether the mesh passes
// validation. Works on invalid meshes too (that is what it is for); exits 2 only when the
// file cannot be read at all.
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "cli_common.h"
#include "commands.h"
#include "loopbound/mesh/validate.h"

namespace loopbound::cli {
namespace {

struct InfoOptions {
  std::string input;
  bool json = false;
};

/// Genus of a closed, manifold, connected mesh (chi = 2 - 2g); -1 when not defined.
long genusOf(const MeshInfo& info) {
  const bool closedManifold =
      info.boundaryEdges == 0 && info.nonManifoldEdges == 0 && info.nonManifoldVertices == 0;
  if (!closedManifold || info.components != 1 || info.eulerCharacteristic > 2 ||
      (2 - info.eulerCharacteristic) % 2 != 0)
    return -1;
  return (2 - info.eulerCharacteristic) / 2;
}

nlohmann::json toJson(const TriangleMesh& mesh, const MeshInfo& info, const Status& valid) {
  nlohmann::json histogram = nlohmann::json::object();
  for (const auto& [valence, count] : info.valenceHistogram) histogram[std::to_string(valence)] = count;
  const long genus = genusOf(info);
  return {
      {"file", mesh.sourceName},
      {"vertices", info.vertices},
      {"triangles", info.triangles},
      {"polygons_triangulated", mesh.polygonsTriangulated},
      {"edges", info.edges},
      {"boundary_edges", info.boundaryEdges},
      {"boundary_vertices", info.boundaryVertices},
      {"non_manifold_edges", info.nonManifoldEdges},
      {"non_manifold_vertices", info.nonManifoldVertices},
      {"crease_edges", info.creaseEdges},
      {"corner_vertices", info.cornerVertices},
      {"components", info.components},
      {"euler_characteristic", info.eulerCharacteristic},
      {"genus", genus >= 0 ? nlohmann::json(genus) : nlohmann::json(nullptr)},
      {"valence_histogram", histogram},
      {"bbox",
       {{"min", {info.boundsMin.x, info.boundsMin.y, info.boundsMin.z}},
        {"max", {info.boundsMax.x, info.boundsMax.y, info.boundsMax.z}},
        {"diagonal", info.boundsDiagonal}}},
      {"valid", valid.ok()},
      {"validation_error", valid.ok() ? nlohmann::json(nullptr) : nlohmann::json(valid.error().what())},
  };
}

void printText(const TriangleMesh& mesh, const MeshInfo& info, const Status& valid) {
  std::printf("file:                  %s\n", mesh.sourceName.c_str());
  std::printf("vertices:              %zu\n", info.vertices);
  std::printf("triangles:             %zu", info.triangles);
  if (mesh.polygonsTriangulated > 0)
    std::printf(" (%zu polygons triangulated)", mesh.polygonsTriangulated);
  std::printf("\nedges:                 %zu\n", info.edges);
  std::printf("boundary:              %zu edges, %zu vertices\n", info.boundaryEdges,
              info.boundaryVertices);
  std::printf("non-manifold:          %zu edges, %zu vertices\n", info.nonManifoldEdges,
              info.nonManifoldVertices);
  std::printf("tags:                  %zu crease edges, %zu corner vertices\n", info.creaseEdges,
              info.cornerVertices);
  std::printf("components:            %zu\n", info.components);
  std::printf("Euler characteristic:  %ld", info.eulerCharacteristic);
  if (const long genus = genusOf(info); genus >= 0) std::printf(" (genus %ld)", genus);
  std::printf("\nvalence histogram:    ");
  for (const auto& [valence, count] : info.valenceHistogram) std::printf(" %d:%zu", valence, count);
  std::printf("\nbounding box:          (%.6g, %.6g, %.6g) .. (%.6g, %.6g, %.6g)\n", info.boundsMin.x,
              info.boundsMin.y, info.boundsMin.z, info.boundsMax.x, info.boundsMax.y,
              info.boundsMax.z);
  std::printf("bounding-box diagonal: %.6g\n", info.boundsDiagonal);
  std::printf("valid:                 %s\n", valid.ok() ? "yes" : ("no: " + valid.error().what()).c_str());
}

int runInfo(const InfoOptions& options) {
  Expected<TriangleMesh> mesh = readInput(options.input);
  if (!mesh) return reportInputError(mesh.error());
  const MeshInfo info = computeMeshInfo(*mesh);
  const Status valid = validateMesh(*mesh);
  if (options.json)
    std::cout << toJson(*mesh, info, valid).dump(2) << "\n";
  else
    printText(*mesh, info, valid);
  return kExitOk;
}

}  // namespace

Command registerInfo(CLI::App& parent) {
  auto options = std::make_shared<InfoOptions>();
  CLI::App* command = parent.add_subcommand(
      "info", "Counts, valences, boundary/crease counts, Euler characteristic, bounding box");
  command->add_option("IN", options->input, "Input mesh (.obj .gltf .glb .off .ply .stl)")->required();
  command->add_flag("--json", options->json, "Print JSON instead of text");
  return {command, [options] { return runInfo(*options); }};
}

}  // namespace loopbound::cli
