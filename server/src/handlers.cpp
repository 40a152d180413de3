#include "vgl/server/handlers.hpp"

#include <algorithm>
#include <charconv>
#include <filesystem>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>

#include "vgl/lab/json_text.hpp"
#include "vgl/lab/output.hpp"
#include "vgl/lab/presets.hpp"
#include "vgl/lab/request.hpp"
#include "vgl/lab/snapshot.hpp"
#include "vgl/lab/sweep.hpp"
#include "vgl/render/render.hpp"
#include "vgl/version.hpp"

namespace vgl::server {

namespace {

namespace fs = std::filesystem;
using http::status;

// Strict decimal integer: digits only (an optional leading '-' where negatives are allowed).
template <typename Int>
std::optional<Int> parse_integer(std::string_view text, bool allow_negative = false) {
  if (text.empty() || text.size() > 19) return std::nullopt;
  if (text.front() == '-' && !allow_negative) return std::nullopt;
  Int value{};
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc() || end != text.data() + text.size()) return std::nullopt;
  return value;
}

std::optional<std::int64_t> parse_id(const RouteMatch& m) {
  const auto id = parse_integer<std::int64_t>(m.params.at("id"));
  if (!id || *id < 1) return std::nullopt;
  return id;
}

Response bad_id(const Request& req, const RouteMatch& m) {
  return error_response(req, status::bad_request, "test id must be a positive integer, got '" + m.params.at("id") + "'",
                        "id");
}

Response no_test(const Request& req, std::int64_t id) {
  return error_response(req, status::not_found, "no test with id " + std::to_string(id), "id");
}

nlohmann::json optional_time(double t) { return t > 0 ? nlohmann::json(t) : nlohmann::json(nullptr); }

nlohmann::json test_view(const TestRow& t, bool full) {
  const std::string base = "/api/tests/" + std::to_string(t.id);
  nlohmann::json v = {{"id", t.id},
                      {"name", t.name},
                      {"status", name_of(t.status)},
                      {"priority", t.priority},
                      {"series_id", t.series_id ? nlohmann::json(*t.series_id) : nlohmann::json(nullptr)},
                      {"progress", t.progress},
                      {"phase", t.phase},
                      {"eta_s", t.eta_s},
                      {"estimate", {{"seconds", t.estimated_s}, {"particle_steps", t.particle_steps}}},
                      {"created_at", optional_time(t.created_at)},
                      {"started_at", optional_time(t.started_at)},
                      {"finished_at", optional_time(t.finished_at)},
                      {"links", {{"self", base}, {"curve", base + "/curve"}, {"snapshots", base + "/snapshots"}}}};
  if (t.status == TestStatus::failed) v["error"] = t.error;
  if (full) {
    v["request"] = t.request;
    v["summary"] = t.summary;
    v["cost"] = t.cost;
    v["notes"] = t.notes;
  }
  return v;
}

bool is_json_content_type(std::string_view ct) {
  const auto semi = ct.find(';');
  std::string media(ct.substr(0, semi));
  while (!media.empty() && (media.back() == ' ' || media.back() == '\t')) media.pop_back();
  for (auto& c : media) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return media == "application/json";
}

// ---- tests ---------------------------------------------------------------------------

// An estimate's span (lab::RunEstimate's seconds_least and seconds_most, calibrated as its seconds).
struct SecondsRange {
  double least = 0, most = 0;
};

// POST /api/tests?dry_run=true: what would be queued, with the estimates; nothing is stored.
// `upper_bound[k]`: test k's estimate is the longest it may run (a cyclic test, which stops at
// liquefaction); `machine_factor[k]`: the speed probe of the threads its steps run on;
// `waits[k]`: the part of its estimate spent waiting for another test's preparation;
// `ranges[k]`: its span without that wait, `wait_ranges[k]` the wait's.
Response dry_run_answer(const Request& req, const lab::ParsedRequest& parsed, const std::vector<NewTest>& tests,
                        const std::vector<bool>& upper_bound, const std::vector<double>& machine_factor,
                        const std::vector<lab::PreparationKnown>& known, const std::vector<double>& waits,
                        const std::vector<SecondsRange>& ranges, const std::vector<SecondsRange>& wait_ranges,
                        const EstimateCalibration& calibration) {
  auto list = nlohmann::json::array();
  double total_s = 0;
  SecondsRange total_range;
  for (std::size_t k = 0; k < tests.size(); ++k) {
    const auto& t = tests[k];
    list.push_back({{"name", t.name},
                    {"request", t.request},
                    {"estimate",
                     {{"seconds", t.estimated_s},
                      {"seconds_range", {ranges[k].least + wait_ranges[k].least, ranges[k].most + wait_ranges[k].most}},
                      {"waiting_s", waits[k]},
                      {"waiting_s_range", {wait_ranges[k].least, wait_ranges[k].most}},
                      {"particle_steps", t.particle_steps},
                      {"upper_bound", upper_bound[k]},
                      {"machine_factor", machine_factor[k]},
                      {"cache_holds", lab::name_of(known[k])}}}});
    total_s += t.estimated_s - waits[k];  // one after the other: nobody waits
    total_range.least += ranges[k].least;
    total_range.most += ranges[k].most;
  }
  const bool any_upper = std::find(upper_bound.begin(), upper_bound.end(), true) != upper_bound.end();
  return json_response(req, status::ok,
                       {{"dry_run", true},
                        {"series", parsed.is_series},
                        {"tests", list},
                        {"notes", lab::to_json(parsed.notes)},
                        {"estimate",
                         {{"seconds", total_s},
                          {"seconds_range", {total_range.least, total_range.most}},
                          {"upper_bound", any_upper},
                          {"machine_factor", machine_factor.empty() ? lab::machine_speed_factor() : machine_factor.front()},
                          {"calibration", calibration.factor},
                          {"calibration_samples", calibration.samples}}}});
}

// The body as JSON, its depth and numbers checked before anything walks it; a refusal otherwise.
std::optional<Response> read_json_body(const Request& req, nlohmann::json& body) {
  auto text = lab::parse_json_text(req.body());
  if (text.ok()) {
    body = std::move(text.value);
    return std::nullopt;
  }
  if (text.fault == lab::JsonText::Fault::syntax)
    return json_response(req, status::unsupported_media_type,
                         {{"error", "the body must be JSON"},
                          {"reason", "parse"},
                          {"errors", {{{"path", text.path}, {"message", "the body is not valid JSON: " + text.message}}}}});
  const std::string reason = text.fault == lab::JsonText::Fault::depth ? "depth" : "number";
  return json_response(req, status::bad_request,
                       {{"error", text.message + (text.path.empty() ? "" : " (at " + text.path + ")")},
                        {"reason", reason},
                        {"errors", {{{"path", text.path}, {"message", text.message}}}}});
}

// A series is refused by its length before it is expanded (each member is a whole request).
std::optional<Response> check_series_size(const Request& req, const nlohmann::json& body, const RunLimits& limits) {
  if (!body.is_object() || !body.contains("test") || !body["test"].is_object()) return std::nullopt;
  const auto& test = body["test"];
  if (!test.contains("confining_pressure_pa") || !test["confining_pressure_pa"].is_array()) return std::nullopt;
  const auto n = test["confining_pressure_pa"].size();
  if (n <= limits.max_series_tests) return std::nullopt;
  return error_response(req, status::payload_too_large,
                        "a series of " + std::to_string(n) + " tests exceeds this server's limit of " +
                            std::to_string(limits.max_series_tests) + " tests per request (--max-series)",
                        "test.confining_pressure_pa");
}

// The run-time limit holds for the whole request as well as for each of its tests.
// total: the tests' estimates one after the other (no test waits for another's preparation).
std::optional<Response> check_request_total(const Request& req, double total, std::size_t tests,
                                            const RunLimits& limits, bool series) {
  if (total <= limits.max_request_estimated_s) return std::nullopt;
  const std::string message = "the estimated run time of the request's " + std::to_string(tests) +
                              " tests together, " + std::to_string(static_cast<long long>(total)) +
                              " s, exceeds this server's limit of " +
                              std::to_string(static_cast<long long>(limits.max_request_estimated_s)) +
                              " s per request (--max-request-seconds)";
  auto res = error_response(req, status::unprocessable_entity, message, series ? "test.confining_pressure_pa" : "");
  return res;
}

Response unavailable(const Request& req, const std::string& message, const std::string& reason, int retry_after_s) {
  auto res = json_response(req, status::service_unavailable,
                           {{"error", message}, {"reason", reason}, {"errors", {{{"path", ""}, {"message", message}}}}});
  res.set(http::field::retry_after, std::to_string(retry_after_s));
  return res;
}

// New tests need a store that can write and room in the queue.
std::optional<Response> check_capacity(ApiContext& ctx, const Request& req, std::size_t adding) {
  if (!ctx.store.probe())
    return unavailable(req, "the lab cannot store new tests now: " + ctx.store.fault(), "storage", 10);
  const auto queued = ctx.queue.stats().queued;
  if (queued + adding > ctx.limits.max_queued)
    return unavailable(req,
                       "the queue holds " + std::to_string(queued) + " tests and takes at most " +
                           std::to_string(ctx.limits.max_queued) + " (--max-queued); try again later",
                       "queue_full", 60);
  return std::nullopt;
}

// Newly stored tests: their "queued" event stored and published, then handed to the executor.
void announce_queued(ApiContext& ctx, const std::vector<std::int64_t>& ids, int priority) {
  for (auto id : ids) {
    const nlohmann::json event = {{"id", id}, {"status", "queued"}, {"progress", 0.0}, {"phase", ""}};
    const auto event_id = ctx.store.add_event(id, "status", event);
    ctx.hub.publish("status", event, event_id);
    ctx.queue.enqueue(id, priority);
  }
}

// The estimate a test is refused on: with its whole preparation, since a specimen the cache
// holds now may be gone (evicted) when the test runs.
lab::RunEstimate limit_estimate(const lab::TestRequest& t, const lab::RunEstimate& estimate,
                                lab::PreparationKnown known, const ApiContext& ctx,
                                const EstimateCalibration& calibration) {
  if (known == lab::PreparationKnown::nothing) return estimate;
  lab::RunEstimate full = estimate_run(t, ctx.engine_threads);
  full.seconds *= calibration.factor;
  return full;
}

// Tests of one submission run side by side, as many as the workers (every one on a cluster). A
// test that finds what an earlier one of the submission prepares (its specimen, its grain set's
// range) and starts beside it waits for that preparation (lab::SpecimenCache::Claim): its
// queued estimate counts the wait; the submission's total, one test after the other, does not.
class SideBySide {
 public:
  explicit SideBySide(ApiContext& ctx) : threads_(ctx.engine_threads) {
    const int workers = ctx.queue.stats().workers;
    at_once_ = workers > 0 ? static_cast<std::size_t>(workers) : std::numeric_limits<std::size_t>::max();
  }

