#pragma once
// The lab's store: tests, their records, snapshots and state events in one SQLite file (WAL).
// One connection behind a mutex (calls are short; SQLite serializes writers anyway), prepared
// statements only. The schema is versioned with PRAGMA user_version (store.cpp: kMigrations).
#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdint>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "vgl/lab/record.hpp"
#include "vgl/lab/run.hpp"

struct sqlite3;

namespace vgl::server {

// A failed store call. fault(): the storage itself failed (disk full, read-only file, I/O
// error), as opposed to a bug or a constraint; the server then answers 503 until it can write.
class StoreError : public std::runtime_error {
 public:
  StoreError(const std::string& what, int code) : std::runtime_error(what), code_(code) {}
  int code() const { return code_; }
  bool fault() const;
  // The fault in the lab's words ("the disk is full"), for clients and test errors.
  std::string reason() const;

 private:
  int code_;
};

enum class TestStatus { queued, running, done, failed, cancelled };
std::string_view name_of(TestStatus status);
std::optional<TestStatus> parse_status(std::string_view name);
inline bool is_finished(TestStatus s) {
  return s == TestStatus::done || s == TestStatus::failed || s == TestStatus::cancelled;
}

struct NewTest {
  std::string name;
  nlohmann::json request;  // resolved (vgl::lab::to_json)
  int priority = 0;
  double estimated_s = 0;
  std::int64_t particle_steps = 0;
};

struct TestRow {
  std::int64_t id = 0;
  std::string name;
  TestStatus status = TestStatus::queued;
  int priority = 0;
  std::optional<std::int64_t> series_id;
  nlohmann::json request;
  double progress = 0;
  std::string phase;
  double eta_s = 0;
  nlohmann::json summary, cost, notes;  // null until done
  std::string error;
  double estimated_s = 0;
  std::int64_t particle_steps = 0;
  double created_at = 0, started_at = 0, finished_at = 0;  // unix seconds, 0 = not yet
};

struct SnapshotRow {
  int index = 0;
  double axial_strain = 0;
  std::vector<std::string> fields;
  std::string stage;
  bool has_state = false;  // false: a row of a store before schema 3, VTK text only
};

struct SweepRow {
  std::int64_t id = 0;         // = the series_id of its tests
  nlohmann::json axes;         // [{"path", "values"}]
  nlohmann::json labels;       // per test, in id order: {"label", "values"}
  double created_at = 0;
};

struct StoredEvent {
  std::int64_t row = 0;
  std::string kind;
  nlohmann::json data;
};

struct TestFilter {
  std::optional<TestStatus> status;
  std::optional<std::int64_t> series_id;
  int limit = 50;
  int offset = 0;
};

struct QueuedTest {
  std::int64_t id;
  int priority;
};

class Store {
 public:
  // ":memory:" gives a private in-memory store (tests). A file store keeps a reserve file
  // beside the database (path + ".reserve"): freed when a write fails for want of space, so
  // that the states that follow (a test failed, and why) can still be written.
  explicit Store(const std::string& path);
  ~Store();
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  static int schema_version();

  // All tests of one submission in one transaction; a series gets series_id = its first id.
  std::vector<std::int64_t> insert_tests(const std::vector<NewTest>& tests, bool series);
  std::optional<TestRow> test(std::int64_t id);
  std::vector<TestRow> list_tests(const TestFilter& filter, std::int64_t& total);
  std::optional<TestStatus> status(std::int64_t id);

  void mark_running(std::int64_t id);
  void mark_done(std::int64_t id, const lab::TestResult& result);
  void mark_failed(std::int64_t id, const std::string& error);
  void mark_cancelled(std::int64_t id);
  // Back to the queue (shutdown or restart): records and snapshots of the partial run go.
  void requeue(std::int64_t id);
  void set_progress(std::int64_t id, const lab::Progress& progress);
  bool delete_test(std::int64_t id);

  // At start: tests that were running when the server died go back to the queue. Returns
  // every queued test (FIFO within a priority is by id).
  std::vector<QueuedTest> recover_queue();

  void append_records(std::int64_t id, std::int64_t first_seq, const std::vector<lab::TriaxialRecord>& records);
  // Records from row `since` on (rows count from 0 in the order they were recorded).
  std::vector<lab::TriaxialRecord> records(std::int64_t id, std::int64_t since = 0);
  // state: lab::encode_snapshot(snapshot), the form PNG and VTK files are made from.
  void add_snapshot(std::int64_t id, const lab::Snapshot& snapshot, const std::string& state);
  std::vector<SnapshotRow> snapshots(std::int64_t id);
  std::optional<std::string> snapshot_state(std::int64_t id, int index);
  // The VTK text of a snapshot stored before schema 3 (those have no state).
  std::optional<std::string> snapshot_vtk(std::int64_t id, int index);
  // Drawn pictures, keyed by their options ("field=..&view=..&width=..&height=.."); the cache
  // keeps the most recently used up to keep_bytes in all.
  std::optional<std::string> snapshot_image(std::int64_t id, int index, const std::string& options);
  void add_snapshot_image(std::int64_t id, int index, const std::string& options, const std::string& png,
                          std::size_t keep_bytes);

  // Returns the event's row id: the SSE id of its frame, what a reconnecting client sends back
  // as Last-Event-ID.
  std::int64_t add_event(std::int64_t id, std::string_view kind, const nlohmann::json& data);
  // Events after row `after` (of one test, where given), oldest first.
  std::vector<StoredEvent> events_after(std::int64_t after, std::optional<std::int64_t> test, int limit = 10000);
  // Progress of the tests now running, as progress events carry it.
  std::vector<nlohmann::json> running_progress();

  // A sweep's axes and per-test labels, keyed by its tests' series_id.
  void insert_sweep(std::int64_t id, const nlohmann::json& axes, const nlohmann::json& labels);
  std::optional<SweepRow> sweep(std::int64_t id);

  std::int64_t count_with_status(TestStatus status);
  // Mean particle-steps per second of the last finished tests (from their cost), 0 if none.
  double recent_particle_steps_per_s();
  // Measured wall time over the estimate, for the last `limit` finished tests: the run's own
  // uncalibrated estimate of the work it did (cost.estimate), where its cost holds one.
  std::vector<double> recent_estimate_ratios(int limit = 20);

  // Why the store cannot write now ("" when it can). Set by a write that failed for a storage
  // fault; cleared by probe() once a write succeeds again.
  std::string fault();
  // When faulty (at most once a second): tries to restore the reserve and to write; true when
  // the store can write.
  bool probe();

 private:
  void exec(const char* sql);
  void migrate();
  // Runs a write; a storage fault is noted (and the reserve freed) before the error goes on.
  template <class F>
  auto writing(F&& write) -> decltype(write());
  void note_fault(const StoreError& e);
  bool restore_reserve();
  sqlite3* db_ = nullptr;
  std::mutex mutex_;
  std::string reserve_path_;  // empty for ":memory:"
  std::mutex fault_mutex_;
  std::string fault_;
  std::chrono::steady_clock::time_point last_probe_{};
};

}  // namespace vgl::server
