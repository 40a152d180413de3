#pragma once
// From method and path to a handler. Patterns are paths with {name} segments; a path that
// matches with another method gets 405 and an Allow header; HEAD runs the GET route and drops
// the body. Mutating routes need the bearer token when one is configured. Every request is
// first screened: its Host must name this server and a state-changing request from a browser
// page must come from this server's own origin (DNS rebinding, cross-site forms), or from an
// origin the server was started to allow (--cors-origin: a notebook's page calling the API), whose
// answers then carry CORS headers. Anything else under GET goes to the fallback (static files).
#include <boost/beast/http.hpp>
#include <nlohmann/json.hpp>
#include <utility>  // Boost 1.74 asio uses std::exchange without including it

#include <atomic>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace vgl::server {

namespace http = boost::beast::http;
using Request = http::request<http::string_body>;
using Response = http::response<http::string_body>;

struct RouteMatch {
  std::map<std::string, std::string> params;  // {name} segments, percent-decoded
  std::map<std::string, std::string> query;   // ?a=b&c=d, percent-decoded
  std::string path;                           // percent-decoded path
};

using Handler = std::function<Response(const Request&, const RouteMatch&)>;

// The request target split and percent-decoded: origin form ("/a/b?x=1") or absolute form
// ("http://host:port/a/b?x=1", which RFC 9112 says a server must accept).
struct Target {
  std::string raw_path;  // as received, without the query
  RouteMatch match;      // path and query decoded (params are the router's)
};
// nullopt with *error set when the target is not a path or its escapes are malformed.
std::optional<Target> parse_target(std::string_view target, std::string* error = nullptr);

// Which Host headers name this server. IP literals always do (a page reached through DNS
// rebinding sends its own host name, never an address); names only when listed here.
struct HostPolicy {
  std::vector<std::string> names = {"localhost"};  // lower case, no port
  std::string public_origin;                       // "https://lab.example.org" (--public-url), or empty
  // Other pages' origins allowed to call the API from a browser (--cors-origin), lower case,
  // "scheme://host[:port]": their state changes are accepted and every answer to them carries
  // Access-Control-Allow-Origin; a preflight (OPTIONS) from one answers 204.
  std::vector<std::string> cors_origins;
};

// "scheme://host[:port]" in lower case for an http(s) origin as --cors-origin gives it (a
// trailing "/" dropped); nullopt for anything else ("*", a path, another scheme, no host).
std::optional<std::string> normalised_origin(std::string_view origin);

// Request counts and latencies for /api/metrics, filled by the sessions.
struct HttpStats {
  static constexpr double kBuckets[] = {0.001, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10};
  std::atomic<std::uint64_t> by_class[6] = {};  // [1]..[5]: 1xx..5xx
  std::atomic<std::uint64_t> bucket[std::size(kBuckets) + 1] = {};
  std::atomic<std::uint64_t> micros_total{0};
  std::atomic<std::uint64_t> bytes_out{0};
  std::atomic<std::int64_t> in_flight{0};
  void record(int status, double seconds, std::size_t bytes);
};

class Router {
 public:
  void add(http::verb method, std::string pattern, Handler handler, bool mutating = false);
  void set_fallback(Handler handler) { fallback_ = std::move(handler); }
  void set_token(std::string token) { token_ = std::move(token); }
  void set_host_policy(HostPolicy policy) { hosts_ = std::move(policy); }
  // Never throws: a handler's exception becomes a 500 that names no internals (logged with
  // its cause).
  Response handle(const Request& request) const;
  // The refusal of a request whose Host or Origin is not this server's, else nothing.
  std::optional<Response> screen(const Request& request) const;
  // The request's Origin where --cors-origin allows it (its answer carries CORS headers).
  std::optional<std::string> cors_origin(const Request& request) const;
  std::uint64_t requests_handled() const { return handled_.load(); }
  HttpStats& stats() const { return stats_; }

 private:
  struct Route {
    http::verb method;
    std::vector<std::string> segments;
    Handler handler;
    bool mutating;
  };
  bool authorized(const Request& request) const;
  Response respond(const Request& request, const std::optional<std::string>& cors) const;  // screened
  Response route(const Request& request) const;                                           // to a handler
  std::vector<Route> routes_;
  Handler fallback_;
  std::string token_;
  HostPolicy hosts_;
  mutable std::atomic<std::uint64_t> handled_{0};
  mutable HttpStats stats_;
};

// Helpers for handlers. Every error body is {"error": message, "errors": [{"path", "message"}]}.
Response json_response(const Request& request, http::status status, const nlohmann::json& body);
Response error_response(const Request& request, http::status status, const std::string& message,
                        const std::string& path = "");
Response text_response(const Request& request, http::status status, std::string body, std::string content_type);

// Percent-decoding; nullopt for malformed escapes or an encoded NUL.
std::optional<std::string> percent_decode(std::string_view text, bool plus_is_space = false);

}  // namespace vgl::server
