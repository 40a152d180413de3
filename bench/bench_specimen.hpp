#pragma once
// The specimen the cost benchmarks shear: a cuboid at porosity 0.40 (preparation friction 0.2),
// 100 kPa, 1 /s, no snapshots.
#include "vgl/lab/request.hpp"

namespace vgl::bench {

inline lab::TestRequest cost_specimen(int particles, double max_axial_strain) {
  lab::TestRequest r;
  r.specimen.shape = lab::SpecimenShape::cuboid;
  r.specimen.particles = particles;
  r.specimen.porosity = 0.40;
  r.specimen.preparation_friction = 0.2;
  r.test.confining_pressure_pa = 100e3;
  r.test.loading.axial_strain_rate_per_s = 1.0;
  r.test.loading.max_axial_strain = max_axial_strain;
  r.output.snapshot_axial_strains = {};
  return r;
}

}  // namespace vgl::bench
