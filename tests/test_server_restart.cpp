// The service as a child process (build/bin/vgl serve): kill -9 while a test runs, restart on
// the same database, nothing is lost; SIGTERM re-queues running tests.
#include <catch2/catch.hpp>

#include "support/lab_requests.hpp"
#include "support/server_fixture.hpp"

using namespace std::chrono_literals;
namespace http = boost::beast::http;
using vgl::test::get;

namespace {

std::vector<std::string> serve_args(const vgl::test::TempDir& dir, int workers) {
  return {"--db",          dir.file("vgl.sqlite"),
          "--workers",     std::to_string(workers),
          "--web-root",    std::string(VGL_SOURCE_DIR) + "/web",
          "--presets-dir", std::string(VGL_SOURCE_DIR) + "/presets"};
}

std::int64_t submit(std::uint16_t port, const nlohmann::json& body) {
  const auto r = vgl::test::request(port, http::verb::post, "/api/tests", body.dump());
  INFO(r.body);
  REQUIRE(r.status == 201);
  return r.json().at("id").get<std::int64_t>();
}

bool has_status(const nlohmann::json& v, const char* s) { return v.is_object() && v.value("status", "") == s; }

void check_complete_curve(std::uint16_t port, std::int64_t id) {
  const auto curve = get(port, "/api/tests/" + std::to_string(id) + "/curve").json();
  const auto& strain = curve.at("data").at("axial_strain");
  REQUIRE(strain.size() >= 2);
  // One run's records, in order: the partial run before the kill left nothing behind.
  for (std::size_t i = 1; i < strain.size(); ++i) CHECK(strain[i].get<double>() > strain[i - 1].get<double>());
}

}  // namespace

TEST_CASE("kill -9 while a test runs; the restarted server completes it", "[server][restart]") {
  vgl::test::TempDir dir;
  std::int64_t running = 0, queued = 0, finished = 0;
  {
    vgl::test::ChildServer server(VGL_BINARY, serve_args(dir, 1));
    finished = submit(server.port, vgl::test::quick_request());
    REQUIRE(has_status(vgl::test::wait_for_test(
                           server.port, finished, [](const auto& v) { return has_status(v, "done"); }, 120s, 50ms),
                       "done"));
    // Long enough to be running still 1.5 s in (2000 grains to 10%, 2.7 s in all, had finished by
    // then on other last bits, and the queued test with it).
    running = submit(server.port, vgl::test::slow_request());
    queued = submit(server.port, vgl::test::quick_request());
    const auto view = vgl::test::wait_for_test(
        server.port, running, [](const auto& v) { return has_status(v, "running"); }, 60s);
    REQUIRE(has_status(view, "running"));
    std::this_thread::sleep_for(1500ms);  // well into the run, records written
    CHECK(get(server.port, "/api/tests/" + std::to_string(queued)).json().at("status") == "queued");
    const int status = server.kill_now(SIGKILL);
    CHECK(WIFSIGNALED(status));
  }
  vgl::test::ChildServer server(VGL_BINARY, serve_args(dir, 1));
  CHECK(get(server.port, "/api/tests/" + std::to_string(finished)).json().at("status") == "done");
  for (auto id : {running, queued}) {
    const auto view = vgl::test::wait_for_test(
        server.port, id, [](const auto& v) { return has_status(v, "done"); }, 180s, 100ms);
    INFO(view.dump());
    REQUIRE(has_status(view, "done"));
    check_complete_curve(server.port, id);
  }
  check_complete_curve(server.port, finished);
  CHECK(get(server.port, "/api/tests").json().at("total") == 3);
}

TEST_CASE("SIGTERM stops gracefully: the running test is re-queued, not lost", "[server][restart]") {
  vgl::test::TempDir dir;
  std::int64_t id = 0;
  {
    vgl::test::ChildServer server(VGL_BINARY, serve_args(dir, 2));
    id = submit(server.port, vgl::test::slow_request(2000, 0.10));
    REQUIRE(has_status(vgl::test::wait_for_test(
                           server.port, id, [](const auto& v) { return has_status(v, "running"); }, 60s),
                       "running"));
    const auto t0 = vgl::test::Clock::now();
    const int status = server.kill_now(SIGTERM);
    CHECK(WIFEXITED(status));
    CHECK(WEXITSTATUS(status) == 0);
    CHECK(vgl::test::Clock::now() - t0 < 5s);
  }
  vgl::test::ChildServer server(VGL_BINARY, serve_args(dir, 2));
  const auto view = vgl::test::wait_for_test(
      server.port, id, [](const auto& v) { return has_status(v, "done"); }, 180s, 100ms);
  REQUIRE(has_status(view, "done"));
  check_complete_curve(server.port, id);
}
