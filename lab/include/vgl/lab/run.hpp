#pragma once
// Running one triaxial test: from a request (a value) to a stream of records and events
// delivered to a sink the caller gives. Knows nothing of files, HTTP or SQLite.
#include <nlohmann/json.hpp>

#include <stdexcept>
#include <string>
#include <vector>

#include "vgl/lab/record.hpp"
#include "vgl/lab/request.hpp"
#include "vgl/lab/snapshot.hpp"

namespace vgl::lab {

struct Progress {
  std::string phase;    // "preparation", "consolidation", "b_check", "shearing"
  double fraction = 0;  // of the whole test, 0..1
  double eta_s = 0;     // estimated seconds left
};

class TestSink {
 public:
  virtual ~TestSink() = default;
  virtual void on_record(const TriaxialRecord& record) = 0;
  virtual void on_progress(const Progress& progress) = 0;
  virtual void on_snapshot(const Snapshot& snapshot) = 0;
  // Polled every few hundred steps; true stops the run with TestCancelled.
  virtual bool cancelled() const { return false; }
};

struct TestCancelled : std::runtime_error {
  TestCancelled() : std::runtime_error("test cancelled") {}
};

// A run that went wrong (NaN, grains escaping, runaway energy); the message names the likely cause.
struct SimulationError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct TestResult {
  nlohmann::json summary;  // porosity after preparation/consolidation, peak q, friction angles, ...
  nlohmann::json cost;     // wall time per phase, steps, particle_steps_per_s
  nlohmann::json notes;    // reductions applied (K_f, density scaling), warnings
};

// Runs the whole test (preparation, consolidation, optional b_check, shearing). Throws
// SimulationError or TestCancelled. threads <= 0 uses the OpenMP default.
TestResult run_triaxial(const TestRequest& request, TestSink& sink, int threads = 1);
// The same, taking the prepared specimen from the cache where it holds one (and keeping the one
// it makes): bitwise the result of a fresh preparation.
class SpecimenCache;
TestResult run_triaxial_reusing(const TestRequest& request, TestSink& sink, int threads, SpecimenCache* cache);

}  // namespace vgl::lab
