#pragma once
// Pictures of a snapshot: the state in (lab::Snapshot), pixels out. Off-screen OpenGL on OSMesa
// (Mesa's software rasteriser, no display, no GPU); grains are shaded sphere impostors, force
// chains instanced ribbons, the colour bar and caption are drawn on the image after readback.
// Knows nothing of the engine, files or HTTP. Safe to call from several threads (one draws at a time).
#include <array>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "vgl/lab/snapshot.hpp"

namespace vgl::render {

enum class Field { pore_pressure, displacement, rotation, speed, layers, broken_bonds, force_chains };
enum class View { perspective, section, top };

struct FieldInfo {
  Field field;
  std::string_view name, label, units;  // units as the colour bar shows them
};
struct ViewInfo {
  View view;
  std::string_view name, label;
};
// Every field and view, in the order the API lists them.
const std::array<FieldInfo, 7>& fields();
const std::array<ViewInfo, 3>& views();
std::optional<Field> field_named(std::string_view name);
std::optional<View> view_named(std::string_view name);
const FieldInfo& info(Field field);
const ViewInfo& info(View view);

inline constexpr int kMinSize = 64, kMaxSize = 2048;

struct RenderOptions {
  Field field = Field::displacement;
  View view = View::perspective;
  int width = 1024, height = 768;  // kMinSize..kMaxSize
  // Force chains: a contact's ribbon is 0.12 mean diameters wide at the force this pressure
  // puts on a mean grain's d^2 (wider with more force, at most 0.6 d), so pictures of tests at
  // different pressures compare; the colour bar spans 0 to 10 times that force.
  double force_reference_pa = 100e3;
};

struct Rgb {
  std::uint8_t r = 0, g = 0, b = 0;
  bool operator==(const Rgb&) const = default;
};

// RGB, 8 bits per channel, rows from the top.
struct Image {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;
  Rgb at(int x, int y) const {
    const std::size_t k = 3 * (static_cast<std::size_t>(y) * static_cast<std::size_t>(width) + static_cast<std::size_t>(x));
    return {rgb[k], rgb[k + 1], rgb[k + 2]};
  }
};

// No OpenGL context (OSMesa missing or too old), no font, or options out of range.
struct RenderError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

Image render(const lab::Snapshot& snapshot, const RenderOptions& options);

// Where the specimen is drawn in a width x height picture (pixels, rows from the top): the
// camera puts the cell's centre at this rectangle's centre. The caption is above it, the
// colour bar to its right.
struct Rect {
  int x = 0, y = 0, width = 0, height = 0;
};
Rect specimen_area(int width, int height);

// The colour a field gives at t in [0, 1] of its colour bar (layers: t = layer / (kLayerCount - 1)).
Rgb colour_of(Field field, double t);
// The image's background, where no grain, wall or text is.
inline constexpr Rgb kBackground{246, 246, 244};

// "OpenGL 4.5 (Core Profile) Mesa ... llvmpipe": the context the renderer draws with (creates it).
std::string gl_version();

std::string encode_png(const Image& image);
Image decode_png(std::string_view png);  // throws RenderError where it is not a PNG

}  // namespace vgl::render
