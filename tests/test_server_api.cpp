// The lab service's REST API, in-process on a loopback port with a temp database.
#include <catch2/catch.hpp>

#include <atomic>
#include <cstdlib>
#include <random>
#include <set>

#include "support/lab_requests.hpp"
#include "support/server_fixture.hpp"
#include "vgl/lab/output.hpp"
#include "vgl/lab/run.hpp"
#include "vgl/render/render.hpp"

using namespace std::chrono_literals;
using vgl::test::Clock;
using vgl::test::get;
using vgl::test::request;
namespace http = boost::beast::http;

namespace {

vgl::server::ServerOptions options_for(const vgl::test::TempDir& dir) {
  vgl::server::ServerOptions o;
  o.db_path = dir.file("vgl.sqlite");
  o.web_root = std::string(VGL_SOURCE_DIR) + "/web";
  o.presets_dir = std::string(VGL_SOURCE_DIR) + "/presets";
  o.workers = 2;
  return o;
}

std::int64_t submit(std::uint16_t port, const nlohmann::json& body, const std::string& query = "",
                    const std::map<std::string, std::string>& headers = {}) {
  const auto r = request(port, http::verb::post, "/api/tests" + query, body.dump(), "application/json", headers);
  INFO(r.body);
  REQUIRE(r.status == 201);
  return r.json().at("id").get<std::int64_t>();
}

bool has_status(const nlohmann::json& v, const char* s) { return v.is_object() && v.value("status", "") == s; }

struct CollectingSink : vgl::lab::TestSink {
  std::vector<vgl::lab::TriaxialRecord> records;
  void on_record(const vgl::lab::TriaxialRecord& r) override { records.push_back(r); }
  void on_progress(const vgl::lab::Progress&) override {}
  void on_snapshot(const vgl::lab::Snapshot&) override {}
};

}  // namespace

