// The service under hostile input and in real operation: nested and overflowing JSON, series
// and queue limits, health while heavy requests are refused, Host/Origin, HEAD, Expect,
// absolute-form targets, event filters, a full disk, logs, metrics, draining on stop.
#include <sys/mount.h>
#include <sys/statvfs.h>

#include <catch2/catch.hpp>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>

#include "support/lab_requests.hpp"
#include "support/run_command.hpp"
#include "support/server_fixture.hpp"
#include "vgl/lab/run.hpp"
#include "vgl/server/estimate.hpp"
#include "vgl/server/log.hpp"

using namespace std::chrono_literals;
using vgl::test::Clock;
using vgl::test::get;
using vgl::test::request;
namespace http = boost::beast::http;

namespace {

// A stand-in for the engine: one record a millisecond until the test is told to finish (a
// request named "quick" finishes after 20), cancelled, or the store refuses its records.
struct FakeLab {
  std::atomic<bool> finish{false};
  vgl::server::RunFunction run() {
    return [this](const vgl::lab::TestRequest& r, vgl::lab::TestSink& sink, int) {
      for (int i = 0; i < 600000; ++i) {
        vgl::lab::TriaxialRecord rec{};
        rec.axial_strain = 1e-5 * i;
        sink.on_record(rec);
        if (sink.cancelled()) throw vgl::lab::TestCancelled();
        if ((r.name == "quick" && i >= 20) || finish.load()) break;
        std::this_thread::sleep_for(1ms);
      }
      return vgl::lab::TestResult{{{"fake", true}}, {{"wall_s", 0.01}}, nlohmann::json::array()};
    };
  }
};

vgl::server::ServerOptions options_for(const vgl::test::TempDir& dir, FakeLab* lab = nullptr) {
  vgl::server::ServerOptions o;
  o.db_path = dir.file("vgl.sqlite");
  o.web_root = std::string(VGL_SOURCE_DIR) + "/web";
  o.presets_dir = std::string(VGL_SOURCE_DIR) + "/presets";
  o.workers = 1;
  if (lab) o.run = lab->run();
  return o;
}

nlohmann::json named(const std::string& name) {
  auto r = vgl::test::quick_request();
  r["name"] = name;
  return r;
}

bool has_status(const nlohmann::json& v, const char* s) { return v.is_object() && v.value("status", "") == s; }

std::string first_error_path(const vgl::test::Reply& r) {
  const auto j = r.json();
  if (!j.is_object() || !j.contains("errors") || j["errors"].empty()) return "<none>";
  return j["errors"][0].value("path", "<none>");
}

std::string series_body(int n) {
  auto body = vgl::test::quick_request();
  auto list = nlohmann::json::array();
  for (int i = 0; i < n; ++i) list.push_back(1000.0 + i);
  body["test"]["confining_pressure_pa"] = list;
  return body.dump();
}

nlohmann::json metrics_json(std::uint16_t port) {
  return request(port, http::verb::get, "/api/metrics", "", "", {{"Accept", "application/json"}}).json();
}

}  // namespace

