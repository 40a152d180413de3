#pragma once
// One row of a test's curve. The column list is defined once here (VGL_RECORD_COLUMNS) and
// used for the struct, the CSV header, the JSON curve, the store and the docs. New columns go
// last: the store reads an older, shorter record with the missing columns as 0.
#include <array>
#include <string_view>

namespace vgl::lab {

#define VGL_RECORD_COLUMNS(X) \
  X(time_s)                   \
  X(axial_strain)             \
  X(radial_strain)            \
  X(volumetric_strain)        \
  X(sigma1_pa)                \
  X(sigma3_pa)                \
  X(pore_pressure_pa)         \
  X(pore_pressure_center_pa)  \
  X(pore_pressure_max_pa)     \
  X(q_pa)                     \
  X(p_pa)                     \
  X(p_eff_pa)                 \
  X(stress_ratio)             \
  X(porosity)                 \
  X(void_ratio)               \
  X(coordination)             \
  X(bonds_broken)             \
  X(unbalanced_force)         \
  X(inertial_number)          \
  X(fluid_mass_error)         \
  X(fabric_anisotropy)        \
  X(settlement_m)             \
  X(pore_pressure_base_pa)    \
  X(degree_of_consolidation)  \
  X(pore_pressure_min_pa)

struct TriaxialRecord {
#define VGL_FIELD(name) double name = 0;
  VGL_RECORD_COLUMNS(VGL_FIELD)
#undef VGL_FIELD
};

inline constexpr auto kRecordColumns = std::to_array<std::string_view>({
#define VGL_NAME(name) #name,
    VGL_RECORD_COLUMNS(VGL_NAME)
#undef VGL_NAME
});

// Column k of a record, in kRecordColumns order.
inline double column_value(const TriaxialRecord& r, std::size_t k) {
  std::size_t i = 0;
#define VGL_PICK(name) \
  if (k == i++) return r.name;
  VGL_RECORD_COLUMNS(VGL_PICK)
#undef VGL_PICK
  return 0.0 / 0.0;
}

// Sets column k of a record (kRecordColumns order); false if there is no such column.
inline bool set_column_value(TriaxialRecord& r, std::size_t k, double value) {
  std::size_t i = 0;
#define VGL_SET(name)  \
  if (k == i++) {      \
    r.name = value;    \
    return true;       \
  }
  VGL_RECORD_COLUMNS(VGL_SET)
#undef VGL_SET
  return false;
}

}  // namespace vgl::lab
