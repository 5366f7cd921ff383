// glTF 2.0 input and output through tinygltf (the one translation unit that compiles
// its implementation). Images are never decoded: only geometry is read, and the stb
// implementation stays out of this library (the render module owns stb_image_write).
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <limits>
#include <set>
#include <sstream>
#include <string>
#include <unordered_map>
#include <vector>

#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/quaternion.hpp>
#include <glm/gtc/type_ptr.hpp>
#include <glm/mat3x3.hpp>
#include <glm/mat4x4.hpp>

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wall"
#pragma GCC diagnostic ignored "-Wextra"
#pragma GCC diagnostic ignored "-Wpedantic"
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wcast-align"
#define TINYGLTF_IMPLEMENTATION
#define TINYGLTF_NO_STB_IMAGE
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
#include <tiny_gltf.h>
#pragma GCC diagnostic pop

#include "mesh/io_internal.h"

namespace loopbound::mesh_io {
namespace {

constexpr int kModeTriangles = 4;

/// Keeps images as undecoded bytes: geometry is all we need, and decoding would pull in stb.
bool keepImageUndecoded(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int,
                        void*) {
  return true;
}

class GltfReader {
 public:
  GltfReader(const tinygltf::Model& model, std::string file, const ReadOptions& options)
      : model_(model), file_(std::move(file)), options_(options) {}

  Expected<TriangleMesh> run() {
    mesh_.sourceName = file_;
    std::vector<int> roots;
    if (!model_.scenes.empty()) {
      const int scene = model_.defaultScene >= 0 ? model_.defaultScene : 0;
      if (scene >= static_cast<int>(model_.scenes.size()))
        return fail("scene " + std::to_string(scene), "default scene does not exist");
      roots = model_.scenes[static_cast<std::size_t>(scene)].nodes;
    } else {
      // No scene: every node that is nobody's child is a root.
      std::vector<bool> isChild(model_.nodes.size(), false);
      for (const auto& node : model_.nodes)
        for (int c : node.children)
          if (c >= 0 && c < static_cast<int>(isChild.size())) isChild[static_cast<std::size_t>(c)] = true;
      for (std::size_t n = 0; n < model_.nodes.size(); ++n)
        if (!isChild[n]) roots.push_back(static_cast<int>(n));
    }
    for (int root : roots)
      if (auto status = visit(root, glm::dmat4(1.0), 0); !status.ok()) return status.error();
    if (mesh_.triangles.empty())
      return InputError{file_, "", "no TRIANGLES primitive in the default scene"};
    return std::move(mesh_);
  }

 private:
  InputError fail(std::string element, std::string message) const {
    return InputError{file_, std::move(element), std::move(message)};
  }

  static glm::dmat4 localTransform(const tinygltf::Node& node) {
    if (node.matrix.size() == 16) return glm::make_mat4(node.matrix.data());  // column-major, as glTF
    glm::dmat4 m(1.0);
    if (node.translation.size() == 3)
      m = glm::translate(m, glm::dvec3(node.translation[0], node.translation[1], node.translation[2]));
    if (node.rotation.size() == 4)  // glTF stores x, y, z, w; glm's constructor takes w first
      m = m * glm::mat4_cast(glm::dquat(node.rotation[3], node.rotation[0], node.rotation[1], node.rotation[2]));
    if (node.scale.size() == 3) m = glm::scale(m, glm::dvec3(node.scale[0], node.scale[1], node.scale[2]));
    return m;
  }

  Status visit(int nodeIndex, const glm::dmat4& parent, int depth) {
    if (nodeIndex < 0 || nodeIndex >= static_cast<int>(model_.nodes.size()))
      return fail("node " + std::to_string(nodeIndex), "node does not exist");
    // The node graph must be a forest; a cycle would recurse forever.
    if (depth > static_cast<int>(model_.nodes.size()))
      return fail("node " + std::to_string(nodeIndex), "node hierarchy contains a cycle");
    const tinygltf::Node& node = model_.nodes[static_cast<std::size_t>(nodeIndex)];
    const glm::dmat4 world = parent * localTransform(node);
    if (node.mesh >= 0) {
      if (node.mesh >= static_cast<int>(model_.meshes.size()))
        return fail("node " + std::to_string(nodeIndex), "mesh " + std::to_string(node.mesh) + " does not exist");
      const auto& gltfMesh = model_.meshes[static_cast<std::size_t>(node.mesh)];
      for (std::size_t p = 0; p < gltfMesh.primitives.size(); ++p)
        if (auto s = addPrimitive(node.mesh, static_cast<int>(p), world); !s.ok()) return s;
    }
    for (int child : node.children)
      if (auto s = visit(child, world, depth + 1); !s.ok()) return s;
    return {};
  }

