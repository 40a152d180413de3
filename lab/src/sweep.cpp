#include "vgl/lab/sweep.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <optional>

namespace vgl::lab {

namespace {

std::string trim(std::string_view s) {
  while (!s.empty() && s.front() == ' ') s.remove_prefix(1);
  while (!s.empty() && s.back() == ' ') s.remove_suffix(1);
  return std::string(s);
}

std::optional<double> number(std::string_view s) {
  const std::string t = trim(s);
  double x = 0;
  const auto [ptr, ec] = std::from_chars(t.data(), t.data() + t.size(), x);
  if (ec != std::errc() || ptr != t.data() + t.size() || !std::isfinite(x)) return std::nullopt;
  return x;
}

void check_path(const std::string& path) {
  if (path.empty() || path.front() == '.' || path.back() == '.' || path.find("..") != std::string::npos)
    throw SweepError("a sweep's field must be a dotted request path such as material.friction, got '" + path + "'");
}

std::vector<nlohmann::json> range_values(const std::string& path, double start, double stop, double count) {
  if (count < 1 || count > static_cast<double>(kMaxSweepTests) || count != std::floor(count))
    throw SweepError(path + ": the count of start:stop:count must be an integer in [1, " +
                     std::to_string(kMaxSweepTests) + "]");
  if (count == 1 && start != stop) throw SweepError(path + ": a range of one value needs start == stop");
  std::vector<nlohmann::json> values;
  const int n = static_cast<int>(count);
  for (int i = 0; i < n; ++i) values.emplace_back(n == 1 ? start : start + (stop - start) * i / (n - 1));
  return values;
}

std::string shown(const nlohmann::json& v) {
  if (v.is_string()) return v.get<std::string>();
  if (v.is_number()) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6g", v.get<double>());
    return buf;
  }
  return v.dump();
}

}  // namespace

SweepAxis parse_vary(std::string_view text) {
  const auto eq = text.find('=');
  if (eq == std::string_view::npos)
    throw SweepError("--vary takes FIELD=start:stop:count or FIELD=a,b,c, got '" + std::string(text) + "'");
  SweepAxis axis{trim(text.substr(0, eq)), {}};
  check_path(axis.path);
  const std::string rest = trim(text.substr(eq + 1));
  if (rest.empty()) throw SweepError(axis.path + ": no values after '='");
  if (rest.find(':') != std::string::npos && rest.find(',') == std::string::npos) {
    const auto a = rest.find(':'), b = rest.find(':', a + 1);
    const auto start = number(std::string_view(rest).substr(0, a));
    const auto stop = b == std::string::npos ? std::nullopt : number(std::string_view(rest).substr(a + 1, b - a - 1));
    const auto count = b == std::string::npos ? std::nullopt : number(std::string_view(rest).substr(b + 1));
    if (!start || !stop || !count)
      throw SweepError(axis.path + ": a range is start:stop:count, three numbers, got '" + rest + "'");
    axis.values = range_values(axis.path, *start, *stop, *count);
    return axis;
  }
  std::size_t from = 0;
  for (;;) {
    const auto comma = rest.find(',', from);
    const std::string item = trim(std::string_view(rest).substr(from, comma == std::string::npos ? std::string::npos
                                                                                                  : comma - from));
    if (item.empty()) throw SweepError(axis.path + ": an empty value in the list '" + rest + "'");
    if (const auto x = number(item))
      axis.values.emplace_back(*x);
    else if (item == "true" || item == "false")
      axis.values.emplace_back(item == "true");
    else
      axis.values.emplace_back(item);
    if (comma == std::string::npos) break;
    from = comma + 1;
  }
  return axis;
}

SweepAxis sweep_axis_from_json(const nlohmann::json& j) {
  if (!j.is_object() || !j.contains("path") || !j["path"].is_string())
    throw SweepError("each vary item is {\"path\": FIELD, \"values\": [...]} or {\"path\": FIELD, \"range\": "
                     "[start, stop, count]}");
  SweepAxis axis{j["path"].get<std::string>(), {}};
  check_path(axis.path);
  if (j.contains("values")) {
    if (!j["values"].is_array() || j["values"].empty())
      throw SweepError(axis.path + ": values must be a non-empty list");
    for (const auto& v : j["values"]) axis.values.push_back(v);
  } else if (j.contains("range")) {
    const auto& r = j["range"];
    if (!r.is_array() || r.size() != 3 || !r[0].is_number() || !r[1].is_number() || !r[2].is_number())
      throw SweepError(axis.path + ": range must be [start, stop, count]");
    axis.values = range_values(axis.path, r[0].get<double>(), r[1].get<double>(), r[2].get<double>());
  } else {
    throw SweepError(axis.path + ": give values or range");
  }
  return axis;
}

nlohmann::json to_json(const SweepAxis& axis) { return {{"path", axis.path}, {"values", axis.values}}; }

std::vector<SweepTest> expand_sweep(const nlohmann::json& request, const std::vector<SweepAxis>& axes) {
  if (!request.is_object()) throw SweepError("the sweep's request must be a JSON object");
  if (axes.empty()) throw SweepError("a sweep needs at least one field to vary");
  std::size_t total = 1;
  for (const auto& a : axes) {
    if (a.values.empty()) throw SweepError(a.path + ": no values");
    for (const auto& b : axes)
      if (&a != &b && a.path == b.path) throw SweepError(a.path + ": varied twice");
    if (total > kMaxSweepTests / a.values.size())
      throw SweepError("the sweep has more than " + std::to_string(kMaxSweepTests) + " tests");
    total *= a.values.size();
  }
  const std::string base_name = request.value("name", std::string("sweep"));
  std::vector<SweepTest> tests;
  tests.reserve(total);
  std::vector<std::size_t> at(axes.size(), 0);
  for (std::size_t k = 0; k < total; ++k) {
    SweepTest t{request, nlohmann::json::object(), {}};
    for (std::size_t a = 0; a < axes.size(); ++a) {
      const auto& axis = axes[a];
      nlohmann::json* node = &t.request;
      std::size_t from = 0;
      for (;;) {
        const auto dot = axis.path.find('.', from);
        const std::string key = axis.path.substr(from, dot == std::string::npos ? std::string::npos : dot - from);
        if (!node->is_object())
          throw SweepError(axis.path + ": '" + axis.path.substr(0, from ? from - 1 : 0) + "' is not an object");
        node = &(*node)[key];
        if (dot == std::string::npos) break;
        if (node->is_null()) *node = nlohmann::json::object();
        from = dot + 1;
      }
      *node = axis.values[at[a]];
      t.values[axis.path] = axis.values[at[a]];
      const auto leaf = axis.path.substr(axis.path.rfind('.') == std::string::npos ? 0 : axis.path.rfind('.') + 1);
      t.label += (t.label.empty() ? "" : ", ") + leaf + "=" + shown(axis.values[at[a]]);
    }
    t.request["name"] = base_name + " (" + t.label + ")";
    tests.push_back(std::move(t));
    for (std::size_t a = axes.size(); a-- > 0;) {  // the last axis varies fastest
      if (++at[a] < axes[a].values.size()) break;
      at[a] = 0;
    }
  }
  return tests;
}

}  // namespace vgl::lab
