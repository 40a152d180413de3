// The vgl program as a user meets it: exit codes (0 done, 1 failed, 2 bad usage or request),
// a clear error for an --out that is a file, and no progress bar where no terminal watches.
#include <fcntl.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include <csignal>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

#include "support/run_command.hpp"

namespace fs = std::filesystem;
using vgl::test::run_command;

namespace {

const std::string vgl_bin = VGL_BINARY;
const std::string quick = std::string(VGL_SOURCE_DIR) + "/presets/quick.json";

int exit_code(int status) { return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status); }

fs::path fresh_dir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("vgl-test-cli-" + name + "-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

}  // namespace

TEST_CASE("vgl --help documents the exit codes", "[cli]") {
  int status = -1;
  const auto out = run_command(vgl_bin + " --help", status);
  CHECK(exit_code(status) == 0);
  CHECK(out.find("Exit codes") != std::string::npos);
  CHECK(out.find("0  done") != std::string::npos);
  CHECK(out.find("1  a test failed") != std::string::npos);
  CHECK(out.find("2  bad usage") != std::string::npos);
}

TEST_CASE("bad usage exits with 2", "[cli]") {
  int status = -1;
  run_command(vgl_bin + " run --no-such-flag 2>&1", status);
  CHECK(exit_code(status) == 2);
  run_command(vgl_bin + " 2>&1", status);
  CHECK(exit_code(status) == 2);
  run_command(vgl_bin + " run /no/such/request.json --out /tmp/x 2>&1", status);
  CHECK(exit_code(status) == 2);
}

TEST_CASE("a refused request exits with 2 from vgl validate and vgl run", "[cli]") {
  const auto dir = fresh_dir("bad");
  std::ofstream(dir / "bad.json") << R"({"specimen": {"porosity": 2}})";
  int status = -1;
  const auto out = run_command(vgl_bin + " validate " + (dir / "bad.json").string() + " 2>&1", status);
  CHECK(exit_code(status) == 2);
  CHECK(out.find("specimen.porosity") != std::string::npos);
  run_command(vgl_bin + " run " + (dir / "bad.json").string() + " --out " + (dir / "out").string() + " 2>&1", status);
  CHECK(exit_code(status) == 2);
  CHECK_FALSE(fs::exists(dir / "out"));
  fs::remove_all(dir);
}

TEST_CASE("vgl run --out naming a file is a clear error, not a crash", "[cli]") {
  const auto dir = fresh_dir("outfile");
  std::ofstream(dir / "a-file") << "keep me";
  int status = -1;
  const auto out = run_command(vgl_bin + " run " + quick + " --out " + (dir / "a-file").string() + " 2>&1", status);
  CHECK(exit_code(status) == 2);
  CHECK(out.find("--out") != std::string::npos);
  CHECK(out.find("not a folder") != std::string::npos);
  std::ifstream kept(dir / "a-file");
  std::string text((std::istreambuf_iterator<char>(kept)), {});
  CHECK(text == "keep me");
  fs::remove_all(dir);
}

TEST_CASE("vgl run off a terminal draws no progress bar, and exits 0 when done", "[cli]") {
  const auto dir = fresh_dir("run");
  int status = -1;
  // stderr into the pipe: a progress bar would show as carriage returns.
  const auto out = run_command(vgl_bin + " run " + quick + " --out " + (dir / "out").string() + " 2>&1", status);
  CHECK(exit_code(status) == 0);
  CHECK(out.find('\r') == std::string::npos);
  std::ifstream in(dir / "out" / "result.json");
  REQUIRE(in);
  const auto result = nlohmann::json::parse(in);
  CHECK(result.at("status") == "done");
  fs::remove_all(dir);
}

TEST_CASE("vgl validate --estimate carries the speed probe's factor; VGL_ESTIMATE_PROBE=off sets it to 1", "[cli]") {
  int status = -1;
  const auto probed = nlohmann::json::parse(run_command(vgl_bin + " validate " + quick + " --estimate 2>/dev/null", status));
  REQUIRE(exit_code(status) == 0);
  const double factor = probed.at("machine_factor").get<double>();
  CHECK(factor >= 0.25);
  CHECK(factor <= 4);
  const auto off = nlohmann::json::parse(
      run_command("VGL_ESTIMATE_PROBE=off " + vgl_bin + " validate " + quick + " --estimate 2>/dev/null", status));
  REQUIRE(exit_code(status) == 0);
  CHECK(off.at("machine_factor").get<double>() == 1.0);
  // The estimate's seconds are the tables' times the factor; the steps do not depend on it.
  CHECK(probed.at("steps") == off.at("steps"));
  CHECK(probed.at("seconds").get<double>() == Approx(factor * off.at("seconds").get<double>()).epsilon(1e-9));
}