  /// Checks accessor `a` and returns a pointer to its first element and its stride.
  /// Element = `components` x component bytes. Every element must lie inside both the
  /// buffer view and the buffer (tinygltf does not check that).
  Status locate(int a, const std::string& where, int expectedType, const std::set<int>& componentTypes,
                const unsigned char*& data, std::size_t& stride, std::size_t& count, int& componentType) const {
    const std::string element = where + " accessor " + std::to_string(a);
    if (a < 0 || a >= static_cast<int>(model_.accessors.size())) return fail(element, "accessor does not exist");
    const tinygltf::Accessor& accessor = model_.accessors[static_cast<std::size_t>(a)];
    if (accessor.type != expectedType)
      return fail(element, "accessor has type " + std::to_string(accessor.type) + ", expected " +
                               (expectedType == TINYGLTF_TYPE_VEC3 ? "VEC3" : "SCALAR"));
    if (!componentTypes.count(accessor.componentType))
      return fail(element, "unsupported component type " + std::to_string(accessor.componentType));
    if (accessor.sparse.isSparse) return fail(element, "sparse accessors are not supported");
    if (accessor.bufferView < 0 || accessor.bufferView >= static_cast<int>(model_.bufferViews.size()))
      return fail(element, "accessor has no valid buffer view");
    const tinygltf::BufferView& view = model_.bufferViews[static_cast<std::size_t>(accessor.bufferView)];
    if (view.buffer < 0 || view.buffer >= static_cast<int>(model_.buffers.size()))
      return fail(element, "buffer view " + std::to_string(accessor.bufferView) + " names a missing buffer");
    const tinygltf::Buffer& buffer = model_.buffers[static_cast<std::size_t>(view.buffer)];
    const int componentBytes = tinygltf::GetComponentSizeInBytes(static_cast<std::uint32_t>(accessor.componentType));
    const int components = tinygltf::GetNumComponentsInType(static_cast<std::uint32_t>(accessor.type));
    if (componentBytes <= 0 || components <= 0) return fail(element, "malformed accessor");
    const std::size_t elementBytes = static_cast<std::size_t>(componentBytes) * static_cast<std::size_t>(components);
    stride = view.byteStride != 0 ? view.byteStride : elementBytes;
    count = accessor.count;
    componentType = accessor.componentType;
    if (stride < elementBytes) return fail(element, "byte stride smaller than the element");
    if (count == 0) {
      data = nullptr;
      return {};
    }
    const std::size_t span = stride * (count - 1) + elementBytes;
    if (accessor.byteOffset + span > view.byteLength)
      return fail(element, "accessor reaches past the end of buffer view " + std::to_string(accessor.bufferView));
    if (view.byteOffset + view.byteLength > buffer.data.size())
      return fail(element, "buffer view " + std::to_string(accessor.bufferView) + " reaches past the end of buffer " +
                               std::to_string(view.buffer) + " (" + std::to_string(buffer.data.size()) +
                               " bytes loaded)");
    data = buffer.data.data() + view.byteOffset + accessor.byteOffset;
    return {};
  }

