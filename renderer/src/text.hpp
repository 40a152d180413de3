#pragma once
// Anti-aliased text on an Image (FreeType with DejaVu Sans): the caption and colour bar labels.
#include <mutex>
#include <string>
#include <string_view>

#include "vgl/render/render.hpp"

namespace vgl::render {

class Text {
 public:
  static Text& get();  // loads the font on first use; throws RenderError naming the files tried
  // Draws UTF-8 text with its baseline at y, starting at x; px is the font's pixel size.
  void draw(Image& image, std::string_view utf8, int x, int y, int px, Rgb colour);
  int width(std::string_view utf8, int px);

 private:
  Text();
  std::mutex mutex_;
  void* library_ = nullptr;
  void* face_ = nullptr;
};

}  // namespace vgl::render
