#include "vgl/server/http_server.hpp"

#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <utility>  // Boost 1.74 asio uses std::exchange without including it

#include <charconv>
#include <deque>
#include <fstream>
#include <iostream>
#include <optional>

#include "vgl/lab/presets.hpp"
#include "vgl/lab/run.hpp"
#include "vgl/lab/specimen.hpp"
#include "vgl/server/handlers.hpp"
#include "vgl/server/router.hpp"
#include "vgl/server/slurm_executor.hpp"

namespace vgl::server {

namespace asio = boost::asio;
namespace beast = boost::beast;
using tcp = asio::ip::tcp;

namespace {

constexpr auto kIdleTimeout = std::chrono::seconds(30);
constexpr auto kHeartbeat = std::chrono::seconds(15);
constexpr std::size_t kMaxLingerBytes = 16 << 20;
constexpr std::size_t kMaxPendingFrames = 4096;  // a client this far behind is dropped

// One /api/events stream: the header, then frames as the hub delivers them, a comment line
// every kHeartbeat so that proxies keep it open and a closed client is noticed.
class EventStream : public EventSubscriber, public std::enable_shared_from_this<EventStream> {
 public:
  EventStream(beast::tcp_stream stream, std::optional<std::int64_t> only_test)
      : stream_(std::move(stream)), timer_(stream_.get_executor()), only_test_(only_test) {}

  // last_event_id: the client's Last-Event-ID (a reconnect): the stored events after it and the
  // running tests' progress go first. Subscribing before reading the store loses nothing; live
  // frames run after start() on this executor, and those already replayed are dropped.
  void start(EventHub& hub, Store& store, std::optional<std::int64_t> last_event_id) {
    stream_.expires_never();
    hub.subscribe(weak_from_this());
    queue_.push_back(std::make_shared<const std::string>(
        "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-cache\r\n"
        "Connection: close\r\nX-Accel-Buffering: no\r\n\r\n: vgl events\n\n"));
    if (last_event_id) {
      for (const auto& e : store.events_after(*last_event_id, only_test_)) {
        queue_.push_back(std::make_shared<const std::string>(sse_frame(static_cast<std::uint64_t>(e.row), e.kind, e.data)));
        replayed_through_ = e.row;
      }
      for (const auto& p : store.running_progress())
        if (!only_test_ || p["id"] == *only_test_)
          queue_.push_back(std::make_shared<const std::string>(sse_frame(0, "progress", p)));
    }
    write_next();
    watch_close();
    heartbeat();
  }

  void deliver(std::int64_t test_id, std::int64_t event_id, std::shared_ptr<const std::string> frame) override {
    if (only_test_ && *only_test_ != test_id) return;
    asio::post(stream_.get_executor(), [self = shared_from_this(), event_id, frame = std::move(frame)] {
      if (self->closed_ || (event_id > 0 && event_id <= self->replayed_through_)) return;
      if (self->queue_.size() >= kMaxPendingFrames) return self->close();
      self->queue_.push_back(frame);
      if (self->queue_.size() == 1) self->write_next();
    });
  }

 private:
  void write_next() {
    asio::async_write(stream_.socket(), asio::buffer(*queue_.front()),
                      [self = shared_from_this()](beast::error_code ec, std::size_t) {
                        if (ec) return self->close();
                        self->queue_.pop_front();
                        if (!self->queue_.empty()) self->write_next();
                      });
  }
  // The client sends nothing more; a completed read means it closed (or misbehaves).
  void watch_close() {
    stream_.socket().async_read_some(asio::buffer(scratch_),
                                     [self = shared_from_this()](beast::error_code ec, std::size_t) {
                                       if (ec) return self->close();
                                       self->watch_close();
                                     });
  }
  void heartbeat() {
    timer_.expires_after(kHeartbeat);
    timer_.async_wait([self = shared_from_this()](beast::error_code ec) {
      if (ec || self->closed_) return;
      static const auto ping = std::make_shared<const std::string>(": ping\n\n");
      self->queue_.push_back(ping);
      if (self->queue_.size() == 1) self->write_next();
      self->heartbeat();
    });
  }
  void close() {
    if (closed_) return;
    closed_ = true;
    beast::error_code ec;
    timer_.cancel();
    stream_.socket().shutdown(tcp::socket::shutdown_both, ec);
    stream_.socket().close(ec);
  }

