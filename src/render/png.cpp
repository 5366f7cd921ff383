// PNG output through stb_image_write (compiled into Debian's libstb), written atomically.
#include <stb_image_write.h>

#include <cstdio>
#include <fstream>
#include <random>
#include <system_error>
#include <unistd.h>

#include "loopbound/render/render.h"

namespace loopbound::render {

namespace {

void appendBytes(void* context, void* data, int size) {
  auto* bytes = static_cast<std::vector<unsigned char>*>(context);
  const auto* begin = static_cast<const unsigned char*>(data);
  bytes->insert(bytes->end(), begin, begin + size);
}

}  // namespace

Status writePng(const std::filesystem::path& path, const Image& image) {
  const std::string file = path.string();
  if (image.width <= 0 || image.height <= 0 || image.rgb.size() != image.numPixels() * 3)
    return InputError{file, "", "cannot write an empty or inconsistent image"};

  std::vector<unsigned char> encoded;
  encoded.reserve(image.rgb.size() / 2);
  if (stbi_write_png_to_func(&appendBytes, &encoded, image.width, image.height, 3,
                             image.rgb.data(), image.width * 3) == 0 ||
      encoded.empty())
    return InputError{file, "", "PNG encoding failed"};

  // Temporary name in the destination directory, so that the rename is atomic (same file
  // system) and a failure never leaves a partial or clobbered PNG.
  // (Built by appending: GCC 12 warns falsely (-Wrestrict) on "literal" + std::string.)
  std::random_device entropy;
  std::string temporaryName = ".";
  temporaryName += path.filename().string();
  temporaryName += ".tmp-";
  temporaryName += std::to_string(::getpid());
  temporaryName += '-';
  temporaryName += std::to_string(entropy());
  const std::filesystem::path temporary = path.parent_path() / temporaryName;
  {
    std::ofstream out(temporary, std::ios::binary | std::ios::trunc);
    if (!out) return InputError{file, "", "cannot create the output file"};
    out.write(reinterpret_cast<const char*>(encoded.data()),
              static_cast<std::streamsize>(encoded.size()));
    out.close();
    if (!out) {
      std::error_code ignored;
      std::filesystem::remove(temporary, ignored);
      return InputError{file, "", "writing the output file failed"};
    }
  }
  std::error_code error;
  std::filesystem::rename(temporary, path, error);
  if (error) {
    std::error_code ignored;
    std::filesystem::remove(temporary, ignored);
    return InputError{file, "", "cannot rename the output into place: " + error.message()};
  }
  return Status::success();
}

}  // namespace loopbound::render