TEST_CASE("round trip with the quick preset: submit, events, done, curve as JSON and CSV", "[server]") {
  vgl::test::TempDir dir;
  vgl::test::InProcessServer server(options_for(dir));
  vgl::test::EventReader events(server.port);
  // The stream is open once its header has arrived; wait for it before submitting.
  REQUIRE_FALSE(events.next(Clock::now() + 300ms).has_value());
  REQUIRE(events.header().find("text/event-stream") != std::string::npos);

  const auto body = vgl::test::quick_request();
  const auto id = submit(server.port, body);

  std::set<std::string> seen;
  bool done = false, saw_progress = false;
  const auto deadline = Clock::now() + 120s;
  while (!done && Clock::now() < deadline) {
    auto e = events.next(deadline);
    if (!e) break;
    if (e->data.value("id", std::int64_t{0}) != id) continue;
    seen.insert(e->data.value("status", ""));
    if (e->name == "progress") {
      saw_progress = true;
      CHECK(e->data.at("progress").get<double>() >= 0.0);
      CHECK(e->data.at("progress").get<double>() <= 1.0);
      CHECK(e->data.contains("phase"));
    }
    done = e->name == "status" && e->data.value("status", "") == "done";
    REQUIRE(e->data.value("status", "") != "failed");
  }
  REQUIRE(done);
  CHECK(seen.count("queued"));
  CHECK(seen.count("running"));
  CHECK(saw_progress);

  const auto view = get(server.port, "/api/tests/" + std::to_string(id)).json();
  CHECK(view.at("status") == "done");
  CHECK(view.at("progress") == 1.0);
  CHECK(view.at("summary").is_object());
  CHECK(view.at("cost").is_object());
  CHECK(view.at("request").is_object());

  // The curve, compared with the engine run directly on the same (resolved) request.
  const auto parsed = vgl::lab::parse_request(body);
  REQUIRE(parsed.ok());
  CollectingSink direct;
  vgl::lab::run_triaxial(parsed.tests.front(), direct, 1);

  const auto curve = get(server.port, "/api/tests/" + std::to_string(id) + "/curve");
  REQUIRE(curve.status == 200);
  const auto json = curve.json();
  REQUIRE(json.at("columns").size() == vgl::lab::kRecordColumns.size());
  for (std::size_t k = 0; k < vgl::lab::kRecordColumns.size(); ++k) {
    const std::string name(vgl::lab::kRecordColumns[k]);
    CHECK(json.at("columns")[k] == name);
    const auto& values = json.at("data").at(name);
    REQUIRE(values.size() == direct.records.size());
    for (std::size_t i = 0; i < values.size(); ++i) {
      const double expected = vgl::lab::column_value(direct.records[i], k);
      if (std::isnan(expected))
        CHECK(values[i].is_null());
      else
        CHECK(values[i].get<double>() == expected);  // bitwise: one engine thread is deterministic
    }
  }

  const auto csv = get(server.port, "/api/tests/" + std::to_string(id) + "/curve?format=csv");
  REQUIRE(csv.status == 200);
  CHECK(csv.headers.at("Content-Type").find("text/csv") == 0);
  std::string expected_csv = vgl::lab::curve_csv_header();
  for (const auto& r : direct.records) expected_csv += vgl::lab::curve_csv_row(r);
  CHECK(csv.body == expected_csv);
  CHECK(csv.body.substr(0, csv.body.find('\n') + 1) == vgl::lab::curve_csv_header());

  // `vgl run` on the same preset, one engine thread: the same curve file, the same VTK files.
  {
    int status = -1;
    const std::string out = dir.file("run");
    const std::string cmd = std::string(VGL_BINARY) + " run " + VGL_SOURCE_DIR + "/presets/quick.json --out " + out +
                            " --threads 1 --quiet > /dev/null 2>&1";
    status = std::system(cmd.c_str());
    REQUIRE(status == 0);
    CHECK(vgl::test::read_text(out + "/curve.csv") == csv.body);
    // The same state gives the same VTK XML, whether `vgl run` or the server wrote it.
    const auto first = get(server.port, "/api/tests/" + std::to_string(id) + "/snapshots/0.vtu");
    REQUIRE(first.status == 200);
    CHECK(vgl::test::read_text(out + "/snapshots/snapshot-0-grains.vtu") == first.body);
    const std::string pvd = vgl::test::read_text(out + "/snapshots.pvd");
    CHECK(pvd.find("file=\"snapshots/snapshot-0-contacts.vtu\"") != std::string::npos);
    // `vgl render` on the folder: a PNG of the asked size.
    const std::string png_file = dir.file("render.png");
    const std::string render_cmd = std::string(VGL_BINARY) + " render " + out + " --snapshot 0 --field layers " +
                                   "--width 240 --height 180 -o " + png_file + " > /dev/null 2>&1";
    REQUIRE(std::system(render_cmd.c_str()) == 0);
    const auto drawn = vgl::render::decode_png(vgl::test::read_text(png_file));
    CHECK(drawn.width == 240);
    CHECK(drawn.height == 180);
    const std::string bad_cmd = std::string(VGL_BINARY) + " render " + out + " --snapshot 99 -o " + png_file +
                                " > /dev/null 2>&1";
    CHECK(std::system(bad_cmd.c_str()) != 0);
  }

  // Snapshots: the list names fields and views, and links PNG and VTK made from the stored state.
  const auto snaps = get(server.port, "/api/tests/" + std::to_string(id) + "/snapshots").json();
  REQUIRE(snaps.at("snapshots").is_array());
  REQUIRE(!snaps.at("snapshots").empty());
  CHECK(snaps.at("fields").size() == vgl::render::fields().size());
  CHECK(snaps.at("fields")[0].at("name") == "pore_pressure");
  CHECK(snaps.at("views").size() == 3);
  for (const auto& s : snaps.at("snapshots")) {
    CHECK(s.at("stage") == "shearing");
    const auto vtk = get(server.port, s.at("url").get<std::string>());
    CHECK(vtk.status == 200);
    CHECK(vtk.body.rfind("# vtk DataFile Version 3.0\n", 0) == 0);
    const auto vtu = get(server.port, s.at("vtk").get<std::string>() + "?part=walls");
    CHECK(vtu.status == 200);
    CHECK(vtu.body.find("Name=\"wall\"") != std::string::npos);
  }
  // A picture of the real test: a PNG of the asked size, the specimen where the camera puts it.
  const std::string png_url = snaps.at("snapshots").back().at("png").get<std::string>() +
                              "?field=displacement&view=section&width=200&height=160";
  const auto png = get(server.port, png_url);
  REQUIRE(png.status == 200);
  CHECK(png.headers.at("Content-Type") == "image/png");
  CHECK(png.headers.at("X-Vgl-Cache") == "miss");
  const auto img = vgl::render::decode_png(png.body);
  CHECK(img.width == 200);
  CHECK(img.height == 160);
  const auto area = vgl::render::specimen_area(200, 160);
  CHECK(!(img.at(area.x + area.width / 2, area.y + area.height / 2) == vgl::render::kBackground));
  CHECK(img.at(0, 0) == vgl::render::kBackground);
  CHECK(img.at(199, 159) == vgl::render::kBackground);
  const auto again = get(server.port, png_url);  // drawn once, then from the cache
  CHECK(again.headers.at("X-Vgl-Cache") == "hit");
  CHECK(again.body == png.body);
  const auto other = get(server.port, snaps.at("snapshots").back().at("png").get<std::string>() +
                                          "?field=force_chains&view=section&width=200&height=160");
  CHECK(other.status == 200);
  CHECK(other.body != png.body);

  // Listing and metrics.
  const auto list = get(server.port, "/api/tests?status=done&limit=10&offset=0").json();
  CHECK(list.at("total") == 1);
  CHECK(list.at("tests")[0].at("id") == id);
  const auto metrics = vgl::test::metrics(server.port);
  CHECK(metrics.at("tests_done") == 1);
  CHECK(metrics.at("queue_length") == 0);
  CHECK(metrics.contains("busy_workers"));
  CHECK(metrics.contains("particle_steps_per_s"));

  // A finished test is deleted by DELETE.
  CHECK(request(server.port, http::verb::delete_, "/api/tests/" + std::to_string(id)).status == 200);
  CHECK(get(server.port, "/api/tests/" + std::to_string(id)).status == 404);
}