  beast::tcp_stream stream_;
  asio::steady_timer timer_;
  std::optional<std::int64_t> only_test_;
  std::int64_t replayed_through_ = 0;
  std::deque<std::shared_ptr<const std::string>> queue_;
  std::array<char, 256> scratch_{};
  bool closed_ = false;
};

struct Shared {
  const ServerOptions& options;
  Router& router;
  EventHub& hub;
  asio::thread_pool& handlers;
  Store& store;
};

// One connection: read a request (bounded header and body), hand it to the handler pool,
// write the answer on the I/O thread, repeat while keep-alive.
class Session : public std::enable_shared_from_this<Session> {
 public:
  Session(tcp::socket socket, Shared shared) : stream_(std::move(socket)), shared_(shared) {}
  void start() { read(); }

 private:
  void read() {
    parser_.emplace();
    parser_->header_limit(static_cast<std::uint32_t>(shared_.options.max_header_bytes));
    parser_->body_limit(shared_.options.max_body_bytes);
    stream_.expires_after(kIdleTimeout);
    http::async_read(stream_, buffer_, *parser_, [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) return self->on_read_error(ec);
      self->dispatch();
    });
  }

  void on_read_error(beast::error_code ec) {
    if (ec == http::error::end_of_stream || ec == beast::error::timeout || ec == asio::error::operation_aborted ||
        ec == asio::error::connection_reset || ec == asio::error::eof)
      return close();
    // Malformed or oversized: answer once, then close (the stream position is unknown).
    Request dummy;
    dummy.version(11);
    http::status st = http::status::bad_request;
    std::string message = "malformed HTTP request: " + ec.message();
    if (ec == http::error::body_limit) {
      st = http::status::payload_too_large;
      message = "the body exceeds " + std::to_string(shared_.options.max_body_bytes) + " bytes";
    } else if (ec == http::error::header_limit) {
      st = http::status::request_header_fields_too_large;
      message = "the header exceeds " + std::to_string(shared_.options.max_header_bytes) + " bytes";
    }
    auto res = error_response(dummy, st, message, st == http::status::payload_too_large ? "body" : "");
    res.keep_alive(false);
    lingering_ = true;
    write(std::make_shared<Response>(std::move(res)));
  }

  // After an error answer the client may still be sending (an oversized body): read and drop
  // its bytes for a while, so that closing does not reset the connection before it has read
  // the answer.
  void linger(std::size_t dropped = 0) {
    if (dropped == 0) {
      beast::error_code ec;
      stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
      stream_.expires_after(std::chrono::seconds(2));
    }
    if (dropped > kMaxLingerBytes) return;
    stream_.async_read_some(asio::buffer(discard_),
                            [self = shared_from_this(), dropped](beast::error_code ec, std::size_t n) {
                              if (!ec) self->linger(dropped + n);
                            });
  }

  void dispatch() {
    auto request = std::make_shared<Request>(parser_->release());
    const std::string_view target(request->target().data(), request->target().size());
    const auto path = target.substr(0, target.find('?'));
    if (request->method() == http::verb::get && path == "/api/events") return start_events(*request);
    // Handlers may touch the store; keep them off the I/O thread.
    asio::post(shared_.handlers, [self = shared_from_this(), request] {
      auto res = std::make_shared<Response>(self->shared_.router.handle(*request));
      asio::post(self->stream_.get_executor(), [self, res] { self->write(res); });
    });
  }

  void start_events(const Request& req) {
    std::optional<std::int64_t> only;
    const std::string_view target(req.target().data(), req.target().size());
    if (const auto q = target.find("?test="); q != std::string_view::npos) {
      const auto text = target.substr(q + 6);
      std::int64_t id = 0;
      const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), id);
      if (ec != std::errc() || end != text.data() + text.size() || id < 1) {
        auto res = error_response(req, http::status::bad_request, "test must be a positive test id", "test");
        res.keep_alive(false);
        return write(std::make_shared<Response>(std::move(res)));
      }
      only = id;
    }
    std::optional<std::int64_t> last_event_id;
    if (const auto h = req.find("Last-Event-ID"); h != req.end()) {
      const std::string_view text(h->value().data(), h->value().size());
      std::int64_t n = 0;
      const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), n);
      if (ec == std::errc() && end == text.data() + text.size() && n >= 0) last_event_id = n;
    }
    std::make_shared<EventStream>(std::move(stream_), only)->start(shared_.hub, shared_.store, last_event_id);
  }

  void write(std::shared_ptr<Response> res) {
    http::async_write(stream_, *res, [self = shared_from_this(), res](beast::error_code ec, std::size_t) {
      if (!ec && self->lingering_) return self->linger();
      if (ec || !res->keep_alive()) return self->close();
      self->read();
    });
  }

  void close() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
  }

  beast::tcp_stream stream_;
  Shared shared_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  bool lingering_ = false;
  std::array<char, 16 << 10> discard_{};
};

