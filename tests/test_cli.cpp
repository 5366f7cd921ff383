// End-to-end tests of the `loopbound` executable, run as a subprocess: exit codes, messages on
// stderr, refusal to overwrite the input, no partial outputs, and the contents of what it
// writes, checked against independent references (closed-form counts, OpenSubdiv Far, the
// OBJ text itself) rather than against the library the tool calls.
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <numbers>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opensubdiv/far/primvarRefiner.h>
#include <opensubdiv/far/topologyDescriptor.h>

#include "loopbound/core/version.h"
#include "loopbound/mesh/io.h"

namespace {

namespace fs = std::filesystem;

const fs::path kBinary = fs::path(LOOPBOUND_BINARY_DIR) / "tools" / "loopbound" / "loopbound";
const fs::path kData = fs::path(LOOPBOUND_DATA_DIR);

struct RunResult {
  int exitCode = -1;
  std::string out;
  std::string err;
};

std::string readFile(const fs::path& path) {
  std::ifstream file(path, std::ios::binary);
  std::ostringstream text;
  text << file.rdbuf();
  return text.str();
}

void writeFile(const fs::path& path, const std::string& text) {
  std::ofstream file(path, std::ios::binary);
  file << text;
}

std::string shellQuote(const std::string& s) {
  std::string quoted = "'";
  for (char c : s) quoted += (c == '\'') ? std::string("'\\''") : std::string(1, c);
  return quoted + "'";
}

class CliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(fs::exists(kBinary)) << "build the loopbound executable first: " << kBinary;
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() /
           ("loopbound_test_cli_" + std::to_string(getpid()) + "_" + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  /// Runs `loopbound args...` with stdout and stderr captured into files of the temp dir.
  /// `prefix` is shell code placed before the command (ulimit, trap).
  RunResult run(const std::vector<std::string>& args, const std::string& prefix = "") {
    // Built with += only: GCC 12 warns (-Wrestrict, a false positive, PR 105329) on
    // `"literal" + std::string&&` at -O3.
    std::string command = prefix;
    command += "exec ";
    command += shellQuote(kBinary.string());
    for (const std::string& arg : args) {
      command += ' ';
      command += shellQuote(arg);
    }
    const fs::path out = dir_ / ".stdout", err = dir_ / ".stderr";
    command += " > ";
    command += shellQuote(out.string());
    command += " 2> ";
    command += shellQuote(err.string());
    std::string shell = "sh -c ";
    shell += shellQuote(command);
    const int status = std::system(shell.c_str());
    RunResult result;
    result.exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    result.out = readFile(out);
    result.err = readFile(err);
    fs::remove(out);
    fs::remove(err);
    return result;
  }

  /// Files in the temp dir (names only), to prove that nothing stray was left behind.
  std::vector<std::string> listDir() const {
    std::vector<std::string> names;
    for (const auto& entry : fs::directory_iterator(dir_)) names.push_back(entry.path().filename());
    std::sort(names.begin(), names.end());
    return names;
  }

  fs::path dir_;
};

/// The `v`, `vn` and `f` records of an OBJ file written by the tool (triangles only).
struct ObjContents {
  std::vector<std::array<double, 3>> positions;
  std::vector<std::array<double, 3>> normals;
  std::vector<std::array<long, 3>> faces;
};

ObjContents parseObj(const std::string& text) {
  ObjContents obj;
  std::istringstream lines(text);
  std::string line;
  while (std::getline(lines, line)) {
    std::istringstream fields(line);
    std::string tag;
    fields >> tag;
    if (tag == "v" || tag == "vn") {
      std::array<double, 3> p{};
      fields >> p[0] >> p[1] >> p[2];
      (tag == "v" ? obj.positions : obj.normals).push_back(p);
    } else if (tag == "f") {
      std::array<long, 3> f{};
      for (long& index : f) {
        std::string token;
        fields >> token;
        index = std::stol(token.substr(0, token.find('/'))) - 1;
      }
      std::string extra;
      EXPECT_FALSE(fields >> extra) << "not a triangle: " << line;
      obj.faces.push_back(f);
    }
  }
  return obj;
}

// ---------------------------------------------------------------------------------------------
// Usage

TEST_F(CliTest, HelpAndVersionExitZero) {
  RunResult help = run({"--help"});
  EXPECT_EQ(help.exitCode, 0) << help.err;
  EXPECT_NE(help.out.find("info"), std::string::npos) << help.out;
  EXPECT_NE(help.out.find("uniform"), std::string::npos) << help.out;

  RunResult subHelp = run({"uniform", "--help"});
  EXPECT_EQ(subHelp.exitCode, 0) << subHelp.err;
  EXPECT_NE(subHelp.out.find("--levels"), std::string::npos) << subHelp.out;

  RunResult version = run({"--version"});
  EXPECT_EQ(version.exitCode, 0) << version.err;
  EXPECT_NE(version.out.find(loopbound::versionString()), std::string::npos) << version.out;
}

TEST_F(CliTest, BadUsageExitsTwoWithUsage) {
  RunResult none = run({});
  EXPECT_EQ(none.exitCode, 2);
  EXPECT_NE(none.err.find("Usage"), std::string::npos) << none.err;

  RunResult unknown = run({"frobnicate"});
  EXPECT_EQ(unknown.exitCode, 2);
  EXPECT_NE(unknown.err.find("frobnicate"), std::string::npos) << unknown.err;
  EXPECT_NE(unknown.err.find("Usage"), std::string::npos) << unknown.err;
  EXPECT_TRUE(unknown.out.empty()) << unknown.out;

  const std::string ico = (kData / "icosahedron.obj").string();
  RunResult missingOutput = run({"uniform", ico, "--levels", "1"});
  EXPECT_EQ(missingOutput.exitCode, 2);
  EXPECT_NE(missingOutput.err.find("--output"), std::string::npos) << missingOutput.err;

  for (const char* levels : {"-1", "13", "two"}) {
    RunResult bad = run({"uniform", ico, "-o", (dir_ / "out.obj").string(), "--levels", levels});
    EXPECT_EQ(bad.exitCode, 2) << "--levels " << levels << ": " << bad.err;
  }
  EXPECT_TRUE(listDir().empty());
  // More triangles than fit in memory (demo at level 12: 10.5G, above the 2^28 ceiling of
  // any machine's cap): refused at once, nothing written (level 10 had been killed for memory).
  RunResult tooBig = run({"uniform", (kData / "demo.obj").string(), "-o", (dir_ / "out.obj").string(), "--levels", "12"});
  EXPECT_EQ(tooBig.exitCode, 1) << tooBig.err;
  EXPECT_NE(tooBig.err.find("more than fit in memory"), std::string::npos) << tooBig.err;
  EXPECT_TRUE(listDir().empty());

  RunResult badFormat = run({"uniform", ico, "-o", (dir_ / "out.xyz").string(), "--levels", "1"});
  EXPECT_EQ(badFormat.exitCode, 2);
  EXPECT_NE(badFormat.err.find("out.xyz"), std::string::npos) << badFormat.err;
  EXPECT_TRUE(listDir().empty());
}

// ---------------------------------------------------------------------------------------------
// Bad input

TEST_F(CliTest, MissingInputFileExitsTwoNamingIt) {
  const std::string missing = (dir_ / "no_such_mesh.obj").string();
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"info", missing},
        std::vector<std::string>{"uniform", missing, "-o", (dir_ / "out.obj").string(), "-l", "1"}}) {
    RunResult result = run(args);
    EXPECT_EQ(result.exitCode, 2) << args[0];
    EXPECT_NE(result.err.find("loopbound: " + missing + ": "), std::string::npos) << result.err;
  }
  EXPECT_TRUE(listDir().empty());
}

