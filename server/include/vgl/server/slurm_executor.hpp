#pragma once
// The Slurm executor: each test becomes a batch job that runs `vgl run` in a folder of a
// directory shared with the cluster's nodes; the server follows the job with squeue (and
// scontrol for jobs squeue has dropped), reads the progress and curve rows the job writes as
// it runs (and the snapshots' state files), and ingests the result when the job ends. Cancel is scancel. A job Slurm reports
// failed, cancelled, timed out or lost becomes a failed test with Slurm's reason. The job id
// is kept in the test's folder, so a restarted server re-attaches instead of submitting again.
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "vgl/lab/output.hpp"
#include "vgl/server/executor.hpp"
#include "vgl/server/sse.hpp"
#include "vgl/server/store.hpp"

namespace vgl::server {

struct SlurmOptions {
  std::string partition;                // --partition (required)
  std::string account;                  // --account, if given
  std::filesystem::path shared_dir;     // seen by the server and the nodes; a folder per test
  int time_limit_min = 0;               // every job's --time; 0: from the estimate (3x + 2 min)
  int engine_threads = 1;               // --cpus-per-task and vgl run --threads
  std::string vgl_binary;               // the program the jobs run; empty: this one
  std::filesystem::path specimen_cache;  // the jobs' vgl run --specimen-cache (shared); empty: none
  int poll_interval_ms = 1000;          // how often squeue is asked
};

// What a finished Slurm job means for its test (pure: tested on its own).
struct JobEnd {
  TestStatus status;  // done, failed or cancelled
  std::string error;  // for failed: Slurm's state and reason, or the run's own error
};
// state: Slurm's job state (COMPLETED, FAILED, TIMEOUT, ...); reason: its Reason; result: the
// job's result.json if it wrote one (null otherwise); cancel_requested: the user asked.
JobEnd job_end(std::string_view state, std::string_view reason, const nlohmann::json& result, bool cancel_requested,
               const std::string& job_id, int time_limit_min);

class SlurmExecutor final : public Executor {
 public:
  SlurmExecutor(Store& store, EventHub& hub, SlurmOptions options);
  ~SlurmExecutor() override;

  void start() override;
  void enqueue(std::int64_t id, int priority) override;
  CancelOutcome cancel(std::int64_t id) override;
  void shutdown() override;  // stops following; the jobs go on in Slurm
  QueueStats stats() override;

 private:
  struct Job {
    std::int64_t test_id = 0;
    std::string job_id;  // empty until submitted
    std::filesystem::path dir;
    std::string state;  // Slurm's, as last seen
    bool cancel_requested = false;
    int time_limit_min = 0;
    std::uintmax_t curve_offset = 0;  // bytes of curve.csv already ingested
    std::optional<lab::CurveCsvReader> curve;
    std::int64_t next_seq = 0;
    std::string progress_seen;  // the progress file's text last published
    std::set<std::string> snapshots_seen;  // state files already stored
  };

  void follow();
  void submit_pending();
  double whole_run_s(const nlohmann::json& request, double queued_s) const;
  void submit(Job& job);
  void poll();
  void on_state(Job& job, const std::string& state, const std::string& reason);
  void ingest_curve(Job& job);
  void ingest_progress(Job& job);
  void ingest_snapshots(Job& job);
  void finish(Job& job, const std::string& state, const std::string& reason);
  void publish(std::int64_t id, TestStatus status, nlohmann::json extra = nlohmann::json::object());
  std::filesystem::path folder_of(std::int64_t id) const;

  Store& store_;
  EventHub& hub_;
  SlurmOptions options_;
  std::mutex mutex_;
  std::condition_variable wake_;
  std::set<std::tuple<int, std::int64_t>> pending_;  // (-priority, id): not yet submitted
  std::map<std::int64_t, Job> jobs_;                 // submitted (or re-attached), not finished
  std::atomic<bool> stopping_{false};
  std::thread follower_;
};

}  // namespace vgl::server