TEST_CASE("a list of confining pressures makes a series", "[server]") {
  vgl::test::TempDir dir;
  vgl::test::InProcessServer server(options_for(dir));
  auto body = vgl::test::quick_request();
  body["test"]["confining_pressure_pa"] = {50e3, 100e3, 200e3};
  const auto r = request(server.port, http::verb::post, "/api/tests", body.dump());
  REQUIRE(r.status == 201);
  const auto json = r.json();
  REQUIRE(json.at("ids").size() == 3);
  CHECK(json.at("series_id") == json.at("id"));
  const auto list =
      get(server.port, "/api/tests?series=" + std::to_string(json.at("series_id").get<std::int64_t>())).json();
  CHECK(list.at("total") == 3);
  const auto page = get(server.port, "/api/tests?limit=2&offset=2").json();
  CHECK(page.at("tests").size() == 1);
}

TEST_CASE("malformed and out-of-range requests get a 4xx naming the field; the server stays up", "[server]") {
  vgl::test::TempDir dir;
  auto opts = options_for(dir);
  opts.limits.max_particles = 5000;
  vgl::test::InProcessServer server(opts);
  const auto port = server.port;
  const auto existing = submit(port, vgl::test::quick_request());

  struct Case {
    std::string what;
    http::verb verb;
    std::string target;
    std::string body;
    std::string content_type;
    int status;
    std::string path;  // expected in errors[].path ("" = no field to name)
  };
  const std::string tests = "/api/tests";
  const std::string ex = "/api/tests/" + std::to_string(existing);
  const std::vector<Case> cases = {
      {"truncated JSON", http::verb::post, tests, "{", "application/json", 415, ""},
      {"not JSON at all", http::verb::post, tests, "particles=5", "application/json", 415, ""},
      {"JSON with a trailing comma", http::verb::post, tests, R"({"name":"a",})", "application/json", 415, ""},
      {"text/plain content type", http::verb::post, tests, "{}", "text/plain", 415, ""},
      {"form content type", http::verb::post, tests, "{}", "application/x-www-form-urlencoded", 415, ""},
      {"no content type", http::verb::post, tests, "{}", "", 415, ""},
      {"a JSON array", http::verb::post, tests, "[]", "application/json", 400, ""},
      {"a JSON number", http::verb::post, tests, "42", "application/json", 400, ""},
      {"unknown top-level key", http::verb::post, tests, R"({"colour":"red"})", "application/json", 400, "colour"},
      {"priority in the body", http::verb::post, tests, R"({"priority":5})", "application/json", 400, "priority"},
      {"particles as a string", http::verb::post, tests, R"({"specimen":{"particles":"many"}})", "application/json",
       400, "specimen.particles"},
      {"particles not an integer", http::verb::post, tests, R"({"specimen":{"particles":1.5}})", "application/json",
       400, "specimen.particles"},
      {"porosity above 1", http::verb::post, tests, R"({"specimen":{"porosity":2}})", "application/json", 400,
       "specimen.porosity"},
      {"negative porosity", http::verb::post, tests, R"({"specimen":{"porosity":-0.1}})", "application/json", 400,
       "specimen.porosity"},
      {"unknown specimen key", http::verb::post, tests, R"({"specimen":{"bogus":1}})", "application/json", 400,
       "specimen.bogus"},
      {"specimen not an object", http::verb::post, tests, R"({"specimen":5})", "application/json", 400, "specimen"},
      {"name not a string", http::verb::post, tests, R"({"name":42})", "application/json", 400, "name"},
      {"negative confining pressure", http::verb::post, tests, R"({"test":{"confining_pressure_pa":-5}})",
       "application/json", 400, "test.confining_pressure_pa"},
      {"bad series entry", http::verb::post, tests, R"({"test":{"confining_pressure_pa":[1e5,"x"]}})",
       "application/json", 400, "test.confining_pressure_pa[1]"},
      {"strain out of range", http::verb::post, tests, R"({"test":{"loading":{"max_axial_strain":5}}})",
       "application/json", 400, "test.loading.max_axial_strain"},
      {"priority not a number", http::verb::post, tests + "?priority=abc", "{}", "application/json", 400, "priority"},
      {"priority out of range", http::verb::post, tests + "?priority=99999", "{}", "application/json", 400, "priority"},
      {"too many grains for this server", http::verb::post, tests, R"({"specimen":{"particles":20000}})",
       "application/json", 422, "specimen.particles"},
      {"oversized body", http::verb::post, tests, "[" + std::string(2 << 20, ' ') + "]", "application/json", 413,
       "body"},
      {"id not a number", http::verb::get, tests + "/abc", "", "", 400, "id"},
      {"id zero", http::verb::get, tests + "/0", "", "", 400, "id"},
      {"negative id", http::verb::get, tests + "/-1", "", "", 400, "id"},
      {"id too large", http::verb::get, tests + "/99999999999999999999", "", "", 400, "id"},
      {"id with a suffix", http::verb::get, tests + "/1x", "", "", 400, "id"},
      {"no such test", http::verb::get, tests + "/424242", "", "", 404, "id"},
      {"no such test's curve", http::verb::get, tests + "/424242/curve", "", "", 404, "id"},
      {"bad status filter", http::verb::get, tests + "?status=sleeping", "", "", 400, "status"},
      {"limit zero", http::verb::get, tests + "?limit=0", "", "", 400, "limit"},
      {"limit not a number", http::verb::get, tests + "?limit=ten", "", "", 400, "limit"},
      {"negative offset", http::verb::get, tests + "?offset=-3", "", "", 400, "offset"},
      {"bad series filter", http::verb::get, tests + "?series=x", "", "", 400, "series"},
      {"bad curve format", http::verb::get, ex + "/curve?format=xml", "", "", 400, "format"},
      {"bad snapshot name", http::verb::get, ex + "/snapshots/abc.vtk", "", "", 404, "n"},
      {"missing snapshot", http::verb::get, ex + "/snapshots/77.vtk", "", "", 404, "n"},
      {"missing snapshot picture", http::verb::get, ex + "/snapshots/77.png", "", "", 404, "n"},
      {"unknown picture field", http::verb::get, ex + "/snapshots/0.png?field=colour", "", "", 400, "field"},
      {"unknown picture view", http::verb::get, ex + "/snapshots/0.png?view=side", "", "", 400, "view"},
      {"picture too narrow", http::verb::get, ex + "/snapshots/0.png?width=63", "", "", 400, "width"},
      {"picture too tall", http::verb::get, ex + "/snapshots/0.png?height=2049", "", "", 400, "height"},
      {"picture height not a number", http::verb::get, ex + "/snapshots/0.png?height=big", "", "", 400, "height"},
      {"unknown VTK part", http::verb::get, ex + "/snapshots/0.vtu?part=fluid", "", "", 400, "part"},
      {"PUT on the collection", http::verb::put, tests, "{}", "application/json", 405, ""},
      {"PATCH on a test", http::verb::patch, ex, "{}", "application/json", 405, ""},
      {"DELETE with a bad id", http::verb::delete_, tests + "/abc", "", "", 400, "id"},
      {"DELETE of no test", http::verb::delete_, tests + "/424242", "", "", 404, "id"},
      {"POST on health", http::verb::post, "/api/health", "{}", "application/json", 405, ""},
      {"unknown API path", http::verb::get, "/api/nothing", "", "", 404, ""},
      {"unknown preset", http::verb::get, "/api/presets/no-such-preset", "", "", 404, "name"},
      {"traversal", http::verb::get, "/../../etc/passwd", "", "", 400, "path"},
      {"encoded traversal", http::verb::get, "/%2e%2e/%2e%2e/etc/passwd", "", "", 400, "path"},
      {"encoded slashes", http::verb::get, "/..%2f..%2fetc%2fpasswd", "", "", 400, "path"},
      {"backslash traversal", http::verb::get, "/..%5c..%5cetc%5cpasswd", "", "", 400, "path"},
      {"encoded NUL", http::verb::get, "/index.html%00.txt", "", "", 400, ""},
      {"bad percent escape", http::verb::get, "/%zz", "", "", 400, ""},
      {"relative target", http::verb::get, "index.html", "", "", 400, ""},
      {"missing static file", http::verb::get, "/no-such-file.html", "", "", 404, "path"},
      {"bad events filter", http::verb::get, "/api/events?test=abc", "", "", 400, "test"},
      {"events filter with a suffix", http::verb::get, "/api/events?test=1x", "", "", 400, "test"},
      {"POST on events", http::verb::post, "/api/events", "{}", "application/json", 405, ""},
  };
  REQUIRE(cases.size() >= 30);
  for (const auto& c : cases) {
    INFO(c.what << ": " << http::to_string(c.verb) << " " << c.target.substr(0, 80));
    const auto r = request(port, c.verb, c.target, c.body, c.content_type);
    INFO(r.body.substr(0, 400));
    CHECK(r.status == c.status);
    const auto json = r.json();
    REQUIRE(json.is_object());
    CHECK(json.contains("error"));
    REQUIRE(json.contains("errors"));
    bool named = c.path.empty();
    for (const auto& e : json.at("errors")) {
      CHECK(e.contains("message"));
      named = named || e.value("path", "") == c.path;
    }
    CHECK(named);
  }

  // Malformed HTTP on raw sockets: a 4xx or a closed connection, never a crash.
  const std::vector<std::pair<std::string, std::string>> raw = {
      {"garbage", "HELLO WORLD\r\n\r\n"},
      {"bad version", "GET / HTTP/9.9\r\n\r\n"},
      {"bad header line", "GET /api/health HTTP/1.1\r\nno colon here\r\n\r\n"},
      {"huge header", "GET /api/health HTTP/1.1\r\nX-Big: " + std::string(64 << 10, 'a') + "\r\n\r\n"},
      {"bad content length", "POST /api/tests HTTP/1.1\r\nContent-Length: abc\r\n\r\n"},
      {"short body", "POST /api/tests HTTP/1.1\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{}"},
      {"binary", std::string("\x00\x01\x02\xff\xfe\r\n\r\n", 9)},
  };
  for (const auto& [what, bytes] : raw) {
    INFO(what);
    const auto reply = vgl::test::raw_exchange(port, bytes);
    if (!reply.empty()) CHECK(reply.substr(0, 10) == "HTTP/1.1 4");
  }
  // Random mutations of a valid request: whatever comes back, the server answers the next one.
  std::mt19937 rng(12345);
  const std::string valid =
      "POST /api/tests HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 2\r\n\r\n{}";
  for (int i = 0; i < 40; ++i) {
    std::string bytes = valid;
    for (int k = 0; k < 4; ++k) bytes[rng() % bytes.size()] = static_cast<char>(rng() % 256);
    const auto reply = vgl::test::raw_exchange(port, bytes);
    if (!reply.empty()) CHECK(reply.substr(0, 7) == "HTTP/1.");
  }
  CHECK(vgl::test::raw_exchange(port, "GET /api/health HTTP/1.1\r\nX-Big: " + std::string(64 << 10, 'a') + "\r\n\r\n")
            .substr(0, 12) == "HTTP/1.1 431");

  const auto health = get(port, "/api/health");
  CHECK(health.status == 200);
  CHECK(health.json().at("status") == "ok");
}