TEST_F(CliTest, BadObjNamesTheLine) {
  const fs::path bad = dir_ / "bad.obj";
  writeFile(bad, "v 0 0 0\nv 1 0 0\nf 1 2 3\n");  // only two vertices: index 3 is out of range
  RunResult result = run({"uniform", bad.string(), "-o", (dir_ / "out.obj").string(), "-l", "1"});
  EXPECT_EQ(result.exitCode, 2);
  EXPECT_NE(result.err.find(bad.string()), std::string::npos) << result.err;
  EXPECT_NE(result.err.find("line 3"), std::string::npos) << result.err;
  EXPECT_EQ(listDir(), std::vector<std::string>{"bad.obj"});
}

TEST_F(CliTest, UniformRefinesOpenAndTaggedMeshesButRefusesNonManifoldOnes) {
  // Open and creased meshes get OpenSubdiv's boundary and crease rules (issue 5; compared
  // with Far in tests/test_creases.cpp); 4^2 triangles per input triangle at level 2.
  for (const char* name : {"strip.obj", "cube_semisharp.obj"}) {
    const fs::path output = dir_ / (std::string("out_") + name);
    RunResult result = run({"uniform", (kData / "open" / name).string(), "-o", output.string(), "-l", "2",
                            "--boundary", "edge-and-corner", "--crease-method", "chaikin"});
    EXPECT_EQ(result.exitCode, 0) << result.err;
    EXPECT_EQ(parseObj(readFile(output)).faces.size(), 16 * parseObj(readFile(kData / "open" / name)).faces.size());
  }
  // Three faces on one edge: a clear error naming the edge, no output.
  const fs::path fan = dir_ / "fan.obj";
  writeFile(fan, "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nf 1 2 3\nf 2 1 4\nf 1 2 5\n");
  RunResult refused = run({"uniform", fan.string(), "-o", (dir_ / "out.obj").string(), "-l", "1"});
  EXPECT_EQ(refused.exitCode, 2) << refused.err;
  EXPECT_NE(refused.err.find("non-manifold"), std::string::npos) << refused.err;
  EXPECT_FALSE(fs::exists(dir_ / "out.obj"));
}

// ---------------------------------------------------------------------------------------------
// Outputs

TEST_F(CliTest, RefusesToOverwriteTheInput) {
  const fs::path input = dir_ / "in.obj";
  fs::copy_file(kData / "tetrahedron.obj", input);
  const std::string before = readFile(input);
  fs::create_directories(dir_ / "sub");
  fs::create_symlink(input, dir_ / "link.obj");
  for (const fs::path& output : {input, dir_ / "sub" / ".." / "in.obj", dir_ / "link.obj"}) {
    RunResult result = run({"uniform", input.string(), "-o", output.string(), "--levels", "1"});
    EXPECT_EQ(result.exitCode, 2) << output;
    EXPECT_NE(result.err.find("overwrite"), std::string::npos) << result.err;
    EXPECT_EQ(readFile(input), before) << "input modified via " << output;
  }
  EXPECT_EQ(listDir(), (std::vector<std::string>{"in.obj", "link.obj", "sub"}));
}

TEST_F(CliTest, FailingWriteLeavesNoPartialFile) {
  // Files may not grow beyond 4 KiB (ulimit -f) and SIGXFSZ is ignored, so the write of the
  // ~250 KB output fails with EFBIG part-way. The command must fail, leave an existing file
  // of that name untouched and leave no temporary behind.
  const fs::path output = dir_ / "out.obj";
  writeFile(output, "previous contents\n");
  RunResult result = run({"uniform", (kData / "icosahedron.obj").string(), "-o", output.string(),
                          "--levels", "4"},
                         "trap '' XFSZ; ulimit -f 4; ");
  EXPECT_EQ(result.exitCode, 1) << result.err;
  EXPECT_NE(result.err.find("out.obj"), std::string::npos) << result.err;
  EXPECT_EQ(readFile(output), "previous contents\n");
  EXPECT_EQ(listDir(), std::vector<std::string>{"out.obj"});
}

