// libFuzzer target: a request built field by field, past the HTTP parser's own checks:
// line 1 the method, line 2 the target, then "Name: value" header lines, an empty line, the
// body. Exercises target parsing, percent-decoding, Host/Origin screening, routing, HEAD,
// the handlers and the static files' traversal checks.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "fuzz_support.hpp"

namespace http = boost::beast::http;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto& svc = vgl::fuzz::service();
  std::string_view text(reinterpret_cast<const char*>(data), size);
  auto line = [&]() {
    const auto eol = text.find('\n');
    std::string_view out = text.substr(0, eol);
    text = eol == std::string_view::npos ? std::string_view() : text.substr(eol + 1);
    if (!out.empty() && out.back() == '\r') out.remove_suffix(1);
    return out;
  };
  vgl::server::Request req;
  const auto method = line();
  const auto verb = http::string_to_verb(boost::beast::string_view(method.data(), method.size()));
  req.method(verb == http::verb::unknown ? http::verb::get : verb);  // Beast refuses to set "unknown"
  const auto target = line();
  req.target(boost::beast::string_view(target.data(), target.size()));
  req.version(11);
  req.set(http::field::host, "127.0.0.1");
  for (auto h = line(); !h.empty(); h = line()) {
    const auto colon = h.find(':');
    if (colon == 0 || colon == std::string_view::npos) continue;
    std::string name(h.substr(0, colon)), value(h.substr(colon + 1));
    bool token = true;
    for (char c : name) token = token && c > 32 && c < 127;
    if (!token) continue;
    req.set(name, value);
  }
  req.body() = std::string(text);
  req.prepare_payload();
  const auto res = svc.router.handle(req);
  if (res.result_int() < 100 || res.result_int() > 599) __builtin_trap();
  return 0;
}
