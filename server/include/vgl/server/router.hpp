#pragma once
// From method and path to a handler. Patterns are paths with {name} segments; a path that
// matches with another method gets 405 and an Allow header. Mutating routes need the bearer
// token when one is configured. Anything else under GET goes to the fallback (static files).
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

class Router {
 public:
  void add(http::verb method, std::string pattern, Handler handler, bool mutating = false);
  void set_fallback(Handler handler) { fallback_ = std::move(handler); }
  void set_token(std::string token) { token_ = std::move(token); }
  // Never throws: a handler's exception becomes a 500.
  Response handle(const Request& request) const;
  std::uint64_t requests_handled() const { return handled_.load(); }

 private:
  struct Route {
    http::verb method;
    std::vector<std::string> segments;
    Handler handler;
    bool mutating;
  };
  bool authorized(const Request& request) const;
  std::vector<Route> routes_;
  Handler fallback_;
  std::string token_;
  mutable std::atomic<std::uint64_t> handled_{0};
};

// Helpers for handlers. Every error body is {"error": message, "errors": [{"path", "message"}]}.
Response json_response(const Request& request, http::status status, const nlohmann::json& body);
Response error_response(const Request& request, http::status status, const std::string& message,
                        const std::string& path = "");
Response text_response(const Request& request, http::status status, std::string body, std::string content_type);

// Percent-decoding; nullopt for malformed escapes or an encoded NUL.
std::optional<std::string> percent_decode(std::string_view text, bool plus_is_space = false);

}  // namespace vgl::server