TEST_CASE("cancel stops a running test within a second", "[server]") {
  vgl::test::TempDir dir;
  vgl::test::InProcessServer server(options_for(dir));
  const auto id = submit(server.port, vgl::test::slow_request());
  const auto running = vgl::test::wait_for_test(
      server.port, id, [](const auto& v) { return has_status(v, "running"); }, 30s);
  REQUIRE(has_status(running, "running"));
  const auto t0 = Clock::now();
  const auto del = request(server.port, http::verb::delete_, "/api/tests/" + std::to_string(id));
  CHECK(del.status == 202);
  const auto view = vgl::test::wait_for_test(
      server.port, id, [](const auto& v) { return has_status(v, "cancelled"); }, 3s, 5ms);
  const double elapsed = std::chrono::duration<double>(Clock::now() - t0).count();
  CHECK(has_status(view, "cancelled"));
  CHECK(elapsed < 1.0);
  const auto metrics = vgl::test::wait_for_test(
      server.port, id, [&](const auto&) { return vgl::test::metrics(server.port).at("busy_workers") == 0; },
      2s);
  CHECK(vgl::test::metrics(server.port).at("busy_workers") == 0);

  // A queued test is cancelled at once (one worker busy with a slow test, the next waits).
  vgl::test::TempDir dir1;
  auto o = options_for(dir1);
  o.workers = 1;
  vgl::test::InProcessServer one(o);
  const auto a = submit(one.port, vgl::test::slow_request());
  // The worker must hold `a` first (on a loaded machine it may not have claimed it yet).
  REQUIRE(has_status(vgl::test::wait_for_test(
                         one.port, a, [](const auto& v) { return has_status(v, "running"); }, 30s),
                     "running"));
  const auto b = submit(one.port, vgl::test::quick_request());
  const auto r = request(one.port, http::verb::delete_, "/api/tests/" + std::to_string(b));
  CHECK(r.status == 200);
  CHECK(get(one.port, "/api/tests/" + std::to_string(b)).json().at("status") == "cancelled");
  CHECK(request(one.port, http::verb::delete_, "/api/tests/" + std::to_string(a)).status == 202);
}

