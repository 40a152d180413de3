#include "vgl/server/sse.hpp"

#include <algorithm>

#include "vgl/server/log.hpp"

namespace vgl::server {

std::string sse_frame(std::uint64_t id, std::string_view event, const nlohmann::json& data) {
  // dump() escapes newlines, so the data is always a single line.
  std::string frame = id > 0 ? "id: " + std::to_string(id) + "\nevent: " : std::string("event: ");
  frame += event;
  frame += "\ndata: " + data.dump() + "\n\n";
  return frame;
}

void EventHub::subscribe(std::weak_ptr<EventSubscriber> subscriber) {
  std::lock_guard lock(mutex_);
  subscribers_.push_back(std::move(subscriber));
}

void EventHub::publish(std::string_view event, const nlohmann::json& data, std::int64_t event_id) {
  std::vector<std::shared_ptr<EventSubscriber>> live;
  std::shared_ptr<const std::string> frame;
  {
    std::lock_guard lock(mutex_);
    frame = std::make_shared<const std::string>(sse_frame(static_cast<std::uint64_t>(event_id), event, data));
    std::erase_if(subscribers_, [](const auto& w) { return w.expired(); });
    for (const auto& w : subscribers_)
      if (auto s = w.lock()) live.push_back(std::move(s));
  }
  const std::int64_t test_id =
      data.is_object() && data.contains("id") && data["id"].is_number_integer() ? data["id"].get<std::int64_t>() : 0;
  // Every state change of a test passes here: the one place to log it.
  if (event == "status" && data.is_object()) {
    nlohmann::json fields = {{"test_id", test_id}, {"status", data.value("status", "")}};
    for (const char* why : {"reason", "error"})
      if (data.contains(why)) fields[why] = data[why];
    log(data.value("status", "") == "failed" ? LogLevel::warn : LogLevel::info, "test state", fields);
  }
  for (const auto& s : live) s->deliver(test_id, event_id, frame);
}

std::size_t EventHub::subscribers() {
  std::lock_guard lock(mutex_);
  std::erase_if(subscribers_, [](const auto& w) { return w.expired(); });
  return subscribers_.size();
}

}  // namespace vgl::server
