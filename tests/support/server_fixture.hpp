#pragma once
// Helpers for the server suites: a temp folder, the service in-process or as a child
// process (build/bin/vgl serve --port 0), an HTTP client with headers, raw sockets and an
// SSE reader. Every wait is bounded in time.
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <nlohmann/json.hpp>
#include <utility>  // Boost 1.74 asio uses std::exchange without including it

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <future>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "vgl/server/http_server.hpp"
#include "vgl/server/log.hpp"

namespace vgl::test {

namespace http = boost::beast::http;
using Clock = std::chrono::steady_clock;

struct TempDir {
  std::filesystem::path path;
  TempDir() {
    std::string tmpl = (std::filesystem::temp_directory_path() / "vgl-test-XXXXXX").string();
    if (!mkdtemp(tmpl.data())) throw std::runtime_error("mkdtemp failed");
    path = tmpl;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  std::string file(const std::string& name) const { return (path / name).string(); }
};

struct Reply {
  int status = 0;
  std::string body;
  std::map<std::string, std::string> headers;
  nlohmann::json json() const { return nlohmann::json::parse(body, nullptr, false); }
};

inline Reply request(std::uint16_t port, http::verb verb, const std::string& target, const std::string& body = {},
                     const std::string& content_type = "application/json",
                     const std::map<std::string, std::string>& headers = {}) {
  namespace beast = boost::beast;
  boost::asio::io_context io;
  beast::tcp_stream stream(io);
  stream.expires_after(std::chrono::seconds(20));
  stream.connect(boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), port));
  http::request<http::string_body> req{verb, target, 11};
  req.set(http::field::host, "127.0.0.1");
  for (const auto& [k, v] : headers) req.set(k, v);
  if (!body.empty() || verb == http::verb::post) {
    if (!content_type.empty()) req.set(http::field::content_type, content_type);
    req.body() = body;
  }
  req.prepare_payload();
  beast::error_code write_error;  // the server may answer (413) before the whole body is sent
  http::write(stream, req, write_error);
  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.body_limit(64 << 20);
  parser.skip(verb == http::verb::head);  // a HEAD answer has Content-Length but no body
  http::read(stream, buffer, parser);
  auto res = parser.release();
  Reply reply{static_cast<int>(res.result_int()), res.body(), {}};
  for (const auto& f : res) reply.headers[std::string(f.name_string())] = std::string(f.value());
  beast::error_code ec;
  stream.socket().shutdown(boost::asio::ip::tcp::socket::shutdown_both, ec);
  return reply;
}

inline Reply get(std::uint16_t port, const std::string& target) { return request(port, http::verb::get, target); }

// GET /api/metrics, the JSON view (the default is Prometheus text).
inline nlohmann::json metrics(std::uint16_t port) {
  return request(port, http::verb::get, "/api/metrics", "", "", {{"Accept", "application/json"}}).json();
}

