#include "vgl/lab/snapshot.hpp"

#include <array>
#include <bit>
#include <cstdio>
#include <cmath>
#include <cstring>
#include <numbers>
#include <sstream>

namespace vgl::lab {

static_assert(std::endian::native == std::endian::little, "the snapshot blob and VTK writers assume little-endian");

double Snapshot::speed(std::size_t k) const { return std::sqrt(vx[k] * vx[k] + vy[k] * vy[k] + vz[k] * vz[k]); }

namespace {

// Blob layout (version 1). Strings are u32 length + bytes; arrays have the length given before.
//   "VGLSNAP\0" u32 version
//   i32 index, f64 axial_strain, str stage, str test_name, f64 confining, f64 back pressure
//   str record column names (comma separated), f64 per column
//   str shape, f64 bounds[6]
//   u32 grains, u8 flags (1: pore pressure present)
//   f32 x y z radius vx vy vz dx dy dz rotation_rate [pore_pressure], u8 layer, u16 broken_bonds
//   u32 contacts, u32 i, u32 j, f32 normal_force, f32 shear_force
constexpr char kMagic[8] = {'V', 'G', 'L', 'S', 'N', 'A', 'P', '\0'};

class Writer {
 public:
  template <typename T>
  void put(T v) {
    out.append(reinterpret_cast<const char*>(&v), sizeof v);
  }
  void str(std::string_view s) {
    put(static_cast<std::uint32_t>(s.size()));
    out.append(s);
  }
  void floats(const std::vector<double>& v, std::size_t n) {
    for (std::size_t k = 0; k < n; ++k) put(static_cast<float>(k < v.size() ? v[k] : 0.0));
  }
  template <typename T, typename U>
  void ints(const std::vector<U>& v, std::size_t n) {
    for (std::size_t k = 0; k < n; ++k) put(static_cast<T>(k < v.size() ? v[k] : 0));
  }
  std::string out;
};

class Reader {
 public:
  explicit Reader(std::string_view b) : b_(b) {}
  template <typename T>
  T get() {
    need(sizeof(T));
    T v;
    std::memcpy(&v, b_.data() + at_, sizeof v);
    at_ += sizeof v;
    return v;
  }
  std::string str() {
    const auto n = get<std::uint32_t>();
    need(n);
    std::string s(b_.substr(at_, n));
    at_ += n;
    return s;
  }
  std::vector<double> floats(std::size_t n) {
    need(n * sizeof(float));
    std::vector<double> v(n);
    for (auto& x : v) x = get<float>();
    return v;
  }
  template <typename T>
  std::vector<T> ints(std::size_t n) {
    need(n * sizeof(T));
    std::vector<T> v(n);
    for (auto& x : v) x = get<T>();
    return v;
  }
  std::size_t left() const { return b_.size() - at_; }

