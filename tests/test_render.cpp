// The renderer and the snapshot state: known scenes give known pixels, the state round-trips,
// the VTK XML files are well formed, and force chains follow the confining pressure.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "support/small_specimen.hpp"
#include "vgl/lab/run.hpp"
#include "vgl/lab/snapshot.hpp"
#include "vgl/render/render.hpp"

using namespace vgl;
using render::Rgb;

namespace {

// A cylinder cell (R 2.5 cm, H 10 cm) holding one grain of radius 1 cm at its centre.
lab::Snapshot one_grain() {
  lab::Snapshot s;
  s.test_name = "one grain";
  s.shape = "cylinder";
  s.bounds[0] = s.bounds[2] = -0.025;
  s.bounds[1] = s.bounds[3] = 0.025;
  s.bounds[4] = 0;
  s.bounds[5] = 0.1;
  s.x = {0};
  s.y = {0};
  s.z = {0.05};
  s.radius = {0.01};
  for (auto* v : {&s.vx, &s.vy, &s.vz, &s.dx, &s.dy, &s.dz, &s.rotation_rate_rad_s}) v->assign(1, 0.0);
  s.layer = {0};
  s.broken_bonds = {0};
  s.back_pressure_pa = 0;
  s.confining_pressure_pa = 100e3;
  s.pore_pressure_pa = {100e3};  // the top of the pore pressure's colour bar
  return s;
}

// Pixels of the specimen area in a strong colour (force chains; grey grains, walls and the
// background are not).
std::size_t chain_ink(const render::Image& img) {
  const render::Rect a = render::specimen_area(img.width, img.height);
  std::size_t ink = 0;
  for (int y = a.y; y < a.y + a.height; ++y)
    for (int x = a.x; x < a.x + a.width; ++x) {
      const Rgb c = img.at(x, y);
      if (std::max({c.r, c.g, c.b}) - std::min({c.r, c.g, c.b}) > 50) ++ink;
    }
  return ink;
}

// The DataArrays of a .vtu with appended raw data: each block's UInt64 size must match the
// array's declared length, and the blocks must tile the appended section exactly.
void check_vtu(const std::string& vtu, std::size_t points, std::size_t cells) {
  REQUIRE(vtu.rfind("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\"", 0) == 0);
  CHECK(vtu.find("NumberOfPoints=\"" + std::to_string(points) + "\" NumberOfCells=\"" + std::to_string(cells) + "\"") !=
        std::string::npos);
  const auto start = vtu.find("<AppendedData encoding=\"raw\">\n   _");
  REQUIRE(start != std::string::npos);
  const std::size_t data = start + std::strlen("<AppendedData encoding=\"raw\">\n   _");
  std::size_t expected_offset = 0;
  for (std::size_t at = vtu.find("<DataArray "); at < start; at = vtu.find("<DataArray ", at + 1)) {
    const std::string tag = vtu.substr(at, vtu.find("/>", at) - at);
    const auto attr = [&](const std::string& name) {
      const auto p = tag.find(name + "=\"") + name.size() + 2;
      return tag.substr(p, tag.find('"', p) - p);
    };
    const std::string type = attr("type");
    const std::size_t size = type == "Float32" || type == "Int32" || type == "UInt32" ? 4
                             : type == "Int64" || type == "Float64"                  ? 8
                             : type == "UInt16"                                      ? 2
                                                                                     : 1;
    const std::size_t offset = std::stoul(attr("offset")), comps = std::stoul(attr("NumberOfComponents"));
    INFO(tag);
    CHECK(offset == expected_offset);
    std::uint64_t bytes = 0;
    std::memcpy(&bytes, vtu.data() + data + offset, sizeof bytes);
    const std::string name = attr("Name");
    const auto open = vtu.rfind("<CellData", at), close = vtu.rfind("</CellData>", at);
    const bool cell_data = open != std::string::npos && (close == std::string::npos || close < open);
    const std::size_t count = name == "connectivity"                    ? bytes / size  // as long as the cells make it
                              : name == "offsets" || name == "types" || cell_data ? cells
                                                                                   : points;
    CHECK(bytes == count * comps * size);
    expected_offset = offset + sizeof bytes + bytes;
  }
  CHECK(vtu.substr(data + expected_offset) == "\n  </AppendedData>\n</VTKFile>\n");
}

lab::Snapshot consolidated(double pressure_pa) {
  test::CollectingSink sink;
  auto r = test::small_test(0.40, 0.2, lab::Drainage::drained, pressure_pa);
  r.specimen.particles = 400;
  r.test.loading.max_axial_strain = 0.0005;
  r.output.snapshot_axial_strains = {0.0};
  lab::run_triaxial(r, sink, 1);
  REQUIRE(sink.snapshots.size() == 1);
  return sink.snapshots.front();
}

}  // namespace

TEST_CASE("the renderer has an OpenGL 3.3+ context from OSMesa", "[render]") {
  const std::string v = render::gl_version();
  INFO(v);
  int major = 0, minor = 0;
  REQUIRE(std::sscanf(v.c_str(), "%d.%d", &major, &minor) == 2);
  CHECK(major * 10 + minor >= 33);
}

