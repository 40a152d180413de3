// vgl: the virtual geotechnical laboratory's one program.
#include <CLI/CLI.hpp>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <string>

#include "render_command.hpp"
#include "request_commands.hpp"
#include "exit_codes.hpp"
#include "run_command.hpp"
#include "sweep_command.hpp"
#include "vgl/server/http_server.hpp"
#include "vgl/server/log.hpp"
#include "vgl/version.hpp"

namespace {
// The engine threads' wait at OpenMP barriers. Passive (sleep at once) everywhere but one case:
// a spinning thread whose partner has been descheduled loses its time slice (on this shared
// 2-core machine a two-thread test once ran 10x slower spinning), while on free cores a short
// spin saves the wake-up at each of a step's barriers. Measured (docs/benchmarks.md, "Two
// threads"): 3,000 spins ran the 10,000-grain step 8% faster alone, and 24% slower beside another
// busy two-thread process (which it slowed by 0-3%). So `vgl run --threads N` (N > 1) spins that
// briefly where, at its start, N cores are free: the tasks runnable besides this one leave N CPUs,
// at four of five looks 10 ms apart, and no other vgl spins (a lock file, held while it runs).
// `vgl validate --threads N` chooses alike, so that its estimate is that run's, and holds no lock.
// Everything else (serve, sweep, one thread) waits passively. libgomp reads its policy once,
// before main: choose it where the caller chose none, and start again.

int threads_asked(int argc, char** argv) {
  for (int k = 2; k < argc; ++k) {
    const std::string a = argv[k];
    if (a == "--threads" && k + 1 < argc) return std::atoi(argv[k + 1]);
    if (a.rfind("--threads=", 0) == 0) return std::atoi(a.c_str() + 10);
  }
  return 1;
}

// Whether `threads` cores are free now: the runnable tasks other than this one (/proc/loadavg's
// fourth field, "running/total") leave them at four or more of five looks 10 ms apart. A busy
// process is runnable at every look; a kernel thread or a process just ending shows at one now
// and then (one look in three runs right after another test, docs/benchmarks.md), and all five
// had made a third of the runs wait passively for it.
bool cores_free(int threads) {
  const long cpus = sysconf(_SC_NPROCESSORS_ONLN);
  int free_looks = 0;
  for (int look = 0; look < 5; ++look) {
    if (look > 0) usleep(10000);
    std::FILE* f = std::fopen("/proc/loadavg", "r");
    if (!f) return false;
    double l1, l5, l15;
    int running = 0, total = 0;
    const int got = std::fscanf(f, "%lf %lf %lf %d/%d", &l1, &l5, &l15, &running, &total);
    std::fclose(f);
    if (got != 5) return false;
    free_looks += (running - 1) + threads <= cpus;
  }
  return free_looks >= 4;
}

// One spinning vgl at a time: two started together would each look while the other sleeps
// between its looks. The lock file's descriptor, locked, or -1 where another vgl holds it. A run
// keeps it open across the exec, so the lock lasts until the run ends.
int take_spin_lock() {
  const int fd = open("/tmp/vgl-spinning-waits.lock", O_CREAT | O_RDWR, 0666);
  if (fd < 0) return -1;
  if (flock(fd, LOCK_EX | LOCK_NB) == 0) return fd;
  close(fd);
  return -1;
}

void choose_wait_policy(int argc, char** argv) {
  if (std::getenv("OMP_WAIT_POLICY") || std::getenv("GOMP_SPINCOUNT")) return;
  const std::string command = argc > 1 ? argv[1] : "";
  const int threads = command == "run" || command == "validate" ? threads_asked(argc, argv) : 1;
  int lock = -1;
  const bool spin = threads > 1 && cores_free(threads) && (lock = take_spin_lock()) >= 0;
  if (spin && command != "run") close(lock);  // validate: such a run would spin; it holds nothing
  if ((spin ? setenv("GOMP_SPINCOUNT", "3000", 1) : setenv("OMP_WAIT_POLICY", "passive", 1)) != 0) return;
  execv("/proc/self/exe", argv);  // returns only on failure: carry on with the default policy
}
}  // namespace

