#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "vgl/server/estimate.hpp"
#include "vgl/server/job_queue.hpp"
#include "vgl/server/slurm_executor.hpp"

namespace vgl::server {

struct ServerOptions {
  std::string host = "127.0.0.1";
  std::uint16_t port = 8080;  // 0 picks a free port
  std::string db_path = "var/vgl.sqlite";
  std::string web_root;     // empty: vgl::lab::shipped_data_dir("web", "VGL_WEB_ROOT")
  std::string presets_dir;  // empty: vgl::lab::default_presets_dir()
  int workers = 2;
  std::string token_file;  // empty: no token needed (allowed on loopback only, unless insecure)
  bool insecure = false;   // listen beyond loopback without a token (a warning on every start)
  std::string public_url;  // "https://lab.example.org": its host is accepted in Host, its origin in Origin
  // Origins of other pages allowed to call the API from a browser ("http://localhost:8888", a
  // notebook): CORS headers on their answers, their state changes accepted. Empty: none.
  std::vector<std::string> cors_origins;
  std::size_t max_body_bytes = 1 << 20;
  std::size_t max_header_bytes = 16 << 10;
  int handler_threads = 2;  // run the read handlers, off the I/O thread
  int submit_threads = 1;   // run the state-changing handlers (validation, series expansion)
  double drain_s = 5;       // on stop: how long answers in progress may take to finish
  int engine_threads = 1;   // per test (1: deterministic)
  RunLimits limits;
  RunFunction run;                 // empty: vgl::lab::run_triaxial (local executor)
  std::string executor = "local";  // "local": worker threads here; "slurm": batch jobs
  SlurmOptions slurm;              // for the Slurm executor
};

// Runs the lab service until stop() or SIGINT/SIGTERM: one I/O thread (listener, sessions,
// event streams, health), a pool for reads, one for state changes, the job queue's workers.
// The constructor checks the options and binds the port before it opens the store, so that a
// start that fails leaves no database behind. On the way out no new request is read, answers
// in progress get drain_s to finish, running tests are stopped and re-queued. on_listening
// gets the bound port.
class HttpServer {
 public:
  explicit HttpServer(ServerOptions options);
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  void run(const std::function<void(std::uint16_t port)>& on_listening = {});
  void stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vgl::server
