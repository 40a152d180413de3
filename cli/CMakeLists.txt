add_executable(vgl main.cpp render_command.cpp request_commands.cpp run_command.cpp sweep_command.cpp)
target_link_libraries(vgl PRIVATE vgl_server vgl_lab vgl_render vgl_version vgl_warnings CLI11::CLI11)
