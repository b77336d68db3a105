# fapstream_ws_codec: the socket-free HTTP/WebSocket codec (websocket_codec.cpp), unit-tested
# in tests/websocket and fuzzed (tests/fuzz/websocket.cpp). fapstream_ws: the Asio adapter that
# serves the web root and hands each upgraded connection to the hub as a Link (--http).
add_library(fapstream_ws_codec STATIC ${CMAKE_CURRENT_SOURCE_DIR}/websocket_codec.cpp)
target_include_directories(fapstream_ws_codec PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>)