  // The seconds a test waits for another's preparation, and their span (that preparation's).
  struct Wait {
    double seconds = 0;
    SecondsRange range;
  };

  // The next test of the submission, its (calibrated) estimate and what the plan said of it.
  Wait add(const lab::TestRequest& t, const lab::RunEstimate& estimate, const lab::PreparationPlan& plan,
           double factor) {
    const std::size_t k = specimen_s_.size();
    // What a later test waiting on this one waits for: its whole preparation (for its
    // specimen), or the range's ends that it makes (for another state of its grains).
    specimen_s_.push_back(estimate.preparation.seconds * factor);
    const bool makes_range = lab::needs_range(t.specimen) && estimate.known == lab::PreparationKnown::nothing;
    range_s_.push_back(makes_range ? (estimate.preparation.seconds -
                                      lab::estimate_run(t, threads_, true, lab::PreparationKnown::range).preparation.seconds) *
                                         factor
                                   : 0.0);
    spread_.push_back(lab::preparation_span(estimate));
    const auto from = plan.provider();
    if (!from || k - *from >= at_once_) return {};  // it starts once that one is done
    const double s = estimate.known == lab::PreparationKnown::specimen ? specimen_s_[*from] : range_s_[*from];
    return {s, {s * spread_[*from].least, s * spread_[*from].most}};
  }