  Status addPrimitive(int meshIndex, int primitiveIndex, const glm::dmat4& world) {
    const std::string where = "mesh " + std::to_string(meshIndex) + " primitive " + std::to_string(primitiveIndex);
    const tinygltf::Primitive& primitive =
        model_.meshes[static_cast<std::size_t>(meshIndex)].primitives[static_cast<std::size_t>(primitiveIndex)];
    if (primitive.mode != kModeTriangles && primitive.mode != -1)
      return fail(where, "primitive mode " + std::to_string(primitive.mode) + " is not TRIANGLES (4)");
    const auto position = primitive.attributes.find("POSITION");
    if (position == primitive.attributes.end()) return fail(where, "primitive has no POSITION attribute");

    const unsigned char* positionData = nullptr;
    std::size_t positionStride = 0, positionCount = 0;
    int componentType = 0;
    if (auto s = locate(position->second, where, TINYGLTF_TYPE_VEC3, {TINYGLTF_COMPONENT_TYPE_FLOAT}, positionData,
                        positionStride, positionCount, componentType);
        !s.ok())
      return s;

    // Weld: the first vertex with a given position wins (-0 and +0 are the same point).
    std::vector<Index> remap(positionCount);
    struct Key {
      float x, y, z;
      bool operator==(const Key& o) const { return x == o.x && y == o.y && z == o.z; }
    };
    struct KeyHash {
      std::size_t operator()(const Key& k) const {
        auto bits = [](float f) {
          std::uint32_t u = 0;
          std::memcpy(&u, &f, 4);
          return std::size_t{u};
        };
        return bits(k.x) * 73856093u ^ bits(k.y) * 19349663u ^ bits(k.z) * 83492791u;
      }
    };
    std::unordered_map<Key, Index, KeyHash> welded;
    if (options_.weldGltfVertices) welded.reserve(positionCount);
    const glm::dmat3 linear(world);
    const bool flipsOrientation = glm::determinant(linear) < 0.0;  // glTF 2.0 spec 3.5.3
    if (mesh_.positions.size() + positionCount >= kInvalidIndex) return fail(where, "too many vertices");
    for (std::size_t i = 0; i < positionCount; ++i) {
      float xyz[3];
      std::memcpy(xyz, positionData + i * positionStride, sizeof xyz);
      for (float& c : xyz)
        if (c == 0.0f) c = 0.0f;  // fold -0 into +0 for the weld key
      if (options_.weldGltfVertices) {
        auto [it, inserted] = welded.try_emplace(Key{xyz[0], xyz[1], xyz[2]}, static_cast<Index>(mesh_.positions.size()));
        remap[i] = it->second;
        if (!inserted) continue;
      } else {
        remap[i] = static_cast<Index>(mesh_.positions.size());
      }
      const glm::dvec4 p = world * glm::dvec4(xyz[0], xyz[1], xyz[2], 1.0);
      mesh_.positions.emplace_back(p.x, p.y, p.z);
    }

    std::vector<std::uint32_t> indices;
    if (primitive.indices >= 0) {
      const unsigned char* indexData = nullptr;
      std::size_t indexStride = 0, indexCount = 0;
      int indexType = 0;
      if (auto s = locate(primitive.indices, where, TINYGLTF_TYPE_SCALAR,
                          {TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT,
                           TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT},
                          indexData, indexStride, indexCount, indexType);
          !s.ok())
        return s;
      indices.resize(indexCount);
      for (std::size_t i = 0; i < indexCount; ++i) {
        const unsigned char* e = indexData + i * indexStride;
        if (indexType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE) {
          indices[i] = *e;
        } else if (indexType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT) {
          std::uint16_t v = 0;
          std::memcpy(&v, e, 2);
          indices[i] = v;
        } else {
          std::memcpy(&indices[i], e, 4);
        }
        if (indices[i] >= positionCount)
          return fail(where + " accessor " + std::to_string(primitive.indices),
                      "index " + std::to_string(indices[i]) + " at position " + std::to_string(i) +
                          " is out of range (POSITION has " + std::to_string(positionCount) + " elements)");
      }
    } else {
      indices.resize(positionCount);
      for (std::size_t i = 0; i < positionCount; ++i) indices[i] = static_cast<std::uint32_t>(i);
    }
    if (indices.size() % 3 != 0)
      return fail(where, "TRIANGLES primitive has " + std::to_string(indices.size()) + " indices, not a multiple of 3");
    for (std::size_t i = 0; i < indices.size(); i += 3) {
      Triangle t{remap[indices[i]], remap[indices[i + 1]], remap[indices[i + 2]]};
      if (flipsOrientation) std::swap(t[1], t[2]);
      mesh_.triangles.push_back(t);
    }
    return {};
  }