TEST_CASE("priorities: a higher ?priority= runs first", "[server]") {
  vgl::test::TempDir dir;
  auto o = options_for(dir);
  o.workers = 1;
  vgl::test::InProcessServer server(o);
  const auto blocker = submit(server.port, vgl::test::slow_request(2000, 0.10));
  REQUIRE(has_status(vgl::test::wait_for_test(
                         server.port, blocker, [](const auto& v) { return has_status(v, "running"); }, 30s),
                     "running"));
  const auto low = submit(server.port, vgl::test::quick_request());
  const auto high = submit(server.port, vgl::test::quick_request(), "?priority=5");
  const auto done_high = vgl::test::wait_for_test(
      server.port, high, [](const auto& v) { return has_status(v, "done"); }, 120s, 50ms);
  REQUIRE(has_status(done_high, "done"));
  const auto low_view = get(server.port, "/api/tests/" + std::to_string(low)).json();
  // The low-priority test started no earlier than the high-priority one.
  if (!low_view.at("started_at").is_null())
    CHECK(low_view.at("started_at").get<double>() >= done_high.at("started_at").get<double>());
  CHECK(done_high.at("priority") == 5);
}

TEST_CASE("200 concurrent clients read status while both workers run", "[server][load]") {
  vgl::test::TempDir dir;
  vgl::test::InProcessServer server(options_for(dir));
  const auto a = submit(server.port, vgl::test::slow_request());
  const auto b = submit(server.port, vgl::test::slow_request());
  for (auto id : {a, b})
    REQUIRE(has_status(vgl::test::wait_for_test(
                           server.port, id, [](const auto& v) { return has_status(v, "running"); }, 30s),
                       "running"));
  CHECK(vgl::test::metrics(server.port).at("busy_workers") == 2);

  constexpr int kClients = 200, kRequestsEach = 5;
  std::atomic<int> ok{0}, failed{0};
  std::vector<std::thread> clients;
  for (int c = 0; c < kClients; ++c)
    clients.emplace_back([&, c] {
      for (int i = 0; i < kRequestsEach; ++i) {
        try {
          const auto id = (c + i) % 2 ? a : b;
          const auto r = get(server.port, "/api/tests/" + std::to_string(id));
          const auto json = r.json();
          if (r.status == 200 && json.is_object() && json.at("id") == id)
            ++ok;
          else
            ++failed;
        } catch (const std::exception&) {
          ++failed;
        }
      }
    });
  for (auto& t : clients) t.join();
  CHECK(failed == 0);
  CHECK(ok == kClients * kRequestsEach);
  CHECK(vgl::test::metrics(server.port).at("busy_workers") == 2);
  for (auto id : {a, b}) request(server.port, http::verb::delete_, "/api/tests/" + std::to_string(id));
}

