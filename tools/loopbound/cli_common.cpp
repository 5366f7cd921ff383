#include "cli_common.h"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <system_error>

#include "loopbound/mesh/io.h"

namespace loopbound::cli {

int reportInputError(const InputError& error) {
  std::fprintf(stderr, "loopbound: %s\n", error.what().c_str());
  return kExitUsage;
}

int reportFailure(const InputError& error) {
  std::fprintf(stderr, "loopbound: %s\n", error.what().c_str());
  return kExitFailure;
}

Expected<TriangleMesh> readInput(const std::filesystem::path& path) {
  // Checked here so the message is the same for every reader (OBJ, glTF, OpenMesh formats).
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (!std::filesystem::exists(status))
    return InputError{path.string(), "", "no such file"};
  if (std::filesystem::is_directory(status))
    return InputError{path.string(), "", "is a directory, not a mesh file"};
  return readMesh(path);
}

Expected<TriangleMesh> readValidInput(const std::filesystem::path& path,
                                      const ValidateOptions& options) {
  Expected<TriangleMesh> mesh = readInput(path);
  if (!mesh) return mesh;
  if (Status valid = validateMesh(*mesh, options); !valid) return valid.error();
  return mesh;
}

Status checkOutputPath(const std::filesystem::path& output, const std::filesystem::path& input) {
  std::string extension = output.extension().string();
  std::transform(extension.begin(), extension.end(), extension.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (extension != ".obj" && extension != ".ply" && extension != ".gltf" && extension != ".glb")
    return InputError{output.string(), "",
                      "unsupported output format '" + extension + "' (use .obj .ply .gltf .glb)"};
  std::error_code ec;
  if (std::filesystem::is_directory(output, ec))
    return InputError{output.string(), "", "is a directory"};
  const std::filesystem::path parent =
      output.has_parent_path() ? output.parent_path() : std::filesystem::path(".");
  if (!std::filesystem::is_directory(parent, ec))
    return InputError{output.string(), "", "output directory does not exist"};
  if (sameFile(output, input))
    return InputError{output.string(), "", "refusing to overwrite the input file"};
  return Status::success();
}

std::string formatSeconds(double seconds) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.3g s", seconds);
  return buffer;
}

}  // namespace loopbound::cli
