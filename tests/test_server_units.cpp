// Pieces of the lab service without a socket: output module, store, router, estimate, SSE frames.
#include <algorithm>
#include <catch2/catch.hpp>

#include <sqlite3.h>

#include <cmath>

#include "support/server_fixture.hpp"
#include "vgl/lab/output.hpp"
#include "vgl/server/estimate.hpp"
#include "vgl/server/log.hpp"
#include "vgl/server/router.hpp"
#include "vgl/server/sse.hpp"
#include "vgl/server/store.hpp"

namespace http = boost::beast::http;

TEST_CASE("curve CSV: the header is kRecordColumns, rows in %.10g", "[output]") {
  const auto header = vgl::lab::curve_csv_header();
  CHECK(header.rfind("time_s,axial_strain,", 0) == 0);
  CHECK(std::count(header.begin(), header.end(), ',') == static_cast<long>(vgl::lab::kRecordColumns.size() - 1));
  CHECK(header.back() == '\n');
  vgl::lab::TriaxialRecord r;
  r.time_s = 1.0 / 3.0;
  r.q_pa = 12345.678901234;
  const auto row = vgl::lab::curve_csv_row(r);
  CHECK(row.rfind("0.3333333333,0,", 0) == 0);
  CHECK(row.find(",12345.6789,") != std::string::npos);
  CHECK(std::count(row.begin(), row.end(), ',') == static_cast<long>(vgl::lab::kRecordColumns.size() - 1));
}

TEST_CASE("VTK: legacy ASCII POLYDATA with radius, speed and pore pressure", "[output]") {
  vgl::lab::Snapshot s;
  s.index = 2;
  s.axial_strain = 0.05;
  s.shape = "cylinder";
  s.x = {0, 1};
  s.y = {0, 0};
  s.z = {0, 0.5};
  s.radius = {0.001, 0.002};
  s.vx = {0.1, 0.2};
  s.vy = {0, 0};
  s.vz = {0, 0};
  auto vtk = vgl::lab::to_vtk(s);
  CHECK(vtk.rfind("# vtk DataFile Version 3.0\n", 0) == 0);
  CHECK(vtk.find("\nASCII\nDATASET POLYDATA\nPOINTS 2 double\n0 0 0\n1 0 0.5\n") != std::string::npos);
  CHECK(vtk.find("VERTICES 2 4\n1 0\n1 1\n") != std::string::npos);
  CHECK(vtk.find("POINT_DATA 2\nSCALARS radius double 1\nLOOKUP_TABLE default\n0.001\n0.002\n") != std::string::npos);
  CHECK(vtk.find("SCALARS speed double 1") != std::string::npos);
  CHECK(vtk.find("pore_pressure") == std::string::npos);
  s.pore_pressure_pa = {10, 20};
  vtk = vgl::lab::to_vtk(s);
  CHECK(vtk.find("SCALARS pore_pressure double 1\nLOOKUP_TABLE default\n10\n20\n") != std::string::npos);
}

