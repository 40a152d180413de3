// Parameter sweeps and the cluster executor's pure parts: the product expansion, the --vary
// syntax, `vgl sweep` (dry run, Slurm job array, a small local sweep), POST/GET /api/sweeps,
// and what each way a Slurm job can end means for its test.
#include <sys/wait.h>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "support/lab_requests.hpp"
#include "support/run_command.hpp"
#include "support/server_fixture.hpp"
#include "vgl/lab/request.hpp"
#include "vgl/lab/sweep.hpp"
#include "vgl/server/slurm_executor.hpp"

using namespace std::chrono_literals;
using vgl::lab::SweepError;
namespace fs = std::filesystem;
namespace http = boost::beast::http;

namespace {
int exit_code(int status) { return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status); }
const std::string vgl_bin = VGL_BINARY;
const std::string quick = std::string(VGL_SOURCE_DIR) + "/presets/quick.json";
}  // namespace

TEST_CASE("--vary takes start:stop:count with both ends, or a list", "[sweep]") {
  const auto range = vgl::lab::parse_vary("material.friction=0.3:0.7:5");
  CHECK(range.path == "material.friction");
  REQUIRE(range.values.size() == 5);
  for (int i = 0; i < 5; ++i) CHECK(range.values[i].get<double>() == Approx(0.3 + 0.1 * i));
  const auto list = vgl::lab::parse_vary("test.confining_pressure_pa=100e3,200e3,400e3");
  REQUIRE(list.values.size() == 3);
  CHECK(list.values[2].get<double>() == 400e3);
  const auto words = vgl::lab::parse_vary("test.drainage=drained,undrained");
  CHECK(words.values[1] == "undrained");
  CHECK_THROWS_AS(vgl::lab::parse_vary("material.friction"), SweepError);
  CHECK_THROWS_AS(vgl::lab::parse_vary("material.friction=0.3:0.7"), SweepError);
  CHECK_THROWS_AS(vgl::lab::parse_vary("material.friction=0.3:0.7:2.5"), SweepError);
  CHECK_THROWS_AS(vgl::lab::parse_vary("material.friction=0.3,,0.5"), SweepError);
  CHECK_THROWS_AS(vgl::lab::parse_vary("material..friction=1"), SweepError);
}

TEST_CASE("a sweep is the product of its axes, the first varying slowest", "[sweep]") {
  const auto request = vgl::test::quick_request();
  const auto tests = vgl::lab::expand_sweep(
      request, {vgl::lab::parse_vary("material.friction=0.3:0.7:5"),
                vgl::lab::parse_vary("test.confining_pressure_pa=100e3,200e3,400e3")});
  REQUIRE(tests.size() == 15);
  CHECK(tests[0].request["material"]["friction"].get<double>() == Approx(0.3));
  CHECK(tests[0].request["test"]["confining_pressure_pa"].get<double>() == 100e3);
  CHECK(tests[1].request["test"]["confining_pressure_pa"].get<double>() == 200e3);
  CHECK(tests[3].request["material"]["friction"].get<double>() == Approx(0.4));
  CHECK(tests[14].request["material"]["friction"].get<double>() == Approx(0.7));
  CHECK(tests[14].request["test"]["confining_pressure_pa"].get<double>() == 400e3);
  CHECK(tests[14].values["material.friction"].get<double>() == Approx(0.7));
  CHECK(tests[4].label == "friction=0.4, confining_pressure_pa=200000");
  // Everything else is the base request's, and every test is a valid request.
  for (const auto& t : tests) {
    CHECK(t.request["specimen"] == request["specimen"]);
    CHECK(vgl::lab::parse_request(t.request).ok());
  }
  // A field the base request does not give is created.
  const auto seeds = vgl::lab::expand_sweep(nlohmann::json::object(), {vgl::lab::parse_vary("specimen.seed=1,2")});
  CHECK(seeds[1].request["specimen"]["seed"] == 2);
}

TEST_CASE("a sweep too large, empty or through a non-object is refused with the reason", "[sweep]") {
  const auto request = vgl::test::quick_request();
  CHECK_THROWS_AS(vgl::lab::expand_sweep(request, {}), SweepError);
  CHECK_THROWS_AS(vgl::lab::expand_sweep(request, {vgl::lab::parse_vary("a=0:1:1000"), vgl::lab::parse_vary("b=0:1:11")}),
                  SweepError);
  CHECK_THROWS_WITH(vgl::lab::expand_sweep(request, {vgl::lab::parse_vary("name.x=1,2")}), Catch::Contains("name.x"));
  CHECK_THROWS_WITH(vgl::lab::expand_sweep(request, {vgl::lab::parse_vary("a=1,2"), vgl::lab::parse_vary("a=3")}),
                    Catch::Contains("twice"));
}

