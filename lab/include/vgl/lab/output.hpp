#pragma once
// Text forms of a test's output, shared by `vgl run` and the server. Pure functions: no
// file I/O here; the caller decides where the text goes.
#include <string>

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

}  // namespace vgl::lab