TEST_CASE("with --token-file, mutating needs the bearer token; reads stay open", "[server][security]") {
  vgl::test::TempDir dir;
  { std::ofstream(dir.file("token")) << "s3cret-token\n"; }
  auto o = options_for(dir);
  o.token_file = dir.file("token");
  vgl::test::InProcessServer server(o);
  const auto body = vgl::test::quick_request().dump();
  CHECK(request(server.port, http::verb::post, "/api/tests", body).status == 401);
  CHECK(request(server.port, http::verb::post, "/api/tests", body, "application/json",
                {{"Authorization", "Bearer wrong"}})
            .status == 401);
  CHECK(request(server.port, http::verb::post, "/api/tests", body, "application/json",
                {{"Authorization", "s3cret-token"}})
            .status == 401);
  const auto id = submit(server.port, vgl::test::quick_request(), "", {{"Authorization", "Bearer s3cret-token"}});
  const auto target = "/api/tests/" + std::to_string(id);
  CHECK(get(server.port, target).status == 200);
  CHECK(get(server.port, "/api/tests").status == 200);
  CHECK(get(server.port, "/api/health").status == 200);
  CHECK(request(server.port, http::verb::delete_, target).status == 401);
  const auto del =
      request(server.port, http::verb::delete_, target, "", "", {{"Authorization", "Bearer s3cret-token"}});
  CHECK((del.status == 200 || del.status == 202));
}

TEST_CASE("static files, the OpenAPI document and presets", "[server]") {
  vgl::test::TempDir dir;
  vgl::test::InProcessServer server(options_for(dir));
  const auto index = get(server.port, "/");
  CHECK(index.status == 200);
  CHECK(index.headers.at("Content-Type").find("text/html") == 0);
  CHECK(index.body.find("/api/presets") != std::string::npos);
  CHECK(index.body.find("/api/openapi.yaml") != std::string::npos);
  const auto api = get(server.port, "/api/openapi.yaml");
  CHECK(api.status == 200);
  CHECK(api.body.rfind("openapi: 3", 0) == 0);
  for (const char* path : {"/api/tests", "/api/tests/{id}", "/api/tests/{id}/curve", "/api/tests/{id}/snapshots",
                           "/api/events", "/api/metrics", "/api/presets", "/api/health"})
    CHECK(api.body.find(std::string(path) + ":") != std::string::npos);
  const auto presets = get(server.port, "/api/presets");
  REQUIRE(presets.status == 200);
  const auto list = presets.json();
  CHECK(list.at("presets").size() >= 1);
  for (const auto& p : list.at("presets")) {
    const auto one = get(server.port, p.at("url").get<std::string>());
    CHECK(one.status == 200);
  }
}