TEST_CASE("store: schema version, WAL, records exact, recovery re-queues running tests", "[store]") {
  vgl::test::TempDir dir;
  const auto path = dir.file("s.sqlite");
  std::int64_t a = 0, b = 0;
  {
    vgl::server::Store store(path);
    const auto ids = store.insert_tests({{"a", {{"name", "a"}}, 0, 1, 10}, {"b", {{"name", "b"}}, 2, 1, 10}}, true);
    REQUIRE(ids.size() == 2);
    a = ids[0];
    b = ids[1];
    CHECK(store.test(b)->series_id == a);
    store.mark_running(a);
    vgl::lab::TriaxialRecord r;
    r.time_s = 0.1;
    r.q_pa = 1.0 / 7.0;
    store.append_records(a, 0, {r, r});
    CHECK(store.records(a).size() == 2);
    CHECK(store.records(a)[1].q_pa == 1.0 / 7.0);
  }
  {
    sqlite3* db = nullptr;
    REQUIRE(sqlite3_open(path.c_str(), &db) == SQLITE_OK);
    sqlite3_stmt* st = nullptr;
    sqlite3_prepare_v2(db, "PRAGMA user_version", -1, &st, nullptr);
    REQUIRE(sqlite3_step(st) == SQLITE_ROW);
    CHECK(sqlite3_column_int(st, 0) == vgl::server::Store::schema_version());
    sqlite3_finalize(st);
    sqlite3_prepare_v2(db, "PRAGMA journal_mode", -1, &st, nullptr);
    REQUIRE(sqlite3_step(st) == SQLITE_ROW);
    CHECK(std::string(reinterpret_cast<const char*>(sqlite3_column_text(st, 0))) == "wal");
    sqlite3_finalize(st);
    sqlite3_close(db);
  }
  vgl::server::Store store(path);
  const auto queue = store.recover_queue();
  REQUIRE(queue.size() == 2);
  CHECK(queue[0].id == a);
  CHECK(queue[1].priority == 2);
  CHECK(store.status(a) == vgl::server::TestStatus::queued);
  CHECK(store.records(a).empty());  // the partial run is discarded; it runs again from the start
}

TEST_CASE("router: params, 405 with Allow, 401 without token, percent-decoding", "[router]") {
  vgl::server::Router router;
  router.add(http::verb::get, "/api/x/{id}", [](const vgl::server::Request& req, const vgl::server::RouteMatch& m) {
    return vgl::server::json_response(req, http::status::ok,
                                      {{"id", m.params.at("id")}, {"q", m.query.count("q") ? m.query.at("q") : ""}});
  });
  router.add(
      http::verb::post, "/api/x/{id}",
      [](const vgl::server::Request& req, const vgl::server::RouteMatch&) {
        return vgl::server::json_response(req, http::status::ok, nlohmann::json::object());
      },
      true);
  router.set_token("t");
  vgl::server::Request req{http::verb::get, "/api/x/a%20b?q=1+2", 11};
  req.set(http::field::host, "127.0.0.1:8080");
  auto res = router.handle(req);
  CHECK(res.result_int() == 200);
  CHECK(nlohmann::json::parse(res.body()) == nlohmann::json({{"id", "a b"}, {"q", "1 2"}}));
  req.method(http::verb::delete_);
  res = router.handle(req);
  CHECK(res.result_int() == 405);
  CHECK(res[http::field::allow] == "GET, HEAD, POST");
  req.method(http::verb::post);
  CHECK(router.handle(req).result_int() == 401);
  req.set(http::field::authorization, "Bearer t");
  CHECK(router.handle(req).result_int() == 200);
  CHECK(vgl::server::percent_decode("%41%2e") == std::optional<std::string>("A."));
  CHECK_FALSE(vgl::server::percent_decode("%4").has_value());
  CHECK_FALSE(vgl::server::percent_decode("%00").has_value());
}

