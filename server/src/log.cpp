#include "vgl/server/log.hpp"

#include <atomic>
#include <chrono>
#include <mutex>

namespace vgl::server {

namespace {
std::atomic<LogLevel> g_level{LogLevel::info};
std::atomic<std::FILE*> g_stream{nullptr};
std::mutex g_mutex;
constexpr std::string_view kNames[] = {"debug", "info", "warn", "error", "off"};
}  // namespace

std::optional<LogLevel> parse_log_level(std::string_view name) {
  for (std::size_t i = 0; i < std::size(kNames); ++i)
    if (kNames[i] == name) return static_cast<LogLevel>(i);
  return std::nullopt;
}

void set_log_level(LogLevel level) { g_level = level; }
bool log_enabled(LogLevel level) { return level != LogLevel::off && level >= g_level.load(); }
void set_log_stream(std::FILE* stream) { g_stream = stream; }

void log(LogLevel level, std::string_view msg, nlohmann::json fields) {
  if (log_enabled(level)) log_checked(level, msg, std::move(fields));
}

void log_checked(LogLevel level, std::string_view msg, nlohmann::json fields) {
  nlohmann::json line = {
      {"ts", std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count()},
      {"level", kNames[static_cast<int>(level)]},
      {"msg", msg}};
  if (fields.is_object()) line.update(fields);
  const std::string text = line.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
  std::FILE* out = g_stream.load() ? g_stream.load() : stderr;
  std::lock_guard lock(g_mutex);
  std::fwrite(text.data(), 1, text.size(), out);
  std::fflush(out);
}

}  // namespace vgl::server
