#include "vgl/server/http_server.hpp"

#include <sys/resource.h>
#include <unistd.h>

#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <utility>  // Boost 1.74 asio uses std::exchange without including it

#include <charconv>
#include <deque>
#include <fstream>
#include <cmath>
#include <optional>

#include "vgl/lab/estimate.hpp"
#include "vgl/lab/presets.hpp"
#include "vgl/lab/run.hpp"
#include "vgl/lab/specimen.hpp"
#include "vgl/server/handlers.hpp"
#include "vgl/server/log.hpp"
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
  // cors_origin: the page's origin where --cors-origin allows it (the stream's header names it).
  void start(EventHub& hub, Store& store, std::optional<std::int64_t> last_event_id,
             const std::optional<std::string>& cors_origin) {
    stream_.expires_never();
    hub.subscribe(weak_from_this());
    const std::string cors =
        cors_origin ? "Access-Control-Allow-Origin: " + *cors_origin + "\r\nVary: Origin\r\n" : std::string();
    queue_.push_back(std::make_shared<const std::string>(
        "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-cache\r\n"
        "Connection: close\r\nX-Accel-Buffering: no\r\n" + cors + "\r\n: vgl events\n\n"));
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
  asio::thread_pool& submissions;
  const std::atomic<bool>& draining;
};

std::string_view view(beast::string_view s) { return {s.data(), s.size()}; }

bool iequals(std::string_view a, std::string_view b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
           return std::tolower(static_cast<unsigned char>(x)) == std::tolower(static_cast<unsigned char>(y));
         });
}

// The test a request is about, for the request log: /api/tests/{id}..., or the one it created.
std::optional<std::int64_t> test_id_of(std::string_view path, const Response& res) {
  constexpr std::string_view prefix = "/api/tests/";
  std::string_view from;
  if (path.starts_with(prefix)) {
    from = path.substr(prefix.size());
  } else if (const auto loc = view(res[http::field::location]); loc.starts_with(prefix)) {
    from = loc.substr(prefix.size());
  }
  std::int64_t id = 0;
  const auto [end, ec] = std::from_chars(from.data(), from.data() + from.size(), id);
  if (ec != std::errc() || id < 1 || (end != from.data() + from.size() && *end != '/')) return std::nullopt;
  return id;
}

// The state-changing pool runs at a lower CPU priority (nice +5): on a loaded machine the
// validation of a large request then yields to the I/O thread and the reads.
void yield_to_readers() {
  static thread_local const bool done = [] {
    setpriority(PRIO_PROCESS, static_cast<id_t>(gettid()), 5);
    return true;
  }();
  (void)done;
}

// One connection: read a request (bounded header and body; "100 Continue" when the client
// waits for it), hand it to a handler pool, write the answer on the I/O thread, repeat while
// keep-alive. Health is answered on the I/O thread itself, so that it stays fast however busy
// the pools are.
class Session : public std::enable_shared_from_this<Session> {
 public:
  Session(tcp::socket socket, Shared shared) : stream_(std::move(socket)), shared_(shared) {}
  void start() { read(); }

