#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include <array>
#include <cstdio>
#include <future>
#include <thread>

#include "support/run_command.hpp"
#include "support/server_fixture.hpp"
#include "vgl/server/http_server.hpp"
#include "vgl/version.hpp"

using vgl::test::run_command;

TEST_CASE("vgl --version prints the project version", "[cli]") {
  int status = -1;
  const auto out = run_command(std::string(VGL_BINARY) + " --version", status);
  CHECK(status == 0);
  CHECK(out.find(std::string("vgl ") + vgl::kVersion) != std::string::npos);
}

TEST_CASE("vgl render without a result folder, or on a folder that is not one, fails saying why", "[cli]") {
  int status = 0;
  auto out = run_command(std::string(VGL_BINARY) + " render 2>&1", status);
  CHECK(status != 0);
  CHECK(out.find("result") != std::string::npos);
  out = run_command(std::string(VGL_BINARY) + " render / -o /dev/null 2>&1", status);
  CHECK(status != 0);
  CHECK(out.find("no result.json") != std::string::npos);
}

TEST_CASE("vgl without a subcommand fails with usage", "[cli]") {
  int status = 0;
  run_command(std::string(VGL_BINARY) + " 2>&1", status);
  CHECK(status != 0);
}

TEST_CASE("the service answers /api/health on a loopback port", "[server]") {
  vgl::server::ServerOptions opts;
  opts.port = 0;
  opts.db_path = ":memory:";
  vgl::server::HttpServer server(opts);
  std::promise<std::uint16_t> bound;
  std::thread thread([&] { server.run([&](std::uint16_t p) { bound.set_value(p); }); });
  const auto port = bound.get_future().get();

  const auto reply = vgl::test::request(port, boost::beast::http::verb::get, "/api/health");
  CHECK(reply.status == 200);
  const auto json = nlohmann::json::parse(reply.body);
  CHECK(json.at("status") == "ok");
  CHECK(json.at("version") == vgl::kVersion);

  const auto missing = vgl::test::request(port, boost::beast::http::verb::get, "/api/nothing-here");
  CHECK(missing.status == 404);

  server.stop();
  thread.join();
}