TEST_CASE("deep nesting and overflowing numbers answer 400 naming where; the server stays up", "[server][hostile]") {
  vgl::test::TempDir dir;
  FakeLab lab;
  vgl::test::InProcessServer server(options_for(dir, &lab));
  const auto port = server.port;
  struct Case {
    std::string what, body;
    int status;
    std::string path;
  };
  const std::vector<Case> cases = {
      {"100,000 nested arrays", std::string(100000, '[') + std::string(100000, ']'), 400, "[0][0][0]"},
      {"75,000 nested objects", [] {
         std::string s;
         for (int i = 0; i < 75000; ++i) s += "{\"a\":";
         return s + "1" + std::string(75000, '}');
       }(), 400, ""},
      {"nesting under a field", R"({"specimen":{"porosity":)" + std::string(5000, '[') + std::string(5000, ']') + "}}",
       400, "specimen.porosity"},
      {"porosity 1e999", R"({"specimen":{"porosity":1e999}})", 400, "specimen.porosity"},
      {"porosity -1e400", R"({"specimen":{"porosity":-1e400}})", 400, "specimen.porosity"},
      {"an overflowing series member", R"({"test":{"confining_pressure_pa":[1e5,2e5,1e999]}})", 400,
       "test.confining_pressure_pa[2]"},
      {"60 levels inside a string field", R"({"name":)" + std::string(60, '[') + std::string(60, ']') + "}", 400,
       "name"},
  };
  for (const auto& c : cases) {
    INFO(c.what);
    const auto r = request(port, http::verb::post, "/api/tests", c.body);
    INFO(r.body.substr(0, 300));
    CHECK(r.status == c.status);
    if (!c.path.empty()) CHECK(first_error_path(r).rfind(c.path, 0) == 0);
    CHECK(r.body.size() < 2000);  // the message names the place, never echoes the document
    if (r.json().value("reason", "") == "depth") CHECK(r.body.find("[[[[[[[[") == std::string::npos);
  }
  CHECK(get(port, "/api/health").status == 200);

  // `vgl validate` reads the same way.
  const std::string file = dir.file("deep.json");
  { std::ofstream(file) << std::string(100000, '[') << std::string(100000, ']'); }
  int status = 0;
  const auto out = vgl::test::run_command(std::string(VGL_BINARY) + " validate " + file + " 2>&1", status);
  INFO(out);
  CHECK(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 2);  // kExitBadRequest
  CHECK(out.find("deeper than 64") != std::string::npos);
  { std::ofstream(file) << R"({"specimen":{"porosity":1e999}})"; }
  const auto out2 = vgl::test::run_command(std::string(VGL_BINARY) + " validate " + file + " 2>&1", status);
  INFO(out2);
  CHECK(WEXITSTATUS(status) == 2);
  CHECK(out2.find("specimen.porosity") != std::string::npos);
}

TEST_CASE("series size, queue length and a whole request's run time are limited", "[server][hostile]") {
  vgl::test::TempDir dir;
  FakeLab lab;
  auto o = options_for(dir, &lab);
  o.limits.max_series_tests = 10;
  o.limits.max_queued = 3;
  // Between one quick test's estimate and three of them.
  auto quick = vgl::lab::parse_request(vgl::test::quick_request()).tests.at(0);
  const double one = vgl::server::estimate_run(quick).seconds;
  o.limits.max_request_estimated_s = 2.5 * one;
  vgl::test::InProcessServer server(o);
  const auto port = server.port;

  const auto t0 = Clock::now();
  const auto big = request(port, http::verb::post, "/api/tests", series_body(20000));
  CHECK(big.status == 413);
  CHECK(first_error_path(big) == "test.confining_pressure_pa");
  CHECK(big.json().value("error", "").find("limit of 10") != std::string::npos);
  CHECK(Clock::now() - t0 < 2s);
  CHECK(metrics_json(port).at("queue_length") == 0);

  const auto three = request(port, http::verb::post, "/api/tests", series_body(3));
  INFO(three.body);
  CHECK(three.status == 422);
  CHECK(three.json().value("error", "").find("per request") != std::string::npos);

  // One worker busy with a test that runs until told; three wait; the fourth is refused.
  const auto blocker = request(port, http::verb::post, "/api/tests", named("blocker").dump());
  REQUIRE(blocker.status == 201);
  const auto blocker_id = blocker.json().at("id").get<std::int64_t>();
  REQUIRE(has_status(vgl::test::wait_for_test(
                         port, blocker_id, [](const auto& v) { return has_status(v, "running"); }, 10s),
                     "running"));
  for (int i = 0; i < 3; ++i) CHECK(request(port, http::verb::post, "/api/tests", named("quick").dump()).status == 201);
  const auto full = request(port, http::verb::post, "/api/tests", named("quick").dump());
  INFO(full.body);
  CHECK(full.status == 503);
  CHECK(full.headers.count("Retry-After"));
  CHECK(full.json().value("reason", "") == "queue_full");
  lab.finish = true;
  CHECK(get(port, "/api/health").status == 200);
}

