#include "vgl/server/router.hpp"

#include <boost/asio/ip/address.hpp>

#include <cctype>

#include "vgl/server/log.hpp"

namespace vgl::server {

namespace {

std::vector<std::string> split_path(std::string_view path) {
  std::vector<std::string> out;
  std::size_t start = 1;  // paths start with '/'
  while (start <= path.size()) {
    const auto end = std::min(path.find('/', start), path.size());
    out.emplace_back(path.substr(start, end - start));
    start = end + 1;
  }
  return out;
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

bool constant_time_equal(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (std::size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

}  // namespace

std::optional<std::string> percent_decode(std::string_view text, bool plus_is_space) {
  std::string out;
  out.reserve(text.size());
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (c == '%') {
      if (i + 2 >= text.size()) return std::nullopt;
      const int hi = hex_value(text[i + 1]), lo = hex_value(text[i + 2]);
      if (hi < 0 || lo < 0) return std::nullopt;
      const char decoded = static_cast<char>(hi * 16 + lo);
      if (decoded == '\0') return std::nullopt;
      out += decoded;
      i += 2;
    } else if (c == '+' && plus_is_space) {
      out += ' ';
    } else {
      out += c;
    }
  }
  return out;
}

Response json_response(const Request& req, http::status status, const nlohmann::json& body) {
  Response res{status, req.version()};
  res.set(http::field::content_type, "application/json");
  res.set(http::field::cache_control, "no-store");
  res.keep_alive(req.keep_alive());
  res.body() = body.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  res.prepare_payload();
  return res;
}

Response error_response(const Request& req, http::status status, const std::string& message, const std::string& path) {
  return json_response(req, status, {{"error", message}, {"errors", {{{"path", path}, {"message", message}}}}});
}

Response text_response(const Request& req, http::status status, std::string body, std::string content_type) {
  Response res{status, req.version()};
  res.set(http::field::content_type, content_type);
  res.keep_alive(req.keep_alive());
  res.body() = std::move(body);
  res.prepare_payload();
  return res;
}

void Router::add(http::verb method, std::string pattern, Handler handler, bool mutating) {
  routes_.push_back({method, split_path(pattern), std::move(handler), mutating});
}

bool Router::authorized(const Request& req) const {
  if (token_.empty()) return true;
  const auto raw = req[http::field::authorization];
  const std::string_view header(raw.data(), raw.size());
  constexpr std::string_view prefix = "Bearer ";
  if (header.size() <= prefix.size() || header.substr(0, prefix.size()) != prefix) return false;
  return constant_time_equal(std::string_view(header.data() + prefix.size(), header.size() - prefix.size()), token_);
}

namespace {

std::string lower(std::string_view s) {
  std::string out(s);
  for (auto& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

// "host:port", "[v6]:port" or "host" -> the host part, lower case, without a trailing dot.
std::string host_part(std::string_view authority) {
  std::string_view host = authority;
  if (!host.empty() && host.front() == '[') {
    const auto close = host.find(']');
    host = close == std::string_view::npos ? host : host.substr(1, close - 1);
  } else if (const auto colon = host.rfind(':'); colon != std::string_view::npos) {
    host = host.substr(0, colon);
  }
  if (!host.empty() && host.back() == '.') host.remove_suffix(1);
  return lower(host);
}

bool is_ip_literal(const std::string& host) {
  boost::system::error_code ec;
  boost::asio::ip::make_address(host, ec);
  return !ec;
}

bool changes_state(http::verb v) {
  return v == http::verb::post || v == http::verb::put || v == http::verb::patch || v == http::verb::delete_;
}

std::string_view view(boost::beast::string_view s) { return {s.data(), s.size()}; }

}  // namespace

std::optional<Target> parse_target(std::string_view target, std::string* error) {
  auto refuse = [&](const char* why) -> std::optional<Target> {
    if (error) *error = why;
    return std::nullopt;
  };
  // Absolute form: drop "scheme://authority"; what is left is the origin form.
  for (std::string_view scheme : {"http://", "https://"}) {
    if (target.size() >= scheme.size() && lower(target.substr(0, scheme.size())) == scheme) {
      const auto slash = target.find_first_of("/?", scheme.size());
      target = slash == std::string_view::npos ? std::string_view("/") : target.substr(slash);
      break;
    }
  }
  if (target.empty() || target.front() != '/') return refuse("the request target must be an absolute path");
  Target out;
  const auto qmark = target.find('?');
  out.raw_path = std::string(target.substr(0, qmark));
  if (qmark != std::string_view::npos) {
    std::string_view query = target.substr(qmark + 1);
    while (!query.empty()) {
      const auto amp = query.find('&');
      const auto pair = query.substr(0, amp);
      const auto eq = pair.find('=');
      const auto key = percent_decode(pair.substr(0, eq), true);
      const auto value = percent_decode(eq == std::string_view::npos ? "" : pair.substr(eq + 1), true);
      if (!key || !value) return refuse("malformed query string");
      if (!key->empty()) out.match.query[*key] = *value;
      query = amp == std::string_view::npos ? std::string_view() : query.substr(amp + 1);
    }
  }
  const auto path = percent_decode(out.raw_path);
  if (!path) return refuse("malformed percent-encoding in the path");
  out.match.path = *path;
  return out;
}

void HttpStats::record(int status, double seconds, std::size_t bytes) {
  const int cls = status / 100;
  if (cls >= 1 && cls <= 5) ++by_class[cls];
  std::size_t b = 0;
  while (b < std::size(kBuckets) && seconds > kBuckets[b]) ++b;
  ++bucket[b];
  micros_total += static_cast<std::uint64_t>(std::max(0.0, seconds) * 1e6);
  bytes_out += bytes;
}

std::optional<Response> Router::screen(const Request& req) const {
  const auto host_header = view(req[http::field::host]);
  if (host_header.empty()) {
    if (req.version() >= 11)
      return error_response(req, http::status::bad_request, "an HTTP/1.1 request needs a Host header", "Host");
  } else {
    const std::string host = host_part(host_header);
    bool known = is_ip_literal(host);
    for (const auto& name : hosts_.names) known = known || host == name;
    if (!known)
      return error_response(req, http::status::forbidden,
                            "Host '" + std::string(host_header.substr(0, 100)) +
                                "' does not name this server (start it with --public-url to serve that name)",
                            "Host");
  }
  // A browser sends Origin with cross-site requests; a state change must come from this
  // server's own pages (or from a client that is not a browser, which sends no Origin).
  const auto origin = view(req[http::field::origin]);
  if (changes_state(req.method()) && !origin.empty()) {
    const auto sep = origin.find("://");
    const std::string authority = sep == std::string_view::npos ? "" : lower(origin.substr(sep + 3));
    const bool same = !authority.empty() && authority == lower(host_header);
    const bool public_origin = !hosts_.public_origin.empty() && lower(origin) == hosts_.public_origin;
    if (!same && !public_origin && !cors_origin(req))
      return error_response(req, http::status::forbidden,
                            "Origin '" + std::string(origin.substr(0, 100)) +
                                "' is not this server's; state changes are accepted from its own pages only",
                            "Origin");
  }
  return std::nullopt;
}

std::optional<std::string> normalised_origin(std::string_view origin) {
  std::string o = lower(origin);
  if (o.ends_with('/')) o.pop_back();
  const auto sep = o.find("://");
  if (sep == std::string::npos) return std::nullopt;
  const std::string scheme = o.substr(0, sep), authority = o.substr(sep + 3);
  if (scheme != "http" && scheme != "https") return std::nullopt;
  if (authority.empty() || authority.size() > 253) return std::nullopt;
  // host[:port], the host a name or an address ([v6] in brackets); no path, query, "*" or user.
  std::string host = authority, port;
  if (authority.front() == '[') {
    const auto close = authority.find(']');
    if (close == std::string::npos) return std::nullopt;
    host = authority.substr(0, close + 1);
    const std::string rest = authority.substr(close + 1);
    if (!rest.empty() && (rest.front() != ':' || rest.size() == 1)) return std::nullopt;
    if (!rest.empty()) port = rest.substr(1);
    for (const char c : host.substr(1, host.size() - 2))
      if (!(std::isxdigit(static_cast<unsigned char>(c)) || c == ':' || c == '.')) return std::nullopt;
  } else {
    if (const auto colon = authority.find(':'); colon != std::string::npos) {
      host = authority.substr(0, colon);
      port = authority.substr(colon + 1);
      if (port.empty()) return std::nullopt;
    }
    if (host.empty()) return std::nullopt;
    for (const char c : host)
      if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-')) return std::nullopt;
  }
  if (!port.empty()) {
    if (port.size() > 5) return std::nullopt;
    for (const char c : port)
      if (!std::isdigit(static_cast<unsigned char>(c))) return std::nullopt;
    const int n = std::stoi(port);
    if (n < 1 || n > 65535) return std::nullopt;
    // A browser leaves the scheme's own port out of the Origin it sends.
    if ((scheme == "http" && n == 80) || (scheme == "https" && n == 443)) port.clear();
  }
  return scheme + "://" + host + (port.empty() ? "" : ":" + port);
}

std::optional<std::string> Router::cors_origin(const Request& req) const {
  if (hosts_.cors_origins.empty()) return std::nullopt;
  const auto origin = view(req[http::field::origin]);
  if (origin.empty() || origin.size() > 300) return std::nullopt;
  const std::string o = lower(origin);
  for (const auto& allowed : hosts_.cors_origins)
    if (o == allowed) return std::string(origin);
  return std::nullopt;
}

Response Router::handle(const Request& req) const {
  ++handled_;
  const auto cors = cors_origin(req);
  Response res = respond(req, cors);
  if (!hosts_.cors_origins.empty()) {
    // An answer that depends on the Origin says so to caches, whichever Origin asked.
    const auto vary = view(res[http::field::vary]);
    if (vary.find("Origin") == std::string_view::npos)
      res.set(http::field::vary, vary.empty() ? std::string("Origin") : std::string(vary) + ", Origin");
  }
  if (cors) {
    res.set(http::field::access_control_allow_origin, *cors);
    res.set(http::field::access_control_expose_headers, "Location, Retry-After");
  }
  return res;
}

Response Router::respond(const Request& req, const std::optional<std::string>& cors) const {
  if (auto refusal = screen(req)) return std::move(*refusal);
  // A CORS preflight (no token: a browser sends none with it): what a page on an allowed origin
  // may send; from any other, a refusal that names the Origin (the browser then sends nothing).
  if (req.method() == http::verb::options && req.find("Access-Control-Request-Method") != req.end() &&
      !view(req[http::field::origin]).empty()) {
    if (!cors)
      return error_response(req, http::status::forbidden,
                            "Origin '" + std::string(view(req[http::field::origin]).substr(0, 100)) +
                                "' may not call this API from a browser (start the server with --cors-origin to allow it)",
                            "Origin");
    Response res{http::status::no_content, req.version()};
    res.set(http::field::access_control_allow_origin, *cors);
    res.set(http::field::access_control_allow_methods, "GET, HEAD, POST, DELETE");
    res.set(http::field::access_control_allow_headers, "Authorization, Content-Type, Last-Event-ID");
    res.set(http::field::access_control_max_age, "600");
    res.keep_alive(req.keep_alive());
    return res;
  }
  return route(req);
}

Response Router::route(const Request& req) const {
  try {
    std::string why;
    auto target = parse_target(view(req.target()), &why);
    if (!target) return error_response(req, http::status::bad_request, why, why == "malformed query string" ? "query" : "");
    RouteMatch& match = target->match;
    const auto raw_segments = split_path(target->raw_path);
    std::vector<std::string> segments;
    for (const auto& s : raw_segments) {
      auto decoded = percent_decode(s);
      if (!decoded) return error_response(req, http::status::bad_request, "malformed percent-encoding in the path");
      segments.push_back(std::move(*decoded));
    }
    // HEAD is GET without the body (RFC 9110 9.3.2).
    const bool head = req.method() == http::verb::head;
    const http::verb method = head ? http::verb::get : req.method();

    std::string allowed;
    for (const auto& route : routes_) {
      if (route.segments.size() != segments.size()) continue;
      std::map<std::string, std::string> params;
      bool ok = true;
      for (std::size_t i = 0; ok && i < segments.size(); ++i) {
        const auto& pat = route.segments[i];
        if (pat.size() > 2 && pat.front() == '{' && pat.back() == '}')
          params[pat.substr(1, pat.size() - 2)] = segments[i];
        else
          ok = pat == segments[i];
      }
      if (!ok) continue;
      if (route.method != method) {
        if (!allowed.empty()) allowed += ", ";
        allowed += std::string(http::to_string(route.method));
        if (route.method == http::verb::get) allowed += ", HEAD";
        continue;
      }
      if (route.mutating && !authorized(req)) {
        auto res = error_response(req, http::status::unauthorized,
                                  "this server needs 'Authorization: Bearer <token>' for requests that change state");
        res.set(http::field::www_authenticate, "Bearer");
        return res;
      }
      match.params = std::move(params);
      auto res = route.handler(req, match);
      if (head) {
        const auto size = res.body().size();
        res.body().clear();
        res.content_length(size);
      }
      return res;
    }
    if (!allowed.empty()) {
      auto res = error_response(req, http::status::method_not_allowed,
                                std::string(req.method_string()) + " is not allowed here; allowed: " + allowed);
      res.set(http::field::allow, allowed);
      return res;
    }
    const std::string_view raw_path = target->raw_path;
    const bool api = raw_path == "/api" || raw_path.starts_with("/api/");
    if (!api && fallback_ && (req.method() == http::verb::get || head)) return fallback_(req, match);
    return error_response(req, http::status::not_found,
                          "no route for " + std::string(req.method_string()) + " " + std::string(raw_path.substr(0, 200)));
  } catch (const std::exception& e) {
    // The cause goes to the log, not to the client (it may name files, SQL or internals).
    const auto ref = handled_.load();
    log(LogLevel::error, "handler failed",
        {{"method", std::string(req.method_string())}, {"target", std::string(view(req.target()).substr(0, 200))},
         {"cause", e.what()}, {"ref", ref}});
    return error_response(req, http::status::internal_server_error,
                          "internal error (reference " + std::to_string(ref) + " in the server log)");
  }
}

}  // namespace vgl::server