TEST_CASE("GET /api/schema is the request's JSON Schema; a dry run validates and estimates, queuing nothing",
          "[server][schema]") {
  vgl::test::TempDir dir;
  vgl::test::InProcessServer server(options_for(dir));
  const auto schema = get(server.port, "/api/schema");
  REQUIRE(schema.status == 200);
  const auto s = schema.json();
  CHECK(s.at("title") == "TestRequest");
  const auto& porosity = s.at("properties").at("specimen").at("properties").at("porosity");
  CHECK(porosity.at("minimum") == 0.2);
  CHECK(porosity.at("maximum") == 0.7);
  CHECK(s.at("properties").at("test").at("properties").at("drainage").at("enum").size() == 3);

  auto body = vgl::test::quick_request();
  body["test"]["confining_pressure_pa"] = {50e3, 100e3};
  const auto dry = request(server.port, http::verb::post, "/api/tests?dry_run=true", body.dump(), "application/json");
  INFO(dry.body);
  REQUIRE(dry.status == 200);
  const auto d = dry.json();
  REQUIRE(d.at("tests").size() == 2);
  CHECK(d.at("series") == true);
  CHECK(d.at("tests")[1].at("request").at("test").at("confining_pressure_pa") == 100e3);
  for (const auto& t : d.at("tests")) CHECK(t.at("estimate").at("seconds").get<double>() > 0);
  CHECK(d.at("estimate").at("seconds").get<double>() ==
        Approx(d["tests"][0]["estimate"]["seconds"].get<double>() + d["tests"][1]["estimate"]["seconds"].get<double>()));
  CHECK(get(server.port, "/api/tests").json().at("total") == 0);
  CHECK(d.at("estimate").at("upper_bound") == false);
  // Each estimate's span brackets it; the series' is its tests', one after the other (without
  // the waits, as its seconds).
  double least = 0, most = 0;
  for (const auto& t : d.at("tests")) {
    const auto& e = t.at("estimate");
    CHECK(e.at("seconds_range")[0].get<double>() < e.at("seconds").get<double>());
    CHECK(e.at("seconds").get<double>() < e.at("seconds_range")[1].get<double>());
    CHECK(e.at("waiting_s_range")[0].get<double>() <= e.at("waiting_s").get<double>());
    CHECK(e.at("waiting_s").get<double>() <= e.at("waiting_s_range")[1].get<double>());
    least += e.at("seconds_range")[0].get<double>() - e.at("waiting_s_range")[0].get<double>();
    most += e.at("seconds_range")[1].get<double>() - e.at("waiting_s_range")[1].get<double>();
  }
  CHECK(d.at("estimate").at("seconds_range")[0].get<double>() == Approx(least));
  CHECK(d.at("estimate").at("seconds_range")[1].get<double>() == Approx(most));

  // A cyclic test stops at liquefaction: its estimate (all the cycles) is the longest it may run.
  auto cyclic = vgl::test::quick_request();
  cyclic["test"]["drainage"] = "constant_volume";
  cyclic["test"]["loading"] = {{"type", "cyclic"}, {"deviator_amplitude_pa", 30e3}, {"cycles", 10}, {"frequency_hz", 5}};
  const auto cy = request(server.port, http::verb::post, "/api/tests?dry_run=true", cyclic.dump(), "application/json");
  INFO(cy.body);
  REQUIRE(cy.status == 200);
  CHECK(cy.json().at("estimate").at("upper_bound") == true);
  CHECK(cy.json().at("tests")[0].at("estimate").at("upper_bound") == true);
  // ... and it may stop in its first cycle: its span starts below the preparation's estimate and all.
  const auto cy_estimate = cy.json().at("estimate");
  CHECK(cy_estimate.at("seconds_range")[0].get<double>() < 0.5 * cy_estimate.at("seconds").get<double>());

  // Once a test has run, the workers' cache holds its specimen: the same request's estimate
  // leaves the preparation out, and says so.
  const auto quick = vgl::test::quick_request();
  const auto dry_quick = [&] {
    const auto r = request(server.port, http::verb::post, "/api/tests?dry_run=true", quick.dump(), "application/json");
    INFO(r.body);
    REQUIRE(r.status == 200);
    return r.json().at("tests")[0].at("estimate");
  };
  const auto before = dry_quick();
  CHECK(before.at("cache_holds") == "nothing");
  const auto ran = submit(server.port, quick);
  REQUIRE(has_status(vgl::test::wait_for_test(
                         server.port, ran, [](const auto& v) { return has_status(v, "done"); }, 120s),
                     "done"));
  const auto after = dry_quick();
  CHECK(after.at("cache_holds") == "specimen");
  CHECK(after.at("seconds").get<double>() < 0.7 * before.at("seconds").get<double>());  // its preparation is most of it
  const auto again = submit(server.port, quick);
  const auto rerun = vgl::test::wait_for_test(
      server.port, again, [](const auto& v) { return has_status(v, "done"); }, 120s);
  REQUIRE(has_status(rerun, "done"));
  INFO(rerun.dump());
  CHECK(rerun.at("summary").at("state").at("reused") == true);
  CHECK(rerun.at("cost").at("estimate").at("cache_holds") == "specimen");

  body["specimen"]["porosity"] = 0.9;
  const auto bad = request(server.port, http::verb::post, "/api/tests?dry_run=true", body.dump(), "application/json");
  CHECK(bad.status == 400);
  CHECK(bad.json().at("errors")[0].at("path") == "specimen.porosity");
  const auto odd = request(server.port, http::verb::post, "/api/tests?dry_run=yes", "{}", "application/json");
  CHECK(odd.status == 400);
  CHECK(get(server.port, "/api/tests").json().at("total") == 2);  // the two runs above, no dry run
}