TEST_CASE("router: a 500 names no internals; HEAD; absolute-form and decoded targets", "[router]") {
  vgl::server::Router router;
  router.add(http::verb::get, "/api/boom", [](const vgl::server::Request&, const vgl::server::RouteMatch&) -> vgl::server::Response {
    throw std::runtime_error("store: step: disk I/O error in /secret/path.sqlite");
  });
  router.add(http::verb::get, "/api/x", [](const vgl::server::Request& req, const vgl::server::RouteMatch& m) {
    return vgl::server::json_response(req, http::status::ok, {{"path", m.path}, {"test", m.query.count("test") ? m.query.at("test") : ""}});
  });
  vgl::server::set_log_level(vgl::server::LogLevel::off);
  vgl::server::Request req{http::verb::get, "/api/boom", 11};
  req.set(http::field::host, "localhost");
  auto res = router.handle(req);
  CHECK(res.result_int() == 500);
  CHECK(res.body().find("secret") == std::string::npos);
  CHECK(res.body().find("I/O") == std::string::npos);
  CHECK(res.body().find("reference") != std::string::npos);
  vgl::server::set_log_level(vgl::server::LogLevel::info);

  req.method(http::verb::head);
  req.target("http://127.0.0.1:8080/api/%78?a=1&test=%35");
  res = router.handle(req);
  CHECK(res.result_int() == 200);
  CHECK(res.body().empty());
  CHECK(res[http::field::content_length] != "0");
  const auto target = vgl::server::parse_target("HTTP://h/api/%78?a=1&test=%35");
  REQUIRE(target);
  CHECK(target->match.path == "/api/x");
  CHECK(target->match.query.at("test") == "5");
  CHECK_FALSE(vgl::server::parse_target("*").has_value());
  CHECK_FALSE(vgl::server::parse_target("/a?x=%zz").has_value());
}

TEST_CASE("router: CORS for --cors-origin only; the preflight needs no token but a Host; origins normalised",
          "[router][security]") {
  using vgl::server::normalised_origin;
  CHECK(normalised_origin("HTTP://LocalHost:8888/") == std::optional<std::string>("http://localhost:8888"));
  CHECK(normalised_origin("http://localhost:80") == std::optional<std::string>("http://localhost"));
  CHECK(normalised_origin("https://lab.example:443") == std::optional<std::string>("https://lab.example"));
  CHECK(normalised_origin("http://[::1]:8888") == std::optional<std::string>("http://[::1]:8888"));
  for (const char* bad : {"*", "null", "localhost:8888", "http://", "http://host:", "http://host:0", "http://host:99999",
                          "http://[::1", "http://a/b", "http://u@host", "ftp://host", "http://*.example"})
    CHECK_FALSE(normalised_origin(bad).has_value());

  vgl::server::Router router;
  router.add(
      http::verb::post, "/api/x",
      [](const vgl::server::Request& req, const vgl::server::RouteMatch&) {
        return vgl::server::json_response(req, http::status::created, nlohmann::json::object());
      },
      true);
  router.set_token("t");
  vgl::server::HostPolicy hosts;
  hosts.cors_origins = {"http://localhost:8888"};
  router.set_host_policy(hosts);
  vgl::server::Request pre{http::verb::options, "/api/x", 11};
  pre.set(http::field::host, "127.0.0.1:8080");
  pre.set(http::field::origin, "http://LOCALHOST:8888");  // an Origin's host is case-blind
  pre.set("Access-Control-Request-Method", "POST");
  pre.set("Access-Control-Request-Headers", "authorization, content-type");
  auto res = router.handle(pre);
  CHECK(res.result_int() == 204);  // without the token: a browser sends none with a preflight
  CHECK(res.body().empty());
  CHECK(res.keep_alive());
  CHECK(res[http::field::access_control_allow_origin] == "http://LOCALHOST:8888");
  CHECK(res[http::field::vary] == "Origin");
  pre.set(http::field::host, "evil.example");  // DNS rebinding: the preflight is screened too
  CHECK(router.handle(pre).result_int() == 403);
  pre.set(http::field::host, "127.0.0.1:8080");
  pre.set(http::field::origin, "http://localhost:8889");
  res = router.handle(pre);
  CHECK(res.result_int() == 403);
  CHECK(res[http::field::access_control_allow_origin].empty());
  CHECK(res[http::field::vary] == "Origin");  // a cache must not hand this to the allowed page

  // The request itself: the token still applies; the answer names the origin.
  vgl::server::Request post{http::verb::post, "/api/x", 11};
  post.set(http::field::host, "127.0.0.1:8080");
  post.set(http::field::origin, "http://localhost:8888");
  res = router.handle(post);
  CHECK(res.result_int() == 401);
  CHECK(res[http::field::access_control_allow_origin] == "http://localhost:8888");  // the page may read why
  post.set(http::field::authorization, "Bearer t");
  CHECK(router.handle(post).result_int() == 201);
  post.set(http::field::origin, "http://localhost:8889");
  CHECK(router.handle(post).result_int() == 403);

  // Without --cors-origin nothing changes: no CORS header, no Vary, a preflight refused.
  vgl::server::Router plain;
  pre.set(http::field::origin, "http://localhost:8888");
  res = plain.handle(pre);
  CHECK(res.result_int() == 403);
  CHECK(res[http::field::vary].empty());
}