// Sends bytes as they are and returns whatever comes back until the server closes (or 5 s).
inline std::string raw_exchange(std::uint16_t port, const std::string& bytes) {
  boost::asio::io_context io;
  boost::asio::ip::tcp::socket socket(io);
  socket.connect({boost::asio::ip::make_address("127.0.0.1"), port});
  timeval tv{5, 0};
  setsockopt(socket.native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  boost::system::error_code ec;
  boost::asio::write(socket, boost::asio::buffer(bytes), ec);
  socket.shutdown(boost::asio::ip::tcp::socket::shutdown_send, ec);
  std::string out;
  std::array<char, 4096> buf{};
  const auto deadline = Clock::now() + std::chrono::seconds(5);
  while (Clock::now() < deadline) {
    const auto n = socket.read_some(boost::asio::buffer(buf), ec);
    if (ec) break;
    out.append(buf.data(), n);
  }
  return out;
}

// An /api/events stream read with a deadline.
class EventReader {
 public:
  // extra_headers: whole header lines, each ending in \r\n (a reconnect's Last-Event-ID).
  explicit EventReader(std::uint16_t port, const std::string& target = "/api/events",
                       const std::string& extra_headers = "")
      : socket_(io_) {
    socket_.connect({boost::asio::ip::make_address("127.0.0.1"), port});
    timeval tv{0, 200000};
    setsockopt(socket_.native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    const std::string req = "GET " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\nAccept: text/event-stream\r\n" + extra_headers + "\r\n";
    boost::asio::write(socket_, boost::asio::buffer(req));
  }
  struct Event {
    std::string name;
    nlohmann::json data;
    std::string id;  // the SSE id line; empty where the frame has none
  };
  // The next event, or nothing by the deadline.
  std::optional<Event> next(Clock::time_point deadline) {
    for (;;) {
      if (auto e = pop()) return e;
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
      if (left <= 0) return std::nullopt;
      // asio's blocking read ignores SO_RCVTIMEO (it polls without a timeout): wait here.
      pollfd p{socket_.native_handle(), POLLIN, 0};
      if (poll(&p, 1, static_cast<int>(std::min<long long>(left, 200))) <= 0) continue;
      std::array<char, 4096> buf{};
      boost::system::error_code ec;
      const auto n = socket_.read_some(boost::asio::buffer(buf), ec);
      if (ec == boost::asio::error::would_block || ec == boost::asio::error::try_again) continue;
      if (ec) return std::nullopt;
      pending_.append(buf.data(), n);
    }
  }
  std::string header() const { return header_; }

 private:
  std::optional<Event> pop() {
    if (header_.empty()) {
      const auto end = pending_.find("\r\n\r\n");
      if (end == std::string::npos) return std::nullopt;
      header_ = pending_.substr(0, end);
      pending_.erase(0, end + 4);
    }
    for (;;) {
      const auto end = pending_.find("\n\n");
      if (end == std::string::npos) return std::nullopt;
      const std::string frame = pending_.substr(0, end);
      pending_.erase(0, end + 2);
      Event e;
      std::size_t pos = 0;
      while (pos < frame.size()) {
        const auto eol = std::min(frame.find('\n', pos), frame.size());
        const std::string line = frame.substr(pos, eol - pos);
        if (line.rfind("event: ", 0) == 0) e.name = line.substr(7);
        if (line.rfind("id: ", 0) == 0) e.id = line.substr(4);
        if (line.rfind("data: ", 0) == 0) e.data = nlohmann::json::parse(line.substr(6), nullptr, false);
        pos = eol + 1;
      }
      if (!e.name.empty()) return e;  // comments (": ping") carry no event
    }
  }
  boost::asio::io_context io_;
  boost::asio::ip::tcp::socket socket_;
  std::string pending_, header_;
};

// The service on a free loopback port in this process.
class InProcessServer {
 public:
  explicit InProcessServer(server::ServerOptions options) : server_(prepare(std::move(options))) {
    std::promise<std::uint16_t> bound;
    auto future = bound.get_future();
    thread_ = std::thread([this, &bound] { server_.run([&](std::uint16_t p) { bound.set_value(p); }); });
    if (future.wait_for(std::chrono::seconds(10)) != std::future_status::ready)
      throw std::runtime_error("server did not start");
    port = future.get();
  }
  ~InProcessServer() {
    server_.stop();
    thread_.join();
  }
  std::uint16_t port = 0;

 private:
  static server::ServerOptions prepare(server::ServerOptions o) {
    o.port = 0;
    o.host = "127.0.0.1";
    return o;
  }
  // Request log lines only when a suite asks (VGL_TEST_LOG=info); warnings and errors always.
  static bool quiet() {
    const char* level = std::getenv("VGL_TEST_LOG");
    server::set_log_level(server::parse_log_level(level ? level : "warn").value_or(server::LogLevel::warn));
    return true;
  }
  bool quiet_ = quiet();
  server::HttpServer server_;
  std::thread thread_;
};

// build/bin/vgl serve as a child process; the port is read from its "listening on" line.
class ChildServer {
 public:
  ChildServer(const std::string& binary, std::vector<std::string> args) {
    int fds[2];
    if (pipe(fds) != 0) throw std::runtime_error("pipe failed");
    pid_ = fork();
    if (pid_ == 0) {
      dup2(fds[1], STDERR_FILENO);
      close(fds[0]);
      close(fds[1]);
      std::vector<std::string> all{binary, "serve", "--host", "127.0.0.1", "--port", "0"};
      all.insert(all.end(), args.begin(), args.end());
      std::vector<char*> argv;
      for (auto& a : all) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(binary.c_str(), argv.data());
      _exit(127);
    }
    close(fds[1]);
    err_ = fds[0];
    std::string text;
    const auto deadline = Clock::now() + std::chrono::seconds(15);
    const std::string marker = "listening on http://127.0.0.1:";
    while (Clock::now() < deadline) {
      pollfd p{err_, POLLIN, 0};
      if (poll(&p, 1, 100) <= 0) continue;
      char buf[256];
      const auto n = read(err_, buf, sizeof buf);
      if (n <= 0) break;
      text.append(buf, static_cast<std::size_t>(n));
      const auto at = text.find(marker);
      if (at != std::string::npos && text.find('\n', at) != std::string::npos) {
        port = static_cast<std::uint16_t>(std::stoi(text.substr(at + marker.size())));
        return;
      }
    }
    kill_now(SIGKILL);
    throw std::runtime_error("vgl serve did not start: " + text);
  }
  ~ChildServer() {
    if (pid_ > 0) kill_now(SIGKILL);
    if (err_ >= 0) close(err_);
  }
  // Sends the signal and waits (at most 20 s) for the exit; returns the wait status.
  int kill_now(int signal) {
    if (pid_ <= 0) return -1;
    ::kill(pid_, signal);
    int status = -1;
    const auto deadline = Clock::now() + std::chrono::seconds(20);
    while (Clock::now() < deadline) {
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        return status;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    ::kill(pid_, SIGKILL);
    waitpid(pid_, &status, 0);
    pid_ = -1;
    return -2;  // did not exit in time
  }
  std::uint16_t port = 0;

 private:
  pid_t pid_ = -1;
  int err_ = -1;
};

// Polls GET /api/tests/{id} until pred(json) or the timeout; returns the last view.
template <typename Pred>
nlohmann::json wait_for_test(std::uint16_t port, std::int64_t id, Pred pred, std::chrono::milliseconds timeout,
                             std::chrono::milliseconds every = std::chrono::milliseconds(20)) {
  const auto deadline = Clock::now() + timeout;
  nlohmann::json view;
  while (Clock::now() < deadline) {
    view = get(port, "/api/tests/" + std::to_string(id)).json();
    if (pred(view)) return view;
    std::this_thread::sleep_for(every);
  }
  return view;
}

inline std::string read_text(const std::string& path) {
  std::ifstream in(path);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

}  // namespace vgl::test