TEST_CASE("two workers given one specimen together prepare it once: the other restores it", "[server]") {
  vgl::test::TempDir dir;
  vgl::test::InProcessServer server(options_for(dir));  // two workers
  auto body = vgl::test::quick_request();
  body["specimen"]["particles"] = 1500;  // a preparation of about a second: the second worker starts meanwhile
  const auto a = submit(server.port, body);
  body["test"]["loading"]["max_axial_strain"] = 0.03;  // another test of the same specimen
  const auto b = submit(server.port, body);
  const auto done = [](const auto& v) { return has_status(v, "done"); };
  const auto va = vgl::test::wait_for_test(server.port, a, done, 120s);
  const auto vb = vgl::test::wait_for_test(server.port, b, done, 120s);
  REQUIRE(has_status(va, "done"));
  REQUIRE(has_status(vb, "done"));
  const bool ra = va.at("summary").at("state").at("reused"), rb = vb.at("summary").at("state").at("reused");
  CHECK(ra != rb);
  CHECK(va.at("summary").at("state").at("porosity") == vb.at("summary").at("state").at("porosity"));
  CHECK((ra ? va : vb).at("cost").at("phases").at("preparation").at("steps") == 0);
  // The metrics count it: one prepared, one restored.
  const auto m = vgl::test::metrics(server.port);
  INFO(m.dump());
  CHECK(m.at("specimens").at("prepared") == 1);
  CHECK(m.at("specimens").at("restored") == 1);
  const auto text = get(server.port, "/api/metrics").body;
  CHECK(text.find("vgl_specimens_total{how=\"prepared\"} 1\n") != std::string::npos);
  CHECK(text.find("vgl_specimens_total{how=\"restored\"} 1\n") != std::string::npos);
}

TEST_CASE("a test whose specimen is cached is still refused on its whole estimate (the specimen may be evicted)",
          "[server]") {
  vgl::test::TempDir dir;
  const auto quick = vgl::test::quick_request();
  double fresh = 0, cached = 0;
  {
    vgl::test::InProcessServer server(options_for(dir));
    const auto dry = [&] {
      const auto r = request(server.port, http::verb::post, "/api/tests?dry_run=true", quick.dump(), "application/json");
      REQUIRE(r.status == 200);
      return r.json().at("tests")[0].at("estimate").at("seconds").get<double>();
    };
    fresh = dry();
    const auto id = submit(server.port, quick);
    REQUIRE(has_status(vgl::test::wait_for_test(
                           server.port, id, [](const auto& v) { return has_status(v, "done"); }, 120s),
                       "done"));
    cached = dry();
  }
  REQUIRE(cached < 0.7 * fresh);
  auto o = options_for(dir);  // the same database and specimen folder, a limit between the two
  o.limits.max_estimated_s = 0.5 * (fresh + cached);
  vgl::test::InProcessServer limited(o);
  const auto r = request(limited.port, http::verb::post, "/api/tests?dry_run=true", quick.dump(), "application/json");
  INFO(r.body);
  CHECK(r.status == 422);
  CHECK(r.json().at("estimate").at("seconds").get<double>() > o.limits.max_estimated_s);
}

TEST_CASE("curves ?since=ROW send only the newer rows; /api/events replays after Last-Event-ID", "[server][events]") {
  vgl::test::TempDir dir;
  vgl::test::InProcessServer server(options_for(dir));
  const auto id = submit(server.port, vgl::test::quick_request());
  const auto done = vgl::test::wait_for_test(
      server.port, id, [](const nlohmann::json& v) { return v.value("status", "") == "done"; }, 120s);
  REQUIRE(done.value("status", "") == "done");

  const std::string curve = "/api/tests/" + std::to_string(id) + "/curve";
  const auto all = get(server.port, curve).json();
  const auto rows = all.at("rows").get<std::int64_t>();
  REQUIRE(rows > 5);
  CHECK(all.at("next") == rows);
  const auto tail = get(server.port, curve + "?since=" + std::to_string(rows - 3)).json();
  CHECK(tail.at("rows") == 3);
  CHECK(tail.at("since") == rows - 3);
  CHECK(tail.at("next") == rows);
  CHECK(tail.at("data").at("axial_strain")[0] == all.at("data").at("axial_strain")[rows - 3]);
  CHECK(get(server.port, curve + "?since=" + std::to_string(rows)).json().at("rows") == 0);
  CHECK(get(server.port, curve + "?since=-1").status == 400);
  CHECK(get(server.port, curve + "?since=x&format=csv").status == 400);

  // From the start: every stored status event of the test, in order, each with its id.
  std::vector<std::pair<std::string, std::string>> seen;  // (status, SSE id)
  {
    vgl::test::EventReader replay(server.port, "/api/events", "Last-Event-ID: 0\r\n");
    const auto deadline = Clock::now() + 5s;
    while (seen.empty() || seen.back().first != "done") {
      auto e = replay.next(deadline);
      REQUIRE(e.has_value());
      if (e->name == "status" && e->data.value("id", std::int64_t{0}) == id)
        seen.emplace_back(e->data.value("status", ""), e->id);
    }
  }
  REQUIRE(seen.size() == 3);
  CHECK(seen[0].first == "queued");
  CHECK(seen[1].first == "running");
  CHECK(std::stoll(seen[0].second) < std::stoll(seen[1].second));
  CHECK(std::stoll(seen[1].second) < std::stoll(seen[2].second));
  // After the "running" event: only "done" comes back.
  vgl::test::EventReader resumed(server.port, "/api/events?test=" + std::to_string(id),
                                 "Last-Event-ID: " + seen[1].second + "\r\n");
  const auto e = resumed.next(Clock::now() + 5s);
  REQUIRE(e.has_value());
  CHECK(e->name == "status");
  CHECK(e->data.value("status", "") == "done");
  CHECK(e->id == seen[2].second);
  CHECK_FALSE(resumed.next(Clock::now() + 300ms).has_value());
}