TEST_CASE("estimate: particles x steps; refusals name the reason", "[estimate]") {
  vgl::lab::TestRequest r;
  const auto e = vgl::server::estimate_run(r);
  CHECK(e.particles == r.specimen.particles);
  CHECK(e.steps > 0);
  CHECK(e.particle_steps == Approx(static_cast<double>(e.particles) * static_cast<double>(e.steps)));
  vgl::server::RunLimits limits;
  limits.max_particles = 100;
  CHECK(vgl::server::refusal(e, limits)->find("specimen.particles") != std::string::npos);
  limits.max_particles = 1 << 30;
  limits.max_estimated_s = e.seconds / 2;
  CHECK(vgl::server::refusal(e, limits)->find("estimated run time") != std::string::npos);
  limits.max_estimated_s = e.seconds * 2;
  CHECK_FALSE(vgl::server::refusal(e, limits).has_value());
  r.test.loading.axial_strain_rate_per_s /= 10;  // ten times longer shearing
  CHECK(vgl::server::estimate_run(r).steps > e.steps);
}

// The estimate's structure (lab/estimate.hpp), never its seconds: bench/whole_test measures those.
TEST_CASE("estimate: per phase, monotone in grains, strain and rate; two threads no slower", "[estimate]") {
  using vgl::lab::estimate_run;
  // The tables as they are (no probe): the structure must not move with the machine's minute.
  const auto tables = [](const vgl::lab::TestRequest& q, int threads) { return estimate_run(q, threads, false); };
  vgl::lab::TestRequest r;
  r.specimen.particles = 10000;
  const auto base = tables(r, 1);
  CHECK(base.threads == 1);
  CHECK(base.seconds == Approx(base.preparation.seconds + base.b_check.seconds + base.shearing.seconds));
  CHECK(static_cast<double>(base.steps) ==
        Approx(base.preparation.steps + base.b_check.steps + base.shearing.steps).margin(1));
  CHECK(base.b_check.seconds == 0);  // no fluid, no fluid setup
  // Shearing steps are the shearing time over the time step.
  CHECK(base.shearing.steps * base.time_step_s ==
        Approx(r.test.loading.max_axial_strain / r.test.loading.axial_strain_rate_per_s));

  for (const int n : {1000, 2000, 5000, 20000, 50000, 100000}) {
    auto bigger = r;
    bigger.specimen.particles = n;
    const bool more = n > r.specimen.particles;
    CHECK((tables(bigger, 1).seconds > base.seconds) == more);
    CHECK((tables(bigger, 2).seconds > tables(r, 2).seconds) == more);
  }
  auto longer = r;
  longer.test.loading.max_axial_strain *= 2;
  CHECK(tables(longer, 1).shearing.steps == Approx(2 * base.shearing.steps));
  CHECK(tables(longer, 1).preparation.seconds == Approx(base.preparation.seconds));
  auto slower = r;
  slower.test.loading.axial_strain_rate_per_s /= 4;
  CHECK(tables(slower, 1).seconds > tables(longer, 1).seconds);
  // Eight times the grains in the same cylinder: the lab halves the radii, so the step halves.
  auto finer = r;
  finer.specimen.particles *= 8;
  CHECK(tables(finer, 1).time_step_s == Approx(base.time_step_s / 2));

  for (const int n : {1000, 10000, 100000}) {
    auto t = r;
    t.specimen.particles = n;
    CHECK(tables(t, 2).seconds <= tables(t, 1).seconds);
    if (n >= 4000) CHECK(tables(t, 4).seconds < tables(t, 2).seconds);  // below: one thread runs
    CHECK(tables(t, 2).shearing.steps == tables(t, 1).shearing.steps);
  }

  // The coupled fluid: its setup (the probes the lab runs, below) and a dearer shearing step.
  auto coupled = r;
  coupled.fluid = vgl::lab::FluidSpec{};
  coupled.test.drainage = vgl::lab::Drainage::undrained;
  coupled.test.b_check = vgl::lab::BCheckSpec{};
  const auto wet = tables(coupled, 1);
  CHECK(wet.b_check.seconds > 0);
  CHECK(wet.shearing.seconds > base.shearing.seconds);
  // At a clay's permeability the held-force limit brings a fluid step every DEM step (the lab's
  // coupling interval, lab/src/run.cpp), where a sand's takes the quality's ten: each DEM step
  // then pays a whole fluid step, about one dry particle-step more per grain.
  auto clay = coupled;
  clay.fluid->permeability_m2 = 1e-15;
  auto sand = coupled;
  sand.fluid->permeability_m2 = 1e-10;
  const auto per_step = [&](const vgl::lab::TestRequest& q) {
    const auto e = tables(q, 1);
    return e.shearing.seconds / e.shearing.steps;
  };
  INFO("per shearing step: clay " << per_step(clay) << " s, sand " << per_step(sand) << " s, dry "
                                  << base.shearing.seconds / base.shearing.steps << " s");
  CHECK(per_step(clay) > 1.5 * per_step(sand));
  CHECK(per_step(sand) < 1.5 * base.shearing.seconds / base.shearing.steps);
  // Preparation: a fixed friction makes one specimen, a search several, a relative density more.
  auto fixed = r;
  fixed.specimen.preparation_friction = 0.1;
  auto dense = r;
  dense.specimen.state = vgl::lab::StateMeasure::relative_density;
  CHECK(tables(fixed, 1).specimens_made == 1);
  CHECK(base.specimens_made >= 1);
  CHECK(tables(dense, 1).specimens_made > base.specimens_made);
  CHECK(tables(dense, 1).preparation.seconds > base.preparation.seconds);
  // What sets the preparation's steps is p' over the contact modulus (bench/estimate_holdout.py:
  // stiffer grains at the same stress consolidate for longer): the stress and the modulus
  // doubled together leave them, the modulus alone raised adds steps, to a search and a range.
  for (const auto& q : {r, dense}) {
    auto both = q, stiffer = q;
    both.test.confining_pressure_pa *= 2;
    both.material.contact_modulus_pa *= 2;
    stiffer.material.contact_modulus_pa *= 4;
    CHECK(tables(both, 1).preparation.steps == Approx(tables(q, 1).preparation.steps));
    CHECK(tables(stiffer, 1).preparation.steps > 1.2 * tables(q, 1).preparation.steps);
  }
  // The fluid's setup is what lab/src/run.cpp runs before shearing: a B check with its K_skel
  // probe; without one, K_skel only where K_f may be reduced to a multiple of it; M where the
  // specimen drains. Sealed, with neither, nothing (a 5,000-grain run: 0 steps; K_skel alone 702,
  // with the B check 1,504, M alone 1,002).
  auto sealed = coupled, reduced = coupled, draining = coupled;
  sealed.test.b_check.reset();
  reduced.test.b_check.reset();
  reduced.fluid->max_bulk_modulus_ratio = 50;
  draining.test.b_check.reset();
  draining.test.drainage = vgl::lab::Drainage::drained;
  CHECK(tables(sealed, 1).b_check.steps == 0);
  CHECK(tables(reduced, 1).b_check.steps > 0);
  CHECK(wet.b_check.steps > 1.5 * tables(reduced, 1).b_check.steps);
  CHECK(tables(draining, 1).b_check.steps > 0);

  // The speed probe: a positive time per particle-step, the same twice within the machine's
  // noise, its factor (held in [0.25, 4]) on every estimate of this process.
  const double p1 = vgl::lab::probe_seconds_per_particle_step(), p2 = vgl::lab::probe_seconds_per_particle_step();
  CHECK(p1 > 0);
  CHECK(p2 / p1 == Approx(1).margin(0.5));
  CHECK(vgl::lab::probe_seconds_per_particle_step(2) > 0);
  const auto probed = estimate_run(r, 1);
  CHECK(probed.machine_factor == vgl::lab::machine_speed_factor());
  CHECK(probed.machine_factor >= 0.25);
  CHECK(probed.machine_factor <= 4);
  CHECK(probed.seconds == Approx(probed.machine_factor * base.seconds));
  CHECK(base.machine_factor == 1);
  // Two threads carry the two-thread probe's factor where the engine runs two (from
  // parallel_min_grains, 4,000 grains); below it, one thread's steps and factor.
  CHECK(estimate_run(r, 2).machine_factor == vgl::lab::machine_speed_factor(2));
  CHECK(vgl::lab::machine_speed_factor(2) >= 0.25);
  CHECK(vgl::lab::machine_speed_factor(2) <= 4);
  auto few = r;
  few.specimen.particles = 2000;
  CHECK(estimate_run(few, 2).machine_factor == vgl::lab::machine_speed_factor(1));
  CHECK(tables(few, 2).seconds == Approx(tables(few, 1).seconds));
  CHECK(tables(few, 4).seconds == Approx(tables(few, 1).seconds));

  // A cyclic test stops at liquefaction, which no request foretells: its estimate (all the
  // cycles) is an upper bound, and the work a finished one did is the share it ran.
  CHECK_FALSE(base.upper_bound);
  auto cyclic = r;
  cyclic.test.loading.type = vgl::lab::LoadingType::cyclic;
  cyclic.test.loading.deviator_amplitude_pa = 40e3;
  const auto cy = tables(cyclic, 1);
  CHECK(cy.upper_bound);
  CHECK(vgl::lab::seconds_for_work_done(cy, 1) == Approx(cy.seconds));
  CHECK(vgl::lab::seconds_for_work_done(cy, 0.25) ==
        Approx(cy.preparation.seconds + cy.b_check.seconds + 0.25 * cy.shearing.seconds));
  CHECK(vgl::lab::to_json(cy, 0.25).at("seconds_for_work_done").get<double>() ==
        Approx(vgl::lab::seconds_for_work_done(cy, 0.25)));

  const auto j = vgl::lab::to_json(wet);
  CHECK(j.at("phases").at("b_check").at("seconds").get<double>() == Approx(wet.b_check.seconds));
  CHECK(j.at("seconds").get<double>() == Approx(wet.seconds));
}