  const tinygltf::Model& model_;
  std::string file_;
  ReadOptions options_;
  TriangleMesh mesh_;
};

}  // namespace

Expected<TriangleMesh> readGltf(const std::filesystem::path& path, const ReadOptions& options) {
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(&keepImageUndecoded, nullptr);
  tinygltf::Model model;
  std::string error, warning;
  std::string ext = path.extension().string();
  for (char& ch : ext) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  const bool binary = ext == ".glb";
  const bool ok = binary ? loader.LoadBinaryFromFile(&model, &error, &warning, path.string())
                         : loader.LoadASCIIFromFile(&model, &error, &warning, path.string());
  if (!ok) {
    while (!error.empty() && (error.back() == '\n' || error.back() == ' ')) error.pop_back();
    return InputError{displayName(path), "", "cannot read glTF: " + (error.empty() ? std::string("unknown error") : error)};
  }
  // A required extension may change how geometry is stored (Draco, meshopt, quantization):
  // reading around it would give wrong or no geometry. Material, texture and light
  // extensions leave the geometry alone and are fine.
  for (const std::string& extension : model.extensionsRequired) {
    const bool appearanceOnly = extension.rfind("KHR_materials_", 0) == 0 || extension.rfind("KHR_texture_", 0) == 0 ||
                                extension == "KHR_lights_punctual" || extension == "EXT_texture_webp" ||
                                extension == "EXT_texture_avif";
    if (!appearanceOnly)
      return InputError{displayName(path), "", "requires glTF extension " + extension + ", which is not supported"};
  }
  return GltfReader(model, displayName(path), options).run();
}

Expected<std::string> encodeGltf(const TriangleMesh& mesh, const WriteOptions& options, bool binary) {
  if (mesh.triangles.empty() || mesh.positions.empty())
    return InputError{mesh.sourceName, "", "cannot write an empty mesh as glTF (accessors need count >= 1)"};
  if (mesh.positions.size() > std::numeric_limits<std::uint32_t>::max())
    return InputError{mesh.sourceName, "", "too many vertices for glTF"};

  // glTF POSITION must be float32: positions are rounded to float here (the only lossy
  // writer; OBJ and PLY keep doubles; float32RoundingBound in io.h bounds the loss). A
  // coordinate that float32 cannot hold would become infinite: refused, naming the vertex.
  for (std::size_t v = 0; v < mesh.positions.size(); ++v)
    for (int k = 0; k < 3; ++k)
      if (!(std::fabs(mesh.positions[v][k]) <= static_cast<double>(std::numeric_limits<float>::max())))
        return InputError{mesh.sourceName, "vertex " + std::to_string(v + 1),
                          "coordinate " + std::to_string(mesh.positions[v][k]) +
                              " is beyond the float32 range of glTF positions (write .obj or .ply, which keep doubles)"};
  std::vector<unsigned char> bytes;
  auto appendFloats = [&](const std::vector<Vec3d>& values, float* minOut, float* maxOut) {
    for (int k = 0; k < 3; ++k) {
      minOut[k] = std::numeric_limits<float>::infinity();
      maxOut[k] = -std::numeric_limits<float>::infinity();
    }
    for (const Vec3d& v : values) {
      for (int k = 0; k < 3; ++k) {
        const float f = static_cast<float>(v[k]);
        minOut[k] = std::min(minOut[k], f);
        maxOut[k] = std::max(maxOut[k], f);
        unsigned char b[4];
        std::memcpy(b, &f, 4);
        bytes.insert(bytes.end(), b, b + 4);
      }
    }
  };

  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = "loopbound";
  auto addView = [&](std::size_t offset, std::size_t length, int target) {
    tinygltf::BufferView view;
    view.buffer = 0;
    view.byteOffset = offset;
    view.byteLength = length;
    view.target = target;
    model.bufferViews.push_back(view);
    return static_cast<int>(model.bufferViews.size() - 1);
  };
  auto addAccessor = [&](int view, int componentType, int type, std::size_t count) {
    tinygltf::Accessor accessor;
    accessor.bufferView = view;
    accessor.byteOffset = 0;
    accessor.componentType = componentType;
    accessor.type = type;
    accessor.count = count;
    model.accessors.push_back(accessor);
    return static_cast<int>(model.accessors.size() - 1);
  };

  tinygltf::Primitive primitive;
  primitive.mode = kModeTriangles;
  {
    float lo[3], hi[3];
    const std::size_t offset = bytes.size();
    appendFloats(mesh.positions, lo, hi);
    const int view = addView(offset, bytes.size() - offset, TINYGLTF_TARGET_ARRAY_BUFFER);
    const int accessor = addAccessor(view, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, mesh.positions.size());
    model.accessors[static_cast<std::size_t>(accessor)].minValues = {lo[0], lo[1], lo[2]};
    model.accessors[static_cast<std::size_t>(accessor)].maxValues = {hi[0], hi[1], hi[2]};
    primitive.attributes["POSITION"] = accessor;
  }
  if (options.writeNormals) {
    float lo[3], hi[3];
    const std::size_t offset = bytes.size();
    appendFloats(mesh.normals, lo, hi);
    const int view = addView(offset, bytes.size() - offset, TINYGLTF_TARGET_ARRAY_BUFFER);
    primitive.attributes["NORMAL"] = addAccessor(view, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, mesh.normals.size());
  }
  {
    const std::size_t offset = bytes.size();
    for (const Triangle& t : mesh.triangles)
      for (Index v : t) {
        unsigned char b[4];
        std::memcpy(b, &v, 4);
        bytes.insert(bytes.end(), b, b + 4);
      }
    const int view = addView(offset, bytes.size() - offset, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
    primitive.indices =
        addAccessor(view, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR, 3 * mesh.triangles.size());
  }
  tinygltf::Buffer buffer;
  buffer.data = std::move(bytes);
  model.buffers.push_back(std::move(buffer));
  tinygltf::Mesh gltfMesh;
  gltfMesh.primitives.push_back(primitive);
  model.meshes.push_back(gltfMesh);
  tinygltf::Node node;
  node.mesh = 0;
  model.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes.push_back(0);
  model.scenes.push_back(scene);
  model.defaultScene = 0;

  tinygltf::TinyGLTF writer;
  std::ostringstream stream;
  if (!writer.WriteGltfSceneToStream(&model, stream, /*prettyPrint=*/!binary, binary))
    return InputError{mesh.sourceName, "", "tinygltf failed to serialise the mesh"};
  return stream.str();
}

}  // namespace loopbound::mesh_io
