#pragma once
// Server-Sent Events: the hub fans out test progress and state changes to every open
// /api/events stream. publish() may be called from any thread; each subscriber posts the
// frame to its own connection's executor.
#include <nlohmann/json.hpp>

#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

namespace vgl::server {

class EventSubscriber {
 public:
  virtual ~EventSubscriber() = default;
  // A complete SSE frame ("event: ...\ndata: ...\n\n") about one test; must not block.
  // event_id: the stored event's row (0 for progress, which is not stored).
  virtual void deliver(std::int64_t test_id, std::int64_t event_id, std::shared_ptr<const std::string> frame) = 0;
};

class EventHub {
 public:
  void subscribe(std::weak_ptr<EventSubscriber> subscriber);
  // event: "status" or "progress"; data: {"id", "status", "progress", "phase", ...}.
  // event_id > 0: the event's row in the store, sent as the frame's SSE id so that a client
  // reconnecting with Last-Event-ID gets what it missed; progress frames carry none (the
  // replay sends the current progress instead).
  void publish(std::string_view event, const nlohmann::json& data, std::int64_t event_id = 0);
  std::size_t subscribers();

 private:
  std::mutex mutex_;
  std::vector<std::weak_ptr<EventSubscriber>> subscribers_;
};

// The frame text, exposed for tests; id 0 writes no id line.
std::string sse_frame(std::uint64_t id, std::string_view event, const nlohmann::json& data);

}  // namespace vgl::server
