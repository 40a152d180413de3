#include "vgl/lab/output.hpp"

#include <charconv>
#include <cstdio>

namespace vgl::lab {

namespace {

void append_number(std::string& out, double value) {
  char buf[32];
  const int n = std::snprintf(buf, sizeof buf, "%.10g", value);
  out.append(buf, static_cast<std::size_t>(n));
}

void append_scalars(std::string& out, const char* name, const std::vector<double>& values) {
  out += "SCALARS ";
  out += name;
  out += " double 1\nLOOKUP_TABLE default\n";
  for (double v : values) {
    append_number(out, v);
    out += '\n';
  }
}

}  // namespace

std::string to_vtk(const Snapshot& s) {
  const std::size_t n = s.x.size();
  std::string out;
  out.reserve(n * 96 + 256);
  out += "# vtk DataFile Version 3.0\n";
  // The title line is free text (at most 256 characters).
  out += "vgl snapshot " + std::to_string(s.index) + " axial_strain ";
  append_number(out, s.axial_strain);
  out += " cell " + (s.shape.empty() ? std::string("unknown") : s.shape) + '\n';
  out += "ASCII\nDATASET POLYDATA\n";
  out += "POINTS " + std::to_string(n) + " double\n";
  for (std::size_t i = 0; i < n; ++i) {
    append_number(out, s.x[i]);
    out += ' ';
    append_number(out, i < s.y.size() ? s.y[i] : 0.0);
    out += ' ';
    append_number(out, i < s.z.size() ? s.z[i] : 0.0);
    out += '\n';
  }
  // One vertex cell per grain, so that ParaView shows the points without a filter.
  out += "VERTICES " + std::to_string(n) + ' ' + std::to_string(2 * n) + '\n';
  for (std::size_t i = 0; i < n; ++i) out += "1 " + std::to_string(i) + '\n';
  if (n == 0) return out;
  out += "POINT_DATA " + std::to_string(n) + '\n';
  auto sized = [n](const std::vector<double>& v) {
    std::vector<double> r = v;
    r.resize(n, 0.0);
    return r;
  };
  append_scalars(out, "radius", sized(s.radius));
  std::vector<double> speed(n);
  for (std::size_t i = 0; i < n && i < s.vx.size(); ++i) speed[i] = s.speed(i);
  append_scalars(out, "speed", speed);
  if (!s.pore_pressure_pa.empty()) append_scalars(out, "pore_pressure", sized(s.pore_pressure_pa));
  return out;
}

std::string curve_csv_header() {
  std::string out;
  for (std::size_t k = 0; k < kRecordColumns.size(); ++k) {
    if (k) out += ',';
    out += kRecordColumns[k];
  }
  out += '\n';
  return out;
}

std::string curve_csv_row(const TriaxialRecord& record) {
  std::string out;
  out.reserve(kRecordColumns.size() * 18);
  for (std::size_t k = 0; k < kRecordColumns.size(); ++k) {
    if (k) out += ',';
    append_number(out, column_value(record, k));
  }
  out += '\n';
  return out;
}

namespace {
// The comma-separated fields of a line, trailing '\r' dropped.
std::vector<std::string_view> split_csv(std::string_view line) {
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  std::vector<std::string_view> fields;
  std::size_t start = 0;
  for (;;) {
    const auto comma = line.find(',', start);
    fields.push_back(line.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start));
    if (comma == std::string_view::npos) return fields;
    start = comma + 1;
  }
}
}  // namespace

CurveCsvReader::CurveCsvReader(std::string_view header_line) {
  for (const auto name : split_csv(header_line)) {
    int index = -1;
    for (std::size_t k = 0; k < kRecordColumns.size(); ++k)
      if (kRecordColumns[k] == name) index = static_cast<int>(k);
    column_of_.push_back(index);
  }
}

std::optional<TriaxialRecord> CurveCsvReader::row(std::string_view line) const {
  const auto fields = split_csv(line);
  if (fields.size() != column_of_.size()) return std::nullopt;
  TriaxialRecord r;
  for (std::size_t c = 0; c < fields.size(); ++c) {
    double value = 0;
    const auto* end = fields[c].data() + fields[c].size();
    const auto [ptr, ec] = std::from_chars(fields[c].data(), end, value);
    if (ec != std::errc() || ptr != end) return std::nullopt;
    if (column_of_[c] >= 0) set_column_value(r, static_cast<std::size_t>(column_of_[c]), value);
  }
  return r;
}

}  // namespace vgl::lab