TEST_F(CliTest, UniformIcosahedronHas20Times4ToTheLTriangles) {
  for (int levels = 0; levels <= 3; ++levels) {
    const fs::path output = dir_ / ("ico_" + std::to_string(levels) + ".obj");
    RunResult result = run({"uniform", (kData / "icosahedron.obj").string(), "-o",
                            output.string(), "--levels", std::to_string(levels)});
    ASSERT_EQ(result.exitCode, 0) << result.err;
    EXPECT_TRUE(result.out.empty()) << "stdout is for data, the report goes to stderr";
    EXPECT_EQ(result.err.find('\r'), std::string::npos) << "no progress output when not a tty";
    const long triangles = 20L << (2 * levels);
    EXPECT_NE(result.err.find(std::to_string(triangles) + " triangles"), std::string::npos)
        << result.err;
    const ObjContents obj = parseObj(readFile(output));
    EXPECT_EQ(static_cast<long>(obj.faces.size()), triangles);
    EXPECT_EQ(static_cast<long>(obj.positions.size()), triangles / 2 + 2);  // closed, genus 0
    for (const auto& f : obj.faces)
      for (long index : f) ASSERT_TRUE(index >= 0 && index < long(obj.positions.size()));
  }
}

/// OpenSubdiv's uniform Loop refinement of an OBJ triangle mesh to `levels`, vertices at their
/// limit positions: the independent reference for what `uniform` writes.
std::vector<std::array<double, 3>> openSubdivLimit(const ObjContents& input, int levels) {
  using namespace OpenSubdiv;
  struct Point {
    double p[3];
    void Clear(void* = nullptr) { p[0] = p[1] = p[2] = 0.0; }
    void AddWithWeight(const Point& s, double w) {
      for (int c = 0; c < 3; ++c) p[c] += w * s.p[c];
    }
  };
  std::vector<int> vertsPerFace(input.faces.size(), 3), indices;
  for (const auto& f : input.faces)
    for (long index : f) indices.push_back(static_cast<int>(index));
  Far::TopologyDescriptor descriptor;
  descriptor.numVertices = static_cast<int>(input.positions.size());
  descriptor.numFaces = static_cast<int>(input.faces.size());
  descriptor.numVertsPerFace = vertsPerFace.data();
  descriptor.vertIndicesPerFace = indices.data();
  using Factory = Far::TopologyRefinerFactory<Far::TopologyDescriptor>;
  std::unique_ptr<Far::TopologyRefiner> refiner(
      Factory::Create(descriptor, Factory::Options(Sdc::SCHEME_LOOP, Sdc::Options())));
  Far::TopologyRefiner::UniformOptions uniform(levels);
  uniform.fullTopologyInLastLevel = true;
  refiner->RefineUniform(uniform);
  std::vector<Point> current(input.positions.size());
  for (std::size_t v = 0; v < current.size(); ++v)
    for (int c = 0; c < 3; ++c) current[v].p[c] = input.positions[v][c];
  Far::PrimvarRefinerReal<double> primvar(*refiner);
  for (int level = 1; level <= levels; ++level) {
    std::vector<Point> next(refiner->GetLevel(level).GetNumVertices());
    primvar.Interpolate(level, current, next);
    current = std::move(next);
  }
  std::vector<Point> limit(current.size());
  primvar.Limit(current, limit);
  std::vector<std::array<double, 3>> result;
  for (const Point& p : limit) result.push_back({p.p[0], p.p[1], p.p[2]});
  return result;
}

TEST_F(CliTest, UniformWritesOpenSubdivLimitPositionsAndOutwardNormals) {
  // Numbering may differ from OpenSubdiv's, so compare as point sets: every written vertex
  // has an OpenSubdiv limit point within 1e-12 of the bounding-box diagonal, one to one.
  const fs::path input = kData / "octahedron.obj";
  const fs::path output = dir_ / "oct.obj";
  const int levels = 2;
  RunResult result = run({"uniform", input.string(), "-o", output.string(), "--levels",
                          std::to_string(levels), "--normals"});
  ASSERT_EQ(result.exitCode, 0) << result.err;
  const ObjContents written = parseObj(readFile(output));
  const auto reference = openSubdivLimit(parseObj(readFile(input)), levels);
  ASSERT_EQ(written.positions.size(), reference.size());
  const double diagonal = std::sqrt(12.0);  // the octahedron's bounding box is [-1, 1]^3
  std::vector<bool> used(reference.size(), false);
  for (const auto& p : written.positions) {
    std::size_t best = 0;
    double bestDistance = INFINITY;
    for (std::size_t r = 0; r < reference.size(); ++r) {
      const double d = std::hypot(p[0] - reference[r][0], p[1] - reference[r][1], p[2] - reference[r][2]);
      if (d < bestDistance) bestDistance = d, best = r;
    }
    EXPECT_LE(bestDistance, 1e-12 * diagonal);
    EXPECT_FALSE(used[best]) << "two written vertices match one limit point";
    used[best] = true;
  }
  // The octahedron is centred at the origin and its limit surface is convex, so the outward
  // normal at p points away from the origin.
  ASSERT_EQ(written.normals.size(), written.positions.size());
  for (std::size_t v = 0; v < written.normals.size(); ++v) {
    const auto& n = written.normals[v];
    const auto& p = written.positions[v];
    EXPECT_NEAR(std::hypot(n[0], n[1], n[2]), 1.0, 1e-6);
    EXPECT_GT(n[0] * p[0] + n[1] * p[1] + n[2] * p[2], 0.0) << "vertex " << v;
  }

  // --no-limit keeps the control points: at least the original corners move differently.
  const fs::path control = dir_ / "oct_control.obj";
  ASSERT_EQ(run({"uniform", input.string(), "-o", control.string(), "-l", "2", "--no-limit"}).exitCode, 0);
  const ObjContents controlPoints = parseObj(readFile(control));
  ASSERT_EQ(controlPoints.positions.size(), written.positions.size());
  EXPECT_NE(controlPoints.positions, written.positions);
}

// ---------------------------------------------------------------------------------------------
// info

TEST_F(CliTest, InfoJsonCountsTetrahedron) {
  RunResult result = run({"info", (kData / "tetrahedron.obj").string(), "--json"});
  ASSERT_EQ(result.exitCode, 0) << result.err;
  const nlohmann::json info = nlohmann::json::parse(result.out);
  EXPECT_EQ(info["vertices"], 4);
  EXPECT_EQ(info["triangles"], 4);
  EXPECT_EQ(info["edges"], 6);
  EXPECT_EQ(info["boundary_edges"], 0);
  EXPECT_EQ(info["non_manifold_edges"], 0);
  EXPECT_EQ(info["non_manifold_vertices"], 0);
  EXPECT_EQ(info["components"], 1);
  EXPECT_EQ(info["euler_characteristic"], 2);
  EXPECT_EQ(info["genus"], 0);
  EXPECT_EQ(info["valence_histogram"], nlohmann::json({{"3", 4}}));
  EXPECT_NEAR(info["bbox"]["diagonal"].get<double>(), std::sqrt(12.0), 1e-12);  // [-1, 1]^3
  EXPECT_EQ(info["valid"], true);
}

