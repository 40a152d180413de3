#pragma once
// The small specimen the physics suites share: 600 grains in a 5 x 5 x 10 cm cuboid, sheared
// at 1 /s (inertial number ~1e-3), and a sink that keeps what the run streams.
#include <vector>

#include "vgl/lab/run.hpp"

namespace vgl::test {

struct CollectingSink : lab::TestSink {
  std::vector<lab::TriaxialRecord> records;
  std::vector<lab::Snapshot> snapshots;
  void on_record(const lab::TriaxialRecord& r) override { records.push_back(r); }
  void on_progress(const lab::Progress&) override {}
  void on_snapshot(const lab::Snapshot& s) override { snapshots.push_back(s); }
};

inline lab::TestRequest small_test(double porosity, double preparation_friction, lab::Drainage drainage,
                                   double confining_pa = 100e3) {
  lab::TestRequest r;
  r.specimen.shape = lab::SpecimenShape::cuboid;
  r.specimen.particles = 600;
  r.specimen.porosity = porosity;
  r.specimen.preparation_friction = preparation_friction;
  r.test.drainage = drainage;
  r.test.confining_pressure_pa = confining_pa;
  r.test.loading.axial_strain_rate_per_s = 1.0;
  r.test.loading.max_axial_strain = 0.10;
  r.output.record_every_axial_strain = 0.0025;
  r.output.snapshot_axial_strains = {};
  return r;
}

}  // namespace vgl::test