int main(int argc, char** argv) {
  choose_wait_policy(argc, argv);
  CLI::App app{"vgl - virtual geotechnical laboratory: fluid-coupled DEM triaxial tests"};
  app.set_version_flag("--version", std::string("vgl ") + vgl::kVersion);
  app.require_subcommand(1);
  app.footer(
      "Exit codes:\n"
      "  0  done: the tests ran to the end, the request is valid\n"
      "  1  a test failed or was cancelled, or its results could not be written\n"
      "  2  bad usage or a bad request: nothing was run\n");

  vgl::server::ServerOptions serve_opts;
  auto* serve = app.add_subcommand("serve", "Run the lab service (REST API and web UI)");
  serve->add_option("--host", serve_opts.host, "Address to listen on")->capture_default_str();
  serve->add_option("--port", serve_opts.port, "Port (0 picks a free one)")->capture_default_str();
  serve->add_option("--db", serve_opts.db_path, "SQLite database file")->capture_default_str();
  serve->add_option("--workers", serve_opts.workers, "Worker threads running tests")
      ->check(CLI::Range(1, 64))
      ->capture_default_str();
  serve->add_option("--token-file", serve_opts.token_file, "Bearer token for mutating requests");
  serve->add_option("--web-root", serve_opts.web_root, "Folder of the web UI (default: the one installed with vgl)");
  serve->add_option("--presets-dir", serve_opts.presets_dir, "Folder of the preset requests (default: as vgl presets)");
  serve->add_option("--max-particles", serve_opts.limits.max_particles, "Refuse tests with more grains (422)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  serve
      ->add_option("--max-run-seconds", serve_opts.limits.max_estimated_s,
                   "Refuse tests whose estimated run time is longer (422)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  serve->add_option("--executor", serve_opts.executor, "Where tests run: local (worker threads) or slurm")
      ->check(CLI::IsMember({"local", "slurm"}))
      ->capture_default_str();
  serve->add_option("--slurm-partition", serve_opts.slurm.partition, "Slurm partition the jobs go to");
  serve->add_option("--slurm-account", serve_opts.slurm.account, "Slurm account to charge");
  serve->add_option("--slurm-time-limit", serve_opts.slurm.time_limit_min,
                    "Every job's time limit in minutes (default: 3x the estimate + 2 min)")
      ->check(CLI::PositiveNumber);
  serve->add_option("--shared-dir", serve_opts.slurm.shared_dir,
                    "Folder shared with the cluster's nodes: a folder per test (request, job script, results)");
  serve->add_option("--slurm-vgl", serve_opts.slurm.vgl_binary,
                    "The vgl program the jobs run on the nodes (default: this one)");
  serve
      ->add_option("--max-request-seconds", serve_opts.limits.max_request_estimated_s,
                   "Refuse requests whose tests together are estimated to run longer (422)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  serve->add_option("--max-series", serve_opts.limits.max_series_tests, "Refuse requests of more tests (413)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  serve->add_option("--max-queued", serve_opts.limits.max_queued, "Refuse new tests while this many wait (503)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  serve->add_flag("--insecure", serve_opts.insecure,
                  "Allow listening beyond loopback without --token-file (anyone who reaches it can delete tests)");
  serve->add_option("--public-url", serve_opts.public_url,
                    "The URL clients use (e.g. https://lab.example.org): its host is accepted in Host and Origin");
  serve->add_option("--cors-origin", serve_opts.cors_origins,
                    "A web page's origin allowed to call the API from a browser, e.g. http://localhost:8888 (a "
                    "notebook); repeat for more. Its answers carry CORS headers; a token is still needed where set");
  serve->add_option("--drain-seconds", serve_opts.drain_s, "On SIGTERM, how long answers in progress may take")
      ->check(CLI::Range(0.0, 300.0))
      ->capture_default_str();
  std::string log_level = "info";
  serve->add_option("--log-level", log_level, "JSON log lines on stderr from this level up")
      ->check(CLI::IsMember({"debug", "info", "warn", "error", "off"}))
      ->capture_default_str();
  serve->callback([&] {
    using vgl::server::LogLevel;
    vgl::server::set_log_level(*vgl::server::parse_log_level(log_level));
    try {
      vgl::server::HttpServer server(serve_opts);
      server.run([&](std::uint16_t port) {
        // The line scripts and tests wait for, at every level but off.
        const auto url = "http://" + serve_opts.host + ':' + std::to_string(port);
        if (vgl::server::log_enabled(LogLevel::info))
          vgl::server::log(LogLevel::info, "vgl serve: listening on " + url, {{"url", url}});
        else
          std::cerr << "vgl serve: listening on " << url << std::endl;
      });
      vgl::server::log(LogLevel::info, "vgl serve: stopped");
    } catch (const std::exception& e) {
      vgl::server::log(LogLevel::error, std::string("vgl serve: ") + e.what());
      if (!vgl::server::log_enabled(LogLevel::error)) std::cerr << "vgl serve: " << e.what() << std::endl;
      std::exit(1);
    }
  });

  int exit_code = 0;
  vgl::cli::add_request_commands(app, exit_code);
  vgl::cli::add_sweep_command(app, exit_code);

  std::string spec, out_dir;
  int threads = 1;
  bool quiet = false;
  std::string progress_file;
  auto* run = app.add_subcommand("run", "Run a test (or a series) from a request file and write its results");
  run->add_option("spec", spec, "Request JSON file (or a preset file)")->required()->check(CLI::ExistingFile);
  run->add_option("--out", out_dir, "Output folder: curve.csv, result.json, snapshots/")->required();
  run->add_option("--threads", threads, "Engine threads")->check(CLI::Range(1, 256))->capture_default_str();
  run->add_flag("--quiet", quiet, "No progress bar");
  run->add_option("--progress-file", progress_file, "Keep the latest progress in this file as JSON (for a follower)");
  std::string specimen_cache;
  run->add_option("--specimen-cache", specimen_cache,
                  "Folder that keeps prepared specimens (and e_min/e_max) for reuse by later runs");
  run->callback(
      [&] { exit_code = vgl::cli::run_tests(spec, out_dir, threads, quiet, progress_file, specimen_cache); });

  vgl::cli::add_render_command(app, exit_code);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);  // prints help, the version, or what is wrong
    return code == 0 ? vgl::cli::kExitDone : vgl::cli::kExitBadRequest;
  }
  return exit_code;
}