 private:
  void need(std::size_t n) const {
    if (b_.size() - at_ < n)
      throw SnapshotFormatError("snapshot state: truncated at byte " + std::to_string(at_) + " of " +
                                std::to_string(b_.size()));
  }
  std::string_view b_;
  std::size_t at_ = 0;
};

}  // namespace

std::string encode_snapshot(const Snapshot& s) {
  Writer w;
  const std::size_t n = s.grains(), m = s.contacts();
  w.out.reserve(64 + n * 50 + m * 16);
  w.out.append(kMagic, sizeof kMagic);
  w.put(kSnapshotFormatVersion);
  w.put(static_cast<std::int32_t>(s.index));
  w.put(s.axial_strain);
  w.str(s.stage);
  w.str(s.test_name);
  w.put(s.confining_pressure_pa);
  w.put(s.back_pressure_pa);
  std::string names;
  for (std::size_t k = 0; k < kRecordColumns.size(); ++k) {
    if (k) names += ',';
    names += kRecordColumns[k];
  }
  w.str(names);
  for (std::size_t k = 0; k < kRecordColumns.size(); ++k) w.put(column_value(s.record, k));
  w.str(s.shape);
  for (double b : s.bounds) w.put(b);
  w.put(static_cast<std::uint32_t>(n));
  const bool fluid = !s.pore_pressure_pa.empty();
  w.put(static_cast<std::uint8_t>(fluid ? 1 : 0));
  for (const auto* v : {&s.x, &s.y, &s.z, &s.radius, &s.vx, &s.vy, &s.vz, &s.dx, &s.dy, &s.dz, &s.rotation_rate_rad_s})
    w.floats(*v, n);
  if (fluid) w.floats(s.pore_pressure_pa, n);
  w.ints<std::uint8_t>(s.layer, n);
  w.ints<std::uint16_t>(s.broken_bonds, n);
  w.put(static_cast<std::uint32_t>(m));
  w.ints<std::uint32_t>(s.contact_i, m);
  w.ints<std::uint32_t>(s.contact_j, m);
  w.floats(s.contact_normal_force_n, m);
  w.floats(s.contact_shear_force_n, m);
  return std::move(w.out);
}

Snapshot decode_snapshot(std::string_view blob) {
  if (blob.size() < sizeof kMagic || std::memcmp(blob.data(), kMagic, sizeof kMagic) != 0)
    throw SnapshotFormatError("snapshot state: not a vgl snapshot (no VGLSNAP header)");
  Reader r(blob.substr(sizeof kMagic));
  const auto version = r.get<std::uint32_t>();
  if (version != kSnapshotFormatVersion)
    throw SnapshotFormatError("snapshot state: format version " + std::to_string(version) + ", this vgl reads " +
                              std::to_string(kSnapshotFormatVersion));
  Snapshot s;
  s.index = r.get<std::int32_t>();
  s.axial_strain = r.get<double>();
  s.stage = r.str();
  s.test_name = r.str();
  s.confining_pressure_pa = r.get<double>();
  s.back_pressure_pa = r.get<double>();
  // Record columns by name: a blob from a vgl with other columns still reads.
  std::stringstream names(r.str());
  std::string name;
  while (std::getline(names, name, ',')) {
    const double v = r.get<double>();
#define VGL_SET(col) \
  if (name == #col) s.record.col = v;
    VGL_RECORD_COLUMNS(VGL_SET)
#undef VGL_SET
  }
  s.shape = r.str();
  for (double& b : s.bounds) b = r.get<double>();
  const std::size_t n = r.get<std::uint32_t>();
  const bool fluid = (r.get<std::uint8_t>() & 1) != 0;
  if (n > r.left() / 47) throw SnapshotFormatError("snapshot state: truncated: grain count " + std::to_string(n) + " exceeds the blob");
  for (auto* v : {&s.x, &s.y, &s.z, &s.radius, &s.vx, &s.vy, &s.vz, &s.dx, &s.dy, &s.dz, &s.rotation_rate_rad_s})
    *v = r.floats(n);
  if (fluid) s.pore_pressure_pa = r.floats(n);
  s.layer = r.ints<std::uint8_t>(n);
  s.broken_bonds = r.ints<std::uint16_t>(n);
  const std::size_t m = r.get<std::uint32_t>();
  if (m > r.left() / 16) throw SnapshotFormatError("snapshot state: truncated: contact count " + std::to_string(m) + " exceeds the blob");
  s.contact_i = r.ints<std::uint32_t>(m);
  s.contact_j = r.ints<std::uint32_t>(m);
  for (std::size_t k = 0; k < m; ++k)
    if (s.contact_i[k] >= n || s.contact_j[k] >= n)
      throw SnapshotFormatError("snapshot state: contact " + std::to_string(k) + " names a grain beyond " +
                                std::to_string(n));
  s.contact_normal_force_n = r.floats(m);
  s.contact_shear_force_n = r.floats(m);
  return s;
}

// ---- VTK XML ----------------------------------------------------------------------------

namespace {

// An UnstructuredGrid piece with appended raw binary arrays (UInt64 block headers).
class VtuWriter {
 public:
  template <typename T>
  void array(std::string& xml, const char* type, const char* name, int components, const std::vector<T>& values) {
    xml += "        <DataArray type=\"";
    xml += type;
    xml += "\" Name=\"";
    xml += name;
    xml += "\" NumberOfComponents=\"" + std::to_string(components) + "\" format=\"appended\" offset=\"" +
           std::to_string(data_.size()) + "\"/>\n";
    const std::uint64_t bytes = values.size() * sizeof(T);
    data_.append(reinterpret_cast<const char*>(&bytes), sizeof bytes);
    data_.append(reinterpret_cast<const char*>(values.data()), bytes);
  }
  std::string finish(const std::string& xml) const {
    std::string out =
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" "
        "header_type=\"UInt64\">\n  <UnstructuredGrid>\n";
    out += xml;
    out += "  </UnstructuredGrid>\n  <AppendedData encoding=\"raw\">\n   _";
    out += data_;
    out += "\n  </AppendedData>\n</VTKFile>\n";
    return out;
  }

 private:
  std::string data_;
};

std::vector<float> as_float(const std::vector<double>& v, std::size_t n) {
  std::vector<float> out(n, 0.0f);
  for (std::size_t k = 0; k < n && k < v.size(); ++k) out[k] = static_cast<float>(v[k]);
  return out;
}

std::vector<float> interleave(const std::vector<double>& a, const std::vector<double>& b, const std::vector<double>& c,
                              std::size_t n) {
  std::vector<float> out(3 * n, 0.0f);
  for (std::size_t k = 0; k < n; ++k) {
    if (k < a.size()) out[3 * k] = static_cast<float>(a[k]);
    if (k < b.size()) out[3 * k + 1] = static_cast<float>(b[k]);
    if (k < c.size()) out[3 * k + 2] = static_cast<float>(c[k]);
  }
  return out;
}

struct Cells {
  std::vector<std::int64_t> connectivity, offsets;
  std::vector<std::uint8_t> types;
  void add(std::uint8_t type, std::initializer_list<std::int64_t> points) {
    connectivity.insert(connectivity.end(), points);
    offsets.push_back(static_cast<std::int64_t>(connectivity.size()));
    types.push_back(type);
  }
};

constexpr std::uint8_t kVertex = 1, kLine = 3, kQuad = 9;

std::string piece_header(std::size_t points, std::size_t cells) {
  return "    <Piece NumberOfPoints=\"" + std::to_string(points) + "\" NumberOfCells=\"" + std::to_string(cells) + "\">\n";
}

void write_cells(VtuWriter& w, std::string& xml, const Cells& c) {
  xml += "      <Cells>\n";
  w.array(xml, "Int64", "connectivity", 1, c.connectivity);
  w.array(xml, "Int64", "offsets", 1, c.offsets);
  w.array(xml, "UInt8", "types", 1, c.types);
  xml += "      </Cells>\n";
}

}  // namespace

std::string_view name_of(VtkPart part) {
  switch (part) {
    case VtkPart::grains:
      return "grains";
    case VtkPart::contacts:
      return "contacts";
    case VtkPart::walls:
      return "walls";
  }
  return "grains";
}

std::string to_vtu(const Snapshot& s, VtkPart part) {
  VtuWriter w;
  std::string xml;
  const std::size_t n = s.grains();
  if (part == VtkPart::grains || part == VtkPart::contacts) {
    Cells cells;
    if (part == VtkPart::grains) {
      for (std::size_t k = 0; k < n; ++k) cells.add(kVertex, {static_cast<std::int64_t>(k)});
    } else {
      for (std::size_t k = 0; k < s.contacts(); ++k) cells.add(kLine, {static_cast<std::int64_t>(s.contact_i[k]), static_cast<std::int64_t>(s.contact_j[k])});
    }
    xml += piece_header(n, cells.types.size());
    xml += "      <Points>\n";
    w.array(xml, "Float32", "position", 3, interleave(s.x, s.y, s.z, n));
    xml += "      </Points>\n";
    write_cells(w, xml, cells);
    if (part == VtkPart::grains) {
      xml += "      <PointData Scalars=\"radius\" Vectors=\"velocity\">\n";
      std::vector<std::int32_t> id(n);
      std::vector<float> speed(n);
      for (std::size_t k = 0; k < n; ++k) {
        id[k] = static_cast<std::int32_t>(k);
        speed[k] = static_cast<float>(s.speed(k));
      }
      w.array(xml, "Int32", "id", 1, id);
      w.array(xml, "Float32", "radius", 1, as_float(s.radius, n));
      w.array(xml, "Float32", "velocity", 3, interleave(s.vx, s.vy, s.vz, n));
      w.array(xml, "Float32", "speed", 1, speed);
      w.array(xml, "Float32", "displacement", 3, interleave(s.dx, s.dy, s.dz, n));
      w.array(xml, "Float32", "rotation_rate", 1, as_float(s.rotation_rate_rad_s, n));
      w.array(xml, "UInt8", "layer", 1, s.layer);
      w.array(xml, "UInt16", "broken_bonds", 1, s.broken_bonds);
      if (!s.pore_pressure_pa.empty()) w.array(xml, "Float32", "pore_pressure", 1, as_float(s.pore_pressure_pa, n));
      xml += "      </PointData>\n";
    } else {
      xml += "      <CellData Scalars=\"normal_force\">\n";
      w.array(xml, "Float32", "normal_force", 1, as_float(s.contact_normal_force_n, s.contacts()));
      w.array(xml, "Float32", "shear_force", 1, as_float(s.contact_shear_force_n, s.contacts()));
      xml += "      </CellData>\n";
    }
    xml += "    </Piece>\n";
    return w.finish(xml);
  }
  // Walls: the platens and the lateral wall as quads.
  std::vector<double> px, py, pz;
  Cells cells;
  std::vector<std::uint8_t> wall;  // 0 bottom platen, 1 top platen, 2 lateral
  const auto point = [&](double x, double y, double z) {
    px.push_back(x);
    py.push_back(y);
    pz.push_back(z);
    return static_cast<std::int64_t>(px.size() - 1);
  };
  const double z0 = s.bounds[4], z1 = s.bounds[5];
  if (s.shape == "cylinder") {
    const int segments = 64;
    const double R = s.bounds[1];
    const std::int64_t c0 = point(0, 0, z0), c1 = point(0, 0, z1);
    for (int k = 0; k < segments; ++k) {
      const double a = 2 * std::numbers::pi * k / segments;
      point(R * std::cos(a), R * std::sin(a), z0);
      point(R * std::cos(a), R * std::sin(a), z1);
    }
    for (int k = 0; k < segments; ++k) {
      const std::int64_t b0 = 2 + 2 * k, t0 = b0 + 1, b1 = 2 + 2 * ((k + 1) % segments), t1 = b1 + 1;
      cells.add(kQuad, {b0, b1, t1, t0});
      wall.push_back(2);
      cells.add(kQuad, {c0, c0, b1, b0});  // a degenerate quad: a triangle of the bottom disc
      wall.push_back(0);
      cells.add(kQuad, {c1, c1, t0, t1});
      wall.push_back(1);
    }
  } else {
    const double x0 = s.bounds[0], x1 = s.bounds[1], y0 = s.bounds[2], y1 = s.bounds[3];
    const std::int64_t a = point(x0, y0, z0), b = point(x1, y0, z0), c = point(x1, y1, z0), d = point(x0, y1, z0);
    const std::int64_t e = point(x0, y0, z1), f = point(x1, y0, z1), g = point(x1, y1, z1), h = point(x0, y1, z1);
    cells.add(kQuad, {a, d, c, b});
    wall.push_back(0);
    cells.add(kQuad, {e, f, g, h});
    wall.push_back(1);
    for (auto q : {std::array<std::int64_t, 4>{a, b, f, e}, {b, c, g, f}, {c, d, h, g}, {d, a, e, h}}) {
      cells.add(kQuad, {q[0], q[1], q[2], q[3]});
      wall.push_back(2);
    }
  }
  xml += piece_header(px.size(), wall.size());
  xml += "      <Points>\n";
  w.array(xml, "Float32", "position", 3, interleave(px, py, pz, px.size()));
  xml += "      </Points>\n";
  write_cells(w, xml, cells);
  xml += "      <CellData Scalars=\"wall\">\n";
  w.array(xml, "UInt8", "wall", 1, wall);
  xml += "      </CellData>\n    </Piece>\n";
  return w.finish(xml);
}

std::string to_pvd(const std::vector<PvdEntry>& entries) {
  std::string out =
      "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n"
      "  <Collection>\n";
  for (const auto& e : entries) {
    char t[32];
    std::snprintf(t, sizeof t, "%.10g", e.axial_strain);
    out += "    <DataSet timestep=\"" + std::string(t) + "\" group=\"\" part=\"" +
           std::to_string(static_cast<int>(e.part)) + "\" name=\"" + std::string(name_of(e.part)) + "\" file=\"" +
           e.file + "\"/>\n";
  }
  out += "  </Collection>\n</VTKFile>\n";
  return out;
}

}  // namespace vgl::lab