TEST_CASE("health p99 stays under 50 ms while two 20,000-test series are refused in parallel", "[server][hostile]") {
  vgl::test::TempDir dir;
  FakeLab lab;
  vgl::test::InProcessServer server(options_for(dir, &lab));
  const auto port = server.port;
  const std::string body = series_body(20000);
  std::atomic<bool> done{false};
  std::atomic<int> refused{0}, other{0};
  std::vector<std::thread> heavy;
  for (int k = 0; k < 2; ++k)
    heavy.emplace_back([&] {
      while (!done.load()) {
        const auto r = request(port, http::verb::post, "/api/tests", body);
        (r.status == 413 ? refused : other)++;
      }
    });
  std::vector<double> ms;
  for (int i = 0; i < 200; ++i) {
    const auto t = Clock::now();
    const auto r = get(port, "/api/health");
    ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t).count());
    CHECK(r.status == 200);
    std::this_thread::sleep_for(5ms);
  }
  done = true;
  for (auto& t : heavy) t.join();
  std::sort(ms.begin(), ms.end());
  const double p99 = ms[ms.size() * 99 / 100];
  WARN("health p50 " << ms[ms.size() / 2] << " ms, p99 " << p99 << " ms while " << refused.load()
                     << " series of 20,000 were refused");
  CHECK(refused >= 2);
  CHECK(other == 0);
  CHECK(p99 < 50.0);
}

TEST_CASE("Host and Origin name this server; beyond loopback needs a token; a failed start leaves no database",
          "[server][hostile][security]") {
  vgl::test::TempDir dir;
  FakeLab lab;
  auto o = options_for(dir, &lab);
  o.public_url = "https://lab.example.org";
  vgl::test::InProcessServer server(o);
  const auto port = server.port;
  const std::string self = "127.0.0.1:" + std::to_string(port);
  auto with = [&](http::verb v, const std::map<std::string, std::string>& h, const std::string& body = "") {
    return request(port, v, "/api/tests", body, body.empty() ? "" : "application/json", h).status;
  };
  CHECK(with(http::verb::get, {{"Host", "evil.example"}}) == 403);
  CHECK(with(http::verb::get, {{"Host", "evil.example:" + std::to_string(port)}}) == 403);
  CHECK(with(http::verb::get, {{"Host", "localhost:" + std::to_string(port)}}) == 200);
  CHECK(with(http::verb::get, {{"Host", "[::1]:" + std::to_string(port)}}) == 200);
  CHECK(with(http::verb::get, {{"Host", "LAB.example.org"}}) == 200);
  const auto body = named("quick").dump();
  CHECK(with(http::verb::post, {{"Host", self}, {"Origin", "http://evil.example"}}, body) == 403);
  CHECK(with(http::verb::post, {{"Host", self}, {"Origin", "null"}}, body) == 403);
  CHECK(with(http::verb::post, {{"Host", self}, {"Origin", "http://" + self}}, body) == 201);
  CHECK(with(http::verb::post, {{"Host", "lab.example.org"}, {"Origin", "https://lab.example.org"}}, body) == 201);
  CHECK(with(http::verb::post, {{"Host", self}}, body) == 201);  // not a browser: no Origin
  // Reads may carry any Origin; no CORS header ever grants a foreign page the answer.
  const auto read = request(port, http::verb::get, "/api/tests", "", "", {{"Origin", "http://evil.example"}});
  CHECK(read.status == 200);
  CHECK(read.headers.count("Access-Control-Allow-Origin") == 0);
  // DNS rebinding on the event stream too; HTTP/1.1 without Host is malformed.
  CHECK(vgl::test::raw_exchange(port, "GET /api/events HTTP/1.1\r\nHost: evil.example\r\n\r\n").substr(0, 12) ==
        "HTTP/1.1 403");
  CHECK(vgl::test::raw_exchange(port, "GET /api/health HTTP/1.1\r\n\r\n").substr(0, 12) == "HTTP/1.1 400");

  // Beyond loopback without a token: refused before anything is created.
  vgl::test::TempDir other;
  auto open = options_for(other);
  open.host = "0.0.0.0";
  open.port = 0;
  try {
    vgl::server::HttpServer s(open);
    FAIL("started on 0.0.0.0 without a token");
  } catch (const std::runtime_error& e) {
    CHECK(std::string(e.what()).find("--token-file") != std::string::npos);
  }
  CHECK_FALSE(std::filesystem::exists(open.db_path));
  open.insecure = true;
  CHECK_NOTHROW(vgl::server::HttpServer(open));
  // A port in use: the error names it, and no database appears.
  vgl::test::TempDir third;
  auto busy = options_for(third);
  busy.port = port;
  try {
    vgl::server::HttpServer s(busy);
    FAIL("bound a port in use");
  } catch (const std::runtime_error& e) {
    CHECK(std::string(e.what()).find(std::to_string(port)) != std::string::npos);
  }
  CHECK_FALSE(std::filesystem::exists(busy.db_path));
}

