// PNG in and out with libpng's simplified API.
#include <png.h>

#include "vgl/render/render.hpp"

namespace vgl::render {

std::string encode_png(const Image& img) {
  png_image p{};
  p.version = PNG_IMAGE_VERSION;
  p.width = static_cast<png_uint_32>(img.width);
  p.height = static_cast<png_uint_32>(img.height);
  p.format = PNG_FORMAT_RGB;
  png_alloc_size_t size = 0;
  if (!png_image_write_to_memory(&p, nullptr, &size, 0, img.rgb.data(), 0, nullptr))
    throw RenderError(std::string("PNG: ") + p.message);
  std::string out(size, '\0');
  if (!png_image_write_to_memory(&p, out.data(), &size, 0, img.rgb.data(), 0, nullptr))
    throw RenderError(std::string("PNG: ") + p.message);
  out.resize(size);
  return out;
}

Image decode_png(std::string_view png) {
  png_image p{};
  p.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_memory(&p, png.data(), png.size()))
    throw RenderError(std::string("not a PNG: ") + p.message);
  p.format = PNG_FORMAT_RGB;
  Image img;
  img.width = static_cast<int>(p.width);
  img.height = static_cast<int>(p.height);
  img.rgb.resize(PNG_IMAGE_SIZE(p));
  if (!png_image_finish_read(&p, nullptr, img.rgb.data(), 0, nullptr)) {
    png_image_free(&p);
    throw RenderError(std::string("PNG: ") + p.message);
  }
  return img;
}

}  // namespace vgl::render