TEST_CASE("each way a Slurm job ends is a test status with Slurm's reason", "[sweep][slurm]") {
  using vgl::server::job_end;
  using vgl::server::TestStatus;
  const nlohmann::json done = {{"status", "done"}};
  const nlohmann::json failed = {{"status", "failed"}, {"error", "grain escaped: the fluid ..."}};
  CHECK(job_end("COMPLETED", "None", done, false, "7", 5).status == TestStatus::done);
  const auto run_failed = job_end("FAILED", "NonZeroExitCode", failed, false, "7", 5);
  CHECK(run_failed.status == TestStatus::failed);
  CHECK(run_failed.error == "grain escaped: the fluid ...");
  const auto timeout = job_end("TIMEOUT", "TimeLimit", nullptr, false, "7", 5);
  CHECK(timeout.status == TestStatus::failed);
  CHECK_THAT(timeout.error, Catch::Contains("TIMEOUT") && Catch::Contains("5 min") && Catch::Contains("job 7"));
  CHECK(job_end("CANCELLED", "None", nullptr, true, "7", 5).status == TestStatus::cancelled);
  const auto admin = job_end("CANCELLED", "None", nullptr, false, "7", 5);
  CHECK(admin.status == TestStatus::failed);
  CHECK_THAT(admin.error, Catch::Contains("CANCELLED"));
  CHECK_THAT(job_end("FAILED", "NonZeroExitCode", nullptr, false, "7", 5).error,
             Catch::Contains("FAILED") && Catch::Contains("NonZeroExitCode"));
  CHECK_THAT(job_end("NODE_FAIL", "", nullptr, false, "7", 5).error, Catch::Contains("NODE_FAIL"));
  CHECK_THAT(job_end("OUT_OF_MEMORY", "", nullptr, false, "7", 5).error, Catch::Contains("memory"));
  CHECK(job_end("COMPLETED", "None", nullptr, false, "7", 5).status == TestStatus::failed);
}

TEST_CASE("vgl sweep --dry-run prints the expanded requests as JSON lines", "[sweep][cli]") {
  int status = -1;
  const auto out = vgl::test::run_command(vgl_bin + " sweep " + quick +
                                              " --vary material.friction=0.3:0.7:5"
                                              " --vary test.confining_pressure_pa=100e3,200e3,400e3 --dry-run",
                                          status);
  CHECK(exit_code(status) == 0);
  std::istringstream lines(out);
  int n = 0;
  for (std::string line; std::getline(lines, line); ++n) {
    const auto r = nlohmann::json::parse(line);
    CHECK(vgl::lab::parse_request(r).ok());
    if (n == 14) CHECK(r["material"]["friction"].get<double>() == Approx(0.7));
  }
  CHECK(n == 15);
  vgl::test::run_command(vgl_bin + " sweep " + quick + " --vary specimen.porosity=0.4,0.9 --dry-run 2>&1", status);
  CHECK(exit_code(status) == 2);  // porosity 0.9 is refused before anything runs
}

TEST_CASE("vgl sweep --slurm-array writes the requests and one array script", "[sweep][cli][slurm]") {
  vgl::test::TempDir dir;
  int status = -1;
  vgl::test::run_command(vgl_bin + " sweep " + quick + " --vary material.friction=0.3:0.5:3 --vary specimen.seed=1,2" +
                             " --slurm-array " + dir.file("array") + " --slurm-partition vgl 2>&1",
                         status);
  CHECK(exit_code(status) == 0);
  for (int k = 0; k < 6; ++k) CHECK(fs::exists(dir.file("array/requests/" + std::to_string(k) + ".json")));
  CHECK_FALSE(fs::exists(dir.file("array/requests/6.json")));
  const auto script = vgl::test::read_text(dir.file("array/sweep.sbatch"));
  CHECK_THAT(script, Catch::Contains("#SBATCH --array=0-5") && Catch::Contains("#SBATCH --partition=vgl") &&
                         Catch::Contains("$SLURM_ARRAY_TASK_ID"));
  // The tasks share one specimen folder in the array's (one prepares, the others restore).
  CHECK_THAT(script, Catch::Contains("--specimen-cache '" + fs::absolute(dir.file("array/specimens")).string() + "'"));
  const auto index = nlohmann::json::parse(vgl::test::read_text(dir.file("array/sweep.json")));
  CHECK(index["tests"].size() == 6);
  CHECK(index["tests"][5]["values"]["specimen.seed"] == 2);
}

