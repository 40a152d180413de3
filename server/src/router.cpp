#include "vgl/server/router.hpp"

#include <iostream>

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

Response Router::handle(const Request& req) const {
  ++handled_;
  try {
    const std::string_view target(req.target().data(), req.target().size());
    if (target.empty() || target.front() != '/')
      return error_response(req, http::status::bad_request, "the request target must be an absolute path");
    const auto qmark = target.find('?');
    const auto raw_path = target.substr(0, qmark);
    RouteMatch match;
    if (qmark != std::string_view::npos) {
      std::string_view query = target.substr(qmark + 1);
      while (!query.empty()) {
        const auto amp = query.find('&');
        const auto pair = query.substr(0, amp);
        const auto eq = pair.find('=');
        const auto key = percent_decode(pair.substr(0, eq), true);
        const auto value = percent_decode(eq == std::string_view::npos ? "" : pair.substr(eq + 1), true);
        if (!key || !value) return error_response(req, http::status::bad_request, "malformed query string", "query");
        if (!key->empty()) match.query[*key] = *value;
        query = amp == std::string_view::npos ? std::string_view() : query.substr(amp + 1);
      }
    }
    const auto raw_segments = split_path(raw_path);
    std::vector<std::string> segments;
    for (const auto& s : raw_segments) {
      auto decoded = percent_decode(s);
      if (!decoded) return error_response(req, http::status::bad_request, "malformed percent-encoding in the path");
      segments.push_back(std::move(*decoded));
    }
    if (auto p = percent_decode(raw_path))
      match.path = *p;
    else
      return error_response(req, http::status::bad_request, "malformed percent-encoding in the path");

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
      if (route.method != req.method()) {
        if (!allowed.empty()) allowed += ", ";
        allowed += std::string(http::to_string(route.method));
        continue;
      }
      if (route.mutating && !authorized(req)) {
        auto res = error_response(req, http::status::unauthorized,
                                  "this server needs 'Authorization: Bearer <token>' for requests that change state");
        res.set(http::field::www_authenticate, "Bearer");
        return res;
      }
      match.params = std::move(params);
      return route.handler(req, match);
    }
    if (!allowed.empty()) {
      auto res = error_response(req, http::status::method_not_allowed,
                                std::string(req.method_string()) + " is not allowed here; allowed: " + allowed);
      res.set(http::field::allow, allowed);
      return res;
    }
    const bool api = raw_path == "/api" || raw_path.starts_with("/api/");
    if (!api && fallback_ && (req.method() == http::verb::get || req.method() == http::verb::head))
      return fallback_(req, match);
    return error_response(req, http::status::not_found,
                          "no route for " + std::string(req.method_string()) + " " + std::string(raw_path));
  } catch (const std::exception& e) {
    std::cerr << "vgl serve: handler failed: " << e.what() << std::endl;
    return error_response(req, http::status::internal_server_error, std::string("internal error: ") + e.what());
  }
}

}  // namespace vgl::server
