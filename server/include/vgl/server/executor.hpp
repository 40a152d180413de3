#pragma once
// Where tests run: an executor takes queued tests from the store and runs them, writing their
// records, result and events back. Two kinds: the server's own worker threads (JobQueue, the
// default) and a Slurm cluster (SlurmExecutor). The API, the store and the UI are the same.
#include <cstddef>
#include <cstdint>

namespace vgl::server {

struct QueueStats {
  std::size_t queued = 0;  // waiting (for a worker, or in Slurm's queue)
  int busy = 0;            // running
  int workers = 0;         // worker threads; 0 for a cluster
};

enum class CancelOutcome { removed_from_queue, stopping_running, not_active };

class Executor {
 public:
  virtual ~Executor() = default;
  virtual void start() = 0;
  // A queued test (new, or recovered at start). Returns at once; the run goes on elsewhere.
  virtual void enqueue(std::int64_t id, int priority) = 0;
  virtual CancelOutcome cancel(std::int64_t id) = 0;
  // Stops taking work. Local workers stop their tests and re-queue them; a cluster's jobs go on
  // and are followed again by the next server start.
  virtual void shutdown() = 0;
  virtual QueueStats stats() = 0;
};

}  // namespace vgl::server
