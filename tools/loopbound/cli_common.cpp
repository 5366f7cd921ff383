#include "cli_common.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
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

Status checkOutputPath(const std::filesystem::path& output, const std::filesystem::path& input,
                       std::initializer_list<std::string_view> extensions) {
  std::string extension = output.extension().string();
  std::transform(extension.begin(), extension.end(), extension.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (extensions.size() != 0 && std::find(extensions.begin(), extensions.end(), extension) == extensions.end()) {
    std::string allowed;
    for (const std::string_view e : extensions) {
      if (!allowed.empty()) allowed += ' ';
      allowed += e;
    }
    // Built with += only: GCC 12 warns (-Wrestrict, a false positive) on `literal + string&&`.
    std::string message = "unsupported output format '";
    message += extension;
    message += "' (use ";
    message += allowed;
    message += ')';
    return InputError{output.string(), "", message};
  }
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

std::optional<InputError> uniformLevelTooLarge(const TriangleMesh& input, int levels, const std::string& option,
                                               std::size_t bytesPerTriangle) {
  const std::size_t budget = refine::defaultTriangleBudget(bytesPerTriangle);
  const double triangles = static_cast<double>(input.triangles.size()) * std::ldexp(1.0, 2 * levels);
  if (triangles <= static_cast<double>(budget)) return std::nullopt;
  return InputError{input.sourceName, option,
                    "level " + std::to_string(levels) + " has " + std::to_string(static_cast<std::uint64_t>(triangles)) +
                        " triangles, more than fit in memory (" + std::to_string(budget) + "); nothing written"};
}

std::optional<double> parseEps(const std::string& text, double diagonal) {
  if (text.empty()) return std::nullopt;
  const bool percent = text.back() == '%';
  const std::string number = percent ? text.substr(0, text.size() - 1) : text;
  std::size_t used = 0;
  double value = 0.0;
  try {
    value = std::stod(number, &used);
  } catch (const std::exception&) {
    return std::nullopt;
  }
  if (used != number.size() || !(value > 0.0) || !std::isfinite(value)) return std::nullopt;
  return percent ? value / 100.0 * diagonal : value;
}

std::optional<bounds::Parametrization> parseParametrization(std::string_view text) {
  if (text == "exact") return bounds::Parametrization::Exact;
  if (text == "uniform") return bounds::Parametrization::Uniform;
  return std::nullopt;
}

std::optional<bounds::Estimator> parseEstimator(std::string_view text) {
  if (text == "signed") return bounds::Estimator::Signed;
  if (text == "paper") return bounds::Estimator::Paper;
  if (text == "frame") return bounds::Estimator::SignedFrame;
  return std::nullopt;
}

Expected<Refiners> buildRefiners(const TriangleMesh& input, bool tiles, bounds::Parametrization parametrization) {
  Refiners refiners;
  if (tiles) {
    Expected<refine::TileRefiner> built = refine::TileRefiner::build(input);
    if (!built) return built.error();
    refiners.bboxDiagonal = built->boundingBoxDiagonal();
    refiners.tiles.emplace(std::move(*built));
    return refiners;
  }
  refine::BuildOptions build;
  build.parametrization = parametrization;
  Expected<refine::AdaptiveRefiner> built = refine::AdaptiveRefiner::build(input, build);
  if (!built) return built.error();
  refiners.bboxDiagonal = built->boundingBoxDiagonal();
  refiners.adaptive.emplace(std::move(*built));
  return refiners;
}

const char* estimatorName(bounds::Estimator estimator) {
  switch (estimator) {
    case bounds::Estimator::Signed: return "signed";
    case bounds::Estimator::Paper: return "paper";
    case bounds::Estimator::SignedFrame: return "frame";
  }
  return "?";
}

Status writeTextFileAtomic(const std::filesystem::path& path, const std::string& text) {
  std::filesystem::path temporary = path;
  temporary += ".tmp-loopbound";
  {
    std::ofstream out(temporary, std::ios::binary | std::ios::trunc);
    out << text;
    out.flush();
    if (!out) {
      out.close();
      std::error_code ignored;
      std::filesystem::remove(temporary, ignored);
      return InputError{path.string(), "", "cannot write the file"};
    }
  }
  std::error_code error;
  std::filesystem::rename(temporary, path, error);
  if (error) {
    std::error_code ignored;
    std::filesystem::remove(temporary, ignored);
    return InputError{path.string(), "", "cannot rename the temporary file into place: " + error.message()};
  }
  return {};
}

}  // namespace loopbound::cli
