#pragma once
// The small specimen the physics suites share: 600 grains in a 5 x 5 x 10 cm cuboid, sheared
// at 1 /s (inertial number ~1e-3), and a sink that keeps what the run streams.
#include <cmath>
#include <cstdint>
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

// A curve's value at a strain, averaged over +-0.5% axial strain: DEM curves of a few hundred
// grains carry stick-slip noise at the record scale that no two runs share.
inline double value_at(const std::vector<lab::TriaxialRecord>& rec, double eps, double lab::TriaxialRecord::*field) {
  double s = 0;
  int n = 0;
  for (const auto& r : rec)
    if (std::abs(r.axial_strain - eps) <= 0.005 + 1e-12) {
      s += r.*field;
      ++n;
    }
  if (n > 0) return s / n;
  for (std::size_t k = 1; k < rec.size(); ++k)
    if (rec[k].axial_strain >= eps) {
      const double f = (eps - rec[k - 1].axial_strain) / (rec[k].axial_strain - rec[k - 1].axial_strain);
      return rec[k - 1].*field + f * (rec[k].*field - rec[k - 1].*field);
    }
  return rec.back().*field;
}

// How far run a's curves lie from run b's, at every 0.25% of axial strain from 0.5% to `to`:
// q's relative L2 distance (against b's), and u's RMS over the effective stress (u passes
// through zero: the pore pressure ratio is how its error is stated).
struct CurveDistance {
  double q_relative_l2, u_rms_over_stress;
};
inline CurveDistance curve_distance(const std::vector<lab::TriaxialRecord>& a, const std::vector<lab::TriaxialRecord>& b,
                                    double to, double effective_stress_pa) {
  double q_diff = 0, q_norm = 0, u_diff = 0;
  int points = 0;
  for (double eps = 0.005; eps <= to + 1e-9; eps += 0.0025, ++points) {
    const double qa = value_at(a, eps, &lab::TriaxialRecord::q_pa), qb = value_at(b, eps, &lab::TriaxialRecord::q_pa);
    const double ua = value_at(a, eps, &lab::TriaxialRecord::pore_pressure_pa),
                 ub = value_at(b, eps, &lab::TriaxialRecord::pore_pressure_pa);
    q_diff += (qa - qb) * (qa - qb);
    q_norm += qb * qb;
    u_diff += (ua - ub) * (ua - ub);
  }
  return {std::sqrt(q_diff / q_norm), std::sqrt(u_diff / points) / effective_stress_pa};
}

// The cylinder of the k = 1e-14 main-claim test (tests/test_fluid.cpp; bench/main_claim_seeds):
// the medium-dense small specimen, coupled undrained with water of 2.2 GPa at a clayey silt's
// permeability and a B check, or at constant volume, to 5%.
inline lab::TestRequest clay_permeability_cylinder(lab::Drainage drainage, std::uint64_t seed = 0) {
  lab::TestRequest r = small_test(0.40, 0.2, drainage);
  r.specimen.shape = lab::SpecimenShape::cylinder;
  r.test.loading.max_axial_strain = 0.05;
  if (seed) r.specimen.seed = seed;
  if (drainage == lab::Drainage::undrained) {
    r.fluid = lab::FluidSpec{};
    r.fluid->bulk_modulus_pa = 2.2e9;
    r.fluid->permeability_m2 = 1e-14;
    r.test.b_check = lab::BCheckSpec{10e3};
  }
  return r;
}

}  // namespace vgl::test