TEST_F(CliTest, InfoTextAndOtherTopologies) {
  RunResult torus = run({"info", (kData / "torus.obj").string()});
  ASSERT_EQ(torus.exitCode, 0) << torus.err;
  EXPECT_NE(torus.out.find("Euler characteristic:  0 (genus 1)"), std::string::npos) << torus.out;
  EXPECT_NE(torus.out.find("valid:                 yes"), std::string::npos) << torus.out;

  RunResult demo = run({"info", (kData / "demo.obj").string(), "--json"});
  ASSERT_EQ(demo.exitCode, 0) << demo.err;
  EXPECT_EQ(nlohmann::json::parse(demo.out)["genus"], 2);

  RunResult strip = run({"info", (kData / "open" / "strip.obj").string(), "--json"});
  ASSERT_EQ(strip.exitCode, 0) << strip.err;
  const nlohmann::json open = nlohmann::json::parse(strip.out);
  // 12 x 3 grid: boundary 2 * (11 + 2) edges and as many vertices; genus undefined.
  EXPECT_EQ(open["boundary_edges"], 26);
  EXPECT_EQ(open["boundary_vertices"], 26);
  EXPECT_EQ(open["genus"], nullptr);

  RunResult creased = run({"info", (kData / "open" / "cube_sharp.obj").string(), "--json"});
  ASSERT_EQ(creased.exitCode, 0) << creased.err;
  EXPECT_EQ(nlohmann::json::parse(creased.out)["crease_edges"], 12);
  EXPECT_EQ(nlohmann::json::parse(creased.out)["corner_vertices"], 8);
}

// ---------------------------------------------------------------------------------------------
// tables

TEST_F(CliTest, TablesJsonIsConsistentWithTheDomainLayout) {
  for (int valence : {3, 5, 6, 12}) {
    RunResult result = run({"tables", "--valence", std::to_string(valence), "--json"});
    ASSERT_EQ(result.exitCode, 0) << result.err;
    const nlohmann::json table = nlohmann::json::parse(result.out);
    EXPECT_EQ(table["valence"], valence);
    EXPECT_EQ(table["param"], "exact");
    // k_n from the limit-point condition (../shared/PAPER.md): (7 - 6c^2) / (1 + 2c^2).
    const double c = std::cos(std::numbers::pi / valence);
    EXPECT_NEAR(table["k"].get<double>(), (7.0 - 6.0 * c * c) / (1.0 + 2.0 * c * c), 1e-12);
    ASSERT_EQ(table["points"].size(), static_cast<std::size_t>(valence + 6));
    // (s, t) are the barycentric coordinates of the domain point in the triangle v0 = (0, 0),
    // v1 = (1, 0), v2 = (cos 2pi/n, sin 2pi/n); E = max |min|, |max|.
    const double v2u = std::cos(2.0 * std::numbers::pi / valence), v2v = std::sin(2.0 * std::numbers::pi / valence);
    for (const nlohmann::json& point : table["points"]) {
      const double s = point["s"], t = point["t"], r = 1.0 - s - t;
      EXPECT_NEAR(t * 1.0 + r * v2u, point["domain"][0].get<double>(), 1e-12) << point;
      EXPECT_NEAR(r * v2v, point["domain"][1].get<double>(), 1e-12) << point;
      EXPECT_LE(point["min"].get<double>(), point["max"].get<double>()) << point;
      EXPECT_GE(point["E"].get<double>(),
                std::max(std::fabs(point["min"].get<double>()), std::fabs(point["max"].get<double>())))
          << point;
    }
  }
  RunResult uniform = run({"tables", "--valence", "7", "--param", "uniform", "--json"});
  ASSERT_EQ(uniform.exitCode, 0) << uniform.err;
  EXPECT_EQ(nlohmann::json::parse(uniform.out)["k"], 1.0);

  RunResult all = run({"tables", "--json"});
  ASSERT_EQ(all.exitCode, 0) << all.err;
  EXPECT_EQ(nlohmann::json::parse(all.out).size(), 62u);  // valences 3..64
}

TEST_F(CliTest, TablesRejectsBadArguments) {
  RunResult outside = run({"tables", "--valence", "129"});
  EXPECT_EQ(outside.exitCode, 2);
  EXPECT_TRUE(outside.out.empty()) << outside.out;
  EXPECT_NE(outside.err.find("--valence 129"), std::string::npos) << outside.err;
  // Above the checked-in tables (64) a valence is computed on demand and says so.
  RunResult onDemand = run({"tables", "--valence", "100", "--json"});
  ASSERT_EQ(onDemand.exitCode, 0) << onDemand.err;
  const nlohmann::json table = nlohmann::json::parse(onDemand.out);
  EXPECT_EQ(table["points"].size(), 106u);
  EXPECT_NE(table["provenance"].get<std::string>().find("on demand"), std::string::npos);
  EXPECT_EQ(run({"tables", "--valence", "2"}).exitCode, 2);
  EXPECT_EQ(run({"tables", "--param", "binary"}).exitCode, 2);
}

TEST_F(CliTest, ProgressIsShownOnATerminal) {
  // script(1) runs the command on a pseudo-terminal; without it there is no tty to test with.
  if (std::system("command -v script > /dev/null 2>&1") != 0) GTEST_SKIP() << "script(1) missing";
  const fs::path output = dir_ / "ico.obj";
  std::string inner = shellQuote(kBinary.string());
  inner += " uniform ";
  inner += shellQuote((kData / "icosahedron.obj").string());
  inner += " -o ";
  inner += shellQuote(output.string());
  inner += " -l 2";
  std::string command = "script -qec ";
  command += shellQuote(inner);
  command += " /dev/null";
  const fs::path captured = dir_ / "tty.txt";
  command += " > ";
  command += shellQuote(captured.string());
  ASSERT_EQ(std::system(command.c_str()), 0);
  const std::string text = readFile(captured);
  EXPECT_NE(text.find("refining to level 2..."), std::string::npos) << text;
  EXPECT_NE(text.find("320 triangles"), std::string::npos) << text;
}

