add_library(vgl_server
  src/http_server.cpp)
target_include_directories(vgl_server PUBLIC include)
target_link_libraries(vgl_server
  PUBLIC vgl_engine
  PRIVATE vgl_warnings vgl_version Boost::headers Threads::Threads nlohmann_json::nlohmann_json
          SQLite::SQLite3 PNG::PNG PkgConfig::OSMESA)
