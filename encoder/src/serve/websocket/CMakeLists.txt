# fapstream_ws_codec: the socket-free HTTP/WebSocket codec (websocket_codec.cpp), unit-tested
# in tests/websocket and fuzzed (tests/fuzz/websocket.cpp). fapstream_ws: the Asio adapter that
# serves the web root and hands each upgraded connection to the hub as a Link (--http).
add_library(fapstream_ws_codec STATIC ${CMAKE_CURRENT_SOURCE_DIR}/websocket_codec.cpp)
target_include_directories(fapstream_ws_codec PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>)

if(TARGET fapstream_serve)
  add_library(fapstream_ws STATIC ${CMAKE_CURRENT_SOURCE_DIR}/websocket.cpp)
  target_include_directories(fapstream_ws PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/encoder/include>
                             $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(fapstream_ws PUBLIC fapstream_serve PRIVATE fapstream_ws_codec fapstream_asio)
  # Without --web-root the encoder serves the build's web root (web/CMakeLists.txt fills it).
  target_compile_definitions(fapstream_ws PRIVATE FAPSTREAM_BUILD_WEB_ROOT="${CMAKE_BINARY_DIR}/web")
endif()