TEST_CASE("a known scene: one grain of known colour at the centre, background at the corners", "[render]") {
  const lab::Snapshot s = one_grain();
  for (auto view : {render::View::section, render::View::perspective}) {
    render::RenderOptions o;
    o.field = render::Field::pore_pressure;
    o.view = view;
    o.width = 256;
    o.height = 192;
    const render::Image img = render::render(s, o);
    REQUIRE(img.width == 256);
    REQUIRE(img.height == 192);
    const render::Rect a = render::specimen_area(img.width, img.height);
    const Rgb centre = img.at(a.x + a.width / 2, a.y + a.height / 2);
    const Rgb expected = render::colour_of(render::Field::pore_pressure, 1.0);  // (180, 4, 38)
    INFO("view " << render::info(view).name << ": centre " << int(centre.r) << "," << int(centre.g) << ","
                 << int(centre.b));
    // The sphere faces the eye at its centre: the key light gives 0.3 + 0.7 cos(35 deg) of the colour.
    for (auto [got, want] : {std::pair<int, int>{centre.r, expected.r}, {centre.g, expected.g}, {centre.b, expected.b}}) {
      CHECK(got >= 0.78 * want - 2);
      CHECK(got <= 0.95 * want + 2);
    }
    for (auto [x, y] : {std::pair{0, 0}, {255, 0}, {0, 191}, {255, 191}}) CHECK(img.at(x, y) == render::kBackground);
  }
  // The other end of the bar: at the back pressure the same grain is blue.
  lab::Snapshot low = s;
  low.pore_pressure_pa = {0};
  render::RenderOptions o;
  o.field = render::Field::pore_pressure;
  o.view = render::View::section;
  o.width = o.height = 128;
  const render::Image img = render::render(low, o);
  const render::Rect a = render::specimen_area(128, 128);
  const Rgb c = img.at(a.x + a.width / 2, a.y + a.height / 2);
  CHECK(c.b > c.r + 60);
}

TEST_CASE("bad render options are refused naming the limit", "[render]") {
  render::RenderOptions o;
  o.width = 32;
  CHECK_THROWS_WITH(render::render(one_grain(), o), Catch::Contains("width must be 64 to 2048"));
  o.width = 100;
  o.height = 5000;
  CHECK_THROWS_WITH(render::render(one_grain(), o), Catch::Contains("height must be 64 to 2048"));
}

TEST_CASE("PNG: what is encoded decodes to the same pixels", "[render]") {
  render::RenderOptions o;
  o.width = 96;
  o.height = 64;
  const render::Image img = render::render(one_grain(), o);
  const std::string png = render::encode_png(img);
  CHECK(png.substr(0, 8) == "\x89PNG\r\n\x1a\n");
  const render::Image back = render::decode_png(png);
  CHECK(back.width == 96);
  CHECK(back.height == 64);
  CHECK(back.rgb == img.rgb);
  CHECK_THROWS_AS(render::decode_png("not a png"), render::RenderError);
}

TEST_CASE("snapshot state: encode and decode round-trip at float32, and bad blobs are refused", "[snapshot]") {
  lab::Snapshot s = one_grain();
  s.index = 3;
  s.axial_strain = 0.05;
  s.stage = "shearing";
  s.record.q_pa = 123456.5;
  s.x = {0.001, 0.002};
  s.y = {0.003, -0.004};
  s.z = {0.05, 0.06};
  s.radius = {0.001, 0.0015};
  for (auto* v : {&s.vx, &s.vy, &s.vz, &s.dx, &s.dy, &s.dz, &s.rotation_rate_rad_s}) v->assign(2, 0.25);
  s.pore_pressure_pa = {1e5, 2e5};
  s.layer = {0, 9};
  s.broken_bonds = {0, 3};
  s.contact_i = {0};
  s.contact_j = {1};
  s.contact_normal_force_n = {1.5};
  s.contact_shear_force_n = {0.5};
  const std::string blob = lab::encode_snapshot(s);
  const lab::Snapshot d = lab::decode_snapshot(blob);
  CHECK(d.index == 3);
  CHECK(d.axial_strain == 0.05);
  CHECK(d.test_name == "one grain");
  CHECK(d.record.q_pa == 123456.5);
  CHECK(d.shape == "cylinder");
  CHECK(d.bounds[1] == 0.025);
  REQUIRE(d.grains() == 2);
  CHECK(d.x[1] == static_cast<double>(0.002f));
  CHECK(d.y[1] == static_cast<double>(-0.004f));
  CHECK(d.pore_pressure_pa[1] == 2e5);
  CHECK(d.layer[1] == 9);
  CHECK(d.broken_bonds[1] == 3);
  REQUIRE(d.contacts() == 1);
  CHECK(d.contact_j[0] == 1);
  CHECK(d.contact_normal_force_n[0] == 1.5);
  CHECK(lab::encode_snapshot(d) == blob);  // a second trip changes nothing
  CHECK_THROWS_WITH(lab::decode_snapshot(blob.substr(0, blob.size() - 3)), Catch::Contains("truncated"));
  CHECK_THROWS_WITH(lab::decode_snapshot("VTK text"), Catch::Contains("not a vgl snapshot"));
  std::string newer = blob;
  newer[8] = 9;  // the version field
  CHECK_THROWS_WITH(lab::decode_snapshot(newer), Catch::Contains("format version 9"));
}