std::string read_token(const std::string& file) {
  std::ifstream in(file);
  if (!in) throw std::runtime_error("cannot read the token file " + file);
  std::string token((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  while (!token.empty() && std::isspace(static_cast<unsigned char>(token.back()))) token.pop_back();
  while (!token.empty() && std::isspace(static_cast<unsigned char>(token.front()))) token.erase(token.begin());
  if (token.empty()) throw std::runtime_error("the token file " + file + " is empty");
  return token;
}

}  // namespace

// specimens: the prepared-specimen cache the local workers share (a Slurm job prepares its own).
std::unique_ptr<Executor> make_executor(const ServerOptions& options, Store& store, EventHub& hub,
                                        lab::SpecimenCache& specimens) {
  if (options.executor == "slurm") {
    SlurmOptions slurm = options.slurm;
    slurm.engine_threads = options.engine_threads;
    return std::make_unique<SlurmExecutor>(store, hub, std::move(slurm));
  }
  if (options.executor != "local")
    throw std::invalid_argument("--executor must be local or slurm, got '" + options.executor + "'");
  RunFunction run = options.run;
  if (!run)
    run = [&specimens](const lab::TestRequest& r, lab::TestSink& s, int threads) {
      return lab::run_triaxial_reusing(r, s, threads, &specimens);
    };
  return std::make_unique<JobQueue>(store, hub, options.workers, std::move(run), options.engine_threads);
}

struct HttpServer::Impl {
  ServerOptions options;
  Store store;
  EventHub hub;
  lab::SpecimenCache specimens;  // prepared specimens, beside the store (memory only for ":memory:")
  std::unique_ptr<Executor> queue;
  ApiContext context;
  Router router;
  asio::io_context io{1};
  asio::thread_pool handlers;
  tcp::acceptor acceptor{io};
  asio::signal_set signals{io, SIGINT, SIGTERM};

  explicit Impl(ServerOptions opts)
      : options(std::move(opts)),
        store(options.db_path),
        specimens(options.db_path == ":memory:" ? std::filesystem::path()
                                                : std::filesystem::path(options.db_path + ".specimens")),
        queue(make_executor(options, store, hub, specimens)),
        context{store,
                *queue,
                hub,
                options.limits,
                options.web_root.empty() ? lab::shipped_data_dir("web", "VGL_WEB_ROOT").string() : options.web_root,
                options.presets_dir.empty() ? lab::default_presets_dir().string() : options.presets_dir},
        handlers(static_cast<std::size_t>(std::max(1, options.handler_threads))) {
    if (!options.token_file.empty()) router.set_token(read_token(options.token_file));
    install_routes(router, context);
  }

  void accept() {
    acceptor.async_accept([this](beast::error_code ec, tcp::socket socket) {
      if (ec == asio::error::operation_aborted || !acceptor.is_open()) return;
      if (!ec) std::make_shared<Session>(std::move(socket), Shared{options, router, hub, handlers, store})->start();
      accept();
    });
  }
};

HttpServer::HttpServer(ServerOptions options) : impl_(std::make_unique<Impl>(std::move(options))) {}
HttpServer::~HttpServer() = default;

void HttpServer::run(const std::function<void(std::uint16_t)>& on_listening) {
  auto& s = *impl_;
  tcp::endpoint endpoint{asio::ip::make_address(s.options.host), s.options.port};
  s.acceptor.open(endpoint.protocol());
  s.acceptor.set_option(asio::socket_base::reuse_address(true));
  s.acceptor.bind(endpoint);
  s.acceptor.listen(asio::socket_base::max_listen_connections);
  s.signals.async_wait([this](beast::error_code ec, int) {
    if (!ec) stop();
  });
  // Tests that were running when the server last died go back to the queue first.
  for (const auto& t : s.store.recover_queue()) s.queue->enqueue(t.id, t.priority);
  s.queue->start();
  s.accept();
  if (on_listening) on_listening(s.acceptor.local_endpoint().port());
  s.io.run();
  s.handlers.join();
  s.queue->shutdown();  // local tests are stopped and re-queued; cluster jobs go on
}

void HttpServer::stop() {
  asio::post(impl_->io, [this] {
    beast::error_code ec;
    impl_->acceptor.close(ec);
    impl_->signals.cancel();
    impl_->io.stop();
  });
}

}  // namespace vgl::server
