// Pinned results, in the spirit of Box2D's determinism checks: a short drained and a short
// coupled test whose every record and final grain positions hash to the value written here.
// A commit that changes results on purpose updates the hash in the same commit and says why;
// one that changes them by accident fails here. The run is deterministic on one engine thread
// (and bitwise the same on two, and with or without the AVX-512 kernels: tests/test_engine).
// Changed on purpose (issue 14): records gained the fabric_anisotropy column, and shearing now
// starts from the prepared specimen restored as a value (a fresh neighbour build and one step
// at rest), the same path a reused specimen takes.
// Changed on purpose (issue 15, load step): records gained settlement_m, pore_pressure_base_pa and
// degree_of_consolidation (both hashes of records), and the pore water is carried with the grains
// across the moving fluid cells and the lateral servo's integral term is faster with a fluid (the
// coupled test's grain state).
// Changed on purpose (issue 17): records gained pore_pressure_min_pa, the lowest fluid cell (both
// records hashes; the grain states unchanged; before: 0x54ea678db46c1f89, 0xa4e3d14a660652cb).
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include <bit>
#include <cinttypes>
#include <cstdint>
#include <cstdio>

#include "support/lab_requests.hpp"
#include "vgl/lab/request.hpp"
#include "vgl/lab/run.hpp"

namespace {

// FNV-1a over the bits of every value: a change in any last bit changes the hash.
struct Fnv1a {
  std::uint64_t h = 0xcbf29ce484222325ull;
  void add(double x) {
    const auto bits = std::bit_cast<std::uint64_t>(x);
    for (int b = 0; b < 8; ++b) {
      h ^= (bits >> (8 * b)) & 0xffu;
      h *= 0x100000001b3ull;
    }
  }
};

struct HashingSink : vgl::lab::TestSink {
  Fnv1a records, state;
  std::size_t n_records = 0, n_grains = 0;
  void on_record(const vgl::lab::TriaxialRecord& r) override {
    for (std::size_t k = 0; k < vgl::lab::kRecordColumns.size(); ++k) records.add(vgl::lab::column_value(r, k));
    ++n_records;
  }
  void on_progress(const vgl::lab::Progress&) override {}
  void on_snapshot(const vgl::lab::Snapshot& s) override {
    state = {};  // the last snapshot (at the final strain) is the final state
    n_grains = s.x.size();
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      state.add(s.x[i]);
      state.add(s.y[i]);
      state.add(s.z[i]);
    }
  }
};

std::string hex(std::uint64_t h) {
  char buf[19];
  std::snprintf(buf, sizeof buf, "0x%016" PRIx64, h);
  return buf;
}

// Runs the request on one thread and compares both hashes with the pinned ones.
void check_pinned(const nlohmann::json& body, const char* records_hash, const char* state_hash) {
  const auto parsed = vgl::lab::parse_request(body);
  REQUIRE(parsed.ok());
  HashingSink sink;
  vgl::lab::run_triaxial(parsed.tests.front(), sink, 1);
  REQUIRE(sink.n_records > 10);
  REQUIRE(sink.n_grains > 100);
  INFO("records " << sink.n_records << ", grains " << sink.n_grains
                  << ". If the results changed on purpose, pin the new hashes in tests/test_pinned_results.cpp "
                     "in the same commit and say why there.");
  CHECK(hex(sink.records.h) == records_hash);
  CHECK(hex(sink.state.h) == state_hash);
}

nlohmann::json short_test(const char* drainage) {
  auto r = vgl::test::quick_request();
  r["specimen"]["particles"] = 300;
  r["test"]["drainage"] = drainage;
  r["test"]["loading"]["max_axial_strain"] = 0.01;
  r["output"]["record_every_axial_strain"] = 0.0005;
  r["output"]["snapshot_axial_strains"] = {0.01};
  return r;
}

}  // namespace

TEST_CASE("a short drained test gives the pinned results", "[pinned]") {
  // Re-pinned when `fast` sheared at the eigenvalue bound (issue 17); with time_step_bound "grain"
  // it still gives the hashes before it (0x023d50a03a0661e6, 0x437e865e58f71078). Re-pinned when
  // `fast` took 0.85 of the eigenvalue bound (issue 17, bench/fast_knobs.py); with
  // "eigenvalue_safety": 0.75 it gives the hashes before (0x3c92c8d06067dd15, 0x63c9a05ee1d9a676).
  // And when the state search's first guess read the walls and the stress (another preparation
  // friction, so another specimen; with the offset at 0: 0x476d6e513eebb2a7, 0x428f983ca4886a14).
  // And when the power iteration's dot products summed in eight lanes per chunk of the vector
  // (the eigenvalue estimate's last bits, so the step's; before: 0x9f84207443edc649,
  // 0xeff28018fe2a9865).
  check_pinned(short_test("drained"), "0xbae2884bbee45f58", "0x63e4913e44597578");
}

TEST_CASE("a short coupled undrained test gives the pinned results", "[pinned]") {
  auto r = short_test("undrained");
  r["fluid"] = {{"bulk_modulus_pa", 2.2e9}, {"viscosity_pa_s", 1e-3}};
  // Re-pinned when the specimen-state preparation (shearing from the restored specimen value)
  // and the fluid's held-force limit (the chosen coupling interval) met on one branch.
  // And when `fast` sheared at the eigenvalue bound (before: 0xa5059e7de5e54314, 0xa65fdf92bb130df1,
  // then with time_step_bound "grain"). And when the fluid's spreading summed into the cells per
  // block of grains (summation order only: the first record's q, u and volumetric strain agree to
  // 1e-9 with the grain-order sums; before: 0xd2bf72ce3cd49fb2, 0x2e6ab1b13930683a). And when
  // `fast` took 0.85 of the eigenvalue bound and a fluid step every 25 DEM steps at most; with
  // "eigenvalue_safety": 0.75 and "fluid_coupling_interval": 10 it gives the hashes before
  // (0x5c48578ad1eb7c25, 0x0fe697520937c00c). And when the first guess read the walls and the
  // stress (with the offset at 0: 0x90a9ed982246c259, 0x49ba7e3afadb9007). And when the servos'
  // integral gain was held at 0.5 per fluid step (0.02 at fast's interval 25; before, 0.05 per
  // DEM step: 0x19b3ebe1bfc435c6, 0x2059af0de59e41f9). And when the spreading's blocks of grains
  // went from 1,024 to 256 (its 300 grains two blocks; summation order only; before:
  // 0x3a37251f74ba693b, 0x0e86a8b6eb13426c). And when the power iteration's dot products summed
  // in eight lanes per chunk (the step's last bits; before: 0x9a4d5ac3565e3ca8, 0xc3f974011c3cef0f).
  check_pinned(r, "0x2f9c3f92bc266cad", "0x2137e3d5479b19e9");
}