// ---------------------------------------------------------------------------------------------
// The bundled data, as the library's validation sees it (the generator checks it itself too).

TEST_F(CliTest, BundledClosedMeshesAreValidClosedManifolds) {
  int meshes = 0;
  for (const auto& entry : fs::directory_iterator(kData)) {
    if (entry.path().extension() != ".obj") continue;
    ++meshes;
    RunResult result = run({"info", entry.path().string(), "--json"});
    ASSERT_EQ(result.exitCode, 0) << result.err;
    const nlohmann::json info = nlohmann::json::parse(result.out);
    const std::string name = entry.path().filename();
    EXPECT_EQ(info["valid"], true) << name << ": " << info["validation_error"];
    EXPECT_EQ(info["boundary_edges"], 0) << name;
    EXPECT_EQ(info["non_manifold_edges"], 0) << name;
    EXPECT_EQ(info["non_manifold_vertices"], 0) << name;
    EXPECT_EQ(info["components"], 1) << name;
    EXPECT_EQ(info["crease_edges"], 0) << name;
    const int genus = name == "torus.obj" ? 1 : name == "demo.obj" ? 2 : 0;
    EXPECT_EQ(info["genus"], genus) << name;
    EXPECT_EQ(info["edges"].get<long>() * 2, info["triangles"].get<long>() * 3) << name;
  }
  EXPECT_EQ(meshes, 16);  // 3 Platonic solids, torus, valence_3..12, pole_32, demo
  for (int n = 3; n <= 12; ++n) {
    RunResult result = run({"info", (kData / ("valence_" + std::to_string(n) + ".obj")).string(), "--json"});
    ASSERT_EQ(result.exitCode, 0) << result.err;
    const nlohmann::json histogram = nlohmann::json::parse(result.out)["valence_histogram"];
    EXPECT_TRUE(histogram.contains(std::to_string(n))) << n << ": " << histogram;
  }
  for (const char* name : {"strip.obj", "disc.obj", "tube.obj", "cube_sharp.obj", "cube_semisharp.obj"}) {
    RunResult result = run({"info", (kData / "open" / name).string(), "--json"});
    ASSERT_EQ(result.exitCode, 0) << result.err;
    EXPECT_EQ(nlohmann::json::parse(result.out)["valid"], true) << name;
  }
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// refine and verify

namespace {
/// Minimal JSON number lookup for `"key": value` in the tool's pretty-printed output.
double jsonNumber(const std::string& json, const std::string& key) {
  const std::size_t at = json.find("\"" + key + "\"");
  if (at == std::string::npos) return std::nan("");
  return std::stod(json.substr(json.find(':', at) + 1));
}
}  // namespace

TEST_F(CliTest, RefineWritesMeshAndStatsWithinEps) {
  const fs::path output = dir_ / "demo.obj", stats = dir_ / "stats.json";
  RunResult result = run({"refine", (kData / "demo.obj").string(), "-o", output.string(), "--eps", "0.2%",
                          "--stats", stats.string()});
  ASSERT_EQ(result.exitCode, 0) << result.err;
  const std::string json = readFile(stats);
  const ObjContents obj = parseObj(readFile(output));
  EXPECT_EQ(jsonNumber(json, "output_triangles"), static_cast<double>(obj.faces.size()));
  EXPECT_EQ(jsonNumber(json, "output_vertices"), static_cast<double>(obj.positions.size()));
  EXPECT_EQ(jsonNumber(json, "input_faces"), 624.0);
  const double eps = jsonNumber(json, "eps_abs"), diag = jsonNumber(json, "bbox_diag");
  EXPECT_NEAR(eps, 0.002 * diag, 1e-15 * diag);
  EXPECT_GT(jsonNumber(json, "max_bound"), 0.0);
  EXPECT_LE(jsonNumber(json, "max_bound"), eps);
  for (const char* key : {"max_level", "total", "read", "refine", "write"})
    EXPECT_FALSE(std::isnan(jsonNumber(json, key))) << key << " missing in " << json;
  EXPECT_EQ(listDir(), (std::vector<std::string>{"demo.obj", "stats.json"}));
}

TEST_F(CliTest, RefineLookaheadIsRecordedAndBounded) {
  std::array<double, 2> triangles{};
  for (int depth : {0, 1}) {
    const fs::path output = dir_ / "demo.obj", stats = dir_ / "stats.json";
    RunResult result = run({"refine", (kData / "demo.obj").string(), "-o", output.string(), "--eps", "0.5%",
                            "--lookahead", std::to_string(depth), "--stats", stats.string()});
    ASSERT_EQ(result.exitCode, 0) << result.err;
    const std::string json = readFile(stats);
    EXPECT_EQ(jsonNumber(json, "lookahead"), static_cast<double>(depth));
    EXPECT_LE(jsonNumber(json, "max_bound"), jsonNumber(json, "eps_abs"));
    triangles[static_cast<std::size_t>(depth)] = jsonNumber(json, "output_triangles");
  }
  EXPECT_LT(triangles[1], triangles[0]);  // demo at 0.5%: 2,496 against 3,932
  RunResult refused = run({"refine", (kData / "demo.obj").string(), "-o", (dir_ / "x.obj").string(), "--eps",
                           "0.5%", "--lookahead", "3"});
  EXPECT_EQ(refused.exitCode, 2);
  EXPECT_FALSE(fs::exists(dir_ / "x.obj"));
}

TEST_F(CliTest, RefineParametricBoundsAreRecorded) {
  std::array<double, 2> triangles{}, distanceForm{};
  for (int parametric : {0, 1}) {
    const fs::path output = dir_ / "demo.obj", stats = dir_ / "stats.json";
    std::vector<std::string> args{"refine", (kData / "demo.obj").string(), "-o", output.string(), "--eps", "0.5%",
                                  "--stats", stats.string()};
    if (parametric) args.push_back("--parametric-bounds");
    RunResult result = run(args);
    ASSERT_EQ(result.exitCode, 0) << result.err;
    const std::string json = readFile(stats);
    EXPECT_NE(json.find(parametric ? "\"parametric_bounds\": true" : "\"parametric_bounds\": false"), std::string::npos)
        << json;
    EXPECT_LE(jsonNumber(json, "max_bound"), jsonNumber(json, "eps_abs"));
    triangles[static_cast<std::size_t>(parametric)] = jsonNumber(json, "output_triangles");
    distanceForm[static_cast<std::size_t>(parametric)] = jsonNumber(json, "distance_form_triangles");
  }
  EXPECT_LT(triangles[0], triangles[1]);  // demo at 0.5%: 2,496 against 2,956
  EXPECT_GT(distanceForm[0], 0.0);
  EXPECT_EQ(distanceForm[1], 0.0);
}

TEST_F(CliTest, RefineTilesWritesWithinEpsAndRefusesWhatItCannotDo) {
  const fs::path output = dir_ / "demo.obj", stats = dir_ / "stats.json";
  RunResult result = run({"refine", (kData / "demo.obj").string(), "-o", output.string(), "--eps", "0.2%", "--tiles",
                          "--stats", stats.string()});
  ASSERT_EQ(result.exitCode, 0) << result.err;
  const std::string json = readFile(stats);
  EXPECT_NE(json.find("\"tiles\": true"), std::string::npos) << json;
  // Distance forms on the level-1 faces kept whole (the default); --parametric-bounds: none,
  // and more triangles (demo at 0.2%: 15,340 against 17,048).
  EXPECT_NE(json.find("\"parametric_bounds\": false"), std::string::npos) << json;
  EXPECT_GT(jsonNumber(json, "distance_form_triangles"), 0.0) << json;
  EXPECT_LE(jsonNumber(json, "max_bound"), jsonNumber(json, "eps_abs"));
  {
    const fs::path parametricStats = dir_ / "parametric.json";
    RunResult parametric = run({"refine", (kData / "demo.obj").string(), "-o", (dir_ / "p.obj").string(), "--eps", "0.2%",
                                "--tiles", "--parametric-bounds", "--stats", parametricStats.string()});
    ASSERT_EQ(parametric.exitCode, 0) << parametric.err;
    const std::string p = readFile(parametricStats);
    EXPECT_NE(p.find("\"parametric_bounds\": true"), std::string::npos) << p;
    EXPECT_EQ(jsonNumber(p, "distance_form_triangles"), 0.0) << p;
    EXPECT_GT(jsonNumber(p, "output_triangles"), jsonNumber(json, "output_triangles"));
  }
  const ObjContents obj = parseObj(readFile(output));
  EXPECT_EQ(jsonNumber(json, "output_triangles"), static_cast<double>(obj.faces.size()));
  // Closed: every directed edge once, with its reverse.
  std::set<std::pair<long, long>> edges;
  for (const auto& f : obj.faces)
    for (int k = 0; k < 3; ++k) EXPECT_TRUE(edges.insert({f[static_cast<std::size_t>(k)], f[static_cast<std::size_t>((k + 1) % 3)]}).second);
  for (const auto& [a, b] : edges) EXPECT_TRUE(edges.count({b, a})) << a << "-" << b;

  {
    RunResult refused = run({"refine", (kData / "demo.obj").string(), "-o", (dir_ / "x.obj").string(), "--eps", "0.5%",
                             "--tiles", "--view-eps", "2", "--camera", "0,0,5,0,0,0"});
    EXPECT_EQ(refused.exitCode, 2);
    EXPECT_NE(refused.err.find("--view-eps"), std::string::npos) << refused.err;
  }
  // --normals: one unit normal per vertex, outward on the octahedron's convex limit surface
  // (centred at the origin).
  const fs::path withNormals = dir_ / "normals.obj";
  RunResult normals = run({"refine", (kData / "octahedron.obj").string(), "-o", withNormals.string(), "--eps", "0.1%",
                           "--tiles", "--normals"});
  ASSERT_EQ(normals.exitCode, 0) << normals.err;
  const ObjContents octahedron = parseObj(readFile(withNormals));
  ASSERT_EQ(octahedron.normals.size(), octahedron.positions.size());
  ASSERT_GT(octahedron.positions.size(), 1000u);
  for (std::size_t v = 0; v < octahedron.normals.size(); ++v) {
    const auto& n = octahedron.normals[v];
    const auto& p = octahedron.positions[v];
    EXPECT_NEAR(std::hypot(n[0], n[1], n[2]), 1.0, 1e-6);
    EXPECT_GT(n[0] * p[0] + n[1] * p[1] + n[2] * p[2], 0.0) << "vertex " << v;
  }
  // --max-triangles caps the tiles too: over it, exit 1 and no output.
  {
    RunResult capped = run({"refine", (kData / "demo.obj").string(), "-o", (dir_ / "capped.obj").string(), "--eps", "0.2%",
                            "--tiles", "--max-triangles", "100"});
    EXPECT_EQ(capped.exitCode, 1) << capped.err;
    EXPECT_NE(capped.err.find("above the cap of 100"), std::string::npos) << capped.err;
    EXPECT_FALSE(fs::exists(dir_ / "capped.obj"));
  }
  // An open mesh (general faces along its boundary): refined, with its boundary; with
  // boundary interpolation "none" refused, naming the tag, and nothing written.
  const fs::path open = dir_ / "open.obj", openOut = dir_ / "open_out.obj";
  writeFile(open, "v 0 0 0\nv 1 0 0\nv 0 1 0.2\nv 1 1 0\nf 1 2 3\nf 2 4 3\n");
  RunResult openResult = run({"refine", open.string(), "-o", openOut.string(), "--eps", "0.5%", "--tiles"});
  ASSERT_EQ(openResult.exitCode, 0) << openResult.err;
  EXPECT_GT(parseObj(readFile(openOut)).faces.size(), 2u);
  const fs::path none = dir_ / "none.obj";
  writeFile(none, "v 0 0 0\nv 1 0 0\nv 0 1 0.2\nv 1 1 0\nf 1 2 3\nf 2 4 3\nt interpolateboundary 1/0/0 0\n");
  RunResult refused = run({"refine", none.string(), "-o", (dir_ / "x.obj").string(), "--eps", "0.5%", "--tiles"});
  EXPECT_EQ(refused.exitCode, 2);
  EXPECT_NE(refused.err.find("interpolateboundary"), std::string::npos) << refused.err;
  EXPECT_FALSE(fs::exists(dir_ / "x.obj"));
}

TEST_F(CliTest, RefineThatCannotMeetEpsExitsOneWithoutOutput) {
  const fs::path output = dir_ / "out.obj";
  RunResult result = run({"refine", (kData / "pole_32.obj").string(), "-o", output.string(), "--eps", "0.0001%",
                          "--max-level", "2"});
  EXPECT_EQ(result.exitCode, 1) << result.err;
  EXPECT_NE(result.err.find("cannot be met"), std::string::npos) << result.err;
  EXPECT_TRUE(listDir().empty());
  result = run({"refine", (kData / "demo.obj").string(), "-o", output.string(), "--eps", "1e-9", "--max-level", "0"});
  EXPECT_EQ(result.exitCode, 1) << result.err;
  EXPECT_TRUE(listDir().empty());
}

// glTF stores float32 positions: far from the origin the rounding takes a good part of eps,
// and refine must leave room for it (output_rounding in the stats, included in max_bound).
TEST_F(CliTest, RefineToGltfLeavesRoomForFloat32Rounding) {
  using namespace loopbound;
  Expected<TriangleMesh> demo = readMesh(kData / "demo.obj");
  ASSERT_TRUE(demo.ok());
  TriangleMesh far = *demo;
  for (Vec3d& p : far.positions) p.x += 1e5;  // float32 spacing 2^-7 there
  const fs::path input = dir_ / "far.obj";
  ASSERT_TRUE(writeMesh(input, far).ok());
  std::array<double, 2> triangles{};
  for (const char* name : {"far_out.obj", "far_out.glb"}) {
    const fs::path output = dir_ / name, stats = dir_ / "stats.json";
    RunResult result = run({"refine", input.string(), "-o", output.string(), "--eps", "0.5%", "--stats", stats.string()});
    ASSERT_EQ(result.exitCode, 0) << result.err;
    const std::string json = readFile(stats);
    const bool gltf = output.extension() == ".glb";
    const double rounding = jsonNumber(json, "output_rounding"), eps = jsonNumber(json, "eps_abs");
    if (gltf) {
      EXPECT_GT(rounding, 0.25 * eps);  // 2^-8 per x against eps 0.012
      EXPECT_GE(jsonNumber(json, "max_bound"), rounding);
      Expected<TriangleMesh> back = readMesh(output, ReadOptions{.weldGltfVertices = false});
      ASSERT_TRUE(back.ok()) << back.error().what();
      EXPECT_EQ(float32Displacement(back->positions), 0.0);  // float values stay put
    } else {
      EXPECT_EQ(rounding, 0.0);
    }
    EXPECT_LE(jsonNumber(json, "max_bound"), eps);
    triangles[gltf] = jsonNumber(json, "output_triangles");
  }
  EXPECT_GT(triangles[1], triangles[0]);

  // Rounding that leaves nothing of eps: exit 1, nothing written.
  RunResult tight = run({"refine", input.string(), "-o", (dir_ / "tight.glb").string(), "--eps", "0.003"});
  EXPECT_EQ(tight.exitCode, 1) << tight.err;
  EXPECT_NE(tight.err.find("output rounding"), std::string::npos) << tight.err;
  EXPECT_FALSE(fs::exists(dir_ / "tight.glb"));
  // An unused vertex is no control point: however far away, it neither widens the rounding
  // nor stops the glTF output.
  TriangleMesh loose = far;
  loose.positions.push_back(Vec3d(1e39, 0.0, 0.0));
  const fs::path looseInput = dir_ / "loose.obj", looseStats = dir_ / "loose.json";
  ASSERT_TRUE(writeMesh(looseInput, loose).ok());
  RunResult withLoose = run({"refine", looseInput.string(), "-o", (dir_ / "loose.glb").string(), "--eps", "0.5%",
                             "--stats", looseStats.string()});
  ASSERT_EQ(withLoose.exitCode, 0) << withLoose.err;
  EXPECT_LT(jsonNumber(readFile(looseStats), "output_rounding"), 0.01);
  // Coordinates float32 cannot hold: exit 2 naming the input.
  for (Vec3d& p : far.positions) p *= 1e39;
  const fs::path huge = dir_ / "huge.obj";
  ASSERT_TRUE(writeMesh(huge, far).ok());
  RunResult refused = run({"refine", huge.string(), "-o", (dir_ / "huge.glb").string(), "--eps", "0.5%"});
  EXPECT_EQ(refused.exitCode, 2) << refused.err;
  EXPECT_NE(refused.err.find("huge.obj"), std::string::npos) << refused.err;
  EXPECT_NE(refused.err.find("float32"), std::string::npos) << refused.err;
  EXPECT_FALSE(fs::exists(dir_ / "huge.glb"));
}

TEST_F(CliTest, RefineRejectsBadEps) {
  const fs::path output = dir_ / "out.obj";
  for (const char* eps : {"0", "-1", "abc", "%", "1e999"}) {
    RunResult result = run({"refine", (kData / "demo.obj").string(), "-o", output.string(), "--eps", eps});
    EXPECT_EQ(result.exitCode, 2) << eps << ": " << result.err;
  }
  EXPECT_TRUE(listDir().empty());
}

TEST_F(CliTest, RefinesAndVerifiesOpenAndCreasedMeshes) {
  // Issue 5: boundaries, sharp and semi-sharp creases, corners.
  for (const char* name : {"disc.obj", "cube_sharp.obj", "cube_semisharp.obj"}) {
    const fs::path output = dir_ / (std::string("refined_") + name);
    RunResult refined = run({"refine", (kData / "open" / name).string(), "-o", output.string(), "--eps", "0.2%"});
    ASSERT_EQ(refined.exitCode, 0) << name << ": " << refined.err;
    EXPECT_FALSE(parseObj(readFile(output)).faces.empty());
    RunResult verified = run({"verify", (kData / "open" / name).string(), "--eps", "0.2%", "--samples", "4"});
    EXPECT_EQ(verified.exitCode, 0) << name << ": " << verified.err << verified.out;
    EXPECT_NE(verified.out.find("\"passed\": true"), std::string::npos) << verified.out;
  }
}

TEST_F(CliTest, RefineRefusesBoundaryInterpolationNone) {
  // OpenSubdiv's VTX_BOUNDARY_NONE turns boundary faces into holes: not modelled, refused.
  const fs::path input = dir_ / "none.obj";
  std::ofstream(input) << readFile(kData / "open" / "disc.obj") << "t interpolateboundary 1/0/0 0\n";
  const fs::path output = dir_ / "out.obj";
  RunResult result = run({"refine", input.string(), "-o", output.string(), "--eps", "0.1%"});
  EXPECT_EQ(result.exitCode, 2) << result.err;
  EXPECT_NE(result.err.find("none.obj"), std::string::npos) << result.err;
  EXPECT_FALSE(fs::exists(output));
}

TEST_F(CliTest, RefineRefusesChaikinSharpnessBeyondMemoryAtOnce) {
  // Chaikin's method refines the whole mesh ceil(sharpness) times before bounding: demo with
  // every edge at sharpness 9 would need 163M faces first (it had been killed for memory
  // after 87 s). Refused at once, naming the tags; sharpness 2 still refines.
  std::string tagged = readFile(kData / "demo.obj"), mild = tagged;
  {
    loopbound::Expected<loopbound::TriangleMesh> demo = loopbound::readMesh((kData / "demo.obj").string());
    ASSERT_TRUE(demo.ok());
    for (const loopbound::Triangle& t : demo->triangles)
      for (int k = 0; k < 3; ++k)
        if (t[k] < t[(k + 1) % 3]) {
          tagged += "t crease 2/1/0 " + std::to_string(t[k]) + " " + std::to_string(t[(k + 1) % 3]) + " 9\n";
          mild += "t crease 2/1/0 " + std::to_string(t[k]) + " " + std::to_string(t[(k + 1) % 3]) + " 2\n";
        }
  }
  const fs::path input = dir_ / "chaikin9.obj", mildInput = dir_ / "chaikin2.obj", output = dir_ / "out.obj";
  writeFile(input, tagged + "t creasemethod 0/0/1 chaikin\n");
  writeFile(mildInput, mild + "t creasemethod 0/0/1 chaikin\n");
  RunResult refused = run({"refine", input.string(), "-o", output.string(), "--eps", "0.5%"});
  EXPECT_EQ(refused.exitCode, 2) << refused.err;
  EXPECT_NE(refused.err.find("chaikin9.obj: tags:"), std::string::npos) << refused.err;
  EXPECT_NE(refused.err.find("Chaikin"), std::string::npos) << refused.err;
  EXPECT_FALSE(fs::exists(output));
  RunResult refined = run({"refine", mildInput.string(), "-o", output.string(), "--eps", "0.5%"});
  EXPECT_EQ(refined.exitCode, 0) << refined.err;
  EXPECT_TRUE(fs::exists(output));
}

TEST_F(CliTest, RenderWritesAPngAndRefusesAUniformLevelBeyondMemory) {
  const fs::path image = dir_ / "ico.png";
  RunResult rendered = run({"render", (kData / "icosahedron.obj").string(), "-o", image.string(), "--eps", "1%",
                            "--size", "64x48"});
  EXPECT_EQ(rendered.exitCode, 0) << rendered.err;
  EXPECT_EQ(readFile(image).substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  fs::remove(image);
  // Demo at uniform level 10 is 654M triangles (above the 2^28 ceiling of any machine's cap):
  // refused before anything is made (it had been killed for memory).
  RunResult tooBig = run({"render", (kData / "demo.obj").string(), "-o", image.string(), "--uniform", "10"});
  EXPECT_EQ(tooBig.exitCode, 1) << tooBig.err;
  EXPECT_NE(tooBig.err.find("--uniform: level 10"), std::string::npos) << tooBig.err;
  EXPECT_TRUE(listDir().empty());
}

TEST_F(CliTest, VerifyPassesAndReportsBothDirections) {
  const fs::path report = dir_ / "report.json";
  RunResult result = run({"verify", (kData / "valence_7.obj").string(), "--eps", "0.5%", "--samples", "4",
                          "--report", report.string()});
  ASSERT_EQ(result.exitCode, 0) << result.err << result.out;
  const std::string json = readFile(report);
  EXPECT_EQ(json, result.out);
  EXPECT_NE(json.find("\"passed\": true"), std::string::npos) << json;
  const double eps = jsonNumber(json, "eps_abs");
  EXPECT_GT(jsonNumber(json, "samples"), 0.0);
  EXPECT_LE(jsonNumber(json, "max_distance"), eps);
  EXPECT_EQ(jsonNumber(json, "bound_violations"), 0.0);
}

TEST_F(CliTest, RefineViewDependentNeedsCameraAndRefinesNearTheEyeMore) {
  const fs::path output = dir_ / "view.obj";
  RunResult result = run({"refine", (kData / "demo.obj").string(), "-o", output.string(), "--view-eps", "1"});
  EXPECT_EQ(result.exitCode, 2) << result.err;  // no camera
  EXPECT_NE(result.err.find("--camera"), std::string::npos) << result.err;
  // Far camera: few pixels per unit, so fewer triangles than a near one. (At distance 40
  // the input's own triangles meet 0.5 pixels: no refinement to compare.)
  std::size_t triangles[2] = {0, 0};
  const char* cameras[2] = {"0,0,20,0,0,0", "0,0,4,0,0,0"};
  for (int k = 0; k < 2; ++k) {
    result = run({"refine", (kData / "demo.obj").string(), "-o", output.string(), "--view-eps", "0.5", "--camera",
                  cameras[k], "--size", "640x480"});
    ASSERT_EQ(result.exitCode, 0) << result.err;
    triangles[k] = parseObj(readFile(output)).faces.size();
  }
  EXPECT_GT(triangles[0], 624u);
  EXPECT_LT(triangles[0], triangles[1]);
}