TEST_CASE("--cors-origin: a notebook's page may call the API; other pages may not; a bad origin refuses to start",
          "[server][hostile][security]") {
  vgl::test::TempDir dir;
  FakeLab lab;
  auto o = options_for(dir, &lab);
  const std::string notebook = "http://localhost:8888";
  o.cors_origins = {"HTTP://LocalHost:8888/"};  // as a user may write it: case and a trailing slash
  vgl::test::InProcessServer server(o);
  const auto port = server.port;
  const auto body = named("quick").dump();
  // A read from the allowed page carries the CORS headers; from another page, none.
  auto read = request(port, http::verb::get, "/api/tests", "", "", {{"Origin", notebook}});
  CHECK(read.status == 200);
  CHECK(read.headers["Access-Control-Allow-Origin"] == notebook);
  CHECK(read.headers["Vary"] == "Origin");
  read = request(port, http::verb::get, "/api/tests", "", "", {{"Origin", "http://localhost:9999"}});
  CHECK(read.status == 200);
  CHECK(read.headers.count("Access-Control-Allow-Origin") == 0);
  // The browser's preflight before a JSON POST: allowed methods and headers, or a refusal.
  const std::map<std::string, std::string> preflight = {{"Origin", notebook},
                                                        {"Access-Control-Request-Method", "POST"},
                                                        {"Access-Control-Request-Headers", "content-type"}};
  auto ok = request(port, http::verb::options, "/api/tests", "", "", preflight);
  CHECK(ok.status == 204);
  CHECK(ok.headers["Access-Control-Allow-Origin"] == notebook);
  CHECK(ok.headers["Access-Control-Allow-Methods"].find("POST") != std::string::npos);
  CHECK(ok.headers["Access-Control-Allow-Headers"].find("Content-Type") != std::string::npos);
  CHECK(ok.headers["Access-Control-Allow-Headers"].find("Authorization") != std::string::npos);
  auto evil = preflight;
  evil["Origin"] = "http://evil.example";
  auto refused = request(port, http::verb::options, "/api/tests", "", "", evil);
  CHECK(refused.status == 403);
  CHECK(refused.headers.count("Access-Control-Allow-Origin") == 0);
  CHECK(nlohmann::json::parse(refused.body).at("errors").at(0).at("path") == "Origin");
  // State changes: the allowed page's are accepted (and it may read the answer), others' not.
  auto made = request(port, http::verb::post, "/api/tests", body, "application/json", {{"Origin", notebook}});
  CHECK(made.status == 201);
  CHECK(made.headers["Access-Control-Allow-Origin"] == notebook);
  CHECK(made.headers["Access-Control-Expose-Headers"].find("Location") != std::string::npos);
  CHECK(request(port, http::verb::post, "/api/tests", body, "application/json", {{"Origin", "http://evil.example"}})
            .status == 403);
  CHECK(request(port, http::verb::post, "/api/tests", body, "application/json", {{"Origin", "https://localhost:8888"}})
            .status == 403);  // another scheme is another origin
  // The event stream names the allowed origin too.
  vgl::test::EventReader events(port, "/api/events", "Origin: " + notebook + "\r\n");
  events.next(std::chrono::steady_clock::now() + std::chrono::seconds(2));
  CHECK(events.header().find("Access-Control-Allow-Origin: " + notebook) != std::string::npos);

  // Not an origin: refused at start, naming the option, before anything is created.
  for (const std::string bad : {"*", "localhost:8888", "http://localhost:8888/lab", "file:///tmp", "http://"}) {
    vgl::test::TempDir other;
    auto wrong = options_for(other);
    wrong.port = 0;
    wrong.cors_origins = {bad};
    try {
      vgl::server::HttpServer s(wrong);
      FAIL("started with --cors-origin " + bad);
    } catch (const std::runtime_error& e) {
      CHECK(std::string(e.what()).find("--cors-origin") != std::string::npos);
    }
    CHECK_FALSE(std::filesystem::exists(wrong.db_path));
  }
}

