#include "vgl/server/job_queue.hpp"

#include <chrono>

#include "vgl/lab/output.hpp"
#include "vgl/server/log.hpp"

namespace vgl::server {

namespace {

using Clock = std::chrono::steady_clock;

nlohmann::json status_event(std::int64_t id, TestStatus status) { return {{"id", id}, {"status", name_of(status)}}; }

// Writes what the engine produces to the store, in batches, and publishes progress at a
// bounded rate (the engine may report far more often than anyone can read).
class StoreSink final : public lab::TestSink {
 public:
  StoreSink(Store& store, EventHub& hub, std::int64_t id, std::shared_ptr<std::atomic<bool>> cancel,
            const std::atomic<bool>& stopping)
      : store_(store), hub_(hub), id_(id), cancel_(std::move(cancel)), stopping_(stopping) {}

  void on_record(const lab::TriaxialRecord& record) override {
    pending_.push_back(record);
    if (pending_.size() >= 256 || Clock::now() - last_flush_ > std::chrono::milliseconds(250)) flush();
  }
  void on_progress(const lab::Progress& p) override {
    const auto now = Clock::now();
    if (p.phase == last_phase_ && now - last_progress_ < std::chrono::milliseconds(200)) return;
    last_phase_ = p.phase;
    last_progress_ = now;
    store_.set_progress(id_, p);
    hub_.publish(
        "progress",
        {{"id", id_}, {"status", "running"}, {"progress", p.fraction}, {"phase", p.phase}, {"eta_s", p.eta_s}});
  }
  void on_snapshot(const lab::Snapshot& snapshot) override {
    store_.add_snapshot(id_, snapshot, lab::encode_snapshot(snapshot));
  }
  bool cancelled() const override { return cancel_->load() || stopping_.load(); }

  void flush() {
    store_.append_records(id_, next_seq_, pending_);
    next_seq_ += static_cast<std::int64_t>(pending_.size());
    pending_.clear();
    last_flush_ = Clock::now();
  }

 private:
  Store& store_;
  EventHub& hub_;
  std::int64_t id_;
  std::shared_ptr<std::atomic<bool>> cancel_;
  const std::atomic<bool>& stopping_;
  std::vector<lab::TriaxialRecord> pending_;
  std::int64_t next_seq_ = 0;
  Clock::time_point last_flush_ = Clock::now();
  Clock::time_point last_progress_{};
  std::string last_phase_;
};

}  // namespace

JobQueue::JobQueue(Store& store, EventHub& hub, int workers, RunFunction run, int engine_threads)
    : store_(store), hub_(hub), run_(std::move(run)), worker_count_(workers), engine_threads_(engine_threads) {}

JobQueue::~JobQueue() { shutdown(); }

void JobQueue::start() {
  for (int i = 0; i < worker_count_; ++i) threads_.emplace_back([this] { work(); });
}

void JobQueue::enqueue(std::int64_t id, int priority) {
  {
    std::lock_guard lock(mutex_);
    queue_.emplace(-priority, sequence_++, id);
  }
  wake_.notify_one();
}

CancelOutcome JobQueue::cancel(std::int64_t id) {
  std::lock_guard lock(mutex_);
  if (auto it = running_.find(id); it != running_.end()) {
    it->second->store(true);
    return CancelOutcome::stopping_running;
  }
  for (auto it = queue_.begin(); it != queue_.end(); ++it) {
    if (std::get<2>(*it) != id) continue;
    queue_.erase(it);
    store_.mark_cancelled(id);
    const auto event_id = store_.add_event(id, "status", status_event(id, TestStatus::cancelled));
    hub_.publish("status", status_event(id, TestStatus::cancelled), event_id);
    return CancelOutcome::removed_from_queue;
  }
  return CancelOutcome::not_active;
}

void JobQueue::shutdown() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;  // running sinks report cancelled(); idle workers wake and leave
  }
  wake_.notify_all();
  for (auto& t : threads_)
    if (t.joinable()) t.join();
  threads_.clear();
}

QueueStats JobQueue::stats() {
  std::lock_guard lock(mutex_);
  return {queue_.size(), static_cast<int>(running_.size()), worker_count_};
}