 private:
  int threads_;
  std::size_t at_once_;
  std::vector<double> specimen_s_, range_s_;
  std::vector<lab::PreparationSpan> spread_;  // each test's preparation
};

Response post_tests(ApiContext& ctx, const Request& req, const RouteMatch& m) {
  const auto ct = req[http::field::content_type];
  if (!is_json_content_type(std::string_view(ct.data(), ct.size()))) {
    auto res = json_response(
        req, status::unsupported_media_type,
        {{"error", "the body must be JSON"},
         {"reason", "content_type"},
         {"errors",
          {{{"path", ""}, {"message", "Content-Type must be application/json, got '" + std::string(ct) + "'"}}}}});
    res.set("Accept-Post", "application/json");
    return res;
  }
  nlohmann::json body;
  if (auto refused = read_json_body(req, body)) return std::move(*refused);
  int priority = 0;
  if (auto it = m.query.find("priority"); it != m.query.end()) {
    const auto p = parse_integer<int>(it->second, true);
    if (!p || *p < -1000 || *p > 1000)
      return error_response(req, status::bad_request, "priority must be an integer in [-1000, 1000]", "priority");
    priority = *p;
  }
  if (auto refused = check_series_size(req, body, ctx.limits)) return std::move(*refused);
  const auto parsed = lab::parse_request(body);
  if (!parsed.ok()) {
    auto errors = lab::to_json(parsed.errors);
    return json_response(
        req, status::bad_request,
        {{"error", "the request has " + std::to_string(parsed.errors.size()) + " error(s)"}, {"errors", errors}});
  }
  bool dry_run = false;
  if (auto it = m.query.find("dry_run"); it != m.query.end()) {
    if (it->second != "true" && it->second != "false")
      return error_response(req, status::bad_request, "dry_run must be true or false", "dry_run");
    dry_run = it->second == "true";
  }
  std::vector<NewTest> tests;
  std::vector<bool> upper_bound;
  std::vector<double> machine_factor;
  std::vector<lab::PreparationKnown> known;
  std::vector<double> waits;
  std::vector<SecondsRange> ranges, wait_ranges;  // each test's span without its wait, and its wait's
  const EstimateCalibration calibration = calibration_from(ctx.store.recent_estimate_ratios());
  lab::PreparationPlan plan(ctx.specimens);
  SideBySide side_by_side(ctx);
  for (const auto& t : parsed.tests) {
    known.push_back(plan.next(t));
    auto estimate = estimate_run(t, ctx.engine_threads, true, known.back());
    const auto wait = side_by_side.add(t, estimate, plan, calibration.factor);
    waits.push_back(wait.seconds);
    wait_ranges.push_back(wait.range);
    estimate.seconds *= calibration.factor;
    ranges.push_back({estimate.seconds_least * calibration.factor, estimate.seconds_most * calibration.factor});
    upper_bound.push_back(estimate.upper_bound);
    machine_factor.push_back(estimate.machine_factor);
    const auto full = limit_estimate(t, estimate, known.back(), ctx, calibration);
    if (auto reason = refusal(full, ctx.limits))
      return json_response(req, status::unprocessable_entity,
                           {{"error", *reason},
                            {"errors",
                             {{{"path", full.particles > ctx.limits.max_particles ? "specimen.particles" : ""},
                               {"message", *reason}}}},
                            {"estimate",
                             {{"seconds", full.seconds},
                              {"particle_steps", full.particle_steps},
                              {"steps", full.steps},
                              {"calibration", calibration.factor},
                              {"calibration_samples", calibration.samples}}}});
    tests.push_back(
        {t.name, lab::to_json(t), priority, estimate.seconds, static_cast<std::int64_t>(estimate.particle_steps)});
  }
  double total_estimate_s = 0;  // all tests of a series, one after the other on one worker
  for (const auto& t : tests) total_estimate_s += t.estimated_s;
  if (auto refused = check_request_total(req, total_estimate_s, tests.size(), ctx.limits, parsed.is_series))
    return std::move(*refused);
  for (std::size_t k = 0; k < tests.size(); ++k) tests[k].estimated_s += waits[k];  // each as it will run
  if (dry_run)
    return dry_run_answer(req, parsed, tests, upper_bound, machine_factor, known, waits, ranges, wait_ranges, calibration);
  if (auto refused = check_capacity(ctx, req, tests.size())) return std::move(*refused);
  const auto ids = ctx.store.insert_tests(tests, parsed.is_series);
  announce_queued(ctx, ids, priority);
  auto res = json_response(req, status::created,
                           {{"id", ids.front()},
                            {"ids", ids},
                            {"series_id", parsed.is_series ? nlohmann::json(ids.front()) : nlohmann::json(nullptr)},
                            {"estimate",
                             {{"seconds", total_estimate_s},
                              {"calibration", calibration.factor},
                              {"calibration_samples", calibration.samples}}}});
  res.set(http::field::location, "/api/tests/" + std::to_string(ids.front()));
  return res;
}

// ---- sweeps --------------------------------------------------------------------------

// POST /api/sweeps {"request": R, "vary": [{"path", "values" | "range"}]}: the product of the
// values over R, queued as one group (its tests share series_id = the sweep's id).
Response post_sweeps(ApiContext& ctx, const Request& req, const RouteMatch&) {
  const auto ct = req[http::field::content_type];
  if (!is_json_content_type(std::string_view(ct.data(), ct.size())))
    return error_response(req, status::unsupported_media_type, "the body must be JSON (Content-Type application/json)",
                          "");
  nlohmann::json body;
  if (auto refused = read_json_body(req, body)) return std::move(*refused);
  if (!body.is_object())
    return error_response(req, status::bad_request, "the body must be a JSON object {\"request\", \"vary\"}", "");
  if (!body.contains("request") || !body["request"].is_object())
    return error_response(req, status::bad_request, "request must be a test request object", "request");
  if (!body.contains("vary") || !body["vary"].is_array())
    return error_response(req, status::bad_request, "vary must be a list of {path, values} or {path, range}", "vary");
  std::vector<lab::SweepAxis> axes;
  std::vector<lab::SweepTest> sweep;
  try {
    for (const auto& v : body["vary"]) axes.push_back(lab::sweep_axis_from_json(v));
    sweep = lab::expand_sweep(body["request"], axes);
  } catch (const lab::SweepError& e) {
    return error_response(req, status::bad_request, e.what(), "vary");
  }
  if (sweep.size() > ctx.limits.max_series_tests)
    return error_response(req, status::payload_too_large,
                          "the sweep has " + std::to_string(sweep.size()) + " tests; this server takes at most " +
                              std::to_string(ctx.limits.max_series_tests) + " in one request",
                          "vary");
  std::vector<NewTest> tests;
  nlohmann::json labels = nlohmann::json::array(), errors = nlohmann::json::array();
  lab::PreparationPlan plan(ctx.specimens);  // a sweep over the loading prepares its specimen once
  SideBySide side_by_side(ctx);
  const EstimateCalibration calibration = calibration_from(ctx.store.recent_estimate_ratios());
  double total_estimate_s = 0;
  for (std::size_t k = 0; k < sweep.size(); ++k) {
    const auto parsed = lab::parse_request(sweep[k].request);
    for (const auto& e : parsed.errors)
      errors.push_back({{"path", "request." + e.path}, {"message", "test " + std::to_string(k) + " (" + sweep[k].label +
                                                                       "): " + e.message}});
    if (!parsed.ok()) continue;
    if (parsed.tests.size() != 1) {
      errors.push_back({{"path", "request.test.confining_pressure_pa"},
                        {"message", "a sweep's tests are single tests: vary test.confining_pressure_pa instead of "
                                    "giving a list"}});
      continue;
    }
    const auto known = plan.next(parsed.tests.front());
    auto estimate = estimate_run(parsed.tests.front(), ctx.engine_threads, true, known);
    const double wait_s = side_by_side.add(parsed.tests.front(), estimate, plan, calibration.factor).seconds;
    estimate.seconds *= calibration.factor;
    if (auto reason = refusal(limit_estimate(parsed.tests.front(), estimate, known, ctx, calibration), ctx.limits))
      return error_response(req, status::unprocessable_entity, "test " + std::to_string(k) + ": " + *reason, "");
    total_estimate_s += estimate.seconds;
    tests.push_back({parsed.tests.front().name, lab::to_json(parsed.tests.front()), 0, estimate.seconds + wait_s,
                     static_cast<std::int64_t>(estimate.particle_steps)});
    labels.push_back({{"label", sweep[k].label}, {"values", sweep[k].values}});
  }
  if (!errors.empty())
    return json_response(req, status::bad_request,
                         {{"error", "the sweep has " + std::to_string(errors.size()) + " error(s)"}, {"errors", errors}});
  if (auto refused = check_request_total(req, total_estimate_s, tests.size(), ctx.limits, false))
    return std::move(*refused);
  if (auto refused = check_capacity(ctx, req, tests.size())) return std::move(*refused);
  const auto ids = ctx.store.insert_tests(tests, true);
  nlohmann::json axes_json = nlohmann::json::array();
  for (const auto& a : axes) axes_json.push_back(lab::to_json(a));
  ctx.store.insert_sweep(ids.front(), axes_json, labels);
  announce_queued(ctx, ids, 0);
  auto res = json_response(req, status::created,
                           {{"id", ids.front()},
                            {"ids", ids},
                            {"estimate", {{"seconds", total_estimate_s}, {"calibration", calibration.factor}}},
                            {"links", {{"self", "/api/sweeps/" + std::to_string(ids.front())}}}});
  res.set(http::field::location, "/api/sweeps/" + std::to_string(ids.front()));
  return res;
}

// GET /api/sweeps/{id}: the sweep's axes, its tests, and a table: one row per test with the
// varied values, the status and every number of its summary.
Response get_sweep(ApiContext& ctx, const Request& req, const RouteMatch& m) {
  const auto id = parse_id(m);
  if (!id) return bad_id(req, m);
  const auto sweep = ctx.store.sweep(*id);
  if (!sweep) return error_response(req, status::not_found, "no sweep with id " + std::to_string(*id), "id");
  TestFilter filter;
  filter.series_id = *id;
  filter.limit = static_cast<int>(lab::kMaxSweepTests);
  std::int64_t total = 0;
  const auto rows = ctx.store.list_tests(filter, total);
  std::vector<std::string> columns = {"id"};
  for (const auto& a : sweep->axes) columns.push_back(a.at("path").get<std::string>());
  columns.push_back("status");
  std::set<std::string> numbers;
  std::vector<TestRow> full;
  for (const auto& r : rows)
    if (auto t = ctx.store.test(r.id)) full.push_back(std::move(*t));
  for (const auto& t : full)
    if (t.summary.is_object())
      for (const auto& [key, value] : t.summary.items())
        if (value.is_number()) numbers.insert(key);
  columns.insert(columns.end(), numbers.begin(), numbers.end());
  nlohmann::json tests = nlohmann::json::array(), table_rows = nlohmann::json::array();
  for (std::size_t k = 0; k < full.size(); ++k) {
    const auto& t = full[k];
    const nlohmann::json label = k < sweep->labels.size() ? sweep->labels[k] : nlohmann::json::object();
    auto view = test_view(t, false);
    view["label"] = label.value("label", "");
    view["values"] = label.value("values", nlohmann::json::object());
    tests.push_back(view);
    nlohmann::json row = nlohmann::json::array({t.id});
    for (const auto& a : sweep->axes) row.push_back(view["values"].value(a.at("path").get<std::string>(), nlohmann::json()));
    row.push_back(name_of(t.status));
    for (const auto& key : numbers)
      row.push_back(t.summary.is_object() && t.summary.contains(key) ? t.summary[key] : nlohmann::json());
    table_rows.push_back(row);
  }
  return json_response(req, status::ok,
                       {{"id", *id},
                        {"axes", sweep->axes},
                        {"created_at", sweep->created_at},
                        {"tests", tests},
                        {"table", {{"columns", columns}, {"rows", table_rows}}}});
}

Response list_tests(ApiContext& ctx, const Request& req, const RouteMatch& m) {
  TestFilter f;
  if (auto it = m.query.find("status"); it != m.query.end()) {
    f.status = parse_status(it->second);
    if (!f.status)
      return error_response(req, status::bad_request, "status must be one of queued, running, done, failed, cancelled",
                            "status");
  }
  if (auto it = m.query.find("series"); it != m.query.end()) {
    const auto s = parse_integer<std::int64_t>(it->second);
    if (!s || *s < 1) return error_response(req, status::bad_request, "series must be a positive integer", "series");
    f.series_id = s;
  }
  if (auto it = m.query.find("limit"); it != m.query.end()) {
    const auto l = parse_integer<int>(it->second);
    if (!l || *l < 1 || *l > 1000)
      return error_response(req, status::bad_request, "limit must be in [1, 1000]", "limit");
    f.limit = *l;
  }
  if (auto it = m.query.find("offset"); it != m.query.end()) {
    const auto o = parse_integer<int>(it->second);
    if (!o) return error_response(req, status::bad_request, "offset must be a non-negative integer", "offset");
    f.offset = *o;
  }
  std::int64_t total = 0;
  const auto rows = ctx.store.list_tests(f, total);
  auto list = nlohmann::json::array();
  for (const auto& r : rows) list.push_back(test_view(r, false));
  return json_response(req, status::ok, {{"tests", list}, {"total", total}, {"limit", f.limit}, {"offset", f.offset}});
}

Response get_test(ApiContext& ctx, const Request& req, const RouteMatch& m) {
  const auto id = parse_id(m);
  if (!id) return bad_id(req, m);
  const auto row = ctx.store.test(*id);
  if (!row) return no_test(req, *id);
  return json_response(req, status::ok, test_view(*row, true));
}

Response delete_test(ApiContext& ctx, const Request& req, const RouteMatch& m) {
  const auto id = parse_id(m);
  if (!id) return bad_id(req, m);
  const auto st = ctx.store.status(*id);
  if (!st) return no_test(req, *id);
  if (is_finished(*st)) {
    ctx.store.delete_test(*id);
    return json_response(req, status::ok, {{"id", *id}, {"deleted", true}});
  }
  switch (ctx.queue.cancel(*id)) {
    case CancelOutcome::removed_from_queue:
      return json_response(req, status::ok, {{"id", *id}, {"status", "cancelled"}});
    case CancelOutcome::stopping_running:
      return json_response(req, status::accepted, {{"id", *id}, {"status", "cancelling"}});
    case CancelOutcome::not_active:
      break;
  }
  // Neither queued nor running in this server, yet not finished in the store: a worker has
  // just finished it (its final state is written), or its state was left behind (a store
  // fault). Either way no worker will touch it again; what the store says now is the answer.
  const auto now = ctx.store.status(*id);
  if (!now) return no_test(req, *id);
  if (is_finished(*now)) return json_response(req, status::ok, {{"id", *id}, {"status", name_of(*now)}});
  ctx.store.mark_cancelled(*id);
  const nlohmann::json event = {{"id", *id}, {"status", "cancelled"}, {"reason", "no worker held it"}};
  ctx.store.add_event(*id, "status", event);
  ctx.hub.publish("status", event);
  return json_response(req, status::ok, {{"id", *id}, {"status", "cancelled"}});
}

Response get_curve(ApiContext& ctx, const Request& req, const RouteMatch& m) {
  const auto id = parse_id(m);
  if (!id) return bad_id(req, m);
  std::string format = "json";
  if (auto it = m.query.find("format"); it != m.query.end()) format = it->second;
  if (format != "json" && format != "csv")
    return error_response(req, status::bad_request, "format must be json or csv", "format");
  std::int64_t since = 0;
  if (auto it = m.query.find("since"); it != m.query.end()) {
    const auto s = parse_integer<std::int64_t>(it->second);
    if (!s) return error_response(req, status::bad_request, "since must be a non-negative row number", "since");
    since = *s;
  }
  if (!ctx.store.status(*id)) return no_test(req, *id);
  const auto records = ctx.store.records(*id, since);
  if (format == "csv") {
    std::string csv = lab::curve_csv_header();
    for (const auto& r : records) csv += lab::curve_csv_row(r);
    auto res = text_response(req, status::ok, std::move(csv), "text/csv; charset=utf-8");
    res.set(http::field::content_disposition, "attachment; filename=\"test-" + std::to_string(*id) + "-curve.csv\"");
    return res;
  }
  nlohmann::json columns = nlohmann::json::array(), data = nlohmann::json::object();
  for (std::size_t k = 0; k < lab::kRecordColumns.size(); ++k) {
    const std::string name(lab::kRecordColumns[k]);
    columns.push_back(name);
    auto values = nlohmann::json::array();
    for (const auto& r : records) values.push_back(lab::column_value(r, k));
    data[name] = std::move(values);
  }
  return json_response(req, status::ok,
                       {{"id", *id},
                        {"columns", columns},
                        {"data", data},
                        {"rows", records.size()},
                        {"since", since},
                        {"next", since + static_cast<std::int64_t>(records.size())}});
}

nlohmann::json snapshot_fields_and_views() {
  auto fields = nlohmann::json::array(), views = nlohmann::json::array();
  for (const auto& f : render::fields()) fields.push_back({{"name", f.name}, {"label", f.label}, {"units", f.units}});
  for (const auto& v : render::views()) views.push_back({{"name", v.name}, {"label", v.label}});
  return {{"fields", fields}, {"views", views}};
}

Response list_snapshots(ApiContext& ctx, const Request& req, const RouteMatch& m) {
  const auto id = parse_id(m);
  if (!id) return bad_id(req, m);
  if (!ctx.store.status(*id)) return no_test(req, *id);
  auto list = nlohmann::json::array();
  const std::string base = "/api/tests/" + std::to_string(*id) + "/snapshots/";
  for (const auto& s : ctx.store.snapshots(*id)) {
    const std::string n = std::to_string(s.index);
    nlohmann::json e = {{"index", s.index},
                        {"axial_strain", s.axial_strain},
                        {"stage", s.stage},
                        {"fields", s.fields},
                        {"url", base + n + ".vtk"}};
    // Stores older than schema 3 hold VTK text only: no picture, no VTK XML.
    e["png"] = s.has_state ? nlohmann::json(base + n + ".png") : nlohmann::json(nullptr);
    e["vtk"] = s.has_state ? nlohmann::json(base + n + ".vtu") : nlohmann::json(nullptr);
    list.push_back(std::move(e));
  }
  nlohmann::json body = snapshot_fields_and_views();
  body["id"] = *id;
  body["snapshots"] = std::move(list);
  return json_response(req, status::ok, body);
}

Response no_snapshot(const Request& req, std::int64_t id, int index) {
  return error_response(req, status::not_found,
                        "test " + std::to_string(id) + " has no snapshot " + std::to_string(index), "n");
}

// GET {n}.png?field=F&view=V&width=W&height=H: drawn from the stored state once, then cached.
Response get_snapshot_png(ApiContext& ctx, const Request& req, const RouteMatch& m, std::int64_t id, int index) {
  render::RenderOptions o;
  o.field = render::Field::displacement;
  o.width = 800;
  o.height = 600;
  if (auto it = m.query.find("field"); it != m.query.end()) {
    const auto f = render::field_named(it->second);
    if (!f) {
      std::string names;
      for (const auto& fi : render::fields()) names += (names.empty() ? "" : ", ") + std::string(fi.name);
      return error_response(req, status::bad_request, "field must be one of " + names + ", got '" + it->second + "'",
                            "field");
    }
    o.field = *f;
  }
  if (auto it = m.query.find("view"); it != m.query.end()) {
    const auto v = render::view_named(it->second);
    if (!v) {
      std::string names;
      for (const auto& vi : render::views()) names += (names.empty() ? "" : ", ") + std::string(vi.name);
      return error_response(req, status::bad_request, "view must be one of " + names + ", got '" + it->second + "'",
                            "view");
    }
    o.view = *v;
  }
  for (auto [name, target] : {std::pair<const char*, int*>{"width", &o.width}, {"height", &o.height}}) {
    const auto it = m.query.find(name);
    if (it == m.query.end()) continue;
    const auto v = parse_integer<int>(it->second);
    if (!v || *v < render::kMinSize || *v > render::kMaxSize)
      return error_response(req, status::bad_request,
                            std::string(name) + " must be an integer from " + std::to_string(render::kMinSize) +
                                " to " + std::to_string(render::kMaxSize) + ", got '" + it->second + "'",
                            name);
    *target = *v;
  }
  const std::string key = "field=" + std::string(render::info(o.field).name) +
                          "&view=" + std::string(render::info(o.view).name) + "&width=" + std::to_string(o.width) +
                          "&height=" + std::to_string(o.height);
  auto png = ctx.store.snapshot_image(id, index, key);
  const bool cached = png.has_value();
  if (!png) {
    const auto state = ctx.store.snapshot_state(id, index);
    if (!state) {
      if (ctx.store.snapshot_vtk(id, index))
        return error_response(req, status::not_found,
                              "snapshot " + std::to_string(index) +
                                  " was stored before vgl kept snapshot state (VTK text only); download " +
                                  std::to_string(index) + ".vtk",
                              "n");
      return no_snapshot(req, id, index);
    }
    try {
      png = render::encode_png(render::render(lab::decode_snapshot(*state), o));
    } catch (const std::exception& e) {
      return error_response(req, status::internal_server_error, e.what());
    }
    constexpr std::size_t kCacheBytes = 64u << 20;
    ctx.store.add_snapshot_image(id, index, key, *png, kCacheBytes);
  }
  auto res = text_response(req, status::ok, std::move(*png), "image/png");
  res.set("X-Vgl-Cache", cached ? "hit" : "miss");
  return res;
}

// GET {n}.vtu?part=grains|contacts|walls and {n}.vtk (legacy ASCII), both from the stored state.
Response get_snapshot_vtk(ApiContext& ctx, const Request& req, const RouteMatch& m, std::int64_t id, int index,
                          const std::string& ext) {
  lab::VtkPart part = lab::VtkPart::grains;
  if (auto it = m.query.find("part"); it != m.query.end() && ext == "vtu") {
    if (it->second == "contacts")
      part = lab::VtkPart::contacts;
    else if (it->second == "walls")
      part = lab::VtkPart::walls;
    else if (it->second != "grains")
      return error_response(req, status::bad_request,
                            "part must be one of grains, contacts, walls, got '" + it->second + "'", "part");
  }
  const auto state = ctx.store.snapshot_state(id, index);
  std::string body;
  std::string name = "test-" + std::to_string(id) + "-snapshot-" + std::to_string(index);
  if (!state) {
    auto legacy = ext == "vtk" ? ctx.store.snapshot_vtk(id, index) : std::nullopt;
    if (!legacy) return no_snapshot(req, id, index);
    body = std::move(*legacy);
  } else {
    lab::Snapshot s;
    try {
      s = lab::decode_snapshot(*state);
    } catch (const std::exception& e) {
      return error_response(req, status::internal_server_error, e.what());
    }
    if (ext == "vtk") {
      body = lab::to_vtk(s);
    } else {
      body = lab::to_vtu(s, part);
      name += "-" + std::string(lab::name_of(part));
    }
  }
  auto res = text_response(req, status::ok, std::move(body), "application/octet-stream");
  res.set(http::field::content_disposition, "attachment; filename=\"" + name + "." + ext + "\"");
  return res;
}

Response get_snapshot(ApiContext& ctx, const Request& req, const RouteMatch& m) {
  const auto id = parse_id(m);
  if (!id) return bad_id(req, m);
  const std::string& file = m.params.at("file");
  const auto dot = file.rfind('.');
  const std::string ext = dot == std::string::npos ? "" : file.substr(dot + 1);
  const auto index = parse_integer<int>(std::string_view(file).substr(0, dot));
  if (!index || (ext != "vtk" && ext != "vtu" && ext != "png"))
    return error_response(req, status::not_found,
                          "snapshot files are named {n}.png, {n}.vtu or {n}.vtk, got '" + file + "'", "n");
  if (!ctx.store.status(*id)) return no_test(req, *id);
  if (ext == "png") return get_snapshot_png(ctx, req, m, *id, *index);
  return get_snapshot_vtk(ctx, req, m, *id, *index, ext);
}

// ---- presets, health, metrics -----------------------------------------------------------

// Presets are read from their folder on each request (a few small files), so an edited preset
// shows without a restart; a broken one answers 500 naming the file.
Response list_presets(ApiContext& ctx, const Request& req, const RouteMatch&) {
  std::vector<lab::Preset> presets;
  try {
    presets = lab::load_presets(ctx.presets_dir);
  } catch (const lab::PresetError& e) {
    return error_response(req, status::internal_server_error, e.what());
  }
  auto list = nlohmann::json::array();
  for (const auto& p : presets)
    list.push_back({{"name", p.name}, {"description", p.description}, {"url", "/api/presets/" + p.name}});
  return json_response(req, status::ok, {{"presets", list}});
}

Response get_preset(ApiContext& ctx, const Request& req, const RouteMatch& m) {
  const std::string& name = m.params.at("name");
  std::vector<lab::Preset> presets;
  try {
    presets = lab::load_presets(ctx.presets_dir);
  } catch (const lab::PresetError& e) {
    return error_response(req, status::internal_server_error, e.what());
  }
  if (const auto* p = lab::find_preset(presets, name))
    return json_response(req, status::ok,
                         {{"name", p->name}, {"description", p->description}, {"request", p->request}});
  return error_response(req, status::not_found, "no preset named '" + name + "'", "name");
}

bool wants_json(const Request& req) {
  const auto accept = req[http::field::accept];
  return std::string_view(accept.data(), accept.size()).find("application/json") != std::string_view::npos;
}

// The workers' specimen cache since start (null where the runs count in their own processes).
nlohmann::json specimen_counts(const ApiContext& ctx) {
  if (!ctx.specimens || !ctx.specimens_counted_here) return nullptr;
  const auto c = ctx.specimens->counts();
  return {{"prepared", c.prepared}, {"restored", c.restored}, {"waits", c.waits}};
}

// Prometheus text exposition (version 0.0.4); the JSON view under Accept: application/json.

Response metrics(ApiContext& ctx, const Request& req, const RouteMatch&) {
  const auto q = ctx.queue.stats();
  const double uptime = std::chrono::duration<double>(std::chrono::steady_clock::now() - ctx.started).count();
  const std::string fault = ctx.store.fault();
  std::map<TestStatus, std::int64_t> counts;
  for (auto st : {TestStatus::queued, TestStatus::running, TestStatus::done, TestStatus::failed, TestStatus::cancelled})
    counts[st] = ctx.store.count_with_status(st);
  const double pss = ctx.store.recent_particle_steps_per_s();
  if (wants_json(req))
    return json_response(req, status::ok,
                         {{"queue_length", q.queued},
                          {"busy_workers", q.busy},
                          {"workers", q.workers},
                          {"tests_done", counts[TestStatus::done]},
                          {"tests_failed", counts[TestStatus::failed]},
                          {"particle_steps_per_s", pss},
                          {"event_streams", ctx.hub.subscribers()},
                          {"store_writable", fault.empty()},
                          {"uptime_s", uptime},
                          {"specimens", specimen_counts(ctx)}});
  std::ostringstream out;
  out.precision(10);
  auto family = [&](const char* name, const char* type, const char* help) {
    out << "# HELP " << name << ' ' << help << "\n# TYPE " << name << ' ' << type << '\n';
  };
  family("vgl_queue_length", "gauge", "Tests waiting for a worker.");
  out << "vgl_queue_length " << q.queued << '\n';
  family("vgl_workers", "gauge", "Worker threads that run tests.");
  out << "vgl_workers " << q.workers << '\n';
  family("vgl_workers_busy", "gauge", "Workers running a test now.");
  out << "vgl_workers_busy " << q.busy << '\n';
  family("vgl_tests", "gauge", "Tests in the store, by status.");
  for (const auto& [st, n] : counts) out << "vgl_tests{status=\"" << name_of(st) << "\"} " << n << '\n';
  family("vgl_particle_steps_per_second", "gauge", "Mean engine throughput of the last ten finished tests.");
  out << "vgl_particle_steps_per_second " << pss << '\n';
  family("vgl_event_streams", "gauge", "Open /api/events streams.");
  out << "vgl_event_streams " << ctx.hub.subscribers() << '\n';
  family("vgl_store_writable", "gauge", "1 while the store can write, 0 while a storage fault holds.");
  out << "vgl_store_writable " << (fault.empty() ? 1 : 0) << '\n';
  family("vgl_uptime_seconds", "gauge", "Seconds since the server started.");
  out << "vgl_uptime_seconds " << uptime << '\n';
  if (ctx.specimens && ctx.specimens_counted_here) {
    const auto c = ctx.specimens->counts();
    family("vgl_specimens_total", "counter", "Specimens the workers prepared, or restored from the cache, since start.");
    out << "vgl_specimens_total{how=\"prepared\"} " << c.prepared << '\n';
    out << "vgl_specimens_total{how=\"restored\"} " << c.restored << '\n';
    family("vgl_specimen_waits_total", "counter", "Preparations a worker waited for, another preparing the same.");
    out << "vgl_specimen_waits_total " << c.waits << '\n';
  }
  if (ctx.http) {
    const HttpStats& h = *ctx.http;
    family("vgl_http_requests_total", "counter", "HTTP requests answered, by status class.");
    for (int c = 1; c <= 5; ++c) out << "vgl_http_requests_total{code=\"" << c << "xx\"} " << h.by_class[c] << '\n';
    family("vgl_http_request_duration_seconds", "histogram", "Time from a whole request read to its answer written.");
    std::uint64_t cumulative = 0;
    for (std::size_t b = 0; b < std::size(HttpStats::kBuckets); ++b) {
      cumulative += h.bucket[b];
      out << "vgl_http_request_duration_seconds_bucket{le=\"" << HttpStats::kBuckets[b] << "\"} " << cumulative
          << '\n';
    }
    cumulative += h.bucket[std::size(HttpStats::kBuckets)];
    out << "vgl_http_request_duration_seconds_bucket{le=\"+Inf\"} " << cumulative << '\n';
    out << "vgl_http_request_duration_seconds_sum " << static_cast<double>(h.micros_total) * 1e-6 << '\n';
    out << "vgl_http_request_duration_seconds_count " << cumulative << '\n';
    family("vgl_http_response_bytes_total", "counter", "Bytes of response bodies written.");
    out << "vgl_http_response_bytes_total " << h.bytes_out << '\n';
    family("vgl_http_requests_in_flight", "gauge", "Requests read and not yet answered.");
    out << "vgl_http_requests_in_flight " << h.in_flight << '\n';
  }
  return text_response(req, status::ok, out.str(), "text/plain; version=0.0.4; charset=utf-8");
}

}  // namespace

