#include "text.hpp"

#include <ft2build.h>
#include FT_FREETYPE_H

#include <cstdlib>
#include <filesystem>
#include <vector>

namespace vgl::render {

namespace {

// Code points of a UTF-8 string (a malformed byte reads as '?').
std::vector<char32_t> code_points(std::string_view s) {
  std::vector<char32_t> out;
  for (std::size_t k = 0; k < s.size();) {
    const auto c = static_cast<unsigned char>(s[k]);
    int len = c < 0x80 ? 1 : (c >> 5) == 6 ? 2 : (c >> 4) == 14 ? 3 : (c >> 3) == 30 ? 4 : 0;
    if (len == 0 || k + static_cast<std::size_t>(len) > s.size()) {
      out.push_back('?');
      ++k;
      continue;
    }
    char32_t cp = len == 1 ? c : c & (0x7f >> len);
    for (int i = 1; i < len; ++i) cp = (cp << 6) | (static_cast<unsigned char>(s[k + i]) & 0x3f);
    out.push_back(cp);
    k += static_cast<std::size_t>(len);
  }
  return out;
}

}  // namespace

Text& Text::get() {
  static Text text;
  return text;
}

Text::Text() {
  FT_Library lib = nullptr;
  if (FT_Init_FreeType(&lib) != 0) throw RenderError("renderer: FreeType does not start");
  library_ = lib;
  std::vector<std::string> tried;
  if (const char* env = std::getenv("VGL_FONT")) tried.emplace_back(env);
  tried.emplace_back("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf");
  for (const auto& path : tried) {
    FT_Face face = nullptr;
    if (std::filesystem::exists(path) && FT_New_Face(lib, path.c_str(), 0, &face) == 0) {
      face_ = face;
      return;
    }
  }
  std::string list;
  for (const auto& p : tried) list += (list.empty() ? "" : ", ") + p;
  throw RenderError("renderer: no font for the caption (tried " + list +
                    "; install fonts-dejavu-core or set VGL_FONT to a .ttf file)");
}

int Text::width(std::string_view utf8, int px) {
  std::lock_guard lock(mutex_);
  auto face = static_cast<FT_Face>(face_);
  FT_Set_Pixel_Sizes(face, 0, static_cast<FT_UInt>(px));
  long w = 0;
  for (char32_t cp : code_points(utf8))
    if (FT_Load_Char(face, cp, FT_LOAD_DEFAULT) == 0) w += face->glyph->advance.x >> 6;
  return static_cast<int>(w);
}

void Text::draw(Image& img, std::string_view utf8, int x, int y, int px, Rgb colour) {
  std::lock_guard lock(mutex_);
  auto face = static_cast<FT_Face>(face_);
  FT_Set_Pixel_Sizes(face, 0, static_cast<FT_UInt>(px));
  int pen = x;
  for (char32_t cp : code_points(utf8)) {
    if (FT_Load_Char(face, cp, FT_LOAD_RENDER) != 0) continue;
    const FT_GlyphSlot g = face->glyph;
    const FT_Bitmap& bm = g->bitmap;
    for (unsigned row = 0; row < bm.rows; ++row) {
      const int yy = y - g->bitmap_top + static_cast<int>(row);
      if (yy < 0 || yy >= img.height) continue;
      for (unsigned col = 0; col < bm.width; ++col) {
        const int xx = pen + g->bitmap_left + static_cast<int>(col);
        if (xx < 0 || xx >= img.width) continue;
        const unsigned a = bm.buffer[row * static_cast<unsigned>(bm.pitch) + col];
        if (a == 0) continue;
        std::uint8_t* p = img.rgb.data() + 3 * (static_cast<std::size_t>(yy) * static_cast<std::size_t>(img.width) +
                                                static_cast<std::size_t>(xx));
        const auto blend = [a](std::uint8_t dst, std::uint8_t src) {
          return static_cast<std::uint8_t>((src * a + dst * (255 - a) + 127) / 255);
        };
        p[0] = blend(p[0], colour.r);
        p[1] = blend(p[1], colour.g);
        p[2] = blend(p[2], colour.b);
      }
    }
    pen += static_cast<int>(g->advance.x >> 6);
  }
}

}  // namespace vgl::render