TEST_CASE("vgl run chooses how its threads wait: the caller's policy, else passive where another vgl spins", "[cli]") {
  const auto dir = fresh_dir("wait");
  const auto policy = [&](const std::string& env, int threads) {
    int status = -1;
    run_command(env + " " + vgl_bin + " run " + quick + " --quiet --threads " + std::to_string(threads) + " --out " +
                    (dir / "out").string() + " 2>&1",
                status);
    REQUIRE(exit_code(status) == 0);
    std::ifstream in(dir / "out" / "result.json");
    return nlohmann::json::parse(in).at("cost").at("wait_policy").get<std::string>();
  };
  CHECK(policy("", 1) == "passive");  // one thread never spins
  CHECK(policy("OMP_WAIT_POLICY=active", 2) == "active");
  CHECK(policy("GOMP_SPINCOUNT=77", 2) == "spin 77");
  // Another vgl spinning (it holds the lock): this one waits passively, whatever the load.
  const int fd = ::open("/tmp/vgl-spinning-waits.lock", O_CREAT | O_RDWR, 0666);
  REQUIRE(fd >= 0);
  REQUIRE(::flock(fd, LOCK_EX) == 0);
  CHECK(policy("", 2) == "passive");
  ::close(fd);
  fs::remove_all(dir);
}

TEST_CASE("two vgl run processes on one --specimen-cache prepare the specimen once: the other waits and restores it",
          "[cli]") {
  const auto dir = fresh_dir("shared-cache");
  const std::string cache = (dir / "specimens").string();
  const auto run = [&](const std::string& out) {
    return vgl_bin + " run " + quick + " --quiet --threads 1 --specimen-cache " + cache + " --out " +
           (dir / out).string();
  };
  int status = -1;
  // Started together: quick's preparation (four trials) outlasts the second's start. The
  // status is the worse of the two runs'.
  std::string both = "(";
  both += run("a");
  both += " & a=$!; ";
  both += run("b");
  both += " & b=$!; wait $a; ra=$?; wait $b; rb=$?; exit $((ra > rb ? ra : rb))) 2>&1";
  run_command(both, status);
  REQUIRE(exit_code(status) == 0);
  const auto result = [&](const std::string& out) {
    std::ifstream in(dir / out / "result.json");
    return nlohmann::json::parse(in);
  };
  const auto a = result("a"), b = result("b");
  REQUIRE(a.at("status") == "done");
  REQUIRE(b.at("status") == "done");
  const bool reused_a = a.at("summary").at("state").at("reused"), reused_b = b.at("summary").at("state").at("reused");
  CHECK(reused_a != reused_b);
  CHECK(a.at("summary").at("state").at("porosity") == b.at("summary").at("state").at("porosity"));
  CHECK((reused_a ? a : b).at("cost").at("phases").at("preparation").at("steps") == 0);
  fs::remove_all(dir);
}

TEST_CASE("a vgl run killed while it prepares a shared specimen holds nobody up: the one waiting prepares it", "[cli]") {
  const auto dir = fresh_dir("killed-holder");
  const fs::path cache = dir / "specimens";
  // A preparation of several seconds (20,000 grains), so that the holder is killed in the middle.
  auto request = nlohmann::json::parse(std::ifstream(quick)).at("request");
  request["specimen"]["particles"] = 20000;
  request["test"]["loading"]["max_axial_strain"] = 0.002;
  const fs::path spec = dir / "spec.json";
  std::ofstream(spec) << request.dump();
  const auto start = [&](const std::string& out) {
    int status = -1;
    const auto pid = run_command(vgl_bin + " run " + spec.string() + " --quiet --threads 1 --specimen-cache " +
                                     cache.string() + " --out " + (dir / out).string() + " >/dev/null 2>&1 & echo $!",
                                 status);
    return static_cast<pid_t>(std::stol(pid));
  };
  // Whether some process holds a lock file in the cache (an flock this test cannot take).
  const auto lock_held = [&] {
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(cache, ec)) {
      if (e.path().extension() != ".lock") continue;
      const int fd = ::open(e.path().c_str(), O_RDONLY);
      if (fd < 0) continue;
      const bool held = ::flock(fd, LOCK_EX | LOCK_NB) != 0;
      ::close(fd);
      if (held) return true;
    }
    return false;
  };
  const pid_t holder = start("a");
  bool held = false;
  for (int k = 0; k < 600 && !(held = lock_held()); ++k) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  REQUIRE(held);
  const pid_t waiter = start("b");
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));  // it finds the claim taken, and waits
  REQUIRE(lock_held());                                           // the holder is still preparing
  ::kill(holder, SIGKILL);
  // The kernel drops the holder's lock: the waiter prepares the specimen and finishes (its
  // result.json is written whole at the end).
  const fs::path result = dir / "b" / "result.json";
  nlohmann::json b;
  for (int k = 0; k < 1200 && b.is_null(); ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    std::ifstream in(result);
    if (in) b = nlohmann::json::parse(in, nullptr, false);
    if (b.is_discarded() || (b.is_object() && !b.contains("status"))) b = nullptr;
  }
  if (b.is_null()) ::kill(waiter, SIGKILL);
  REQUIRE(b.is_object());
  CHECK(b.at("status") == "done");
  CHECK(b.at("summary").at("state").at("reused") == false);
  CHECK(b.at("cost").at("phases").at("preparation").at("steps").get<double>() > 0);
  CHECK_FALSE(fs::exists(dir / "a" / "result.json"));  // the holder never finished
  fs::remove_all(dir);
}