TEST_CASE("estimate calibration: the median of measured over estimated, from finished tests", "[estimate]") {
  using vgl::server::calibration_from;
  CHECK(calibration_from({}).factor == 1.0);
  CHECK(calibration_from({2.0, 2.0}).factor == 1.0);  // too few to trust
  CHECK(calibration_from({3.0, 0.5, 2.0}).factor == 2.0);
  CHECK(calibration_from({4.0, 1.0, 2.0, 3.0}).factor == 2.5);
  const auto c = calibration_from({0.0, -1.0, std::nan(""), 1.5, 1.5, 1.5});  // unusable ratios are dropped
  CHECK(c.samples == 3);
  CHECK(c.factor == 1.5);
  CHECK(calibration_from({1e6, 1e6, 1e6}).factor == 20.0);  // clamped

  // The store's ratios: wall time from the cost of done tests over their estimate.
  vgl::test::TempDir dir;
  vgl::server::Store store(dir.file("c.sqlite"));
  const auto ids = store.insert_tests({{"a", {{"name", "a"}}, 0, 10.0, 10}, {"b", {{"name", "b"}}, 0, 4.0, 10}}, false);
  vgl::lab::TestResult done;
  done.cost = {{"wall_s", 30.0}};
  store.mark_running(ids[0]);
  store.mark_done(ids[0], done);
  const auto ratios = store.recent_estimate_ratios();
  REQUIRE(ratios.size() == 1);  // b is not done
  CHECK(ratios[0] == Approx(3.0));

  // A run's own estimate, where its cost holds one, not the queued (calibrated) figure: else a
  // machine twice as slow as the model reads 2, then 1 once calibrated, then 2 again. A cyclic
  // test stopped at liquefaction is compared with the estimate of the cycles it ran.
  const auto more = store.insert_tests({{"c", {{"name", "c"}}, 0, 40.0, 10}, {"d", {{"name", "d"}}, 0, 40.0, 10}}, false);
  vgl::lab::TestResult calibrated, cyclic;
  calibrated.cost = {{"wall_s", 40.0}, {"estimate", {{"seconds", 20.0}}}};
  cyclic.cost = {{"wall_s", 6.0}, {"estimate", {{"seconds", 10.0}, {"seconds_for_work_done", 3.0}}}};
  store.mark_running(more[0]);
  store.mark_done(more[0], calibrated);
  store.mark_running(more[1]);
  store.mark_done(more[1], cyclic);
  auto own = store.recent_estimate_ratios();
  REQUIRE(own.size() == 3);
  std::sort(own.begin(), own.end());
  CHECK(own[0] == Approx(2.0));  // 6 s for the 3 s of cycles run (not 6 / 10)
  CHECK(own[1] == Approx(2.0));  // 40 s over its own 20 s (not over the queued 40)
  CHECK(own[2] == Approx(3.0));
}

