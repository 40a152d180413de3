#include "vgl/server/slurm_executor.hpp"

#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <iostream>
#include <sstream>

#include "vgl/lab/estimate.hpp"
#include "vgl/lab/request.hpp"
#include "vgl/lab/snapshot.hpp"
#include "vgl/server/job_script.hpp"

extern char** environ;

namespace vgl::server {

namespace fs = std::filesystem;

namespace {

struct CommandResult {
  int exit_code = -1;  // -1: could not be started
  std::string output;  // stdout and stderr together
};

// Runs a program (no shell: arguments are passed as they are) and collects what it prints.
CommandResult run_program(const std::vector<std::string>& argv) {
  int pipe_fds[2];
  if (pipe(pipe_fds) != 0) return {-1, "pipe failed"};
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, pipe_fds[1], STDOUT_FILENO);
  posix_spawn_file_actions_adddup2(&actions, pipe_fds[1], STDERR_FILENO);
  posix_spawn_file_actions_addclose(&actions, pipe_fds[0]);
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  close(pipe_fds[1]);
  CommandResult result;
  if (rc != 0) {
    close(pipe_fds[0]);
    result.output = argv[0] + ": cannot be started (is Slurm installed on this machine?)";
    return result;
  }
  char buf[4096];
  for (ssize_t n; (n = read(pipe_fds[0], buf, sizeof buf)) > 0;) result.output.append(buf, static_cast<std::size_t>(n));
  close(pipe_fds[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return result;
}

std::string trimmed(std::string s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == '\r' || s.back() == ' ')) s.pop_back();
  return s;
}

std::optional<std::string> read_file(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

nlohmann::json read_json(const fs::path& file) {
  const auto text = read_file(file);
  if (!text) return nullptr;
  return nlohmann::json::parse(*text, nullptr, false);  // discarded (null-like) on error
}

// "KEY=value KEY=value ..." of scontrol -o: the value of one key.
std::string scontrol_field(const std::string& line, const std::string& key) {
  const auto at = line.find(key + "=");
  if (at == std::string::npos) return {};
  const auto start = at + key.size() + 1;
  return line.substr(start, line.find(' ', start) - start);
}

bool slurm_finished(std::string_view state) {
  return state != "PENDING" && state != "CONFIGURING" && state != "RUNNING" && state != "COMPLETING" &&
         state != "SUSPENDED" && state != "REQUEUED" && state != "RESIZING" && state != "SIGNALING" &&
         state != "STAGE_OUT" && state != "STOPPED" && state != "RESV_DEL_HOLD" && state != "REQUEUE_HOLD" &&
         state != "REQUEUE_FED";
}

}  // namespace

JobEnd job_end(std::string_view state, std::string_view reason, const nlohmann::json& result, bool cancel_requested,
               const std::string& job_id, int time_limit_min) {
  const std::string slurm = "Slurm job " + job_id + " ";
  const std::string why = reason.empty() || reason == "None" ? "" : " (" + std::string(reason) + ")";
  if (state == "COMPLETED" || state == "FAILED") {
    // The run itself says how it ended, when it got as far as writing its result.
    if (result.is_object() && result.contains("status")) {
      const auto status = result["status"].get<std::string>();
      if (status == "done" && state == "COMPLETED") return {TestStatus::done, ""};
      if (status == "cancelled") return {TestStatus::cancelled, ""};
      if (status == "failed") return {TestStatus::failed, result.value("error", std::string("the run failed"))};
    }
    if (state == "COMPLETED") return {TestStatus::failed, slurm + "completed without writing its result"};
    return {TestStatus::failed, slurm + "FAILED" + why + " before the run wrote its result"};
  }
  if (state == "CANCELLED" && cancel_requested) return {TestStatus::cancelled, ""};
  if (state == "TIMEOUT")
    return {TestStatus::failed,
            slurm + "TIMEOUT: killed by Slurm at its time limit of " + std::to_string(time_limit_min) + " min" + why};
  if (state == "CANCELLED") return {TestStatus::failed, slurm + "CANCELLED by Slurm or an administrator" + why};
  if (state == "OUT_OF_MEMORY")
    return {TestStatus::failed, slurm + "OUT_OF_MEMORY: killed for using more memory than it asked for" + why};
  return {TestStatus::failed, slurm + std::string(state) + why};
}

SlurmExecutor::SlurmExecutor(Store& store, EventHub& hub, SlurmOptions options)
    : store_(store), hub_(hub), options_(std::move(options)) {
  if (options_.partition.empty()) throw std::invalid_argument("--slurm-partition is required with --executor slurm");
  if (options_.shared_dir.empty()) throw std::invalid_argument("--shared-dir is required with --executor slurm");
  std::error_code ec;
  fs::create_directories(options_.shared_dir, ec);
  if (!fs::is_directory(options_.shared_dir, ec))
    throw std::invalid_argument("--shared-dir " + options_.shared_dir.string() + " is not a folder that can be made");
  options_.shared_dir = fs::absolute(options_.shared_dir);
  if (options_.vgl_binary.empty()) options_.vgl_binary = this_program();
  const auto probe = run_program({"squeue", "--version"});
  if (probe.exit_code != 0) throw std::runtime_error("the Slurm executor needs squeue: " + trimmed(probe.output));
}

SlurmExecutor::~SlurmExecutor() { shutdown(); }

fs::path SlurmExecutor::folder_of(std::int64_t id) const {
  return options_.shared_dir / ("test-" + std::to_string(id));
}

void SlurmExecutor::start() {
  follower_ = std::thread([this] { follow(); });
}

void SlurmExecutor::enqueue(std::int64_t id, int priority) {
  {
    std::lock_guard lock(mutex_);
    pending_.emplace(-priority, id);
  }
  wake_.notify_one();
}

CancelOutcome SlurmExecutor::cancel(std::int64_t id) {
  std::string job_id;
  {
    std::lock_guard lock(mutex_);
    for (auto it = pending_.begin(); it != pending_.end(); ++it) {
      if (std::get<1>(*it) != id) continue;
      pending_.erase(it);
      store_.mark_cancelled(id);
      publish(id, TestStatus::cancelled);
      return CancelOutcome::removed_from_queue;
    }
    const auto it = jobs_.find(id);
    if (it == jobs_.end()) return CancelOutcome::not_active;
    it->second.cancel_requested = true;
    job_id = it->second.job_id;
  }
  const auto r = run_program({"scancel", job_id});
  if (r.exit_code != 0) std::cerr << "vgl serve: scancel " << job_id << ": " << trimmed(r.output) << std::endl;
  wake_.notify_one();
  return CancelOutcome::stopping_running;
}

void SlurmExecutor::shutdown() {
  stopping_ = true;
  wake_.notify_all();
  if (follower_.joinable()) follower_.join();
}

QueueStats SlurmExecutor::stats() {
  std::lock_guard lock(mutex_);
  QueueStats s;
  s.queued = pending_.size();
  for (const auto& [id, job] : jobs_) {
    if (job.state == "RUNNING" || job.state == "COMPLETING")
      ++s.busy;
    else
      ++s.queued;
  }
  return s;
}

void SlurmExecutor::publish(std::int64_t id, TestStatus status, nlohmann::json extra) {
  nlohmann::json data = {{"id", id}, {"status", name_of(status)}};
  data.update(extra);
  const auto event_id = store_.add_event(id, "status", data);
  hub_.publish("status", data, event_id);
}

void SlurmExecutor::follow() {
  while (!stopping_) {
    try {
      submit_pending();
      poll();
    } catch (const std::exception& e) {  // the store or the file system; try again next round
      std::cerr << "vgl serve: slurm executor: " << e.what() << std::endl;
    }
    std::unique_lock lock(mutex_);
    wake_.wait_for(lock, std::chrono::milliseconds(options_.poll_interval_ms),
                   [this] { return stopping_.load() || !pending_.empty(); });
  }
}

void SlurmExecutor::submit_pending() {
  for (;;) {
    std::int64_t id = 0;
    {
      std::lock_guard lock(mutex_);
      if (pending_.empty() || stopping_) return;
      id = std::get<1>(*pending_.begin());
      pending_.erase(pending_.begin());
    }
    Job job;
    job.test_id = id;
    job.dir = folder_of(id);
    submit(job);
    if (job.job_id.empty()) continue;  // failed (the test says why) or gone
    std::lock_guard lock(mutex_);
    jobs_.emplace(id, std::move(job));
  }
}

// The estimate a job's time limit is taken from: the queued one, or the whole run's with its
// preparation where that is longer. A test queued without its preparation (its specimen in the
// shared folder) may find it evicted, or wait for another job preparing it: Slurm would kill it
// at a limit that counted none.
double SlurmExecutor::whole_run_s(const nlohmann::json& request, double queued_s) const {
  const auto parsed = lab::parse_request(request);
  if (!parsed.ok() || parsed.tests.size() != 1) return queued_s;
  return std::max(queued_s, lab::estimate_run(parsed.tests.front(), std::max(1, options_.engine_threads)).seconds);
}

void SlurmExecutor::submit(Job& job) {
  const auto row = store_.test(job.test_id);
  if (!row || row->status != TestStatus::queued) return;  // deleted or cancelled meanwhile
  const auto request_text = row->request.dump(2) + "\n";
  job.time_limit_min = options_.time_limit_min > 0
                           ? options_.time_limit_min
                           : static_cast<int>(std::ceil((3 * whole_run_s(row->request, row->estimated_s) + 120) / 60));
  // Re-attach: this test's folder already names a job for the same request (a restart).
  if (const auto known = read_json(job.dir / "job.json"); known.is_object() && known.contains("job_id")) {
    if (read_file(job.dir / "request.json") == request_text) {
      job.job_id = known["job_id"].get<std::string>();
      job.time_limit_min = known.value("time_limit_min", job.time_limit_min);
      std::cerr << "vgl serve: test " << job.test_id << ": following Slurm job " << job.job_id << " again" << std::endl;
      return;
    }
  }
  std::error_code ec;
  fs::remove_all(job.dir, ec);
  fs::create_directories(job.dir, ec);
  std::ofstream(job.dir / "request.json") << request_text;
  const int threads = std::max(1, options_.engine_threads);
  {
    std::ofstream script(job.dir / "job.sh");
    script << "#!/bin/sh\n# vgl test " << job.test_id << " (" << row->name << "), submitted by vgl serve\n"
           << "exec " << shell_quote(options_.vgl_binary) << " run " << shell_quote((job.dir / "request.json").string())
           << " --out " << shell_quote((job.dir / "out").string()) << " --threads " << threads << " --quiet"
           << " --progress-file " << shell_quote((job.dir / "progress.json").string());
    if (!options_.specimen_cache.empty())  // the jobs share prepared specimens (and wait for one another's)
      script << " --specimen-cache " << shell_quote(options_.specimen_cache.string());
    script << "\n";
  }
  fs::permissions(job.dir / "job.sh", fs::perms::owner_all | fs::perms::group_read | fs::perms::others_read, ec);
  if (!std::ifstream(job.dir / "job.sh")) {
    store_.mark_failed(job.test_id, "cannot write the job's files in --shared-dir " + options_.shared_dir.string());
    publish(job.test_id, TestStatus::failed, {{"error", "cannot write the job's files"}});
    return;
  }
  // Memory from the grain count: a generous 40 kB a grain beside the program's own 256 MB.
  const double grains = row->request.value("specimen", nlohmann::json::object()).value("particles", 1000.0);
  const long mem_mb = 256 + static_cast<long>(std::ceil(grains * 40e3 / 1e6));
  std::vector<std::string> argv = {"sbatch",
                                   "--parsable",
                                   "--job-name=vgl-test-" + std::to_string(job.test_id),
                                   "--partition=" + options_.partition,
                                   "--time=" + std::to_string(job.time_limit_min),
                                   "--cpus-per-task=" + std::to_string(threads),
                                   "--mem=" + std::to_string(mem_mb),
                                   "--output=" + (job.dir / "slurm.out").string(),
                                   "--chdir=" + job.dir.string()};
  if (!options_.account.empty()) argv.push_back("--account=" + options_.account);
  argv.push_back((job.dir / "job.sh").string());
  const auto r = run_program(argv);
  const auto out = trimmed(r.output);
  if (r.exit_code != 0 || out.empty()) {
    const std::string error = "Slurm refused the job: " + (out.empty() ? std::string("sbatch failed") : out);
    store_.mark_failed(job.test_id, error);
    publish(job.test_id, TestStatus::failed, {{"error", error}});
    return;
  }
  job.job_id = out.substr(0, out.find(';'));  // --parsable: "id" or "id;cluster"
  std::ofstream(job.dir / "job.json") << nlohmann::json{{"job_id", job.job_id},
                                                        {"test_id", job.test_id},
                                                        {"time_limit_min", job.time_limit_min},
                                                        {"mem_mb", mem_mb},
                                                        {"threads", threads}}
                                             .dump()
                                      << '\n';
  store_.add_event(job.test_id, "executor", {{"id", job.test_id}, {"slurm_job_id", job.job_id}});
}

void SlurmExecutor::poll() {
  std::vector<std::pair<std::int64_t, std::string>> watched;
  {
    std::lock_guard lock(mutex_);
    for (const auto& [id, job] : jobs_) watched.emplace_back(id, job.job_id);
  }
  if (watched.empty()) return;
  std::string list;
  for (const auto& [id, job_id] : watched) list += (list.empty() ? "" : ",") + job_id;
  const auto r = run_program({"squeue", "-h", "-t", "all", "-o", "%i|%T|%r", "-j", list});
  std::map<std::string, std::pair<std::string, std::string>> seen;  // job id -> (state, reason)
  if (r.exit_code == 0) {
    std::istringstream lines(r.output);
    for (std::string line; std::getline(lines, line);) {
      const auto a = line.find('|'), b = line.find('|', a + 1);
      if (a == std::string::npos || b == std::string::npos) continue;
      seen[line.substr(0, a)] = {line.substr(a + 1, b - a - 1), trimmed(line.substr(b + 1))};
    }
  }
  // squeue answers an error for the whole list once one id is unknown: ask scontrol per job.
  for (const auto& [id, job_id] : watched) {
    if (seen.count(job_id)) continue;
    const auto s = run_program({"scontrol", "-o", "show", "job", job_id});
    if (s.exit_code == 0) {
      seen[job_id] = {scontrol_field(s.output, "JobState"), scontrol_field(s.output, "Reason")};
    } else if (s.output.find("Invalid job id") != std::string::npos) {
      seen[job_id] = {"GONE", "Slurm no longer knows the job"};
    }  // else: the controller does not answer; ask again next round
  }
  std::lock_guard lock(mutex_);
  for (const auto& [id, job_id] : watched) {
    const auto it = jobs_.find(id);
    const auto state = seen.find(job_id);
    if (it == jobs_.end() || state == seen.end()) continue;
    on_state(it->second, state->second.first, state->second.second);
    if (slurm_finished(it->second.state)) jobs_.erase(it);
  }
}

void SlurmExecutor::on_state(Job& job, const std::string& state, const std::string& reason) {
  const bool was_running = job.state == "RUNNING" || job.state == "COMPLETING";
  job.state = state;
  if ((state == "RUNNING" || state == "COMPLETING") && !was_running) {
    const auto status = store_.status(job.test_id);
    if (status == TestStatus::queued) {
      store_.mark_running(job.test_id);
      publish(job.test_id, TestStatus::running, {{"progress", 0.0}, {"phase", ""}, {"slurm_job_id", job.job_id}});
    }
  }
  if (state == "RUNNING" || state == "COMPLETING") {
    ingest_curve(job);
    ingest_progress(job);
    ingest_snapshots(job);
  }
  if (slurm_finished(state)) finish(job, state, reason);
}

void SlurmExecutor::ingest_curve(Job& job) {
  std::ifstream in(job.dir / "out" / "curve.csv", std::ios::binary);
  if (!in) return;
  in.seekg(static_cast<std::streamoff>(job.curve_offset));
  std::vector<lab::TriaxialRecord> rows;
  std::string line;
  while (std::getline(in, line)) {
    if (in.eof()) break;  // a line still being written: read it next time
    job.curve_offset += line.size() + 1;
    if (!job.curve) {
      job.curve.emplace(line);
      continue;
    }
    if (auto r = job.curve->row(line)) rows.push_back(*r);
  }
  if (rows.empty()) return;
  store_.append_records(job.test_id, job.next_seq, rows);
  job.next_seq += static_cast<std::int64_t>(rows.size());
}

void SlurmExecutor::ingest_progress(Job& job) {
  const auto text = read_file(job.dir / "progress.json");
  if (!text || *text == job.progress_seen) return;
  job.progress_seen = *text;
  const auto p = nlohmann::json::parse(*text, nullptr, false);
  if (!p.is_object()) return;
  lab::Progress progress{p.value("phase", std::string()), p.value("progress", 0.0), p.value("eta_s", 0.0)};
  store_.set_progress(job.test_id, progress);
  hub_.publish("progress", {{"id", job.test_id},
                            {"status", "running"},
                            {"progress", progress.fraction},
                            {"phase", progress.phase},
                            {"eta_s", progress.eta_s}});
}

// The state files `vgl run` writes (snapshots/snapshot-N.vgls); one still being written does
// not decode yet and is read again next round.
void SlurmExecutor::ingest_snapshots(Job& job) {
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(job.dir / "out" / "snapshots", ec)) {
    const auto name = entry.path().filename().string();
    if (entry.path().extension() != ".vgls" || job.snapshots_seen.count(name)) continue;
    const auto blob = read_file(entry.path());
    if (!blob) continue;
    try {
      const lab::Snapshot snapshot = lab::decode_snapshot(*blob);
      store_.add_snapshot(job.test_id, snapshot, *blob);
      job.snapshots_seen.insert(name);
    } catch (const std::exception&) {
      // truncated: the job is still writing it
    }
  }
}

void SlurmExecutor::finish(Job& job, const std::string& state, const std::string& reason) {
  ingest_curve(job);
  ingest_snapshots(job);
  const auto status = store_.status(job.test_id);
  if (!status || is_finished(*status)) return;  // deleted meanwhile
  const auto result = read_json(job.dir / "out" / "result.json");
  const auto end = job_end(state, reason, result, job.cancel_requested, job.job_id, job.time_limit_min);
  switch (end.status) {
    case TestStatus::done: {
      lab::TestResult r{result.value("summary", nlohmann::json::object()),
                        result.value("cost", nlohmann::json::object()), result.value("notes", nlohmann::json::array())};
      r.cost["executor"] = {{"kind", "slurm"}, {"job_id", job.job_id}};
      store_.mark_done(job.test_id, r);
      publish(job.test_id, TestStatus::done, {{"progress", 1.0}});
      break;
    }
    case TestStatus::cancelled:
      store_.mark_cancelled(job.test_id);
      publish(job.test_id, TestStatus::cancelled);
      break;
    default:
      store_.mark_failed(job.test_id, end.error);
      publish(job.test_id, TestStatus::failed, {{"error", end.error}});
  }
}

}  // namespace vgl::server