namespace {
// The sweep's mechanics, not a state: 300 grains, a fixed preparation (a state search scatters
// on so few), written to DIR/spec.json and swept there by vgl sweep --vary VARY --out DIR/out.
int run_small_sweep(const vgl::test::TempDir& dir, const std::string& vary, double max_axial_strain) {
  auto request = vgl::test::quick_request();
  request["specimen"]["particles"] = 300;
  request["specimen"]["porosity"] = 0.40;
  request["specimen"]["preparation_friction"] = 0.1;
  request["test"]["loading"]["max_axial_strain"] = max_axial_strain;
  std::ofstream(dir.file("spec.json")) << request.dump();
  int status = -1;
  vgl::test::run_command(
      vgl_bin + " sweep " + dir.file("spec.json") + " --vary " + vary + " --out " + dir.file("out") + " 2>&1", status);
  return exit_code(status);
}
}  // namespace

TEST_CASE("vgl sweep --out runs a small sweep here and tables it", "[sweep][cli]") {
  vgl::test::TempDir dir;
  const int code = run_small_sweep(dir, "material.friction=0.3,0.6", 0.01);
  CHECK(code == 0);
  const auto index = nlohmann::json::parse(vgl::test::read_text(dir.file("out/sweep.json")));
  REQUIRE(index["tests"].size() == 2);
  for (const auto& t : index["tests"]) CHECK(t["status"] == "done");
  // The friction is the material's: each test prepares its own specimen.
  for (const auto& t : index["tests"]) CHECK(t["summary"]["state"]["reused"] == false);
}

TEST_CASE("vgl sweep shares its tests' specimens: a sweep over the loading prepares one", "[sweep][cli]") {
  vgl::test::TempDir dir;
  CHECK(run_small_sweep(dir, "test.loading.max_axial_strain=0.004,0.008", 0.05) == 0);
  const auto index = nlohmann::json::parse(vgl::test::read_text(dir.file("out/sweep.json")));
  REQUIRE(index["tests"].size() == 2);
  const auto result = [&](int k) {
    return nlohmann::json::parse(
        vgl::test::read_text(dir.file("out/" + index["tests"][k]["folder"].get<std::string>() + "/result.json")));
  };
  const auto first = result(0), second = result(1);
  CHECK(first["summary"]["state"]["reused"] == false);
  CHECK(first["cost"]["estimate"]["cache_holds"] == "nothing");
  CHECK(second["summary"]["state"]["reused"] == true);
  CHECK(second["cost"]["phases"]["preparation"]["steps"] == 0);
  CHECK(second["cost"]["estimate"]["cache_holds"] == "specimen");
  CHECK(second["cost"]["estimate"]["phases"]["preparation"]["steps"] == 0);
  // Reused, the specimen shears as the fresh one did: the longer test's first rows are the
  // shorter one's (curve.csv's ten figures), the last (where the shorter stopped) aside.
  const auto rows = [&](int k) {
    std::istringstream in(
        vgl::test::read_text(dir.file("out/" + index["tests"][k]["folder"].get<std::string>() + "/curve.csv")));
    std::vector<std::string> out;
    for (std::string line; std::getline(in, line);) out.push_back(line);
    return out;
  };
  const auto a = rows(0), b = rows(1);
  REQUIRE(a.size() > 4);
  REQUIRE(b.size() > a.size());
  for (std::size_t k = 0; k + 1 < a.size(); ++k) {
    INFO("row " << k);
    CHECK(a[k] == b[k]);
  }
}