TEST_CASE("VTK XML: grains, contacts and walls are well-formed appended-binary UnstructuredGrids", "[snapshot]") {
  lab::Snapshot s = one_grain();
  s.x = {0, 0.01};
  s.y = {0, 0};
  s.z = {0.05, 0.05};
  s.radius = {0.005, 0.005};
  for (auto* v : {&s.vx, &s.vy, &s.vz, &s.dx, &s.dy, &s.dz, &s.rotation_rate_rad_s, &s.pore_pressure_pa})
    v->assign(2, 1.0);
  s.layer = {0, 1};
  s.broken_bonds = {0, 0};
  s.contact_i = {0};
  s.contact_j = {1};
  s.contact_normal_force_n = {2};
  s.contact_shear_force_n = {1};
  const std::string grains = lab::to_vtu(s, lab::VtkPart::grains);
  check_vtu(grains, 2, 2);
  for (const char* name : {"\"id\"", "\"radius\"", "\"velocity\"", "\"speed\"", "\"displacement\"", "\"rotation_rate\"",
                           "\"layer\"", "\"broken_bonds\"", "\"pore_pressure\""})
    CHECK(grains.find(std::string("Name=") + name) != std::string::npos);
  const std::string contacts = lab::to_vtu(s, lab::VtkPart::contacts);
  check_vtu(contacts, 2, 1);
  CHECK(contacts.find("Name=\"normal_force\"") != std::string::npos);
  CHECK(contacts.find("Name=\"shear_force\"") != std::string::npos);
  check_vtu(lab::to_vtu(s, lab::VtkPart::walls), 2 + 2 * 64, 3 * 64);
  const std::string pvd = lab::to_pvd({{0.05, lab::VtkPart::grains, "snapshots/snapshot-1-grains.vtu"}});
  CHECK(pvd.find("<DataSet timestep=\"0.05\" group=\"\" part=\"0\" name=\"grains\" "
                 "file=\"snapshots/snapshot-1-grains.vtu\"/>") != std::string::npos);
}

TEST_CASE("a specimen at 400 kPa draws more force-chain ink than at 100 kPa", "[render][chains]") {
  const lab::Snapshot low = consolidated(100e3), high = consolidated(400e3);
  CHECK(low.contacts() > low.grains());  // a consolidated packing: ~2-3 contacts per grain
  render::RenderOptions o;
  o.field = render::Field::force_chains;
  o.view = render::View::perspective;
  o.width = 320;
  o.height = 240;
  const std::size_t ink_low = chain_ink(render::render(low, o)), ink_high = chain_ink(render::render(high, o));
  INFO("ink at 100 kPa " << ink_low << ", at 400 kPa " << ink_high);
  CHECK(ink_low > 100);
  CHECK(ink_high > 1.5 * static_cast<double>(ink_low));
}

TEST_CASE("the pore-pressure picture of a liquefied loose specimen differs from its first snapshot",
          "[render][liquefaction]") {
  // A loose specimen at constant volume: the (equivalent) pore pressure rises towards sigma_3.
  test::CollectingSink sink;
  auto r = test::small_test(0.46, 0.8, lab::Drainage::constant_volume);
  r.test.loading.max_axial_strain = 0.08;
  r.output.snapshot_axial_strains = {0.0, 0.08};
  lab::run_triaxial(r, sink, 1);
  REQUIRE(sink.snapshots.size() == 2);
  const lab::Snapshot &first = sink.snapshots.front(), &last = sink.snapshots.back();
  INFO("u at the start " << first.record.pore_pressure_pa << " Pa, at 8% " << last.record.pore_pressure_pa << " Pa");
  REQUIRE(last.record.pore_pressure_pa > 0.5 * r.test.confining_pressure_pa);
  render::RenderOptions o;
  o.field = render::Field::pore_pressure;
  o.view = render::View::section;
  o.width = 200;
  o.height = 160;
  const render::Image a = render::render(first, o), b = render::render(last, o);
  // Mean red minus blue over the specimen: blue at the back pressure, red towards sigma_3.
  const auto warmth = [](const render::Image& img) {
    const render::Rect area = render::specimen_area(img.width, img.height);
    double sum = 0;
    std::size_t n = 0;
    for (int y = area.y; y < area.y + area.height; ++y)
      for (int x = area.x; x < area.x + area.width; ++x) {
        const Rgb c = img.at(x, y);
        if (std::max({c.r, c.g, c.b}) - std::min({c.r, c.g, c.b}) < 40) continue;  // greys: walls, background
        sum += c.r - c.b;
        ++n;
      }
    return n ? sum / static_cast<double>(n) : 0.0;
  };
  INFO("warmth first " << warmth(a) << ", liquefied " << warmth(b));
  CHECK(warmth(a) < -50);
  CHECK(warmth(b) > warmth(a) + 60);
}