 private:
  void read() {
    if (shared_.draining.load()) return close();
    parser_.emplace();
    parser_->header_limit(static_cast<std::uint32_t>(shared_.options.max_header_bytes));
    parser_->body_limit(shared_.options.max_body_bytes);
    stream_.expires_after(kIdleTimeout);
    http::async_read_header(stream_, buffer_, *parser_, [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) return self->on_read_error(ec);
      if (self->parser_->is_done()) return self->dispatch();
      const auto& header = self->parser_->get();
      if (header.version() >= 11 && iequals(view(header[http::field::expect]), "100-continue")) {
        static const std::string kContinue = "HTTP/1.1 100 Continue\r\n\r\n";
        return asio::async_write(self->stream_, asio::buffer(kContinue), [self](beast::error_code wec, std::size_t) {
          if (wec) return self->close();
          self->read_body();
        });
      }
      self->read_body();
    });
  }

  void read_body() {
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
    begin("-", "-");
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

  void begin(std::string method, std::string path) {
    method_ = std::move(method);
    path_ = std::move(path);
    started_ = std::chrono::steady_clock::now();
    ++shared_.router.stats().in_flight;
  }

  void dispatch() {
    auto request = std::make_shared<Request>(parser_->release());
    auto target = parse_target(view(request->target()));
    const std::string path = target ? target->match.path : std::string(view(request->target()).substr(0, 200));
    begin(std::string(request->method_string()), path.substr(0, 200));
    if (shared_.draining.load()) {
      auto res = error_response(*request, http::status::service_unavailable, "the server is shutting down");
      res.set(http::field::retry_after, "5");
      res.keep_alive(false);
      return write(std::make_shared<Response>(std::move(res)));
    }
    const auto method = request->method();
    if (target && method == http::verb::get && target->match.path == "/api/events")
      return start_events(*request, target->match);
    if (target && (method == http::verb::get || method == http::verb::head) && target->match.path == "/api/health")
      return write(std::make_shared<Response>(shared_.router.handle(*request)));
    // Handlers may touch the store; keep them off the I/O thread, and state changes (which
    // validate and expand whole requests) off the pool that answers reads.
    const bool changes = method == http::verb::post || method == http::verb::put || method == http::verb::patch ||
                         method == http::verb::delete_;
    asio::post(changes ? shared_.submissions : shared_.handlers, [self = shared_from_this(), request, changes] {
      if (changes) yield_to_readers();
      auto res = std::make_shared<Response>(self->shared_.router.handle(*request));
      asio::post(self->stream_.get_executor(), [self, res] { self->write(res); });
    });
  }

  void start_events(const Request& req, const RouteMatch& match) {
    auto refuse = [&](Response res) {
      res.keep_alive(false);
      write(std::make_shared<Response>(std::move(res)));
    };
    if (auto refusal = shared_.router.screen(req)) return refuse(std::move(*refusal));
    std::optional<std::int64_t> only;
    if (const auto it = match.query.find("test"); it != match.query.end()) {
      const std::string& text = it->second;
      std::int64_t id = 0;
      const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), id);
      if (text.empty() || ec != std::errc() || end != text.data() + text.size() || id < 1)
        return refuse(error_response(req, http::status::bad_request, "test must be a positive test id", "test"));
      only = id;
    }
    finish(200, 0, only, log_enabled(level_of(200)));
    std::optional<std::int64_t> last_event_id;
    if (const auto h = req.find("Last-Event-ID"); h != req.end()) {
      const std::string_view text(h->value().data(), h->value().size());
      std::int64_t n = 0;
      const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), n);
      if (ec == std::errc() && end == text.data() + text.size() && n >= 0) last_event_id = n;
    }
    std::make_shared<EventStream>(std::move(stream_), only)
        ->start(shared_.hub, shared_.store, last_event_id, shared_.router.cors_origin(req));
  }

  // The request log line and the counters, once per answered request.
  static LogLevel level_of(int status) {
    return status == 503 ? LogLevel::warn : status >= 500 ? LogLevel::error : LogLevel::info;
  }

  // logged: whether the level was on when the answer was sent (a client that has read it and
  // then changes the level does not race the write's completion).
  void finish(int status, std::size_t bytes, std::optional<std::int64_t> test_id, bool logged) {
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
    auto& stats = shared_.router.stats();
    stats.record(status, seconds, bytes);
    --stats.in_flight;
    const LogLevel level = level_of(status);
    if (!logged) return;
    nlohmann::json fields = {{"method", method_},
                             {"path", path_},
                             {"status", status},
                             {"bytes", bytes},
                             {"duration_ms", std::round(seconds * 1e5) / 100}};
    if (test_id) fields["test_id"] = *test_id;
    beast::error_code ec;
    const auto remote = stream_.socket().remote_endpoint(ec);
    if (!ec) fields["remote"] = remote.address().to_string();
    log_checked(level, "request", std::move(fields));
  }

  void write(std::shared_ptr<Response> res) {
    if (shared_.draining.load()) res->keep_alive(false);
    const bool logged = log_enabled(level_of(static_cast<int>(res->result_int())));
    http::async_write(stream_, *res, [self = shared_from_this(), res, logged](beast::error_code ec, std::size_t) {
      self->finish(static_cast<int>(res->result_int()), res->body().size(), test_id_of(self->path_, *res), logged);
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
  std::string method_, path_;
  std::chrono::steady_clock::time_point started_;
};

bool is_loopback(const std::string& host) {
  beast::error_code ec;
  const auto address = asio::ip::make_address(host, ec);
  return !ec && address.is_loopback();
}

// Listening beyond loopback without a token lets anyone who reaches the port cancel and
// delete every test: refused unless the operator says so (--insecure), and then said loudly.
void check_exposure(const ServerOptions& o) {
  if (is_loopback(o.host) || !o.token_file.empty()) return;
  if (!o.insecure)
    throw std::runtime_error("listening on " + o.host +
                             " (beyond loopback) needs --token-file, so that only holders of the token can submit, "
                             "cancel and delete tests; --insecure starts it open to anyone who reaches the port");
  log(LogLevel::warn, "insecure: listening beyond loopback without a token",
      {{"host", o.host}, {"detail", "anyone who reaches this port can submit, cancel and delete tests"}});
}

tcp::acceptor listen_on(asio::io_context& io, const ServerOptions& o) {
  check_exposure(o);
  beast::error_code ec;
  const auto address = asio::ip::make_address(o.host, ec);
  if (ec) throw std::runtime_error("--host " + o.host + " is not an IP address");
  const tcp::endpoint endpoint{address, o.port};
  tcp::acceptor acceptor(io);
  auto check = [&](const char* what) {
    if (ec)
      throw std::runtime_error(std::string("cannot ") + what + " " + o.host + ":" + std::to_string(o.port) + ": " +
                               ec.message());
  };
  acceptor.open(endpoint.protocol(), ec);
  check("open a socket for");
  acceptor.set_option(asio::socket_base::reuse_address(true), ec);
  check("set options on");
  acceptor.bind(endpoint, ec);
  check("listen on");
  acceptor.listen(asio::socket_base::max_listen_connections, ec);
  check("listen on");
  return acceptor;
}

// The names a Host header may carry: localhost, --host when it is a name, --public-url's host.
HostPolicy host_policy(const ServerOptions& o) {
  HostPolicy p;
  auto lower = [](std::string s) {
    for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
  };
  if (!o.public_url.empty()) {
    const auto sep = o.public_url.find("://");
    if (sep == std::string::npos) throw std::runtime_error("--public-url must be scheme://host[:port], got " + o.public_url);
    const auto end = o.public_url.find('/', sep + 3);
    const std::string authority = o.public_url.substr(sep + 3, end == std::string::npos ? end : end - sep - 3);
    if (authority.empty()) throw std::runtime_error("--public-url has no host: " + o.public_url);
    p.public_origin = lower(o.public_url.substr(0, sep + 3) + authority);
    std::string host = authority;
    if (host.front() == '[')
      host = host.substr(1, host.find(']') - 1);
    else if (const auto colon = host.rfind(':'); colon != std::string::npos)
      host = host.substr(0, colon);
    p.names.push_back(lower(host));
  }
  for (const auto& origin : o.cors_origins) {
    const auto normal = normalised_origin(origin);
    if (!normal)
      throw std::runtime_error("--cors-origin must be a page's origin, http(s)://host[:port] without a path or '*', got '" +
                               origin.substr(0, 200) + "'");
    p.cors_origins.push_back(*normal);
  }
  return p;
}

// The database's folder is made if missing (a first `vgl serve --db var/new.sqlite` just works).
const std::string& with_db_folder(const std::string& db_path) {
  if (db_path == ":memory:" || db_path.rfind("file:", 0) == 0) return db_path;
  const std::filesystem::path folder = std::filesystem::path(db_path).parent_path();
  std::error_code ec;
  if (!folder.empty() && !std::filesystem::exists(folder, ec)) {
    std::filesystem::create_directories(folder, ec);
    if (ec) throw std::runtime_error("store: cannot make the database's folder " + folder.string() + ": " + ec.message());
  }
  return db_path;
}

std::string read_token(const std::string& file) {
  std::ifstream in(file);
  if (!in) throw std::runtime_error("cannot read the token file " + file);
  std::string token((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  while (!token.empty() && std::isspace(static_cast<unsigned char>(token.back()))) token.pop_back();
  while (!token.empty() && std::isspace(static_cast<unsigned char>(token.front()))) token.erase(token.begin());
  if (token.empty()) throw std::runtime_error("the token file " + file + " is empty");
  return token;
}

// Where prepared specimens are kept: beside the store (memory only for ":memory:"); for the
// Slurm jobs, in the folder they share.
std::filesystem::path specimen_folder(const ServerOptions& options) {
  if (options.executor == "slurm") {
    // Absolute: the jobs run in their own folders. One that cannot be made is left to the
    // executor, which refuses --shared-dir by name.
    std::error_code ec;
    const auto dir = std::filesystem::absolute(options.slurm.shared_dir, ec) / "specimens";
    if (options.slurm.shared_dir.empty() || ec || (std::filesystem::create_directories(dir, ec), ec)) return {};
    return dir;
  }
  return options.db_path == ":memory:" ? std::filesystem::path() : std::filesystem::path(options.db_path + ".specimens");
}

}  // namespace

// specimens: the prepared-specimen cache the local workers share; the Slurm jobs share its
// folder (in --shared-dir).
std::unique_ptr<Executor> make_executor(const ServerOptions& options, Store& store, EventHub& hub,
                                        lab::SpecimenCache& specimens) {
  if (options.executor == "slurm") {
    SlurmOptions slurm = options.slurm;
    slurm.engine_threads = options.engine_threads;
    slurm.specimen_cache = specimens.dir();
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
  // Checked and bound first: a start that fails here opens (and creates) no database.
  asio::io_context io{1};
  tcp::acceptor acceptor;
  std::string token;
  HostPolicy hosts;
  Store store;
  EventHub hub;
  lab::SpecimenCache specimens;  // prepared specimens, beside the store (memory only for ":memory:")
  std::unique_ptr<Executor> queue;
  ApiContext context;
  Router router;
  asio::thread_pool handlers;
  asio::thread_pool submissions;
  asio::signal_set signals{io, SIGINT, SIGTERM};
  std::atomic<bool> draining{false};
  asio::steady_timer drain_timer{io};

  explicit Impl(ServerOptions opts)
      : options(std::move(opts)),
        acceptor(listen_on(io, options)),
        token(options.token_file.empty() ? std::string() : read_token(options.token_file)),
        hosts(host_policy(options)),
        store(with_db_folder(options.db_path)),
        specimens(specimen_folder(options)),
        queue(make_executor(options, store, hub, specimens)),
        context{store,
                *queue,
                hub,
                options.limits,
                options.web_root.empty() ? lab::shipped_data_dir("web", "VGL_WEB_ROOT").string() : options.web_root,
                options.presets_dir.empty() ? lab::default_presets_dir().string() : options.presets_dir},
        handlers(static_cast<std::size_t>(std::max(1, options.handler_threads))),
        submissions(static_cast<std::size_t>(std::max(1, options.submit_threads))) {
    if (!token.empty()) router.set_token(token);
    router.set_host_policy(hosts);
    context.http = &router.stats();
    context.engine_threads = std::max(1, options.engine_threads);
    if (!options.run) context.specimens = &specimens;  // the runs use it (a test's own run function: not)
    context.specimens_counted_here = options.executor != "slurm";
    install_routes(router, context);
  }

  void accept() {
    acceptor.async_accept([this](beast::error_code ec, tcp::socket socket) {
      if (ec == asio::error::operation_aborted || !acceptor.is_open()) return;
      if (!ec) {
        beast::error_code opt;
        socket.set_option(tcp::no_delay(true), opt);  // answers leave at once, not after a delayed ACK
      }
      if (!ec)
        std::make_shared<Session>(std::move(socket),
                                  Shared{options, router, hub, handlers, store, submissions, draining})
            ->start();
      accept();
    });
  }

  // Stops when every answer in progress is written, or at the deadline.
  void drain(std::chrono::steady_clock::time_point deadline) {
    if (router.stats().in_flight.load() <= 0 || std::chrono::steady_clock::now() >= deadline) {
      if (router.stats().in_flight.load() > 0)
        log(LogLevel::warn, "drain timed out", {{"in_flight", router.stats().in_flight.load()}});
      io.stop();
      return;
    }
    drain_timer.expires_after(std::chrono::milliseconds(10));
    drain_timer.async_wait([this, deadline](beast::error_code) { drain(deadline); });
  }
};

HttpServer::HttpServer(ServerOptions options) : impl_(std::make_unique<Impl>(std::move(options))) {}
HttpServer::~HttpServer() = default;

void HttpServer::run(const std::function<void(std::uint16_t)>& on_listening) {
  auto& s = *impl_;
  s.signals.async_wait([this](beast::error_code ec, int) {
    if (!ec) stop();
  });
  // Tests that were running when the server last died go back to the queue first.
  for (const auto& t : s.store.recover_queue()) s.queue->enqueue(t.id, t.priority);
  // The estimates' CPU speed on one thread and on each test's threads, taken once before any
  // test loads the cores.
  lab::machine_speed_factor();
  lab::machine_speed_factor(s.context.engine_threads);
  s.queue->start();
  s.accept();
  if (on_listening) on_listening(s.acceptor.local_endpoint().port());
  s.io.run();
  s.handlers.join();
  s.submissions.join();
  s.queue->shutdown();  // local tests are stopped and re-queued; cluster jobs go on
}

void HttpServer::stop() {
  asio::post(impl_->io, [this] {
    auto& s = *impl_;
    if (s.draining.exchange(true)) return;
    beast::error_code ec;
    s.acceptor.close(ec);
    s.signals.cancel();
    log(LogLevel::info, "stopping", {{"in_flight", s.router.stats().in_flight.load()}, {"drain_s", s.options.drain_s}});
    s.drain(std::chrono::steady_clock::now() +
            std::chrono::milliseconds(static_cast<std::int64_t>(std::max(0.0, s.options.drain_s) * 1000)));
  });
}

}  // namespace vgl::server
