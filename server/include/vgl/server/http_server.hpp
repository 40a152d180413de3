#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

namespace vgl::server {

struct ServerOptions {
  std::string host = "127.0.0.1";
  std::uint16_t port = 8080;  // 0 picks a free port
  std::string db_path = "var/vgl.sqlite";
  std::string web_root = "web";
  int workers = 2;
  std::string token_file;
};

// Runs the lab service until stop() or SIGINT/SIGTERM. on_listening gets the bound port.
class HttpServer {
 public:
  explicit HttpServer(ServerOptions options);
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  void run(const std::function<void(std::uint16_t port)>& on_listening = {});
  void stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vgl::server
