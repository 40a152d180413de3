#pragma once
// The specimen at one moment: what the renderer draws and the VTK files carry. The lab makes
// it from the scene (run.cpp); its binary form (encode_snapshot) is what the server stores and
// `vgl run` writes, and both the PNG and the VTK files are made from that form.
#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "vgl/lab/record.hpp"

namespace vgl::lab {

struct Snapshot {
  int index = 0;
  double axial_strain = 0;
  std::string stage = "shearing";
  std::string test_name;
  double confining_pressure_pa = 0, back_pressure_pa = 0;
  TriaxialRecord record;  // the curve's values at this moment (the caption)

  // Per grain.
  std::vector<double> x, y, z, radius;                // centres and radii, m
  std::vector<double> vx, vy, vz;                     // velocity, m/s
  std::vector<double> dx, dy, dz;                     // displacement since shearing began, m
  std::vector<double> rotation_rate_rad_s;            // |angular velocity|
  std::vector<double> pore_pressure_pa;               // of the grain's fluid cell; empty without fluid
  std::vector<std::uint8_t> layer;                    // horizontal stripe the grain was in when shearing began
  std::vector<std::uint16_t> broken_bonds;            // bonds of the grain broken since shearing began

  // Grain-grain contacts: the pair and the force on j, split into normal (compression > 0) and shear.
  std::vector<std::uint32_t> contact_i, contact_j;
  std::vector<double> contact_normal_force_n, contact_shear_force_n;

  // The cell: "cylinder" (axis at x = y = 0, radius bounds[1]) or "cuboid".
  std::string shape;
  double bounds[6] = {0, 0, 0, 0, 0, 0};  // xmin xmax ymin ymax zmin zmax of the walls

  std::size_t grains() const { return radius.size(); }
  std::size_t contacts() const { return contact_i.size(); }
  double speed(std::size_t k) const;
};

// Stripes of the layer colouring, counted over the specimen's height at the start of shearing.
inline constexpr int kLayerCount = 10;

// A state blob that cannot be read (truncated, another format, a newer version).
struct SnapshotFormatError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// The binary state, version 1, little-endian: header values in float64, per-grain and per-contact
// values in float32 (layout in snapshot.cpp). decode_snapshot(encode_snapshot(s)) gives s rounded
// to float32 where the blob holds float32.
inline constexpr std::uint32_t kSnapshotFormatVersion = 1;
std::string encode_snapshot(const Snapshot& snapshot);
Snapshot decode_snapshot(std::string_view blob);

// VTK XML UnstructuredGrid (binary appended data) of one part of a snapshot:
//  grains: a vertex per grain with id, radius, velocity, speed, displacement, rotation_rate,
//          layer, broken_bonds and (with a fluid) pore_pressure;
//  contacts: a line per contact between grain centres with normal_force and shear_force;
//  walls: the platens and the lateral wall as surfaces.
enum class VtkPart { grains, contacts, walls };
std::string to_vtu(const Snapshot& snapshot, VtkPart part);
std::string_view name_of(VtkPart part);

// A ParaView time series (.pvd): each entry is (axial strain, file name relative to the .pvd).
struct PvdEntry {
  double axial_strain;
  VtkPart part;
  std::string file;
};
std::string to_pvd(const std::vector<PvdEntry>& entries);

}  // namespace vgl::lab
