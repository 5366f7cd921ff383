// Shared plumbing of the subcommands: exit codes, error messages, reading and validating
// the input, checking the output path before any work is done, timing. No algorithms
// (STYLE.md #11): those live in the library.
#pragma once

#include <chrono>
#include <filesystem>
#include <initializer_list>
#include <optional>
#include <string>
#include <string_view>

#include "loopbound/bounds/estimator.h"
#include "loopbound/bounds/tables.h"
#include "loopbound/core/expected.h"
#include "loopbound/mesh/mesh.h"
#include "loopbound/mesh/validate.h"
#include "loopbound/refine/adaptive.h"
#include "loopbound/refine/tiles.h"

namespace loopbound::cli {

/// Process exit codes (README "CLI"): 0 success; 1 the job failed (an output could not be
/// written, a requested guarantee cannot be met); 2 bad usage or bad input.
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;
inline constexpr int kExitUsage = 2;

/// Prints "loopbound: <file>: <element>: <message>" to stderr and returns kExitUsage.
int reportInputError(const InputError& error);
/// Prints "loopbound: <file>: <element>: <message>" to stderr and returns kExitFailure.
int reportFailure(const InputError& error);

/// Reads `path` (readMesh); a missing or unreadable file is an InputError naming it.
Expected<TriangleMesh> readInput(const std::filesystem::path& path);

/// readInput followed by validateMesh(options).
Expected<TriangleMesh> readValidInput(const std::filesystem::path& path,
                                      const ValidateOptions& options = {});

/// Checks an output path before any expensive work: one of `extensions` (compared
/// case-insensitively; an empty list accepts any), an existing parent directory, not a
/// directory itself, and not the input file (sameFile, so also through links or different
/// spellings). O(1) file-system queries.
Status checkOutputPath(const std::filesystem::path& output, const std::filesystem::path& input,
                       std::initializer_list<std::string_view> extensions = {".obj", ".ply", ".gltf", ".glb"});

/// Wall-clock seconds since construction (steady clock).
class Stopwatch {
 public:
  [[nodiscard]] double seconds() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

 private:
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

/// "0.0123 s" style, 3 significant digits.
std::string formatSeconds(double seconds);

/// Refuses a uniform level of `input` whose 4^levels triangles per face would not fit in
/// memory, at `bytesPerTriangle` of peak memory each (refine::defaultTriangleBudget): an
/// error naming `option`, to be reported with exit 1 before anything is made. O(1).
std::optional<InputError> uniformLevelTooLarge(const TriangleMesh& input, int levels, const std::string& option,
                                               std::size_t bytesPerTriangle);


/// "0.002" -> 0.002 (absolute); "0.2%" -> 0.002 * diagonal (percent of the diagonal of the
/// input control points' bounding box). Nullopt if malformed, not finite or <= 0.
std::optional<double> parseEps(const std::string& text, double diagonal);

/// "exact" | "uniform"; nullopt otherwise.
std::optional<bounds::Parametrization> parseParametrization(std::string_view text);
/// "signed" | "paper" | "frame"; nullopt otherwise.
std::optional<bounds::Estimator> parseEstimator(std::string_view text);
const char* estimatorName(bounds::Estimator estimator);

/// The refiner `refine` and `verify` run: the adaptive one, or with --tiles the tiled one.
struct Refiners {
  std::optional<refine::AdaptiveRefiner> adaptive;
  std::optional<refine::TileRefiner> tiles;
  double bboxDiagonal = 0.0;  ///< of the control points, what --eps percentages refer to
};
/// Builds the adaptive refiner (with `parametrization`) or, if `tiles`, the tiled one.
/// Errors as their build (InputError naming the element).
Expected<Refiners> buildRefiners(const TriangleMesh& input, bool tiles, bounds::Parametrization parametrization);

/// Writes `text` to `path` atomically (temporary file in the same directory, then rename);
/// on failure nothing is left behind and the error names the file.
Status writeTextFileAtomic(const std::filesystem::path& path, const std::string& text);

}  // namespace loopbound::cli
