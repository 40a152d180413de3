#include "vgl/lab/json_text.hpp"

#include <vector>

namespace vgl::lab {

namespace {

using json = nlohmann::json;

// Builds the value through nlohmann's own DOM parser and keeps, beside it, the path of the
// value being read, so that a fault can say where it is. The parser itself is iterative.
class Reader {
 public:
  Reader(json& out, int max_depth, JsonText& result) : dom_(out, false), max_depth_(max_depth), result_(result) {}

  bool null() { return value() && dom_.null(); }
  bool boolean(bool v) { return value() && dom_.boolean(v); }
  bool number_integer(json::number_integer_t v) { return value() && dom_.number_integer(v); }
  bool number_unsigned(json::number_unsigned_t v) { return value() && dom_.number_unsigned(v); }
  bool number_float(json::number_float_t v, const json::string_t& s) { return value() && dom_.number_float(v, s); }
  bool string(json::string_t& v) { return value() && dom_.string(v); }
  bool binary(json::binary_t& v) { return value() && dom_.binary(v); }
  bool start_object(std::size_t n) { return open(false) && dom_.start_object(n); }
  bool key(json::string_t& k) {
    frames_.back().key = k;
    return dom_.key(k);
  }
  bool end_object() {
    frames_.pop_back();
    return dom_.end_object();
  }
  bool start_array(std::size_t n) { return open(true) && dom_.start_array(n); }
  bool end_array() {
    frames_.pop_back();
    return dom_.end_array();
  }
  template <class Exception>
  bool parse_error(std::size_t position, const std::string& token, const Exception& e) {
    result_.byte = position;
    if (e.id == 406) {  // out_of_range: a number that overflows a double
      advance();
      result_.fault = JsonText::Fault::number;
      result_.path = path();
      result_.message = "the number ";
      result_.message.append(clipped(token, 40)).append(" is outside the range of a double (about +-1.8e308)");
    } else {
      result_.fault = JsonText::Fault::syntax;
      result_.path = path();
      result_.message = e.what();
    }
    return false;
  }

 private:
  struct Frame {
    bool array = false;
    std::size_t count = 0;  // elements seen (arrays)
    std::string key;        // the current key (objects)
  };
  void advance() {
    if (!frames_.empty() && frames_.back().array) ++frames_.back().count;
  }
  bool value() {
    advance();
    return true;
  }
  bool open(bool array) {
    advance();
    if (static_cast<int>(frames_.size()) >= max_depth_) {
      result_.fault = JsonText::Fault::depth;
      result_.path = path();
      result_.message = "the JSON nests deeper than " + std::to_string(max_depth_) + " levels";
      return false;
    }
    frames_.push_back({array, 0, {}});
    return true;
  }
  std::string path() const {
    std::string out;
    for (const auto& f : frames_) {
      if (f.array) {
        out.push_back('[');
        out.append(std::to_string(f.count == 0 ? 0 : f.count - 1));
        out.push_back(']');
      } else if (!f.key.empty()) {
        if (!out.empty()) out.push_back('.');
        out.append(clipped(f.key, 60));
      }
      if (out.size() > 200) return clipped(out, 200);
    }
    return out;
  }

  nlohmann::detail::json_sax_dom_parser<json> dom_;
  int max_depth_;
  JsonText& result_;
  std::vector<Frame> frames_;
};

}  // namespace

std::string clipped(std::string_view s, std::size_t n) {
  if (s.size() <= n) return std::string(s);
  while (n > 0 && (static_cast<unsigned char>(s[n]) & 0xC0) == 0x80) --n;  // s[n]: a continuation byte
  return std::string(s.substr(0, n)) + "...";
}

JsonText parse_json_text(std::string_view text, int max_depth) {
  JsonText result;
  json value;
  Reader reader(value, max_depth, result);
  const bool ok = json::sax_parse(text.begin(), text.end(), &reader);
  if (!ok && result.fault == JsonText::Fault::none) {
    result.fault = JsonText::Fault::syntax;
    result.message = "the JSON ended early or could not be read";
  }
  if (result.ok()) result.value = std::move(value);
  return result;
}

}  // namespace vgl::lab