TEST_CASE("a sweep's test that runs beside the one preparing its specimen is queued with the wait", "[sweep][server]") {
  // Three tests of one specimen (only their records differ): the first prepares it. With two
  // workers the second starts beside it and waits for that preparation, so its queued estimate
  // is the first's; the third starts once a worker is free and finds the specimen ready. With
  // one worker neither waits.
  const auto queued = [](int workers, const nlohmann::json& request, const nlohmann::json& vary) {
    vgl::test::TempDir dir;
    vgl::server::ServerOptions o;
    o.db_path = dir.file("vgl.sqlite");
    o.presets_dir = std::string(VGL_SOURCE_DIR) + "/presets";
    o.workers = workers;
    vgl::test::InProcessServer server(o);
    const nlohmann::json body = {{"request", request}, {"vary", vary}};
    const auto r = vgl::test::request(server.port, http::verb::post, "/api/sweeps", body.dump(), "application/json");
    INFO(r.body);
    REQUIRE(r.status == 201);
    std::vector<double> seconds;
    const auto answer = r.json();
    for (const auto& id : answer.at("ids"))
      seconds.push_back(vgl::test::get(server.port, "/api/tests/" + std::to_string(id.get<std::int64_t>()))
                            .json()
                            .at("estimate")
                            .at("seconds")
                            .get<double>());
    // The sweep's total is the tests one after the other: nobody waits then.
    return std::make_pair(seconds, answer.at("estimate").at("seconds").get<double>());
  };
  const nlohmann::json records = {{{"path", "output.record_every_axial_strain"}, {"values", {0.001, 0.002, 0.004}}}};
  const auto [two, two_total] = queued(2, vgl::test::quick_request(), records);
  const auto [one, one_total] = queued(1, vgl::test::quick_request(), records);
  REQUIRE(two.size() == 3);
  REQUIRE(one.size() == 3);
  CHECK(two[1] == Approx(two[0]).epsilon(0.02));  // its shearing and the first's preparation
  CHECK(two[2] < 0.6 * two[0]);                    // the specimen is ready by then: shearing only
  CHECK(one[1] < 0.6 * one[0]);
  CHECK(one[2] == Approx(one[1]).epsilon(0.02));
  CHECK(two_total == Approx(two[0] + two[2] + two[2]).epsilon(0.02));
  CHECK(one_total == Approx(one[0] + one[1] + one[2]).epsilon(0.02));

  // Two relative densities of one grain set: the second waits beside the first for the range's
  // ends, then makes its own trials; the first makes the ends and its trials: the same time.
  auto by_density = vgl::test::quick_request();
  by_density["specimen"].erase("porosity");
  by_density["specimen"]["relative_density"] = 0.5;
  const nlohmann::json densities = {{{"path", "specimen.relative_density"}, {"values", {0.3, 0.7}}}};
  const auto [side, side_total] = queued(2, by_density, densities);
  const auto [apart, apart_total] = queued(1, by_density, densities);
  REQUIRE(side.size() == 2);
  REQUIRE(apart.size() == 2);
  CHECK(side[0] == Approx(apart[0]).epsilon(0.02));  // the first waits for nobody
  CHECK(side[1] > 1.5 * apart[1]);                   // the ends' wait: most of a range's cost
  CHECK(side[1] == Approx(side[0]).epsilon(0.02));
  CHECK(side_total == Approx(apart_total).epsilon(0.02));
}

TEST_CASE("POST /api/sweeps queues the product as one group; GET tables it", "[sweep][server]") {
  vgl::test::TempDir dir;
  vgl::server::ServerOptions o;
  o.db_path = dir.file("vgl.sqlite");
  o.presets_dir = std::string(VGL_SOURCE_DIR) + "/presets";
  o.workers = 2;
  vgl::test::InProcessServer server(o);
  auto request = vgl::test::quick_request();
  request["specimen"]["particles"] = 300;
  // The sweep's mechanics, not a state: a fixed preparation (a state search scatters on 300 grains).
  request["specimen"]["porosity"] = 0.40;
  request["specimen"]["preparation_friction"] = 0.1;
  request["test"]["loading"]["max_axial_strain"] = 0.01;
  const nlohmann::json body = {{"request", request},
                               {"vary", {{{"path", "material.friction"}, {"range", {0.3, 0.6, 2}}},
                                         {{"path", "test.confining_pressure_pa"}, {"values", {50e3, 100e3}}}}}};
  const auto r = vgl::test::request(server.port, http::verb::post, "/api/sweeps", body.dump(), "application/json");
  INFO(r.body);
  REQUIRE(r.status == 201);
  const auto id = r.json().at("id").get<std::int64_t>();
  CHECK(r.json().at("ids").size() == 4);
  nlohmann::json sweep;
  const auto deadline = vgl::test::Clock::now() + 120s;
  for (;;) {
    sweep = vgl::test::get(server.port, "/api/sweeps/" + std::to_string(id)).json();
    bool all_done = true;
    for (const auto& t : sweep["tests"]) all_done = all_done && t["status"] == "done";
    if (all_done || vgl::test::Clock::now() > deadline) break;
    std::this_thread::sleep_for(100ms);
  }
  REQUIRE(sweep["tests"].size() == 4);
  CHECK(sweep["tests"][3]["values"]["test.confining_pressure_pa"].get<double>() == 100e3);
  const auto& columns = sweep["table"]["columns"];
  CHECK(columns[1] == "material.friction");
  CHECK(columns[2] == "test.confining_pressure_pa");
  CHECK(columns[3] == "status");
  CHECK(columns.size() > 4);  // the summary's numbers
  for (const auto& row : sweep["table"]["rows"]) CHECK(row[3] == "done");
  // Refusals name the field.
  const auto bad = vgl::test::request(server.port, http::verb::post, "/api/sweeps",
                                      nlohmann::json{{"request", request}, {"vary", {{{"path", "specimen.porosity"},
                                                                                    {"values", {0.4, 0.9}}}}}}
                                          .dump(),
                                      "application/json");
  CHECK(bad.status == 400);
  CHECK_THAT(bad.body, Catch::Contains("request.specimen.porosity") && Catch::Contains("test 1"));
  CHECK(vgl::test::get(server.port, "/api/sweeps/999").status == 404);
}
