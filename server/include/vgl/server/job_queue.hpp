#pragma once
// The local executor: FIFO within a priority (higher first), a fixed set of worker threads,
// each running one test at a time through vgl::lab::run_triaxial with a sink that writes to
// the store and publishes events. Cancellation is a flag the engine polls (TestSink::cancelled).
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <thread>
#include <tuple>
#include <vector>

#include "vgl/lab/run.hpp"
#include "vgl/server/executor.hpp"
#include "vgl/server/sse.hpp"
#include "vgl/server/store.hpp"

namespace vgl::server {

using RunFunction = std::function<lab::TestResult(const lab::TestRequest&, lab::TestSink&, int threads)>;

class JobQueue final : public Executor {
 public:
  JobQueue(Store& store, EventHub& hub, int workers, RunFunction run, int engine_threads = 1);
  ~JobQueue();
  JobQueue(const JobQueue&) = delete;
  JobQueue& operator=(const JobQueue&) = delete;

  void start() override;
  void enqueue(std::int64_t id, int priority) override;
  CancelOutcome cancel(std::int64_t id) override;
  // Running tests are stopped and go back to the queue (status queued); joins the workers.
  void shutdown() override;
  QueueStats stats() override;

 private:
  void work();
  // requeue: the store could not even mark the test running; it goes back to the queue.
  void run_one(std::int64_t id, const std::shared_ptr<std::atomic<bool>>& cancel_flag, int& priority, bool& requeue);

  Store& store_;
  EventHub& hub_;
  RunFunction run_;
  int worker_count_;
  int engine_threads_;
  std::mutex mutex_;
  std::condition_variable wake_;
  // (-priority, sequence, id): the set's order is the run order.
  std::set<std::tuple<int, std::uint64_t, std::int64_t>> queue_;
  std::map<std::int64_t, std::shared_ptr<std::atomic<bool>>> running_;
  std::uint64_t sequence_ = 0;
  std::atomic<bool> stopping_{false};
  std::vector<std::thread> threads_;
};

}  // namespace vgl::server
