#pragma once
// Text forms of a test's output, shared by `vgl run` and the server. Pure functions: no
// file I/O here; the caller decides where the text goes.
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "vgl/lab/record.hpp"
#include "vgl/lab/run.hpp"

namespace vgl::lab {

// Legacy ASCII VTK (POLYDATA): one vertex per grain, point data radius, speed and (with a
// pore fluid) pore_pressure. Opens in ParaView (Glyph filter, scale by radius).
std::string to_vtk(const Snapshot& snapshot);

// The curve as CSV: the header is kRecordColumns joined by commas, each row the record's
// values in that order (%.10g). Both end with a newline.
std::string curve_csv_header();
std::string curve_csv_row(const TriaxialRecord& record);

// Reads a curve.csv back, for results made by `vgl run` elsewhere (a cluster job). Columns
// are matched by name, so a file with more, fewer or reordered columns still reads: unknown
// ones are skipped, missing ones stay 0.
class CurveCsvReader {
 public:
  explicit CurveCsvReader(std::string_view header_line);
  // One data line (without its newline); nullopt if it is not a row of numbers.
  std::optional<TriaxialRecord> row(std::string_view line) const;

 private:
  std::vector<int> column_of_;  // per CSV column: its index in kRecordColumns, or -1
};

}  // namespace vgl::lab