void install_routes(Router& router, ApiContext& ctx) {
  using http::verb;
  // A store that cannot write answers 503 with its reason, from any route.
  auto bind = [&ctx](Response (*fn)(ApiContext&, const Request&, const RouteMatch&)) {
    return [&ctx, fn](const Request& req, const RouteMatch& m) {
      try {
        return fn(ctx, req, m);
      } catch (const StoreError& e) {
        if (!e.fault()) throw;
        return unavailable(req, "the lab's store cannot write now: " + e.reason(), "storage", 10);
      }
    };
  };
  // Health answers on the I/O thread (http_server.cpp): no store call, nothing that waits.
  router.add(verb::get, "/api/health", [&ctx](const Request& req, const RouteMatch&) {
    const std::string fault = ctx.store.fault();
    return json_response(req, status::ok,
                         {{"status", fault.empty() ? "ok" : "degraded"},
                          {"version", kVersion},
                          {"store", fault.empty() ? nlohmann::json("writable") : nlohmann::json(fault)}});
  });
  router.add(verb::get, "/api/schema", [](const Request& req, const RouteMatch&) {
    static const nlohmann::json schema = lab::request_schema();
    auto res = json_response(req, status::ok, schema);
    res.set(http::field::content_type, "application/schema+json");
    return res;
  });
  router.add(verb::get, "/api/openapi.yaml", [](const Request& req, const RouteMatch&) {
    return text_response(req, status::ok, std::string(openapi_yaml()), "application/yaml");
  });
  // GET /api/events never reaches the router (the session turns the connection into an event
  // stream); the route is here so that other methods get 405 and HEAD gets the header.
  router.add(verb::get, "/api/events", [](const Request& req, const RouteMatch&) {
    auto res = text_response(req, status::ok, "", "text/event-stream");
    res.set(http::field::cache_control, "no-cache");
    return res;
  });
  router.add(verb::post, "/api/tests", bind(post_tests), true);
  router.add(verb::get, "/api/tests", bind(list_tests));
  router.add(verb::get, "/api/tests/{id}", bind(get_test));
  router.add(verb::delete_, "/api/tests/{id}", bind(delete_test), true);
  router.add(verb::get, "/api/tests/{id}/curve", bind(get_curve));
  router.add(verb::get, "/api/tests/{id}/snapshots", bind(list_snapshots));
  router.add(verb::get, "/api/tests/{id}/snapshots/{file}", bind(get_snapshot));
  router.add(verb::post, "/api/sweeps", bind(post_sweeps), true);
  router.add(verb::get, "/api/sweeps/{id}", bind(get_sweep));
  router.add(verb::get, "/api/presets", bind(list_presets));
  router.add(verb::get, "/api/presets/{name}", bind(get_preset));
  router.add(verb::get, "/api/metrics", bind(metrics));
  const std::string web_root = ctx.web_root;
  router.set_fallback([web_root](const Request& req, const RouteMatch& m) { return serve_static(req, m, web_root); });
}

