# fapstream_encoder: import/ (files to AnimatedMesh), analysis/ (neutral, FAPUs, head motion, FAPs,
# FAT), synth writers and tuning, and the socket-free half of live/ (the Live Link packet parser
# and the per-packet analysis). fapstream_serve: the Asio server (serve/). fapstream_live: the
# Live Link UDP input (live/udp.cpp, Asio), feeding the server's live timeline.
file(GLOB FAPSTREAM_ENCODER_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/src/import/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/src/analysis/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/src/analysis/fdp/*.cpp)
list(APPEND FAPSTREAM_ENCODER_SRC ${CMAKE_CURRENT_SOURCE_DIR}/src/live/livelink_packet.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/src/live/livelink_frame.cpp)
add_library(fapstream_encoder STATIC ${FAPSTREAM_ENCODER_SRC})
target_include_directories(fapstream_encoder PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                             $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(fapstream_encoder PUBLIC fapstream_protocol PRIVATE TinyGLTF::TinyGLTF Threads::Threads)
# Eigen (header-only) for the small dense solves of the analysis; stb for tiny_gltf.h and
# picture.cpp (PNG encoding of DIR/fdp.png and the benches' pictures).
target_include_directories(fapstream_encoder SYSTEM PRIVATE /usr/include/eigen3)
target_link_libraries(fapstream_encoder PRIVATE PkgConfig::STB)
# Compressed glTF (import/gltf_meshopt.cpp, gltf_draco.cpp): Debian's meshoptimizer and Draco;
# nlohmann/json (tinygltf's own JSON library) rewrites a meshopt GLB.
find_package(meshoptimizer REQUIRED)
find_package(draco REQUIRED)
target_link_libraries(fapstream_encoder PRIVATE meshoptimizer::meshoptimizer draco::draco)

# fapstream_serve: the core (serve/core: the hub, the source) and the TCP transport (serve/tcp).
file(GLOB FAPSTREAM_SERVE_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/serve/core/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/src/serve/tcp/*.cpp)
if(FAPSTREAM_SERVE_SRC)
  add_library(fapstream_serve STATIC ${FAPSTREAM_SERVE_SRC})
  target_include_directories(fapstream_serve PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                             $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  # PUBLIC: hub.hpp (the transports' contract) names Asio types.
  target_link_libraries(fapstream_serve PUBLIC fapstream_encoder fapstream_asio)
endif()

if(TARGET fapstream_serve)
  add_library(fapstream_live STATIC ${CMAKE_CURRENT_SOURCE_DIR}/src/live/udp.cpp)
  target_include_directories(fapstream_live PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(fapstream_live PUBLIC fapstream_serve PRIVATE fapstream_asio)
endif()

# fapstream_nats: `encoder --publish` (serve/nats/), a hub Transport; the only encoder code linking
# libnats.
if(TARGET fapstream_serve)
  file(GLOB FAPSTREAM_NATS_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/serve/nats/*.cpp)
  add_library(fapstream_nats STATIC ${FAPSTREAM_NATS_SRC})
  target_include_directories(fapstream_nats PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                             $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(fapstream_nats PUBLIC fapstream_serve PRIVATE fapstream_asio PkgConfig::NATS)
endif()

add_subdirectory(src/serve/websocket)

add_executable(encoder main.cpp)
target_link_libraries(encoder PRIVATE fapstream_encoder CLI11::CLI11)
if(TARGET fapstream_serve)
  target_link_libraries(encoder PRIVATE fapstream_live fapstream_nats fapstream_ws fapstream_serve)
endif()