TEST_CASE("SSE frames are single-line JSON events", "[sse]") {
  const auto f = vgl::server::sse_frame(7, "status", {{"id", 3}, {"status", "done"}, {"note", "a\nb"}});
  CHECK(f == "id: 7\nevent: status\ndata: {\"id\":3,\"note\":\"a\\nb\",\"status\":\"done\"}\n\n");
  // Progress is not stored, so its frames carry no id: a client's Last-Event-ID stays the last
  // stored event's.
  CHECK(vgl::server::sse_frame(0, "progress", {{"id", 3}}) == "event: progress\ndata: {\"id\":3}\n\n");
}

TEST_CASE("the store's events: row ids in order, replayed after a row, per test", "[sse][store]") {
  vgl::test::TempDir dir;
  vgl::server::Store store(dir.file("vgl.sqlite"));
  const auto ids = store.insert_tests({{"a", {{"name", "a"}}, 0, 1, 10}, {"b", {{"name", "b"}}, 0, 1, 10}}, false);
  const auto e1 = store.add_event(ids[0], "status", {{"id", ids[0]}, {"status", "queued"}});
  const auto e2 = store.add_event(ids[1], "status", {{"id", ids[1]}, {"status", "queued"}});
  const auto e3 = store.add_event(ids[0], "status", {{"id", ids[0]}, {"status", "running"}});
  CHECK(e1 < e2);
  CHECK(e2 < e3);
  const auto after = store.events_after(e1, std::nullopt);
  REQUIRE(after.size() == 2);
  CHECK(after[0].row == e2);
  CHECK(after[1].data.at("status") == "running");
  const auto mine = store.events_after(0, ids[0]);
  REQUIRE(mine.size() == 2);
  CHECK(mine[1].row == e3);
  store.mark_running(ids[0]);
  const auto running = store.running_progress();
  REQUIRE(running.size() == 1);
  CHECK(running[0].at("id") == ids[0]);
}
