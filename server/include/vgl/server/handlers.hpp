#pragma once
// The REST API's handlers (docs/api.yaml is their contract) and the static files of web-root.
// Handlers run on the handler pool, never on the I/O thread; each is a short store read or
// write. Long work (a test) goes to the job queue.
#include <chrono>
#include <string>

#include "vgl/lab/specimen.hpp"
#include "vgl/server/estimate.hpp"
#include "vgl/server/executor.hpp"
#include "vgl/server/router.hpp"
#include "vgl/server/sse.hpp"
#include "vgl/server/store.hpp"

namespace vgl::server {

struct ApiContext {
  Store& store;
  Executor& queue;
  EventHub& hub;
  RunLimits limits;
  std::string web_root;
  std::string presets_dir;
  std::chrono::steady_clock::time_point started = std::chrono::steady_clock::now();
  const HttpStats* http = nullptr;  // request counters for /api/metrics (the server's router)
  int engine_threads = 1;           // each test's (vgl serve --engine-threads), for the estimates
  // The prepared specimens the runs share (the local workers', or the Slurm jobs' folder in
  // --shared-dir): an estimate leaves out what they hold. Null where runs share none.
  lab::SpecimenCache* specimens = nullptr;
  // Whether the runs obtain their specimens through it here, so that its counts are theirs
  // (/api/metrics; a Slurm job counts in its own process).
  bool specimens_counted_here = false;
};

void install_routes(Router& router, ApiContext& context);

// GET of a file under web_root; "/" is index.html. Paths with "..", backslashes or NUL
// (percent-encoded or not) and anything resolving outside web_root answer 400/404.
Response serve_static(const Request& request, const RouteMatch& match, const std::string& web_root);

// The OpenAPI document (docs/api.yaml, embedded at build time).
std::string_view openapi_yaml();

}  // namespace vgl::server