Response serve_static(const Request& req, const RouteMatch& m, const std::string& web_root) {
  std::string path = m.path.empty() ? "/" : m.path;
  // Reject before touching the file system: traversal, encoded separators, NUL (percent_decode refuses %00).
  if (path.find("..") != std::string::npos || path.find('\\') != std::string::npos ||
      path.find('\0') != std::string::npos)
    return error_response(req, status::bad_request, "path traversal is not allowed", "path");
  if (path.back() == '/') path += "index.html";
  std::error_code ec;
  const fs::path root = fs::weakly_canonical(fs::path(web_root), ec);
  if (ec) return error_response(req, status::not_found, "no web root", "path");
  const fs::path file = fs::weakly_canonical(root / fs::path(path).relative_path(), ec);
  const auto rel = file.lexically_relative(root);
  if (ec || rel.empty() || rel.native().starts_with(".."))
    return error_response(req, status::not_found, "not found", "path");
  if (!fs::is_regular_file(file, ec)) return error_response(req, status::not_found, "no file " + path, "path");
  std::ifstream in(file, std::ios::binary);
  std::ostringstream body;
  body << in.rdbuf();
  static const std::map<std::string, std::string> kTypes = {{".html", "text/html; charset=utf-8"},
                                                            {".js", "text/javascript; charset=utf-8"},
                                                            {".css", "text/css; charset=utf-8"},
                                                            {".json", "application/json"},
                                                            {".svg", "image/svg+xml"},
                                                            {".png", "image/png"},
                                                            {".yaml", "application/yaml"},
                                                            {".txt", "text/plain; charset=utf-8"}};
  const auto it = kTypes.find(file.extension().string());
  auto res = text_response(req, status::ok, body.str(), it == kTypes.end() ? "application/octet-stream" : it->second);
  res.set("X-Content-Type-Options", "nosniff");
  if (req.method() == http::verb::head) {
    const auto size = res.body().size();
    res.body().clear();
    res.content_length(size);
  }
  return res;
}

}  // namespace vgl::server
