#include "sweep_command.hpp"

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>

#include "exit_codes.hpp"
#include "run_command.hpp"
#include "vgl/lab/presets.hpp"
#include "vgl/lab/request.hpp"
#include "vgl/lab/sweep.hpp"
#include "vgl/server/job_script.hpp"

namespace vgl::cli {
namespace {

using server::shell_quote;
using server::this_program;

namespace fs = std::filesystem;
namespace http = boost::beast::http;

struct SweepOptions {
  std::string spec;
  std::vector<std::string> vary;
  bool dry_run = false;
  std::string server;       // http://host:port
  std::string token_file;   // for --server
  std::string slurm_array;  // folder for the job array
  std::string slurm_partition, slurm_account;
  int slurm_time_limit_min = 60;
  std::string out;  // local runs
  int threads = 1;
  std::string specimen_cache;  // local runs: a folder for the tests' shared specimens (empty: memory)
};

// A folder name from a label: letters, digits, '.', '-' and '_' kept, the rest '_'.
std::string folder_name(std::size_t k, const std::string& label) {
  std::string name = std::to_string(k) + "-";
  for (char c : label) name += (std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-') ? c : '_';
  return name;
}

// POST body to URL + path; returns (status, body). Plain HTTP (a lab server on a trusted network).
std::pair<int, std::string> http_post(const std::string& url, const std::string& path, const std::string& body,
                                      const std::string& token) {
  std::string rest = url;
  if (rest.rfind("http://", 0) != 0) throw std::invalid_argument("--server must be http://HOST:PORT, got " + url);
  rest = rest.substr(7);
  while (!rest.empty() && rest.back() == '/') rest.pop_back();
  const auto colon = rest.rfind(':');
  const std::string host = colon == std::string::npos ? rest : rest.substr(0, colon);
  const std::string port = colon == std::string::npos ? "80" : rest.substr(colon + 1);
  boost::asio::io_context io;
  boost::asio::ip::tcp::resolver resolver(io);
  boost::beast::tcp_stream stream(io);
  stream.expires_after(std::chrono::seconds(60));
  stream.connect(resolver.resolve(host, port));
  http::request<http::string_body> req{http::verb::post, path, 11};
  req.set(http::field::host, host + ":" + port);
  req.set(http::field::content_type, "application/json");
  if (!token.empty()) req.set(http::field::authorization, "Bearer " + token);
  req.body() = body;
  req.prepare_payload();
  http::write(stream, req);
  boost::beast::flat_buffer buffer;
  http::response<http::string_body> res;
  http::read(stream, buffer, res);
  boost::beast::error_code ec;
  stream.socket().shutdown(boost::asio::ip::tcp::socket::shutdown_both, ec);
  return {static_cast<int>(res.result_int()), res.body()};
}

int write_slurm_array(const SweepOptions& o, const std::vector<lab::SweepTest>& tests,
                      const std::vector<lab::SweepAxis>& axes) {
  const fs::path dir = fs::absolute(o.slurm_array);
  std::error_code ec;
  fs::create_directories(dir / "requests", ec);
  fs::create_directories(dir / "results", ec);
  fs::create_directories(dir / "logs", ec);
  if (!fs::is_directory(dir / "requests")) {
    std::cerr << "vgl sweep: cannot make the folder " << dir.string() << '\n';
    return kExitFailed;
  }
  nlohmann::json index = {{"axes", nlohmann::json::array()}, {"tests", nlohmann::json::array()}};
  for (const auto& a : axes) index["axes"].push_back(lab::to_json(a));
  for (std::size_t k = 0; k < tests.size(); ++k) {
    std::ofstream(dir / "requests" / (std::to_string(k) + ".json")) << tests[k].request.dump(2) << '\n';
    index["tests"].push_back({{"task", k},
                              {"label", tests[k].label},
                              {"values", tests[k].values},
                              {"request", "requests/" + std::to_string(k) + ".json"},
                              {"results", "results/" + std::to_string(k)}});
  }
  std::ofstream(dir / "sweep.json") << index.dump(2) << '\n';
  // The tasks share prepared specimens: one prepares, the others of the same specimen wait for it.
  const fs::path specimens = o.specimen_cache.empty() ? dir / "specimens" : fs::absolute(o.specimen_cache);
  std::ofstream script(dir / "sweep.sbatch");
  script << "#!/bin/sh\n"
         << "# A vgl sweep of " << tests.size() << " tests as one Slurm job array: task K runs requests/K.json\n"
         << "# into results/K. Submit with: sbatch " << (dir / "sweep.sbatch").string() << "\n"
         << "#SBATCH --job-name=vgl-sweep\n"
         << "#SBATCH --array=0-" << tests.size() - 1 << "\n"
         << "#SBATCH --cpus-per-task=" << o.threads << "\n"
         << "#SBATCH --time=" << o.slurm_time_limit_min << "\n"
         << "#SBATCH --output=" << (dir / "logs" / "%a.out").string() << "\n";
  if (!o.slurm_partition.empty()) script << "#SBATCH --partition=" << o.slurm_partition << "\n";
  if (!o.slurm_account.empty()) script << "#SBATCH --account=" << o.slurm_account << "\n";
  script << "exec " << shell_quote(this_program()) << " run " << shell_quote((dir / "requests").string())
         << "/\"$SLURM_ARRAY_TASK_ID\".json --out " << shell_quote((dir / "results").string())
         << "/\"$SLURM_ARRAY_TASK_ID\" --threads " << o.threads << " --quiet --specimen-cache "
         << shell_quote(specimens.string()) << "\n";
  script.close();
  fs::permissions(dir / "sweep.sbatch", fs::perms::owner_all | fs::perms::group_read | fs::perms::others_read, ec);
  std::cerr << "vgl sweep: " << tests.size() << " tests; submit with: sbatch " << (dir / "sweep.sbatch").string()
            << '\n';
  return kExitDone;
}

int run_locally(const SweepOptions& o, const std::vector<lab::SweepTest>& tests,
                const std::vector<lab::SweepAxis>& axes) {
  const fs::path out = o.out;
  std::error_code ec;
  if (fs::exists(out, ec) && !fs::is_directory(out, ec)) {
    std::cerr << "vgl sweep: --out " << out.string() << " exists and is not a folder\n";
    return kExitBadRequest;
  }
  nlohmann::json index = {{"axes", nlohmann::json::array()}, {"tests", nlohmann::json::array()}};
  for (const auto& a : axes) index["axes"].push_back(lab::to_json(a));
  // One cache for every test: a sweep over the loading, the drainage or the output shears one
  // specimen, prepared by the first test and restored by the others.
  std::unique_ptr<lab::SpecimenCache> cache;
  try {
    cache = std::make_unique<lab::SpecimenCache>(o.specimen_cache);
  } catch (const std::exception& e) {
    std::cerr << "vgl sweep: --specimen-cache " << o.specimen_cache << ": " << e.what() << '\n';
    return kExitBadRequest;
  }
  int failed = 0;
  for (std::size_t k = 0; k < tests.size(); ++k) {
    const std::string folder = folder_name(k, tests[k].label);
    std::cerr << "vgl sweep: test " << k + 1 << "/" << tests.size() << ": " << tests[k].label << '\n';
    const int code = run_body(tests[k].request, (out / folder).string(), o.threads, true, {}, *cache);
    if (code != kExitDone) ++failed;
    nlohmann::json row = {{"index", k}, {"label", tests[k].label}, {"values", tests[k].values}, {"folder", folder}};
    std::ifstream in(out / folder / "result.json");
    const auto result = nlohmann::json::parse(in, nullptr, false);
    if (result.is_object()) {
      row["status"] = result.value("status", "unknown");
      row["summary"] = result.value("summary", nlohmann::json());
    }
    index["tests"].push_back(row);
  }
  std::ofstream(out / "sweep.json") << index.dump(2) << '\n';
  std::cerr << "vgl sweep: results in " << out.string() << " (sweep.json lists them)\n";
  return failed ? kExitFailed : kExitDone;
}

int sweep(const SweepOptions& o) {
  nlohmann::json body;
  {
    std::ifstream in(o.spec, std::ios::binary);
    if (!in) {
      std::cerr << "vgl sweep: cannot read " << o.spec << '\n';
      return kExitBadRequest;
    }
    body = nlohmann::json::parse(in, nullptr, false);
    if (body.is_discarded()) {
      std::cerr << "vgl sweep: " << o.spec << " is not JSON\n";
      return kExitBadRequest;
    }
  }
  const nlohmann::json request = lab::request_in(body);
  std::vector<lab::SweepAxis> axes;
  std::vector<lab::SweepTest> tests;
  try {
    for (const auto& v : o.vary) axes.push_back(lab::parse_vary(v));
    tests = lab::expand_sweep(request, axes);
  } catch (const lab::SweepError& e) {
    std::cerr << "vgl sweep: " << e.what() << '\n';
    return kExitBadRequest;
  }
  // Every test is checked before anything runs or is written.
  for (std::size_t k = 0; k < tests.size(); ++k) {
    const auto parsed = lab::parse_request(tests[k].request);
    if (!parsed.ok()) {
      for (const auto& e : parsed.errors)
        std::cerr << "vgl sweep: test " << k << " (" << tests[k].label << "): " << e.path << ": " << e.message << '\n';
      return kExitBadRequest;
    }
    if (parsed.tests.size() != 1) {
      std::cerr << "vgl sweep: test " << k << " is a series of " << parsed.tests.size()
                << "; vary test.confining_pressure_pa instead of giving a list\n";
      return kExitBadRequest;
    }
  }
  if (!o.specimen_cache.empty() && o.out.empty() && o.slurm_array.empty()) {  // a server keeps its own
    std::cerr << "vgl sweep: --specimen-cache is for a sweep run here (--out DIR) or as a job array (--slurm-array "
                 "DIR)\n";
    return kExitBadRequest;
  }
  if (o.dry_run) {
    for (const auto& t : tests) std::cout << t.request.dump() << '\n';
    return kExitDone;
  }
  if (!o.slurm_array.empty()) return write_slurm_array(o, tests, axes);
  if (!o.server.empty()) {
    std::string token;
    if (!o.token_file.empty()) {
      std::ifstream in(o.token_file);
      std::getline(in, token);
    }
    nlohmann::json payload = {{"request", request}, {"vary", nlohmann::json::array()}};
    for (const auto& a : axes) payload["vary"].push_back(lab::to_json(a));
    try {
      const auto [status, reply] = http_post(o.server, "/api/sweeps", payload.dump(), token);
      std::cout << reply << '\n';
      if (status >= 200 && status < 300) return kExitDone;
      std::cerr << "vgl sweep: the server answered " << status << '\n';
      return status >= 400 && status < 500 ? kExitBadRequest : kExitFailed;
    } catch (const std::exception& e) {
      std::cerr << "vgl sweep: cannot reach " << o.server << ": " << e.what() << '\n';
      return kExitFailed;
    }
  }
  if (o.out.empty()) {
    std::cerr << "vgl sweep: say where the tests go: --out DIR (here), --server URL, --slurm-array DIR, or "
                 "--dry-run\n";
    return kExitBadRequest;
  }
  return run_locally(o, tests, axes);
}

}  // namespace

void add_sweep_command(CLI::App& app, int& exit_code) {
  auto o = std::make_shared<SweepOptions>();
  auto* cmd = app.add_subcommand("sweep", "Run a parameter sweep: the product of the values of some request fields");
  cmd->add_option("spec", o->spec, "Request JSON file (or a preset file)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--vary", o->vary, "FIELD=start:stop:count or FIELD=a,b,c (repeat for a product)")->required();
  cmd->add_flag("--dry-run", o->dry_run, "Print the expanded requests as JSON lines; run nothing");
  cmd->add_option("--out", o->out, "Run here, one folder per test, and a sweep.json table");
  cmd->add_option("--server", o->server, "Submit to a vgl server (http://HOST:PORT) as one sweep");
  cmd->add_option("--token-file", o->token_file, "Bearer token for --server");
  cmd->add_option("--slurm-array", o->slurm_array, "Write a Slurm job array (requests, script) into this folder");
  cmd->add_option("--slurm-partition", o->slurm_partition, "Partition for the job array");
  cmd->add_option("--slurm-account", o->slurm_account, "Account for the job array");
  cmd->add_option("--slurm-time-limit", o->slurm_time_limit_min, "Time limit of each array task, minutes")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--threads", o->threads, "Engine threads per test")->check(CLI::Range(1, 256))->capture_default_str();
  cmd->add_option("--specimen-cache", o->specimen_cache,
                  "With --out: a folder that keeps the tests' prepared specimens (without it, in memory, shared by "
                  "this sweep's tests); with --slurm-array, the folder the array's tasks share (default DIR/specimens, "
                  "on a file system the nodes share)");
  cmd->callback([o, &exit_code] { exit_code = sweep(*o); });
}

}  // namespace vgl::cli