void JobQueue::work() {
  for (;;) {
    std::int64_t id = 0;
    std::shared_ptr<std::atomic<bool>> flag;
    {
      std::unique_lock lock(mutex_);
      // While the store cannot write no test starts; an idle worker probes it once a second,
      // so the lab recovers by itself when space is freed.
      for (;;) {
        if (stopping_.load()) return;
        if (!store_.fault().empty()) {
          lock.unlock();
          const bool writable = store_.probe();
          if (writable) log(LogLevel::info, "store writable again");
          lock.lock();
          if (!writable) {
            wake_.wait_for(lock, std::chrono::milliseconds(250));
            continue;
          }
        }
        if (!queue_.empty()) break;
        wake_.wait_for(lock, std::chrono::seconds(1));
      }
      id = std::get<2>(*queue_.begin());
      queue_.erase(queue_.begin());
      flag = std::make_shared<std::atomic<bool>>(false);
      running_.emplace(id, flag);
    }
    int priority = 0;
    bool requeue = false;
    try {
      run_one(id, flag, priority, requeue);
    } catch (const std::exception& e) {
      // Only the store can throw here, and only where not even the failure could be written.
      log(LogLevel::error, "test state not saved", {{"test_id", id}, {"cause", e.what()}});
    }
    std::lock_guard lock(mutex_);
    running_.erase(id);
    if (requeue && !stopping_.load()) queue_.emplace(-priority, sequence_++, id);
  }
}

void JobQueue::run_one(std::int64_t id, const std::shared_ptr<std::atomic<bool>>& cancel_flag, int& priority,
                       bool& requeue) {
  const auto row = store_.test(id);
  if (!row || row->status != TestStatus::queued) return;  // deleted or cancelled meanwhile
  priority = row->priority;
  // The event log is a record, not the state: a state written without its event stands.
  auto publish = [&](TestStatus status, nlohmann::json extra = nlohmann::json::object()) {
    auto data = status_event(id, status);
    data.update(extra);
    std::int64_t event_id = 0;  // 0: not stored (a storage fault); the live frame still goes out
    try {
      event_id = store_.add_event(id, "status", data);
    } catch (const StoreError&) {
    }
    hub_.publish("status", data, event_id);
  };
  // A failure whose cause is the store: the test fails with that reason; its partial records
  // stay (they are true as far as they go).
  auto fail = [&](const std::string& error) {
    store_.mark_failed(id, error);
    publish(TestStatus::failed, {{"error", error}});
  };
  const auto parsed = lab::parse_request(row->request);
  if (!parsed.ok() || parsed.tests.size() != 1) {
    fail("the stored request is no longer valid: " + lab::to_json(parsed.errors).dump());
    return;
  }
  try {
    store_.mark_running(id);
  } catch (const StoreError& e) {
    if (!e.fault()) throw;
    requeue = true;  // nothing of it ran; it starts when the store can write again
    return;
  }
  publish(TestStatus::running, {{"progress", 0.0}, {"phase", ""}});
  StoreSink sink(store_, hub_, id, cancel_flag, stopping_);
  try {
    const auto result = run_(parsed.tests.front(), sink, engine_threads_);
    sink.flush();
    store_.mark_done(id, result);
    publish(TestStatus::done, {{"progress", 1.0}});
  } catch (const lab::TestCancelled&) {
    if (cancel_flag->load()) {
      try {
        sink.flush();
      } catch (const StoreError& f) {
        if (!f.fault()) throw;
      }
      store_.mark_cancelled(id);
      publish(TestStatus::cancelled);
    } else {  // server shutting down: the test runs again from the start next time
      store_.requeue(id);
      publish(TestStatus::queued, {{"reason", "server shutting down; re-queued"}});
    }
  } catch (const StoreError& e) {
    fail(e.fault() ? "the store could not save this test's results: " + e.reason() : std::string(e.what()));
  } catch (const std::exception& e) {
    try {
      sink.flush();
    } catch (const StoreError& f) {
      if (!f.fault()) throw;
    }
    fail(e.what());
  }
}

}  // namespace vgl::server