TEST_CASE("HEAD, Expect: 100-continue, absolute-form targets, event filters and decoded paths",
          "[server][hostile][http]") {
  vgl::test::TempDir dir;
  FakeLab lab;
  vgl::test::InProcessServer server(options_for(dir, &lab));
  const auto port = server.port;
  const auto a = request(port, http::verb::post, "/api/tests", named("blocker").dump()).json().at("id").get<int>();

  for (const auto& target : std::vector<std::string>{"/api/tests", "/api/health", "/api/tests/" + std::to_string(a), "/api/metrics"}) {
    INFO(target);
    const auto head = request(port, http::verb::head, target, "", "");
    CHECK(head.status == 200);
    CHECK(head.body.empty());
  }
  const auto head = vgl::test::raw_exchange(port, "HEAD /api/tests HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n");
  CHECK(head.substr(0, 12) == "HTTP/1.1 200");
  const auto length = head.find("Content-Length: ");
  REQUIRE(length != std::string::npos);
  CHECK(std::stoi(head.substr(length + 16)) > 2);
  CHECK(request(port, http::verb::put, "/api/health", "{}").headers.at("Allow") == "GET, HEAD");

  // Expect: the server says 100 Continue before the client sends the body.
  {
    boost::asio::io_context io;
    boost::asio::ip::tcp::socket socket(io);
    socket.connect({boost::asio::ip::make_address("127.0.0.1"), port});
    timeval tv{2, 0};
    setsockopt(socket.native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    const std::string body = named("quick").dump();
    boost::asio::write(socket, boost::asio::buffer("POST /api/tests HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: "
                                                   "application/json\r\nExpect: 100-continue\r\nContent-Length: " +
                                                   std::to_string(body.size()) + "\r\n\r\n"));
    std::array<char, 256> buf{};
    boost::system::error_code ec;
    const auto t0 = Clock::now();
    const auto n = socket.read_some(boost::asio::buffer(buf), ec);
    CHECK(Clock::now() - t0 < 500ms);
    CHECK(std::string(buf.data(), n).rfind("HTTP/1.1 100 Continue\r\n", 0) == 0);
    boost::asio::write(socket, boost::asio::buffer(body));
    std::string reply;
    while (reply.find("\r\n\r\n") == std::string::npos) {
      const auto m = socket.read_some(boost::asio::buffer(buf), ec);
      if (ec) break;
      reply.append(buf.data(), m);
    }
    CHECK(reply.rfind("HTTP/1.1 201", 0) == 0);
  }

  // Absolute form (RFC 9112 3.2.2).
  CHECK(vgl::test::raw_exchange(port, "GET http://127.0.0.1:" + std::to_string(port) +
                                          "/api/health HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
            .substr(0, 12) == "HTTP/1.1 200");
  // The event filter is a query parameter like any other, percent-decoded.
  for (const auto& target : std::vector<std::string>{"/api/%65vents", "/api/events?test=%3" + std::to_string(a % 10)}) {
    const auto reply = vgl::test::raw_exchange(port, "GET " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n");
    INFO(target << ": " << reply.substr(0, 200));
    CHECK(reply.substr(0, 12) == "HTTP/1.1 200");
    CHECK(reply.find("text/event-stream") != std::string::npos);
  }
  vgl::test::EventReader only_b(port, "/api/events?x=1&test=" + std::to_string(a + 2));
  REQUIRE_FALSE(only_b.next(Clock::now() + 300ms).has_value());
  const auto b = request(port, http::verb::post, "/api/tests", named("blocker").dump()).json().at("id").get<int>();
  REQUIRE(b == a + 2);
  CHECK(request(port, http::verb::delete_, "/api/tests/" + std::to_string(b - 1)).status == 200);  // not b
  CHECK(request(port, http::verb::delete_, "/api/tests/" + std::to_string(b)).status == 200);
  int seen = 0;
  while (auto e = only_b.next(Clock::now() + 500ms)) {
    CHECK(e->data.value("id", 0) == b);
    ++seen;
  }
  CHECK(seen >= 2);  // queued, cancelled
  lab.finish = true;
}

TEST_CASE("a full disk fails the running test with its reason, answers 503, and recovers by itself",
          "[server][hostile][storage]") {
  vgl::test::TempDir dir;
  const std::string mnt = dir.file("small-disk");
  std::filesystem::create_directory(mnt);
  if (mount("tmpfs", mnt.c_str(), "tmpfs", 0, "size=4m") != 0) {
    WARN("SKIPPED the disk-full test: cannot mount a 4 MiB tmpfs at " << mnt << " (" << std::strerror(errno)
                                                                      << "); it needs root (CAP_SYS_ADMIN)");
    return;
  }
  struct Unmount {
    std::string at;
    ~Unmount() { umount2(at.c_str(), MNT_DETACH); }
  } unmount{mnt};

  FakeLab lab;
  vgl::server::ServerOptions o = options_for(dir, &lab);
  o.db_path = mnt + "/vgl.sqlite";
  std::optional<vgl::test::InProcessServer> server(std::in_place, o);
  const auto port = server->port;
  // One test done before the fault: it must come through untouched.
  const auto before = request(port, http::verb::post, "/api/tests", named("quick").dump()).json().at("id").get<int>();
  REQUIRE(has_status(vgl::test::wait_for_test(port, before, [](const auto& v) { return has_status(v, "done"); }, 10s),
                     "done"));
  const auto rows_before = get(port, "/api/tests/" + std::to_string(before) + "/curve").json().at("rows");

  const auto a = request(port, http::verb::post, "/api/tests", named("blocker").dump()).json().at("id").get<int>();
  REQUIRE(has_status(vgl::test::wait_for_test(port, a, [](const auto& v) { return has_status(v, "running"); }, 10s),
                     "running"));
  // Fill the disk.
  const std::string filler = mnt + "/filler";
  {
    std::FILE* f = std::fopen(filler.c_str(), "wb");
    REQUIRE(f);
    std::vector<char> block(64 << 10, 'x');
    while (std::fwrite(block.data(), 1, block.size(), f) == block.size() && std::fflush(f) == 0) {
    }
    std::fclose(f);
  }
  struct statvfs fs {};
  statvfs(mnt.c_str(), &fs);
  INFO("free bytes after filling: " << fs.f_bavail * fs.f_frsize);

  const auto failed = vgl::test::wait_for_test(port, a, [](const auto& v) { return has_status(v, "failed"); }, 15s);
  INFO(failed.dump());
  REQUIRE(has_status(failed, "failed"));
  CHECK(failed.value("error", "").find("full") != std::string::npos);
  // The worker leaves the test just after saving its failure (job_queue.cpp): the count follows
  // within moments (once it was still 1 when read right after the status).
  for (const auto until = std::chrono::steady_clock::now() + 2s;
       metrics_json(port).at("busy_workers") != 0 && std::chrono::steady_clock::now() < until;)
    std::this_thread::sleep_for(5ms);
  CHECK(metrics_json(port).at("busy_workers") == 0);
  CHECK(metrics_json(port).at("store_writable") == false);

  const auto refused = request(port, http::verb::post, "/api/tests", named("quick").dump());
  INFO(refused.body);
  CHECK(refused.status == 503);
  CHECK(refused.headers.count("Retry-After"));
  CHECK(refused.json().value("reason", "") == "storage");
  CHECK(refused.body.find("full") != std::string::npos);
  CHECK(refused.body.find("SQLITE") == std::string::npos);
  CHECK(get(port, "/api/health").json().at("status") == "degraded");
  CHECK(get(port, "/api/tests/" + std::to_string(before)).status == 200);

  // Space comes back: the server notices by itself (no request needed), and the next test runs.
  std::filesystem::remove(filler);
  const auto deadline = Clock::now() + 10s;
  while (Clock::now() < deadline && get(port, "/api/health").json().at("status") != "ok")
    std::this_thread::sleep_for(50ms);
  CHECK(get(port, "/api/health").json().at("status") == "ok");
  const auto next = request(port, http::verb::post, "/api/tests", named("quick").dump());
  REQUIRE(next.status == 201);
  const auto next_id = next.json().at("id").get<int>();
  CHECK(has_status(vgl::test::wait_for_test(port, next_id, [](const auto& v) { return has_status(v, "done"); }, 10s),
                   "done"));
  // Nothing stored before the fault is lost, after a restart too.
  server.reset();
  server.emplace(o);
  const auto kept = get(server->port, "/api/tests/" + std::to_string(before)).json();
  CHECK(has_status(kept, "done"));
  CHECK(get(server->port, "/api/tests/" + std::to_string(before) + "/curve").json().at("rows") == rows_before);
  CHECK(has_status(get(server->port, "/api/tests/" + std::to_string(a)).json(), "failed"));
}

TEST_CASE("logs are JSON lines: one per request, one per test state change; levels filter", "[server][ops]") {
  vgl::test::TempDir dir;
  FakeLab lab;
  std::FILE* sink = std::tmpfile();
  REQUIRE(sink);
  vgl::server::set_log_stream(sink);
  {
    vgl::test::InProcessServer server(options_for(dir, &lab));
    vgl::server::set_log_level(vgl::server::LogLevel::info);
    const auto id = request(server.port, http::verb::post, "/api/tests", named("quick").dump()).json().at("id");
    vgl::test::wait_for_test(server.port, id.get<int>(), [](const auto& v) { return has_status(v, "done"); }, 10s);
    get(server.port, "/api/tests/999999");
    vgl::server::set_log_level(vgl::server::LogLevel::warn);
    get(server.port, "/api/health");  // not logged at warn
  }
  vgl::server::set_log_stream(nullptr);
  vgl::server::set_log_level(vgl::server::LogLevel::info);
  std::rewind(sink);
  std::string text;
  std::array<char, 4096> buf{};
  while (const auto n = std::fread(buf.data(), 1, buf.size(), sink)) text.append(buf.data(), n);
  std::fclose(sink);
  std::vector<nlohmann::json> lines;
  std::size_t pos = 0;
  while (pos < text.size()) {
    const auto eol = text.find('\n', pos);
    const auto line = nlohmann::json::parse(text.substr(pos, eol - pos), nullptr, false);
    INFO(text.substr(pos, eol - pos));
    CHECK(line.is_object());
    if (line.is_object()) lines.push_back(line);
    pos = eol == std::string::npos ? text.size() : eol + 1;
  }
  auto find = [&](auto pred) { return std::find_if(lines.begin(), lines.end(), pred) != lines.end(); };
  INFO("the log:\n" << text);
  CHECK(find([](const auto& l) {
    return l.value("msg", "") == "request" && l.value("method", "") == "POST" && l.value("path", "") == "/api/tests" &&
           l.value("status", 0) == 201 && l.contains("bytes") && l.contains("duration_ms") && l.contains("test_id") &&
           l.contains("ts") && l.value("level", "") == "info";
  }));
  CHECK(find([](const auto& l) { return l.value("msg", "") == "request" && l.value("status", 0) == 404; }));
  CHECK(find([](const auto& l) { return l.value("msg", "") == "test state" && l.value("status", "") == "done"; }));
  CHECK(find([](const auto& l) { return l.value("msg", "") == "test state" && l.value("status", "") == "queued"; }));
  CHECK_FALSE(find([](const auto& l) { return l.value("path", "") == "/api/health"; }));
}

TEST_CASE("metrics: Prometheus text by default, JSON on request; a stop drains answers in progress", "[server][ops]") {
  vgl::test::TempDir dir;
  FakeLab lab;
  auto o = options_for(dir, &lab);
  o.drain_s = 3;
  std::optional<vgl::test::InProcessServer> server(std::in_place, o);
  const auto port = server->port;
  get(port, "/api/health");
  const auto text = get(port, "/api/metrics");
  CHECK(text.status == 200);
  CHECK(text.headers.at("Content-Type").rfind("text/plain; version=0.0.4", 0) == 0);
  for (const char* line : {"# TYPE vgl_queue_length gauge", "# TYPE vgl_http_requests_total counter",
                           "vgl_http_requests_total{code=\"2xx\"} ", "vgl_workers 1", "vgl_store_writable 1",
                           "vgl_tests{status=\"done\"} ", "vgl_http_request_duration_seconds_bucket{le=\"+Inf\"} "})
    CHECK(text.body.find(line) != std::string::npos);
  // Every sample line is "name{labels} value" with a number.
  std::istringstream lines(text.body);
  for (std::string line; std::getline(lines, line);) {
    if (line.empty() || line[0] == '#') continue;
    INFO(line);
    const auto space = line.rfind(' ');
    REQUIRE(space != std::string::npos);
    CHECK_NOTHROW(std::stod(line.substr(space + 1)));
  }
  CHECK(metrics_json(port).at("workers") == 1);

  // Clients keep asking while the server stops: each gets a whole answer or a refused connection.
  std::atomic<bool> go{true};
  std::atomic<int> whole{0}, broken{0};
  std::vector<std::thread> clients;
  for (int c = 0; c < 4; ++c)
    clients.emplace_back([&] {
      while (go.load()) {
        try {
          const auto r = get(port, "/api/tests?limit=5");
          (r.status == 200 || r.status == 503 ? whole : broken)++;
        } catch (const std::exception&) {
          break;  // connection refused or closed before a request: the listener is gone
        }
      }
    });
  std::this_thread::sleep_for(100ms);
  const auto t0 = Clock::now();
  server.reset();  // stop() and join
  const double stop_s = std::chrono::duration<double>(Clock::now() - t0).count();
  go = false;
  for (auto& t : clients) t.join();
  CHECK(whole > 0);
  CHECK(broken == 0);
  CHECK(stop_s < o.drain_s + 2);
}
