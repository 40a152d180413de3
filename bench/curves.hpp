#pragma once
// Curves for the benchmarks that compare runs (reference, speed_error): a sink that keeps the
// records, the distance between two curves, and the CSV they are stored in (vgl run's format).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "vgl/lab/output.hpp"
#include "vgl/lab/run.hpp"

namespace vgl::bench {

struct Curve : lab::TestSink {
  std::vector<lab::TriaxialRecord> records;
  void on_record(const lab::TriaxialRecord& r) override { records.push_back(r); }
  void on_progress(const lab::Progress&) override {}
  void on_snapshot(const lab::Snapshot&) override {}
};

// A column at a strain, averaged over +-0.5% (the records' stick-slip noise).
inline double value_at(const std::vector<lab::TriaxialRecord>& rec, double eps, double lab::TriaxialRecord::*f) {
  double s = 0;
  int n = 0;
  for (const auto& r : rec)
    if (std::abs(r.axial_strain - eps) <= 0.005) {
      s += r.*f;
      ++n;
    }
  return n ? s / n : 0;
}

// Relative L2 distance of a column over 0.5% .. max_strain - 0.5%, in steps of 0.25%; the
// reference's norm is held at least at `floor` (a curve that stays near zero).
inline double relative_l2(const std::vector<lab::TriaxialRecord>& a, const std::vector<lab::TriaxialRecord>& ref,
                          double lab::TriaxialRecord::*f, double max_strain, double floor) {
  double d = 0, n = 0;
  for (double e = 0.005; e <= max_strain - 0.005 + 1e-9; e += 0.0025) {
    const double x = value_at(a, e, f), y = value_at(ref, e, f);
    d += (x - y) * (x - y);
    n += y * y;
  }
  return std::sqrt(d / std::max(n, floor * floor));
}

inline bool write_curve_csv(const std::string& path, const std::vector<lab::TriaxialRecord>& records) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) return false;
  std::fputs(lab::curve_csv_header().c_str(), f);
  for (const auto& r : records) std::fputs(lab::curve_csv_row(r).c_str(), f);
  return std::fclose(f) == 0;
}

// Reads the columns the comparisons use (axial strain, q, volumetric strain, pore pressure).
inline bool load_curve_csv(const std::string& path, std::vector<lab::TriaxialRecord>& out) {
  std::ifstream f(path);
  std::string line;
  if (!f || !std::getline(f, line)) return false;
  std::vector<std::string> names;
  {
    std::stringstream h(line);
    std::string c;
    while (std::getline(h, c, ',')) names.push_back(c);
  }
  out.clear();
  while (std::getline(f, line)) {
    std::stringstream row(line);
    std::string c;
    lab::TriaxialRecord r;
    for (std::size_t k = 0; k < names.size() && std::getline(row, c, ','); ++k) {
      const double v = std::atof(c.c_str());
      if (names[k] == "axial_strain")
        r.axial_strain = v;
      else if (names[k] == "q_pa")
        r.q_pa = v;
      else if (names[k] == "volumetric_strain")
        r.volumetric_strain = v;
      else if (names[k] == "pore_pressure_pa")
        r.pore_pressure_pa = v;
    }
    out.push_back(r);
  }
  return !out.empty();
}

}  // namespace vgl::bench
