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

// The settled packing the engine benchmarks step (engine_throughput, time_step_bound,
// eigen_bound_cost): the defaults, but a dense cuboid of n grains (porosity 0.38 at a
// preparation friction of 0.1).
inline lab::TestRequest dense_packing_request(int particles) {
  lab::TestRequest r;
  r.specimen.shape = lab::SpecimenShape::cuboid;
  r.specimen.particles = particles;
  r.specimen.porosity = 0.38;
  r.specimen.preparation_friction = 0.1;
  return r;
}

}  // namespace vgl::bench
