# The off-screen renderer: snapshot state in, pixels out (OSMesa, FreeType, libpng).
add_library(vgl_render src/render.cpp src/text.cpp src/png.cpp)
target_include_directories(vgl_render PUBLIC include)
target_link_libraries(vgl_render PUBLIC vgl_lab PRIVATE PkgConfig::OSMESA Freetype::Freetype PNG::PNG vgl_warnings)
