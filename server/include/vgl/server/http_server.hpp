#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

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
  std::string token_file;  // empty: no token needed
  std::size_t max_body_bytes = 1 << 20;
  std::size_t max_header_bytes = 16 << 10;
  int handler_threads = 2;  // run the handlers, off the I/O thread
  int engine_threads = 1;   // per test (1: deterministic)
  RunLimits limits;
  RunFunction run;                 // empty: vgl::lab::run_triaxial (local executor)
  std::string executor = "local";  // "local": worker threads here; "slurm": batch jobs
  SlurmOptions slurm;              // for the Slurm executor
};

// Runs the lab service until stop() or SIGINT/SIGTERM: one I/O thread (listener, sessions,
// event streams), a handler pool, the job queue's workers. On the way out running tests are
// stopped and re-queued. on_listening gets the bound port.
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
