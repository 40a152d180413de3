#pragma once
// Structured logs: one JSON object per line on stderr ({"ts", "level", "msg", ...fields}),
// written whole under a lock so that lines from several threads never interleave.
#include <nlohmann/json.hpp>

#include <cstdio>
#include <optional>
#include <string_view>

namespace vgl::server {

enum class LogLevel { debug, info, warn, error, off };

std::optional<LogLevel> parse_log_level(std::string_view name);
void set_log_level(LogLevel level);
bool log_enabled(LogLevel level);
// Where lines go (stderr unless a test redirects them).
void set_log_stream(std::FILE* stream);
void log(LogLevel level, std::string_view msg, nlohmann::json fields = nlohmann::json::object());
// The same, its level checked by the caller (log_enabled) when the event happened.
void log_checked(LogLevel level, std::string_view msg, nlohmann::json fields);

}  // namespace vgl::server
