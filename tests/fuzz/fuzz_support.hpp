#pragma once
// The service's router with every route installed over an in-memory store and a queue whose
// workers never start (a fuzz run must not run tests), made once per fuzz process.
#include <string>

#include "vgl/server/handlers.hpp"
#include "vgl/server/job_queue.hpp"
#include "vgl/server/log.hpp"
#include "vgl/server/router.hpp"

namespace vgl::fuzz {

struct Service {
  server::Store store{":memory:"};
  server::EventHub hub;
  server::JobQueue queue{store, hub, 1, [](const lab::TestRequest&, lab::TestSink&, int) { return lab::TestResult{}; }};
  server::ApiContext context{store, queue, hub, limits(), VGL_SOURCE_DIR "/web", VGL_SOURCE_DIR "/presets"};
  server::Router router;
  Service() {
    server::set_log_level(server::LogLevel::off);
    router.set_host_policy({{"localhost", "lab.example.org"}, "https://lab.example.org"});
    install_routes(router, context);
  }
  static server::RunLimits limits() {
    server::RunLimits l;
    l.max_queued = 64;  // the queue never drains here; the 503 path gets its share
    return l;
  }
};

inline Service& service() {
  static Service s;
  return s;
}

}  // namespace vgl::fuzz
