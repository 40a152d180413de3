// The paper's main claim on the cylinder, seed by seed: coupled undrained with real water at a
// clayey silt's permeability (k = 1e-14 m^2, B check) against constant volume, on the specimen
// of tests/test_fluid.cpp's k = 1e-14 test (600 grains, porosity 0.40, preparation friction
// 0.2, 100 kPa, to 5%; tests/support/small_specimen.hpp). The test holds one seed to q's
// relative L2 distance < 0.15 and u's RMS < 0.10 of sigma'_3c; this runs several, as the
// before/after figures of a change to the fluid need (docs/model.md, "The cylinder's axis").
// One JSON line per seed, then the least, the mean and the most. One thread.
//
//   main_claim_seeds [first_seed] [last_seed]      (defaults 1 and 6)
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>

#include "support/small_specimen.hpp"

int main(int argc, char** argv) {
  using namespace vgl;
  const int first = argc > 1 ? std::atoi(argv[1]) : 1, last = argc > 2 ? std::atoi(argv[2]) : 6;
  omp_set_num_threads(1);
  double q_lo = 1e300, q_hi = 0, q_sum = 0, u_lo = 1e300, u_hi = 0, u_sum = 0;
  int runs = 0;
  for (int seed = first; seed <= last; ++seed) {
    const auto t0 = std::chrono::steady_clock::now();
    test::CollectingSink coupled, cv;
    const auto rc = lab::run_triaxial(test::clay_permeability_cylinder(lab::Drainage::undrained, seed), coupled, 1);
    lab::run_triaxial(test::clay_permeability_cylinder(lab::Drainage::constant_volume, seed), cv, 1);
    const auto d = test::curve_distance(coupled.records, cv.records, 0.045, 100e3);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf(
        "{\"bench\":\"main_claim_seeds\",\"seed\":%d,\"q_relative_l2\":%.4f,\"u_rms_over_stress\":%.4f,"
        "\"skempton_b\":%.4f,\"skeleton_bulk_modulus_pa\":%.4g,\"seconds\":%.1f}\n",
        seed, d.q_relative_l2, d.u_rms_over_stress, rc.summary["skempton_b"].get<double>(),
        rc.summary["fluid"]["skeleton_bulk_modulus_pa"].get<double>(), s);
    std::fflush(stdout);
    q_lo = std::min(q_lo, d.q_relative_l2);
    q_hi = std::max(q_hi, d.q_relative_l2);
    q_sum += d.q_relative_l2;
    u_lo = std::min(u_lo, d.u_rms_over_stress);
    u_hi = std::max(u_hi, d.u_rms_over_stress);
    u_sum += d.u_rms_over_stress;
    ++runs;
  }
  if (runs)
    std::printf(
        "{\"bench\":\"main_claim_seeds\",\"seeds\":\"%d-%d\",\"q_relative_l2\":{\"least\":%.4f,\"mean\":%.4f,"
        "\"most\":%.4f},\"u_rms_over_stress\":{\"least\":%.4f,\"mean\":%.4f,\"most\":%.4f}}\n",
        first, last, q_lo, q_sum / runs, q_hi, u_lo, u_sum / runs, u_hi);
}
